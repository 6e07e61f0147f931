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
import stat
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from leafcube import __version__
from leafcube.bsp.world import FLAVOUR_CHOICES
from leafcube.errors import LeafcubeError
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL

if TYPE_CHECKING:
    from leafcube.build import BuildResult
    from leafcube.reference.lighting import LightingResult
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


NPY_MAGIC = b"\x93NUMPY"
POINTS_EXPECTED = (
    "lookup reads POINTS as a .npy file of an (N, 3) array of integers or floats (as np.save writes it) "
    "or as raw little-endian float64 x, y, z triples (N * 24 bytes); a .npy is told by its first bytes, \\x93NUMPY"
)
# The .npy dtypes of points (either byte order; "|" and "=" read as little-endian), as trace.mjs reads them.
NPY_POINT_DTYPE = r"[<>|=]?(?:[iu][1248]|f[248])"
_TEXT_BYTES = frozenset(range(32, 127)) | frozenset(b"\t\r\n")


def _what_file(data: bytes) -> str | None:
    """What a file without the .npy magic is when it is plainly not raw float64 points (an empty file,
    an .npz, a pickle, a BSP, text: its first 64 bytes all printable), from its bytes; else None.
    trace.mjs applies the same rules."""
    if not data:
        return "an empty file"
    if data.startswith(b"PK\x03\x04"):
        return "an .npz archive (save the points array alone, with np.save)"
    if len(data) >= 2 and data[0] == 0x80 and 2 <= data[1] <= 5 and data.endswith(b"."):
        return "a Python pickle (leafcube never loads pickles)"
    if data[:4] in (b"VBSP", b"PSBV"):
        return "a BSP map"
    if all(b in _TEXT_BYTES for b in data[:64]):
        return "a text file"
    return None


class _NpyHeaderError(ValueError):
    pass


def _npy_literal(text: str) -> object:
    """The Python literal of a .npy header by the grammar trace.mjs reads too: dicts with string keys
    (no key twice), strings without escapes, True, False, None, non-negative integers, tuples, lists."""
    pos = 0

    def skip() -> None:
        nonlocal pos
        while pos < len(text) and text[pos] in " \t\r\n":
            pos += 1

    def expect_end_or_comma(close: str) -> bool:
        """After an item: True after a comma, False before ``close``."""
        nonlocal pos
        skip()
        if pos < len(text) and text[pos] == ",":
            pos += 1
            return True
        if pos >= len(text) or text[pos] != close:
            raise _NpyHeaderError(f"expected ',' or {close!r} at character {pos}")
        return False

    def value() -> object:
        nonlocal pos
        skip()
        if pos >= len(text):
            raise _NpyHeaderError("it ends early")
        c = text[pos]
        if c in "'\"":
            end = text.find(c, pos + 1)
            string = text[pos + 1 : end]
            if end < 0 or "\\" in string or "\n" in string:
                raise _NpyHeaderError(f"a bad string at character {pos}")
            pos = end + 1
            return string
        if c == "{":
            pos += 1
            entries: dict[str, object] = {}
            while True:
                skip()
                if pos < len(text) and text[pos] == "}":
                    pos += 1
                    return entries
                key = value()
                skip()
                if pos >= len(text) or text[pos] != ":":
                    raise _NpyHeaderError(f"expected ':' at character {pos}")
                pos += 1
                if not isinstance(key, str) or key in entries:
                    raise _NpyHeaderError(f"a bad or repeated key {key!r}")
                entries[key] = value()
                if not expect_end_or_comma("}"):
                    pos += 1
                    return entries
        if c in "([":
            close = ")" if c == "(" else "]"
            pos += 1
            items: list[object] = []
            while True:
                skip()
                if pos < len(text) and text[pos] == close:
                    pos += 1
                    return tuple(items) if c == "(" else items
                items.append(value())
                if not expect_end_or_comma(close):
                    pos += 1
                    if c == "(" and len(items) == 1:
                        return items[0]  # (x) is x, as in Python; (x,) a tuple
                    return tuple(items) if c == "(" else items
        if "0" <= c <= "9":
            end = pos
            while end < len(text) and "0" <= text[end] <= "9":
                end += 1
            number, pos = int(text[pos:end]), end
            return number
        for word, meaning in (("True", True), ("False", False), ("None", None)):
            if text.startswith(word, pos):
                pos += len(word)
                return meaning
        raise _NpyHeaderError(f"unexpected {c!r} at character {pos}")

    result = value()
    skip()
    if pos != len(text):
        raise _NpyHeaderError(f"unexpected {text[pos]!r} at character {pos}")
    return result


