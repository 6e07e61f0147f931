"""The pakfile (lump 40): designed zips in every supported method, case-insensitive names, the
real maps' pakfiles, and hostile archives (damaged or truncated directories, lying sizes, unsupported
methods), each refused with a BspFormatError naming lump 40, without a large allocation."""

from __future__ import annotations

import io
import re
import struct
import tracemalloc
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest

from conftest import SHARED_MAPS, require_real_maps
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.pakfile import LUMP_PAKFILE, Pakfile, normalize_name, open_pakfile
from leafcube.errors import BspFormatError
from leafcube.testing.builder import Lump, valve_lzma_compress, write_bsp

PAYLOAD = bytes(range(256)) * 40  # 10,240 bytes that every method compresses a little
LIMIT = 1 << 20


def _zip(entries: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=method) as archive:
        for name, data in entries.items():
            archive.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)), data, compress_type=method)
    return out.getvalue()


def _map(tmp_path: Path, pak: bytes, *, compress: bool = False) -> Path:
    path = tmp_path / "pak.bsp"
    path.write_bytes(write_bsp({LUMP_PAKFILE: Lump(pak, compress=compress)}))
    return path


@pytest.mark.parametrize(
    "method",
    [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA],
    ids=["stored", "deflate", "bzip2", "lzma"],
)
@pytest.mark.parametrize("lump_lzma", [False, True], ids=["plain-lump", "lzma-lump"])
def test_methods(method: int, lump_lzma: bool, tmp_path: Path) -> None:
    path = _map(
        tmp_path,
        _zip({"sp_hdr_0.vhv": PAYLOAD, "Materials\\Maps\\X.vmt": b"x", "empty.txt": b""}, method),
        compress=lump_lzma,
    )
    with BspFile(path) as bsp:
        pak = open_pakfile(bsp)
        assert pak.names == ("sp_hdr_0.vhv", "Materials\\Maps\\X.vmt", "empty.txt") and len(pak) == 3
        assert pak.read("sp_hdr_0.vhv", limit=len(PAYLOAD)) == PAYLOAD
        assert pak.read("SP_HDR_0.VHV", limit=LIMIT) == PAYLOAD
        assert pak.find("materials/maps/x.vmt") == "Materials\\Maps\\X.vmt"
        assert pak.read("materials/maps/x.vmt", limit=1) == b"x"
        assert pak.read("empty.txt", limit=0) == b""
        assert pak.find("sp_0.vhv") is None and pak.warnings == ()
        assert pak.size("sp_hdr_0.vhv") == len(PAYLOAD)
        with pytest.raises(KeyError, match=r"sp_0\.vhv"):
            pak.read("sp_0.vhv", limit=LIMIT)


@pytest.mark.parametrize(
    ("name", "normal"),
    [("A/B.MDL", "a/b.mdl"), ("a\\b\\c.vtx", "a/b/c.vtx"), ("./x.vhv", "x.vhv"), ("/x", "x"), ("x/", "x/")],
)
def test_normalize_name(name: str, normal: str) -> None:
    assert normalize_name(name) == normal


def test_absent_lump_is_an_empty_pakfile(tmp_path: Path) -> None:
    path = tmp_path / "none.bsp"
    path.write_bytes(write_bsp({}))
    with BspFile(path) as bsp:
        pak = open_pakfile(bsp)
    assert pak.names == () and len(pak) == 0 and pak.find("sp_0.vhv") is None and pak.warnings == ()


def test_empty_zip(tmp_path: Path) -> None:
    with BspFile(_map(tmp_path, _zip({}))) as bsp:
        assert open_pakfile(bsp).names == ()


def test_duplicate_names_resolve_to_the_first_with_a_warning(tmp_path: Path) -> None:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        archive.writestr("sp_0.vhv", b"first")
        archive.writestr("SP_0.vhv", b"second")
    with BspFile(_map(tmp_path, out.getvalue())) as bsp:
        pak = open_pakfile(bsp)
        assert pak.read("sp_0.vhv", limit=10) == b"first" and pak.find("Sp_0.VHV") == "sp_0.vhv"
    assert len(pak.warnings) == 1 and "'SP_0.vhv'" in pak.warnings[0] and "lump 40" in pak.warnings[0]


