"""A small VBSP *writer* for tests and the built-in sample map (low-level part).

:func:`write_bsp` lays out a header, 64 lump entries and the lump data; :class:`Lump` says what
goes into one entry. :func:`valve_lzma_compress` produces Valve's LZMA lump format. The high-level
"design a map from a kd-tree" API is in :mod:`leafcube.testing.testmap`. Output is deterministic:
the same input gives the same bytes. Nothing here reads a BSP.
"""

from __future__ import annotations

import lzma
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from leafcube.bsp.structs import (
    DGAMELUMP_T,
    GAMELUMP_FLAG_COMPRESSED,
    HEADER_LUMPS,
    HEADER_SIZE,
    LUMP_ENTITIES,
    LUMP_GAME_LUMP,
    LUMP_T,
    LUMP_T_L4D2,
    STATIC_PROP_NAME_LENGTH,
    fourcc,
    swapped,
)

__all__ = [
    "LZMA_FILTERS",
    "GameLump",
    "Lump",
    "compress_vis_row",
    "entities_text",
    "game_lump_directory",
    "lump_offset",
    "pack",
    "static_prop_lump",
    "valve_lzma_compress",
    "valve_lzma_decompress",
    "visibility_lump",
    "with_game_lumps",
    "write_bsp",
]

# Pinned encoder settings so that compressed lumps are byte-for-byte reproducible.
LZMA_FILTERS: Final[list[dict[str, Any]]] = [
    {"id": lzma.FILTER_LZMA1, "dict_size": 1 << 20, "lc": 3, "lp": 0, "pb": 2, "mode": lzma.MODE_NORMAL}
]
_ALONE_HEADER_SIZE: Final = 13  # .lzma header: 5 property bytes + uint64 uncompressed size
_VALVE_LZMA_ID: Final = b"LZMA"
_VALVE_HEADER: Final = struct.Struct("<4sII5s")  # id, actualSize, lzmaSize, properties (17 bytes)
_MAP_REVISION_OFFSET: Final = 8 + HEADER_LUMPS * 16  # 1032


@dataclass(frozen=True)
class Lump:
    """One lump as :func:`write_bsp` stores it.

    ``data`` is the uncompressed payload, already in the file's byte order. ``version`` goes into
    the lump_t's version field. With ``compress`` the payload is stored in Valve's LZMA format and
    the lump_t's 4th field (fourCC) holds ``len(data)``; otherwise that field is 0. Empty lumps are
    never compressed.
    """

    data: bytes
    version: int = 0
    compress: bool = False


def valve_lzma_compress(data: bytes) -> bytes:
    """``data`` in Valve's LZMA lump format (little-endian 17-byte header, then raw LZMA1).

    Header: ``b"LZMA"``, uint32 actualSize (``len(data)``), uint32 lzmaSize (payload length), the
    5 LZMA property bytes. Python's encoder always ends the payload with an end-of-stream marker;
    decoders that know actualSize (Valve's, and :func:`valve_lzma_decompress`) stop before it.
    """
    alone = lzma.compress(data, format=lzma.FORMAT_ALONE, filters=LZMA_FILTERS)
    props, payload = alone[:5], alone[_ALONE_HEADER_SIZE:]
    return _VALVE_HEADER.pack(_VALVE_LZMA_ID, len(data), len(payload), props) + payload