def _dtype_name(descr: Any) -> str:
    """numpy's name of a .npy descr, for messages ("complex128", "<U1", a structured dtype)."""
    try:
        return str(np.lib.format.descr_to_dtype(descr))
    except (TypeError, ValueError, KeyError):
        return repr(descr)


def _read_npy(path: Path, data: bytes) -> np.ndarray:
    """The (N, 3) points of the .npy file ``data`` (its magic checked) as float64."""
    import re

    def damaged(why: str) -> LeafcubeError:
        return LeafcubeError(f"{path}: a damaged .npy header ({why}); {POINTS_EXPECTED}")

    if len(data) < 8:
        raise damaged("the file ends in its first 8 bytes")
    major, minor = data[6], data[7]
    if major not in (1, 2, 3) or minor != 0:
        raise LeafcubeError(
            f"{path}: .npy format version {major}.{minor} is not read (1.0, 2.0 and 3.0 are); {POINTS_EXPECTED}"
        )
    size_bytes = 2 if major == 1 else 4
    start = 8 + size_bytes
    if len(data) < start:
        raise damaged("the file ends in its header length")
    header_end = start + int.from_bytes(data[8:start], "little")
    if len(data) < header_end:
        raise LeafcubeError(f"{path}: the .npy file is truncated (in its header); {POINTS_EXPECTED}")
    try:
        header = _npy_literal(data[start:header_end].decode("utf-8" if major == 3 else "latin-1"))
    except (UnicodeDecodeError, _NpyHeaderError) as exc:
        raise damaged(str(exc)) from None
    if not isinstance(header, dict) or set(header) != {"descr", "fortran_order", "shape"}:
        raise damaged("expected a dict of descr, fortran_order and shape")
    descr, fortran, shape = header["descr"], header["fortran_order"], header["shape"]
    if not isinstance(fortran, bool):
        raise damaged(f"fortran_order {fortran!r}")
    if not isinstance(shape, tuple) or not all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
        raise damaged(f"shape {shape!r}")
    if isinstance(descr, str) and descr.lstrip("<>|=") == "O":
        raise LeafcubeError(f"{path}: holds Python objects (pickled), which leafcube never loads; {POINTS_EXPECTED}")
    if not (isinstance(descr, str) and re.fullmatch(NPY_POINT_DTYPE, descr)) or len(shape) != 2 or shape[1] != 3:
        raise LeafcubeError(f"{path}: holds a {_dtype_name(descr)} array of shape {shape}; {POINTS_EXPECTED}")
    dtype = np.dtype(descr)
    if descr[0] in "|=":
        dtype = dtype.newbyteorder("<")
    expected = header_end + shape[0] * 3 * dtype.itemsize
    if len(data) < expected:
        raise LeafcubeError(
            f"{path}: the .npy file is truncated ({len(data):,} bytes, its header says {expected:,}); "
            f"{POINTS_EXPECTED}"
        )
    if len(data) > expected:
        raise LeafcubeError(
            f"{path}: the .npy file has {len(data) - expected:,} bytes after its array; {POINTS_EXPECTED}"
        )
    values = np.frombuffer(data, dtype=dtype, count=shape[0] * 3, offset=header_end)
    return values.reshape((shape[0], 3), order="F" if fortran else "C").astype(np.float64)


