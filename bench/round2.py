"""Speed round 2 (issue 16): the rows `make bench` lacked, and the goals table of that issue.

- batch: whole-process `leafcube build <the shared maps> --out-root DIR --jobs 1` vs `--jobs 2`, alternated;
- scale: a batch of generated maps (1,000; 200 with --quick) with --jobs 1 and 2: maps per second and the
  peak RSS of the largest process of the command (the parent or a worker: workers are forks of it);
- replay_lit_open: compare() of a trace with world lighting against a cube-only one, on points inside the
  open (non-solid) leafs of cs_crackhouse, as the issue's goal row says.

run.py calls :func:`measure`; report.py renders :func:`goal_rows`.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent

_PEAK = (
    "import resource, subprocess, sys, time; t = time.perf_counter(); "
    "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode; "
    "t = time.perf_counter() - t; "
    "u = resource.getrusage(resource.RUSAGE_CHILDREN); print(rc, t, u.ru_maxrss, u.ru_utime + u.ru_stime)"
)


def _run(cmd: list[str]) -> tuple[int, float, int, float]:
    """(exit code, wall seconds, peak RSS in KiB of the largest process, CPU seconds of all its processes) of
    ``cmd``, in a fresh wrapper process."""
    out = subprocess.run([sys.executable, "-c", _PEAK, *cmd], capture_output=True, text=True, check=True)
    rc, seconds, rss, cpu = out.stdout.split()
    return int(rc), float(seconds), int(rss), float(cpu)


def _summary(values: list[float]) -> dict[str, float] | None:
    import statistics

    if not values:
        return None
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def bench_jobs(paths: list[Path], reps: int, label: str) -> dict[str, Any]:
    """`leafcube build PATHS --out-root DIR -q --jobs N` for N = 1, 2, alternated; each run into a fresh folder."""
    leafcube = str(Path(sys.executable).parent / "leafcube")
    times: dict[int, list[float]] = {1: [], 2: []}
    rss: dict[int, list[int]] = {1: [], 2: []}
    codes: dict[int, list[int]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    print(f"[bench] round2: {label}: {len(paths)} maps, --jobs 1 vs 2, {reps} reps", file=sys.stderr, flush=True)
    # bench/run.py (or this file's trial) ran compile_package() before any timing: no timed process compiles.
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(reps):
            for jobs in (1, 2) if r % 2 == 0 else (2, 1):
                root = Path(tmp) / f"site{jobs}_{r}"
                rc, seconds, peak, used = _run(
                    [leafcube, "build", *map(str, paths), "--out-root", str(root), "-q", "--jobs", str(jobs)]
                )
                times[jobs].append(seconds)
                rss[jobs].append(peak)
                codes[jobs].append(rc)
                cpu[jobs].append(used)
                shutil.rmtree(root, ignore_errors=True)
    speedups = [a / b for a, b in zip(times[1], times[2], strict=True)]
    return {
        "maps": len(paths),
        "reps": reps,
        "seconds": {str(j): _summary(t) for j, t in times.items()},
        "maps_per_s": {str(j): _summary([len(paths) / s for s in t]) for j, t in times.items()},
        "peak_rss_kib": {str(j): max(v) for j, v in rss.items()},
        "cpu_seconds": {str(j): _summary(v) for j, v in cpu.items()},
        "exit_codes": {str(j): v for j, v in codes.items()},
        "speedup_2_over_1": _summary(speedups),
    }


def generated_batch(count: int) -> list[Path]:
    """``count`` small generated maps (kd-tree, 64 tree leaves, seeds 0..count-1), cached in bench/.cache/batch/."""
    from bench import maps as genmaps

    folder = genmaps.CACHE / "batch"
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in range(count):
        m = genmaps.kd_map(64, seed=seed, log=False)
        link = folder / f"b{seed:04d}.bsp"  # distinct names in one --out-root
        if not link.exists():
            link.symlink_to(m.path)
        paths.append(link)
    return paths


def open_leaf_points(arrays: Any, points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(the open leafs, float64 [points, 3]): each point uniform in the box of an open leaf picked at random."""
    open_leaves = np.flatnonzero((arrays.leafContents & 1) == 0)
    bounds = arrays.leafBounds[open_leaves].astype(np.float64)
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(open_leaves), points)
    pts = bounds[pick, :3] + rng.random((points, 3)) * (bounds[pick, 3:] - bounds[pick, :3])
    return open_leaves, pts


