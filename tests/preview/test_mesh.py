"""The preview mesh: designed faces with known lightmaps give the known vertex colours; displacements
are built on their base face as builddisp.cpp does; on real maps triangles are counted independently
from the lumps and displacements meet their neighbours without cracks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MAPS, real_map_params, require_real_maps
from designed_maps import build_rooms
from leafcube.bsp.faces import read_faces
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import DFACE_T, DMODEL_T, TEXINFO_T
from leafcube.preview.build import preview
from leafcube.preview.mesh import GREY, displacement_grid
from leafcube.testing.faces import DesignedDisplacement, DesignedFace, with_faces

RNG = np.random.default_rng(15)


def _luxels(h: int, w: int) -> np.ndarray:
    raw = np.zeros((h, w, 4), dtype=np.uint8)
    raw[..., :3] = RNG.integers(0, 256, size=(h, w, 3))
    raw[..., 3] = RNG.integers(-3, 3, size=(h, w)).astype(np.int8).view(np.uint8)
    return raw


def _linear(raw: np.ndarray) -> np.ndarray:
    """c * 2^e / 255, written out here from the reference, not through leafcube."""
    e = raw[..., 3].astype(np.int8).astype(np.float64)
    return raw[..., :3].astype(np.float64) * (2.0**e)[..., None] / 255.0


FLOOR_LUXELS = _luxels(3, 3)  # face at x 0..32, y 0..32: s = x / 16, t = y / 16, mins 0, size 2 x 2
OFFSET_LUXELS = _luxels(2, 4)  # face at x 40..72, y 0..16: s 2.5..4.5, mins 2, size 3 x 1
HDR_FLOOR = _luxels(3, 3)
DISP_LUXELS = _luxels(5, 5)  # power 2 (N = 4), U = V = 4: vertex (i, j) sits on luxel (t = i, s = j)


def _floor_faces() -> list[DesignedFace]:
    floor = DesignedFace(
        vertices=((0, 0, 0), (0, 32, 0), (8, 32, 0), (32, 32, 0), (32, 0, 0)),  # clockwise from +Z
        normal=(0, 0, 1),
        luxels=FLOOR_LUXELS,
        hdr_luxels=HDR_FLOOR,
    )
    offset = DesignedFace(
        vertices=((40, 0, 0), (40, 16, 0), (72, 16, 0), (72, 0, 0)),
        normal=(0, 0, 1),
        luxels=OFFSET_LUXELS,
    )
    sky = DesignedFace(vertices=((0, 0, 200), (32, 0, 200), (32, 32, 200)), normal=(0, 0, -1), luxels=None, flags=0x4)
    dark = DesignedFace(vertices=((100, 0, 0), (100, 16, 0), (116, 16, 0)), normal=(0, 0, 1), luxels=None)
    return [floor, offset, sky, dark]


def _disp_offsets() -> np.ndarray:
    i, j = np.divmod(np.arange(25), 5)
    out = np.zeros((25, 3))
    out[:, 2] = 10 * i + j + 1  # every vertex its own height: found again by position
    return out


DISP_BASE = ((0.0, 0.0, 100.0), (0.0, 64.0, 100.0), (64.0, 64.0, 100.0), (64.0, 0.0, 100.0))


def _disp_face() -> DesignedFace:
    return DesignedFace(
        vertices=DISP_BASE,
        normal=(0, 0, 1),
        luxels=DISP_LUXELS,
        luxel_size=16,
        displacement=DesignedDisplacement(power=2, offsets=_disp_offsets(), start=2),
    )


def _write(tmp_path: Path, faces: list[DesignedFace], name: str = "faces.bsp", **kw: object) -> Path:
    path = tmp_path / name
    path.write_bytes(with_faces(build_rooms("indexed", **kw), faces))  # type: ignore[arg-type]
    return path


def _colour_at(mesh_positions: np.ndarray, colours: np.ndarray, point: tuple[float, float, float]) -> np.ndarray:
    d = np.linalg.norm(mesh_positions - np.asarray(point), axis=1)
    hits = np.flatnonzero(d < 1e-4)
    assert hits.size, f"no vertex at {point}"
    return colours[hits]


def test_known_lightmap_gives_known_vertex_colours(tmp_path: Path) -> None:
    path = _write(tmp_path, _floor_faces())
    result = preview(path, flavour="ldr")
    m = result.mesh
    fl, ol = _linear(FLOOR_LUXELS), _linear(OFFSET_LUXELS)  # [t, s, rgb]
    cases = [
        ((0, 0, 0), fl[0, 0]),
        ((0, 32, 0), fl[2, 0]),
        ((32, 32, 0), fl[2, 2]),
        ((32, 0, 0), fl[0, 2]),
        ((8, 32, 0), (fl[2, 0] + fl[2, 1]) / 2),  # s = 0.5: half way between two luxel centres
        ((40, 0, 0), (ol[0, 0] + ol[0, 1]) / 2),  # s = 2.5 - mins 2 = 0.5
        ((72, 16, 0), (ol[1, 2] + ol[1, 3]) / 2),  # s = 4.5 - 2 = 2.5
        ((100, 0, 0), np.zeros(3)),  # lit by nothing (lightofs -1): black
    ]
    for point, want in cases:
        got = _colour_at(m.positions, m.colors, point)
        np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), rtol=1e-6, atol=1e-7, err_msg=str(point))
    # the sky face is left out: 3 + 2 + 1 triangles, no vertex at z = 200
    assert len(m.triangles) == 3 + 2 + 1
    assert not np.any(m.positions[:, 2] == 200)
    assert m.left_out == 1


def test_flavour_follows_the_sidecar(tmp_path: Path) -> None:
    path = _write(tmp_path, _floor_faces())
    auto = preview(path)  # build's auto: HDR (compiled, non-zero)
    ldr = preview(path, flavour="ldr")
    assert auto.flavour == "hdr" and ldr.flavour == "ldr"
    np.testing.assert_allclose(
        _colour_at(auto.mesh.positions, auto.mesh.colors, (0, 0, 0))[0], _linear(HDR_FLOOR)[0, 0], rtol=1e-6
    )
    np.testing.assert_allclose(
        _colour_at(ldr.mesh.positions, ldr.mesh.colors, (0, 0, 0))[0], _linear(FLOOR_LUXELS)[0, 0], rtol=1e-6
    )


def test_map_without_lightmaps_is_grey_with_a_warning(tmp_path: Path) -> None:
    path = _write(tmp_path, _floor_faces(), ldr="none", hdr="none")
    result = preview(path)
    assert result.flavour is None
    assert np.all(result.mesh.colors == np.float32(GREY))
    assert any("no lightmaps" in w for w in result.warnings)


def test_displacement_grid_and_colours(tmp_path: Path) -> None:
    path = _write(tmp_path, [_disp_face()])
    m = preview(path, flavour="ldr").mesh
    assert m.displacements == 1 and m.brush_faces == 0
    assert len(m.triangles) == 2 * 4**2
    # Start corner = base vertex 2: C0 = (64, 64), C1 = (64, 0), C2 = (0, 0), C3 = (0, 64).
    c0, c1, c2, c3 = (np.asarray(DISP_BASE[k]) for k in (2, 3, 0, 1))
    lux = _linear(DISP_LUXELS)
    for i in range(5):
        for j in range(5):
            flat = (c0 + (c1 - c0) * i / 4) + ((c3 + (c2 - c3) * i / 4) - (c0 + (c1 - c0) * i / 4)) * j / 4
            point = tuple(flat + np.array([0.0, 0.0, 10 * i + j + 1]))
            got = _colour_at(m.positions, m.colors, point)  # type: ignore[arg-type]
            np.testing.assert_allclose(got[0], lux[i, j], rtol=1e-6, atol=1e-7, err_msg=f"vertex {(i, j)}")
    # normals of a surface rising with i and j still point up (front side), not down
    assert np.all(m.normals[:, 2] > 0.5)


def test_designed_winding_faces_the_front(tmp_path: Path) -> None:
    """Source keeps clockwise-from-the-front triangles: cross(b - a, c - a) points away from the normal."""
    m = preview(_write(tmp_path, [*_floor_faces(), _disp_face()])).mesh
    a, b, c = (m.positions[m.triangles[:, k]].astype(np.float64) for k in range(3))
    facing = np.einsum("ij,ij->i", np.cross(b - a, c - a), m.normals[m.triangles[:, 0]])
    assert np.all(facing < 0)


# --- real maps -----------------------------------------------------------------------------------------------

_LEFT_OUT = 0x2 | 0x4 | 0x40 | 0x80 | 0x100 | 0x200  # SKY2D SKY TRIGGER NODRAW HINT SKIP (bspflags.h)


def _expected_triangles(path: Path) -> int:
    """(numedges - 2) per drawn brush face + 2 * 4^power per drawn displacement, from the raw lumps."""
    with BspFile(path) as bsp:
        faces = bsp.lump_array(7, DFACE_T)
        if not len(faces):
            faces = bsp.lump_array(58, DFACE_T)
        texinfo = bsp.lump_array(6, TEXINFO_T)
        model = bsp.lump_array(14, DMODEL_T)[0]
        power = np.frombuffer(bsp.lump_bytes(26), dtype=">i4" if bsp.big_endian else "<i4").reshape(-1, 44)[:, 5]
    world = faces[int(model["firstface"]) : int(model["firstface"]) + int(model["numfaces"])]
    drawn = [(f, texinfo[f["texinfo"]]["flags"]) for f in world if f["texinfo"] >= 0 and f["numedges"] >= 3]
    total = 0
    for f, flags in drawn:
        if flags & _LEFT_OUT:
            continue
        total += 2 * 4 ** int(power[f["dispinfo"]]) if f["dispinfo"] >= 0 else int(f["numedges"]) - 2
    return total


@pytest.mark.parametrize("path", real_map_params())
def test_real_map_triangle_count(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    m = preview(path).mesh
    assert len(m.triangles) == _expected_triangles(path) > 0


DISPLACEMENT_MAPS = ("sdk_vehicles", "itemtest", "test2_tf2", "generic_test_gmod")


@pytest.mark.parametrize("name", DISPLACEMENT_MAPS)
def test_displacements_meet_their_neighbours(name: str) -> None:
    """Where two displacements share a base edge, every vertex of the coarser side lies on a vertex of
    the other's side (same power: the two sides coincide), within 0.05 units."""
    require_real_maps()
    path = SHARED_MAPS / f"{name}.bsp"
    with BspFile(path) as bsp:
        lumps = read_faces(bsp, None)
    disp_faces = np.flatnonzero(lumps.faces["dispinfo"] >= 0)
    sides: list[tuple[np.ndarray, np.ndarray, int]] = []  # (corner pair [2, 3], side vertices [n, 3], disp)
    for face in disp_faces.tolist():
        grid, power, corners, _, _ = displacement_grid(lumps, np.array([face]))
        w = (1 << int(power[0])) + 1
        g = grid[0].reshape(w, w, 3)
        c = corners[0]
        # row i = 0 runs C0 -> C3, i = N runs C1 -> C2, column j = 0 C0 -> C1, j = N C3 -> C2
        for pair, verts in (((0, 3), g[0]), ((1, 2), g[-1]), ((0, 1), g[:, 0]), ((3, 2), g[:, -1])):
            sides.append((c[list(pair)], verts, face))
    shared = 0
    for a in range(len(sides)):
        for b in range(a + 1, len(sides)):
            ca, va, fa = sides[a]
            cb, vb, fb = sides[b]
            if fa == fb:
                continue
            same = np.allclose(ca, cb, atol=0.02) or np.allclose(ca, cb[::-1], atol=0.02)
            if not same:
                continue
            shared += 1
            coarse, fine = (va, vb) if len(va) <= len(vb) else (vb, va)
            gap = np.linalg.norm(coarse[:, None, :] - fine[None, :, :], axis=2).min(axis=1)
            assert gap.max() < 0.05, f"{name}: faces {fa} and {fb}: a crack of {gap.max():.3f} units"
    assert shared > 0, f"{name}: no displacement shares an edge with another: the test checked nothing"