def valve_lzma_decompress(blob: bytes) -> bytes:
    """Inverse of :func:`valve_lzma_compress`; also decodes real maps' LZMA lumps.

    Raises ``ValueError`` when the id is not ``b"LZMA"``, the blob is shorter than its header
    says, or the output is shorter than actualSize. Output is truncated to actualSize.
    """
    if len(blob) < _VALVE_HEADER.size:
        raise ValueError(f"LZMA lump is {len(blob)} bytes, shorter than its 17-byte header")
    ident, actual_size, lzma_size, props = _VALVE_HEADER.unpack_from(blob)
    if ident != _VALVE_LZMA_ID:
        raise ValueError(f"LZMA lump starts with {ident!r}, expected {_VALVE_LZMA_ID!r}")
    payload = blob[_VALVE_HEADER.size : _VALVE_HEADER.size + lzma_size]
    if len(payload) != lzma_size:
        raise ValueError(f"LZMA lump says lzmaSize {lzma_size} but holds {len(payload)} bytes")
    decoder = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE)
    out = decoder.decompress(props + struct.pack("<Q", actual_size) + payload, max_length=actual_size)
    if len(out) < actual_size:
        raise ValueError(f"LZMA lump decodes to {len(out)} bytes, expected actualSize {actual_size}")
    return out[:actual_size]


def pack(array: np.ndarray[Any, Any], *, big_endian: bool = False) -> bytes:
    """The bytes of a structured array (a dtype from :mod:`leafcube.bsp.structs`), optionally big-endian."""
    if big_endian:
        return array.astype(swapped(array.dtype)).tobytes()
    return array.tobytes()


def compress_vis_row(row: bytes) -> bytes:
    """One visibility row run-length coded as VVIS's ``CompressVis`` does it.

    A non-zero byte is copied; a run of zero bytes becomes a zero byte and a count of 1..255 (a
    longer run continues in another pair).
    """
    out = bytearray()
    i, n = 0, len(row)
    while i < n:
        if row[i]:
            out.append(row[i])
            i += 1
            continue
        run = 1
        while i + run < n and not row[i + run] and run < 255:
            run += 1
        out += bytes((0, run))
        i += run
    return bytes(out)


def visibility_lump(pvs: np.ndarray[Any, Any], *, big_endian: bool = False) -> bytes:
    """LUMP_VISIBILITY for the bool [C, C] matrix ``pvs`` (``pvs[a, b]``: a sees b), laid out as VVIS does.

    int32 numclusters, int32 bitofs[C][2] (PVS, PAS), then the C compressed PVS rows back to back
    and the C PAS rows after them. The PAS is what VVIS's ``CalcPAS`` makes of the PVS: a cluster
    hears every cluster that some cluster it sees can see. Cluster j is bit j & 7 of byte j >> 3.
    """
    vis = np.asarray(pvs, dtype=np.bool_)
    clusters = len(vis)
    if vis.shape != (clusters, clusters):
        raise ValueError(f"a PVS is square, got shape {vis.shape}")
    ones = vis.astype(np.float32)  # BLAS; counts up to 2**24 are exact, so "> 0" is too
    pas = (ones @ ones) > 0
    offsets = np.zeros((clusters, 2), dtype=np.int32)
    body = bytearray()
    start = 4 + 8 * clusters
    for column, matrix in enumerate((vis, pas)):
        for cluster, row in enumerate(np.packbits(matrix, axis=1, bitorder="little")):
            offsets[cluster, column] = start + len(body)
            body += compress_vis_row(row.tobytes())
    int32 = ">i4" if big_endian else "<i4"
    return np.array([clusters], dtype=int32).tobytes() + offsets.astype(int32).tobytes() + bytes(body)


def entities_text(entities: Iterable[Mapping[str, str]]) -> bytes:
    """The entity lump for ``entities``: Source KeyValues text, one ``{ ... }`` block each, NUL-terminated.

    Keys and values may not contain ``"`` or newlines (``ValueError``). ASCII/UTF-8 encoded.
    """
    parts: list[str] = []
    for entity in entities:
        parts.append("{\n")
        for key, value in entity.items():
            for text in (key, value):
                if '"' in text or "\n" in text:
                    raise ValueError(f"entity key or value {text!r} contains a quote or a newline")
            parts.append(f'"{key}" "{value}"\n')
        parts.append("}\n")
    return "".join(parts).encode("utf-8") + b"\x00"


