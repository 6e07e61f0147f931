"""Lookup traces recorded by the JavaScript client (``schemas/trace.schema.json``).

A trace is one msgpack map: ``format`` "leafcube.trace", ``formatVersion`` "1.x" (this reader
reads every 1.x and ignores keys it does not know),
``manifestSha256`` (hex sha256 of the sidecar's manifest.json bytes), ``sidecarFormatVersion``,
``count`` N, and the arrays as bin fields, little-endian: ``positions`` float64 N*3 (Source units),
``leaf`` int32 N, ``lit`` uint8 N, ``cube`` float32 N*18 (Source face order, linear RGB).

Version 1.1 adds, optionally and all together (a client recording world lights, sidecar format
1.1): ``lights`` int32 N*4 (the local lights' indices in rank order, -1 padded), ``litCube``
float32 N*18 (the folded cube), ``styleSet`` int32 N (the row of ``styleValues`` in force) and
``styleValues`` float64 Q*64 with ``styleSetCount`` Q (the distinct style-value snapshots). ``cube``
stays the 1.0 ambient cube. A trace without these fields is cube-only.

Version 1.2 adds what identifies the sidecar by its content, all together and required from 1.2
on (:class:`TraceIdentity`): ``bufferSha256`` (the manifest's buffer.sha256: the uncompressed
arrays), ``sourceSha256`` and ``sourceFileName`` (the manifest's source.sha256 and source.fileName:
the BSP it was built from) and ``flavour`` (the manifest's lighting.flavour: "hdr", "ldr" or nil
for an unlit sidecar). A 1.2 trace may be cube-only or carry the lighting fields.

Static props (any 1.x; a client's ``LookupRecorder.recordProps``, sidecar format 1.2): ``prop`` int32 N,
the static prop whose lighting each lookup recorded (its lighting origin is the position), -1 for a plain
lookup. Optional: a trace without prop records has no ``prop`` field, and a reader that does not know it
still checks every lookup (only not that a prop's was made at that prop's lighting origin).
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import msgpack
import numpy as np

from leafcube.errors import TraceError

TRACE_FORMAT: Final = "leafcube.trace"
TRACE_MAJOR: Final = 1
# (dtype, values per lookup)
TRACE_ARRAYS: Final = {"positions": ("<f8", 3), "leaf": ("<i4", 1), "lit": ("u1", 1), "cube": ("<f4", 18)}
LIGHTING_ARRAYS: Final = {"lights": ("<i4", 4), "litCube": ("<f4", 18), "styleSet": ("<i4", 1)}
IDENTITY_FIELDS: Final = ("bufferSha256", "sourceSha256", "sourceFileName", "flavour")
IDENTITY_MINOR: Final = 2  # the first 1.x that requires the identity fields
FLAVOURS: Final = ("hdr", "ldr", None)
MAX_FILE_NAME: Final = 1024  # characters of sourceFileName
STYLE_COUNT: Final = 64
# 115 bytes a lookup: 1 GiB is over nine million lookups (a verify run records a hundred thousand).
MAX_TRACE_BYTES: Final = 1 << 30
_PATTERNS: Final = {  # as in schemas/trace.schema.json
    "formatVersion": re.compile(r"1\.[0-9]+"),
    "manifestSha256": re.compile(r"[0-9a-f]{64}"),
    "sidecarFormatVersion": re.compile(r"[0-9]+\.[0-9]+"),
    "bufferSha256": re.compile(r"[0-9a-f]{64}"),
    "sourceSha256": re.compile(r"[0-9a-f]{64}"),
}


@dataclass(frozen=True)
class Trace:
    """A decoded trace; arrays are (N, k) numpy arrays in native byte order (read-only when decoded from a
    file in that order)."""

    format_version: str
    manifest_sha256: str
    sidecar_format_version: str
    positions: np.ndarray
    leaf: np.ndarray
    lit: np.ndarray
    cube: np.ndarray
    lighting: TraceLighting | None = None
    identity: TraceIdentity | None = None  # trace 1.2; None in a legacy (1.0, 1.1) trace
    prop: np.ndarray | None = None  # int32 [N]: the static prop of each lookup (-1: none); None: no prop records

    @property
    def count(self) -> int:
        return len(self.leaf)


@dataclass(frozen=True)
class TraceIdentity:
    """What the sidecar a trace was recorded against holds (trace 1.2), copied from its manifest:
    ``buffer_sha256`` (buffer.sha256, the uncompressed arrays: compression and zstd level never
    change it), ``source_sha256`` and ``source_file_name`` (source.sha256 and source.fileName) and
    ``flavour`` (lighting.flavour: "hdr", "ldr", or None for an unlit sidecar)."""

    buffer_sha256: str
    source_sha256: str
    source_file_name: str
    flavour: str | None

    def to_fields(self) -> dict[str, Any]:
        """The trace's msgpack fields."""
        return {
            "bufferSha256": self.buffer_sha256,
            "sourceSha256": self.source_sha256,
            "sourceFileName": self.source_file_name,
            "flavour": self.flavour,
        }


