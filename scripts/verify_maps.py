"""``make verify``: every shared map through the whole loop, one summary table at the end.

For each map: build the sidecar, run the JS client (client/bin/trace.mjs --lighting, styles at
1.25 s) on 100k random points in the world bounds plus every entity origin, and replay the trace
against the BSP: leaf, lit, cube, local lights and folded cube. The sidecar column says whether
replay identified the trace's sidecar (by content, trace 1.2) as this BSP's. Exit 1 on any
mismatch or failed step; maps leafcube does not read (v25) are listed as refused.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from leafcube.bsp.world import read_entity_origins
from leafcube.build import build
from leafcube.errors import LeafcubeError, UnsupportedBspError
from leafcube.verify.replay import replay
from leafcube.verify.trace import read_trace

ROOT = Path(__file__).resolve().parent.parent


def verify_map(bsp: Path, out: Path, points_per_map: int) -> dict[str, object]:
    t0 = time.perf_counter()
    result = build(bsp, out / bsp.stem, compression="zstd")
    world = result.world
    rng = np.random.default_rng(0)
    points = np.concatenate(
        [
            rng.uniform(world.world_mins, world.world_maxs, (points_per_map, 3)),
            read_entity_origins(bsp),
        ]
    )
    points_file, trace_file = out / f"{bsp.stem}.points.f64", out / f"{bsp.stem}.trace.msgpack"
    points.astype("<f8").tofile(points_file)
    run = subprocess.run(
        [
            "node",
            str(ROOT / "client" / "bin" / "trace.mjs"),
            str(out / bsp.stem),
            str(points_file),
            "-o",
            str(trace_file),
            "--lighting",
            "--time",
            "1.25",
        ],
        capture_output=True,
        text=True,
    )
    if run.returncode != 0:
        return {"map": bsp.name, "status": "client failed", "detail": run.stderr.strip().splitlines()[-1:]}
    trace = read_trace(trace_file)
    report = replay(bsp, trace)
    return {
        "map": bsp.name,
        "status": "ok" if report.ok else "MISMATCH",
        "flavour": world.flavour or "unlit",
        "lookups": report.lookups,
        "litLookups": int(trace.lit.sum()),
        "localLights": int((trace.lighting.lights >= 0).sum()) if trace.lighting is not None else 0,
        **report.counts,
        "sidecar": report.sidecar["status"],
        "seconds": time.perf_counter() - t0,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=Path, default=ROOT.parent / "shared" / "maps")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "verify")
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument(
        "--map", action="append", default=[], metavar="NAME", help="only this map (file name or stem); repeatable"
    )
    args = parser.parse_args()
    maps = sorted(args.maps.glob("*.bsp")) + sorted(args.maps.glob("edge/*.bsp"))
    if args.map:
        maps = [m for m in maps if m.name in args.map or m.stem in args.map]
    if not maps:
        named = f" named {', '.join(args.map)}" if args.map else ""
        print(f"verify: no maps in {args.maps}{named}", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for n, bsp in enumerate(maps, 1):
        try:
            row = verify_map(bsp, args.out, args.points)
        except UnsupportedBspError as exc:
            row = {"map": bsp.name, "status": "refused", "detail": str(exc)}
        except LeafcubeError as exc:
            row = {"map": bsp.name, "status": "FAILED", "detail": str(exc)}
        print(f"[{n}/{len(maps)}] {bsp.name}: {row['status']}", file=sys.stderr)
        rows.append(row)
    header = (
        f"{'map':<30} {'status':<8} {'flavour':<7} {'lookups':>8} {'lit':>8} "
        f"{'locals':>8} {'leaf':>5} {'lit':>4} {'borrow':>6} {'cube':>5} {'lights':>6} {'fold':>5} {'sidecar':<9} "
        f"{'s':>5}"
    )
    print("\n" + " " * 66 + "mismatches by stage")
    print(header)
    print("-" * len(header))
    for r in rows:
        if "lookups" in r:
            print(
                f"{r['map']:<30} {r['status']:<8} {r['flavour']:<7} {r['lookups']:>8,} {r['litLookups']:>8,} "
                f"{r['localLights']:>8,} {r['leaf']:>5} {r['lit']:>4} {r['borrowed leaf']:>6} {r['cube']:>5} "
                f"{r['lights']:>6} {r['folded cube']:>5} {r['sidecar']:<9} {r['seconds']:>5.1f}"
            )
        else:
            print(f"{r['map']:<30} {r['status']:<8} {r.get('detail', '')}")
    bad = [r for r in rows if r["status"] not in ("ok", "refused")]
    print(f"{len(rows) - len(bad)} of {len(rows)} maps verified or refused as unsupported; {len(bad)} failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
