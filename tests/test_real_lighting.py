"""World lights on every real map: the sidecar's lights are the lump's run-time records, and the
vectorised lighting equals the plain per-point reading of the spec at random points, node corners
and entity origins, with style values at several times.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from leafcube.build import build_in_memory
from leafcube.reference.lighting import compute_lighting, style_values
from plain_lighting import plain_lighting
from plain_reference import PlainBsp
from points import entity_points, random_points, split_plane_points

# (origin 3, intensity 3, normal 3, [shadow_cast_offset 3], cluster, type, style, stopdot, stopdot2,
# exponent, radius, constant, linear, quadratic, flags, texinfo, owner), by the lump's version.
RECORD = {0: "9f3i7f3i", 1: "12f3i7f3i"}


def _lump_records(ref: PlainBsp, lump: int) -> list[tuple[float | int, ...]]:
    """The world-light records decoded with struct from the plain reference's copy of the lump."""
    fmt = "<" + RECORD[ref.lump_info[lump][2]]
    data = ref.lump(lump)
    assert len(data) % struct.calcsize(fmt) == 0
    return list(struct.iter_unpack(fmt, data))


@pytest.mark.parametrize("bsp", real_map_params())
def test_real_map_lights_are_the_lumps_runtime_records(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    result = build_in_memory(bsp)
    arrays, info = result.arrays, result.files.manifest.world_lights
    assert arrays.lightParams is not None and arrays.lightInfo is not None and info is not None
    if info.flavour is None:
        assert len(arrays.lightParams) == 0
        return
    lump = 54 if info.flavour == "hdr" else 15
    records = _lump_records(PlainBsp(bsp), lump)
    wide = info.lump_version == 1
    kept = [r for r in records if r[13 if wide else 10] in (0, 1, 2, 3)]
    assert info.dropped == len(records) - len(kept)
    assert len(arrays.lightParams) == len(kept)
    for row, params, light_info in zip(kept, arrays.lightParams, arrays.lightInfo, strict=True):
        tail = row[12:] if wide else row[9:]
        _cluster, kind, style, stopdot, stopdot2, exponent, radius, c, lin, q, flags = tail[:11]
        expected = [*row[0:9], stopdot, stopdot2, exponent or 1.0, radius, c, lin, q]
        np.testing.assert_array_equal(params, np.array(expected, dtype=np.float32))
        assert light_info.tolist() == [kind, style, flags & 1]
    # Every list holds skylights, and only lights whose cluster the row's cluster can see.
    assert arrays.clusterLights is not None and arrays.visibleLights is not None
    vis = result.world.visibility
    for row_index, (first, count) in enumerate(arrays.clusterLights.tolist()):
        members = arrays.visibleLights[first : first + count].tolist()
        assert members == sorted(set(members))
        for j, record in enumerate(kept):
            light_cluster, kind = record[12 if wide else 9], record[13 if wide else 10]
            sees = (
                row_index == 0
                or vis is None
                or kind == 3
                or not 0 <= light_cluster < vis.num_clusters
                or bool(vis.pvs[row_index - 1, light_cluster])
            )
            assert (j in members) == sees, (row_index, j)


@pytest.mark.parametrize("bsp", real_map_params())
def test_real_map_lighting_matches_the_plain_reading(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    ref = PlainBsp(bsp)
    points = np.concatenate(
        [random_points(ref, 400, seed=3), split_plane_points(ref, per_node=1, seed=3)[:300], entity_points(ref)[:300]]
    )
    result = build_in_memory(bsp)
    styles = result.files.manifest.light_styles
    for seconds in (0.0, 0.75):
        values = style_values(styles, seconds)
        got = compute_lighting(result.arrays, points, values)
        for i, point in enumerate(points):
            want = plain_lighting(result.arrays, tuple(point), list(values))
            lights = [int(v) for v in got.lights[i] if v >= 0]
            where = f"{bsp.name} t={seconds} point {i} {point.tolist()}"
            assert lights == want.lights, where
            assert got.candidates[i] == want.candidates, where
            # A spot's t ** exponent may differ in the last bit between numpy and libm.
            np.testing.assert_allclose(got.scores[i][: len(lights)], want.scores, rtol=1e-12, err_msg=where)
            np.testing.assert_allclose(got.cube[i].ravel(), want.cube, rtol=2.5e-7, atol=0, err_msg=where)


def test_the_xbox_360_map_lights_big_endian_lzma_lumps() -> None:
    # Lump 54 (version 1, LZMA) and the vis lump (LZMA) of a big-endian file.
    require_real_maps()
    from conftest import SHARED_MAPS

    bsp = SHARED_MAPS / "edge" / "shack.360.bsp"
    assert bsp.is_file(), f"{bsp} is listed in PROVENANCE.md"
    result = build_in_memory(bsp)
    info = result.files.manifest.world_lights
    assert info is not None and (info.flavour, info.lump_version, info.visibility) == ("hdr", 1, True)
    arrays = result.arrays
    assert arrays.lightInfo is not None
    assert arrays.lightInfo[:, 0].tolist() == [2, 3]  # spot and sun; the skyambient is dropped
    assert info.dropped == 1 and len(arrays.clusterLights) == 151  # type: ignore[arg-type]
    points = np.random.default_rng(9).uniform(result.world.world_mins, result.world.world_maxs, (400, 3))
    got = compute_lighting(arrays, points, style_values(()))
    assert (got.lights >= 0).any()
    for i, point in enumerate(points):
        want = plain_lighting(arrays, tuple(point), list(style_values(())))
        assert [int(v) for v in got.lights[i] if v >= 0] == want.lights
        np.testing.assert_allclose(got.cube[i].ravel(), want.cube, rtol=2.5e-7, atol=0)
