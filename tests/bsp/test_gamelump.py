"""The game lump directory (lump 35): designed directories (PC absolute, Xbox 360 relative offsets,
LZMA-compressed game lumps) and hostile ones, refused with a BspFormatError naming the lump and field,
without a large allocation or a crash, while the map's world still reads."""

from __future__ import annotations

import struct
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.gamelump import fourcc_text, game_lump_bytes, read_game_lump_directory
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.staticprops import read_static_props_file
from leafcube.bsp.world import read_world
from leafcube.cli import main
from leafcube.errors import BspFormatError
from leafcube.testing.builder import GameLump, Lump, lump_offset, static_prop_lump, with_game_lumps, write_bsp

RECORD = np.zeros(2, s.STATIC_PROP_V6_T)
RECORD["origin"] = [[1, 2, 3], [4, 5, 6]]
SPRP = static_prop_lump(["models/a.mdl"], [1, 2], RECORD, version=6)
DPRP = struct.pack("<iii", 0, 0, 0)


def _map(games: list[GameLump], *, big: bool = False, relative: bool | None = None) -> bytes:
    base = build_rooms("indexed", big_endian=big).lumps
    if big:
        body = static_prop_lump(["models/a.mdl"], [1, 2], RECORD, version=6, big_endian=True)
        games = [GameLump(g.ident, body if g.ident == "sprp" else g.data, g.version, g.compress) for g in games]
    return write_bsp(with_game_lumps(base, games, big_endian=big, relative=relative), big_endian=big)


@pytest.mark.parametrize("big", [False, True], ids=["pc-absolute", "x360-relative"])
@pytest.mark.parametrize("compress", [False, True], ids=["plain", "lzma"])
def test_directory(big: bool, compress: bool, tmp_path: Path) -> None:
    path = write_map(tmp_path, _map([GameLump("sprp", SPRP, 6, compress), GameLump("dprp", DPRP, 4)], big=big))
    with BspFile(path) as bsp:
        directory = read_game_lump_directory(bsp)
        ids = [fourcc_text(int(i)) for i in directory.entries["id"]]
        assert ids == (["sprp", "dprp", "\\x00\\x00\\x00\\x00"] if compress else ["sprp", "dprp"])
        assert directory.relative is big and directory.base == bsp.entry(s.LUMP_GAME_LUMP).offset
        assert directory.find(s.GAMELUMP_STATIC_PROPS) == [0]
        assert directory.entries[0]["flags"] == (1 if compress else 0) and directory.entries[0]["version"] == 6
        assert game_lump_bytes(bsp, directory, 1) == DPRP
        if not big:
            assert game_lump_bytes(bsp, directory, 0) == SPRP
    sp = read_static_props_file(path)
    assert sp.reason is None and sp.compressed is compress and len(sp.props) == 2
    np.testing.assert_array_equal(sp.props["origin"], RECORD["origin"])


def test_relative_offsets_in_a_pc_file_are_not_guessed(tmp_path: Path) -> None:
    """A little-endian file with relative offsets is not guessed at: its fileofs is taken as absolute."""
    path = write_map(tmp_path, _map([GameLump("sprp", SPRP, 6)], relative=True))
    with pytest.raises(BspFormatError, match="fileofs"):
        read_static_props_file(path)


# --------------------------------------------------------------------------------------------
# Hostile directories: (what to change in lump 35's bytes, the words the message must hold)

Edit = Callable[[bytearray, int], None]  # lump 35's bytes, its offset in the file


def _entry(i: int, field: str, value: int) -> Edit:
    offset, fmt = {
        "id": (0, "<i"),
        "flags": (4, "<H"),
        "version": (6, "<H"),
        "fileofs": (8, "<i"),
        "filelen": (12, "<i"),
    }[field]
    return lambda raw, _start: struct.pack_into(fmt, raw, 4 + 16 * i + offset, value)


def _count(value: int) -> Edit:
    return lambda raw, _start: struct.pack_into("<i", raw, 0, value)


def _body_count(at: int, value: int) -> Edit:
    """Change an int32 of the sprp body (dictCount at 0, leafCount at 132, propCount at 140)."""

    def edit(raw: bytearray, lump_start: int) -> None:
        (ofs,) = struct.unpack_from("<i", raw, 4 + 8)  # entry 0 (sprp): fileofs, absolute
        struct.pack_into("<i", raw, ofs - lump_start + at, value)

    return edit


