"""Valve's LZMA lump format, decoded with the standard library.

A compressed lump starts with a 17-byte header: ``b"LZMA"``, uint32 actualSize, uint32 lzmaSize
(little-endian even in Xbox 360 files) and the 5 LZMA property bytes, followed by raw LZMA1 data
without an end marker. Python's ``lzma`` reads it once the classic ``.lzma`` header (the 5 property
bytes and a uint64 size) is put back in front.
"""

from __future__ import annotations

import lzma
import struct
from typing import Final

from pipeline.bsp.structs import LZMA_HEADER_SIZE
from pipeline.errors import BspFormatError

# No real lump comes near this; it bounds what a lying header can make us allocate.
MAX_INFLATED_SIZE: Final = 1 << 30


def decompress_lump(blob: bytes, *, where: str, expected_size: int | None = None) -> bytes:
    """Inflate one Valve-LZMA lump; ``where`` names the file and lump for messages.

    ``expected_size`` is the size the lump directory declares (its fourCC field), when known.
    """
    if len(blob) < LZMA_HEADER_SIZE or blob[:4] != b"LZMA":
        raise BspFormatError(
            f"{where}: expected an LZMA header (b'LZMA' + 13 bytes), found {blob[:4]!r} in {len(blob)} bytes"
        )
    actual_size, lzma_size = struct.unpack_from("<II", blob, 4)
    properties = blob[12:17]
    if actual_size > MAX_INFLATED_SIZE:
        raise BspFormatError(
            f"{where}: LZMA header declares {actual_size} bytes, over the {MAX_INFLATED_SIZE} limit"
        )
    if expected_size is not None and expected_size != actual_size:
        raise BspFormatError(
            f"{where}: lump directory declares {expected_size} uncompressed bytes, LZMA header says {actual_size}"
        )
    payload = blob[LZMA_HEADER_SIZE:]
    if lzma_size > len(payload):
        raise BspFormatError(
            f"{where}: LZMA header declares {lzma_size} compressed bytes, only {len(payload)} present"
        )
    decoder = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE)
    try:
        out = decoder.decompress(
            properties + struct.pack("<Q", actual_size) + payload, max_length=actual_size
        )
    except lzma.LZMAError as exc:
        raise BspFormatError(f"{where}: corrupt LZMA data: {exc}") from None
    # Decoding stops at the declared size (some encoders leave trailing bytes); short output is corrupt.
    if len(out) != actual_size:
        raise BspFormatError(
            f"{where}: LZMA data inflates to {len(out)} bytes, header declares {actual_size}"
        )
    return out
