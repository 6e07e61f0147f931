"""The map's pakfile (lump 40): a zip archive of files packed into the BSP, read by seeking.

Custom content (baked static prop lighting ``sp_[hdr_]<n>.vhv``, cubemaps, sometimes models) is
packed here by vbsp, vrad and bspzip. The zip's offsets count from the start of the lump. Entries
are usually *stored*; newer games (CS:GO's ``bspzip -repack``) use LZMA (zip method 14). What
Python's zipfile reads is read: stored (0), deflate (8), bzip2 (12) and LZMA (14, the zip
specification's 4-byte header and properties, or Valve's 17-byte lump header); any other method
and encrypted entries are refused by name.

Safety: the central directory is read by :mod:`zipfile` through a view of lump 40 that never
returns (or allocates) more than the lump holds, so a lying end-of-central-directory record costs a
:class:`~leafcube.errors.BspFormatError` naming lump 40, never a large allocation. Entries are
decoded here, not by ``zipfile``: an entry whose declared size is over the caller's ``limit`` is
refused before anything is read, and every decoder stops one byte past the declared size
(``max_length``), so a lying header (a "zip bomb") costs at most ``limit + 1`` bytes. The data must
inflate to exactly the declared size and match the stored CRC-32.

Names are compared case-insensitively with ``\\`` taken as ``/`` (:func:`normalize_name`); a name
that occurs twice (so compared) resolves to the first in central-directory order, with a warning.
An absent or empty lump 40 is an empty pakfile; a non-empty lump that is not a zip is refused.
"""

from __future__ import annotations

import bz2
import io
import lzma
import struct
import zipfile
import zlib
from typing import Final

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.lzma import decompress_lump
from leafcube.bsp.structs import HEADER_SIZE, LUMP_PAKFILE, lump_name
from leafcube.errors import BspFormatError

ZIP_STORED: Final = 0
ZIP_DEFLATED: Final = 8
ZIP_BZIP2: Final = 12
ZIP_LZMA: Final = 14
SUPPORTED_METHODS: Final = (ZIP_STORED, ZIP_DEFLATED, ZIP_BZIP2, ZIP_LZMA)
# Names for the methods of the zip specification (APPNOTE 4.4.5), so a refusal can say which one.
METHOD_NAMES: Final[dict[int, str]] = {
    0: "stored",
    1: "shrunk",
    2: "reduced (1)",
    3: "reduced (2)",
    4: "reduced (3)",
    5: "reduced (4)",
    6: "imploded",
    8: "deflate",
    9: "deflate64",
    10: "PKWARE implode",
    12: "bzip2",
    14: "LZMA",
    18: "IBM TERSE",
    19: "IBM LZ77",
    20: "zstd (old id)",
    93: "zstd",
    94: "MP3",
    95: "xz",
    96: "JPEG",
    97: "WavPack",
    98: "PPMd",
    99: "AES-encrypted",
}
LOCAL_HEADER: Final = struct.Struct("<4s22xHH")  # signature, (version .. sizes), name length, extra length
LOCAL_SIGNATURE: Final = b"PK\x03\x04"
_MIN_DICT_SIZE: Final = 4096  # liblzma's minimum LZMA dictionary

# Everything the zipfile module (and the struct and codec modules under it) raises for a malformed
# archive; BspFormatError from the lump view passes through unchanged.
_ZIP_ERRORS: Final = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    OSError,
    EOFError,
    ValueError,  # also UnicodeDecodeError (a name flagged UTF-8 that is not)
    struct.error,
    NotImplementedError,
    OverflowError,
    IndexError,
    KeyError,
)


def normalize_name(name: str) -> str:
    """The form names are compared in: lower case, ``/`` separators, no leading ``./`` or ``/``."""
    out = name.replace("\\", "/").lower()
    while out.startswith("./"):
        out = out[2:]
    return out.lstrip("/")


