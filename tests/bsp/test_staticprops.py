"""Static props (game lump ``sprp``): every shared map against a struct-level reading written here, and
designed maps for every (version, record size) layout of ../shared/reference/source-static-props.md.

The struct-level reader below uses Python's ``struct`` module and its own table of formats, not the
package's dtypes, so a wrong offset or type in leafcube.bsp.structs shows up as a mismatch.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import IN_CI, SHARED_MAPS, real_map_paths, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.staticprops import StaticProps, read_static_props, read_static_props_file
from leafcube.bsp.world import read_world
from leafcube.cli import main
from leafcube.errors import UnsupportedBspError
from leafcube.testing.builder import GameLump, static_prop_lump, with_game_lumps, write_bsp

EDGE_MAPS = SHARED_MAPS / "edge"
PROPS_MAPS = SHARED_MAPS.parent / "props" / "maps"

# --------------------------------------------------------------------------------------------
# The struct-level reading: (name, struct format) per field, per (version, record size).

_HEAD = [
    ("origin", "3f"),
    ("angles", "3f"),
    ("propType", "H"),
    ("firstLeaf", "H"),
    ("leafCount", "H"),
    ("solid", "B"),
    ("flags", "B"),
    ("skin", "i"),
    ("fadeMinDist", "f"),
    ("fadeMaxDist", "f"),
    ("lightingOrigin", "3f"),
]
_V5 = [*_HEAD, ("forcedFadeScale", "f")]
_V6 = [*_V5, ("minDXLevel", "H"), ("maxDXLevel", "H")]
_V8 = [
    *_V5,
    ("minCPULevel", "B"),
    ("maxCPULevel", "B"),
    ("minGPULevel", "B"),
    ("maxGPULevel", "B"),
    ("diffuseModulation", "4B"),
]
_V9 = [*_V8, ("disableX360", "B"), ("pad69", "3B")]
_V10_76 = [*_V9, ("flagsEx", "I")]
_V10_72 = [
    *[(("unused31", f) if n == "flags" else (n, f)) for n, f in _HEAD],
    ("forcedFadeScale", "f"),
    ("minDXLevel", "H"),
    ("maxDXLevel", "H"),
    ("flags", "I"),
    ("lightmapResX", "H"),
    ("lightmapResY", "H"),
]
LAYOUTS: dict[tuple[int, int], list[tuple[str, str]]] = {
    (4, 56): _HEAD,
    (5, 60): _V5,
    (6, 64): _V6,
    (7, 68): [*_V6, ("diffuseModulation", "4B")],
    (7, 72): _V10_72,
    (8, 68): _V8,
    (9, 72): _V9,
    (10, 72): _V10_72,
    (10, 76): _V10_76,
    (11, 80): [*_V10_76, ("uniformScale", "f")],
    (12, 80): [*_V10_76, ("uniformScale", "f")],
    (13, 88): [*_V10_76, ("scale", "3f")],
}


def struct_read(path: Path) -> dict[str, Any] | None:
    """The sprp lump of ``path`` read with ``struct`` alone: None when the map has none."""
    data = path.read_bytes()
    e = ">" if data[:4] == b"PSBV" else "<"
    bsp_version, first_field = struct.unpack_from(e + "ii", data, 4)
    l4d2 = bsp_version == 21 and first_field == 0  # lump_t as version, fileofs, filelen, fourCC
    lump35_ofs, lump35_len = struct.unpack_from(e + "ii", data, 8 + 16 * 35 + (4 if l4d2 else 0))
    if lump35_len == 0:
        return None
    (count,) = struct.unpack_from(e + "i", data, lump35_ofs)
    entries = [struct.unpack_from(e + "4sHHii", data, lump35_ofs + 4 + 16 * i) for i in range(count)]
    sprp = b"sprp" if e == ">" else b"prps"
    index = next((i for i, entry in enumerate(entries) if entry[0] == sprp), None)
    if index is None:
        return None
    _, flags, version, ofs, length = entries[index]
    base = lump35_ofs if e == ">" else 0  # the Xbox 360 file's offsets count from lump 35
    if flags & 1:
        import lzma

        blob = data[base + ofs : base + entries[index + 1][3]]
        assert blob[:4] == b"LZMA"
        actual, packed = struct.unpack_from("<II", blob, 4)
        body = lzma.LZMADecompressor(lzma.FORMAT_ALONE).decompress(
            blob[12:17] + struct.pack("<Q", actual) + blob[17 : 17 + packed], max_length=actual
        )
        assert len(body) == actual == length
    else:
        body = data[base + ofs : base + ofs + length]
    pos = 0

    def take(fmt: str) -> tuple[Any, ...]:
        nonlocal pos
        out = struct.unpack_from(e + fmt, body, pos)
        pos += struct.calcsize(e + fmt)
        return out

    (n_dict,) = take("i")
    models = [name.split(b"\0", 1)[0].decode() for name in take("128s" * n_dict)]
    (n_leaf,) = take("i")
    leaves = list(take(("I" if version >= 12 else "H") * n_leaf))
    (n_prop,) = take("i")
    size = (len(body) - pos) // n_prop if n_prop else None
    props = []
    if n_prop:
        assert (len(body) - pos) % n_prop == 0
        layout = LAYOUTS[(version, size)]
        fmt = "".join(f for _, f in layout)
        assert struct.calcsize(e + fmt) == size
        for _ in range(n_prop):
            values = list(take(fmt))
            record: dict[str, Any] = {}
            for name, f in layout:
                n = int(f[:-1]) if len(f) > 1 else 1
                record[name] = values[:n] if n > 1 else values[0]
                del values[:n]
            props.append(record)
    return {
        "version": version,
        "size": size,
        "models": models,
        "leaves": leaves,
        "props": props,
        "compressed": bool(flags & 1),
    }


def assert_same_as_struct_reading(sp: StaticProps, expected: dict[str, Any] | None) -> None:
    if expected is None:
        assert sp.version is None and len(sp.props) == 0 and sp.reason is not None
        return
    assert sp.reason is None, sp.reason
    assert sp.version == expected["version"] and sp.record_size == expected["size"]
    assert sp.compressed == expected["compressed"]
    assert list(sp.models) == expected["models"]
    assert sp.leaves.tolist() == expected["leaves"]
    assert len(sp.props) == len(expected["props"]) == sp.prop_count
    if expected["props"]:
        assert list(sp.props.dtype.names) == [name for name, _ in LAYOUTS[(expected["version"], expected["size"])]]
    for i, record in enumerate(expected["props"]):
        for name, value in record.items():
            got = sp.props[i][name]
            got_list = got.tolist() if isinstance(got, np.ndarray) else got.item()
            want = [np.float32(v).item() for v in value] if isinstance(value, list) else value
            if isinstance(value, float):
                want = np.float32(value).item()
            assert np.array_equal(np.asarray(got_list), np.asarray(want), equal_nan=True), (i, name, got_list, want)


# --------------------------------------------------------------------------------------------
# Every shared map


def _shared_params() -> list[Any]:
    paths = real_map_paths()
    paths += sorted(EDGE_MAPS.glob("*.bsp")) if EDGE_MAPS.is_dir() else []
    paths += sorted(PROPS_MAPS.glob("*.bsp")) if PROPS_MAPS.is_dir() else []
    if not paths:
        return [pytest.param(None, id="no-real-maps")]
    return [pytest.param(p, id=f"{p.parent.name}/{p.stem}") for p in paths]


# Per map: (sprp version, record size, props). The record of what the shared maps hold (README/report).
EXPECTED = {
    "2000_csgo": (10, 76, 16),
    "aim_ag_texture_city": (5, None, 0),
    "cs_crackhouse": (5, 60, 35),
    "fy_iceworld_cssource": (5, 60, 20),
    "generic_test_gmod": (10, 72, 4),
    "itemtest": (6, 64, 140),
    "l4d2_tooltextures": (9, None, 0),
    "map_cannals_escape01": (9, 72, 31),
    "mp_coop_community_hub": (9, None, 0),
    "mp_lobby_tf2": (10, None, 0),
    "multiplayertest01": (6, 64, 10),
    "pcollab_26_iambread_test": (6, 64, 42),
    "ph_hotel_hall_day": (6, 64, 123),
    "rc_deathmatch1": (5, 60, 33),
    "sdk_vehicles": (5, 60, 31),
    "test2_tf2": (10, 72, 17),
    "triggertests": (10, 72, 1),
    "shack.360": (6, 64, 2),  # big-endian, LZMA-compressed sprp, offsets relative to lump 35
    "elc_servers": (6, 64, 27),
    "rc_test_triggerfall": (5, 60, 41),
}


@pytest.mark.parametrize("path", _shared_params())
def test_shared_map_equals_struct_reading(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    if path.parent == PROPS_MAPS and not PROPS_MAPS.is_dir():
        pytest.fail("props maps missing") if IN_CI else pytest.skip("props maps missing")
    if path.name == "bhop_apitest.bsp":  # Strata BSP v25: the reader refuses the whole file
        with pytest.raises(UnsupportedBspError, match="version 25"):
            BspFile(path)
        return
    with BspFile(path) as bsp:
        sp = read_static_props(bsp)
    assert_same_as_struct_reading(sp, struct_read(path))
    assert (sp.version, sp.record_size, len(sp.props)) == EXPECTED[path.stem]
    assert sp.warnings == ()


def test_props_folder_present() -> None:
    """The two props maps are part of "every shared map": their absence is visible."""
    require_real_maps()
    if not PROPS_MAPS.is_dir() or not list(PROPS_MAPS.glob("*.bsp")):
        reason = f"props maps not found in {PROPS_MAPS}"
        pytest.fail(reason) if IN_CI else pytest.skip(reason)
    if not (EDGE_MAPS / "shack.360.bsp").is_file():
        pytest.fail("edge/shack.360.bsp missing") if IN_CI else pytest.skip("edge/shack.360.bsp missing")


def test_itemtest_flags() -> None:
    """itemtest: 140 props, 2 with 0x40 (NO_PER_VERTEX_LIGHTING), as the reference says."""
    require_real_maps()
    sp = read_static_props_file(SHARED_MAPS / "itemtest.bsp")
    assert len(sp.props) == 140
    assert int(np.count_nonzero(sp.flags & s.STATIC_PROP_NO_PER_VERTEX_LIGHTING)) == 2


def test_read_world_does_not_read_the_game_lump() -> None:
    require_real_maps()
    world = read_world(SHARED_MAPS / "sdk_vehicles.bsp")  # its lump 35 holds 536 kB of detail props
    assert s.LUMP_GAME_LUMP not in world.lumps_used and s.LUMP_GAME_LUMP not in world.lumps_sized
    with BspFile(SHARED_MAPS / "sdk_vehicles.bsp") as bsp:
        read_static_props(bsp)
        # the directory and sprp alone: not the detail props
        assert bsp.bytes_read - 1036 == 4 + 3 * 16 + 2342


# --------------------------------------------------------------------------------------------
# Designed maps: every layout


def _props(layout: tuple[int, int], n: int, models: int, leaves: int, seed: int = 7) -> np.ndarray:
    """``n`` records of the layout with every byte random, then valid model and leaf references."""
    dtype = s.STATIC_PROP_LAYOUTS[layout]
    rng = np.random.default_rng(seed)
    props = np.frombuffer(rng.integers(0, 256, n * dtype.itemsize, dtype=np.uint8).tobytes(), dtype=dtype).copy()
    props["propType"] = rng.integers(0, models, n)
    props["leafCount"] = rng.integers(0, 3, n)
    props["firstLeaf"] = rng.integers(0, leaves - 2, n)
    return props


MODELS = ["models/props_c17/oildrum001.mdl", "models/Props/Crate_A.MDL", "models\\backslash\\name.mdl"]


def _designed(
    tmp_path: Path,
    layout: tuple[int, int],
    *,
    bsp_version: int = 20,
    big: bool = False,
    compress: bool = False,
    n: int = 9,
    with_world: bool = False,
) -> tuple[Path, np.ndarray, list[int]]:
    version = layout[0]
    leaves = list(range(3, 40, 3)) + ([70_000] if version >= 12 else [])
    props = _props(layout, n, len(MODELS), len(leaves))
    body = static_prop_lump(MODELS, leaves, props, version=version, big_endian=big)
    games = [
        GameLump("sprp", body, version, compress=compress),
        GameLump("dprp", struct.pack(">i" if big else "<i", 0) * 3, 4),
    ]
    base = build_rooms("indexed", version=bsp_version, big_endian=big).lumps if with_world else {}
    data = write_bsp(with_game_lumps(base, games, big_endian=big), version=bsp_version, big_endian=big)
    return write_map(tmp_path, data, f"props_{version}_{layout[1]}.bsp"), props, leaves


DECODED = [pair for pair in s.STATIC_PROP_LAYOUTS if pair != (7, 68)]


@pytest.mark.parametrize("layout", DECODED, ids=[f"v{v}_{n}" for v, n in DECODED])
@pytest.mark.parametrize("variant", ["pc", "pc-lzma", "x360-lzma", "x360"])
def test_designed_layout(layout: tuple[int, int], variant: str, tmp_path: Path) -> None:
    big, compress = variant.startswith("x360"), variant.endswith("lzma")
    bsp_version = 21 if layout == (11, 80) else 20
    path, props, leaves = _designed(tmp_path, layout, bsp_version=bsp_version, big=big, compress=compress)
    sp = read_static_props_file(path)
    assert sp.reason is None and sp.warnings == ()
    assert (sp.version, sp.record_size, sp.compressed) == (layout[0], layout[1], compress)
    assert sp.models == tuple(MODELS)
    assert sp.leaves.tolist() == leaves
    assert sp.leaves.dtype == (np.uint32 if layout[0] >= 12 else np.uint16)
    assert sp.props.dtype == s.STATIC_PROP_LAYOUTS[layout]
    assert sp.props.tobytes() == props.tobytes()  # every field, bit for bit (NaNs included)
    assert_same_as_struct_reading(sp, struct_read(path))
    expected_flags = props["flags"].astype(np.uint32)
    np.testing.assert_array_equal(sp.flags, expected_flags)
    assert ("unused31" in sp.props.dtype.names) == (layout in ((7, 72), (10, 72)))


def test_flags_come_from_the_layouts_field(tmp_path: Path) -> None:
    """10/72 keeps the flags in the uint32 at 64 (the byte at 31 is junk); 6/64 in the byte at 31."""
    for layout, junk in (((10, 72), "unused31"), ((6, 64), None)):
        path, props, _ = _designed(tmp_path, layout, n=4)
        sp = read_static_props_file(path)
        assert sp.flags.dtype == np.uint32
        np.testing.assert_array_equal(sp.flags, props["flags"])
        if junk:
            assert props.dtype.fields["flags"][1] == 64 and props.dtype.fields[junk][1] == 31
            np.testing.assert_array_equal(sp.props[junk], props[junk])
        else:
            assert props.dtype.fields["flags"][1] == 31


# --------------------------------------------------------------------------------------------
# Pairs that are not guessed: the map still reads, the result says why


@pytest.mark.parametrize(
    ("layout", "bsp_version", "why"),
    [
        ((7, 68), 20, "ambiguous"),
        ((11, 80), 20, "ambiguous"),  # Black Mesa's BSP 20 v11 is not CS:GO's
        ((12, 80), 20, None),
    ],
)
def test_ambiguous_pairs(layout: tuple[int, int], bsp_version: int, why: str | None, tmp_path: Path) -> None:
    path, props, _ = _designed(tmp_path, layout, bsp_version=bsp_version, with_world=True)
    sp = read_static_props_file(path)
    if why is None:
        assert sp.reason is None and sp.props.tobytes() == props.tobytes()
        return
    assert sp.reason is not None and why in sp.reason and f"v{layout[0]}" in sp.reason
    assert len(sp.props) == 0 and sp.prop_count == len(props) and sp.record_size == layout[1]
    assert sp.models == tuple(MODELS)  # the dictionary and leaf list are still read
    read_world(path)  # the map reads


def _raw_sprp(tmp_path: Path, version: int, body: bytes, name: str = "odd.bsp") -> Path:
    base = build_rooms("indexed").lumps
    data = write_bsp(with_game_lumps(base, [GameLump("sprp", body, version)]), version=20)
    return write_map(tmp_path, data, name)


def _body(version: int, record: bytes, n: int) -> bytes:
    leaf = "I" if version >= 12 else "H"
    return struct.pack("<i128si" + leaf + "i", 1, b"models/a.mdl", 1, 0, n) + record * n


@pytest.mark.parametrize(
    ("version", "record", "n", "words"),
    [
        (5, bytes(64), 3, "unknown layout"),  # 5/64: not in the table
        (10, bytes(188), 2, "unknown layout"),  # The Ship's size under another version
        (5, bytes(188), 2, "unknown layout"),  # The Ship v5/188: game-specific, not supported
        (6, bytes(136), 1, "unknown layout"),  # Dark Messiah v6/136
        (6, bytes(64) + b"\0", 2, "do not divide"),
        (14, bytes(92), 2, "version 14 is unknown"),
        (3, bytes(56), 1, "version 3 is unknown"),
    ],
)
def test_unknown_layout_gives_a_reason(version: int, record: bytes, n: int, words: str, tmp_path: Path) -> None:
    body = _body(version, record, n)
    if words == "do not divide":
        body = body[:-1]
    path = _raw_sprp(tmp_path, version, body)
    sp = read_static_props_file(path)
    assert sp.reason is not None and words in sp.reason, sp.reason
    assert len(sp.props) == 0 and sp.version == version
    world = read_world(path)  # the map still reads
    assert len(world.leaf_bounds) > 0
    assert main(["inspect", str(path)]) == 0


def test_no_game_lump(tmp_path: Path) -> None:
    path = write_map(tmp_path, build_rooms("indexed"))
    sp = read_static_props_file(path)
    assert sp.version is None and sp.reason == "the map has no sprp game lump" and len(sp.props) == 0


def test_zero_props_is_decoded(tmp_path: Path) -> None:
    path = _raw_sprp(tmp_path, 10, struct.pack("<iii", 0, 0, 0))
    sp = read_static_props_file(path)
    assert sp.reason is None and sp.record_size is None and len(sp.props) == 0 and sp.warnings == ()


def test_bad_references_warn(tmp_path: Path) -> None:
    record = bytearray(60)
    struct.pack_into("<HHH", record, 24, 5, 0, 9)  # model 5 of 1, leaves 0..9 of 1
    sp = read_static_props_file(_raw_sprp(tmp_path, 5, _body(5, bytes(record), 1)))
    assert sp.reason is None and len(sp.props) == 1
    assert any("model outside" in w for w in sp.warnings) and any("leaf ranges" in w for w in sp.warnings)


def test_unpadded_and_non_utf8_names(tmp_path: Path) -> None:
    names = b"m" * 128 + b"models/caf\xe9.mdl".ljust(128, b"\0")
    body = struct.pack("<i", 2) + names + struct.pack("<ii", 0, 0)
    sp = read_static_props_file(_raw_sprp(tmp_path, 6, body))
    assert sp.models[0] == "m" * 128 and sp.models[1].startswith("models/caf")
    assert any("not UTF-8" in w for w in sp.warnings)


# --------------------------------------------------------------------------------------------
# inspect


def test_inspect_shows_static_props(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, props, _ = _designed(tmp_path, (6, 64), with_world=True, compress=True)
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"static props: {len(props)} (sprp v6, 64-byte records, LZMA), 3 models" in text
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    sp = info["staticProps"]
    assert (sp["count"], sp["version"], sp["recordSize"], sp["models"], sp["compressed"]) == (9, 6, 64, 3, True)
    assert sp["reason"] is None
    # bytesRead stays the world's: the header and the lumps listed as read
    assert info["bytesRead"] == 1036 + sum(lump["storedBytes"] for lump in info["lumpsUsed"].values())


def test_inspect_shows_the_reason(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, _, _ = _designed(tmp_path, (7, 68), with_world=True)
    assert main(["inspect", str(path)]) == 0
    assert "static props (sprp v7): none read: sprp v7 with 68-byte records is ambiguous" in capsys.readouterr().out
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["staticProps"]["count"] == 0 and "ambiguous" in info["staticProps"]["reason"]
    assert info["warnings"] == []