HOSTILE: list[tuple[str, Edit, bool, str]] = [
    ("count-negative", _count(-1), False, "lumpCount -1 is negative"),
    ("count-huge", _count(0x7FFFFFF0), False, "lumpCount 2147483632"),
    ("count-past-end", _count(40), False, "lumpCount 40 needs"),
    ("fileofs-negative", _entry(0, "fileofs", -100), False, "fileofs -100 is negative"),
    ("fileofs-past-end", _entry(0, "fileofs", 0x7FFF0000), False, "fileofs 2147418112"),
    ("fileofs-in-header", _entry(0, "fileofs", 8), False, "fileofs 8"),
    ("filelen-negative", _entry(0, "filelen", -4), False, "filelen -4 is negative"),
    ("filelen-huge", _entry(0, "filelen", 0x7FFFFFFF), False, "filelen 2147483647"),
    ("version-0", _entry(0, "version", 0), False, "version 0 is absurd"),
    ("version-65535", _entry(0, "version", 65535), False, "version 65535 is absurd"),
    ("dictcount-huge", _body_count(0, 1 << 28), False, "dictCount 268435456 needs"),
    ("dictcount-negative", _body_count(0, -2), False, "dictCount -2 is negative"),
    ("leafcount-past-end", _body_count(132, 10_000), False, "leafCount 10000 needs"),
    ("propcount-past-end", _body_count(140, 3), False, "propCount 3"),
    ("propcount-huge", _body_count(140, 0x7FFFFFFF), False, "propCount 2147483647"),
    ("propcount-negative", _body_count(140, -1), False, "propCount -1 is negative"),
    # compressed game lumps: the stored size is the next entry's fileofs minus this one's
    ("lzma-last-entry", _count(1), True, "no next entry"),
    ("lzma-next-before", _entry(1, "fileofs", 0), True, "below the 17-byte LZMA header"),
    ("lzma-next-past-end", _entry(1, "fileofs", 0x7FFF0000), True, "compressed size"),
    ("lzma-filelen-lies", _entry(0, "filelen", 1000), True, "lump directory declares 1000"),
    ("lzma-filelen-huge", _entry(0, "filelen", 0x7FFFFFFF), True, "over the"),
    ("lzma-flag-on-plain-data", _entry(0, "flags", 1), False, "LZMA"),
]


@pytest.mark.parametrize(("edit", "compress", "words"), [h[1:] for h in HOSTILE], ids=[h[0] for h in HOSTILE])
def test_hostile_directory_is_refused(edit: Edit, compress: bool, words: str, tmp_path: Path) -> None:
    data = bytearray(_map([GameLump("sprp", SPRP, 6, compress), GameLump("dprp", DPRP, 4)]))
    start, length = struct.unpack_from("<ii", data, 8 + 16 * s.LUMP_GAME_LUMP)
    lump = bytearray(data[start : start + length])
    edit(lump, start)
    data[start : start + length] = lump
    path = write_map(tmp_path, bytes(data))
    tracemalloc.start()
    try:
        with pytest.raises(BspFormatError) as info:
            read_static_props_file(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert "rooms.bsp: lump 35 (game_lump)" in message and words in message, message
    assert peak < 4 << 20, f"{peak} bytes allocated refusing it"
    read_world(path)  # the world does not depend on lump 35
    assert main(["inspect", str(path)]) == 0


def test_lump35_compressed_whole_is_refused(tmp_path: Path) -> None:
    base = dict(build_rooms("indexed").lumps)
    start = lump_offset(base, s.LUMP_GAME_LUMP)
    lump = with_game_lumps(base, [GameLump("sprp", SPRP, 6)])[s.LUMP_GAME_LUMP]
    assert isinstance(lump, Lump) and start
    base[s.LUMP_GAME_LUMP] = Lump(lump.data, compress=True)
    path = write_map(tmp_path, write_bsp(base))
    with pytest.raises(BspFormatError, match=r"lump 35 \(game_lump\): compressed as a whole"):
        read_static_props_file(path)


def test_lump35_too_short(tmp_path: Path) -> None:
    base = dict(build_rooms("indexed").lumps)
    base[s.LUMP_GAME_LUMP] = Lump(b"\x01\x00")
    with pytest.raises(BspFormatError, match="filelen 2"):
        read_static_props_file(write_map(tmp_path, write_bsp(base)))


def test_duplicate_sprp_reads_the_first_with_a_warning(tmp_path: Path) -> None:
    other = static_prop_lump(["models/b.mdl"], [], np.zeros(0, s.STATIC_PROP_V6_T), version=6)
    sp = read_static_props_file(write_map(tmp_path, _map([GameLump("sprp", SPRP, 6), GameLump("sprp", other, 6)])))
    assert sp.models == ("models/a.mdl",) and len(sp.props) == 2
    assert any("2 sprp game lumps" in w for w in sp.warnings)


def test_lump_offset_matches_write_bsp() -> None:
    lumps = dict(build_rooms("indexed", compress=True).lumps)
    data = write_bsp(lumps)
    for index in (1, 10, 35, 63):
        assert lump_offset(lumps, index) == struct.unpack_from("<i", data, 8 + 16 * index)[0]