def test_read_after_close_is_an_error(tmp_path: Path) -> None:
    with BspFile(_map(tmp_path, _zip({"a": b"abc"}))) as bsp:
        pak = open_pakfile(bsp)
    with pytest.raises(BspFormatError, match="closed"):
        pak.read("a", limit=10)


def test_only_the_directory_is_read_on_open(tmp_path: Path) -> None:
    big = b"\x01" * 300_000
    with BspFile(_map(tmp_path, _zip({"big.bin": big, "small": b"s"}))) as bsp:
        before = bsp.bytes_read
        pak = open_pakfile(bsp)
        assert bsp.bytes_read - before < 70_000  # the end record search and the directory, not the data
        assert pak.read("small", limit=1) == b"s"
        assert bsp.bytes_read - before < 70_100


# --------------------------------------------------------------------------------------------
# Hostile archives: (how to damage the zip bytes, the words the message must hold, when: open or read)

Damage = Callable[[bytes], bytes]


def _eocd(data: bytes) -> int:
    return data.rindex(b"PK\x05\x06")


def _cd(data: bytes) -> int:
    return data.index(b"PK\x01\x02")


def _patch(at: Callable[[bytes], int], offset: int, fmt: str, value: int) -> Damage:
    def damage(data: bytes) -> bytes:
        raw = bytearray(data)
        struct.pack_into(fmt, raw, at(data) + offset, value)
        return bytes(raw)

    return damage


