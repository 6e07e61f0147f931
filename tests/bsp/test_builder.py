"""Tests of the BSP writer (leafcube.testing.builder, leafcube.testing.testmap) and the sample map.

Self-contained: files are parsed here with numpy and the structs, never with the project's reader.
"""

from __future__ import annotations

import lzma
import random
import struct
from typing import Any

import numpy as np
import pytest

from conftest import SHARED_MAPS
from leafcube.bsp import structs as s
from leafcube.testing.builder import (
    Lump,
    entities_text,
    pack,
    valve_lzma_compress,
    valve_lzma_decompress,
    write_bsp,
)
from leafcube.testing.sample import SAMPLE_MAP_NAME, sample_map, sample_map_bytes
from leafcube.testing.testmap import (
    UNLIT,
    Borrow,
    BrushModel,
    BuiltMap,
    Leaf,
    Sample,
    Split,
    build_map,
    decode_cube,
    uniform_cube,
)

MAPS = SHARED_MAPS
AMBIENT_LUMPS = (51, 52, 55, 56)
LIGHTING_LUMPS = (8, 53)


# --------------------------------------------------------------------------------------------
# A tiny independent header parser


def parse(data: bytes, *, l4d2: bool = False) -> tuple[bytes, int, np.ndarray, int]:
    """(ident, version, lump table as LUMP_T-like records, map revision)."""
    big = data[:4] == b"PSBV"
    order = ">" if big else "<"
    dtype = s.LUMP_T_L4D2 if l4d2 else s.LUMP_T
    table = np.frombuffer(data, dtype=s.swapped(dtype) if big else dtype, count=64, offset=8)
    (version,) = struct.unpack_from(order + "i", data, 4)
    (revision,) = struct.unpack_from(order + "i", data, 1032)
    return data[:4], version, table, revision


def raw_lump(data: bytes, table: np.ndarray, index: int) -> bytes:
    ofs, n = int(table[index]["fileofs"]), int(table[index]["filelen"])
    return data[ofs : ofs + n]


def lump_bytes(data: bytes, index: int, *, l4d2: bool = False) -> bytes:
    """A lump's payload, decompressed when its fourCC says so."""
    _, _, table, _ = parse(data, l4d2=l4d2)
    raw = raw_lump(data, table, index)
    return valve_lzma_decompress(raw) if table[index]["fourCC"] else raw


def lump_array(data: bytes, index: int, dtype: np.dtype, **kw: Any) -> np.ndarray:
    raw = lump_bytes(data, index, **kw)
    assert len(raw) % dtype.itemsize == 0
    big = data[:4] == b"PSBV"
    return np.frombuffer(raw, dtype=s.swapped(dtype) if big else dtype)


# --------------------------------------------------------------------------------------------
# Low level: header and lump table


@pytest.mark.parametrize("version", [19, 20, 21, 25])
@pytest.mark.parametrize("revision", [0, 1, 4711])
def test_header_fields(version: int, revision: int) -> None:
    data = write_bsp({0: b"{}\x00"}, version=version, map_revision=revision)
    ident, got_version, _, got_revision = parse(data)
    assert (ident, got_version, got_revision) == (b"VBSP", version, revision)
    assert len(data) >= s.HEADER_SIZE


def test_lump_layout_aligned_in_index_order() -> None:
    payloads: dict[int, Lump | bytes] = {
        0: b"ent\x00x",
        1: b"p" * 20,
        5: b"n" * 33,
        10: Lump(b"l" * 7, version=1),
        63: b"z",
    }
    data = write_bsp(payloads)
    _, _, table, _ = parse(data)
    end = s.HEADER_SIZE
    for index in range(64):
        entry = table[index]
        assert entry["fileofs"] % 4 == 0
        assert entry["fileofs"] == end, f"lump {index} should start at the current end"
        expected = payloads.get(index, b"")
        expected_data = expected.data if isinstance(expected, Lump) else expected
        assert raw_lump(data, table, index) == expected_data
        assert entry["fourCC"] == 0
        end = int(entry["fileofs"]) + int(entry["filelen"])
        end += -end % 4
    assert table[10]["version"] == 1 and table[5]["version"] == 0
    assert len(data) == end and len(data) % 4 == 0
    assert table[0]["fileofs"] == s.HEADER_SIZE