def write_bsp(
    lumps: Mapping[int, Lump | bytes],
    *,
    version: int = 20,
    map_revision: int = 1,
    l4d2_order: bool = False,
    big_endian: bool = False,
) -> bytes:
    """A complete BSP file holding ``lumps`` (index 0..63; missing indices are empty lumps).

    Layout: ident (``b"VBSP"``; ``b"PSBV"`` with every header int big-endian when ``big_endian``),
    version, 64 lump_t entries (standard order fileofs, filelen, version, fourCC; with
    ``l4d2_order`` version, fileofs, filelen, fourCC), map revision at offset 1032; then the lump
    data in lump index order from offset 1036, each lump starting 4-byte aligned (zero padding, the
    file length is a multiple of 4). An empty lump gets filelen 0 and fileofs = the current end.
    ``version`` is written as given (any int, so tests can make unsupported files); ``l4d2_order``
    requires version 21 and an entity lump version of 0 (the reader's order detection relies on
    it). Lump bytes are taken as given: for ``big_endian`` pack them with :func:`pack`. LZMA
    headers are always little-endian. Raises ``ValueError`` on a bad lump index or order.
    """
    bad = sorted(i for i in lumps if not 0 <= i < HEADER_LUMPS)
    if bad:
        raise ValueError(f"lump indices {bad} outside 0..{HEADER_LUMPS - 1}")
    normal = {i: (lump if isinstance(lump, Lump) else Lump(bytes(lump))) for i, lump in lumps.items()}
    if l4d2_order:
        if version != 21:
            raise ValueError(f"the L4D2 lump order needs BSP version 21, got {version}")
        if LUMP_ENTITIES in normal and normal[LUMP_ENTITIES].version != 0:
            raise ValueError("L4D2 order needs entity lump version 0 (the reader detects the order by it)")

    lump_dtype = LUMP_T_L4D2 if l4d2_order else LUMP_T
    table = np.zeros(HEADER_LUMPS, dtype=lump_dtype)
    body = bytearray()
    for index in range(HEADER_LUMPS):
        lump = normal.get(index, Lump(b""))
        stored, four_cc = lump.data, 0
        if lump.compress and lump.data:
            stored, four_cc = valve_lzma_compress(lump.data), len(lump.data)
        entry = table[index]
        entry["fileofs"] = HEADER_SIZE + len(body)
        entry["filelen"] = len(stored)
        entry["version"] = lump.version
        entry["fourCC"] = four_cc
        body += stored
        body += b"\x00" * (-len(body) % 4)

    int_format = ">i" if big_endian else "<i"
    header = bytearray()
    header += b"PSBV" if big_endian else b"VBSP"
    header += struct.pack(int_format, version)
    header += pack(table, big_endian=big_endian)
    header += struct.pack(int_format, map_revision)
    assert len(header) == HEADER_SIZE and _MAP_REVISION_OFFSET == HEADER_SIZE - 4
    return bytes(header + body)


# --------------------------------------------------------------------------------------------
# Game lumps (lump 35) and the static prop lump


@dataclass(frozen=True)
class GameLump:
    """One game lump: ``ident`` its 4-character FourCC (``"sprp"``), ``data`` its payload in the
    file's byte order. With ``compress`` the data is stored in Valve's LZMA format and flag 0x1 is
    set. ``flags`` adds other flag bits as given."""

    ident: str
    data: bytes
    version: int = 0
    compress: bool = False
    flags: int = 0


def lump_offset(lumps: Mapping[int, Lump | bytes], index: int) -> int:
    """Where :func:`write_bsp` puts lump ``index`` (its fileofs), given the lumps before it."""
    offset = HEADER_SIZE
    for i in range(index):
        lump = lumps.get(i, Lump(b""))
        lump = lump if isinstance(lump, Lump) else Lump(bytes(lump))
        stored = valve_lzma_compress(lump.data) if lump.compress and lump.data else lump.data
        offset += len(stored) + (-len(stored) % 4)
    return offset


