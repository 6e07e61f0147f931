"""Old code against new, side by side in one run on this machine: the figures `make bench` cannot give when
an absolute rate moves with the machine (README "Speed and size", the issue notes).

    .venv/bin/python bench/side_by_side.py --base REV [--out FILE.json] [--reps N] [--quick]

REV's pipeline/ and client/src/ are unpacked (git archive) into a temporary folder and timed against a copy
of the working tree's, both compiled to bytecode afresh (as an install would), the two alternated within every
repetition (medians):

- whole-process ``leafcube build`` of each measured map (``PYTHONPATH`` picks the tree);
- Node: ``findLeaf``, ``sampleAmbientCube`` and ``computeLighting`` over the same points, each client on the
  sidecar its own pipeline builds (bench/side_by_side.mjs);
- the zstd sidecar (buffer and manifest) each pipeline builds, per shared map;
- Python: ``lookup`` and ``compute_lighting`` (the goal's ratio of their rates) on uniform points of the median
  map, and ``compute_lighting`` on cs_crackhouse's open leafs (the lit replay's points), each tree in a process
  of its own, the two alternated;
- the working tree alone: ``leafcube replay`` of a 2,000,000-point trace on 2000_csgo (the issue's goal), with
  the start-up (``import leafcube.cli``) and the trace read timed apart.
"""

from __future__ import annotations

import argparse
import compileall
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import zstandard

ROOT = Path(__file__).resolve().parent.parent
MAPS = ROOT.parent / "shared" / "maps"
PY = sys.executable
TIMED_MAPS = ("2000_csgo", "cs_crackhouse", "pcollab_26_iambread_test")


def log(text: str) -> None:
    print(f"[side_by_side] {text}", file=sys.stderr, flush=True)


def median(values: list[float]) -> float:
    return float(statistics.median(values))


