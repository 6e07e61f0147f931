#!/usr/bin/env python3
"""`make bench`: leafcube against the BSP libraries people use, and against the floor.

Measures, in one run on this machine, then writes bench/results.json (every number),
bench/results.md (the tables the README quotes) and bench/scaling.png:

1. build in-process: leafcube (read + flatten + encode; compression, sha256 apart), the floor
   (seek+read of the needed lumps; zstd of the output bytes), and srctools, bsp_tool, valvebsp,
   sourcepp extracting the same data; each tool in a worker process of its own, the tools
   alternated within every repetition (see worker.py, tools.py);
2. whole process: `leafcube build` as a subprocess per map, and a batch of all shared maps;
3. size: sidecar raw / zstd vs the BSP and vs the lumps it derives from;
4. client: bench/client_bench.mjs in Node (load, findLeaf/s, full cube/s);
5. verifier: pipeline.verify.replay.compare on a synthetic 1M-lookup trace;
6. scaling: the generated kd-tree series (1k .. 65k leafs) from the numbers above;
7. candidate speed-ups of pipeline/ code (bench/speedups.py; measured, not applied);
8. world lighting (sidecar format 1.1): bench/lighting_bench.mjs in Node (computeLighting/s against the
   cube lookup and findLeaf, side by side), Python compute_lighting against lookup, compare() of a trace
   with lighting against a cube-only trace, and the bytes the five light arrays add to the sidecar.

Maps: every ../shared/maps/*.bsp (not edge/) and the generated ones of bench/maps.py (cached
under bench/.cache/). Timings are medians with min and max; a tool that fails or misreads a map
is recorded as such, never dropped, and never stops the run. `--quick` runs fewer repetitions.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import importlib.metadata
import json
import os
import platform
import select
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(ROOT))

from bench import maps as genmaps  # noqa: E402
from bench.tools import PEER_DIST, PEERS, compile_package  # noqa: E402

from leafcube.bsp.lumps import BspFile  # noqa: E402
from leafcube.bsp.world import read_world  # noqa: E402
from leafcube.build import build_in_memory  # noqa: E402
from leafcube.sidecar.format import FORMAT  # noqa: E402
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL, write_sidecar  # noqa: E402

SHARED_MAPS = Path(os.environ.get("LEAFCUBE_SHARED_MAPS", ROOT.parent / "shared" / "maps"))
CACHE = BENCH / ".cache"
LOGS = CACHE / "logs"
ZSTD_LEVEL = DEFAULT_ZSTD_LEVEL
INPROC_TOOLS = ["leafcube", "floor", "floor_zstd", "sha256", *PEERS]
CALL_TIMEOUT_S = 180.0


def log(msg: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def summary(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


# --------------------------------------------------------------------------------------------------
# Machine and maps


def machine_info() -> dict[str, Any]:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    node = shutil.which("node")
    node_version = subprocess.run([node, "--version"], capture_output=True, text=True).stdout.strip() if node else None
    versions = {}
    for dist in ["numpy", "zstandard", *sorted(set(PEER_DIST.values())), "matplotlib"]:
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = None
    mem = ""
    with contextlib.suppress(OSError):
        mem = Path("/proc/meminfo").read_text().splitlines()[0].split(":", 1)[1].strip()
    return {
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "memory": mem,
        "kernel": platform.release(),
        "python": platform.python_version(),
        "node": node_version,
        "versions": versions,
        "leafcube_commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "pipeline_modified": bool(
            subprocess.run(
                ["git", "status", "--porcelain", "pipeline"], cwd=ROOT, capture_output=True, text=True
            ).stdout.strip()
        ),
        "loadavg_start": loadavg(),
        "env": {k: os.environ[k] for k in ("PYTHONDONTWRITEBYTECODE", "OPENBLAS_CORETYPE") if k in os.environ},
    }


def loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def map_spec(path: Path) -> dict[str, Any]:
    """What every tool is told about a map, from leafcube's reading of it (flavour auto)."""
    w = read_world(path, "auto")
    side = w.ambient
    layout = side.layout if side else None
    lumps = tuple(side.lumps) if side else ()
    ambient = tuple(lump for lump in lumps if lump != 10)  # the inline layout lives in the leaf lump
    return {
        "flavour": "auto",
        "layout": layout,
        "ambient_lumps": ambient,
        "index_lump": lumps[0] if layout == "indexed" else None,
        "sample_lump": lumps[-1] if layout in ("indexed", "per-leaf") else None,
        "needed_lumps": [1, 5, 10, 14, *ambient],
        "l4d2": w.header.lump_order != "standard",
        "zstd_level": ZSTD_LEVEL,
    }


def map_info(path: Path, kind: str, note: str) -> dict[str, Any]:
    w = read_world(path, "auto")
    with BspFile(path) as bsp:
        compressed = [i for i, e in enumerate(bsp.header.lumps) if e.compressed]
    side = w.ambient
    return {
        "name": path.stem,
        "path": str(path),
        "kind": kind,
        "note": note,
        "size": path.stat().st_size,
        "bsp_version": w.header.version,
        "lump_order": w.header.lump_order,
        "lzma_lumps": len(compressed),
        "layout": side.layout if side else None,
        "flavour": w.flavour,
        "plane_lump": len(w.planes),
        "nodes": len(w.nodes),
        "leafs": len(w.leaf_bounds),
        "samples": len(side.samples) if side else 0,
        "bytes_read": w.bytes_read,
    }


