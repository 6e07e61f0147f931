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
import re
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, TextIO

# Before numpy's first import (OpenBLAS reads it then): its thread pool costs every leafcube process ~50 ms
# of wall time and more of CPU at start-up, half a small batch's build. No answer depends on it: leafcube's
# products are matrix-vector or matrix-matrix ones (each output element one thread's sum either way); only a
# long vector-vector dot, which no command computes, is split across threads. A value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # after the environment above

from leafcube import __version__
from leafcube.bsp.world import FLAVOUR_CHOICES
from leafcube.errors import LeafcubeError
from leafcube.points import read_points
from leafcube.preview.command import add_parser as add_preview_parser
from leafcube.preview.command import run as run_preview
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL

if TYPE_CHECKING:
    from leafcube.reference.lighting import LightingResult, StyleSetting
    from leafcube.reference.lookup import LookupResult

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
    p.add_argument(
        "--game-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="a game folder (holding models/...) where the static props' model files are looked up after the "
        "map's pakfile; without it, props whose MDL is not packed are lit at a fallback point (with a warning)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "-j",
        "--jobs",
        type=_jobs_argument,
        default=None,
        metavar="N",
        help="build up to N maps at once, each in a worker process (default: the CPUs available); "
        "progress and the summary stay in the order the maps were given",
    )
    p.add_argument(
        "--shard",
        metavar="K/N",
        default=None,
        help="build only shard K of N (with --out-root): each map's shard is fixed by its name, so N CI "
        "jobs given the same list build every map exactly once; then `leafcube index` writes one index",
    )


def _jobs_argument(text: str) -> int:
    """``--jobs N``: an integer >= 1."""
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of jobs >= 1, got {text!r}")
    return int(text)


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
    from leafcube.batch import BuildTask, MapOutcome, default_jobs, parse_shard, run_batch, select_shard

    maps: list[Path] = args.bsp
    if args.output is not None and len(maps) > 1:
        _err("build: -o takes one map; use --out-root DIR for several")
        return EXIT_USAGE
    if args.shard is not None and args.output is not None:
        _err("build: --shard takes --out-root DIR (each shard writes its part of one site), not -o")
        return EXIT_USAGE
    if args.game_dir is not None and not args.game_dir.is_dir():
        _err(f"build: --game-dir {args.game_dir} is not a folder; nothing was built")
        return EXIT_USAGE
    targets = [args.output] if args.output is not None else _batch_targets(maps, args.out_root)
    if args.shard is not None:  # after the same-name check: every shard refuses the same lists
        shard, count = parse_shard(args.shard)
        chosen = set(select_shard(maps, shard, count))
        pairs = [(bsp, out) for bsp, out in zip(maps, targets, strict=True) if bsp in chosen]
        if not args.quiet:
            print(f"shard {shard}/{count}: {len(pairs)} of {len(maps)} maps", file=sys.stderr)
        maps, targets = [bsp for bsp, _ in pairs], [out for _, out in pairs]
    failures: list[tuple[Path, str]] = []
    errors = 0  # failures that are errors (exit 2 for one map), not stale sidecars (exit 1)
    total = len(maps)
    sharded = args.shard is not None
    start = time.perf_counter()

    def report(i: int, outcome: MapOutcome) -> None:
        nonlocal errors
        n, bsp, out, status, problems = i + 1, outcome.bsp, outcome.out, outcome.status, outcome.problems
        if outcome.error is not None:
            failures.append((bsp, outcome.error))
            errors += 1
            if not args.quiet or total == 1:
                one = total == 1 and not sharded
                print(f"leafcube: {outcome.error}" if one else f"[{n}/{total}] FAILED {outcome.error}", file=sys.stderr)
            return
        for warning in outcome.warnings:
            print(f"leafcube: warning: {warning}", file=sys.stderr)
        if problems:
            failures.append((bsp, "stale sidecar: " + "; ".join(problems)))
            print(f"leafcube: {bsp.name}: stale sidecar: " + "; ".join(problems) + f" ({status})", file=sys.stderr)
        elif not args.quiet:
            print(f"[{n}/{total}] {bsp.name} -> {out} ({status}) {outcome.seconds:.2f}s", file=sys.stderr)

    tasks = [
        BuildTask(bsp, out, args.flavour, args.compress, args.zstd_level, args.check, args.game_dir)
        for bsp, out in zip(maps, targets, strict=True)
    ]
    jobs = args.jobs if args.jobs is not None else default_jobs()
    run_batch(tasks, jobs, report)
    if total > 1 or sharded:
        verb = "checked" if args.check else "built"
        print(
            f"{verb} {total - len(failures)} of {total} maps in {time.perf_counter() - start:.1f}s"
            + (f" ({min(jobs, max(total, 1))} jobs)" if jobs > 1 and total > 1 else "")
            + (f"; {len(failures)} failed:" if failures else ""),
            file=sys.stderr,
        )
        for bsp, reason in failures:
            print(f"  {bsp}: {reason}", file=sys.stderr)
    if total == 1 and errors:
        return EXIT_USAGE
    return EXIT_FAILED if failures else EXIT_OK


