"""Sanity tests of the plain reference (tests/plain_reference.py) itself.

Real maps: /work/shared/maps/*.bsp checked against inventory.json.  Synthetic: a hand-built 2-node map.
"""

from __future__ import annotations

import json
import lzma
import math
import struct

import numpy as np
import pytest

from conftest import SHARED_MAPS
from plain_reference import (
    PlainBsp,
    decode_color,
    decompress_lump,
    f32,
    parse_entities,
    weighted_cube,
)
from points import entity_points, random_points, split_plane_points

MAPS_DIR = SHARED_MAPS
INVENTORY_PATH = MAPS_DIR / "inventory.json"


def _inventory() -> dict[str, dict]:
    if not INVENTORY_PATH.is_file():
        return {}
    data = json.loads(INVENTORY_PATH.read_text())
    return {f["file"]: f for f in data["files"] if "/" not in f["file"]}


INVENTORY = _inventory()
MAP_NAMES = sorted(p.name for p in MAPS_DIR.glob("*.bsp")) if MAPS_DIR.is_dir() else []
real_map = pytest.mark.parametrize(
    "name", MAP_NAMES or [pytest.param("missing", marks=pytest.mark.skip(reason=f"{MAPS_DIR} not found"))]
)

_CACHE: dict[str, PlainBsp] = {}


def load(name: str) -> PlainBsp:
    if not MAPS_DIR.is_dir():
        pytest.skip(f"real map folder {MAPS_DIR} is missing")
    if name not in _CACHE:
        _CACHE[name] = PlainBsp(MAPS_DIR / name)
    return _CACHE[name]


def inv(name: str) -> dict:
    if name not in INVENTORY:
        pytest.skip(f"{name} not described in {INVENTORY_PATH}")
    return INVENTORY[name]


# ------------------------------------------------------------------------------------------ real maps


def test_real_maps_present() -> None:
    if not MAPS_DIR.is_dir():
        pytest.skip(f"real map folder {MAPS_DIR} is missing")
    assert MAP_NAMES, "no .bsp files in the shared map folder"
    assert set(MAP_NAMES) <= set(INVENTORY), "maps missing from inventory.json"


@real_map
def test_header_and_counts(name: str) -> None:
    bsp, info = load(name), inv(name)
    assert bsp.version == info["bsp_version"]
    assert bsp.l4d2_order == info["lump_t_order"].startswith("l4d2")
    assert bsp.map_revision == info["map_revision"]
    counts = info["counts"]
    assert len(bsp.planes) == counts["planes"]
    assert len(bsp.nodes) == counts["nodes"]
    assert len(bsp.leafs) == counts["leafs"]
    assert len(bsp.models) == counts["models"]


@real_map
def test_ambient_sample_counts(name: str) -> None:
    bsp, info = load(name), inv(name)
    amb_info = info["ambient"]
    if bsp.leaf_version == 0:
        assert bsp.ambient("ldr")["layout"] == "inline"
        assert len(bsp.ambient("ldr")["samples"]) == amb_info["inline_leaf_v0"]["leafs"]
        nonzero = sum(any(v != 0.0 for v in c) for c, _ in bsp.ambient("ldr")["samples"])
        assert nonzero == amb_info["inline_leaf_v0"]["leafs_nonzero_cube"]
        assert bsp.ambient("hdr")["layout"] is None
        return
    for flavour in ("ldr", "hdr"):
        amb, expect = bsp.ambient(flavour), amb_info[flavour]
        if expect is None:
            assert amb["layout"] is None
            continue
        nonzero = sum(any(v != 0.0 for v in c) for c, _ in amb["samples"])
        if "per_leaf_cubes_24B" in expect:
            assert amb["layout"] == "per_leaf"
            assert len(amb["samples"]) == expect["per_leaf_cubes_24B"] == len(bsp.leafs)
            assert nonzero == expect["cubes_nonzero"]
        else:
            assert amb["layout"] == "indexed"
            assert len(amb["index"]) == expect["index_entries"] == len(bsp.leafs)
            assert len(amb["samples"]) == expect["samples"]
            assert nonzero == expect["samples_nonzero_cube"]
            assert sum(1 for c, _ in amb["index"] if c > 0) == expect["leafs_with_samples"]
            assert max(c for c, _ in amb["index"]) == expect["max_samples_per_leaf"]


