"""The ``leafcube preview`` command (registered by :mod:`leafcube.cli`): parsing and printing only."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from leafcube.bsp.world import FLAVOUR_CHOICES
from leafcube.preview.glb import SCALE_CHOICES


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "preview",
        help="the world's faces with their lightmaps as a glTF binary (.glb)",
        description="Write the world model's faces and displacements, triangulated, with normals and "
        "per-vertex lightmap colour (style 0, bilinear, linear light c * 2^e / 255), as a glTF 2.0 binary "
        "in three.js axes (x, z, -y). Sky and tool faces (sky, 2-D sky, nodraw, trigger, hint, skip) and "
        "brush entities (unless --entities) are left out. A map without lightmaps gives grey geometry with a "
        "warning. Not part of the sidecar.",
        epilog="OUT is written atomically; an existing OUT is replaced only when it is a GLB "
        "(anything else, a folder or the map itself is refused, exit 2).",
    )
    p.add_argument("bsp", type=Path, help="a compiled Source map, VBSP v19-21")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="the .glb to write")
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default="auto",
        help="lightmaps of the flavour build would choose (auto, default) or hdr / ldr",
    )
    p.add_argument(
        "--scale",
        choices=SCALE_CHOICES,
        default="metres",
        help="units: metres (default; 1 Source unit = 0.0254 m, the client's SOURCE_UNITS_PER_METRE) or source",
    )
    p.add_argument(
        "--entities",
        action="store_true",
        help="also draw the brush entities' faces (func_door, func_brush, ...: models *1.. placed at their "
        "entity's origin and angles), by the same rule",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress line")


def run(args: argparse.Namespace) -> int:
    from leafcube.preview.build import write_preview

    t0 = time.perf_counter()
    result = write_preview(args.bsp, args.output, flavour=args.flavour, scale=args.scale, entities=args.entities)
    for warning in result.warnings:
        print(f"leafcube: warning: {warning}", file=sys.stderr)
    if not args.quiet:
        m = result.mesh
        print(
            f"{args.bsp.name} -> {args.output} ({result.flavour or 'grey, no lightmaps'}, {m.brush_faces} faces, "
            f"{m.displacements} displacements{f', {m.entities} brush entities' if m.entities else ''}, "
            f"{len(m.triangles):,} triangles, {len(result.glb):,} bytes) "
            f"{time.perf_counter() - t0:.2f}s",
            file=sys.stderr,
        )
    return 0
