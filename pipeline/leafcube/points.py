"""The points files ``leafcube lookup`` reads (``client/bin/trace.mjs`` reads the same): a ``.npy`` array
of shape (N, 3), integers or floats of either byte order, told by its magic and parsed with a small
grammar of its own (never unpickled), or raw little-endian float64 x, y, z triples. Anything else is
one :class:`~leafcube.errors.LeafcubeError` saying what is expected.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from leafcube.errors import LeafcubeError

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
            f"{path}: the .npy file is truncated ({len(data):,} bytes, its header says {expected:,}); {POINTS_EXPECTED}"
        )
    if len(data) > expected:
        raise LeafcubeError(
            f"{path}: the .npy file has {len(data) - expected:,} bytes after its array; {POINTS_EXPECTED}"
        )
    values = np.frombuffer(data, dtype=dtype, count=shape[0] * 3, offset=header_end)
    return values.reshape((shape[0], 3), order="F" if fortran else "C").astype(np.float64)


def read_points(path: Path) -> np.ndarray:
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