def test_empty_lumps_have_length_zero_and_an_offset() -> None:
    data = write_bsp({0: b"{}\x00", 40: b"PK"})
    _, _, table, _ = parse(data)
    assert table[2]["filelen"] == 0 and table[2]["fileofs"] == table[1]["fileofs"] > 0
    assert table[41]["fileofs"] == table[40]["fileofs"] + 4


@pytest.mark.parametrize("bad", [-1, 64, 100])
def test_bad_lump_index(bad: int) -> None:
    with pytest.raises(ValueError, match="outside"):
        write_bsp({bad: b"x"})


def test_l4d2_order() -> None:
    payloads: dict[int, Lump | bytes] = {
        0: b'{\n"classname" "worldspawn"\n}\n\x00',
        1: Lump(b"p" * 40, version=3),
    }
    data = write_bsp(payloads, version=21, l4d2_order=True)
    _, version, table, _ = parse(data, l4d2=True)
    assert version == 21
    assert struct.unpack_from("<i", data, 8)[0] == 0  # the reader's detection rule
    assert table[0]["fileofs"] == s.HEADER_SIZE and table[1]["version"] == 3
    assert raw_lump(data, table, 1) == b"p" * 40
    # Same file in standard order: the int at offset 8 is the (non-zero) entity offset.
    standard = write_bsp(payloads, version=21)
    assert struct.unpack_from("<i", standard, 8)[0] == s.HEADER_SIZE
    assert standard[s.HEADER_SIZE :] == data[s.HEADER_SIZE :]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"version": 20, "l4d2_order": True}, "version 21"),
        ({"version": 21, "l4d2_order": True, "entity_version": 1}, "entity lump version 0"),
    ],
)
def test_l4d2_order_rejections(kwargs: dict[str, Any], message: str) -> None:
    entity_version = kwargs.pop("entity_version", 0)
    with pytest.raises(ValueError, match=message):
        write_bsp({0: Lump(b"{}\x00", version=entity_version)}, **kwargs)


def test_big_endian_header_and_pack() -> None:
    planes = np.zeros(2, dtype=s.DPLANE_T)
    planes[0] = ((1.0, 0.0, 0.0), 64.0, 0)
    planes[1] = ((-1.0, 0.0, 0.0), -64.0, 0)
    data = write_bsp(
        {1: Lump(pack(planes, big_endian=True), version=2), 5: Lump(b"n" * 8, compress=True)},
        big_endian=True,
        map_revision=9,
    )
    ident, version, table, revision = parse(data)
    assert (ident, version, revision) == (b"PSBV", 20, 9)
    assert data[4:8] == (20).to_bytes(4, "big")
    assert table[1]["version"] == 2 and table[5]["fourCC"] == 8
    back = np.frombuffer(raw_lump(data, table, 1), dtype=s.swapped(s.DPLANE_T))
    assert back.astype(s.DPLANE_T).tobytes() == planes.tobytes()
    assert raw_lump(data, table, 1) != planes.tobytes()
    compressed = raw_lump(data, table, 5)
    assert compressed[:4] == b"LZMA" and struct.unpack_from("<I", compressed, 4)[0] == 8  # header stays LE


def test_entities_text() -> None:
    text = entities_text([{"classname": "worldspawn"}, {"classname": "info_player_start", "origin": "16 32 8"}])
    assert text == b'{\n"classname" "worldspawn"\n}\n{\n"classname" "info_player_start"\n"origin" "16 32 8"\n}\n\x00'
    with pytest.raises(ValueError):
        entities_text([{"classname": 'bad"quote'}])


def test_write_bsp_is_deterministic() -> None:
    payloads: dict[int, Lump | bytes] = {
        0: b"{}\x00",
        3: Lump(bytes(range(200)) * 5, compress=True),
        7: b"abc",
    }
    assert write_bsp(payloads) == write_bsp(dict(reversed(list(payloads.items()))))


# --------------------------------------------------------------------------------------------
# LZMA


_RNG = random.Random(1234)
LZMA_CASES = {
    "empty": b"",
    "one byte": b"a",
    "text": b"the quick brown fox " * 100,
    "random": bytes(_RNG.randrange(256) for _ in range(10_000)),
    "zeros": bytes(70_000),
}


