"""The BSP header: ident, version, lump directory (in either lump order) and map revision."""

from __future__ import annotations

from dataclasses import dataclass
from typing import BinaryIO, Final, Literal

import numpy as np

from leafcube.bsp.structs import HEADER_LUMPS, HEADER_SIZE, LUMP_T, LUMP_T_L4D2, swapped
from leafcube.errors import BspFormatError, UnsupportedBspError

SUPPORTED_VERSIONS: Final = (19, 20, 21)

LumpOrder = Literal["standard", "l4d2"]
ByteOrder = Literal["little", "big"]


@dataclass(frozen=True)
class LumpEntry:
    """One lump_t entry: where the lump's bytes lie in the file.

    ``uncompressed_size`` is the fourCC field: non-zero means the lump is LZMA-compressed and
    inflates to that many bytes.
    """

    index: int
    offset: int
    length: int
    version: int
    uncompressed_size: int

    @property
    def compressed(self) -> bool:
        return self.uncompressed_size != 0


@dataclass(frozen=True)
class BspHeader:
    """The parsed 1036-byte header of a VBSP file."""

    version: int
    map_revision: int
    lump_order: LumpOrder
    byte_order: ByteOrder
    lumps: tuple[LumpEntry, ...]


def parse_header(data: bytes, file_name: str, file_size: int) -> BspHeader:
    """Parse the header bytes (at least the first 1036 bytes of the file).

    Raises BspFormatError for a file that is not a BSP or is truncated, and UnsupportedBspError
    for a BSP of another version.
    """
    if len(data) < 8:
        raise BspFormatError(f"{file_name}: truncated: expected a 1036-byte BSP header, found {len(data)} bytes")
    ident = data[:4]
    if ident == b"VBSP":
        byte_order: ByteOrder = "little"
    elif ident == b"PSBV":
        byte_order = "big"
    else:
        raise BspFormatError(f"{file_name}: not a Source BSP: expected ident 'VBSP', found {ident!r}")
    version = int(np.frombuffer(data, dtype="<i4" if byte_order == "little" else ">i4", count=1, offset=4)[0])
    if version not in SUPPORTED_VERSIONS:
        raise UnsupportedBspError(
            f"{file_name}: unsupported BSP version {version}: expected one of "
            f"{', '.join(map(str, SUPPORTED_VERSIONS))} (v22+ and Strata v25 use other structs)"
        )
    if len(data) < HEADER_SIZE:
        raise BspFormatError(
            f"{file_name}: truncated: expected a {HEADER_SIZE}-byte BSP header, found {len(data)} bytes"
        )
    # L4D2 stores version first; its entity lump then has version 0 where the standard order has a
    # non-zero offset (lump data never starts at offset 0).
    first_field = int(np.frombuffer(data, dtype="<i4" if byte_order == "little" else ">i4", count=1, offset=8)[0])
    lump_order: LumpOrder = "l4d2" if version == 21 and first_field == 0 else "standard"
    dtype = LUMP_T_L4D2 if lump_order == "l4d2" else LUMP_T
    if byte_order == "big":
        dtype = swapped(dtype)
    table = np.frombuffer(data, dtype=dtype, count=HEADER_LUMPS, offset=8)
    revision_dtype = "<i4" if byte_order == "little" else ">i4"
    map_revision = int(np.frombuffer(data, dtype=revision_dtype, count=1, offset=8 + 16 * HEADER_LUMPS)[0])
    # One tolist() of the four columns: Python ints without a numpy scalar per field (64 rows, every open).
    columns = zip(*(table[name].tolist() for name in ("fileofs", "filelen", "version", "fourCC")), strict=True)
    lumps = tuple(
        LumpEntry(index=i, offset=offset, length=length, version=version, uncompressed_size=size)
        for i, (offset, length, version, size) in enumerate(columns)
    )
    return BspHeader(version, map_revision, lump_order, byte_order, lumps)


def read_header(stream: BinaryIO, file_name: str, file_size: int) -> BspHeader:
    """Read and parse the header from the start of an open binary file."""
    stream.seek(0)
    return parse_header(stream.read(HEADER_SIZE), file_name, file_size)