@real_map
def test_index_tables_tile_samples(name: str) -> None:
    bsp = load(name)
    for flavour in ("ldr", "hdr"):
        amb = bsp.ambient(flavour)
        if amb["layout"] is None:
            continue
        ranges = sorted((first, count) for count, first in amb["index"] if count > 0)
        pos = 0
        for first, count in ranges:
            assert first == pos, f"{flavour}: gap/overlap at sample {pos}"
            pos += count
        assert pos == len(amb["samples"])
        for leaf, (count, first) in enumerate(amb["index"]):
            if count == 0:  # borrowing leaf: `first` is a leaf index
                assert first < len(bsp.leafs)
                assert first == leaf or amb["index"][first][0] > 0, "borrow chain"


@real_map
def test_flavours_match_inventory(name: str) -> None:
    bsp, info = load(name), inv(name)
    fl = bsp.flavours()
    assert fl["ldr"]["lightmaps"] == info["lighting_compiled"]["ldr_lightmaps"]
    assert fl["hdr"]["lightmaps"] == info["lighting_compiled"]["hdr_lightmaps"]
    kinds = " ".join(info["ambient_kinds"])
    for flavour, tag in (("ldr", "LDR"), ("hdr", "HDR")):
        expect_placeholder = any(tag in k and "placeholder" in k for k in info["ambient_kinds"])
        assert fl[flavour]["placeholder"] == expect_placeholder, kinds
        assert fl[flavour]["present"] == (tag in kinds or (flavour == "ldr" and bsp.leaf_version == 0)), kinds
        if fl[flavour]["present"] and not fl[flavour]["placeholder"]:
            assert fl[flavour]["lightmaps"], "real ambient side without its lightmaps"


@real_map
def test_random_walks_terminate(name: str) -> None:
    bsp = load(name)
    pts = random_points(bsp, n=200, seed=1)
    mins, maxs = bsp.world_bounds()
    assert np.all(pts >= np.asarray(mins)) and np.all(pts <= np.asarray(maxs))
    for flavour in ("ldr", "hdr"):
        for x, y, z in pts.tolist():
            leaf, lit, cube = bsp.lookup(flavour, x, y, z)
            assert 0 <= leaf < len(bsp.leafs)
            assert len(cube) == 18 and all(math.isfinite(v) and v >= 0.0 for v in cube)
            assert all(f32(v) == v for v in cube)
            if not lit:
                assert cube == [0.0] * 18
    if not bsp.flavours()["ldr"]["present"] and not bsp.flavours()["hdr"]["present"]:
        _, lit, _ = bsp.lookup_many("ldr", pts)
        assert not lit.any()


@real_map
def test_point_sets(name: str) -> None:
    bsp, info = load(name), inv(name)
    a, b = random_points(bsp, n=50, seed=3), random_points(bsp, n=50, seed=3)
    assert a.shape == (50, 3) and a.dtype == np.float64 and np.array_equal(a, b)
    split = split_plane_points(bsp, per_node=2, seed=0)
    assert split.ndim == 2 and split.shape[1] == 3 and len(split) > 0
    assert np.array_equal(split, split_plane_points(bsp, per_node=2, seed=0))
    ents = entity_points(bsp)
    assert ents.shape[1] == 3
    assert len(parse_entities(bsp.entities_text)) == info["entities"]["count"]
    assert len(ents) <= info["entities"]["count"]


@real_map
def test_split_points_are_ties(name: str) -> None:
    """Split points of axial planes give d == 0 exactly at their own node."""
    bsp = load(name)
    for n in bsp.reachable_nodes()[:50]:
        planenum = bsp.nodes[n][0]
        nx, ny, nz, dist, ptype = bsp.planes[planenum]
        if ptype not in (0, 1, 2) or (nx, ny, nz)[ptype] != 1.0:
            continue
        p = [0.25, -3.5, 7.0]
        p[ptype] = dist
        assert nx * p[0] + ny * p[1] + nz * p[2] - dist == 0.0


# ------------------------------------------------------------------------------------------ unit facts


def test_example_colour_decode() -> None:
    assert decode_color(200, 150, 100, -8) == (0.78125, 0.5859375, 0.390625)
    assert decode_color(1, 2, 3, 0) == (1.0, 2.0, 3.0)
    assert decode_color(255, 0, 1, 127) == (255 * 2.0**127, 0.0, 2.0**127)


def test_weighted_average_hand_numbers() -> None:
    a = tuple([3.0] * 18)
    b = tuple([0.0] * 18)
    # distances 0 and 1 from the point -> weights 1 and 1/2
    lit, cube = weighted_cube([(0.0, 0.0, 0.0, a), (1.0, 0.0, 0.0, b)], 0.0, 0.0, 0.0)
    assert lit and cube == [f32(3.0 / 1.5)] * 18 == [2.0] * 18
    lit, cube = weighted_cube([(5.0, 5.0, 5.0, a)], 100.0, -40.0, 1e4)
    assert lit and cube == [3.0] * 18  # one sample: its position does not matter
    assert weighted_cube([], 0.0, 0.0, 0.0) == (False, [0.0] * 18)