@pytest.mark.parametrize("data", LZMA_CASES.values(), ids=LZMA_CASES.keys())
def test_lzma_round_trip_and_header(data: bytes) -> None:
    blob = valve_lzma_compress(data)
    ident, actual, lzma_size = struct.unpack_from("<4sII", blob)
    assert ident == b"LZMA" and actual == len(data) and lzma_size == len(blob) - s.LZMA_HEADER_SIZE
    # The 5 property bytes match what the .lzma (alone) format writes for the same encoder settings.
    alone = lzma.compress(data, format=lzma.FORMAT_ALONE, filters=[{"id": lzma.FILTER_LZMA1, "dict_size": 1 << 20}])
    assert blob[12:17] == alone[:5]
    assert valve_lzma_decompress(blob) == data
    assert valve_lzma_compress(data) == blob  # deterministic
    # The stdlib alone decoder, as the reference describes it, reads it too.
    rebuilt = blob[12:17] + struct.pack("<Q", actual) + blob[17:]
    assert lzma.LZMADecompressor(format=lzma.FORMAT_ALONE).decompress(rebuilt)[:actual] == data


def test_lzma_lump_in_file() -> None:
    payload = bytes(range(256)) * 8
    data = write_bsp({0: b"{}\x00", 1: Lump(payload, version=0, compress=True), 2: Lump(b"", compress=True)})
    _, _, table, _ = parse(data)
    assert table[1]["fourCC"] == len(payload)
    assert table[1]["filelen"] < len(payload)
    assert valve_lzma_decompress(raw_lump(data, table, 1)) == payload
    assert table[2]["filelen"] == 0 and table[2]["fourCC"] == 0  # empty lumps stay uncompressed