@pytest.mark.parametrize("path", real_map_params())
def test_real_map_brush_vertices_sit_on_their_lightmap(path: Path | None) -> None:
    """Every brush-face vertex's luxel coordinate lies in [0, size] (the reference's 10,547/10,547),
    so the colours are samples of the face's own lightmap, not of a neighbour's bytes."""
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp:
        lumps = read_faces(bsp, None)
    ids = np.flatnonzero((lumps.faces["dispinfo"] < 0) & (lumps.faces["texinfo"] >= 0))
    lit = ids[lumps.texinfo["flags"][lumps.faces["texinfo"][ids]] & 0x400 == 0]  # VRAD lights non-NOLIGHT faces
    verts, starts = lumps.face_vertices(lit)
    counts = np.diff(starts)
    f = lumps.faces[lit]
    vecs = np.repeat(lumps.texinfo["lightmapVecs"][f["texinfo"]].astype(np.float64), counts, axis=0)
    p = lumps.vertexes[verts].astype(np.float64)
    st = (
        np.einsum("nj,nij->ni", p, vecs[:, :, :3])
        + vecs[:, :, 3]
        - np.repeat(f["LightmapTextureMinsInLuxels"], counts, axis=0)
    )
    size = np.repeat(f["LightmapTextureSizeInLuxels"], counts, axis=0)
    outside = (st < -0.01) | (st > size + 0.01)
    off = int(outside.any(axis=1).sum())
    assert off <= 0.001 * len(st), f"{off} of {len(st)} vertices off their lightmap"  # sdk_vehicles: none to check