def test_f32_rounding() -> None:
    assert f32(0.1) == struct.unpack("<f", struct.pack("<f", 0.1))[0] != 0.1
    assert f32(1e300) == math.inf


def test_entity_parsing() -> None:
    text = (
        '{\n"classname" "worldspawn"\n}\n'
        '{\n"origin" "1 -2.5 3e1"\n"classname" "light"\n}\n'
        '{\n"origin" "bad"\n}\n{\n"origin" "1 2"\n}\n{\n"Origin" "4 5 6"\n"angles" "{ 0 0 0 }"\n}\n'
    )
    blocks = parse_entities(text)
    assert len(blocks) == 5
    assert blocks[4][1] == ("angles", "{ 0 0 0 }")


# ------------------------------------------------------------------------------------------ tiny map

SAMPLE_A = bytes([200, 150, 100, 0xF8] * 6)  # (200,150,100,-8) on every face
SAMPLE_B = bytes([0, 0, 0, 0] * 6)


def _lzma_lump(raw: bytes) -> bytes:
    """Source-style LZMA lump: 'LZMA', actualSize, lzmaSize, 5 props, raw LZMA1 payload."""
    alone = lzma.compress(raw, format=lzma.FORMAT_ALONE)
    props, payload = alone[:5], alone[13:]
    return b"LZMA" + struct.pack("<II", len(raw), len(payload)) + props + payload


def build_tiny_map(
    layout: str = "indexed", version: int = 20, l4d2: bool = False, compress: tuple[int, ...] = ()
) -> bytes:
    """2 nodes, 3 leafs.  node0: x >= 0 -> leaf 1, else node1; node1: y >= 0 -> leaf 2, else leaf 0.

    leaf 1 has bounds 0..255 (so q bytes == coordinates) and two samples: A at (0,0,0), B at (1,0,0).
    leaf 2 borrows leaf 1; leaf 0 points to itself (unlit).
    """
    planes = struct.pack("<4fi", 1.0, 0.0, 0.0, 0.0, 0) + struct.pack("<4fi", 0.0, 1.0, 0.0, 0.0, 1)
    node = "<3i3h3hHHhh"
    nodes = struct.pack(node, 0, -2, 1, -512, -512, -512, 512, 512, 512, 0, 0, 0, 0)
    nodes += struct.pack(node, 1, -3, -1, -512, -512, -512, 0, 512, 512, 0, 0, 0, 0)
    leaf_bounds = [
        ((-512, -512, -512), (0, 0, 512)),
        ((0, 0, 0), (255, 255, 255)),
        ((-512, 0, 0), (0, 255, 9)),
    ]
    contents = [1, 0, 0]
    leafs = b""
    for i, (mins, maxs) in enumerate(leaf_bounds):
        head = struct.pack("<ihh3h3hHHHHh", contents[i], i - 1, 0, *mins, *maxs, 0, 0, 0, 0, -1)
        if layout == "inline":
            leafs += head + (SAMPLE_A if i == 1 else SAMPLE_B) + b"\0\0"
        else:
            leafs += head + b"\0\0"
    models = struct.pack("<9f3i", -512, -512, -512, 512, 512, 512, 0, 0, 0, 0, 0, 0)
    ents = b'{\n"classname" "worldspawn"\n}\n{\n"origin" "-1 5 0"\n"classname" "info_target"\n}\n\0'
    lumps: dict[int, tuple[bytes, int]] = {
        0: (ents, 0),
        1: (planes, 0),
        5: (nodes, 0),
        10: (leafs, 0 if layout == "inline" else 1),
        14: (models, 0),
    }
    if layout == "indexed":
        lumps[52] = (struct.pack("<6H", 0, 0, 2, 0, 0, 1), 0)
        lumps[56] = (SAMPLE_A + bytes([0, 0, 0, 0]) + SAMPLE_B + bytes([1, 0, 0, 0]), 1)
        lumps[8] = (b"\0" * 4, 1)
    elif layout == "per_leaf":
        lumps[56] = (SAMPLE_B + SAMPLE_A + SAMPLE_B, 72)
        lumps[8] = (b"\0" * 4, 1)
    out = bytearray(1036)
    out[0:4] = b"VBSP"
    struct.pack_into("<i", out, 4, version)
    for index in sorted(lumps):
        raw, lump_version = lumps[index]
        fourcc = 0
        if index in compress:
            fourcc = len(raw)
            raw = _lzma_lump(raw)
        ofs = len(out)
        out += raw + b"\0" * (-len(raw) % 4)
        fields = (lump_version, ofs, len(raw), fourcc) if l4d2 else (ofs, len(raw), lump_version, fourcc)
        struct.pack_into("<4i", out, 8 + 16 * index, *fields)
    struct.pack_into("<i", out, 1032, 7)
    return bytes(out)