def _add_index(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "index",
        help="write one index of every sidecar under some --out-root folders (the merge step of shards)",
        description="List every sidecar folder directly under each ROOT (name, path, source BSP name, sha256 "
        "and size, format version, flavour, manifest and buffer sizes) in one JSON file, sorted by name, for "
        "a web client to find them. Deterministic; written atomically.",
        epilog="CI: N jobs run `leafcube build ... --out-root site --shard K/N`, a last job gathers their "
        "site folders and runs `leafcube index site -o site/index.json` (see README, Building many maps).",
    )
    p.add_argument("root", type=Path, nargs="+", help="a folder of sidecars (an --out-root of leafcube build)")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FILE",
        help="the index file to write (an existing FILE only when it is a leafcube index)",
    )


def _cmd_index(args: argparse.Namespace) -> int:
    from leafcube.batch import write_index

    entries = write_index(args.root, args.output)
    print(f"indexed {len(entries)} sidecars -> {args.output}", file=sys.stderr)
    return EXIT_OK


def _point_argument(text: str) -> tuple[float, float, float]:
    """``--point X,Y,Z``: three finite decimal numbers (spaces or tabs around each allowed)."""
    from leafcube.reference.lighting import parse_decimal

    parts = [part.strip(" \t") for part in text.split(",")]
    coords = [parse_decimal(part) for part in parts]
    if len(parts) != 3 or any(c is None or not np.isfinite(c) for c in coords):
        raise LeafcubeError(f"--point {text}: expected X,Y,Z, three finite numbers (Source units)")
    x, y, z = (float(c) for c in coords if c is not None)
    return x, y, z


def _time_argument(text: str | None) -> float:
    """``--time SECONDS``: a finite decimal number >= 0 (0 when not given)."""
    from leafcube.reference.lighting import STYLE_FRAMES_PER_SECOND, parse_decimal

    if text is None:
        return 0.0
    seconds = parse_decimal(text)
    if seconds is None or not np.isfinite(seconds * STYLE_FRAMES_PER_SECOND):
        raise LeafcubeError(f"--time {text}: not a finite number of seconds")
    if seconds < 0:
        raise LeafcubeError(f"--time {text}: a negative time is refused (seconds since the map started, 0 or more)")
    return seconds


def _json_list(array: np.ndarray) -> list[Any]:
    """``array`` as nested lists of Python numbers, NaN and infinities as None (JSON has no such numbers)."""
    values: list[Any] = array.tolist()
    if array.dtype.kind != "f" or np.all(np.isfinite(array)):
        return values

    def clean(item: Any) -> Any:
        if isinstance(item, list):
            return [clean(x) for x in item]
        return item if np.isfinite(item) else None

    return clean(values)  # type: ignore[no-any-return]


