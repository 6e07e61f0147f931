"""The ``leafcube`` command line: the only place that prints or exits.

Every LeafcubeError ends as one line on stderr and exit code 2; a batch goes on past a bad map
and exits 1 when any map failed. A reader that closes the pipe early (``leafcube inspect MAP | head``)
ends the command quietly with exit code 141 (128 + SIGPIPE, what a shell shows for a process SIGPIPE
ended): nothing more is written and no traceback is shown.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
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
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: stdout or stderr was closed by the reader (e.g. `| head`)


def _err(message: str) -> None:
    print(f"leafcube: {message}", file=sys.stderr)


def _add_build(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "build",
        help="turn BSP maps into sidecars",
        description="Build the sidecar (manifest.json + arrays) of one or more BSP maps.",
        epilog="One map: leafcube build MAP.bsp -o DIR. Many: leafcube build A.bsp B.bsp --out-root DIR "
        "(writes DIR/<map name>/). The sidecar folder is replaced as a whole, atomically, and only when it "
        "does not exist, is empty or is a leafcube sidecar (manifest.json with arrays.bin and/or "
        "arrays.bin.zst, nothing else); a folder holding anything else, a file, a symlink, the current "
        "folder or a parent of it is refused (exit 2) and left as it is.",
    )
    p.add_argument("bsp", nargs="+", type=Path, help="compiled Source map(s), VBSP v19-21")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DIR",
        help="the sidecar folder (one map only); replaced only when absent, empty or a leafcube sidecar",
    )
    where.add_argument(
        "--out-root",
        type=Path,
        help="write each map's sidecar to OUT_ROOT/<map name>/ (each replaced only as -o would be); "
        "two maps of the same name are refused",
    )
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default=None,
        help="ambient lighting to build: auto (default: HDR if compiled, else LDR), hdr or ldr; "
        "with --check, default: the flavour the sidecar holds",
    )
    p.add_argument(
        "--compress",
        choices=("none", "zstd"),
        default=None,
        help="store the arrays as one zstd frame (decoded in JS by the client); default none; "
        "with --check, default: the sidecar's compression",
    )
    p.add_argument(
        "--zstd-level",
        type=int,
        default=None,
        help=f"default {DEFAULT_ZSTD_LEVEL}; with --check, default: any level (the buffer's content is compared)",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 when an existing sidecar differs from a fresh build made with the "
        "options the sidecar records (or those given)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def _build_one(bsp: Path, out: Path, args: argparse.Namespace) -> tuple[BuildResult, str, list[str]]:
    """Build (or with --check, compare) one map: the result, a status line and any staleness found."""
    from leafcube.build import build, check_with_options

    if args.check:
        result, problems, used = check_with_options(
            bsp, out, flavour=args.flavour, compression=args.compress, zstd_level=args.zstd_level
        )
        level = f" level {used.zstd_level}" if used.compression == "zstd" and used.zstd_level is not None else ""
        told = f"compared with a build --flavour {used.flavour} --compress {used.compression}{level}"
        told += f", {' and '.join(used.recorded)} as the sidecar records" if used.recorded else ""
        return result, f"up to date, {told}" if not problems else told, problems
    result = build(
        bsp,
        out,
        flavour=args.flavour or "auto",
        compression=args.compress or "none",
        zstd_level=args.zstd_level if args.zstd_level is not None else DEFAULT_ZSTD_LEVEL,
    )
    m = result.files.manifest
    status = (
        f"{m.lighting.flavour or 'unlit'}, {m.counts['nodes']} nodes, {m.counts['leafs']} leafs, "
        f"{m.counts['samples']} samples, {m.buffer.stored_byte_length:,} bytes"
    )
    return result, status, []


def _batch_targets(maps: list[Path], out_root: Path) -> list[Path]:
    """OUT_ROOT/<map name> for each map; two maps of one name would write one folder: refused."""
    seen: dict[str, Path] = {}
    for bsp in maps:
        first = seen.setdefault(bsp.stem, bsp)
        if first is not bsp:
            twice = os.path.realpath(first) == os.path.realpath(bsp)
            same = "the same file given twice" if twice else "the same map name"
            raise LeafcubeError(
                f"build: {first} and {bsp} would both write {out_root / bsp.stem} ({same}); "
                "nothing was built: build them into separate --out-root folders or rename one"
            )
    if os.path.lexists(out_root) and not out_root.is_dir():
        raise LeafcubeError(f"build: --out-root {out_root} is not a folder; nothing was built")
    return [out_root / bsp.stem for bsp in maps]


def _cmd_build(args: argparse.Namespace) -> int:
    maps: list[Path] = args.bsp
    if args.output is not None and len(maps) > 1:
        _err("build: -o takes one map; use --out-root DIR for several")
        return EXIT_USAGE
    targets = [args.output] if args.output is not None else _batch_targets(maps, args.out_root)
    failures: list[tuple[Path, str]] = []
    errors = 0  # failures that are errors (exit 2 for one map), not stale sidecars (exit 1)
    total = len(maps)
    start = time.perf_counter()
    for n, (bsp, out) in enumerate(zip(maps, targets, strict=True), 1):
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
            print(f"leafcube: {bsp.name}: stale sidecar: " + "; ".join(problems) + f" ({status})", file=sys.stderr)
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


POINTS_EXPECTED = (
    "lookup reads a .npy file of an (N, 3) array of integers or floats (x, y, z in Source units), "
    "as np.save(path, points) writes it"
)


def _what_file(head: bytes) -> str:
    """What a file that is not a .npy array looks like, from its first bytes."""
    if not head:
        return "an empty file"
    if head.startswith(b"PK\x03\x04"):
        return "an .npz archive (save the points array alone, with np.save)"
    if head.startswith(b"\x80"):
        return "a Python pickle (leafcube never loads pickles)"
    if head[:4] in (b"VBSP", b"PSBV"):
        return "a BSP map"
    if all(32 <= b < 127 or b in b"\t\r\n" for b in head):
        return "a text file"
    return "not a .npy file"


def _read_points(path: Path) -> np.ndarray:
    """The (N, 3) points of a .npy file as float64, or one LeafcubeError saying what was expected."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(16)
            if not head.startswith(b"\x93NUMPY"):
                raise LeafcubeError(f"{path}: {_what_file(head)}, not a .npy array; {POINTS_EXPECTED}")
            stream.seek(0)
            version = np.lib.format.read_magic(stream)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
            else:
                raise LeafcubeError(f"{path}: .npy format version {version} is not read; {POINTS_EXPECTED}")
    except IsADirectoryError:
        raise LeafcubeError(f"{path}: is a folder; {POINTS_EXPECTED}") from None
    except OSError as exc:
        raise LeafcubeError(f"{path}: cannot read the points: {exc.strerror or exc}") from None
    except ValueError as exc:  # a damaged header
        raise LeafcubeError(f"{path}: a damaged .npy header ({exc}); {POINTS_EXPECTED}") from None
    if dtype.hasobject:
        raise LeafcubeError(f"{path}: holds Python objects (pickled), which leafcube never loads; {POINTS_EXPECTED}")
    numeric = dtype.fields is None and dtype.subdtype is None and dtype.kind in "iuf"
    if not numeric or len(shape) != 2 or shape[1] != 3:
        raise LeafcubeError(f"{path}: holds a {dtype} array of shape {shape}; {POINTS_EXPECTED}")
    try:
        points = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        raise LeafcubeError(f"{path}: the .npy file is truncated or damaged; {POINTS_EXPECTED}") from None
    return np.asarray(points, dtype=np.float64)


