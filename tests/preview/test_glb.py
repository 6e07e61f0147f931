"""The preview GLB: valid by the Khronos glTF validator on every shared map, in three.js axes and the
chosen units, inside the world's bounds, counter-clockwise from the front, byte-identical when rebuilt."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from glb_read import primitive_arrays, read_glb

from conftest import IN_CI, ROOT, real_map_params, real_map_paths, require_real_maps
from designed_maps import build_rooms
from leafcube.bsp.faces import read_faces
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import DFACE_T, DMODEL_T
from leafcube.preview.build import preview
from leafcube.preview.glb import SOURCE_UNITS_PER_METRE, glb_bytes
from leafcube.preview.mesh import build_mesh
from leafcube.testing.faces import DesignedFace, with_faces

VALIDATOR = ROOT / "tests" / "preview" / "validate_glb.mjs"
GLTF_VALIDATOR = ROOT / "client" / "node_modules" / "gltf-validator"


def _validate(paths: list[Path]) -> dict[str, dict[str, object]]:
    """The validator's report per file (one node run for them all)."""
    if shutil.which("node") is None or not GLTF_VALIDATOR.is_dir():
        reason = "node or client/node_modules/gltf-validator missing (cd client && npm ci)"
        if IN_CI:
            pytest.fail(reason)
        pytest.skip(reason)
    done = subprocess.run(
        ["node", str(VALIDATOR), *map(str, paths)], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    reports = [json.loads(line) for line in done.stdout.splitlines()]
    return {r["file"]: r for r in reports}


@pytest.fixture(scope="module")
def real_glbs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict[str, object]]]:
    """Every shared map's preview (metres) and its validator report, by map name."""
    out = tmp_path_factory.mktemp("glb")
    paths = {}
    for bsp in real_map_paths():
        target = out / f"{bsp.stem}.glb"
        target.write_bytes(preview(bsp).glb)
        paths[bsp.stem] = target
    reports = _validate(list(paths.values())) if paths else {}
    return {name: (p, reports[str(p)]) for name, p in paths.items()}


@pytest.mark.parametrize("path", real_map_params())
def test_every_shared_map_is_a_valid_glb(
    path: Path | None, real_glbs: dict[str, tuple[Path, dict[str, object]]]
) -> None:
    require_real_maps()
    assert path is not None
    _, report = real_glbs[path.stem]
    assert report["errors"] == 0, report["messages"]
    assert report["warnings"] == 0, report["messages"]


@pytest.mark.parametrize("path", real_map_params())
def test_positions_inside_the_world_bounds_in_three_axes(
    path: Path | None, real_glbs: dict[str, tuple[Path, dict[str, object]]]
) -> None:
    """Brush-face vertices within the world model's bounds (+-1 unit, vbsp's margin). Displacements
    are not inside those bounds on every map (vbsp bounds the world by its brushes: sdk_vehicles'
    terrain rises 163 units out of them, and map_cannals_escape01 has 16 displacement base faces as
    stored 59 units below even the head node's box): each displacement's vertices lie within the box
    of its own base face (three.js axes) grown by its largest offset |vector * dist|."""
    require_real_maps()
    assert path is not None
    glb, _ = real_glbs[path.stem]
    with BspFile(path) as bsp:
        world = bsp.lump_array(14, DMODEL_T)[0]
        faces = bsp.lump_array(7, DFACE_T) if bsp.stored_length(7) else bsp.lump_array(58, DFACE_T)
        lumps = read_faces(bsp, None)
    arrays = primitive_arrays(glb.read_bytes())
    p = arrays["POSITION"].astype(np.float64)
    mesh = preview(path).mesh  # which triangles are displacements (the GLB keeps the mesh's order)
    disp = np.zeros(len(p), dtype=bool)
    disp[mesh.triangles[faces["dispinfo"][mesh.triangle_face] >= 0].reshape(-1)] = True
    assert len(p) == len(mesh.positions)
    boxes = [(~disp, world["mins"], world["maxs"], 1.0)]
    for face in np.unique(mesh.triangle_face[faces["dispinfo"][mesh.triangle_face] >= 0]).tolist():
        info = lumps.dispinfo[lumps.faces["dispinfo"][face]]
        v = lumps.dispverts[info["DispVertStart"] : info["DispVertStart"] + ((1 << info["power"]) + 1) ** 2]
        reach = float(np.max(np.linalg.norm(v["vector"], axis=1) * np.abs(v["dist"])))
        corners = lumps.vertexes[lumps.face_vertices(np.array([face]))[0]]
        own = np.zeros(len(p), dtype=bool)
        own[mesh.triangles[mesh.triangle_face == face].reshape(-1)] = True
        boxes.append((own, corners.min(0), corners.max(0), 1.0 + reach))
    assert sum(int(b[0].sum()) for b in boxes) == len(p)
    for which, lo, hi, slack in boxes:
        lo, hi = lo.astype(np.float64) - slack, hi.astype(np.float64) + slack
        three_lo = np.array([lo[0], lo[2], -hi[1]]) / SOURCE_UNITS_PER_METRE
        three_hi = np.array([hi[0], hi[2], -lo[1]]) / SOURCE_UNITS_PER_METRE
        q = p[which]
        assert np.all(q >= three_lo) and np.all(q <= three_hi), (q.min(0), q.max(0), three_lo, three_hi)


