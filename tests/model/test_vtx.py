"""Strip-group vertex counts of .vtx files in VRAD's order: designed trees (several body parts,
models, LODs, meshes and strip groups; both strip-group header sizes), lying counts and offsets
refused without a hang or a large allocation, the shared models' files, and the check of a .vhv
against them."""

from __future__ import annotations

import struct
import time
import tracemalloc
from collections.abc import Callable

import numpy as np
import pytest

from conftest import SHARED_MAPS, require_real_maps
from leafcube.errors import BspFormatError
from leafcube.model.vhv import parse_vhv
from leafcube.model.vtx import compare_with_vhv, parse_vtx
from leafcube.testing.models import Tree, patched, vhv_bytes, vtx_bytes

PROPS = SHARED_MAPS.parent / "props"

TWO_BY_TWO: Tree = [
    [  # body part 0
        [[[3], [4, 5]], [[2], [1]]],  # model 0: LOD 0 (mesh 0: one group, mesh 1: two), LOD 1
        [[[6]], [[7]]],  # model 1
    ],
    [[[[8, 9, 10]], [[11]]]],  # body part 1, model 0: one mesh of three groups, then LOD 1
]
EXPECTED = [
    # body part, model, lod, mesh, strip group, vertices
    (0, 0, 0, 0, 0, 3),
    (0, 0, 0, 1, 0, 4),
    (0, 0, 0, 1, 1, 5),
    (0, 0, 1, 0, 0, 2),
    (0, 0, 1, 1, 0, 1),
    (0, 1, 0, 0, 0, 6),
    (0, 1, 1, 0, 0, 7),
    (1, 0, 0, 0, 0, 8),
    (1, 0, 0, 0, 1, 9),
    (1, 0, 0, 0, 2, 10),
    (1, 0, 1, 0, 0, 11),
]


@pytest.mark.parametrize("sg_size", [25, 33])
def test_designed_order(sg_size: int) -> None:
    vtx = parse_vtx(vtx_bytes(TWO_BY_TWO, checksum=0xCAFEF00D, sg_size=sg_size), where="x.dx80.vtx")
    assert (vtx.version, vtx.checksum, vtx.num_lods, vtx.strip_group_size) == (7, 0xCAFEF00D, 2, sg_size)
    assert [tuple(int(x) for x in row) for row in vtx.groups] == EXPECTED and vtx.warnings == ()
    assert vtx.vertex_counts.tolist() == [r[5] for r in EXPECTED] and vtx.lods.tolist() == [r[2] for r in EXPECTED]


def test_vrad_walks_the_header_lods() -> None:
    """A model with more LODs than the file header: VRAD walks the header's count; a warning says so."""
    tree: Tree = [[[[[3]], [[2]]]]]
    vtx = parse_vtx(vtx_bytes(tree, num_lods=1), where="x.vtx")
    assert vtx.vertex_counts.tolist() == [3] and len(vtx.warnings) == 1 and "numLODs 2" in vtx.warnings[0]


def test_empty_model() -> None:
    vtx = parse_vtx(vtx_bytes([]), where="x.vtx")
    assert len(vtx.groups) == 0 and vtx.num_lods == 0


# --------------------------------------------------------------------------------------------
# Hostile files: (id, damage, words)

GOOD = vtx_bytes(TWO_BY_TWO)
BP0 = 36  # the body part array follows the header
M0 = BP0 + 16  # two body parts, then body part 0's models


def _shared_arrays(data: bytes) -> bytes:
    """Every one of 6,000 body parts points at the same 6,000 models: a 96 KB file whose tree would
    take 3.6e7 steps to walk."""
    n = 6_000
    raw = bytearray(36 + 8 * n + 8 * n + 12)
    models = 36 + 8 * n
    struct.pack_into("<iiHHiiiiii", raw, 0, 7, 24, 53, 9, 3, 1, 1, 0, n, 36)
    for b in range(n):
        struct.pack_into("<ii", raw, 36 + 8 * b, n, models - (36 + 8 * b))
    return bytes(raw)