def game_lump_directory(
    game_lumps: Iterable[GameLump], *, lump_start: int, big_endian: bool = False, relative: bool | None = None
) -> bytes:
    """Lump 35's bytes for ``game_lumps``: int32 lumpCount, the 16-byte dgamelump_t entries, then the
    game lumps' bytes back to back, as vbsp lays them out.

    ``lump_start`` is the offset lump 35 will have in the file (:func:`lump_offset`). Offsets are
    absolute, or relative to lump 35 with ``relative`` (default: ``big_endian``, as the Xbox 360 file
    stores them). A compressed game lump's filelen is its uncompressed size; when any is compressed a
    terminal entry (id 0, fileofs the end) is appended, so every compressed size is the next entry's
    fileofs minus its own.
    """
    items = list(game_lumps)
    rel = big_endian if relative is None else relative
    terminal = any(g.compress for g in items)
    count = len(items) + (1 if terminal else 0)
    table = np.zeros(count, DGAMELUMP_T)
    body = bytearray()
    data_start = 4 + DGAMELUMP_T.itemsize * count
    base = 0 if rel else lump_start
    for row, g in zip(table, items, strict=False):
        stored = valve_lzma_compress(g.data) if g.compress else g.data
        row["id"] = fourcc(g.ident)
        row["flags"] = g.flags | (GAMELUMP_FLAG_COMPRESSED if g.compress else 0)
        row["version"] = g.version
        row["fileofs"] = base + data_start + len(body)
        row["filelen"] = len(g.data)
        body += stored
    if terminal:
        table[-1]["fileofs"] = base + data_start + len(body)
    int32 = ">i4" if big_endian else "<i4"
    return np.array([count], dtype=int32).tobytes() + pack(table, big_endian=big_endian) + bytes(body)


def with_game_lumps(
    lumps: Mapping[int, Lump | bytes],
    game_lumps: Iterable[GameLump],
    *,
    big_endian: bool = False,
    relative: bool | None = None,
) -> dict[int, Lump | bytes]:
    """``lumps`` with lump 35 replaced by ``game_lumps`` (see :func:`game_lump_directory`), its
    offsets computed for where :func:`write_bsp` will put it. Lump 35 is never compressed whole."""
    out: dict[int, Lump | bytes] = dict(lumps)
    start = lump_offset(out, LUMP_GAME_LUMP)
    out[LUMP_GAME_LUMP] = Lump(
        game_lump_directory(game_lumps, lump_start=start, big_endian=big_endian, relative=relative)
    )
    return out


def static_prop_lump(
    models: Iterable[str | bytes],
    leaves: Iterable[int],
    props: np.ndarray[Any, Any],
    *,
    version: int,
    big_endian: bool = False,
) -> bytes:
    """An sprp body: dictCount and 128-byte NUL-padded names, leafCount and the leaves (uint16,
    uint32 from version 12), propCount and the records of ``props`` (a dtype from
    ``STATIC_PROP_LAYOUTS``, or any structured array: its bytes are written as they are)."""
    int32 = ">i4" if big_endian else "<i4"
    names = [m.encode("utf-8") if isinstance(m, str) else bytes(m) for m in models]
    out = bytearray(np.array([len(names)], dtype=int32).tobytes())
    for name in names:
        if len(name) > STATIC_PROP_NAME_LENGTH:
            raise ValueError(f"model name {name!r} is longer than {STATIC_PROP_NAME_LENGTH} bytes")
        out += name.ljust(STATIC_PROP_NAME_LENGTH, b"\0")
    leaf_list = np.asarray(list(leaves), dtype=("<u4" if version >= 12 else "<u2"))
    out += np.array([len(leaf_list)], dtype=int32).tobytes()
    out += leaf_list.astype(leaf_list.dtype.newbyteorder(">")).tobytes() if big_endian else leaf_list.tobytes()
    out += np.array([len(props)], dtype=int32).tobytes()
    out += pack(props, big_endian=big_endian)
    return bytes(out)