# --------------------------------------------------------------------------------------------------
# Workers


class Worker:
    """A tool's worker process (bench/worker.py), restarted after a crash or a time-out."""

    def __init__(self, tool: str) -> None:
        self.tool = tool
        self.proc: subprocess.Popen[str] | None = None
        self.import_error: str | None = None
        self.restarts = 0

    def _start(self) -> None:
        LOGS.mkdir(parents=True, exist_ok=True)
        logfile = open(LOGS / f"worker-{self.tool}.log", "a")  # noqa: SIM115 - kept for the process's life
        self.proc = subprocess.Popen(
            [sys.executable, str(BENCH / "worker.py"), self.tool],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=logfile,
            text=True,
            bufsize=1,
            cwd=ROOT,
        )
        ready = self._read(120.0)
        self.import_error = ready.get("error") if ready.get("ready") else ready.get("error", "no ready line")

    def _read(self, timeout: float) -> dict[str, Any]:
        assert self.proc is not None and self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            self.kill()
            return {"ok": False, "error": f"timed out after {timeout:.0f} s"}
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait()
            self.proc = None
            self.restarts += 1
            return {"ok": False, "error": f"worker died (exit code {rc})"}
        return dict(json.loads(line))

    def call(self, path: str, spec: dict[str, Any], check: bool = False) -> dict[str, Any]:
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        if self.proc is None:
            return {"ok": False, "error": "worker did not start"}
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(json.dumps({"map": path, "spec": spec, "check": check}) + "\n")
            self.proc.stdin.flush()
        except BrokenPipeError:
            self.proc = None
            return {"ok": False, "error": "worker died"}
        return self._read(CALL_TIMEOUT_S)

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()  # only our own child, by its handle
            self.proc.wait()
            self.proc = None
            self.restarts += 1

    def close(self) -> None:
        if self.proc is not None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
            self.proc = None


def reps_for(first_call_s: float, max_reps: int) -> int:
    """7 repetitions for fast calls, fewer for slow peers (1: the check run is the sample)."""
    if first_call_s < 0.5:
        return max_reps
    if first_call_s < 2.5:
        return min(max_reps, 3)
    return 1


METRICS: dict[str, list[str]] = {  # what is kept of each tool's answer: "seconds" or a part
    "leafcube": ["build", "read", "flatten", "encode", "compress", "sha256"],
    "floor": ["read"],
    "floor_zstd": ["compress"],
    "sha256": ["sha256"],
    **{p: ["seconds", "lib"] for p in PEERS},
}


def bench_inprocess(maps: list[dict[str, Any]], specs: dict[str, Any], max_reps: int) -> dict[str, Any]:
    workers = {tool: Worker(tool) for tool in INPROC_TOOLS}
    out: dict[str, Any] = {}
    try:
        for m in maps:
            name, path, spec = m["name"], m["path"], specs[m["name"]]
            log(f"in-process: {name}")
            per: dict[str, Any] = {}
            samples: dict[str, list[dict[str, Any]]] = {}
            reps: dict[str, int] = {}
            for tool in INPROC_TOOLS:  # the check / warm-up run
                ans = workers[tool].call(path, spec, check=tool in PEERS)
                entry: dict[str, Any] = {"status": "ok", "error": None, "diff": [], "rchar": None}
                if not ans.get("ok"):
                    entry.update(status="fails", error=ans.get("error"))
                    reps[tool] = 0
                else:
                    if ans.get("diff"):
                        entry.update(status="misreads", diff=ans["diff"])
                    entry["rchar"] = ans["parts"].get("rchar_read", ans.get("rchar"))  # leafcube: read_world only
                    entry["bytes_read"] = ans["parts"].get("bytes_read")
                    reps[tool] = reps_for(ans["seconds"], max_reps)
                    samples[tool] = [ans] if reps[tool] == 1 else []
                per[tool] = entry
            for r in range(max_reps):
                order = INPROC_TOOLS[r % len(INPROC_TOOLS) :] + INPROC_TOOLS[: r % len(INPROC_TOOLS)]
                for tool in order:
                    if len(samples.get(tool, [])) >= reps[tool]:
                        continue
                    ans = workers[tool].call(path, spec)
                    if ans.get("ok"):
                        samples[tool].append(ans)
                    else:
                        per[tool].update(status="fails", error=f"on a repeat: {ans.get('error')}")
                        reps[tool] = 0
            for tool, entry in per.items():
                got = samples.get(tool, [])
                for metric in METRICS[tool]:
                    vals = [a["seconds"] if metric == "seconds" else a["parts"][metric] for a in got]
                    entry[metric] = summary(vals)
            out[name] = per
    finally:
        for w in workers.values():
            w.close()
    out["_import_errors"] = {t: w.import_error for t, w in workers.items() if w.import_error}
    return out


# --------------------------------------------------------------------------------------------------
# Whole process


def _wall(cmd: list[str]) -> tuple[float, int]:
    t0 = time.perf_counter()
    rc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
    return time.perf_counter() - t0, rc