HOSTILE: list[tuple[str, Callable[[bytes], bytes], str]] = [
    ("short", lambda d: d[:35], "36-byte VTX header, found 35"),
    ("version-6", patched(0, "<i", 6), "VTX version 7, found 6"),
    ("lods-9", patched(20, "<i", 9), "numLODs 9 outside 0..8"),
    ("lods-negative", patched(20, "<i", -1), "numLODs -1"),
    ("body-parts-huge", patched(28, "<i", 2**31 - 1), "numBodyParts/bodyPartOffset: 2147483647"),
    ("body-parts-negative", patched(28, "<i", -3), "-3 x 8-byte records"),
    ("body-part-offset-out", patched(32, "<i", 10**9), "outside the"),
    ("models-huge", patched(BP0, "<i", 2**30), "body part 0: numModels/modelOffset: 1073741824"),
    ("model-offset-negative", patched(BP0 + 4, "<i", -(10**6)), "body part 0: numModels/modelOffset"),
    ("lod-offset-out", patched(M0 + 4, "<i", 2**31 - 1), "body part 0 model 0: LODs"),
    ("truncated", lambda d: d[: len(d) // 2], "outside the"),
    ("shared-arrays", _shared_arrays, "headers to visit, more than the 96048-byte file holds"),
]


@pytest.mark.parametrize(("damage", "words"), [h[1:] for h in HOSTILE], ids=[h[0] for h in HOSTILE])
def test_hostile(damage: Callable[[bytes], bytes], words: str) -> None:
    data = damage(GOOD)
    tracemalloc.start()
    started = time.perf_counter()
    try:
        with pytest.raises(BspFormatError) as info:
            parse_vtx(data, where="models/x.dx80.vtx")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert words in str(info.value) and str(info.value).startswith("models/x.dx80.vtx: ")
    assert peak < 64 << 20, f"{peak} bytes allocated"
    assert time.perf_counter() - started < 30  # a hang guard, not a speed measurement


def test_strip_group_vertices_outside() -> None:
    """A strip group whose vertices lie outside the file under either header size."""
    data = bytearray(vtx_bytes([[[[[4]]]]]))
    group = 36 + 8 + 8 + 12 + 9  # header, body part, model, LOD, mesh: the only strip group
    struct.pack_into("<i", data, group, 10**6)  # numVerts
    with pytest.raises(BspFormatError, match="strip group 0: vertices: 1000000 x 9-byte records"):
        parse_vtx(bytes(data), where="x.vtx")


def test_ambiguous_size_prefers_back_to_back_vertices() -> None:
    """A mesh of two strip groups with 33-byte headers: read with 25-byte headers the second group's
    fields are the first's topology ints, which point inside the file too, but only the 33-byte
    reading lays the groups' vertices back to back."""
    data = vtx_bytes([[[[[5, 6]]]]], sg_size=33)
    vtx = parse_vtx(data, where="x.vtx")
    assert vtx.strip_group_size == 33 and vtx.vertex_counts.tolist() == [5, 6]


# --------------------------------------------------------------------------------------------
# Comparing a .vhv with the strip groups


def _vhv(counts: list[tuple[int, int]]) -> bytes:
    return vhv_bytes([(lod, np.zeros((n, 4), np.uint8)) for lod, n in counts])


COMPARE: list[tuple[str, list[tuple[int, int]], list[str]]] = [
    ("equal", [(0, 3), (0, 4), (1, 2)], []),
    ("fewer-meshes", [(0, 3), (0, 4)], ["2 meshes, the VTX has 3 strip groups"]),
    ("more-meshes", [(0, 3), (0, 4), (1, 2), (1, 1)], ["4 meshes, the VTX has 3 strip groups"]),
    (
        "one-count",
        [(0, 3), (0, 5), (1, 2)],
        [
            "mesh 1 has 5 vertices (LOD 0), the VTX strip group "
            "(body part 0, model 0, LOD 0, mesh 1, strip group 0) has 4"
        ],
    ),
    ("lod", [(0, 3), (1, 4), (1, 2)], ["mesh 1 has 4 vertices (LOD 1), the VTX strip group"]),
]


@pytest.mark.parametrize(("counts", "expected"), [c[1:] for c in COMPARE], ids=[c[0] for c in COMPARE])
def test_compare_with_vhv(counts: list[tuple[int, int]], expected: list[str]) -> None:
    vtx = parse_vtx(vtx_bytes([[[[[3], [4]], [[2]]]]]), where="x.vtx")
    got = compare_with_vhv(parse_vhv(_vhv(counts), where="x.vhv"), vtx)
    assert len(got) == len(expected) and all(g.startswith(e) for g, e in zip(got, expected, strict=True))


def test_compare_caps_the_list() -> None:
    vtx = parse_vtx(vtx_bytes([[[[[1], [1], [1], [1], [1]]]]]), where="x.vtx")
    got = compare_with_vhv(parse_vhv(_vhv([(0, 2)] * 5), where="x.vhv"), vtx)
    assert len(got) == 4 and got[-1] == "2 more meshes differ"


# --------------------------------------------------------------------------------------------
# Real models (../shared/props): every .vtx parses, carries its MDL's checksum; dx80 == dx90 here

REAL: list[tuple[str, list[int]]] = [
    ("props/computer_cabinet01/computer_cabinet01a", [836, 464]),
    ("props/computer_cabinet01/computer_cabinet01b", [464, 1938]),
    ("props/computer_cabinet01/computer_cabinet01c", [464, 1740]),
    ("prop_cables/cable_floor_02", [394]),
    ("prop_cables/cable_floor_06", [133]),
    ("prop_cables/cable_floor_07", [475]),
    ("platform", [988, 2323, 539]),
    ("arrow", [24]),
    ("props_ricochet/bricks", [96]),
]


@pytest.mark.parametrize(("stem", "counts"), REAL, ids=[r[0].rsplit("/", 1)[-1] for r in REAL])
def test_real_models(stem: str, counts: list[int]) -> None:
    require_real_maps()
    models = PROPS / "models"
    if not models.is_dir():
        pytest.fail(f"{models} is missing from the shared test data", pytrace=False)
    mdl_checksum = struct.unpack_from("<I", (models / f"{stem}.mdl").read_bytes(), 8)[0]
    for suffix in (".dx80.vtx", ".dx90.vtx"):
        path = models / f"{stem}{suffix}"
        if not path.is_file():
            assert suffix == ".dx80.vtx" and not stem.startswith(("props/", "prop_cables/"))  # Ricochet: no dx80
            continue
        vtx = parse_vtx(path.read_bytes(), where=str(path))
        assert vtx.checksum == mdl_checksum and vtx.vertex_counts.tolist() == counts
        assert vtx.lods.tolist() == [0] * len(counts) and vtx.strip_group_size == 25 and vtx.warnings == ()


def test_every_shared_vtx_parses() -> None:
    require_real_maps()
    files = sorted((PROPS / "models").rglob("*.vtx"))
    assert len(files) == 21
    for path in files:
        assert len(parse_vtx(path.read_bytes(), where=str(path)).groups) > 0
