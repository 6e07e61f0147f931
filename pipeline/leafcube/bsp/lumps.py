"""Reading single lumps from a BSP file without reading the rest of it."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import numpy as np

from leafcube.bsp.header import BspHeader, LumpEntry, read_header
from leafcube.bsp.lzma import decompress_lump, inflate_limit
from leafcube.bsp.structs import HEADER_SIZE, lump_name, swapped
from leafcube.errors import BspFormatError


class BspFile:
    """An open BSP file: its header, and lumps read on demand by seeking.

    Only the header and the lumps asked for are read, so a 200 MB map costs what its few needed
    lumps cost. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.name = self.path.name
        try:
            # Only a regular file: opening a FIFO would block, and nothing else can be seeked in.
            if not stat.S_ISREG(os.stat(self.path).st_mode) and not self.path.is_dir():
                raise BspFormatError(f"{self.name}: cannot open: not a regular file")
            self._stream: BinaryIO = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        except OSError as exc:
            raise BspFormatError(f"{self.name}: cannot open: {exc.strerror}") from None
        try:
            self.size = os.fstat(self._stream.fileno()).st_size
            self.header: BspHeader = read_header(self._stream, self.name, self.size)
        except BaseException:
            self._stream.close()
            raise
        self.bytes_read = HEADER_SIZE

    def __enter__(self) -> BspFile:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        self._stream.close()

    @property
    def big_endian(self) -> bool:
        return self.header.byte_order == "big"

    def entry(self, index: int) -> LumpEntry:
        return self.header.lumps[index]

    def where(self, index: int) -> str:
        """``file: lump N (name)``, the prefix of every message about a lump."""
        return f"{self.name}: {lump_name(index)}"

    def stored_length(self, index: int) -> int:
        """The lump's length as stored (compressed length for an LZMA lump)."""
        return self.entry(index).length

    def lump_bytes(self, index: int) -> bytes:
        """The lump's (decompressed) bytes; empty for an empty lump.

        The directory entry is checked against the file before anything is read, so a claimed 2 GB
        lump in a 1 MB file costs nothing; an LZMA lump may inflate to at most
        :func:`~leafcube.bsp.lzma.inflate_limit` of the file's size. Lumps may overlap each other
        (nothing forbids it and nothing here depends on it), but not the header.
        """
        entry = self.entry(index)
        where = self.where(index)
        if entry.length == 0:
            return b""
        if entry.length < 0 or entry.offset < 0:
            raise BspFormatError(f"{where}: negative offset or length ({entry.offset}, {entry.length})")
        if entry.offset < HEADER_SIZE:
            raise BspFormatError(f"{where}: offset {entry.offset} overlaps the {HEADER_SIZE}-byte header")
        if entry.offset + entry.length > self.size:
            raise BspFormatError(
                f"{where}: expected {entry.length} bytes at offset {entry.offset}, "
                f"file ends at {self.size} (truncated?)"
            )
        blob = self._read_exact(entry.offset, entry.length, where)
        if entry.compressed:
            return decompress_lump(
                blob, where=where, expected_size=entry.uncompressed_size, limit=inflate_limit(self.size)
            )
        return blob

    def read_at(self, offset: int, length: int, where: str) -> bytes:
        """``length`` bytes at file ``offset`` (a range inside a lump, such as a game lump), checked
        against the file before anything is read and counted in :attr:`bytes_read`."""
        if offset < HEADER_SIZE or length < 0 or offset + length > self.size:
            raise BspFormatError(
                f"{where}: expected {length} bytes at offset {offset}, the file holds {self.size} "
                f"(the {HEADER_SIZE}-byte header excluded)"
            )
        return self._read_exact(offset, length, where)

    def _read_exact(self, offset: int, length: int, where: str) -> bytes:
        try:
            self._stream.seek(offset)
            blob = self._stream.read(length)
        except OSError as exc:
            raise BspFormatError(f"{where}: cannot read: {exc.strerror or exc}") from None
        self.bytes_read += len(blob)
        if len(blob) != length:  # the file shrank after it was opened
            raise BspFormatError(f"{where}: expected {length} bytes at offset {offset}, read {len(blob)} (truncated?)")
        return blob

    def lump_array(self, index: int, dtype: np.dtype) -> np.ndarray:
        """The lump as a read-only structured array of little-endian ``dtype`` records.

        Big-endian files are read through the byte-swapped dtype and converted, so callers always
        see native little-endian values.
        """
        data = self.lump_bytes(index)
        if len(data) % dtype.itemsize:
            raise BspFormatError(
                f"{self.where(index)}: expected a multiple of {dtype.itemsize} bytes "
                f"({dtype.itemsize}-byte records), found {len(data)}"
            )
        if self.big_endian:
            return np.frombuffer(data, dtype=swapped(dtype)).astype(dtype)
        return np.frombuffer(data, dtype=dtype)