@dataclass(frozen=True)
class TraceLighting:
    """Recorded world lighting (trace 1.1): ``lights`` int32 [N, 4], ``lit_cube`` float32 [N, 6, 3],
    ``style_set`` int32 [N] (rows of ``style_values``), ``style_values`` float64 [Q, 64]."""

    lights: np.ndarray
    lit_cube: np.ndarray
    style_set: np.ndarray
    style_values: np.ndarray


def _str_field(obj: dict[str, Any], key: str, where: str) -> str:
    value = obj.get(key)
    if not isinstance(value, str):
        raise TraceError(f"{where}: {key}: expected a string, found {_short(value)}")
    pattern = _PATTERNS.get(key)
    if pattern is not None and not pattern.fullmatch(value):
        raise TraceError(f"{where}: {key}: expected a string matching {pattern.pattern}, found {_short(value)}")
    return value


def _short(value: Any) -> str:
    """``repr`` cut to 80 characters: a hostile field must not make a megabyte-long message."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def parse_trace(data: bytes, where: str) -> Trace:
    """Decode trace bytes; ``where`` names the file in messages."""
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except (ValueError, TypeError, OverflowError, msgpack.ExtraData, msgpack.FormatError, msgpack.StackError) as exc:
        raise TraceError(f"{where}: not a msgpack trace: {exc}") from None
    if not isinstance(obj, dict):
        raise TraceError(f"{where}: expected a msgpack map, found {type(obj).__name__}")
    if obj.get("format") != TRACE_FORMAT:
        raise TraceError(f"{where}: format: expected {TRACE_FORMAT!r}, found {_short(obj.get('format'))}")
    version = obj.get("formatVersion")
    if isinstance(version, str) and version.split(".")[0] != str(TRACE_MAJOR):
        raise TraceError(f"{where}: formatVersion: this reader reads {TRACE_MAJOR}.x, found {_short(version)}")
    version = _str_field(obj, "formatVersion", where)
    count = obj.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise TraceError(f"{where}: count: expected an integer >= 0, found {_short(count)}")
    arrays = {key: _bin_array(obj, key, dtype, width, count, where) for key, (dtype, width) in TRACE_ARRAYS.items()}
    prop = None
    if "prop" in obj:
        prop = _bin_array(obj, "prop", "<i4", 1, count, where)[:, 0]
        if count and prop.min() < -1:
            raise TraceError(f"{where}: prop: expected prop indices >= 0 or -1 (a plain lookup), found {prop.min()}")
    return Trace(
        prop=prop,
        lighting=_parse_lighting(obj, count, where),
        identity=_parse_identity(obj, version, where),
        format_version=version,
        manifest_sha256=_str_field(obj, "manifestSha256", where),
        sidecar_format_version=_str_field(obj, "sidecarFormatVersion", where),
        positions=arrays["positions"],
        leaf=arrays["leaf"][:, 0],
        lit=arrays["lit"][:, 0].astype(bool),
        cube=arrays["cube"].reshape(count, 6, 3),
    )


def _bin_array(
    obj: dict[str, Any], key: str, dtype: str, width: int, rows: int, where: str, noun: str = "lookups"
) -> np.ndarray:
    """The bin field ``key`` as a native-order (rows, width) array of ``dtype``, its length checked: a
    read-only view of the field's bytes when they are already in native order (no copy of a large trace)."""
    blob = obj.get(key)
    if not isinstance(blob, bytes):
        raise TraceError(f"{where}: {key}: expected a bin field, found {type(blob).__name__}")
    expected = rows * width * np.dtype(dtype).itemsize
    if len(blob) != expected:
        raise TraceError(f"{where}: {key}: expected {expected} bytes for {rows} {noun}, found {len(blob)}")
    values = np.frombuffer(blob, dtype=dtype)
    return values.astype(np.dtype(dtype).newbyteorder("="), copy=False).reshape(rows, width)