def bench_replay_lit_open(path: str, points: int, reps: int) -> dict[str, Any]:
    """compare() of a lit trace vs a cube-only trace of the same points, all inside open leafs' boxes."""
    import hashlib

    from leafcube.build import build_in_memory
    from leafcube.reference.lighting import compute_lighting, style_values
    from leafcube.testing.trace import encode_trace
    from leafcube.verify.replay import compare
    from leafcube.verify.trace import TraceLighting, parse_trace

    b = build_in_memory(path)
    arrays = b.arrays
    open_leaves, pts = open_leaf_points(arrays, points)
    values = style_values(b.world.light_styles, 0.0)
    res = compute_lighting(arrays, pts, values)
    sha = hashlib.sha256(b.files.manifest_bytes).hexdigest()
    lighting = TraceLighting(res.lights, res.cube, np.zeros(points, dtype=np.int32), values[None, :])
    traces = {
        "cube": parse_trace(encode_trace(sha, pts, res.leaf, res.lit, res.ambient_cube, "1.1"), "cube"),
        "lit": parse_trace(
            encode_trace(sha, pts, res.leaf, res.lit, res.ambient_cube, "1.1", lighting=lighting), "lit"
        ),
    }
    candidates = float(res.candidates.mean())
    times: dict[str, list[float]] = {"cube": [], "lit": []}
    mismatches = {}
    for r in range(reps):
        for key in ("cube", "lit") if r % 2 == 0 else ("lit", "cube"):
            t0 = time.perf_counter()
            counts, _ = compare(arrays, traces[key])
            times[key].append(time.perf_counter() - t0)
            mismatches[key] = sum(counts.values())
    return {
        "points": points,
        "candidates_per_point": candidates,
        "open_leaves": len(open_leaves),
        "per_s": {k: _summary([points / t for t in v]) for k, v in times.items()},
        "mismatches": mismatches,
    }


def measure(shared: list[Path], crackhouse: str | None, quick: bool) -> dict[str, Any]:
    """Every round-2 row; each part fails alone (its error recorded)."""
    import traceback

    out: dict[str, Any] = {"errors": {}}
    parts = {
        "batch": lambda: bench_jobs(shared, 3 if quick else 5, "shared maps"),
        "scale": lambda: bench_jobs(generated_batch(200 if quick else 1000), 1 if quick else 3, "generated maps"),
        "replay_lit_open": lambda: (
            bench_replay_lit_open(crackhouse, 20_000 if quick else 50_000, 2 if quick else 3)
            if crackhouse
            else {"error": "cs_crackhouse not among the shared maps"}
        ),
    }
    for key, fn in parts.items():
        try:
            out[key] = fn()
        except Exception:  # a part failing is reported, the others still run
            out["errors"][key] = traceback.format_exc()
            print(f"[bench] round2: part {key} failed:\n{out['errors'][key]}", file=sys.stderr, flush=True)
    return out


# --- the report -----------------------------------------------------------------------------------


def _m(s: dict[str, float] | None) -> float | None:
    return None if not s else s.get("median")