def bench_process(maps: list[dict[str, Any]], reps: int) -> dict[str, Any]:
    leafcube = str(Path(sys.executable).parent / "leafcube")
    py = sys.executable
    out: dict[str, Any] = {"maps": {}, "baseline": {}, "batch": {}}
    with tempfile.TemporaryDirectory(prefix="leafcube-bench-") as tmp:
        times: dict[str, list[float]] = {m["name"]: [] for m in maps}
        errors: dict[str, str] = {}
        baselines = {
            "python -c pass": [py, "-c", "pass"],
            "python -c 'import numpy'": [py, "-c", "import numpy"],
            "python -c 'import leafcube.build'": [py, "-c", "import leafcube.build"],
        }
        base_times: dict[str, list[float]] = {k: [] for k in baselines}
        log("whole process: leafcube build per map")
        for _ in range(reps):  # maps alternated within each repetition
            for label, cmd in baselines.items():
                base_times[label].append(_wall(cmd)[0])
            for m in maps:
                seconds, rc = _wall([leafcube, "build", m["path"], "-o", f"{tmp}/{m['name']}", "-q"])
                if rc == 0:
                    times[m["name"]].append(seconds)
                else:
                    errors[m["name"]] = f"exit code {rc}"
            for m in maps:
                seconds, rc = _wall(
                    [leafcube, "build", m["path"], "-o", f"{tmp}/{m['name']}.zst", "-q", "--compress", "zstd"]
                )
                if rc == 0:
                    times.setdefault(m["name"] + "|zstd", []).append(seconds)
        for m in maps:
            out["maps"][m["name"]] = {
                "none": summary(times[m["name"]]),
                "zstd": summary(times.get(m["name"] + "|zstd", [])),
                "error": errors.get(m["name"]),
            }
        out["baseline"] = {k: summary(v) for k, v in base_times.items()}

        shared = [m for m in maps if m["kind"] == "shared"]
        log(f"whole process: batch of {len(shared)} shared maps")
        batch_proc, batch_inproc = [], []
        for _ in range(reps):
            seconds, rc = _wall([leafcube, "build", *[m["path"] for m in shared], "--out-root", f"{tmp}/batch", "-q"])
            if rc == 0:
                batch_proc.append(seconds)
            t0 = time.perf_counter()
            for m in shared:
                build_in_memory(m["path"])
            batch_inproc.append(time.perf_counter() - t0)
        out["batch"] = {
            "maps": len(shared),
            "bytes": sum(m["size"] for m in shared),
            "subprocess": summary(batch_proc),
            "in_process": summary(batch_inproc),
        }
    return out


# --------------------------------------------------------------------------------------------------
# Size, and the sidecars the client bench loads


def sidecar_dir(name: str, compression: str) -> Path:
    return CACHE / "sidecars" / name / compression


def bench_size(maps: list[dict[str, Any]], specs: dict[str, Any]) -> dict[str, Any]:
    import zstandard

    out: dict[str, Any] = {}
    for m in maps:
        raw = build_in_memory(m["path"])
        zst = build_in_memory(m["path"], compression="zstd", zstd_level=ZSTD_LEVEL)
        write_sidecar(raw.files, sidecar_dir(m["name"], "none"))
        write_sidecar(zst.files, sidecar_dir(m["name"], "zstd"))
        with BspFile(m["path"]) as bsp:
            lumps = b"".join(bsp.lump_bytes(i) for i in specs[m["name"]]["needed_lumps"])
        lumps_zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(lumps)
        out[m["name"]] = {
            "bsp": m["size"],
            "sidecar_raw": raw.files.manifest.buffer.byte_length,
            "sidecar_zstd": zst.files.manifest.buffer.stored_byte_length,
            "manifest": len(raw.files.manifest_bytes),
            # The goal counts what a client fetches: the buffer and the manifest, both compressed.
            "manifest_zstd": len(zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(zst.files.manifest_bytes)),
            "samples_zstd": len(
                zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(
                    b"".join(raw.arrays[k].tobytes() for k in ("samplePositions", "sampleColors", "sampleExponents"))
                )
            ),
            "source_lumps_raw": len(lumps),
            "source_lumps_zstd": len(lumps_zstd),
            "counts": raw.files.manifest.counts,
        }
    return out


# --------------------------------------------------------------------------------------------------
# Points and expected answers (client bench and verifier)


def uniform_points(path: str, n: int, seed: int = 0) -> np.ndarray:
    w = read_world(path)
    rng = np.random.default_rng(seed)
    return rng.uniform(w.world_mins.astype(np.float64), w.world_maxs.astype(np.float64), size=(n, 3))


def _answer_files(
    arrays: Any, pts: np.ndarray, stem: Path, check_count: int
) -> tuple[dict[str, str], dict[str, float]]:
    """Write points and leafcube's Python answers for them; return the file names and what the points hit."""
    from leafcube.reference.lookup import lookup

    res = lookup(arrays, pts)
    lit = res.lit
    amb = arrays.leafAmbient[res.leaf]
    files = {k: Path(f"{stem}.{k}.bin") for k in ("points", "leaf", "cube", "lit")}
    files["points"].write_bytes(pts.astype("<f8").tobytes())
    files["leaf"].write_bytes(res.leaf.astype("<i4").tobytes())
    files["cube"].write_bytes(res.cube[:check_count].astype("<f4").tobytes())
    files["lit"].write_bytes(res.lit[:check_count].astype("u1").tobytes())
    hit = {"lit_fraction": float(lit.mean()), "samples_per_lit_lookup": float(amb[lit, 2].mean()) if lit.any() else 0.0}
    return {
        "points": str(files["points"]),
        "expectedLeaf": str(files["leaf"]),
        "expectedCube": str(files["cube"]),
        "expectedLit": str(files["lit"]),
    }, hit


