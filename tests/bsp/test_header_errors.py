"""Files that are not supported BSPs: the right error class, a message naming the file and the
reason, and through the CLI exit code 2 with exactly one line on stderr (no traceback).

Also big-endian files: the Xbox 360 map reads and builds, and a builder-made big-endian map gives
the same sidecar arrays as its little-endian twin.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MAPS, require_real_maps
from designed_maps import build_rooms, expected_lookup, rooms_points, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.world import read_world
from leafcube.build import build_in_memory
from leafcube.cli import main
from leafcube.errors import BspFormatError, LeafcubeError, UnsupportedBspError
from leafcube.reference.lookup import lookup
from leafcube.testing.builder import Lump, pack, write_bsp
from leafcube.testing.testmap import BuiltMap
from plain_reference import PlainBsp
from points import random_points, split_plane_points

EDGE = SHARED_MAPS / "edge"
NAME = "broken.bsp"


def _rooms() -> BuiltMap:
    return build_rooms("indexed")


def _entry_offset(index: int) -> int:
    return 8 + 16 * index


def _set_entry_field(data: bytes, index: int, field: int, value: int) -> bytes:
    """Standard-order little-endian lump_t: field 0 fileofs, 1 filelen, 2 version, 3 fourCC."""
    out = bytearray(data)
    struct.pack_into("<i", out, _entry_offset(index) + 4 * field, value)
    return bytes(out)


def _entry(data: bytes, index: int) -> tuple[int, int, int, int]:
    return struct.unpack_from("<4i", data, _entry_offset(index))


def _with_lump(built: BuiltMap, index: int, lump: Lump) -> bytes:
    lumps = dict(built.lumps)
    lumps[index] = lump
    return write_bsp(lumps, version=built.version)


def _not_vbsp() -> bytes:
    data = bytearray(_rooms().data)
    data[:4] = b"IBSP"
    return bytes(data)


def _goldsrc() -> bytes:  # Half-Life 1 maps have no ident: the file starts with int32 30
    return struct.pack("<i", 30) + bytes(2000)


def _version(v: int) -> Callable[[], bytes]:
    return lambda: build_rooms("indexed", version=v).data


def _truncated_header() -> bytes:
    return _rooms().data[:600]


def _lump_past_end() -> bytes:
    data = _rooms().data
    ofs, length, _, _ = _entry(data, s.LUMP_LEAFS)
    return data[: ofs + length // 2]  # the leaf lump (and those after it) run past the end


def _lump_offset_past_end() -> bytes:
    data = _rooms().data
    return _set_entry_field(data, s.LUMP_NODES, 0, len(data) + 64)


def _lump_overlaps_header() -> bytes:
    return _set_entry_field(_rooms().data, s.LUMP_PLANES, 0, 12)


def _negative_length() -> bytes:
    return _set_entry_field(_rooms().data, s.LUMP_NODES, 1, -32)


def _bad_multiple(index: int, extra: bytes = b"\x00\x00\x00") -> Callable[[], bytes]:
    def make() -> bytes:
        built = _rooms()
        old = built.lumps[index]
        return _with_lump(built, index, Lump(old.data + extra, old.version))

    return make


def _corrupt_lzma(kind: str) -> Callable[[], bytes]:
    def make() -> bytes:
        built = build_rooms("indexed", compress={s.LUMP_NODES})
        data = bytearray(built.data)
        ofs, length, _, four_cc = _entry(built.data, s.LUMP_NODES)
        assert four_cc == len(built.lumps[s.LUMP_NODES].data) and data[ofs : ofs + 4] == b"LZMA"
        if kind == "properties":
            data[ofs + 12] = 0xFF  # lc/lp/pb byte out of range
        elif kind == "payload":
            data[ofs + 17 : ofs + length] = b"\xff" * (length - 17)
        elif kind == "ident":
            data[ofs : ofs + 4] = b"LZMB"
        elif kind == "short":  # lzmaSize says more than the lump holds
            struct.pack_into("<I", data, ofs + 8, length)
        return bytes(data)

    return make


def _lzma_size_disagrees() -> bytes:
    built = build_rooms("indexed", compress={s.LUMP_NODES})
    _, _, _, four_cc = _entry(built.data, s.LUMP_NODES)
    return _set_entry_field(built.data, s.LUMP_NODES, 3, four_cc + 32)


def _bad_leaf_version() -> bytes:
    built = _rooms()
    return _with_lump(built, s.LUMP_LEAFS, Lump(built.lumps[s.LUMP_LEAFS].data, 2))


def _no_models() -> bytes:
    built = _rooms()
    return _with_lump(built, s.LUMP_MODELS, Lump(b""))


def _head_node_out_of_range() -> bytes:
    built = _rooms()
    models = built.models.copy()
    models[0]["headnode"] = 999
    return _with_lump(built, s.LUMP_MODELS, Lump(pack(models)))


def _child_out_of_range() -> bytes:
    built = _rooms()
    nodes = built.nodes.copy()
    nodes[1]["children"][0] = 500
    return _with_lump(built, s.LUMP_NODES, Lump(pack(nodes)))


def _cycle() -> bytes:
    built = _rooms()
    nodes = built.nodes.copy()
    nodes[2]["children"][1] = 0  # back to the root
    return _with_lump(built, s.LUMP_NODES, Lump(pack(nodes)))


def _index_count_wrong() -> bytes:
    built = _rooms()
    index = built.lumps[s.LUMP_LEAF_AMBIENT_INDEX]
    return _with_lump(built, s.LUMP_LEAF_AMBIENT_INDEX, Lump(index.data[:-4], index.version))


def _samples_past_end() -> bytes:
    built = _rooms()
    samples = built.lumps[s.LUMP_LEAF_AMBIENT_LIGHTING]
    return _with_lump(built, s.LUMP_LEAF_AMBIENT_LIGHTING, Lump(samples.data[:-28], samples.version))


def _per_leaf_wrong_size() -> bytes:
    built = build_rooms("per_leaf")
    cubes = built.lumps[s.LUMP_LEAF_AMBIENT_LIGHTING]
    return _with_lump(built, s.LUMP_LEAF_AMBIENT_LIGHTING, Lump(cubes.data + bytes(24), cubes.version))


# (id, make bytes, error class, words the message must contain)
CASES: list[tuple[str, Callable[[], bytes], type[BspFormatError], tuple[str, ...]]] = [
    ("not-vbsp", _not_vbsp, BspFormatError, ("not a Source BSP", "IBSP")),
    ("goldsrc", _goldsrc, BspFormatError, ("not a Source BSP",)),
    ("v18", _version(18), UnsupportedBspError, ("version 18",)),
    ("v22", _version(22), UnsupportedBspError, ("version 22",)),
    ("v25", _version(25), UnsupportedBspError, ("version 25",)),
    ("empty", lambda: b"", BspFormatError, ("truncated", "0 bytes")),
    ("ident-only", lambda: b"VBSP", BspFormatError, ("truncated",)),
    ("truncated-header", _truncated_header, BspFormatError, ("truncated", "1036", "600 bytes")),
    ("lump-past-end", _lump_past_end, BspFormatError, ("lump 10 (leafs)", "truncated")),
    ("lump-offset-past-end", _lump_offset_past_end, BspFormatError, ("lump 5 (nodes)", "file ends")),
    ("lump-overlaps-header", _lump_overlaps_header, BspFormatError, ("lump 1 (planes)", "header")),
    ("negative-length", _negative_length, BspFormatError, ("lump 5 (nodes)", "negative")),
    ("planes-not-multiple", _bad_multiple(s.LUMP_PLANES), BspFormatError, ("lump 1 (planes)", "multiple of 20")),
    ("nodes-not-multiple", _bad_multiple(s.LUMP_NODES), BspFormatError, ("lump 5 (nodes)", "multiple of 32")),
    ("leafs-not-multiple", _bad_multiple(s.LUMP_LEAFS), BspFormatError, ("lump 10 (leafs)", "multiple of 32")),
    ("models-not-multiple", _bad_multiple(s.LUMP_MODELS), BspFormatError, ("lump 14 (models)", "multiple of 48")),
    (
        "ambient-index-not-multiple",
        _bad_multiple(s.LUMP_LEAF_AMBIENT_INDEX, b"\x00"),
        BspFormatError,
        ("lump 52", "multiple of 4"),
    ),
    (
        "ambient-samples-not-multiple",
        _bad_multiple(s.LUMP_LEAF_AMBIENT_LIGHTING_HDR),
        BspFormatError,
        ("lump 55", "multiple of 28"),
    ),
    ("per-leaf-wrong-size", _per_leaf_wrong_size, BspFormatError, ("lump 56", "one 24-byte cube per leaf")),
    ("lzma-properties", _corrupt_lzma("properties"), BspFormatError, ("lump 5 (nodes)", "corrupt LZMA")),
    ("lzma-payload", _corrupt_lzma("payload"), BspFormatError, ("lump 5 (nodes)", "LZMA")),
    ("lzma-ident", _corrupt_lzma("ident"), BspFormatError, ("lump 5 (nodes)", "LZMA header")),
    ("lzma-short", _corrupt_lzma("short"), BspFormatError, ("lump 5 (nodes)", "compressed bytes")),
    ("lzma-size-disagrees", _lzma_size_disagrees, BspFormatError, ("lump 5 (nodes)", "lump directory declares")),
    ("leaf-lump-version", _bad_leaf_version, BspFormatError, ("lump 10 (leafs)", "version 0 or 1")),
    ("no-models", _no_models, BspFormatError, ("lump 14 (models)", "world model")),
    ("head-node", _head_node_out_of_range, BspFormatError, ("head node 999",)),
    ("child-out-of-range", _child_out_of_range, BspFormatError, ("lump 5 (nodes)", "500")),
    ("cycle", _cycle, BspFormatError, ("lump 5 (nodes)", "twice")),
    ("ambient-index-count", _index_count_wrong, BspFormatError, ("lump 52", "one entry per leaf")),
    ("ambient-samples-past-end", _samples_past_end, BspFormatError, ("lump 52/56", "run past")),
]


def _check_message(message: str, name: str, words: tuple[str, ...]) -> None:
    assert message.startswith(f"{name}: "), message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "\n" not in message


def _check_cli(argv: list[str], capsys: pytest.CaptureFixture[str], name: str, words: tuple[str, ...]) -> None:
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert lines[0].startswith("leafcube: ")
    _check_message(lines[0].removeprefix("leafcube: "), name, words)


@pytest.mark.parametrize(("make", "error", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_file(
    make: Callable[[], bytes],
    error: type[BspFormatError],
    words: tuple[str, ...],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = write_map(tmp_path, make(), NAME)
    with pytest.raises(error) as info:
        build_in_memory(path, flavour="ldr")
    assert type(info.value) is error  # exactly: an unsupported version is not just "malformed"
    _check_message(str(info.value), NAME, words)
    out = tmp_path / "out"
    _check_cli(["build", str(path), "-o", str(out), "--flavour", "ldr"], capsys, NAME, words)
    assert not out.exists()
    _check_cli(["build", str(path), "-o", str(out), "--flavour", "ldr", "--check"], capsys, NAME, words)
    assert not out.exists()


@pytest.mark.parametrize("make", [_not_vbsp, _version(22), _truncated_header, _lump_past_end], ids=str)
def test_bad_file_inspect(make: Callable[[], bytes], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_map(tmp_path, make(), NAME)
    code = main(["inspect", str(path)])
    captured = capsys.readouterr()
    assert code == 2 and len(captured.err.splitlines()) == 1 and NAME in captured.err
    assert "Traceback" not in captured.err


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "nowhere.bsp"
    with pytest.raises(BspFormatError) as info:
        read_world(path)
    _check_message(str(info.value), "nowhere.bsp", ("cannot open", "No such file"))
    _check_cli(["build", str(path), "-o", str(tmp_path / "out")], capsys, "nowhere.bsp", ("cannot open",))
    _check_cli(["inspect", str(path)], capsys, "nowhere.bsp", ("cannot open",))


def test_a_directory_is_not_a_bsp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "folder.bsp"
    folder.mkdir()
    with pytest.raises(BspFormatError) as info:
        read_world(folder)
    assert "folder.bsp" in str(info.value)
    _check_cli(["build", str(folder), "-o", str(tmp_path / "out")], capsys, "folder.bsp", ())


def test_errors_are_one_family() -> None:
    assert issubclass(UnsupportedBspError, BspFormatError) and issubclass(BspFormatError, LeafcubeError)


def test_strata_map_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    require_real_maps()
    path = EDGE / "bhop_apitest.bsp"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    with pytest.raises(UnsupportedBspError) as info:
        read_world(path)
    _check_message(str(info.value), path.name, ("version 25",))
    _check_cli(["build", str(path), "-o", str(tmp_path / "out")], capsys, path.name, ("version 25",))


# --------------------------------------------------------------------------------------------
# Big-endian


def test_big_endian_twin_gives_the_same_arrays(tmp_path: Path) -> None:
    for layout in ("indexed", "per_leaf", "inline"):
        little = build_rooms(layout)
        big = build_rooms(layout, big_endian=True)
        assert big.data[:4] == b"PSBV" and big.data != little.data
        a = build_in_memory(write_map(tmp_path, little, "little.bsp"), flavour="ldr")
        b = build_in_memory(write_map(tmp_path, big, "big.bsp"), flavour="ldr")
        assert b.world.header.byte_order == "big" and a.world.header.byte_order == "little"
        for (name, x), (_, y) in zip(a.arrays.items(), b.arrays.items(), strict=True):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=f"{layout}: {name}")
        points = rooms_points(little)
        leaf, lit, cube = expected_lookup(little, points, "ldr")
        got = lookup(b.arrays, points)
        np.testing.assert_array_equal(got.leaf, leaf)
        np.testing.assert_array_equal(got.lit, lit)
        np.testing.assert_array_equal(got.cube, cube)


def _little_endian_copy(path: Path) -> bytes:
    """The lumps leafcube reads, byte-swapped into a little-endian PC file (for the plain reference)."""
    dtypes = {
        s.LUMP_PLANES: s.DPLANE_T,
        s.LUMP_NODES: s.DNODE_T,
        s.LUMP_LEAFS: s.DLEAF_T,
        s.LUMP_MODELS: s.DMODEL_T,
        s.LUMP_LEAF_AMBIENT_INDEX_HDR: s.DLEAF_AMBIENT_INDEX_T,
        s.LUMP_LEAF_AMBIENT_LIGHTING_HDR: s.DLEAF_AMBIENT_LIGHTING_T,
    }
    lumps: dict[int, Lump] = {}
    with BspFile(path) as bsp:
        for index, dtype in dtypes.items():
            raw = bsp.lump_bytes(index)
            assert len(raw) % dtype.itemsize == 0
            swapped = np.frombuffer(raw, dtype=s.swapped(dtype)).astype(dtype)
            lumps[index] = Lump(swapped.tobytes(), bsp.entry(index).version)
        lumps[s.LUMP_ENTITIES] = Lump(bsp.lump_bytes(s.LUMP_ENTITIES))
        lumps[s.LUMP_LIGHTING_HDR] = Lump(bytes(16), 1)  # only its presence matters
        return write_bsp(lumps, version=bsp.header.version, map_revision=bsp.header.map_revision)


def test_xbox_360_map_reads_and_builds(tmp_path: Path, manifest_validator) -> None:  # type: ignore[no-untyped-def]
    require_real_maps()
    path = EDGE / "shack.360.bsp"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    world = read_world(path)
    assert world.header.byte_order == "big" and world.header.version == 20
    assert world.header.map_revision == 27
    assert (len(world.planes), len(world.nodes), len(world.leaf_bounds)) == (442, 287, 289)  # PROVENANCE.md
    assert set(world.sides) == {"hdr"} and world.flavour == "hdr"
    assert len(world.sides["hdr"].samples) == 1497 and not world.sides["hdr"].placeholder
    out = tmp_path / "shack"
    assert main(["build", str(path), "-o", str(out), "-q"]) == 0
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    manifest_validator.validate(manifest)
    assert manifest["source"]["byteOrder"] == "big" and manifest["lighting"]["flavour"] == "hdr"

    # The same lumps, byte-swapped to a PC file, read by the plain reference: identical lookups.
    twin = write_map(tmp_path, _little_endian_copy(path), "shack_le.bsp")
    ref = PlainBsp(twin)
    points = np.concatenate([random_points(ref, 3000, seed=3), split_plane_points(ref, per_node=1)])
    leaf, lit, cube = ref.lookup_many("hdr", points)
    got = lookup(build_in_memory(path).arrays, points)
    np.testing.assert_array_equal(got.leaf, leaf)
    np.testing.assert_array_equal(got.lit, lit)
    np.testing.assert_array_equal(got.cube.reshape(-1, 18), cube)
    assert lit.sum() > 1000