@pytest.mark.parametrize(
    ("blob", "message"),
    [
        (b"LZMA\x00", "shorter"),
        (b"LZMB" + bytes(13), "starts with"),
        (valve_lzma_compress(b"x" * 100)[:-3], "lzmaSize"),
    ],
)
def test_lzma_decompress_errors(blob: bytes, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        valve_lzma_decompress(blob)


@pytest.mark.skipif(not (MAPS / "mp_lobby_tf2.bsp").exists(), reason="shared test maps not present")
@pytest.mark.parametrize("index", [0, 1, 5, 10, 14, 52, 56])
def test_lzma_round_trip_of_real_lump(index: int) -> None:
    data = (MAPS / "mp_lobby_tf2.bsp").read_bytes()
    _, version, table, _ = parse(data)
    assert version == 20 and table[index]["fourCC"] == 0
    raw = raw_lump(data, table, index)
    assert raw
    assert valve_lzma_decompress(valve_lzma_compress(raw)) == raw


@pytest.mark.skipif(not (MAPS / "edge/shack.360.bsp").exists(), reason="shared test maps not present")
def test_lzma_decompress_reads_real_valve_lumps() -> None:
    data = (MAPS / "edge/shack.360.bsp").read_bytes()
    ident, _, table, _ = parse(data)
    assert ident == b"PSBV"
    compressed = [i for i in range(64) if table[i]["fourCC"]]
    assert len(compressed) > 10
    for i in compressed:
        assert len(valve_lzma_decompress(raw_lump(data, table, i))) == table[i]["fourCC"]


# --------------------------------------------------------------------------------------------
# High level: designed maps

WARM = uniform_cube(220, 160, 100)
COOL = uniform_cube(100, 140, 220, -7)
BOX = ((0.0, 0.0, 0.0), (256.0, 128.0, 128.0))


def two_room_tree(multi: bool = True) -> Split:
    """x < 64: solid wall (borrows 'west'); 64..128 west room; x >= 128: split by a diagonal."""
    west = [Sample((10, 20, 30), WARM), Sample((200, 100, 50), COOL)] if multi else [Sample((0, 0, 0), WARM)]
    return Split(
        0,
        128,
        Split(
            (0.6, 0.8, 0.0),
            200,
            Leaf(contents=1, samples=UNLIT, name="corner"),
            Leaf(samples=[Sample((128, 128, 128), COOL)], hdr_samples=[Sample((1, 2, 3), WARM)], name="east"),
        ),
        Split(0, 64, Leaf(samples=west, name="west"), Leaf(contents=1, samples=Borrow("west"), name="wall")),
    )


def test_tree_numbering_bounds_and_planes() -> None:
    m = build_map(two_room_tree(), BOX, extra_planes=[((0.0, 0.0, 1.0), 512.0)])
    names = [leaf.name for leaf in m.leaves]
    assert names == [None, "corner", "east", "west", "wall"]
    assert m.leaves[0].contents == 1 and m.leaves[0].mins == m.leaves[0].maxs == (0, 0, 0)
    assert m.leaf("east").mins == (128, 0, 0) and m.leaf("east").maxs == (256, 128, 128)
    assert m.leaf("corner").mins == (162, 58, 0)  # bbox of x >= 128 and 0.6x + 0.8y >= 200
    assert m.leaf("west").mins == (64, 0, 0) and m.leaf("wall").maxs == (64, 128, 128)
    nodes = lump_array(m.data, 5, s.DNODE_T)
    planes = lump_array(m.data, 1, s.DPLANE_T)
    assert nodes.tobytes() == m.nodes.tobytes()
    assert [tuple(n["children"]) for n in nodes] == [(1, 2), (-2, -3), (-4, -5)]
    assert np.all(nodes["planenum"] % 2 == 0)
    assert len(planes) == 8  # 3 node planes + 1 extra, each with its flipped twin
    for even in range(0, len(planes), 2):
        twin = planes[even + 1]
        assert np.array_equal(twin["normal"], -planes[even]["normal"]) and twin["dist"] == -planes[even]["dist"]
        assert twin["type"] == planes[even]["type"]
    assert list(planes["type"][::2]) == [0, 4, 0, 2]  # (0.6, 0.8, 0) is "mostly Y": PLANE_ANYY
    zeros = planes["normal"] == 0
    assert not (np.signbit(planes["normal"]) & zeros).any(), "flipped twins must not hold -0.0"
    assert set(nodes["planenum"].tolist()) == {0, 2, 4}  # plane 6 (the extra) and odd twins are unused
    models = lump_array(m.data, 14, s.DMODEL_T)
    assert len(models) == 1 and models[0]["headnode"] == 0
    assert tuple(models[0]["mins"]) == BOX[0] and tuple(models[0]["maxs"]) == BOX[1]


def test_leaf_at_and_reference_lookup() -> None:
    m = build_map(two_room_tree(), BOX)
    assert m.leaf_at((128, 5, 5)) == m.names["east"]  # a tie goes to the front
    assert m.leaf_at((127.9, 5, 5)) == m.names["west"]
    assert m.leaf_at((250, 120, 5)) == m.names["corner"]
    assert m.ambient_at((250, 120, 5), "ldr") is None  # unlit (points to itself)
    got = m.ambient_at((200, 10, 10), "hdr")
    assert got is not None and np.allclose(got, decode_cube(WARM))
    # Two samples: an inverse-squared-distance blend, exactly at a sample it is dominated by it.
    pos = m.sample_positions(m.names["west"], "ldr")
    near = m.ambient_at(tuple(pos[0]), "ldr")
    assert near is not None and np.allclose(pos[0], [64 + 10 / 255 * 64, 20 / 255 * 128, 30 / 255 * 128])
    w = np.array([1.0, 1.0 / (np.sum((pos[1] - pos[0]) ** 2) + 1)])
    assert np.allclose(near, (w[0] * decode_cube(WARM) + w[1] * decode_cube(COOL)) / w.sum())
    # The borrowing wall uses west's samples, positioned with west's bounds.
    p = np.array([30.0, 0.0, 0.0])
    w = 1.0 / (np.sum((pos - p) ** 2, axis=1) + 1)
    expected = (w[0] * decode_cube(WARM) + w[1] * decode_cube(COOL)) / w.sum()
    got_wall = m.ambient_at(p, "ldr")
    assert m.leaf_at(p) == m.names["wall"] and got_wall is not None and np.allclose(got_wall, expected)


def test_indexed_layout() -> None:
    m = build_map(two_room_tree(), BOX, layout="indexed")
    leaf_count = len(m.leaves)
    leafs = lump_array(m.data, 10, s.DLEAF_T)
    assert len(leafs) == leaf_count and parse(m.data)[2][10]["version"] == 1
    assert leafs[0]["contents"] == 1
    for flavour, index_lump, sample_lump in (("ldr", 52, 56), ("hdr", 51, 55)):
        index = lump_array(m.data, index_lump, s.DLEAF_AMBIENT_INDEX_T)
        samples = lump_array(m.data, sample_lump, s.DLEAF_AMBIENT_LIGHTING_T)
        assert len(index) == leaf_count
        assert int(index["ambientSampleCount"].sum()) == len(samples) == 3
        wall, corner, west = m.names["wall"], m.names["corner"], m.names["west"]
        assert tuple(index[wall]) == (0, west) and tuple(index[corner]) == (0, corner)
        truth = getattr(m.leaf("west"), flavour)
        first = int(index[west]["firstAmbientSample"])
        assert truth.first == first and truth.count == 2
        got = samples[first]
        assert (got["x"], got["y"], got["z"]) == (10, 20, 30)
        assert got["cube"]["color"]["rgb"][0].tolist() == list(WARM[0][:3])
        assert got["cube"]["color"]["exponent"][0] == WARM[0][3]
    east_hdr = lump_array(m.data, 55, s.DLEAF_AMBIENT_LIGHTING_T)[m.leaf("east").hdr.first]  # type: ignore[union-attr]
    assert (east_hdr["x"], east_hdr["y"], east_hdr["z"]) == (1, 2, 3)
    for lump in LIGHTING_LUMPS:
        assert parse(m.data)[2][lump]["filelen"] > 0


def test_per_leaf_layout() -> None:
    m = build_map(two_room_tree(multi=False), BOX, layout="per_leaf")
    _, _, table, _ = parse(m.data)
    leaf_count = len(m.leaves)
    for lump in (55, 56):
        assert table[lump]["filelen"] == 24 * leaf_count
        assert table[lump]["version"] == table[lump]["filelen"]
    assert table[51]["filelen"] == table[52]["filelen"] == 0
    cubes = lump_array(m.data, 56, s.COMPRESSED_LIGHT_CUBE)
    # The wall borrows west's single cube; the unlit corner gets a zero cube.
    assert cubes[m.names["wall"]].tobytes() == cubes[m.names["west"]].tobytes() != bytes(24)
    assert cubes[m.names["corner"]].tobytes() == bytes(24)
    with pytest.raises(ValueError, match="one cube per leaf"):
        build_map(two_room_tree(multi=True), BOX, layout="per_leaf")


def test_inline_layout() -> None:
    m = build_map(two_room_tree(multi=False), BOX, layout="inline", hdr="none", version=19)
    _, version, table, _ = parse(m.data)
    assert version == 19 and table[10]["version"] == 0
    leafs = lump_array(m.data, 10, s.DLEAF_V0_T)
    assert len(leafs) == len(m.leaves) and table[10]["filelen"] == 56 * len(m.leaves)
    west = leafs[m.names["west"]]["ambient"]["color"]
    assert west["rgb"][0].tolist() == list(WARM[0][:3]) and west["exponent"][0] == WARM[0][3]
    assert all(table[i]["filelen"] == 0 for i in (*AMBIENT_LUMPS, 53))
    assert table[8]["filelen"] > 0
    with pytest.raises(ValueError, match="LDR only"):
        build_map(two_room_tree(multi=False), BOX, layout="inline")


@pytest.mark.parametrize(
    ("ldr", "hdr", "present"),
    [
        ("compiled", "compiled", {8, 53, 51, 52, 55, 56}),
        ("compiled", "none", {8, 52, 56}),
        ("none", "compiled", {53, 51, 55}),
        ("compiled", "placeholder", {8, 52, 56, 51, 55}),
        ("placeholder", "compiled", {53, 51, 55, 52, 56}),
        ("none", "none", set()),
    ],
)
def test_flavours(ldr: str, hdr: str, present: set[int]) -> None:
    m = build_map(two_room_tree(), BOX, ldr=ldr, hdr=hdr)  # type: ignore[arg-type]
    _, _, table, _ = parse(m.data)
    non_empty = {i for i in (*LIGHTING_LUMPS, *AMBIENT_LUMPS) if table[i]["filelen"] > 0}
    assert non_empty == present
    leaf_count = len(m.leaves)
    for side, index_lump, sample_lump in ((ldr, 52, 56), (hdr, 51, 55)):
        if side != "placeholder":
            continue
        index = lump_array(m.data, index_lump, s.DLEAF_AMBIENT_INDEX_T)
        assert index["ambientSampleCount"].tolist() == [1] * leaf_count
        assert index["firstAmbientSample"].tolist() == list(range(leaf_count))
        assert lump_bytes(m.data, sample_lump) == bytes(28 * leaf_count)
    assert (m.leaves[2].ldr is None) == (ldr == "none") and (m.leaves[2].hdr is None) == (hdr == "none")


def test_placeholder_truth() -> None:
    m = build_map(two_room_tree(), BOX, hdr="placeholder")
    assert all(leaf.hdr is not None and leaf.hdr.count == 1 and leaf.hdr.first == leaf.index for leaf in m.leaves)
    assert m.ambient_at((200, 10, 10), "hdr") is not None
    assert np.all(m.ambient_at((200, 10, 10), "hdr") == 0)


@pytest.mark.parametrize("version", [19, 20, 21])
@pytest.mark.parametrize("l4d2_order", [False, True])
@pytest.mark.parametrize("big_endian", [False, True])
def test_versions_orders_endianness_compression(version: int, l4d2_order: bool, big_endian: bool) -> None:
    if l4d2_order and version != 21:
        with pytest.raises(ValueError):
            build_map(two_room_tree(), BOX, version=version, l4d2_order=True)
        return
    compressed = {0, 1, 5, 10, 52, 56}
    m = build_map(
        two_room_tree(),
        BOX,
        version=version,
        l4d2_order=l4d2_order,
        big_endian=big_endian,
        compress=compressed,
    )
    plain = build_map(two_room_tree(), BOX, version=version)
    ident, got_version, table, _ = parse(m.data, l4d2=l4d2_order)
    assert ident == (b"PSBV" if big_endian else b"VBSP") and got_version == version
    for i in range(64):
        assert bool(table[i]["fourCC"]) == (i in compressed), i
        assert lump_bytes(m.data, i, l4d2=l4d2_order) == m.lumps[i].data if i in m.lumps else True
    for index, dtype in (
        (1, s.DPLANE_T),
        (5, s.DNODE_T),
        (10, s.DLEAF_T),
        (14, s.DMODEL_T),
        (52, s.DLEAF_AMBIENT_INDEX_T),
        (56, s.DLEAF_AMBIENT_LIGHTING_T),
    ):
        got = lump_array(m.data, index, dtype, l4d2=l4d2_order).astype(dtype)
        assert got.tobytes() == lump_bytes(plain.data, index), index
    assert lump_bytes(m.data, 0, l4d2=l4d2_order).startswith(b'{\n"classname" "worldspawn"\n}')


def test_compress_everything_and_determinism() -> None:
    a = build_map(two_room_tree(), BOX, compress=True)
    b = build_map(two_room_tree(), BOX, compress=True)
    assert a.data == b.data
    _, _, table, _ = parse(a.data)
    assert all(bool(table[i]["fourCC"]) == bool(table[i]["filelen"]) for i in range(64))


def test_brush_model_nodes_follow_the_world() -> None:
    door = BrushModel(
        Split(2, 32, Leaf(contents=1, name="door_top"), Leaf(contents=1, name="door_bottom")),
        mins=(100.0, 0.0, 0.0),
        maxs=(110.0, 64.0, 64.0),
        origin=(105.0, 32.0, 0.0),
    )
    m = build_map(two_room_tree(), BOX, brush_models=[door])
    models = lump_array(m.data, 14, s.DMODEL_T)
    nodes = lump_array(m.data, 5, s.DNODE_T)
    assert len(models) == 2 and models[1]["headnode"] == 3 == len(nodes) - 1
    assert tuple(nodes[3]["children"]) == (-1 - m.names["door_top"], -1 - m.names["door_bottom"])
    assert m.names["door_top"] == 5 and m.leaf("door_bottom").maxs == (110, 64, 32)
    assert m.leaf_at((105, 10, 40), model=1) == m.names["door_top"]


@pytest.mark.parametrize(
    ("tree", "message"),
    [
        (Split(0, 999, Leaf(), Leaf()), "empty region"),
        (Split(0, 10, Leaf(samples=Borrow("nope")), Leaf()), "nope"),
        (Split(0, 10, Leaf(name="a"), Leaf(name="a")), "two leaves"),
        (Split(5, 10, Leaf(), Leaf()), "axis"),
    ],
)
def test_bad_designs(tree: Split, message: str) -> None:
    with pytest.raises((ValueError, KeyError), match=message):
        build_map(tree, BOX)


def test_entities_and_error_leaf() -> None:
    ents = [{"classname": "worldspawn"}, {"classname": "info_player_start", "origin": "16 32 8"}]
    m = build_map(two_room_tree(), BOX, entities=ents, error_leaf=Leaf(contents=1, cluster=0, samples=Borrow("east")))
    assert lump_bytes(m.data, 0) == entities_text(ents)
    index = lump_array(m.data, 52, s.DLEAF_AMBIENT_INDEX_T)
    assert tuple(index[0]) == (0, m.names["east"])


# --------------------------------------------------------------------------------------------
# The sample map


def _sample() -> tuple[bytes, BuiltMap]:
    return sample_map_bytes(), sample_map()


def test_sample_map_deterministic_and_standard() -> None:
    data, m = _sample()
    assert SAMPLE_MAP_NAME == "leafcube_sample.bsp"
    assert data == sample_map_bytes() == m.data
    ident, version, table, _ = parse(data)
    assert (ident, version) == (b"VBSP", 20)
    assert struct.unpack_from("<i", data, 8)[0] == s.HEADER_SIZE  # standard order
    assert all(table[i]["fourCC"] == 0 for i in range(64))
    assert all(table[i]["filelen"] > 0 for i in (*LIGHTING_LUMPS, *AMBIENT_LUMPS))


def test_sample_map_features() -> None:
    data, m = _sample()
    leafs = lump_array(data, 10, s.DLEAF_T)
    assert leafs[0]["contents"] == 1
    for index_lump, sample_lump in ((52, 56), (51, 55)):
        index = lump_array(data, index_lump, s.DLEAF_AMBIENT_INDEX_T)
        counts, firsts = index["ambientSampleCount"], index["firstAmbientSample"]
        open_lit = (leafs["contents"] == 0) & (counts > 0)
        assert open_lit.sum() >= 6 and counts[open_lit].min() >= 2 and counts[open_lit].max() <= 8
        borrowing = np.flatnonzero((counts == 0) & (firsts != np.arange(len(index))))
        self_pointing = np.flatnonzero((counts == 0) & (firsts == np.arange(len(index))))
        assert len(borrowing) >= 3 and self_pointing.tolist() == [m.names["floor"]]
        assert all(counts[firsts[i]] > 0 for i in borrowing)  # borrow from leaves with samples
        assert m.names["room_c_alcove"] in borrowing and leafs[m.names["room_c_alcove"]]["contents"] == 0
        assert len(lump_array(data, sample_lump, s.DLEAF_AMBIENT_LIGHTING_T)) == counts.sum()
    ldr = lump_array(data, 56, s.DLEAF_AMBIENT_LIGHTING_T)
    hdr = lump_array(data, 55, s.DLEAF_AMBIENT_LIGHTING_T)
    assert ldr["cube"].tobytes() != hdr["cube"].tobytes()
    # HDR is brighter everywhere; rooms differ in colour (warm: red > blue, cool: blue > red).
    for name in ("room_a_west", "room_b", "room_c", "corridor_west"):
        point = m.sample_positions(m.names[name], "ldr")[0]
        lo, hi = m.ambient_at(tuple(point), "ldr"), m.ambient_at(tuple(point), "hdr")
        assert lo is not None and hi is not None and np.all(hi > lo)
    warm = m.ambient_at((128, 256, 100), "ldr")
    cool = m.ambient_at((1280, 256, 100), "ldr")
    assert warm is not None and cool is not None
    assert warm[4, 0] > warm[4, 2] and cool[4, 2] > cool[4, 0]
    assert np.all(m.ambient_at((700, 250, 60), "ldr") < warm)  # dim corridor


def test_sample_map_entities_inside_open_leaves() -> None:
    data, m = _sample()
    text = lump_bytes(data, 0)
    assert text.endswith(b"}\n\x00")
    blocks = text[:-1].decode().split("}\n")[:-1]
    ents = [dict(line.strip('"').split('" "') for line in b.strip("{\n").splitlines()) for b in blocks]
    assert ents[0]["classname"] == "worldspawn"
    classes = [e["classname"] for e in ents]
    assert classes.count("info_player_start") == 1 and classes.count("prop_physics") >= 3
    for e in ents[1:]:
        origin = tuple(float(v) for v in e["origin"].split())
        leaf = m.leaves[m.leaf_at(origin)]
        assert leaf.contents == 0 and leaf.ldr is not None and leaf.ldr.count > 0, e