def _write_lookup_json(
    stream: TextIO,
    points: np.ndarray,
    result: LookupResult,
    lighting: LightingResult | None,
    values: np.ndarray | None,
    seconds: float,
) -> None:
    """The --json document, one point a line, as trace.mjs --json writes it (field for field)."""
    head: dict[str, Any] = {"count": len(points), "lighting": lighting is not None}
    if lighting is not None and values is not None:
        head.update(time=seconds, styleValues=_json_list(values))
    stream.write(json.dumps(head, allow_nan=False)[:-1] + ', "points": [')
    columns = _lookup_columns(points, result, lighting)
    names = list(columns)
    encode = json.JSONEncoder(allow_nan=False).encode
    for i, row in enumerate(zip(*columns.values(), strict=True)):
        stream.write(("\n" if i == 0 else ",\n") + encode(dict(zip(names, row, strict=True))))
    stream.write("\n]}\n" if len(points) else "]}\n")


def _lookup_columns(points: np.ndarray, result: LookupResult, lighting: LightingResult | None) -> dict[str, list[Any]]:
    """The per-point JSON fields of a lookup (``leafcube lookup --json``; ``leafcube props --json`` too)."""
    n = len(points)
    columns: dict[str, list[Any]] = {
        "position": _json_list(points),
        "leaf": result.leaf.astype(np.int64).tolist(),
        "lit": result.lit.astype(bool).tolist(),
    }
    solid = getattr(result, "solid", None)  # leafcube.reference.lookup's LookupResult has it since format 1.2
    if solid is not None:
        columns["solid"] = np.asarray(solid, dtype=bool).tolist()
    columns["cube"] = _json_list(result.cube.astype(np.float32).astype(np.float64).reshape(n, 6, 3))
    if lighting is not None:
        columns["lights"] = lighting.lights.astype(np.int64).tolist()
        columns["scores"] = _json_list(lighting.scores.astype(np.float64))
        columns["litCube"] = _json_list(lighting.cube.astype(np.float32).astype(np.float64).reshape(n, 6, 3))
    return columns


def _sidecar_argument(path: Path, command: str = "lookup") -> Path:
    """``path`` as a sidecar folder; a BSP map there is told to build its sidecar first."""
    head = b""
    if path.is_file():
        with contextlib.suppress(OSError), open(path, "rb") as stream:
            head = stream.read(4)
    if head in (b"VBSP", b"PSBV") or (path.is_file() and path.suffix.lower() == ".bsp"):
        folder = path.with_suffix("")
        raise LeafcubeError(
            f"{path}: is a BSP map; {command} reads a sidecar folder: build its sidecar first "
            f"(leafcube build {shlex.quote(str(path))} -o {shlex.quote(str(folder))}) and "
            + ("look up in that folder" if command == "lookup" else f"give {command} that folder")
        )
    return path


def _style_settings(args: argparse.Namespace) -> list[StyleSetting]:
    """--style/--on/--off (:func:`_add_style_options`) as StyleSettings, in command-line order."""
    from leafcube.reference.lighting import StyleSetting, parse_style_setting

    settings = [
        parse_style_setting(text) if kind == "style" else StyleSetting(kind, text) for kind, text in args.settings
    ]
    for kind, text in args.settings:
        if kind != "style" and not text:
            raise LeafcubeError(f"--{kind} needs a style number or targetname")
    return settings


LOOKUP_NPZ_KEYS: Final = ("leaf", "lit", "cube")  # what every lookup .npz holds (also a props .npz)