def entity_points(path: str, n: int, seed: int = 0) -> tuple[np.ndarray | None, int]:
    """The map's entity origins cycled to ``n`` points with a uniform +-16 unit jitter, and how many
    origins there are (points None: the map has none)."""
    from leafcube.bsp.world import read_entity_origins

    origins = read_entity_origins(path)
    if len(origins) == 0:
        return None, 0
    rng = np.random.default_rng(seed)
    return origins[np.arange(n) % len(origins)] + rng.uniform(-16.0, 16.0, size=(n, 3)), len(origins)


def client_files(
    maps: list[dict[str, Any]], points: int, check_count: int = 2000
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Per map: uniform points (and entity origins) with leafcube's Python answers, as files; the jobs."""
    from leafcube.sidecar.read import read_sidecar

    def url(p: str | Path) -> str:  # the same file, as the browser page fetches it
        return "/" + str(Path(p).relative_to(ROOT))

    jobs: list[dict[str, Any]] = []
    context: dict[str, Any] = {}
    work = CACHE / "client"
    work.mkdir(parents=True, exist_ok=True)
    for m in maps:
        name = m["name"]
        arrays = read_sidecar(sidecar_dir(name, "none")).arrays
        files, hit = _answer_files(arrays, uniform_points(m["path"], points), work / name, check_count)
        context[name] = hit
        job = {
            "name": name,
            "rawDir": str(sidecar_dir(name, "none")),
            "zstDir": str(sidecar_dir(name, "zstd")),
            **files,
            "checkCount": check_count,
            "rawUrl": url(sidecar_dir(name, "none")),
            "zstUrl": url(sidecar_dir(name, "zstd")),
            "pointsUrl": url(files["points"]),
            "leafUrl": url(files["expectedLeaf"]),
            "cubeUrl": url(files["expectedCube"]),
            "litUrl": url(files["expectedLit"]),
        }
        ent, origins = entity_points(m["path"], points)
        if ent is not None:
            job["entity"], context[name]["entity"] = _answer_files(arrays, ent, work / f"{name}.entities", check_count)
            context[name]["entity"]["origins"] = origins
        jobs.append(job)
    return jobs, context


def bench_client(maps: list[dict[str, Any]], points: int, reps: dict[str, int]) -> dict[str, Any]:
    """Node: every map in ``maps`` through bench/client_bench.mjs."""
    node = shutil.which("node")
    if node is None:
        return {"error": "node not found on PATH"}
    jobs, context = client_files(maps, points)
    work = CACHE / "client"
    (work / "jobs.json").write_text(json.dumps({"reps": reps, "maps": jobs}, indent=1))
    (work / "out.json").unlink(missing_ok=True)
    log(f"client: node bench/client_bench.mjs over {len(jobs)} maps, {points:,} points each")
    proc = subprocess.run(
        [node, str(BENCH / "client_bench.mjs"), str(work / "jobs.json"), str(work / "out.json")],
        capture_output=True,
        text=True,
        timeout=900,
    )
    if proc.returncode != 0 or not (work / "out.json").exists():
        return {"error": f"client_bench.mjs exit {proc.returncode}: {proc.stderr.strip()[-500:]}"}
    result = json.loads((work / "out.json").read_text())
    for e in result["maps"]:
        ctx = context.get(e["name"], {})
        e.update({k: v for k, v in ctx.items() if k != "entity"})
        if "entity" in e and "entity" in ctx:
            e["entity"].update(ctx["entity"])
    result["maps"] = {e["name"]: e for e in result["maps"]}
    result["points"] = points
    return dict(result)


def bench_browser(maps: list[dict[str, Any]], points: int, reps: dict[str, int]) -> dict[str, Any]:
    """Headless Chromium, if installed (never downloaded): the same loops on ``maps``, page served from
    127.0.0.1 by a server of this process, the answer POSTed back."""
    import http.server
    import threading

    chromium = next(
        (shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome", "chrome") if shutil.which(c)), None
    )
    if chromium is None:
        return {"skipped": "no Chromium on this machine; none is downloaded"}
    jobs, context = client_files(maps, points)
    (CACHE / "client" / "browser_jobs.json").write_text(json.dumps({"reps": reps, "maps": jobs}, indent=1))
    answer: dict[str, Any] = {}
    done = threading.Event()

    class Handler(http.server.SimpleHTTPRequestHandler):
        extensions_map: ClassVar[dict[str, str]] = {
            **http.server.SimpleHTTPRequestHandler.extensions_map,
            ".mjs": "text/javascript",
            ".js": "text/javascript",
            ".json": "application/json",
            ".bin": "application/octet-stream",
            ".zst": "application/octet-stream",
        }

        def __init__(self, *a: Any, **k: Any) -> None:
            super().__init__(*a, directory=str(ROOT), **k)

        def do_POST(self) -> None:
            body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
            if self.path == "/result":
                answer.update(json.loads(body))
                done.set()
            self.send_response(204)
            self.end_headers()

        def log_message(self, *a: Any) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_address[1]}/bench/browser_bench.html"
    version = subprocess.run([chromium, "--version"], capture_output=True, text=True).stdout.strip()
    log(f"browser: {version} headless on {url}")
    with tempfile.TemporaryDirectory(prefix="leafcube-chromium-") as profile:
        proc = subprocess.Popen(
            [
                chromium,
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--disable-sync",
                "--disable-background-networking",
                "--disable-component-update",
                f"--user-data-dir={profile}",
                url,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        finished = done.wait(300)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, 15)  # the browser we started, and its own child processes
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
    server.shutdown()
    server.server_close()
    if not finished:
        return {"error": "no answer from the page within 300 s", "version": version}
    for e in answer.get("maps", []):
        e.update({k: v for k, v in context.get(e["name"], {}).items() if k != "entity"})
        e.pop("entity", None)  # the browser page times the uniform points only
    answer["maps"] = {e["name"]: e for e in answer.get("maps", [])}
    answer["version"] = version
    answer["points"] = points
    return answer


def bench_replay(maps: list[dict[str, Any]], points: int, reps: int) -> dict[str, Any]:
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.flatten import flatten
    from leafcube.verify.replay import compare
    from leafcube.verify.trace import Trace

    out: dict[str, Any] = {}
    for m in maps:
        log(f"verifier: replay compare on {points:,} lookups, {m['name']}")
        arrays, _ = flatten(read_world(m["path"]))
        pts = uniform_points(m["path"], points)
        expected = lookup(arrays, pts)  # a trace that matches: what a correct client records
        trace = Trace("1.0", "0" * 64, "1.0", pts, expected.leaf, expected.lit, expected.cube)
        del expected
        t_compare, t_lookup = [], []
        mismatches = None
        for _ in range(reps):
            t0 = time.perf_counter()
            counts, _shown = compare(arrays, trace)
            t_compare.append(time.perf_counter() - t0)
            mismatches = sum(counts.values())
            t0 = time.perf_counter()
            lookup(arrays, pts)
            t_lookup.append(time.perf_counter() - t0)
        out[m["name"]] = {
            "points": points,
            "compare_s": summary(t_compare),
            "lookup_s": summary(t_lookup),
            "mismatches": mismatches,
            "per_s": summary([points / t for t in t_compare]),
        }
        if m is maps[0]:  # the whole command once, on the first (median) map: a fresh process per run
            out[m["name"]]["cli"] = replay_cli(m, arrays, trace, reps)
        del trace
    return out


def replay_cli(m: dict[str, Any], arrays: Any, trace: Any, reps: int) -> dict[str, Any]:
    """`leafcube replay MAP TRACE` as a subprocess: start-up, identifying the sidecar (a trace 1.2, as the
    recorder writes: one build of the sidecar's flavour, by content), reading the msgpack trace and compare,
    all included."""
    import hashlib

    import leafcube.reference.lookup as lookup_module
    from leafcube.testing.trace import encode_trace, identity_of

    manifest = (sidecar_dir(m["name"], "none") / "manifest.json").read_bytes()
    path = CACHE / "client" / f"{m['name']}.trace.msgpack"
    path.write_bytes(
        encode_trace(
            hashlib.sha256(manifest).hexdigest(),
            trace.positions,
            trace.leaf,
            trace.lit,
            trace.cube,
            identity=identity_of(manifest),
        )
    )
    leafcube = str(Path(sys.executable).parent / "leafcube")
    chunk = getattr(lookup_module, "CHUNK", None)
    # the same command with lookup()'s default chunk halved (bench/speedups.py, case 4), patched into that
    # subprocess only: how much of the candidate speed-up a real replay sees
    patched = (
        "import sys, leafcube.reference.lookup as L; L.lookup.__defaults__ = (L.CHUNK // 2,); "
        "from leafcube.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    times, codes, times_half = [], [], []
    log(f"verifier: `leafcube replay` (fresh process) on {trace.count:,} lookups, {m['name']}")
    for _ in range(reps):  # alternated
        seconds, rc = _wall([leafcube, "replay", m["path"], str(path)])
        times.append(seconds)
        codes.append(rc)
        if chunk:
            seconds, rc = _wall([sys.executable, "-c", patched, "replay", m["path"], str(path)])
            if rc == 0:
                times_half.append(seconds)
    out = {
        "trace_bytes": path.stat().st_size,
        "seconds": summary(times),
        "exit_codes": codes,
        "per_s": summary([trace.count / s for s in times]),
        "chunk": chunk,
        "seconds_half_chunk": summary(times_half),
    }
    path.unlink()
    return out


# --------------------------------------------------------------------------------------------------
# World lighting (sidecar format 1.1): Node computeLighting, the Python reference and verifier, size

LIGHT_ARRAYS = tuple(a.name for a in FORMAT.arrays if a.since == "1.1")  # what format 1.1 added


def sample_map_path() -> Path:
    """The built-in sample map (leafcube.testing.sample), written under bench/.cache/maps/."""
    from leafcube.testing.sample import SAMPLE_MAP_NAME, sample_map_bytes

    path = genmaps.CACHE / SAMPLE_MAP_NAME
    data = sample_map_bytes()
    if not path.exists() or path.read_bytes() != data:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return path


def _listed_per_point(arrays: Any, leaves: np.ndarray) -> np.ndarray:
    """The length of each point's light list (spec step 1), before the sky and in-cube gates."""
    if arrays.leafVis is None or arrays.clusterLights is None:
        return np.zeros(len(leaves), dtype=np.int64)
    cluster = arrays.leafVis[leaves, 0].astype(np.int64)
    row = np.where((cluster >= 0) & (cluster < len(arrays.clusterLights) - 1), cluster + 1, 0)
    return arrays.clusterLights[row, 1].astype(np.int64)


def lighting_size(builds: dict[str, Any], bsp_sizes: dict[str, int]) -> dict[str, Any]:
    """Bytes of the five lighting arrays, and the sidecar buffer with and without them (raw and zstd)."""

    import zstandard

    from leafcube.sidecar.write import layout_buffer

    def zstd(data: bytes) -> int:  # the settings of encode_sidecar
        compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_content_size=True, write_checksum=True)
        return len(compressor.compress(data))

    out: dict[str, Any] = {}
    for name, b in builds.items():
        arrays = b.arrays
        full, _ = layout_buffer(arrays)
        bare, _ = layout_buffer(arrays, "1.0")
        full_z, bare_z = zstd(full), zstd(bare)
        out[name] = {
            "bsp": bsp_sizes[name],
            "arrays": {k: int(arrays[k].nbytes) for k in LIGHT_ARRAYS},
            "raw_with": len(full),
            "raw_without": len(bare),
            "zstd_with": full_z,
            "zstd_without": bare_z,
            "manifest": len(b.files.manifest_bytes),
        }
        out[name]["arrays_total"] = sum(out[name]["arrays"].values())
    return out


def lighting_client(
    builds: dict[str, Any], paths: dict[str, str], points: int, reps: int, check_count: int = 2000
) -> dict[str, Any]:
    """Node: bench/lighting_bench.mjs over the sidecars of ``builds``; expected answers from Python."""
    from leafcube.reference.lighting import compute_lighting, style_values
    from leafcube.reference.lookup import find_leaves

    node = shutil.which("node")
    if node is None:
        return {"error": "node not found on PATH"}
    work = CACHE / "lighting"
    jobs: list[dict[str, Any]] = []
    context: dict[str, dict[str, Any]] = {}
    for name, b in builds.items():
        values = style_values(b.world.light_styles, 0.0)
        sets = [("uniform", uniform_points(paths[name], points), None)]
        ent, origins = entity_points(paths[name], points)
        if ent is not None:
            sets.append(("entity", ent, origins))
        job: dict[str, Any] = {"name": name, "rawDir": str(work / "sidecars" / name), "sets": []}
        context[name] = {}
        for label, pts, origins in sets:
            stem = work / f"{name}.{label}"
            k = min(check_count, len(pts))
            res = compute_lighting(b.arrays, pts[:k], values)
            files = {
                "points": (pts, "<f8"),
                "expectedLights": (res.lights, "<i4"),
                "expectedCube": (res.cube, "<f4"),
                "expectedCandidates": (res.candidates, "<i4"),
            }
            for key, (data, dtype) in files.items():
                Path(f"{stem}.{key}.bin").write_bytes(np.ascontiguousarray(data, dtype=dtype).tobytes())
            job["sets"].append({"label": label, "checkCount": k, **{key: f"{stem}.{key}.bin" for key in files}})
            listed = _listed_per_point(b.arrays, find_leaves(b.arrays, pts).astype(np.int64))
            context[name][label] = {"listedPerCall": float(listed.mean()), "origins": origins}
        jobs.append(job)
    (work / "jobs.json").write_text(json.dumps({"reps": reps, "maps": jobs}, indent=1))
    (work / "out.json").unlink(missing_ok=True)
    log(f"lighting: node bench/lighting_bench.mjs over {len(jobs)} maps, {points:,} points each")
    proc = subprocess.run(
        [node, str(BENCH / "lighting_bench.mjs"), str(work / "jobs.json"), str(work / "out.json")],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    if proc.returncode != 0 or not (work / "out.json").exists():
        return {"error": f"lighting_bench.mjs exit {proc.returncode}: {proc.stderr.strip()[-500:]}"}
    result = json.loads((work / "out.json").read_text())
    for e in result["maps"]:
        for label, ctx in context.get(e["name"], {}).items():
            if label in e.get("sets", {}):
                e["sets"][label].update(ctx)
    result["maps"] = {e["name"]: e for e in result["maps"]}
    result["points"] = points
    result["reps"] = reps
    return dict(result)


def lighting_python(builds: dict[str, Any], paths: dict[str, str], points: int, reps: int) -> dict[str, Any]:
    """compute_lighting vs lookup, and compare() of a trace 1.1 (with lighting) vs a cube-only trace of the
    same points, alternated within every repetition."""
    import hashlib

    from leafcube.reference.lighting import compute_lighting, style_values
    from leafcube.reference.lookup import lookup
    from leafcube.testing.trace import encode_trace
    from leafcube.verify.replay import compare
    from leafcube.verify.trace import TraceLighting, parse_trace

    out: dict[str, Any] = {}
    for name, b in builds.items():
        log(f"lighting: Python compute_lighting / lookup / replay compare on {points:,} points, {name}")
        arrays = b.arrays
        pts = uniform_points(paths[name], points)
        values = style_values(b.world.light_styles, 0.0)
        res = compute_lighting(arrays, pts, values)  # what a correct client records
        sha = hashlib.sha256(b.files.manifest_bytes).hexdigest()
        lighting = TraceLighting(
            lights=res.lights,
            lit_cube=res.cube,
            style_set=np.zeros(points, dtype=np.int32),
            style_values=values[None, :],
        )
        cube_bytes = encode_trace(sha, pts, res.leaf, res.lit, res.ambient_cube, "1.1")
        lit_bytes = encode_trace(sha, pts, res.leaf, res.lit, res.ambient_cube, "1.1", lighting=lighting)
        traces = {
            "compare_cube": parse_trace(cube_bytes, f"{name} (cube-only)"),
            "compare_lit": parse_trace(lit_bytes, name),
        }
        candidates = float(res.candidates.mean())
        listed = float(_listed_per_point(arrays, res.leaf.astype(np.int64)).mean())
        del res
        order = ["lookup", "lighting", "compare_cube", "compare_lit"]
        times: dict[str, list[float]] = {k: [] for k in order}
        mismatches: dict[str, int] = {}
        for r in range(reps):
            for key in order[r % len(order) :] + order[: r % len(order)]:
                t0 = time.perf_counter()
                if key == "lookup":
                    lookup(arrays, pts)
                elif key == "lighting":
                    compute_lighting(arrays, pts, values)
                else:
                    counts, _ = compare(arrays, traces[key])
                    mismatches[key.removeprefix("compare_")] = sum(counts.values())
                times[key].append(time.perf_counter() - t0)
        out[name] = {
            "points": points,
            "lights": len(arrays.lightParams) if arrays.lightParams is not None else 0,
            "candidates_per_point": candidates,
            "listed_per_point": listed,
            **{f"{k}_s": summary(v) for k, v in times.items()},
            **{f"{k}_per_s": summary([points / t for t in v]) for k, v in times.items()},
            "lighting_over_lookup": summary([a / b for a, b in zip(times["lookup"], times["lighting"], strict=True)]),
            "lit_over_cube_replay": summary(
                [a / b for a, b in zip(times["compare_cube"], times["compare_lit"], strict=True)]
            ),
            "mismatches": mismatches,
            "trace_bytes": {"cube": len(cube_bytes), "lit": len(lit_bytes)},
        }
        del traces, cube_bytes, lit_bytes
    return out


def bench_lighting(
    maps: list[dict[str, Any]], client_points: int, client_reps: int, py_points: int, py_reps: int
) -> dict[str, Any]:
    """World lighting on ``maps`` and the built-in sample map: Node, Python, size; each part fails alone."""
    sample = sample_map_path()
    paths = {m["name"]: m["path"] for m in maps}
    paths[sample.stem] = str(sample)
    bsp_sizes = {name: Path(p).stat().st_size for name, p in paths.items()}
    work = CACHE / "lighting"
    shutil.rmtree(work, ignore_errors=True)
    (work / "sidecars").mkdir(parents=True)
    builds = {}
    out: dict[str, Any] = {"sample_map": sample.stem, "maps": {}, "errors": {}}
    for name, p in paths.items():
        b = build_in_memory(p)
        write_sidecar(b.files, work / "sidecars" / name)
        builds[name] = b
        out["maps"][name] = {
            "kind": "sample" if name == sample.stem else next(m["kind"] for m in maps if m["name"] == name),
            "format_version": b.files.manifest.format_version,
            "counts": dict(b.files.manifest.counts),
            "light_styles": len(b.world.light_styles),
        }
    py_names = [n for n, m in out["maps"].items() if m["kind"] != "generated"]
    parts = {
        "size": lambda: lighting_size(builds, bsp_sizes),
        "client": lambda: lighting_client(builds, paths, client_points, client_reps),
        "python": lambda: lighting_python({n: builds[n] for n in py_names}, paths, py_points, py_reps),
    }
    for key, fn in parts.items():
        t0 = time.perf_counter()
        try:
            out[key] = fn()
        except Exception:  # a part failing is reported, the others still run
            out["errors"][key] = traceback.format_exc()
            log(f"lighting: part {key} failed:\n{out['errors'][key]}")
        out.setdefault("elapsed_s", {})[key] = time.perf_counter() - t0
    shutil.rmtree(work, ignore_errors=True)  # points, answers and sidecars: remade every run
    return out


# --------------------------------------------------------------------------------------------------


def _node_bench(script: Path, quick: bool) -> dict[str, Any]:
    """Run a Node bench script that writes its results as JSON to the path it is given; an error entry when
    node is missing or the script fails."""
    node = shutil.which("node")
    if node is None:
        return {"error": "node not found on PATH"}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        cmd = [node, str(script), str(out), *(["--quick"] if quick else [])]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            name = script.relative_to(BENCH).as_posix()
            return {"error": f"{name} exit {proc.returncode}: {proc.stderr.strip()[-500:]}"}
        return dict(json.loads(out.read_text()))


def bench_browser_entities(quick: bool) -> dict[str, Any]:
    """Headless Chromium: bench/browser_entities.mjs (one shared leafcube material vs a material clone per entity)."""
    return _node_bench(BENCH / "browser_entities.mjs", quick)


def bench_first_answer(quick: bool) -> dict[str, Any]:
    """Headless Chromium: bench/first_answer/run.mjs (fetch start to the first answer, sidecar vs the BSP peer)."""
    return _node_bench(BENCH / "first_answer" / "run.mjs", quick)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and points (a trial run)")
    ap.add_argument("--report-only", action="store_true", help="re-render results.md / scaling.png from results.json")
    args = ap.parse_args()
    from bench import report

    if args.report_only:
        report.render(json.loads((BENCH / "results.json").read_text()), BENCH)
        return 0
    started = time.perf_counter()
    max_reps = 3 if args.quick else 7
    results: dict[str, Any] = {"errors": {}, "elapsed_s": {}, "quick": args.quick, "zstd_level": ZSTD_LEVEL}
    results["machine"] = machine_info()
    compile_package()  # no timed process compiles leafcube first
    log(f"machine: {results['machine']['cpu']}, {results['machine']['nproc']} cpus")

    shared = sorted(SHARED_MAPS.glob("*.bsp")) if SHARED_MAPS.is_dir() else []
    if not shared:
        results["errors"]["maps"] = f"no shared maps in {SHARED_MAPS}"
    log("maps: generating / loading the generated maps")
    generated = genmaps.all_generated()
    maps: list[dict[str, Any]] = []
    specs: dict[str, Any] = {}
    for path in shared:
        maps.append(map_info(path, "shared", ""))
    for g in generated:
        info = map_info(g.path, "generated", g.note)
        info["params"] = g.params
        maps.append(info)
    for m in maps:
        specs[m["name"]] = map_spec(Path(m["path"]))
    results["maps"] = maps
    results["specs"] = specs
    results["scaling_maps"] = [genmaps.kd_map(n).name for n in genmaps.SCALING_LEAVES]
    shared_maps = [m for m in maps if m["kind"] == "shared"]
    by_size = sorted(shared_maps, key=lambda m: m["size"])
    median_map = by_size[len(by_size) // 2] if by_size else None
    largest_shared = max(shared_maps, key=lambda m: m["nodes"]) if shared_maps else None
    scaling = [m for m in maps if m["name"] in results["scaling_maps"]]

    def section(name: str, fn: Any, *fargs: Any) -> None:
        t0 = time.perf_counter()
        try:
            results[name] = fn(*fargs)
        except Exception:  # a section failing is reported, the others still run
            results["errors"][name] = traceback.format_exc()
            log(f"section {name} failed:\n{results['errors'][name]}")
        results["elapsed_s"][name] = time.perf_counter() - t0

    section("inprocess", bench_inprocess, maps, specs, max_reps)
    section("process", bench_process, maps, 3 if args.quick else 5)
    section("size", bench_size, maps, specs)
    client_maps = [m for m in maps if m["kind"] == "shared" or m["name"].startswith("kd_l65534")]
    client_reps = {"load": 5 if args.quick else 9, "lookup": 3 if args.quick else 5}
    client_points = 50_000 if args.quick else 200_000
    section(
        "client", bench_client, client_maps + [m for m in scaling if m not in client_maps], client_points, client_reps
    )
    browser_maps = [m for m in (median_map, scaling[-1] if scaling else None) if m is not None]
    section("browser", bench_browser, browser_maps, client_points, client_reps)
    section("browser_entities", bench_browser_entities, args.quick)
    section("first_answer", bench_first_answer, args.quick)
    replay_maps = [m for m in (median_map, largest_shared) if m is not None] + scaling
    section("replay", bench_replay, replay_maps, 200_000 if args.quick else 1_000_000, 2 if args.quick else 3)
    section(
        "lighting",
        bench_lighting,
        client_maps + [m for m in scaling if m not in client_maps],
        client_points,
        client_reps["lookup"],
        20_000 if args.quick else 50_000,  # compute_lighting runs at 10k-500k points/s
        2 if args.quick else 3,
    )

    from bench import preview as preview_bench  # bench/preview.py: leafcube preview of the largest shared map

    section("preview", preview_bench.measure, shared_maps, 3 if args.quick else 7)

    def speedups() -> list[dict[str, Any]]:
        from bench import speedups as sp

        wanted = (median_map["name"] if median_map else "", scaling[-1]["name"] if scaling else "")
        targets = [Path(m["path"]) for m in maps if m["name"] in wanted]
        return sp.measure(targets, points=200_000 if args.quick else 1_000_000, reps=2 if args.quick else 3)

    section("speedups", speedups)
    from bench import round2

    crackhouse = next((m["path"] for m in shared_maps if m["name"] == "cs_crackhouse"), None)
    section("round2", round2.measure, [Path(m["path"]) for m in shared_maps], crackhouse, args.quick)
    shutil.rmtree(CACHE / "client", ignore_errors=True)  # points and answers: remade every run, ~200 MB
    results["elapsed_s"]["total"] = time.perf_counter() - started
    results["machine"]["loadavg_end"] = loadavg()
    (BENCH / "results.json").write_text(json.dumps(results, indent=1, default=float))
    try:
        report.render(results, BENCH)
        preview_bench.append_markdown(BENCH / "results.md", results.get("preview"))
    except Exception:
        results["errors"]["report"] = traceback.format_exc()
        log(results["errors"]["report"])
        (BENCH / "results.json").write_text(json.dumps(results, indent=1, default=float))
        return 1
    log(f"done in {results['elapsed_s']['total']:.0f} s: bench/results.md, bench/scaling.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