@pytest.mark.parametrize("path", real_map_params())
def test_real_map_seams_agree(path: Path | None) -> None:
    """Two coplanar faces of one texinfo meeting at a vertex give it the same colour (the reference: median
    difference 0 over 18,258 samples): the luxel position (mins, luxel centres) is right, not half a luxel off."""
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp:
        lumps = read_faces(bsp, None)
    result = preview(path)
    if result.flavour is None:
        return  # no lightmaps: every vertex is grey
    m = result.mesh
    with BspFile(path) as bsp:
        lit = read_faces(bsp, result.flavour)
    brush = lit.faces["dispinfo"][m.triangle_face] < 0
    # each vertex's face: the face of any triangle using it
    vertex_face = np.full(len(m.positions), -1)
    vertex_face[m.triangles[brush].reshape(-1)] = np.repeat(m.triangle_face[brush], 3)
    ok = vertex_face >= 0
    f = vertex_face[ok]
    key = np.column_stack(
        [
            np.round(m.positions[ok].astype(np.float64) * 8).astype(np.int64),
            lumps.faces["texinfo"][f],
            lumps.faces["planenum"][f],
        ]
    )
    colour = m.colors[ok].astype(np.float64)
    _, group, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    shared = counts[group] > 1
    order = np.argsort(group[shared], kind="stable")
    g, c, face = group[shared][order], colour[shared][order], f[shared][order]
    first = np.r_[True, g[1:] != g[:-1]]
    ref = c[np.maximum.accumulate(np.where(first, np.arange(len(g)), 0))]  # each group's first vertex
    other = ~first & (face != face[np.maximum.accumulate(np.where(first, np.arange(len(g)), 0))])
    if not other.any():
        return  # no seams between coplanar faces in this map
    diff = np.abs(c[other] - ref[other]).max(axis=1) / np.maximum(ref[other].max(axis=1), 1e-3)
    assert np.median(diff) < 0.002, f"{other.sum()} seam vertices, median relative difference {np.median(diff):.3f}"


