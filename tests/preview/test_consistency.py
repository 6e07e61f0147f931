"""The consistency diagnostic (leafcube.preview.consistency): it finds the agreement a map is designed to have
(the sample map's walls lit by its own cubes) and loses it when the walls' lightmaps are scrambled."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leafcube.preview.consistency import check_map, first_hits, format_table, spearman, sphere_directions
from leafcube.testing.faces import DesignedFace, encode_linear, sample_map_with_walls, with_faces
from leafcube.testing.sample import sample_map


@pytest.mark.parametrize(
    ("a", "b", "want"),
    [
        ([1, 2, 3, 4], [10, 20, 30, 40], 1.0),
        ([1, 2, 3, 4], [4, 3, 2, 1], -1.0),
        ([1, 2, 3, 4, 5], [1, 3, 2, 5, 4], 0.8),
        ([1, 1, 2, 2], [1, 1, 2, 2], 1.0),  # ties: average ranks
    ],
)
def test_spearman(a: list[float], b: list[float], want: float) -> None:
    assert spearman(np.array(a, float), np.array(b, float)) == pytest.approx(want)


def test_rays_hit_the_nearest_triangle() -> None:
    a = np.array([[-1.0, -1, 5], [-1.0, -1, 2]])
    b = np.array([[1.0, -1, 5], [1.0, -1, 2]])
    c = np.array([[0.0, 1, 5], [0.0, 1, 2]])
    origins = np.zeros((3, 3))
    dirs = np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])
    assert first_hits(origins, dirs, a, b, c).tolist() == [1, -1, -1]
    d = sphere_directions(100)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1)
    assert abs(d.mean(axis=0)).max() < 0.02


def test_the_walled_sample_map_agrees_and_scrambled_walls_do_not(tmp_path: Path) -> None:
    walls = tmp_path / "walls.bsp"
    walls.write_bytes(sample_map_with_walls())
    good = check_map(walls, rays=48)
    assert good.samples > 20 and good.spearman > 0.7, format_table([good])
    # The same walls with random lightmaps: the cubes no longer follow them.
    from leafcube.bsp.faces import read_faces
    from leafcube.bsp.lumps import BspFile

    with BspFile(walls) as bsp:
        m = read_faces(bsp, "hdr")
    rng = np.random.default_rng(3)
    faces = []
    verts, starts = m.face_vertices(np.arange(len(m.faces)))
    for f in range(len(m.faces)):
        corners = m.vertexes[verts[starts[f] : starts[f + 1]]].astype(float)
        normal = m.planes["normal"][m.faces["planenum"][f]].astype(float)
        size = m.faces["LightmapTextureSizeInLuxels"][f] + 1
        colour = rng.uniform(0.01, 2.0, 3)
        lux = encode_linear(np.broadcast_to(colour, (size[1], size[0], 3)))
        lv = m.texinfo["lightmapVecs"][m.faces["texinfo"][f]]
        faces.append(
            DesignedFace(
                vertices=tuple(map(tuple, corners)),  # type: ignore[arg-type]
                normal=tuple(normal),  # type: ignore[arg-type]
                luxels=lux,
                s_axis=tuple(lv[0, :3] * 16),  # type: ignore[arg-type]
                t_axis=tuple(lv[1, :3] * 16),  # type: ignore[arg-type]
            )
        )
    scrambled = tmp_path / "scrambled.bsp"
    scrambled.write_bytes(with_faces(sample_map(), faces))
    bad = check_map(scrambled, rays=48)
    assert bad.samples == good.samples
    assert bad.spearman < good.spearman - 0.3, format_table([good, bad])