def _parse_lighting(obj: dict[str, Any], count: int, where: str) -> TraceLighting | None:
    """The 1.1 lighting fields: all or none."""
    keys = (*LIGHTING_ARRAYS, "styleValues", "styleSetCount")
    present = [key for key in keys if key in obj]
    if not present:
        return None
    if len(present) != len(keys):
        missing = ", ".join(key for key in keys if key not in obj)
        raise TraceError(f"{where}: lighting fields come together: missing {missing}")
    sets = obj["styleSetCount"]
    if isinstance(sets, bool) or not isinstance(sets, int) or sets < 0:
        raise TraceError(f"{where}: styleSetCount: expected an integer >= 0, found {_short(sets)}")
    arrays = {key: _bin_array(obj, key, dtype, width, count, where) for key, (dtype, width) in LIGHTING_ARRAYS.items()}
    style_values = _bin_array(obj, "styleValues", "<f8", STYLE_COUNT, sets, where, "style sets")
    style_set = arrays["styleSet"][:, 0]
    if count and (style_set.min() < 0 or style_set.max() >= sets):
        raise TraceError(f"{where}: styleSet: expected rows of styleValues in 0..{sets - 1}")
    if not np.all(np.isfinite(style_values)):
        raise TraceError(f"{where}: styleValues: expected finite values")
    return TraceLighting(
        lights=arrays["lights"],
        lit_cube=arrays["litCube"].reshape(count, 6, 3),
        style_set=style_set,
        style_values=style_values,
    )


def _parse_identity(obj: dict[str, Any], version: str, where: str) -> TraceIdentity | None:
    """The 1.2 identity fields: all or none, and all from 1.2 on."""
    present = [key for key in IDENTITY_FIELDS if key in obj]
    missing = ", ".join(key for key in IDENTITY_FIELDS if key not in obj)
    if not present:
        if int(version.split(".")[1]) >= IDENTITY_MINOR:
            raise TraceError(f"{where}: formatVersion {version} needs the sidecar's identity: missing {missing}")
        return None
    if missing:
        raise TraceError(f"{where}: identity fields come together: missing {missing}")
    name = _str_field(obj, "sourceFileName", where)
    if not 1 <= len(name) <= MAX_FILE_NAME:
        raise TraceError(f"{where}: sourceFileName: expected 1 to {MAX_FILE_NAME} characters, found {len(name)}")
    flavour = obj["flavour"]
    if flavour not in FLAVOURS:
        raise TraceError(f"{where}: flavour: expected 'hdr', 'ldr' or nil (unlit), found {_short(flavour)}")
    return TraceIdentity(
        buffer_sha256=_str_field(obj, "bufferSha256", where),
        source_sha256=_str_field(obj, "sourceSha256", where),
        source_file_name=name,
        flavour=flavour,
    )


def read_trace(path: str | os.PathLike[str]) -> Trace:
    """Read and decode a trace file."""
    p = Path(path)
    try:
        info = os.stat(p)
        if not stat.S_ISREG(info.st_mode):
            raise TraceError(f"{p}: expected a regular file")
        if info.st_size > MAX_TRACE_BYTES:
            raise TraceError(f"{p}: {info.st_size} bytes is over the {MAX_TRACE_BYTES}-byte limit for a trace")
        with open(p, "rb") as stream:
            data = stream.read(MAX_TRACE_BYTES + 1)
    except OSError as exc:
        raise TraceError(f"{p}: cannot read: {exc.strerror}") from None
    if len(data) > MAX_TRACE_BYTES:
        raise TraceError(f"{p}: over the {MAX_TRACE_BYTES}-byte limit for a trace")
    return parse_trace(data, str(p))