def unpack(rev: str, into: Path) -> Path:
    """REV's pipeline/ and client/src/ under ``into`` (client/node_modules linked from this checkout)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "pipeline", "client/src"], check=True,
                             capture_output=True).stdout  # fmt: skip
    into.mkdir(parents=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    (into / "client" / "node_modules").symlink_to(ROOT / "client" / "node_modules")
    return into


def snapshot(into: Path) -> Path:
    """The working tree's pipeline/ and client/src/ copied under ``into`` without bytecode caches, so both
    trees start alike (a stale or missing ``__pycache__`` in one would cost it ~0.1 s of compiling in every
    process)."""
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    shutil.copytree(ROOT / "pipeline", into / "pipeline", ignore=skip)
    shutil.copytree(ROOT / "client" / "src", into / "client" / "src", ignore=skip)
    (into / "client" / "node_modules").symlink_to(ROOT / "client" / "node_modules")
    return into


def build(tree: Path, bsp: Path, out: Path, *extra: str) -> float:
    """Seconds of one whole-process ``leafcube build`` with ``tree``'s pipeline."""
    env = dict(os.environ, PYTHONPATH=str(tree / "pipeline"))
    t0 = time.perf_counter()
    subprocess.run([PY, "-m", "leafcube", "build", str(bsp), "-o", str(out), "-q", *extra], check=True, env=env,
                   stderr=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def zstd_size(folder: Path) -> int:
    """Bytes a client fetches of a zstd sidecar: the buffer as stored and the manifest at zstd level 19."""
    manifest = (folder / "manifest.json").read_bytes()
    return (folder / "arrays.bin.zst").stat().st_size + len(zstandard.ZstdCompressor(level=19).compress(manifest))


# One tree's Python lighting timings on points given as .npy files, run with that tree's pipeline on PYTHONPATH;
# prints JSON.
_PY_LIGHTING = r"""
import json, sys, time
import numpy as np
from leafcube.build import build_in_memory
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.reference.lookup import lookup

maps, reps = json.loads(sys.argv[1]), int(sys.argv[2])
out = {}
for name, (path, points) in maps.items():
    built = build_in_memory(path)
    arrays, values = built.arrays, style_values(built.world.light_styles, 0.0)  # as make bench
    pts = np.load(points)
    compute_lighting(arrays, pts, values)  # warm-up
    times = {"lookup": [], "lighting": []}
    for _ in range(reps):
        t0 = time.perf_counter()
        lookup(arrays, pts)
        t1 = time.perf_counter()
        compute_lighting(arrays, pts, values)
        times["lookup"].append(t1 - t0)
        times["lighting"].append(time.perf_counter() - t1)
    out[name] = {k: float(np.median(v)) for k, v in times.items()}
print(json.dumps(out))
"""
# The median map on the lighting goal's points (bench/run.py's uniform_points) and cs_crackhouse on the lit
# replay's (bench/round2.py's open_leaf_points).
PY_LIGHTING_MAPS = {"2000_csgo": "uniform", "cs_crackhouse": "open"}


def python_lighting(
    trees: dict[str, Path], tmp: Path, reps: int, points: int
) -> dict[str, dict[str, dict[str, list[float]]]]:
    """Per map and tree: the medians of ``lookup`` and ``compute_lighting`` seconds, one process per tree and
    round, the trees alternated round by round, every tree on the same points (made here once)."""
    sys.path.insert(0, str(ROOT))
    from bench.round2 import open_leaf_points
    from bench.run import uniform_points

    from leafcube.build import build_in_memory

    maps = {}
    for m, where in PY_LIGHTING_MAPS.items():
        bsp = str(MAPS / f"{m}.bsp")
        pts = (
            uniform_points(bsp, points)
            if where == "uniform"
            else open_leaf_points(build_in_memory(bsp).arrays, points)[1]
        )
        np.save(tmp / f"{m}.points.npy", pts)
        maps[m] = (bsp, str(tmp / f"{m}.points.npy"))
    out: dict[str, dict[str, dict[str, list[float]]]] = {
        m: {n: {"lookup": [], "lighting": []} for n in trees} for m in maps
    }
    for r in range(reps):
        log(f"Python lighting, round {r + 1} of {reps}")
        for name in list(trees) if r % 2 == 0 else list(trees)[::-1]:
            env = dict(os.environ, PYTHONPATH=str(trees[name] / "pipeline"))
            run = subprocess.run([PY, "-c", _PY_LIGHTING, json.dumps(maps), "3"], env=env,
                                 check=True, capture_output=True, text=True)  # fmt: skip
            for m, t in json.loads(run.stdout).items():
                for k, v in t.items():
                    out[m][name][k].append(v)
    return out


def replay_goal(tmp: Path, reps: int) -> dict[str, Any]:
    """The issue's replay goal: a whole-process replay of 2M uniform points on 2000_csgo."""
    sys.path.insert(0, str(ROOT))
    from bench.run import uniform_points

    from leafcube.build import build_in_memory
    from leafcube.reference.lookup import lookup
    from leafcube.testing.trace import encode_trace, identity_of
    from leafcube.verify.trace import read_trace

    bsp = MAPS / "2000_csgo.bsp"
    built = build_in_memory(bsp)
    manifest = built.files.manifest_bytes
    points = uniform_points(str(bsp), 2_000_000)
    r = lookup(built.arrays, points)
    path = tmp / "replay.trace.msgpack"
    sha = hashlib.sha256(manifest).hexdigest()
    path.write_bytes(encode_trace(sha, points, r.leaf, r.lit, r.cube, identity=identity_of(manifest)))
    whole, start, read = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        subprocess.run([str(Path(PY).parent / "leafcube"), "replay", str(bsp), str(path)], check=True,
                       capture_output=True)  # fmt: skip
        whole.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        subprocess.run([PY, "-c", "import leafcube.cli"], check=True)
        start.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        read_trace(path)
        read.append(time.perf_counter() - t0)
    return {
        "points": len(points),
        "trace_bytes": path.stat().st_size,
        "seconds": median(whole),
        "per_s": len(points) / median(whole),
        "import_cli_s": median(start),
        "read_trace_s": median(read),
    }


def own_output(path: Path) -> bool:
    """Whether ``--out`` may be written: a new file, or an earlier run's figures (a JSON object with this
    script's "base", "head" and "build_s" keys)."""
    if not path.exists():
        return True
    try:
        earlier = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(earlier, dict) and {"base", "head", "build_s"} <= earlier.keys()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the old code: a commit (e.g. the last landed one)")
    ap.add_argument("--out", type=Path, help="write the figures as JSON here too")
    ap.add_argument("--reps", type=int, default=9, help="repetitions of each timing (default 9)")
    ap.add_argument("--quick", action="store_true", help="3 repetitions, Node on 50,000 points, no replay")
    args = ap.parse_args()
    reps = 3 if args.quick else args.reps
    if args.out is not None and not own_output(args.out):
        raise SystemExit(f"side_by_side: --out {args.out} exists and is not this script's output; not replacing it")
    maps = sorted(MAPS.glob("*.bsp"))
    if not maps:
        raise SystemExit(f"side_by_side: no maps in {MAPS}")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    out: dict[str, Any] = {"base": args.base, "head": head.stdout.strip()}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        trees = {"old": unpack(args.base, tmp / "old"), "new": snapshot(tmp / "new")}
        for tree in trees.values():  # as an install would: no timed process compiles its package first
            compileall.compile_dir(str(tree / "pipeline" / "leafcube"), quiet=1)
        # Sizes, and each tree's sidecars for the Node timings.
        sizes: dict[str, dict[str, int]] = {}
        for bsp in maps:
            log(f"zstd sidecar of {bsp.stem}, old and new")
            sizes[bsp.stem] = {}
            for name, tree in trees.items():
                folder = tmp / name / "zst" / bsp.stem
                build(tree, bsp, folder, "--compress", "zstd")
                sizes[bsp.stem][name] = zstd_size(folder)
                sizes[bsp.stem]["bsp"] = bsp.stat().st_size
        out["sizes"] = sizes
        timed = [MAPS / f"{m}.bsp" for m in TIMED_MAPS]
        builds: dict[str, dict[str, list[float]]] = {m.stem: {"old": [], "new": []} for m in timed}
        for r in range(reps):
            log(f"whole-process builds, repetition {r + 1} of {reps}")
            for bsp in timed:
                for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                    builds[bsp.stem][name].append(build(trees[name], bsp, tmp / name / "raw" / bsp.stem))
        out["build_s"] = {m: {k: median(v) for k, v in t.items()} for m, t in builds.items()}
        log("Node clients, old and new")
        jobs = {
            "reps": reps,
            "points": 50_000 if args.quick else 200_000,
            "clients": {name: str(tree / "client" / "src" / "core.js") for name, tree in trees.items()},
            "maps": {m.stem: {name: str(tmp / name / "raw" / m.stem) for name in trees} for m in timed},
        }
        node = subprocess.run(["node", str(ROOT / "bench" / "side_by_side.mjs")], input=json.dumps(jobs),
                              capture_output=True, text=True, check=True)  # fmt: skip
        out["node_per_s"] = json.loads(node.stdout)
        py = python_lighting(trees, tmp, reps, 20_000 if args.quick else 50_000)
        out["python_lighting_s"] = {m: {n: {k: median(v) for k, v in t.items()} for n, t in by.items()}
                                    for m, by in py.items()}  # fmt: skip
        if not args.quick:
            log("whole-process replay, 2M points")
            out["replay"] = replay_goal(tmp, max(3, reps // 3))
    if args.out:
        args.out.write_text(json.dumps(out, indent=1) + "\n")  # checked before the run: see own_output
    print(render(out))
    return 0


def render(out: dict[str, Any]) -> str:
    lines = [f"old {out['base']} against new {out['head']} (medians, alternated)", ""]
    lines += ["| map | build old | build new | ratio |", "|---|---|---|---|"]
    for m, t in out["build_s"].items():
        lines.append(f"| {m} | {t['old'] * 1e3:.0f} ms | {t['new'] * 1e3:.0f} ms | {t['old'] / t['new']:.2f}x |")
    lines += ["", "| map | Node call | old | new | ratio |", "|---|---|---|---|---|"]
    for m, calls in out["node_per_s"].items():
        for call, v in calls.items():
            rates = f"{v['old'] / 1e6:.2f}M/s | {v['new'] / 1e6:.2f}M/s | {v['new'] / v['old']:.2f}x"
            lines.append(f"| {m} | {call} | {rates} |")
    if "python_lighting_s" in out:
        lines += ["", "| map | Python | old | new | ratio |", "|---|---|---|---|---|"]
        for m, by in out["python_lighting_s"].items():
            o, n = by["old"], by["new"]
            lines.append(f"| {m} | compute_lighting | {o['lighting'] * 1e3:.0f} ms | {n['lighting'] * 1e3:.0f} ms | "
                         f"{o['lighting'] / n['lighting']:.2f}x |")  # fmt: skip
            lines.append(f"| {m} | its rate / lookup's | {o['lookup'] / o['lighting']:.2f}x | "
                         f"{n['lookup'] / n['lighting']:.2f}x | |")  # fmt: skip
    ratios = {m: s["new"] / s["bsp"] for m, s in out["sizes"].items()}
    old = {m: s["old"] / s["bsp"] for m, s in out["sizes"].items()}
    lines += ["", f"zstd sidecar / BSP, median over {len(ratios)} maps: old {100 * median(list(old.values())):.2f}%, "
              f"new {100 * median(list(ratios.values())):.2f}%"]  # fmt: skip
    change = sorted((s["new"] / s["old"] - 1, m) for m, s in out["sizes"].items())
    lines.append("new/old sidecar size: median " f"{100 * median([c for c, _ in change]):+.0f}%, " + ", ".join(
        f"{m} {100 * c:+.0f}%" for c, m in change[:3]))  # fmt: skip
    if "replay" in out:
        rp = out["replay"]
        lines += ["", f"replay, whole process, 2000_csgo, {rp['points']:,} points ({rp['trace_bytes'] / 1e6:.0f} MB "
                  f"trace): {rp['seconds']:.2f} s = {rp['per_s'] / 1e6:.2f}M/s; `import leafcube.cli` "
                  f"{rp['import_cli_s']:.2f} s, reading the trace {rp['read_trace_s']:.2f} s"]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