def _designed(tmp_path: Path) -> Path:
    lux = np.zeros((3, 3, 4), dtype=np.uint8)
    lux[..., :3] = 200  # 200 * 2^1 / 255 > 1: clamped in COLOR_0, kept in _LIGHTMAP
    lux[..., 3] = 1
    faces = [
        DesignedFace(vertices=((0, 0, 0), (0, 32, 0), (32, 32, 0), (32, 0, 0)), normal=(0, 0, 1), luxels=lux),
        DesignedFace(
            vertices=((0, 0, 64), (0, 0, 96), (0, 32, 96), (0, 32, 64)),  # clockwise seen from +X
            normal=(1, 0, 0),
            luxels=lux,
            s_axis=(0, 1, 0),
            t_axis=(0, 0, 1),
        ),
    ]
    path = tmp_path / "two.bsp"
    path.write_bytes(with_faces(build_rooms("indexed"), faces))
    return path


def test_axes_units_winding_and_colour_attributes(tmp_path: Path) -> None:
    path = _designed(tmp_path)
    metres = primitive_arrays(preview(path, scale="metres").glb)
    source = primitive_arrays(preview(path, scale="source").glb)
    np.testing.assert_allclose(source["POSITION"], metres["POSITION"] * SOURCE_UNITS_PER_METRE, rtol=1e-6)
    p = source["POSITION"]
    # Source (x, y, z) -> three (x, z, -y): the floor (Source z = 0) is three y = 0, the wall x = 0 at y 64..96
    floor = np.abs(source["NORMAL"][:, 1] - 1) < 1e-6
    assert floor.sum() == 4 and np.all(p[floor, 1] == 0)
    assert set(np.round(p[floor, 2]).tolist()) == {0.0, -32.0}  # Source y 0..32 -> three z 0..-32
    wall = np.abs(source["NORMAL"][:, 0] - 1) < 1e-6
    assert wall.sum() == 4 and np.all(p[wall, 0] == 0) and set(p[wall, 1].tolist()) == {64.0, 96.0}
    # glTF: counter-clockwise seen from the front (the normal's side)
    t = source["indices"]
    a, b, c = (p[t[:, k]].astype(np.float64) for k in range(3))
    assert np.all(np.einsum("ij,ij->i", np.cross(b - a, c - a), source["NORMAL"][t[:, 0]]) > 0)
    want = 200 * 2.0 / 255
    np.testing.assert_allclose(source["_LIGHTMAP"], want, rtol=1e-6)
    assert np.all(source["COLOR_0"] == 1.0)


def test_output_is_deterministic(tmp_path: Path) -> None:
    path = _designed(tmp_path)
    assert preview(path).glb == preview(path).glb
    doc, _ = read_glb(preview(path).glb)
    assert doc["asset"]["extras"]["units"] == "metres"
    assert doc["asset"]["extras"]["sourceUnitsPerUnit"] == SOURCE_UNITS_PER_METRE


def test_designed_and_empty_glbs_validate(tmp_path: Path) -> None:
    """The designed map's GLB, and a map with no drawable face (a valid GLB without a mesh)."""
    designed = tmp_path / "designed.glb"
    designed.write_bytes(preview(_designed(tmp_path)).glb)
    empty_map = tmp_path / "empty.bsp"
    empty_map.write_bytes(build_rooms("indexed").data)
    empty = tmp_path / "empty.glb"
    result = preview(empty_map)
    assert len(result.mesh.triangles) == 0
    empty.write_bytes(result.glb)
    reports = _validate([designed, empty])
    for report in reports.values():
        assert report["errors"] == 0 and report["warnings"] == 0, report


def test_glb_of_mesh_alone_depends_on_the_mesh(tmp_path: Path) -> None:
    from leafcube.bsp.faces import read_faces

    with BspFile(_designed(tmp_path)) as bsp:
        mesh = build_mesh(read_faces(bsp, "ldr"))
    assert glb_bytes(mesh) == glb_bytes(mesh)


def test_metres_are_the_clients() -> None:
    """The preview's metre is client/src/space.js's SOURCE_UNITS_PER_METRE (the viewer and users' scenes use it)."""
    import re

    text = (ROOT / "client" / "src" / "space.js").read_text()
    m = re.search(r"export const SOURCE_UNITS_PER_METRE = 1 / ([0-9.]+);", text)
    assert m is not None, "SOURCE_UNITS_PER_METRE not found in client/src/space.js"
    assert 1 / float(m[1]) == SOURCE_UNITS_PER_METRE
