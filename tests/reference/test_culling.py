"""Exact culling keeps every bit: compute_lighting with its per-leaf lists (leafcube.reference.lighting's
``_reachable``) gives what the full gated lists give, on every shared map at many points, and no light
a per-leaf list drops is ever a candidate at a point of that leaf's bounds; the lookup's two sampling
paths (dense per leaf, gathered) give the same cubes.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import leafcube.reference.lookup as lookup_module
from conftest import real_map_params, require_real_maps
from full_list_lighting import full_list_lighting
from leafcube.build import build_in_memory
from leafcube.reference import lighting as L
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays


def _points(arrays: SidecarArrays, seed: int = 0) -> np.ndarray:
    """Uniform in the world, inside every leaf's box, at every box corner and on every box face."""
    rng = np.random.default_rng(seed)
    b = arrays.leafBounds.astype(np.float64)
    lo, hi = b[:, :3], b[:, 3:]
    world = rng.uniform(lo.min(0), hi.max(0), size=(4000, 3))
    inside = np.repeat(lo, 4, 0) + rng.random((4 * len(b), 3)) * np.repeat(hi - lo, 4, 0)
    corners = np.concatenate([np.where(np.array(c, dtype=bool), hi, lo) for c in itertools.product((0, 1), repeat=3)])
    face = lo + rng.random(lo.shape) * (hi - lo)
    face[:, 0] = hi[:, 0]
    return np.concatenate([world, inside, corners, face])


