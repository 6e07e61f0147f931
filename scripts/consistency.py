#!/usr/bin/env python3
"""`make consistency`: how well each shared map's ambient cubes agree with its lightmaps (leafcube.preview.consistency).

Prints a Markdown table (Spearman's rank correlation per map, overall and per cube face) on stdout, progress on
stderr. With --output FILE (make consistency: bench/consistency.md) the table, what it measures and what was found
are also written to FILE, a Markdown file of their own (atomically, replacing it whole), which bench/results.md
links to: `make bench` rewrites results.md and never this file, and this script never touches results.md.

    .venv/bin/python scripts/consistency.py [MAPS_DIR] [--output bench/consistency.md] [--samples 200] [--rays 64]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from leafcube.errors import LeafcubeError
from leafcube.preview.consistency import Consistency, check_map, format_table

ROOT = Path(__file__).resolve().parent.parent
HEADING = "# Consistency: ambient cubes against the lightmaps"
ABOUT = (
    "Spearman's rank correlation, over up to SAMPLES ambient samples a map (the build's flavour), between each cube "
    "face's luminance and the cosine-weighted mean of the reflectivity-weighted lightmap brightness of the faces hit "
    "by RAYS rays from the sample (`make consistency`, scripts/consistency.py; leafcube.preview.consistency). "
    '1 = the cubes rank as the walls they face; a diagnostic, not a test. "rays escaping": rays that hit no drawn '
    "face (sky, brush entities and props, which the preview leaves out, or leaks)."
)


FINDINGS = """Where they disagree (looked into on 2026-12-22, with the table above):

- rc_deathmatch1: 99% of the rays hit nothing drawn, so nothing can be correlated. 86 of the world's 167 faces
  are sky and 44 NOLIGHT; its 202 brush-entity faces are nearly all triggers (`leafcube preview --entities` adds 4
  faces from 30 entities). Its cubes are one per leaf (per-leaf layout), taken at the leaf centres here, and most
  of those leaves are open space bounded by sky. Not investigated further.
- sdk_vehicles (+0.25), fy_iceworld_cssource (+0.36), generic_test_gmod (71% of rays escaping): outdoor maps, most
  rays reach the sky, whose light the preview does not model (sky faces are left out). The faces that look at the
  sky agree least (+Z: -0.07 fy_iceworld, +0.21 sdk_vehicles); those that look at terrain better (sdk_vehicles +X
  +0.81).
- mp_coop_community_hub: up and down agree (+0.83, +0.81), the four horizontal faces do not (+0.04..+0.11). Not
  explained; the likely cause (unverified) is what VRAD saw and the preview leaves out: the room's props and brush
  entities.
- A first run put the old layouts' one cube per leaf at the leaf's corner (its quantised position 0, 0, 0 means
  nothing) and counted solid leaves' cubes: aim_ag_texture_city read +0.50, cs_crackhouse +0.69. Leaf centres and
  open leaves only give +0.89 and +0.92.
- The sample map with walls lit by its own cubes (leafcube.testing.faces) agrees at about +0.9 and falls when its
  lightmaps are scrambled (tests/preview/test_consistency.py): the measure can tell agreement from none.
"""


def render(table: str, samples: int, rays: int) -> str:
    """The whole --output file: HEADING, what is measured (with these SAMPLES and RAYS), the table, the findings."""
    about = ABOUT.replace("SAMPLES", str(samples)).replace("RAYS", str(rays))
    return f"{HEADING}\n\n{about}\n\n{table}\n\n{FINDINGS}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="?", type=Path, default=ROOT.parent / "shared" / "maps")
    parser.add_argument(
        "-o", "--output", type=Path, default=None, help="also write the table and findings to this Markdown file"
    )
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--rays", type=int, default=64)
    args = parser.parse_args(argv)
    paths = sorted(args.maps.glob("*.bsp"))
    if not paths:
        print(f"consistency: no .bsp files in {args.maps}", file=sys.stderr)
        return 2
    results: list[Consistency] = []
    for n, path in enumerate(paths, 1):
        t0 = time.perf_counter()
        try:
            r = check_map(path, max_samples=args.samples, rays=args.rays)
        except LeafcubeError as exc:
            print(f"[{n}/{len(paths)}] {path.name}: skipped: {exc}", file=sys.stderr)
            continue
        results.append(r)
        print(
            f"[{n}/{len(paths)}] {path.name}: Spearman {r.spearman:+.2f} {time.perf_counter() - t0:.1f}s",
            file=sys.stderr,
        )
    table = format_table(results)
    print(table)
    if args.output is not None:
        tmp = args.output.with_name(f".{args.output.name}.tmp")
        tmp.write_text(render(table, args.samples, args.rays))
        tmp.replace(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