def goal_rows(r: dict[str, Any]) -> list[list[str]]:
    """The goals table of issue 16, from a results.json: measured, verdict, and why."""
    rows: list[list[str]] = []
    shared = [m["name"] for m in r.get("maps", []) if m["kind"] == "shared"]
    by_size = sorted((m for m in r.get("maps", []) if m["kind"] == "shared"), key=lambda m: m["size"])
    median_map = by_size[len(by_size) // 2]["name"] if by_size else None
    r2 = r.get("round2", {})

    def verdict(value: float | None, goal: float, higher: bool = True) -> str:
        if value is None:
            return "not measured"
        ok = value >= goal if higher else value <= goal
        return "met" if ok else f"missed by {goal / value:.2f}×" if higher else f"missed by {value / goal:.2f}×"

    # replay, cube only, whole process
    replayed = r.get("replay", {}).get(median_map or "", {})
    cli = replayed.get("cli", {})
    rate = _m(cli.get("per_s"))
    rows.append(
        [
            f"`leafcube replay` of cube lookups (whole process, {median_map}, {replayed.get('points', 0):,} random "
            "points: the bench's trace, not the goal's 2M)",
            "≥ 1M lookups/s",
            f"{rate / 1e6:.2f}M/s" if rate else "not measured",
            verdict(rate, 1e6),
            _why_replay(replayed)
            + "The walk starts most points below the root, at the node a grid cell's box first straddles (the plane "
            "test is monotonic in each coordinate, so a box's corners bound it: exact); the cubes are summed leaf by "
            "leaf in channel-major [18, n] blocks on the cores' threads, sample by sample as the spec orders; the "
            "trace is read without copying its arrays. The compare itself is the spec's arithmetic, ~16 samples a "
            "point on this map, 18 float64 products and sums per sample",
        ]
    )
    lit = r2.get("replay_lit_open", {})
    lr = _m(lit.get("per_s", {}).get("lit"))
    rows.append(
        [
            "replay with world lighting, cs_crackhouse, points in open leafs",
            "≥ 250k lookups/s",
            f"{lr / 1e3:.1f}k/s ({lit.get('candidates_per_point', 0):.0f} candidates a point; cube-only "
            f"{(_m(lit.get('per_s', {}).get('cube')) or 0) / 1e3:.0f}k/s)"
            if lr
            else "not measured",
            verdict(lr, 250e3),
            "cs_crackhouse's lights have no radius (they reach everywhere), so no exact culling applies. Now: "
            "[candidates, points] passes (small groups of points with similar lists merged, a light outside a "
            "point's list masked off), each light kind's terms on its own rows, the top four by four argmax rounds "
            "(ties to the lower index), the fold's products made at once with t and c zeroed where the spec adds "
            "nothing (exact: the sum is never -0) and added light by light, passes on the cores' threads. "
            + _per_candidate(lr, _m(lit.get("per_s", {}).get("cube")), lit.get("candidates_per_point"), 250e3),
        ]
    )
    client = r.get("lighting", {}).get("client", {}).get("maps", {})
    rates = {n: _m(client.get(n, {}).get("sets", {}).get("uniform", {}).get("lightingPerS")) for n in shared}
    rates = {n: v for n, v in rates.items() if v}
    med_rate = float(np.median(list(rates.values()))) if rates else None
    crack = rates.get("cs_crackhouse")
    rows.append(
        [
            "Node `computeLighting`, median shared map / cs_crackhouse",
            "≥ 2M/s / ≥ 1M/s",
            (f"median {med_rate / 1e6:.2f}M/s / {crack / 1e6:.2f}M/s" if med_rate and crack else "not measured"),
            f"{verdict(med_rate, 2e6)} / {verdict(crack, 1e6)}",
            "exact culling (per (leaf, lit) lists made lazily from the existing arrays: the two gates, radius spheres "
            "missing the leaf box, surface lights and narrow spots with the box behind them); this round (bit-"
            "identical): one candidate array, list entries packed with type, style and a quadratic-only flag, a "
            "surface or spot light surely outside its cut skipped before its divisions, the top four ranked in "
            "locals and the fold summed in 18 locals. " + _node_ceilings(client, shared),
        ]
    )
    py = r.get("lighting", {}).get("python", {}).get(median_map or "", {})
    ratio = _m(py.get("lighting_over_lookup"))
    rows.append(
        [
            f"Python `compute_lighting` vs the cube-only rate ({median_map})",
            "≥ 0.5×",
            f"{ratio:.2f}×" if ratio else "not measured",
            verdict(ratio, 0.5),
            "points are grouped by their culled list and small groups merged into passes; lights at style value 0 "
            "leave the lists (never candidates); per pass the spec's terms over [candidates, points] arrays, the rows "
            "of each light kind doing its steps, the fold only over the lights some point folds; the lists are made "
            "for every (leaf, lit) key at once. The lookup it is compared with got faster too (the walk's grid, "
            "threaded cube sums), so the ratio moves less than either",
        ]
    )
    for key, label in (("batch", "the 17 shared maps"), ("scale", "generated maps")):
        b = r2.get(key, {})
        sp = _m(b.get("speedup_2_over_1"))
        mps = b.get("maps_per_s", {})
        peak = b.get("peak_rss_kib", {})
        rows.append(
            [
                f"`leafcube build ... --jobs 2` vs `--jobs 1`, {label} ({b.get('maps', '?')} maps, whole process)",
                "≥ 1.6×" if key == "batch" else "maps/s and peak memory",
                (
                    f"{sp:.2f}× (the median of {b.get('reps', '?')} paired repetitions' ratios, range "
                    f"{_lo_hi(b.get('speedup_2_over_1'))}; medians apart {(_m(mps.get('1')) or 0):.0f} vs "
                    f"{(_m(mps.get('2')) or 0):.0f} maps/s; peak RSS {peak.get('1', 0) / 1024:.0f} / "
                    f"{peak.get('2', 0) / 1024:.0f} MiB)"
                )
                if sp
                else "not measured",
                verdict(sp, 1.6) if key == "batch" else "measured",
                _why_jobs(b, r),
            ]
        )
    rows.extend(_build_and_size_rows(r))
    from bench.report import first_answer_verdict  # the browser row, from the same run's first_answer section

    browser = first_answer_verdict(r)
    rows.append(
        [
            "browser: first computeLighting answer, pcollab (bench/first_answer)",
            "no slower than a lazy BSP reader, warm and cold",
            *(browser if browser is not None else ("not measured in this run", "not measured", _not_run(r))),
        ]
    )
    return rows


def _lo_hi(summary: Any) -> str:
    """'min–max' of a summary dict, two decimals."""
    if not isinstance(summary, dict) or "min" not in summary:
        return "?"
    return f"{summary['min']:.2f}–{summary['max']:.2f}×"


def _not_run(r: dict[str, Any]) -> str:
    """Why the browser row has no figure: the first_answer section's own error, the line that names the cause."""
    fa = r.get("first_answer") or {}
    text = str(fa.get("error") or fa.get("skipped") or "the section did not run")
    lines = [x.strip() for x in text.splitlines() if x.strip()]
    cause = next((x for x in lines if "Error" in x or "missing" in x or "exist" in x), lines[0] if lines else text)
    return cause[:300]


# This round's changes to the build, said once for the three rows that restate the first goals table's
# figures (bench/report.py goals: the same numbers, from the same run).
_ROUND2_BUILD = {
    "in-process build ≥ 10× faster than srctools": (
        "in-process build vs srctools, median map",
        "this round: the BSP opened once per build (the world, then the props through it), the solid tree for "
        "the props' fallback made only when a prop needs it, the entity lump parsed as latin-1 text, the lump "
        "directory and the tree walk by one tolist() each, a PVS decoded whole. The source sha256 in a thread "
        "beside the parse was tried by hand and was slower on this 2-core machine (the thread waits for a core, then "
        "for the GIL); that trial is not kept, so it gives no figure here. What remains: ",
    ),
    "in-process build no slower than sourcepp (typed API)": (
        "in-process build vs sourcepp's typed API, median map",
        "the same changes; what remains: ",
    ),
    "compressed sidecar": (
        "sidecar (manifest and buffer, zstd) / BSP, median map",
        "`bench/side_by_side.py --base REV` gives each map's size before and after this round; ",
    ),
}


def _build_and_size_rows(r: dict[str, Any]) -> list[list[str]]:
    """The in-process build and size goals of issue 16: the first goals table's rows (same run), restated
    with what this round changed."""
    from bench.report import goals

    try:
        first, _ = goals(r)
    except (KeyError, TypeError, ZeroDivisionError):
        first = []
    rows = []
    for prefix, (label, changed) in _ROUND2_BUILD.items():
        row = next((x for x in first if x[0].startswith(prefix)), None)
        if row is None:
            rows.append([label, "", "not measured in this run", "not measured", ""])
            continue
        _, target, measured, verdict, why = row
        rows.append([label, target, measured, verdict, changed + why])
    return rows


def _why_replay(replayed: dict[str, Any]) -> str:
    """Where the whole-process replay's time goes, from its own row: the in-process compare and the rest."""
    cli = replayed.get("cli", {})
    whole, compare = _m(cli.get("seconds")), _m(replayed.get("compare_s"))
    points = replayed.get("points", 0)
    if not whole or not compare or not points:
        return ""
    return (
        f"Of the whole process's {whole:.2f} s for {points:,} points the compare in-process is {compare:.2f} s "
        f"({points / compare / 1e6:.2f}M/s: the first goals table's verifier row); the other {whole - compare:.2f} s "
        f"are start-up (Python, numpy, leafcube), reading the {cli.get('trace_bytes', 0) / 1e6:.0f} MB msgpack trace "
        "and building the sidecar from the BSP once, which 1M/s leaves 1 s for in all. "
    )


def _why_jobs(b: dict[str, Any], r: dict[str, Any]) -> str:
    """The reason of a --jobs row, from the run's own numbers: how much of each wall time was CPU, and the
    one start-up (``import leafcube.build`` in a fresh process) against the maps' in-process builds."""
    wall = {j: _m(b.get("seconds", {}).get(j)) or 0.0 for j in ("1", "2")}
    cpu = {j: _m(b.get("cpu_seconds", {}).get(j)) or 0.0 for j in ("1", "2")}
    if not wall["1"] or not wall["2"]:
        return "not measured"
    at = r.get("round2", {}).get("measured_at")
    load = f"load average {at.split('load average ')[-1].rstrip(')')}" if at else "load average: the run's, above"
    busy = (
        f"1 job: {cpu['1']:.2f} s of CPU in {wall['1']:.2f} s; 2 jobs: {cpu['2']:.2f} s of CPU in {wall['2']:.2f} s, "
        f"i.e. {cpu['2'] / wall['2']:.2f} CPUs busy of 2 ({load}). "
    )
    from bench.report import PIPELINE_KEY

    start = _m(r.get("process", {}).get("baseline", {}).get(PIPELINE_KEY))
    maps = int(b.get("maps", 0) or 0)
    if maps >= 100:
        return busy + (
            f"With {maps} maps the one start-up (`import leafcube.build` in a fresh process: "
            + (f"{start:.2f} s" if start else "not measured")
            + ") is a small part and the builds run side by side; what 2 jobs do not gain is the parent's share "
            "(forking, reading each outcome, the progress lines in order) and the machine's other work"
        )
    shared = [m["name"] for m in r.get("maps", []) if m["kind"] == "shared"]
    builds = [_m(r.get("inprocess", {}).get(n, {}).get("leafcube", {}).get("build")) for n in shared]
    work = sum(builds) if builds and all(builds) else None
    if not start or not work:
        return busy + "The start-up and the builds' own times were not both measured in this run"
    return busy + (
        f"Before any map the process starts Python, numpy and leafcube once (`import leafcube.build` in a fresh "
        f"process: S = {start:.2f} s), the same with 1 or 2 jobs; the {len(builds)} maps' in-process builds take "
        f"W = {work:.2f} s together and only they run in parallel, so 2 jobs gain at most (S + W) / (S + W / 2) = "
        f"{(start + work) / (start + work / 2):.2f}x here: 1.6x needs W at least 3x S. The workers are forked "
        "(one fork and two pipes each, no process-pool imports or threads)"
    )


def _candidate_cost(
    rate: float | None, cube: float | None, candidates: float | None, goal: float
) -> tuple[float, float] | None:
    """(seconds each candidate light costs at ``rate`` lookups/s beyond the cube-only ``cube`` rate, the
    seconds ``goal`` lookups/s would leave it); None when a figure is missing."""
    if not rate or not cube or not candidates:
        return None
    return (1 / rate - 1 / cube) / candidates, (1 / goal - 1 / cube) / candidates


def _per_candidate(rate: float | None, cube: float | None, candidates: float | None, goal: float) -> str:
    """The lit replay's per-candidate cost and what ``goal`` would leave it, from the run's own figures."""
    cost = _candidate_cost(rate, cube, candidates, goal)
    if cost is None or cost[1] <= 0:
        return ""
    spent, allowed = cost
    return (
        f"Measured here: {spent * 1e9:.0f} ns of wall time per candidate ({candidates:.0f} a point) beyond the "
        f"cube-only replay; {goal / 1e3:.0f}k/s would leave {allowed * 1e9:.0f} ns"
    )


def _node_ceilings(client: dict[str, Any], shared: list[str]) -> str:
    """The Node row's limits from the same run's lighting section: the walk and the cube alone (cubePerS on
    the same points), and what a candidate light costs on cs_crackhouse."""
    uniform = {n: client.get(n, {}).get("sets", {}).get("uniform", {}) for n in shared}
    cubes = [_m(u.get("cubePerS")) for u in uniform.values() if u.get("cubePerS")]
    text = ""
    if cubes:
        text += (
            f"The walk and the cube alone run at a median {float(np.median(cubes)) / 1e6:.2f}M/s on the same points: "
            "the ceiling before any light. "
        )
    crack = uniform.get("cs_crackhouse", {})
    cands = crack.get("candidatesPerCall")
    cost = _candidate_cost(_m(crack.get("lightingPerS")), _m(crack.get("cubePerS")), cands, 1e6)
    if cost is not None:
        spent, allowed = cost
        text += (
            f"cs_crackhouse's lights have no radius and face every leaf: {cands:.0f} candidates a call, "
            f"{spent * 1e9:.1f} ns each (a sqrt and four divisions among them, as the spec requires); 1M/s would "
            f"leave {allowed * 1e9:.1f} ns"
        )
    return text


def render_rows(r: dict[str, Any]) -> list[str]:
    rows = goal_rows(r)
    lines = ["## Goals of speed round 2 (issue 16)", ""]
    at = r.get("round2", {}).get("measured_at")
    if at:
        lines += [f"The batch rows were measured again on their own at {at} (to record CPU time beside wall time).", ""]
    lines += ["| goal | target | measured | verdict | why |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    errors = r.get("round2", {}).get("errors", {})
    if errors:
        lines += ["", "Parts that failed: " + ", ".join(errors) + " (tracebacks in results.json)."]
    return [*lines, ""]


if __name__ == "__main__":  # a trial: python -m bench.round2 (quick) and print the rows
    sys.path.insert(0, str(ROOT))
    from bench.tools import compile_package

    compile_package()
    maps = sorted((ROOT.parent / "shared" / "maps").glob("*.bsp"))
    crack = next((str(p) for p in maps if p.stem == "cs_crackhouse"), None)
    print(json.dumps(measure(maps, crack, quick=True), indent=1, default=float))