def _cmd_lookup(args: argparse.Namespace) -> int:
    from leafcube.reference.lighting import compute_lighting, style_values_after
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.read import read_sidecar
    from leafcube.sidecar.write import check_output_file, npz_holding, write_file_atomic

    # Everything the command line alone decides is checked first, in trace.mjs's order.
    seconds = _time_argument(args.time)
    settings = _style_settings(args)
    extra = [_point_argument(text) for text in args.point]
    if args.points is None and not extra:
        raise LeafcubeError("lookup: no points: give POINTS (a .npy or raw float64 file) and/or --point X,Y,Z")
    if args.output is None and not args.json:
        raise LeafcubeError("lookup: nothing to write: give -o OUT (an .npz file) and/or --json (to stdout)")
    if args.output is not None:  # an earlier lookup's (or props') .npz is replaced, nothing else
        check_output_file(args.output, command="lookup", kind="a lookup .npz", ours=npz_holding(LOOKUP_NPZ_KEYS))
    sidecar = read_sidecar(_sidecar_argument(args.sidecar))
    points = read_points(args.points) if args.points is not None else np.zeros((0, 3))
    if extra:
        points = np.concatenate([points, np.array(extra, dtype=np.float64)])
    values = style_values_after(sidecar.manifest.light_styles, settings, seconds)  # unknown targetnames: refused
    result = lookup(sidecar.arrays, points)
    out: dict[str, np.ndarray] = {
        "leaf": result.leaf.astype(np.int32),
        "lit": result.lit,
        "cube": result.cube.astype(np.float32),
    }
    solid = getattr(result, "solid", None)
    if solid is not None:
        out["solid"] = np.asarray(solid, dtype=bool)
    lit: LightingResult | None = None
    lights_note = ""
    if "lightParams" in sidecar.manifest.arrays:  # a 1.0 sidecar: the cube alone, as it was written
        lit = compute_lighting(sidecar.arrays, points, values, base=result)
        out.update(lights=lit.lights, scores=lit.scores, litCube=lit.cube)
        lights_note = f", {int((lit.lights >= 0).sum()):,} local lights"
    where = []
    if args.output is not None:  # the file first: a failure to write it prints nothing
        # Through a file object: numpy appends .npz to a path without it; the file is exactly OUT.
        write_file_atomic(args.output, lambda stream: np.savez(stream, **out))  # type: ignore[arg-type]
        where.append(str(args.output))
    if args.json:
        _write_lookup_json(sys.stdout, points, result, lit, values if lit is not None else None, seconds)
        sys.stdout.flush()
        where.append("stdout (JSON)")
    summary = f"{len(points):,} lookups: {int(result.lit.sum()):,} lit{lights_note}, -> {' and '.join(where)}"
    print(summary, file=sys.stderr)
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


def _cmd_props(args: argparse.Namespace) -> int:
    from leafcube.props_cli import cmd_props

    return cmd_props(args)


def _cmd_replay(args: argparse.Namespace) -> int:
    from leafcube.verify.replay import format_report, replay
    from leafcube.verify.trace import read_trace

    report = replay(args.bsp, read_trace(args.trace), flavour=args.flavour, limit=args.show, game_dir=args.game_dir)
    print(json.dumps(report.to_dict(), indent=2) if args.json else format_report(report))
    return EXIT_OK if report.ok else EXIT_FAILED