HOSTILE: list[tuple[str, Damage, int, str | None, str]] = [
    # id, damage, method, expected words, when
    ("not-a-zip", lambda d: b"\x00" * 64, zipfile.ZIP_STORED, "damaged", "open"),
    ("truncated-end", lambda d: d[:-10], zipfile.ZIP_STORED, "damaged", "open"),
    ("truncated-half", lambda d: d[: len(d) // 2], zipfile.ZIP_STORED, "damaged", "open"),
    ("cd-offset-past-end", _patch(_eocd, 16, "<I", 0x7FFFFFF0), zipfile.ZIP_STORED, "outside", "read"),
    ("cd-size-huge", _patch(_eocd, 12, "<I", 0xFFFFFFF0), zipfile.ZIP_STORED, "damaged", "open"),
    ("cd-count-huge", _patch(_eocd, 10, "<H", 0xFFFF), zipfile.ZIP_STORED, None, "read"),  # zipfile reads by size
    ("cd-signature", _patch(_cd, 0, "<I", 0x12345678), zipfile.ZIP_STORED, "damaged", "open"),
    ("name-length-huge", _patch(_cd, 28, "<H", 0xFFFF), zipfile.ZIP_STORED, None, "read"),  # cut at the directory end
    ("size-over-limit", _patch(_cd, 24, "<I", 0xFFFFFFF0), zipfile.ZIP_STORED, "over the", "read"),
    ("stored-size-lies-small", _patch(_cd, 24, "<I", 100), zipfile.ZIP_STORED, "holds more", "read"),
    ("deflate-size-lies-small", _patch(_cd, 24, "<I", 100), zipfile.ZIP_DEFLATED, "holds more", "read"),
    ("lzma-size-lies-small", _patch(_cd, 24, "<I", 100), zipfile.ZIP_LZMA, "holds more", "read"),
    ("bzip2-size-lies-small", _patch(_cd, 24, "<I", 100), zipfile.ZIP_BZIP2, "holds more", "read"),
    ("deflate-size-lies-large", _patch(_cd, 24, "<I", 20_000), zipfile.ZIP_DEFLATED, "expected 20000", "read"),
    ("compressed-size-past-lump", _patch(_cd, 20, "<I", 0x7FFFFFF0), zipfile.ZIP_DEFLATED, "past the end", "read"),
    ("local-offset-past-lump", _patch(_cd, 42, "<I", 0x7FFFFFF0), zipfile.ZIP_STORED, "outside", "read"),
    ("local-signature", _patch(lambda d: 0, 0, "<I", 0x12345678), zipfile.ZIP_STORED, "local header", "read"),
    ("crc", _patch(_cd, 16, "<I", 0xDEADBEEF), zipfile.ZIP_STORED, "CRC-32", "read"),
    ("deflate64", _patch(_cd, 10, "<H", 9), zipfile.ZIP_STORED, "deflate64 (method 9)", "read"),
    ("ppmd", _patch(_cd, 10, "<H", 98), zipfile.ZIP_STORED, "PPMd (method 98)", "read"),
    ("encrypted", _patch(_cd, 8, "<H", 1), zipfile.ZIP_STORED, "encrypted", "read"),
    (
        "deflate-garbage",
        lambda d: d.replace(d[60:90], b"\xff" * 30, 1),
        zipfile.ZIP_DEFLATED,
        "corrupt deflate",
        "read",
    ),
    ("lzma-props-size", _patch(lambda d: 0, 30 + 12 + 2, "<H", 7), zipfile.ZIP_LZMA, "property bytes", "read"),
    ("lzma-lclppb", _patch(lambda d: 0, 30 + 12 + 4, "<B", 250), zipfile.ZIP_LZMA, "lc/lp/pb", "read"),
    ("lzma-dict-4g", _patch(lambda d: 0, 30 + 12 + 5, "<I", 0xFFFFFFFF), zipfile.ZIP_LZMA, None, "read"),
]


@pytest.mark.parametrize(("damage", "method", "words", "when"), [h[1:] for h in HOSTILE], ids=[h[0] for h in HOSTILE])
def test_hostile(damage: Damage, method: int, words: str | None, when: str, tmp_path: Path) -> None:
    """Each damaged archive is refused at the stage given, naming lump 40, with at most ~2 MB allocated."""
    good = _zip({"sp_hdr_0.vhv": PAYLOAD}, method)  # the only entry: its local header is at byte 0, name 12 bytes
    path = _map(tmp_path, damage(good))
    tracemalloc.start()
    try:
        with BspFile(path) as bsp:
            if words is None:  # harmless damage: still reads
                assert open_pakfile(bsp).read("sp_hdr_0.vhv", limit=LIMIT) == PAYLOAD
                return
            if when == "open":
                with pytest.raises(BspFormatError, match=re.escape(words)) as info:
                    open_pakfile(bsp)
            else:
                pak = open_pakfile(bsp)
                with pytest.raises(BspFormatError, match=re.escape(words)) as info:
                    pak.read("sp_hdr_0.vhv", limit=LIMIT)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "pak.bsp: lump 40 (pakfile)" in str(info.value)
    assert peak < 2 << 20, f"{peak} bytes allocated"


def test_entry_over_the_limit_is_not_inflated(tmp_path: Path) -> None:
    """A truthful 8 MB entry asked for with a 1 KB limit: refused before a byte of it is read."""
    bomb = _zip({"bomb": b"\x00" * (8 << 20)}, zipfile.ZIP_DEFLATED)
    with BspFile(_map(tmp_path, bomb)) as bsp:
        pak = open_pakfile(bsp)
        before = bsp.bytes_read
        with pytest.raises(BspFormatError, match="8388608 bytes, over the 1024-byte limit"):
            pak.read("bomb", limit=1024)
        assert bsp.bytes_read == before


def test_lump_outside_the_file(tmp_path: Path) -> None:
    data = bytearray(write_bsp({LUMP_PAKFILE: _zip({"a": b"a"})}))
    struct.pack_into("<i", data, 8 + 16 * LUMP_PAKFILE + 4, 1 << 30)  # filelen
    path = tmp_path / "pak.bsp"
    path.write_bytes(bytes(data))
    with BspFile(path) as bsp, pytest.raises(BspFormatError, match=r"lump 40 \(pakfile\): fileofs .* outside"):
        open_pakfile(bsp)


def test_lzma_entry_with_valve_lump_header() -> None:
    """A method-14 entry whose data has Valve's 17-byte lump header instead of the zip one: stored
    as is, then the method, uncompressed size and CRC patched in the local and central headers."""
    raw = bytearray(_zip({"sp_hdr_0.vhv": valve_lzma_compress(PAYLOAD)}, zipfile.ZIP_STORED))
    cd = raw.index(b"PK\x01\x02")
    for local, central, fmt, value in (
        (8, 10, "<H", zipfile.ZIP_LZMA),
        (14, 16, "<I", zlib.crc32(PAYLOAD)),
        (22, 24, "<I", len(PAYLOAD)),
    ):
        struct.pack_into(fmt, raw, local, value)
        struct.pack_into(fmt, raw, cd + central, value)
    pak = Pakfile.from_bytes(bytes(raw), where="t: lump 40 (pakfile)")
    assert pak.read("sp_hdr_0.vhv", limit=LIMIT) == PAYLOAD
    with pytest.raises(BspFormatError, match="over the 100-byte limit"):
        pak.read("sp_hdr_0.vhv", limit=100)


def test_from_bytes() -> None:
    pak = Pakfile.from_bytes(_zip({"x/Y.vhv": b"yy"}), where="test: lump 40 (pakfile)")
    assert pak.find("X/y.VHV") == "x/Y.vhv" and pak.read("x/y.vhv", limit=2) == b"yy"


# --------------------------------------------------------------------------------------------
# Real maps: entry counts, baked-lighting files, every entry decodes to its CRC

REAL: list[tuple[str, int, int, int]] = [
    # map (under ../shared), entries, sp_N.vhv, sp_hdr_N.vhv
    ("maps/itemtest.bsp", 291, 138, 138),
    ("maps/map_cannals_escape01.bsp", 44, 0, 27),
    ("maps/multiplayertest01.bsp", 12, 0, 10),
    ("maps/mp_lobby_tf2.bsp", 0, 0, 0),
    ("maps/2000_csgo.bsp", 10, 0, 0),
    ("props/maps/elc_servers.bsp", 28, 0, 27),
]


@pytest.mark.parametrize(("name", "entries", "ldr", "hdr"), REAL, ids=[Path(r[0]).stem for r in REAL])
def test_real_pakfiles(name: str, entries: int, ldr: int, hdr: int) -> None:
    require_real_maps()
    path = SHARED_MAPS.parent / name
    if not path.is_file():
        pytest.fail(f"{path} is missing from the shared test data", pytrace=False)
    with BspFile(path) as bsp:
        pak = open_pakfile(bsp)
        lower = [normalize_name(n) for n in pak.names]
        assert len(pak) == entries and pak.warnings == ()
        assert sum(n.startswith("sp_") and not n.startswith("sp_hdr_") and n.endswith(".vhv") for n in lower) == ldr
        assert sum(n.startswith("sp_hdr_") and n.endswith(".vhv") for n in lower) == hdr
        for stored in pak.names:  # every entry decodes and matches its CRC (checked inside read)
            assert len(pak.read(stored, limit=64 << 20)) == pak.size(stored)


def test_many_duplicates_are_one_warning() -> None:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for i in range(50):  # 50 spellings of one name (bit k of i upper-cases letter k)
            name = "".join(c.upper() if i >> k & 1 else c for k, c in enumerate("abcdef")) + ".vhv"
            archive.writestr(zipfile.ZipInfo(name), bytes([i]))
    pak = Pakfile.from_bytes(out.getvalue(), where="t: lump 40 (pakfile)")
    assert len(pak) == 50 and pak.read("ABCDEF.VHV", limit=1) == b"\x00"
    assert len(pak.warnings) == 1 and "(48 more entries repeat a name)" in pak.warnings[0]
