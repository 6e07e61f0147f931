"""The map flags lump (59): designed lumps (absent, short, long, big-endian, compressed) and the
real maps' flags."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from conftest import SHARED_MAPS, real_map_params, require_real_maps
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.mapflags import LUMP_MAP_FLAGS, read_map_flags
from leafcube.testing.builder import Lump, write_bsp

DESIGNED: list[tuple[str, bytes | None, bool, bool, int, bool, bool, str | None]] = [
    # id, lump bytes (None: absent), big-endian, compress, raw, ldr, hdr, warning words
    ("absent", None, False, False, 0, False, False, None),
    ("ldr", struct.pack("<I", 1), False, False, 1, True, False, None),
    ("hdr", struct.pack("<I", 2), False, False, 2, False, True, None),
    ("both", struct.pack("<I", 3), False, False, 3, True, True, None),
    ("other-bits", struct.pack("<I", 0xFFFFFFFC), False, False, 0xFFFFFFFC, False, False, None),
    ("big-endian", struct.pack(">I", 2), True, False, 2, False, True, None),
    ("lzma", struct.pack("<I", 3), False, True, 3, True, True, None),
    ("short", b"\x03\x00", False, False, 0, False, False, "expected the 4-byte m_LevelFlags, found 2 bytes"),
    ("long", struct.pack("<II", 1, 7), False, False, 1, True, False, "expected 4 bytes, found 8"),
]


@pytest.mark.parametrize(
    ("data", "big", "compress", "raw", "ldr", "hdr", "warning"), [d[1:] for d in DESIGNED], ids=[d[0] for d in DESIGNED]
)
def test_designed(
    data: bytes | None,
    big: bool,
    compress: bool,
    raw: int,
    ldr: bool,
    hdr: bool,
    warning: str | None,
    tmp_path: Path,
) -> None:
    lumps = {} if data is None else {LUMP_MAP_FLAGS: Lump(data, compress=compress)}
    path = tmp_path / "flags.bsp"
    path.write_bytes(write_bsp(lumps, big_endian=big))
    with BspFile(path) as bsp:
        flags = read_map_flags(bsp)
    assert (flags.raw, flags.baked_ldr, flags.baked_hdr) == (raw, ldr, hdr)
    assert (flags.baked("ldr"), flags.baked("hdr")) == (ldr, hdr)
    assert flags.present is (data is not None and len(data) >= 4)
    if warning is None:
        assert flags.warnings == ()
    else:
        assert len(flags.warnings) == 1 and warning in flags.warnings[0]
        assert "flags.bsp: lump 59 (map_flags)" in flags.warnings[0]


# m_LevelFlags of every shared map (absent: BSP 19 maps and maps without the lump).
REAL_FLAGS: dict[str, int | None] = {
    "2000_csgo": 4,
    "aim_ag_texture_city": None,
    "cs_crackhouse": None,
    "fy_iceworld_cssource": None,
    "generic_test_gmod": 0,
    "itemtest": 3,
    "l4d2_tooltextures": 0,
    "map_cannals_escape01": 2,
    "mp_coop_community_hub": 3,
    "mp_lobby_tf2": 0,
    "multiplayertest01": 2,
    "pcollab_26_iambread_test": 0,
    "ph_hotel_hall_day": 0,
    "rc_deathmatch1": 0,
    "sdk_vehicles": None,
    "test2_tf2": 0,
    "triggertests": 0,
}


@pytest.mark.parametrize("path", real_map_params())
def test_real_maps(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    if path.stem not in REAL_FLAGS:
        pytest.fail(f"{path.name}: a shared map this test does not know; add its flags to REAL_FLAGS", pytrace=False)
    with BspFile(path) as bsp:
        flags = read_map_flags(bsp)
    expected = REAL_FLAGS[path.stem]
    assert flags.present is (expected is not None) and flags.raw == (expected or 0) and flags.warnings == ()


def test_elc_servers_is_hdr_only() -> None:
    path = SHARED_MAPS.parent / "props" / "maps" / "elc_servers.bsp"
    require_real_maps()
    if not path.is_file():
        pytest.fail(f"{path} is missing from the shared test data", pytrace=False)
    with BspFile(path) as bsp:
        flags = read_map_flags(bsp)
    assert flags.raw == 2 and flags.baked_hdr and not flags.baked_ldr