class _StyleAction(argparse.Action):
    """--style/--on/--off into one list of (kind, text), in command-line order."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        settings = [*(getattr(namespace, self.dest, None) or []), (self.const, values)]
        setattr(namespace, self.dest, settings)


def _add_lookup(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "lookup",
        help="leaf, lit flag and ambient cube for points, from a sidecar",
        description="Look points up in a sidecar (as client/bin/trace.mjs does, with the same options). "
        "OUT (-o): an .npz of leaf (N,) int32, lit (N,) bool, cube (N, 6, 3) float32 linear RGB, "
        "faces +X -X +Y -Y +Z -Z (zeros where unlit); with a format 1.1+ sidecar also world lights: "
        "lights (N, 4) int32 local-light indices by rank (-1: none), scores (N, 4) float64 and "
        "litCube (N, 6, 3) float32, the cube with every other light folded in; and solid (N,) bool, the "
        "point in a solid leaf (format 1.2; none before). --json: one JSON document on stdout, one point a line: "
        '{"count", "lighting", "time", "styleValues" (with lighting), "points": [{"position", "leaf", '
        '"lit", "solid", "cube" (6 x 3), "lights", "scores", "litCube" (with lighting)}]}; cubes are the '
        "float32 values, NaN and infinities null. Give -o and/or --json.",
        epilog="Light styles: --style, --on and --off apply in command-line order at time 0 (as the client's "
        "LightStyles setPattern, setValue and setOn), then the styles advance to --time. STYLE is a style "
        "number 0..63 or a light targetname of the sidecar (every style of those lights); an unknown one is "
        "refused. --style STYLE=PATTERN plays the pattern ('a'..'z', 10 a second) from time 0; "
        "--style STYLE=VALUE holds the value (a number >= 0, 1 = 'm'), not animated; --on plays the style's "
        "default pattern from time 0 (the manifest's, else the engine's built-in one, else 'm'; also for a "
        "light that starts off); --off holds 'a' (0).",
    )
    p.add_argument("sidecar", type=Path, help="a sidecar folder (leafcube build MAP.bsp -o DIR makes one)")
    p.add_argument(
        "points",
        type=Path,
        nargs="?",
        help="POINTS: a file starting with the .npy magic (\\x93NUMPY) is a .npy of an (N, 3) array "
        "(integers or floats of 1 to 8 bytes, either byte order, C or Fortran order; as np.save writes it); "
        "any other file is raw little-endian float64 x, y, z triples (N * 24 bytes, as trace.mjs reads), "
        "unless its name ends in .npy or it is plainly something else (text, an .npz, a pickle, a BSP), "
        "which is refused; optional with --point",
    )
    p.add_argument(
        "--point",
        action="append",
        default=[],
        metavar="X,Y,Z",
        help="look up this point too (Source units; after the file's points); repeatable",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        metavar="OUT",
        help="the .npz, written at exactly OUT, atomically (an existing OUT only when it is a lookup .npz)",
    )
    p.add_argument("--json", action="store_true", help="print the lookups as one JSON document on stdout")
    _add_style_options(p)
    # "--point -5,0,0" and "--time -1": a value, not an option (lookup has no option that looks like a number).
    p._negative_number_matcher = re.compile(r"^-[0-9.]")


def _add_style_options(p: argparse.ArgumentParser) -> None:
    """--time, --style, --on and --off, as ``lookup`` (and ``props``) take them."""
    p.add_argument(
        "--time",
        default=None,
        metavar="SECONDS",
        help="seconds since the map started (default 0; a negative time is refused): the styles advance to it "
        "after the settings",
    )
    for option, kind, metavar, what in (
        ("--style", "style", "STYLE=PATTERN|VALUE", "play PATTERN ('a'..'z') from time 0, or hold VALUE (>= 0)"),
        ("--on", "on", "STYLE", "switch STYLE on: its default pattern from time 0"),
        ("--off", "off", "STYLE", "switch STYLE off ('a')"),
    ):
        p.add_argument(
            option,
            dest="settings",
            action=_StyleAction,
            const=kind,
            default=[],
            metavar=metavar,
            help=f"{what}; STYLE a number 0..63 or a light targetname; repeatable, applied in order",
        )


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="leafcube",
        description="Flatten Source-engine BSP trees and leaf ambient cubes into web-ready sidecars.",
    )
    parser.add_argument("--version", action="version", version=f"leafcube {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_build(sub)
    _add_index(sub)
    _add_lookup(sub)
    from leafcube.props_cli import add_props_parser  # its handler lives beside the static-props reference

    add_props_parser(sub)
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
        "among builds at the default options). Recorded static-prop lighting (the recorder's recordProps) must "
        "also be at each prop's lighting origin by this BSP (stage 'prop').",
    )
    p.add_argument("bsp", type=Path, help="MAP.bsp the sidecar was built from")
    p.add_argument("trace", type=Path, help="TRACE.msgpack written by the client's recorder")
    p.add_argument(
        "--flavour",
        choices=FLAVOUR_CHOICES,
        default=None,
        help="replay with this flavour (default: the one the trace's sidecar was built with)",
    )
    p.add_argument(
        "--game-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="the game folder the sidecar was built with (build --game-dir): its props' lighting origins depend on it",
    )
    p.add_argument("--show", type=int, default=5, help="mismatches to show (default 5)")
    p.add_argument("--json", action="store_true", help="machine-readable report")
    p = sub.add_parser("sample", help="write the built-in sample map (a BSP made by leafcube's own builder)")
    p.add_argument("-o", "--output", type=Path, help="where to write it (default ./leafcube_sample.bsp)")
    add_preview_parser(sub)
    return parser


COMMANDS = {
    "build": _cmd_build,
    "index": _cmd_index,
    "lookup": _cmd_lookup,
    "props": _cmd_props,
    "inspect": _cmd_inspect,
    "replay": _cmd_replay,
    "sample": _cmd_sample,
    "preview": run_preview,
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