def method_name(method: int) -> str:
    """``"deflate64 (method 9)"``: a zip compression method as messages name it."""
    return f"{METHOD_NAMES.get(method, 'unknown')} (method {method})"


class _LumpView(io.RawIOBase):
    """A read-only, seekable view of ``length`` bytes at ``base`` of an open BSP, read through
    :meth:`BspFile.read_at`: a read never returns or allocates more than the view holds."""

    def __init__(self, bsp: BspFile, base: int, length: int, where: str) -> None:
        super().__init__()
        self._bsp, self._base, self._length, self._where = bsp, base, length, where
        self._pos = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        start = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self._length}[whence]
        if start + offset < 0:
            raise OSError(f"seek to {start + offset}, before the start of the lump")
        self._pos = start + offset
        return self._pos

    def read(self, size: int | None = -1) -> bytes:
        left = max(0, self._length - self._pos)
        n = left if size is None or size < 0 else min(size, left)
        if n == 0:
            return b""
        try:
            blob = self._bsp.read_at(self._base + self._pos, n, self._where)
        except ValueError:  # the BspFile was closed
            raise BspFormatError(f"{self._where}: read after the BSP file was closed") from None
        self._pos += n
        return blob

    def readinto(self, buffer: memoryview) -> int:  # type: ignore[override]
        blob = self.read(len(buffer))
        buffer[: len(blob)] = blob
        return len(blob)

    def readall(self) -> bytes:
        return self.read(-1)