def test_brush_entities_are_placed_at_their_origin_and_angles(tmp_path: Path) -> None:
    """--entities: model 1's face, lit in model space, drawn at the entity's AngleMatrix(0 90 0) and origin."""
    from leafcube.testing.builder import Lump, entities_text, write_bsp
    from leafcube.testing.faces import face_lumps

    door = DesignedFace(
        vertices=((0, 0, 0), (0, 32, 0), (32, 32, 0), (32, 0, 0)), normal=(0, 0, 1), luxels=FLOOR_LUXELS
    )
    floor, offset, _, _ = _floor_faces()
    built = build_rooms("indexed")
    lumps = face_lumps(built, [floor, offset, door], models=[2, 1])
    ents = [
        {"classname": "worldspawn"},
        {"classname": "func_door", "model": "*1", "origin": "100 0 50", "angles": "0 90 0"},
    ]
    lumps[0] = Lump(entities_text(ents))
    path = tmp_path / "door.bsp"
    path.write_bytes(write_bsp(lumps, version=built.version))
    plain = preview(path, flavour="ldr").mesh
    with_door = preview(path, flavour="ldr", entities=True).mesh
    assert with_door.entities == 1 and len(with_door.triangles) == len(plain.triangles) + 2
    fl = _linear(FLOOR_LUXELS)
    # model (x, y, 0) -> world (100 - y, 50 + ..): yaw 90 turns model +X to world +Y and model +Y to world -X
    for model_xy, lux in (((0, 0), fl[0, 0]), ((32, 0), fl[0, 2]), ((0, 32), fl[2, 0]), ((32, 32), fl[2, 2])):
        world = (100 - model_xy[1], model_xy[0], 50)
        got = _colour_at(with_door.positions, with_door.colors, world)
        np.testing.assert_allclose(got[0], lux, rtol=1e-6, err_msg=str(model_xy))
    door_tris = with_door.triangle_face == 2
    np.testing.assert_allclose(
        with_door.normals[with_door.triangles[door_tris].reshape(-1)], [[0, 0, 1]] * 6, atol=1e-6
    )
