"""The game lump directory (lump 35) and one game lump's bytes, read by seeking.

Lump 35 starts with an int32 ``lumpCount`` and that many 16-byte ``dgamelump_t`` entries
(:data:`~leafcube.bsp.structs.DGAMELUMP_T`): id (FourCC), flags, version, fileofs, filelen. Each
game lump's bytes lie at ``fileofs``:

- absolute in the file on PC; relative to the start of lump 35 in the Xbox 360 file (the
  big-endian ``PSBV`` maps), so a big-endian file's offsets are taken as relative, a little-endian
  file's as absolute (:attr:`GameLumpDirectory.relative`);
- with ``flags & 1`` the bytes are Valve-LZMA compressed (the 17-byte header of compressed lumps),
  ``filelen`` is the *uncompressed* size, and the stored (compressed) size is the next entry's
  ``fileofs`` minus this one's (vbsp appends a terminal entry with id 0 for that). A compressed
  game lump with no entry after it is refused: its stored size is unknown.

Nothing is read until asked for: :func:`read_game_lump_directory` reads the 4-byte count and the
directory; :func:`game_lump_bytes` reads one game lump. Every offset and length is checked against
the file before it is used, so a lying directory costs a :class:`~leafcube.errors.BspFormatError`
naming the lump and the field, never a large allocation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.lzma import decompress_lump, inflate_limit
from leafcube.bsp.structs import (
    DGAMELUMP_T,
    GAMELUMP_FLAG_COMPRESSED,
    HEADER_SIZE,
    LUMP_GAME_LUMP,
    LZMA_HEADER_SIZE,
    swapped,
)
from leafcube.errors import BspFormatError


def fourcc_text(game_lump_id: int) -> str:
    """``'sprp'`` for the int32 id of the static prop lump; non-printable bytes as ``\\xNN``."""
    raw = int(game_lump_id).to_bytes(4, "big", signed=True)
    return "".join(chr(b) if 0x20 <= b < 0x7F else f"\\x{b:02x}" for b in raw)


@dataclass(frozen=True)
class GameLumpDirectory:
    """The entries of lump 35 as stored (``fileofs`` as the file holds it: see :attr:`relative`).

    ``entries`` is a read-only :data:`DGAMELUMP_T` array in native little-endian values.
    """

    entries: np.ndarray
    relative: bool  # fileofs counts from the start of lump 35 (the Xbox 360 file), not the file
    base: int  # the offset of lump 35 in the file

    def find(self, game_lump_id: int) -> list[int]:
        """The indices of every entry with this id, in directory order."""
        return [int(i) for i in np.flatnonzero(self.entries["id"] == game_lump_id)]

    def absolute_offset(self, index: int) -> int:
        """Entry ``index``'s ``fileofs`` as an offset in the file."""
        offset = int(self.entries[index]["fileofs"])
        return self.base + offset if self.relative else offset


def _where(bsp: BspFile) -> str:
    return bsp.where(LUMP_GAME_LUMP)