def _sidecar_argument(path: Path) -> Path:
    """``path`` as a sidecar folder; a BSP map there is told to build its sidecar first."""
    head = b""
    if path.is_file():
        with contextlib.suppress(OSError), open(path, "rb") as stream:
            head = stream.read(4)
    if head in (b"VBSP", b"PSBV") or (path.is_file() and path.suffix.lower() == ".bsp"):
        folder = path.with_suffix("")
        raise LeafcubeError(
            f"{path}: is a BSP map; lookup reads a sidecar folder: build its sidecar first "
            f"(leafcube build {shlex.quote(str(path))} -o {shlex.quote(str(folder))}) and look up in that folder"
        )
    return path


def _cmd_lookup(args: argparse.Namespace) -> int:
    from leafcube.reference.lighting import compute_lighting, parse_style_setting, style_values
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.read import read_sidecar
    from leafcube.sidecar.write import write_file_atomic

    sidecar = read_sidecar(_sidecar_argument(args.sidecar))
    points = _read_points(args.points)
    result = lookup(sidecar.arrays, points)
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
        lit = compute_lighting(sidecar.arrays, points, values)
        out.update(lights=lit.lights, scores=lit.scores, litCube=lit.cube)
        lights_note = f", {int((lit.lights >= 0).sum()):,} local lights"
    # Through a file object: numpy appends .npz to a path without it; the file is exactly OUT.
    write_file_atomic(args.output, lambda stream: np.savez(stream, **out))  # type: ignore[arg-type]
    print(f"{len(points):,} lookups: {int(result.lit.sum()):,} lit{lights_note}, -> {args.output}", file=sys.stderr)
    return EXIT_OK