class Pakfile:
    """The entries of a map's pakfile, read on demand.

    :attr:`names` are the entry names as stored, in central-directory order. The entries' bytes are
    read through the :class:`BspFile` the pakfile was opened from: use the pakfile while that file
    is open (a read after it was closed is a BspFormatError). :attr:`warnings` lists what was
    odd but not fatal (duplicate names).
    """

    def __init__(self, stream: io.RawIOBase | io.BytesIO | None, length: int, where: str) -> None:
        self.where = where
        self._stream = stream
        self._length = length
        self._infos: tuple[zipfile.ZipInfo, ...] = ()
        self._index: dict[str, int] = {}
        if stream is not None and length > 0:
            try:
                archive = zipfile.ZipFile(stream)
                self._infos = tuple(archive.infolist())
            except BspFormatError:
                raise
            except _ZIP_ERRORS as exc:
                raise BspFormatError(
                    f"{where}: expected a zip archive ({length} bytes), found a damaged one: {exc}"
                ) from None
        duplicates: list[tuple[int, int]] = []  # (entry, the earlier entry of its name)
        for i, info in enumerate(self._infos):
            key = normalize_name(info.filename)
            if key in self._index:
                duplicates.append((i, self._index[key]))
                continue
            self._index[key] = i
        self.names: tuple[str, ...] = tuple(info.filename for info in self._infos)
        self.warnings: tuple[str, ...] = ()
        if duplicates:  # one warning however many: a hostile zip may repeat a name thousands of times
            i, first = duplicates[0]
            more = f" ({len(duplicates) - 1} more entries repeat a name)" if len(duplicates) > 1 else ""
            self.warnings = (
                f"{where}: entry {i} {self._infos[i].filename!r} has the name of entry {first} "
                f"{self._infos[first].filename!r} (names compare case-insensitively); the first is used{more}",
            )

    @classmethod
    def from_bytes(cls, data: bytes, *, where: str) -> Pakfile:
        """A pakfile over zip bytes held in memory (a decompressed lump 40, or a test's archive)."""
        return cls(io.BytesIO(data), len(data), where)

    def __len__(self) -> int:
        return len(self._infos)

    def find(self, name: str) -> str | None:
        """The stored name of the entry called ``name`` (case-insensitively, ``\\`` as ``/``), or None."""
        i = self._index.get(normalize_name(name))
        return None if i is None else self._infos[i].filename

    def size(self, name: str) -> int:
        """The entry's declared uncompressed size in bytes (KeyError when there is no such entry)."""
        return self._info(name).file_size

    def _info(self, name: str) -> zipfile.ZipInfo:
        i = self._index.get(normalize_name(name))
        if i is None:
            raise KeyError(f"{self.where}: no entry named {name!r}")
        return self._infos[i]

    def read(self, name: str, *, limit: int) -> bytes:
        """The entry's bytes, at most ``limit`` of them.

        Raises KeyError when there is no entry called ``name`` (look it up with :meth:`find`), and
        BspFormatError naming lump 40 and the entry when its declared size is over ``limit`` (nothing
        is read then), its method is unsupported or it is encrypted, its local header or data lies
        outside the lump, or its data does not decode to the declared size and CRC-32.
        """
        info = self._info(name)
        where = f"{self.where}: entry {info.filename!r}"
        if info.file_size > limit:
            raise BspFormatError(
                f"{where}: declares {info.file_size} bytes, over the {limit}-byte limit for this file; not read"
            )
        if info.flag_bits & 0x1:
            raise BspFormatError(f"{where}: encrypted (flag bit 0); encrypted entries are not read")
        if info.compress_type not in SUPPORTED_METHODS:
            supported = ", ".join(method_name(m) for m in SUPPORTED_METHODS)
            raise BspFormatError(
                f"{where}: compressed with {method_name(info.compress_type)}; expected one of {supported}"
            )
        data = self._raw(info, where)
        out = _decode(info, data, where)
        if len(out) != info.file_size:
            raise BspFormatError(
                f"{where}: expected {info.file_size} bytes ({method_name(info.compress_type)}), "
                f"the data holds {'more' if len(out) > info.file_size else len(out)}"
            )
        crc = zlib.crc32(out)
        if crc != info.CRC:
            raise BspFormatError(f"{where}: CRC-32 {crc:08x} of the data, the directory says {info.CRC:08x}")
        return out

    def _raw(self, info: zipfile.ZipInfo, where: str) -> bytes:
        """The entry's stored (compressed) bytes, after its local header, checked against the lump."""
        assert self._stream is not None  # an entry exists, so the archive was read
        start = info.header_offset
        if start < 0 or start + LOCAL_HEADER.size > self._length:
            raise BspFormatError(f"{where}: local header at byte {start} lies outside the {self._length}-byte lump")
        try:
            self._stream.seek(start)
            head = self._stream.read(LOCAL_HEADER.size)
        except BspFormatError:
            raise
        except OSError as exc:
            raise BspFormatError(f"{where}: cannot read the local header: {exc}") from None
        signature, name_length, extra_length = LOCAL_HEADER.unpack(head)
        if signature != LOCAL_SIGNATURE:
            raise BspFormatError(
                f"{where}: expected a local header ({LOCAL_SIGNATURE!r}) at byte {start}, found {signature!r}"
            )
        begin = start + LOCAL_HEADER.size + name_length + extra_length
        if begin + info.compress_size > self._length:
            raise BspFormatError(
                f"{where}: {info.compress_size} stored bytes at byte {begin} run past the end of the "
                f"{self._length}-byte lump"
            )
        self._stream.seek(begin)
        data = self._stream.read(info.compress_size)
        if len(data) != info.compress_size:
            raise BspFormatError(f"{where}: expected {info.compress_size} stored bytes, read {len(data)}")
        return data


def _decode(info: zipfile.ZipInfo, data: bytes, where: str) -> bytes:
    """Decode one entry's data, stopping one byte past its declared size whatever the stream says."""
    size, method = info.file_size, info.compress_type
    cap = size + 1  # one byte more than declared: enough to tell that the entry lies
    try:
        if method == ZIP_STORED:
            return data[:cap]
        if method == ZIP_DEFLATED:
            return zlib.decompressobj(-15).decompress(data, cap)
        if method == ZIP_BZIP2:
            return bz2.BZ2Decompressor().decompress(data, max_length=cap)
        if data[:4] == b"LZMA":
            # [inferred] a Valve lump-style header (b"LZMA", sizes, properties) in place of the zip
            # one: no zip LZMA header starts so (it would be LZMA SDK version 76.90); bounded by size
            return decompress_lump(data, where=where, limit=size)
        return _lzma_decoder(data, size, where).decompress(data[4 + _lzma_props_size(data, where) :], max_length=cap)
    except (zlib.error, OSError, EOFError, lzma.LZMAError, ValueError) as exc:
        raise BspFormatError(f"{where}: corrupt {method_name(method)} data: {exc}") from None