def _read_points(path: Path) -> np.ndarray:
    """The (N, 3) points of ``path`` as float64: a .npy array when the file starts with the .npy magic,
    else raw little-endian float64 triples; anything else is one LeafcubeError saying what is expected."""
    try:
        with open(path, "rb") as stream:
            if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
                raise LeafcubeError(f"{path}: is not a regular file; {POINTS_EXPECTED}")
            data = stream.read()
    except IsADirectoryError:
        raise LeafcubeError(f"{path}: is a folder; {POINTS_EXPECTED}") from None
    except OSError as exc:
        raise LeafcubeError(f"{path}: cannot read the points: {exc.strerror or exc}") from None
    if data.startswith(NPY_MAGIC):
        return _read_npy(path, data)
    what = _what_file(data)
    if path.name.lower().endswith(".npy"):  # named .npy without the magic: not a .npy, nor taken as raw
        raise LeafcubeError(
            f"{path}: {what or 'a binary file'}, not a .npy array (no \\x93NUMPY magic); {POINTS_EXPECTED}"
        )
    if what is not None and data:
        raise LeafcubeError(f"{path}: {what}, neither a .npy array nor raw float64 points; {POINTS_EXPECTED}")
    if len(data) % 24:
        raise LeafcubeError(
            f"{path}: {len(data):,} bytes is not a multiple of 24 (raw float64 x, y, z triples), and the file "
            f"has no .npy magic; {POINTS_EXPECTED}"
        )
    return np.frombuffer(data, dtype="<f8").reshape(-1, 3).astype(np.float64)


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
    names = list(columns)
    encode = json.JSONEncoder(allow_nan=False).encode
    for i, row in enumerate(zip(*columns.values(), strict=True)):
        stream.write(("\n" if i == 0 else ",\n") + encode(dict(zip(names, row, strict=True))))
    stream.write("\n]}\n" if n else "]}\n")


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
    from leafcube.reference.lighting import StyleSetting, compute_lighting, parse_style_setting, style_values_after
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.read import read_sidecar
    from leafcube.sidecar.write import write_file_atomic

    # Everything the command line alone decides is checked first, in trace.mjs's order.
    seconds = _time_argument(args.time)
    settings = [
        parse_style_setting(text) if kind == "style" else StyleSetting(kind, text) for kind, text in args.settings
    ]
    for kind, text in args.settings:
        if kind != "style" and not text:
            raise LeafcubeError(f"--{kind} needs a style number or targetname")
    extra = [_point_argument(text) for text in args.point]
    if args.points is None and not extra:
        raise LeafcubeError("lookup: no points: give POINTS (a .npy or raw float64 file) and/or --point X,Y,Z")
    if args.output is None and not args.json:
        raise LeafcubeError("lookup: nothing to write: give -o OUT (an .npz file) and/or --json (to stdout)")
    sidecar = read_sidecar(_sidecar_argument(args.sidecar))
    points = _read_points(args.points) if args.points is not None else np.zeros((0, 3))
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


def _cmd_replay(args: argparse.Namespace) -> int:
    from leafcube.verify.replay import format_report, replay
    from leafcube.verify.trace import read_trace

    report = replay(args.bsp, read_trace(args.trace), flavour=args.flavour, limit=args.show)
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
        "-o", "--output", type=Path, default=None, metavar="OUT", help="the .npz, written at exactly OUT, atomically"
    )
    p.add_argument("--json", action="store_true", help="print the lookups as one JSON document on stdout")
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
    # "--point -5,0,0" and "--time -1": a value, not an option (lookup has no option that looks like a number).
    p._negative_number_matcher = re.compile(r"^-[0-9.]")


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="leafcube",
        description="Flatten Source-engine BSP trees and leaf ambient cubes into web-ready sidecars.",
    )
    parser.add_argument("--version", action="version", version=f"leafcube {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_build(sub)
    _add_lookup(sub)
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