def _cmd_inspect(args: argparse.Namespace) -> int:
    from leafcube.inspect import format_summary, inspect_path

    info = inspect_path(args.path)
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    return EXIT_OK


def _cmd_sample(args: argparse.Namespace) -> int:
    from leafcube.sidecar.write import write_file_atomic
    from leafcube.testing.sample import SAMPLE_MAP_NAME, sample_map_bytes

    out: Path = args.output if args.output is not None else Path(SAMPLE_MAP_NAME)
    data = sample_map_bytes()
    if not (out.is_file() and out.read_bytes() == data):  # keep the mtime for make when unchanged
        write_file_atomic(out, lambda stream: stream.write(data))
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
    p.add_argument("sidecar", type=Path, help="a sidecar folder (leafcube build MAP.bsp -o DIR makes one)")
    p.add_argument("points", type=Path, help="POINTS.npy: an (N, 3) integer or float array, as np.save writes it")
    p.add_argument(
        "-o", "--output", type=Path, required=True, help="OUT.npz: written at exactly this path, atomically"
    )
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
        "trace's sidecar was built from this BSP: a trace 1.2 names it by content (its buffer, "
        "source BSP and flavour; any compression), a legacy trace by its manifest sha256 (found only "
        "among builds at the default options).",
    )
    p.add_argument("bsp", type=Path, help="MAP.bsp the sidecar was built from")
    p.add_argument("trace", type=Path, help="TRACE.msgpack written by the client's recorder")
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default=None,
        help="replay with this flavour (default: the one the trace's sidecar was built with)",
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


def _quiet_closed_pipe() -> None:
    """After a broken pipe: point stdout and stderr at /dev/null, so that nothing more is written and
    the interpreter's final flush cannot fail again ("Exception ignored ... BrokenPipeError")."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            os.dup2(devnull, stream.fileno())
    os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; its exit code. A closed stdout or stderr (``leafcube inspect MAP | head -1``)
    ends it quietly with EXIT_BROKEN_PIPE (141, what a shell reports for a process SIGPIPE ended)."""
    try:
        try:
            args = make_parser().parse_args(argv)
        except SystemExit:  # --help, --version or a usage error: argparse printed and exits
            sys.stdout.flush()
            raise
        try:
            code = COMMANDS[args.command](args)
        except LeafcubeError as exc:
            _err(str(exc))
            code = EXIT_USAGE
        except KeyboardInterrupt:
            _err("interrupted")
            code = 130
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _quiet_closed_pipe()
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