def _lzma_props_size(data: bytes, where: str) -> int:
    if len(data) < 4:
        raise BspFormatError(f"{where}: expected the 4-byte LZMA (method 14) header, found {len(data)} bytes")
    return int(struct.unpack_from("<H", data, 2)[0])


def _lzma_decoder(data: bytes, size: int, where: str) -> lzma.LZMADecompressor:
    """A raw LZMA1 decoder for a zip method-14 entry: uint8 major, minor version, uint16 properties
    size (5), then lc/lp/pb and the uint32 dictionary size; the dictionary is clamped to the output
    size (a stream never refers further back than its own output), so a lying one costs nothing."""
    props_size = _lzma_props_size(data, where)
    if props_size != 5 or len(data) < 9:
        raise BspFormatError(
            f"{where}: expected 5 LZMA property bytes after the 4-byte header, found a size of {props_size} "
            f"in {len(data)} bytes"
        )
    lclppb = data[4]
    if lclppb >= 9 * 5 * 5:
        raise BspFormatError(f"{where}: corrupt LZMA data: property byte {lclppb} is not a valid lc/lp/pb")
    dict_size = int(struct.unpack_from("<I", data, 5)[0])
    lzma_filter = {
        "id": lzma.FILTER_LZMA1,
        "dict_size": max(_MIN_DICT_SIZE, min(dict_size, size)),
        "lc": lclppb % 9,
        "lp": (lclppb // 9) % 5,
        "pb": lclppb // 45,
    }
    return lzma.LZMADecompressor(format=lzma.FORMAT_RAW, filters=[lzma_filter])


def pakfile_where(bsp: BspFile) -> str:
    """``file: lump 40 (pakfile)``, the prefix of every message about the pakfile."""
    return f"{bsp.name}: {lump_name(LUMP_PAKFILE)}"


def open_pakfile(bsp: BspFile) -> Pakfile:
    """The pakfile of an open BSP; empty when lump 40 is absent or empty.

    Only the zip's end record and central directory are read now; entries are read by
    :meth:`Pakfile.read` through ``bsp`` (keep it open). A lump 40 that lies outside the file or is
    not a zip is a BspFormatError naming lump 40. An LZMA-compressed lump 40 (the BSP's own lump
    compression, unusual for the pakfile) is inflated whole, within the reader's usual limit.
    """
    entry = bsp.entry(LUMP_PAKFILE)
    where = pakfile_where(bsp)
    if entry.length == 0:
        return Pakfile(None, 0, where)
    if entry.offset < HEADER_SIZE or entry.length < 0 or entry.offset + entry.length > bsp.size:
        raise BspFormatError(
            f"{where}: fileofs {entry.offset} + filelen {entry.length} lies outside the file's {bsp.size} "
            f"bytes (or in its {HEADER_SIZE}-byte header)"
        )
    if entry.compressed:
        data = bsp.lump_bytes(LUMP_PAKFILE)
        return Pakfile(io.BytesIO(data), len(data), where)
    return Pakfile(_LumpView(bsp, entry.offset, entry.length, where), entry.length, where)


__all__ = [
    "LUMP_PAKFILE",
    "METHOD_NAMES",
    "SUPPORTED_METHODS",
    "Pakfile",
    "method_name",
    "normalize_name",
    "open_pakfile",
    "pakfile_where",
]