@pytest.mark.parametrize("bsp", real_map_params())
def test_culled_lighting_is_bit_identical(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    result = build_in_memory(bsp)
    arrays = result.arrays
    points = _points(arrays)
    if len(arrays.lightParams) == 0:  # l4d2_tooltextures: no lists to cull; lighting is the cube alone
        got = L.compute_lighting(arrays, points, np.ones(L.STYLE_COUNT))
        assert not np.any(got.candidates), f"{bsp.name} has no world lights, yet lights were candidates"
        return
    for values in (L.style_values(result.world.light_styles, 0.0), np.ones(L.STYLE_COUNT)):
        got = L.compute_lighting(arrays, points, values)
        cube, local, scores, candidates = full_list_lighting(arrays, points, values)
        assert np.array_equal(got.cube.reshape(-1, 18).view(np.uint32), cube.view(np.uint32))
        assert np.array_equal(got.lights, local)
        assert np.array_equal(got.scores.view(np.uint64), scores.view(np.uint64))
        assert np.array_equal(got.candidates, candidates)


@pytest.mark.parametrize("bsp", real_map_params())
def test_per_leaf_lists_never_drop_a_contributing_light(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    result = build_in_memory(bsp)
    arrays = result.arrays
    lights = L._Lights.from_arrays(arrays)
    if lights is None:  # no world lights: nothing a list could drop
        assert len(arrays.lightParams) == 0, f"{bsp.name}: lights in the sidecar, yet none read"
        return
    values = np.ones(L.STYLE_COUNT)
    rng = np.random.default_rng(5)
    b = lights.leaf_bounds
    row, sky = L._list_rows(lights, np.arange(len(b)))
    for leaf in range(len(b)):
        lo, hi = b[leaf, :3], b[leaf, 3:]
        if np.any(lo > hi):
            continue
        corners = np.array([np.where(np.array(c, dtype=bool), hi, lo) for c in itertools.product((0, 1), repeat=3)])
        pts = np.concatenate([lo + rng.random((24, 3)) * (hi - lo), corners])
        for lit in (False, True):
            gated = L._gated(lights, int(row[leaf]), bool(sky[leaf]), lit)
            kept = set(L._reachable(lights, leaf, gated).tolist())
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                valid, *_ = L._candidate_terms(lights, pts, gated, values)
            contributing = set(gated[np.any(valid, axis=0)].tolist())
            assert contributing <= kept, f"leaf {leaf} lit {lit}: dropped {sorted(contributing - kept)}"


def _one_light_lights(
    kind: int, origin: tuple[float, float, float], radius: float, normal: tuple[float, ...], stopdot2: float
) -> L._Lights:
    params = np.zeros((1, 16))
    params[0, 0:3] = origin
    params[0, 3:6] = 100.0
    params[0, 6:9] = normal
    params[0, 9], params[0, 10], params[0, 11], params[0, 12] = 0.9, stopdot2, 1.0, radius
    params[0, 13:16] = (0.0, 0.0, 1.0)
    return L._Lights(
        params=params,
        kind=np.array([kind]),
        style=np.array([0]),
        flags=np.array([0]),
        leaf_vis=np.array([[0, 0]]),
        cluster_lights=np.array([[0, 1], [0, 1]]),
        visible=np.array([0]),
        leaf_bounds=np.array([[0.0, 0.0, 0.0, 64.0, 64.0, 64.0]]),
    )


@pytest.mark.parametrize(
    ("kind", "origin", "radius", "normal", "stopdot2", "culled"),
    [
        # A point light beside the box's +x face at x = 64 + 100: reaching the face exactly is kept.
        (L.LIGHT_POINT, (164.0, 32.0, 32.0), 100.0, (0.0, 0.0, 1.0), 0.0, False),
        (L.LIGHT_POINT, (164.0, 32.0, 32.0), np.nextafter(100.0, 0), (0.0, 0.0, 1.0), 0.0, True),
        (L.LIGHT_POINT, (164.0, 32.0, 32.0), 0.0, (0.0, 0.0, 1.0), 0.0, False),  # no radius: everywhere
        (L.LIGHT_POINT, (164.0, 164.0, 164.0), 173.0, (0.0, 0.0, 1.0), 0.0, True),  # corner distance 173.2
        (L.LIGHT_POINT, (164.0, 164.0, 164.0), 174.0, (0.0, 0.0, 1.0), 0.0, False),
        (L.LIGHT_SPOT, (32.0, 32.0, 32.0), 1.0, (0.0, 0.0, 1.0), 0.5, False),  # inside the box: kept
        # A surface light above the box facing up: the box is behind it (culled); facing down: kept.
        (L.LIGHT_SURFACE, (32.0, 32.0, 70.0), 0.0, (0.0, 0.0, 1.0), 0.0, True),
        (L.LIGHT_SURFACE, (32.0, 32.0, 70.0), 0.0, (0.0, 0.0, -1.0), 0.0, False),
        (L.LIGHT_SURFACE, (32.0, 32.0, 64.0), 0.0, (0.0, 0.0, 1.0), 0.0, False),  # the top face in its plane
        # A spot above facing up is behind only with a cone narrower than a half-space.
        (L.LIGHT_SPOT, (32.0, 32.0, 70.0), 0.0, (0.0, 0.0, 1.0), 0.5, True),
        (L.LIGHT_SPOT, (32.0, 32.0, 70.0), 0.0, (0.0, 0.0, 1.0), -0.5, False),
        (L.LIGHT_SKY, (1e6, 1e6, 1e6), 1.0, (0.0, 0.0, -1.0), 0.0, False),  # the sun has no radius
    ],
)
def test_designed_culling(
    kind: int, origin: tuple[float, ...], radius: float, normal: tuple[float, ...], stopdot2: float, culled: bool
) -> None:
    lights = _one_light_lights(kind, origin, radius, normal, stopdot2)
    kept = L._reachable(lights, 0, np.array([0]))
    assert (kept.size == 0) == culled
    # Wherever culled, the per-point rule gives no candidate anywhere in the box (its corners and inside).
    rng = np.random.default_rng(1)
    pts = np.concatenate(
        [rng.random((500, 3)) * 64, np.array(list(itertools.product((0.0, 64.0), repeat=3))), [[64.0, 32.0, 32.0]]]
    )
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        valid, *_ = L._candidate_terms(lights, pts, np.array([0]), np.ones(L.STYLE_COUNT))
    if culled:
        assert not valid.any()


@pytest.mark.parametrize("bsp", real_map_params())
def test_lookup_paths_agree(bsp: Path | None, monkeypatch: pytest.MonkeyPatch) -> None:
    require_real_maps()
    assert bsp is not None
    arrays = build_in_memory(bsp).arrays
    rng = np.random.default_rng(2)
    b = arrays.leafBounds.astype(np.float64)
    points = np.concatenate([rng.uniform(b[:, :3].min(0), b[:, 3:].max(0), size=(30000, 3)), _points(arrays)])
    default = lookup(arrays, points)
    for dense_min in (1, 10**9):  # every leaf dense; none (the gathered path alone, as before)
        monkeypatch.setattr(lookup_module, "DENSE_MIN", dense_min)
        other = lookup(arrays, points)
        assert np.array_equal(other.cube.view(np.uint32), default.cube.view(np.uint32))
        assert np.array_equal(other.leaf, default.leaf) and np.array_equal(other.lit, default.lit)
    monkeypatch.setattr(lookup_module, "DENSE_BLOCK", 7)
    assert np.array_equal(lookup(arrays, points).cube.view(np.uint32), default.cube.view(np.uint32))
