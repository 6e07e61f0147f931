"""Valve's LZMA lump format, decoded with the standard library.

A compressed lump starts with a 17-byte header: ``b"LZMA"``, uint32 actualSize, uint32 lzmaSize
(little-endian even in Xbox 360 files) and the 5 LZMA property bytes, followed by raw LZMA1 data
without an end marker. Python's ``lzma`` reads it once the classic ``.lzma`` header (the 5 property
bytes and a uint64 size) is put back in front.

How much a lump may inflate to
------------------------------
A lying or hostile header must not make leafcube allocate more than the file could plausibly hold,
so one lump may inflate to at most :func:`inflate_limit` of the file's size:
``min(MAX_INFLATED_SIZE, max(MIN_INFLATE_LIMIT, INFLATE_RATIO * file_size))``, i.e. at least
16 MiB, 32 times the file's size above that, and never more than 256 MiB. Within the engine's limits
(65,536 planes, nodes and leafs; at most 16 ambient samples a leaf) no lump leafcube reads exceeds
about 30 MB, and real compressed lumps inflate about 20-fold at most (the Xbox 360 ``shack`` map:
20.6), so no real map comes near the limit. The declared size is checked before anything is decoded;
decoding then stops at the declared size (``max_length``) whatever the stream holds after it, as
Valve's decoder does, and the LZMA dictionary is clamped to the declared size (a stream can never
refer further back than its own output), so a header asking for a 4 GiB dictionary costs nothing.
"""

from __future__ import annotations

import lzma
import struct
from typing import Final

from leafcube.bsp.structs import LZMA_HEADER_SIZE
from leafcube.errors import BspFormatError

MAX_INFLATED_SIZE: Final = 256 << 20  # never more than this, whatever the file's size
MIN_INFLATE_LIMIT: Final = 16 << 20  # always allowed, even for a tiny file
INFLATE_RATIO: Final = 32  # otherwise up to this many times the file's size
_MIN_DICT_SIZE: Final = 4096  # liblzma's own minimum
_UNKNOWN_SIZE: Final = struct.pack("<Q", 2**64 - 1)


def inflate_limit(file_size: int) -> int:
    """The most bytes one LZMA lump of a ``file_size``-byte BSP may inflate to (see the module docstring)."""
    return min(MAX_INFLATED_SIZE, max(MIN_INFLATE_LIMIT, INFLATE_RATIO * max(0, file_size)))


def decompress_lump(
    blob: bytes, *, where: str, expected_size: int | None = None, limit: int = MAX_INFLATED_SIZE
) -> bytes:
    """Inflate one Valve-LZMA lump; ``where`` names the file and lump for messages.

    ``expected_size`` is the size the lump directory declares (its fourCC field), when known;
    ``limit`` the most bytes the lump may inflate to (:func:`inflate_limit` of the file's size).
    """
    if len(blob) < LZMA_HEADER_SIZE or blob[:4] != b"LZMA":
        raise BspFormatError(
            f"{where}: expected an LZMA header (b'LZMA' + 13 bytes), found {blob[:4]!r} in {len(blob)} bytes"
        )
    actual_size, lzma_size = struct.unpack_from("<II", blob, 4)
    if actual_size > limit:
        raise BspFormatError(
            f"{where}: LZMA header declares {actual_size} uncompressed bytes, over the {limit}-byte limit "
            f"for a lump of this file ({len(blob)} bytes stored)"
        )
    if expected_size is not None and expected_size != actual_size:
        raise BspFormatError(
            f"{where}: lump directory declares {expected_size} uncompressed bytes, LZMA header says {actual_size}"
        )
    payload = blob[LZMA_HEADER_SIZE:]
    if lzma_size > len(payload):
        raise BspFormatError(f"{where}: LZMA header declares {lzma_size} compressed bytes, only {len(payload)} present")
    properties = bytearray(blob[12:17])
    if properties[0] >= 9 * 5 * 5:
        raise BspFormatError(f"{where}: corrupt LZMA data: property byte {properties[0]} is not a valid lc/lp/pb")
    # The dictionary never needs to be larger than the output: clamp it so that a header asking for
    # a 4 GiB dictionary does not make liblzma allocate one.
    dict_size = struct.unpack_from("<I", properties, 1)[0]
    struct.pack_into("<I", properties, 1, max(_MIN_DICT_SIZE, min(dict_size, actual_size)))
    # The .lzma size field says "unknown": liblzma then decodes until max_length and stops, as Valve's
    # decoder does at actualSize, whatever follows (an end marker, padding, or more stream). With the
    # size given instead, liblzma calls a stream that goes on past it corrupt.
    decoder = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE)
    try:
        out = decoder.decompress(bytes(properties) + _UNKNOWN_SIZE + payload, max_length=actual_size)
    except lzma.LZMAError as exc:
        raise BspFormatError(f"{where}: corrupt LZMA data: {exc}") from None
    # Short output: the stream ended (or broke off) before the declared size.
    if len(out) != actual_size:
        raise BspFormatError(f"{where}: LZMA data inflates to {len(out)} bytes, header declares {actual_size}")
    return out
