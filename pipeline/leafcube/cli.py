"""The ``leafcube`` command line: the only place that prints or exits.

Every LeafcubeError ends as one line on stderr and exit code 2; a batch goes on past a bad map
and exits 1 when any map failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from leafcube import __version__
from leafcube.bsp.world import FLAVOUR_CHOICES
from leafcube.errors import LeafcubeError
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL

if TYPE_CHECKING:
    from leafcube.build import BuildResult

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def _err(message: str) -> None:
    print(f"leafcube: {message}", file=sys.stderr)


def _add_build(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "build",
        help="turn BSP maps into sidecars",
        description="Build the sidecar (manifest.json + arrays) of one or more BSP maps.",
        epilog="One map: leafcube build MAP.bsp -o DIR. Many: leafcube build A.bsp B.bsp --out-root DIR "
        "(writes DIR/<map name>/).",
    )
    p.add_argument("bsp", nargs="+", type=Path, help="compiled Source map(s), VBSP v19-21")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("-o", "--output", type=Path, help="the sidecar folder (one map only)")
    where.add_argument("--out-root", type=Path, help="write each map's sidecar to OUT_ROOT/<map name>/")
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default="auto",
        help="ambient lighting to build: auto (default: HDR if compiled, else LDR), hdr or ldr",
    )
    p.add_argument(
        "--compress",
        choices=("none", "zstd"),
        default="none",
        help="store the arrays as one zstd frame (decoded in JS by the client); default none",
    )
    p.add_argument("--zstd-level", type=int, default=DEFAULT_ZSTD_LEVEL, help=f"default {DEFAULT_ZSTD_LEVEL}")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 when an existing sidecar differs from a fresh build",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def _build_one(bsp: Path, out: Path, args: argparse.Namespace) -> tuple[BuildResult, str, list[str]]:
    """Build (or with --check, compare) one map: the result, a status line and any staleness found."""
    from leafcube.build import build, check

    options = {"flavour": args.flavour, "compression": args.compress, "zstd_level": args.zstd_level}
    if args.check:
        result, problems = check(bsp, out, **options)
        return result, "up to date" if not problems else "stale", problems
    result = build(bsp, out, **options)
    m = result.files.manifest
    status = (
        f"{m.lighting.flavour or 'unlit'}, {m.counts['nodes']} nodes, {m.counts['leafs']} leafs, "
        f"{m.counts['samples']} samples, {m.buffer.stored_byte_length:,} bytes"
    )
    return result, status, []


def _cmd_build(args: argparse.Namespace) -> int:
    maps: list[Path] = args.bsp
    if args.output is not None and len(maps) > 1:
        _err("build: -o takes one map; use --out-root DIR for several")
        return EXIT_USAGE
    failures: list[tuple[Path, str]] = []
    errors = 0  # failures that are errors (exit 2 for one map), not stale sidecars (exit 1)
    total = len(maps)
    start = time.perf_counter()
    for n, bsp in enumerate(maps, 1):
        out = args.output if args.output is not None else args.out_root / bsp.stem
        t0 = time.perf_counter()
        try:
            result, status, problems = _build_one(bsp, out, args)
        except LeafcubeError as exc:
            failures.append((bsp, str(exc)))
            errors += 1
            if not args.quiet or total == 1:
                print(f"[{n}/{total}] FAILED {exc}" if total > 1 else f"leafcube: {exc}", file=sys.stderr)
            continue
        for warning in result.warnings:
            print(f"leafcube: warning: {warning}", file=sys.stderr)
        if problems:
            failures.append((bsp, "stale sidecar: " + "; ".join(problems)))
            print(f"leafcube: {bsp.name}: stale sidecar: " + "; ".join(problems), file=sys.stderr)
        elif not args.quiet:
            print(f"[{n}/{total}] {bsp.name} -> {out} ({status}) {time.perf_counter() - t0:.2f}s", file=sys.stderr)
    if total > 1:
        verb = "checked" if args.check else "built"
        print(
            f"{verb} {total - len(failures)} of {total} maps in {time.perf_counter() - start:.1f}s"
            + (f"; {len(failures)} failed:" if failures else ""),
            file=sys.stderr,
        )
        for bsp, reason in failures:
            print(f"  {bsp}: {reason}", file=sys.stderr)
    if total == 1 and errors:
        return EXIT_USAGE
    return EXIT_FAILED if failures else EXIT_OK


def _cmd_lookup(args: argparse.Namespace) -> int:
    from leafcube.reference.lighting import compute_lighting, parse_style_setting, style_values
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.read import read_sidecar

    sidecar = read_sidecar(args.sidecar)
    try:
        points = np.load(args.points, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise LeafcubeError(f"{args.points}: cannot read a .npy array: {exc}") from None
    if points.ndim != 2 or points.shape[1] != 3 or not np.issubdtype(points.dtype, np.number):
        raise LeafcubeError(
            f"{args.points}: expected an (N, 3) numeric array, found {points.dtype} {points.shape}"
        )
    result = lookup(sidecar.arrays, points.astype(np.float64))
    out: dict[str, np.ndarray] = {
        "leaf": result.leaf.astype(np.int32),
        "lit": result.lit,
        "cube": result.cube.astype(np.float32),
    }
    lights_note = ""
    if "lightParams" in sidecar.manifest.arrays:  # a 1.0 sidecar: the cube alone, as it was written
        values = style_values(sidecar.manifest.light_styles, args.time)
        for text in args.style:
            style, value = parse_style_setting(text, args.time)
            values[style] = value
        lit = compute_lighting(sidecar.arrays, points.astype(np.float64), values)
        out.update(lights=lit.lights, scores=lit.scores, litCube=lit.cube)
        lights_note = f", {int((lit.lights >= 0).sum()):,} local lights"
    args.output.parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.output, **out)  # type: ignore[arg-type]  # numpy's stub types **kwds as allow_pickle
    print(f"{len(points):,} lookups: {int(result.lit.sum()):,} lit{lights_note}, -> {args.output}", file=sys.stderr)
    return EXIT_OK


def _cmd_inspect(args: argparse.Namespace) -> int:
    from leafcube.inspect import format_summary, inspect_path

    info = inspect_path(args.path)
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    return EXIT_OK


def _cmd_sample(args: argparse.Namespace) -> int:
    from leafcube.testing.sample import SAMPLE_MAP_NAME, sample_map_bytes

    out: Path = args.output if args.output is not None else Path(SAMPLE_MAP_NAME)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = sample_map_bytes()
    if not (out.is_file() and out.read_bytes() == data):  # keep the mtime for make when unchanged
        out.write_bytes(data)
    print(f"sample map: {out} ({len(data):,} bytes)", file=sys.stderr)
    return EXIT_OK


def _cmd_replay(args: argparse.Namespace) -> int:
    from leafcube.verify.replay import format_report, replay
    from leafcube.verify.trace import read_trace

    report = replay(args.bsp, read_trace(args.trace), flavour=args.flavour, limit=args.show)
    print(json.dumps(report.to_dict(), indent=2) if args.json else format_report(report))
    return EXIT_OK if report.ok else EXIT_FAILED


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="leafcube",
        description="Flatten Source-engine BSP trees and leaf ambient cubes into web-ready sidecars.",
    )
    parser.add_argument("--version", action="version", version=f"leafcube {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_build(sub)
    p = sub.add_parser(
        "lookup",
        help="leaf, lit flag and ambient cube for points, from a sidecar",
        description="Look points up in a sidecar. POINTS.npy: (N, 3) float64, Source units. "
        "OUT.npz: leaf (N,) int32, lit (N,) bool, cube (N, 6, 3) float32 linear RGB, "
        "faces +X -X +Y -Y +Z -Z (zeros where unlit). With a format 1.1 sidecar also world lights: "
        "lights (N, 4) int32 local-light indices by rank (-1: none), scores (N, 4) float64 and "
        "litCube (N, 6, 3) float32, the cube with every other light folded in.",
    )
    p.add_argument("sidecar", type=Path, help="a sidecar folder")
    p.add_argument("points", type=Path, help="POINTS.npy")
    p.add_argument("-o", "--output", type=Path, required=True, help="OUT.npz")
    p.add_argument(
        "--time", type=float, default=0.0, help="seconds since the map started, for animated light styles (default 0)"
    )
    p.add_argument(
        "--style",
        action="append",
        default=[],
        metavar="STYLE=PATTERN|VALUE",
        help="set a light style: a pattern of a..z at --time, or a value (e.g. 32=a switches style 32 off); repeatable",
    )
    p = sub.add_parser(
        "inspect",
        help="summary of a BSP or a sidecar",
        description="Version, lump order, lumps used, counts, flavours, sizes.",
    )
    p.add_argument("path", type=Path, help="MAP.bsp or a sidecar folder")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p = sub.add_parser(
        "replay",
        help="check a client's recorded lookups against the original BSP",
        description="Recompute every lookup in TRACE.msgpack from MAP.bsp itself and compare: "
        "leaf and lit exactly, cube to float32 precision. Exit 0 only when all match and the "
        "trace's sidecar was built from this BSP.",
    )
    p.add_argument("bsp", type=Path, help="MAP.bsp the sidecar was built from")
    p.add_argument("trace", type=Path, help="TRACE.msgpack written by the client's recorder")
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default=None,
        help="force a flavour (default: the one of the sidecar the trace names)",
    )
    p.add_argument("--show", type=int, default=5, help="mismatches to show (default 5)")
    p.add_argument("--json", action="store_true", help="machine-readable report")
    p = sub.add_parser("sample", help="write the built-in sample map (a BSP made by leafcube's own builder)")
    p.add_argument("-o", "--output", type=Path, help="where to write it (default ./leafcube_sample.bsp)")
    return parser


COMMANDS = {
    "build": _cmd_build,
    "lookup": _cmd_lookup,
    "inspect": _cmd_inspect,
    "replay": _cmd_replay,
    "sample": _cmd_sample,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except LeafcubeError as exc:
        _err(str(exc))
        return EXIT_USAGE
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