def read_game_lump_directory(bsp: BspFile) -> GameLumpDirectory:
    """Lump 35's directory; empty when lump 35 is. Raises BspFormatError for a lump 35 that is
    compressed as a whole, lies outside the file, or is too short for its ``lumpCount``."""
    entry = bsp.entry(LUMP_GAME_LUMP)
    where = _where(bsp)
    empty = np.zeros(0, DGAMELUMP_T)
    empty.flags.writeable = False
    if entry.length == 0:
        return GameLumpDirectory(empty, bsp.big_endian, entry.offset)
    if entry.compressed:
        raise BspFormatError(
            f"{where}: compressed as a whole (fourCC {entry.uncompressed_size}); "
            "game lumps are compressed one by one, the directory never is"
        )
    if entry.offset < HEADER_SIZE or entry.length < 0:
        raise BspFormatError(f"{where}: fileofs {entry.offset} / filelen {entry.length} is not a lump in this file")
    if entry.length < 4 or entry.offset + entry.length > bsp.size:
        raise BspFormatError(
            f"{where}: filelen {entry.length} at fileofs {entry.offset}: expected at least the 4-byte "
            f"lumpCount, within the file's {bsp.size} bytes"
        )
    int32 = ">i4" if bsp.big_endian else "<i4"
    count = int(np.frombuffer(bsp.read_at(entry.offset, 4, where), dtype=int32)[0])
    need = 4 + DGAMELUMP_T.itemsize * count
    if count < 0:
        raise BspFormatError(f"{where}: lumpCount {count} is negative")
    if need > entry.length:
        raise BspFormatError(
            f"{where}: lumpCount {count} needs {need} bytes of directory, the lump holds {entry.length}"
        )
    raw = bsp.read_at(entry.offset + 4, need - 4, where)
    if bsp.big_endian:
        entries = np.frombuffer(raw, dtype=swapped(DGAMELUMP_T)).astype(DGAMELUMP_T)
    else:
        entries = np.frombuffer(raw, dtype=DGAMELUMP_T).copy()
    entries.flags.writeable = False
    return GameLumpDirectory(entries, bsp.big_endian, entry.offset)


def game_lump_bytes(bsp: BspFile, directory: GameLumpDirectory, index: int) -> bytes:
    """The (decompressed) bytes of directory entry ``index``.

    Refused (BspFormatError naming the game lump and the field): a negative ``filelen`` or
    ``fileofs``, bytes outside the file or in its header, a compressed game lump whose stored size
    (the next entry's ``fileofs`` minus this one's) is missing, below the LZMA header or outside the
    file, and LZMA data that does not inflate to ``filelen`` or would inflate past
    :func:`~leafcube.bsp.lzma.inflate_limit` of the file's size.
    """
    row = directory.entries[index]
    name = fourcc_text(int(row["id"]))
    where = f"{_where(bsp)}: game lump {index} '{name}'"
    fileofs, filelen = int(row["fileofs"]), int(row["filelen"])
    if filelen < 0:
        raise BspFormatError(f"{where}: filelen {filelen} is negative")
    if fileofs < 0:
        raise BspFormatError(f"{where}: fileofs {fileofs} is negative")
    if filelen == 0:
        return b""
    start = directory.absolute_offset(index)
    kind = "relative to lump 35" if directory.relative else "absolute"
    if not int(row["flags"]) & GAMELUMP_FLAG_COMPRESSED:
        if start < HEADER_SIZE or start + filelen > bsp.size:
            raise BspFormatError(
                f"{where}: fileofs {fileofs} ({kind}) + filelen {filelen} lies outside the file's "
                f"{bsp.size} bytes (or in its header)"
            )
        return bsp.read_at(start, filelen, where)
    if index + 1 >= len(directory.entries):
        raise BspFormatError(
            f"{where}: compressed (flags 0x1) but the last entry: its stored size is the next entry's "
            "fileofs minus this one's, and there is no next entry"
        )
    stored = int(directory.entries[index + 1]["fileofs"]) - fileofs
    if stored < LZMA_HEADER_SIZE:
        raise BspFormatError(
            f"{where}: compressed size {stored} (the next entry's fileofs minus this fileofs {fileofs}) "
            f"is below the {LZMA_HEADER_SIZE}-byte LZMA header"
        )
    if start < HEADER_SIZE or start + stored > bsp.size:
        raise BspFormatError(
            f"{where}: fileofs {fileofs} ({kind}) + compressed size {stored} lies outside the file's {bsp.size} bytes"
        )
    limit = inflate_limit(bsp.size)
    if filelen > limit:
        raise BspFormatError(f"{where}: filelen {filelen} (uncompressed) is over the {limit}-byte limit for this file")
    blob = bsp.read_at(start, stored, where)
    return decompress_lump(blob, where=where, expected_size=filelen, limit=limit)