@pytest.fixture
def tiny(tmp_path):
    def make(**kw) -> PlainBsp:
        path = tmp_path / "tiny.bsp"
        path.write_bytes(build_tiny_map(**kw))
        return PlainBsp(path)

    return make


EXPECT_AT_ORIGIN = [f32(v / 1.5) for v in decode_color(200, 150, 100, -8)] * 6


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"version": 21, "l4d2": True},
        {"version": 21},
        {"compress": (1, 5, 10, 14, 52, 56)},
        {"version": 21, "l4d2": True, "compress": (0, 10, 56)},
    ],
)
def test_tiny_indexed(tiny, kw) -> None:
    bsp = tiny(**kw)
    assert bsp.l4d2_order == kw.get("l4d2", False)
    assert bsp.map_revision == 7
    # tie on the x = 0 plane goes to children[0] -> leaf 1; weights 1 and 1/2
    leaf, lit, cube = bsp.lookup("ldr", 0.0, 0.0, 0.0)
    assert (leaf, lit) == (1, True)
    assert cube == [f32(v / 1.5) for v in decode_color(200, 150, 100, -8)] * 6
    assert cube == EXPECT_AT_ORIGIN
    # leaf 2 borrows leaf 1 (its samples and its bounds)
    leaf, lit, cube = bsp.lookup("ldr", -1.0, 0.0, 0.0)
    assert (leaf, lit) == (2, True)
    w_a, w_b = 1 / (1 + 1), 1 / (4 + 1)
    assert cube == [f32(w_a * v / (w_a + w_b)) for v in decode_color(200, 150, 100, -8)] * 6
    # leaf 0 points to itself -> unlit
    assert bsp.lookup("ldr", -1.0, -1e-3, 0.0) == (0, False, [0.0] * 18)
    # NaN goes to children[1] at every node
    assert bsp.find_leaf(math.nan, math.nan, math.nan) == 0
    # no HDR data at all -> unlit everywhere
    assert bsp.lookup("hdr", 0.0, 0.0, 0.0) == (1, False, [0.0] * 18)
    fl = bsp.flavours()
    assert fl["ldr"] == {
        "present": True,
        "layout": "indexed",
        "samples": 2,
        "placeholder": False,
        "lightmaps": True,
    }
    assert fl["hdr"]["present"] is False and fl["hdr"]["lightmaps"] is False
    assert bsp.entity_origins() == [(-1.0, 5.0, 0.0)]
    assert bsp.world_bounds() == ((-512.0, -512.0, -512.0), (512.0, 512.0, 512.0))
    assert entity_points(bsp).tolist() == [[-1.0, 5.0, 0.0]]
    split = split_plane_points(bsp, per_node=3)
    assert np.count_nonzero(split[:3, 0] == 0.0) == 3
    leafs, lits, cubes = bsp.lookup_many("ldr", split)
    assert leafs[0] == 1 and lits.dtype == bool and cubes.shape == (len(split), 18)


def test_tiny_old_layouts(tiny) -> None:
    for layout, version in (("per_leaf", 20), ("inline", 19)):
        bsp = tiny(layout=layout, version=version)
        assert bsp.flavours()["ldr"]["layout"] == layout
        # one cube per leaf, lit everywhere (including the solid leaf 0), position irrelevant
        cube_a = [f32(v) for v in decode_color(200, 150, 100, -8)] * 6
        assert bsp.lookup("ldr", 5.0, 5.0, 5.0) == (1, True, cube_a)
        assert bsp.lookup("ldr", -1.0, -1.0, 0.0) == (0, True, [0.0] * 18)
        assert bsp.lookup("hdr", 5.0, 5.0, 5.0) == (1, False, [0.0] * 18)


def test_lzma_roundtrip_and_errors(tmp_path) -> None:
    raw = bytes(range(256)) * 10
    assert decompress_lump(_lzma_lump(raw)) == raw
    with pytest.raises(ValueError):
        decompress_lump(b"XXXX" + bytes(20))
    bad = bytearray(build_tiny_map())
    bad[0:4] = b"PSBV"
    (tmp_path / "be.bsp").write_bytes(bytes(bad))
    with pytest.raises(ValueError, match="big-endian"):
        PlainBsp(tmp_path / "be.bsp")
    (tmp_path / "v25.bsp").write_bytes(build_tiny_map(version=25))
    with pytest.raises(ValueError, match="version 25"):
        PlainBsp(tmp_path / "v25.bsp")
