"""World-light lumps 15/54 (leafcube.bsp.worldlights) and dleaf_t's flag bits.

Designed maps are checked against the builder's ground truth (``BuiltMap.world_lights``,
``BuiltMap.leaf_flags``) over record version x BSP version x lump order x LZMA x byte order; the
record layouts against offsets taken from the reference, not from the dtypes; every real map for
counts and ranges; hostile lumps for one-line errors naming the file, the lump and what was found.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.visibility import read_visibility
from leafcube.bsp.worldlights import leaf_flags, read_world_lights
from leafcube.errors import BspFormatError
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.testmap import BuiltMap, Leaf, Split, WorldLight, build_map

# Lights of every lump type, with values exact in float32 and every field distinct.
LIGHTS = (
    WorldLight(s.EMIT_POINT, (64.0, 128.0, 32.0), (0.75, 0.5, 0.25), quadratic_attn=1.0, style=0),
    WorldLight(
        s.EMIT_SPOTLIGHT,
        (-100.0, 100.0, 200.0),
        (2.0, 1.5, 1.25),
        normal=(0.0, 0.6, -0.8),
        stopdot=0.875,
        stopdot2=0.5,
        exponent=2.0,
        radius=512.0,
        constant_attn=0.5,
        linear_attn=0.25,
        quadratic_attn=0.125,
        style=33,
        flags=2,
        texinfo=7,
        owner=3,
    ),
    WorldLight(s.EMIT_SURFACE, (100.0, -100.0, 64.0), (0.0625, 0.125, 0.25), normal=(1.0, 0.0, 0.0), flags=1),
    WorldLight(s.EMIT_SKYLIGHT, (0.0, 0.0, 0.0), (3.0, 2.75, 2.5), normal=(0.0, 0.0, -1.0), cluster=-1),
    WorldLight(s.EMIT_SKYAMBIENT, (0.0, 0.0, 0.0), (0.25, 0.25, 0.375), cluster=-1),
    WorldLight(s.EMIT_QUAKELIGHT, (-200.0, -200.0, 10.0), (1.0, 1.0, 1.0), style=5, linear_attn=1.0),
    WorldLight(s.EMIT_POINT, (230.0, 20.0, 20.0), (1.0, 0.0, 0.0)),  # in the solid "shaft": cluster -1
    WorldLight(s.EMIT_POINT, (10.0, 10.0, 10.0), (0.5, 0.5, 0.5), cluster=41),  # stored as given
)
HDR_LIGHTS = (
    WorldLight(s.EMIT_POINT, (64.0, 128.0, 32.0), (7.5, 5.0, 2.5)),
    WorldLight(s.EMIT_SKYLIGHT, (0.0, 0.0, 0.0), (30.0, 27.5, 25.0), normal=(0.6, 0.0, -0.8), cluster=-1),
)
SHADOW = WorldLight(s.EMIT_SPOTLIGHT, (-10.0, 50.0, 90.0), (1.0, 2.0, 3.0), shadow_cast_offset=(4.0, -5.0, 6.5))

CASES = [
    # id, light lump version, BSP version, L4D2 order, big-endian, LZMA lumps
    ("v0-bsp19", 0, 19, False, False, ()),
    ("v0-bsp20", 0, 20, False, False, ()),
    ("v0-bsp20-lzma", 0, 20, False, False, (15, 54)),
    ("v0-bsp20-big", 0, 20, False, True, ()),
    ("v1-bsp21", 1, 21, False, False, ()),
    ("v1-bsp21-l4d2", 1, 21, True, False, ()),
    ("v1-bsp21-l4d2-lzma", 1, 21, True, False, True),
    ("v1-bsp20-big-lzma", 1, 20, False, True, (15, 54)),
    ("v1-bsp21-l4d2-big-lzma", 1, 21, True, True, True),
    ("v0-bsp21-l4d2-big", 0, 21, True, True, ()),
]


def _build(version: int, bsp: int, l4d2: bool, big: bool, lzma: Any, **kwargs: Any) -> BuiltMap:
    lights = (*LIGHTS, SHADOW) if version == 1 else LIGHTS
    kwargs.setdefault("lights", lights)
    kwargs.setdefault("hdr_lights", HDR_LIGHTS)
    return build_rooms(
        "indexed", version=bsp, l4d2_order=l4d2, big_endian=big, compress=lzma, light_lump_version=version, **kwargs
    )


def _assert_records_equal(got: np.ndarray, expected: np.ndarray, label: str) -> None:
    assert got.dtype == s.DWORLDLIGHT_V1_T, label  # little-endian, whatever the file
    assert len(got) == len(expected), label
    for name in s.DWORLDLIGHT_V1_T.names or ():
        assert np.array_equal(got[name], expected[name]), f"{label}: field {name}: {got[name]} != {expected[name]}"


@pytest.mark.parametrize(("version", "bsp", "l4d2", "big", "lzma"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_round_trip(version: int, bsp: int, l4d2: bool, big: bool, lzma: Any, tmp_path: Path) -> None:
    built = _build(version, bsp, l4d2, big, lzma)
    with BspFile(write_map(tmp_path, built)) as bsp_file:
        assert bsp_file.big_endian == big
        assert bsp_file.entry(15).compressed == (lzma is True or 15 in lzma)
        for lump, flavour in ((s.LUMP_WORLDLIGHTS, "ldr"), (s.LUMP_WORLDLIGHTS_HDR, "hdr")):
            assert bsp_file.entry(lump).version == version
            got = read_world_lights(bsp_file, lump)
            _assert_records_equal(got, built.world_lights(flavour), f"lump {lump}")
    assert len(built.world_lights("ldr")) == len(LIGHTS) + (version == 1)
    assert len(built.world_lights("hdr")) == len(HDR_LIGHTS)


def test_clusters_resolved_by_the_walk() -> None:
    built = _build(0, 20, False, False, ())
    clusters = built.world_lights("ldr")["cluster"].tolist()
    for light, cluster in zip(LIGHTS, clusters, strict=True):
        if light.cluster is not None:
            assert cluster == light.cluster
            continue
        leaf = built.leaves[built.leaf_at(light.origin)]
        assert cluster == (-1 if leaf.contents & 1 else leaf.cluster), (light.origin, leaf.name)
    assert clusters[0] == built.leaf("north").cluster and clusters[0] >= 0
    assert clusters[6] == -1  # the solid shaft
    assert clusters[7] == 41


def test_version_0_and_1_layouts_by_offset(tmp_path: Path) -> None:
    """The fields sit where the reference says: v0 cluster at byte 36; v1 shadow_cast_offset at 36, cluster at 48."""
    for version, size, cluster_at in ((0, 88, 36), (1, 100, 48)):
        built = _build(version, 20, False, False, ())
        raw = built.lumps[s.LUMP_WORLDLIGHTS].data
        assert len(raw) == size * len(built.world_lights("ldr"))
        records = [raw[i : i + size] for i in range(0, len(raw), size)]
        for record, light in zip(records, built.lights, strict=True):
            assert struct.unpack_from("<3f", record, 0) == light.origin
            assert struct.unpack_from("<3f", record, 12) == light.intensity
            assert struct.unpack_from("<iii", record, cluster_at) == (light.cluster, light.type, light.style)
            assert struct.unpack_from("<3i", record, size - 12) == (light.flags, light.texinfo, light.owner)
            if version == 1:
                assert struct.unpack_from("<3f", record, 36) == light.shadow_cast_offset
        path = write_map(tmp_path, built, f"v{version}.bsp")
        with BspFile(path) as bsp_file:
            got = read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS)
        if version == 0:
            assert not got["shadow_cast_offset"].any()  # widened with zeros
        else:
            assert got["shadow_cast_offset"][-1].tolist() == [4.0, -5.0, 6.5]


@pytest.mark.parametrize(
    ("kwargs", "ldr_count", "hdr_count"),
    [
        ({"lights": (), "hdr_lights": ()}, 0, 0),
        ({"ldr": "none"}, 0, len(HDR_LIGHTS)),
        ({"hdr": "none"}, len(LIGHTS), 0),
        ({"hdr_lights": None}, len(LIGHTS), len(LIGHTS)),
    ],
    ids=["no-lights", "ldr-none", "hdr-none", "hdr-same-as-ldr"],
)
def test_empty_and_shared_lumps(kwargs: dict[str, Any], ldr_count: int, hdr_count: int, tmp_path: Path) -> None:
    built = _build(0, 20, False, False, (), **kwargs)
    with BspFile(write_map(tmp_path, built)) as bsp_file:
        ldr = read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS)
        hdr = read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS_HDR)
    assert (len(ldr), len(hdr)) == (ldr_count, hdr_count)
    assert ldr.dtype == hdr.dtype == s.DWORLDLIGHT_V1_T
    if kwargs.get("hdr_lights", ()) is None:
        assert ldr.tobytes() == hdr.tobytes()


# --------------------------------------------------------------------------------------------
# Leaf flags


@pytest.mark.parametrize(
    ("area", "flags"),
    [(0, 0), (1, s.LEAF_FLAGS_SKY), (511, s.LEAF_FLAGS_SKY2D), (5, 0x7F), (300, 0x40), (0, 0x41), (7, 0x3F)],
)
def test_leaf_flags_of_one_word(area: int, flags: int) -> None:
    word = np.array([(flags << 9) | area], dtype=np.uint16).view(np.int16)  # as dleaf_t stores it
    got = leaf_flags(word)
    assert got.dtype == np.uint8
    assert got.tolist() == [flags]
    assert (word >= 0).all() == (flags < 0x40)  # flag 0x40 lands in the sign bit


@pytest.mark.parametrize("big", [False, True], ids=["little", "big"])
def test_leaf_flags_round_trip(big: bool, tmp_path: Path) -> None:
    tree = Split(
        0,
        0.0,
        Leaf(name="sky", flags=s.LEAF_FLAGS_SKY, area=3),
        Split(1, 0.0, Leaf(name="all", flags=0x7F, area=511), Leaf(name="sky2d", flags=s.LEAF_FLAGS_SKY2D | 2)),
    )
    built = build_map(tree, ((-64.0, -64.0, -64.0), (64.0, 64.0, 64.0)), big_endian=big)
    with BspFile(write_map(tmp_path, built)) as bsp_file:
        leafs = bsp_file.lump_array(s.LUMP_LEAFS, s.DLEAF_T)
    got = leaf_flags(leafs["area_flags"])
    assert got.tolist() == [built.leaf_flags(i) for i in range(len(built.leaves))]
    assert [built.leaf_flags(n) for n in ("sky", "all", "sky2d")] == [1, 0x7F, 6]
    assert ((leafs["area_flags"].view(np.uint16) & 0x1FF).tolist()) == [info.area for info in built.leaves]


def test_leaf_flags_must_fit() -> None:
    with pytest.raises(ValueError, match="7 flag bits"):
        Leaf(flags=0x80)


# --------------------------------------------------------------------------------------------
# Real maps


@pytest.mark.parametrize("path", real_map_params())
def test_real_map(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp_file:
        leaf_dtype = s.DLEAF_T if bsp_file.entry(s.LUMP_LEAFS).version == 1 else s.DLEAF_V0_T
        leafs = bsp_file.lump_array(s.LUMP_LEAFS, leaf_dtype)
        vis = read_visibility(bsp_file)
        clusters = vis.num_clusters if vis is not None else int(leafs["cluster"].max()) + 1
        for lump in (s.LUMP_WORLDLIGHTS, s.LUMP_WORLDLIGHTS_HDR):
            entry = bsp_file.entry(lump)
            lights = read_world_lights(bsp_file, lump)
            assert lights.dtype == s.DWORLDLIGHT_V1_T
            if entry.length:
                size = {0: 88, 1: 100}[entry.version]
                assert len(lights) * size == len(bsp_file.lump_bytes(lump))
            else:
                assert len(lights) == 0
            assert ((lights["type"] >= 0) & (lights["type"] <= 5)).all(), lights["type"]
            assert ((lights["cluster"] >= -1) & (lights["cluster"] < clusters)).all(), (lump, clusters)
            assert ((lights["style"] >= 0) & (lights["style"] < 64)).all()
            assert np.isfinite(lights["intensity"]).all() and np.isfinite(lights["origin"]).all()
            if entry.version == 0:
                assert not lights["shadow_cast_offset"].any()
        flags = leaf_flags(leafs["area_flags"])
        assert (flags <= 0x7F).all()
        assert not (flags & 0xF8).any()  # only SKY, RADIAL and SKY2D are defined


# --------------------------------------------------------------------------------------------
# Hostile lumps


def _with_light_lump(lump: Lump) -> bytes:
    built = _build(0, 20, False, False, ())
    lumps = dict(built.lumps)
    lumps[s.LUMP_WORLDLIGHTS] = lump
    return write_bsp(lumps, version=built.version)


def _truncated_light_lump() -> bytes:
    data = bytearray(_with_light_lump(Lump(b"\x00" * 88 * 3)))
    (offset, _length) = struct.unpack_from("<ii", data, 8 + 16 * s.LUMP_WORLDLIGHTS)
    struct.pack_into("<i", data, 8 + 16 * s.LUMP_WORLDLIGHTS + 4, len(data) - offset + 88)  # past the end
    return bytes(data)


HOSTILE = [
    ("version-2", lambda: _with_light_lump(Lump(b"\x00" * 88, version=2)), ("version 2", "88-byte", "100-byte")),
    ("version-negative", lambda: _with_light_lump(Lump(b"\x00" * 100, version=-1)), ("version -1",)),
    ("v0-partial-record", lambda: _with_light_lump(Lump(b"\x00" * 130)), ("multiple of 88", "found 130")),
    ("v0-holds-v1-records", lambda: _with_light_lump(Lump(b"\x00" * 100)), ("multiple of 88", "found 100")),
    ("v1-holds-v0-record", lambda: _with_light_lump(Lump(b"\x00" * 88, version=1)), ("multiple of 100", "found 88")),
    ("v1-lzma-partial", lambda: _with_light_lump(Lump(b"\x01" * 150, 1, True)), ("multiple of 100", "found 150")),
    ("truncated", _truncated_light_lump, ("truncated",)),
]


@pytest.mark.parametrize(("make", "words"), [c[1:] for c in HOSTILE], ids=[c[0] for c in HOSTILE])
def test_hostile_lump(make: Any, words: tuple[str, ...], tmp_path: Path) -> None:
    path = write_map(tmp_path, make(), "broken.bsp")
    with BspFile(path) as bsp_file, pytest.raises(BspFormatError) as info:
        read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS)
    message = str(info.value)
    assert message.startswith("broken.bsp: lump 15 (worldlights): "), message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "\n" not in message


def test_empty_lump_with_any_version(tmp_path: Path) -> None:
    """No records to misread: an empty lump is empty whatever its version field says."""
    path = write_map(tmp_path, _with_light_lump(Lump(b"", version=9)), "odd.bsp")
    with BspFile(path) as bsp_file:
        assert len(read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS)) == 0
