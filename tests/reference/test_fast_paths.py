"""The fast lookup and lighting paths give the spec's bits: each is checked against a plain per-point reading
of the spec (Python floats, one point and one sample or light at a time) on every shared map at many points,
and against itself with its shortcuts off (the walk's start-node grid, the threads, merged lighting passes,
the exact-zero fold), bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

import leafcube.reference.lighting as L
import leafcube.reference.lookup as lookup_module
import leafcube.reference.threads as threads
from conftest import real_map_params, require_real_maps
from full_list_lighting import full_list_lighting
from leafcube.build import build_in_memory
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from plain_lighting import plain_lighting


def plain_lookup(arrays: SidecarArrays, point: tuple[float, float, float]) -> tuple[int, bool, list[float]]:
    """The spec's "Lookup" for one point, as written: (leaf, lit, cube as 18 float32 values)."""
    x, y, z = point
    node = 0
    leaf = 0  # a walk still going after N steps gives up at leaf 0
    for _ in range(len(arrays.nodes)):
        plane, front, back = (int(v) for v in arrays.nodes[node])
        nx, ny, nz, dist = (float(v) for v in arrays.planes[plane])
        d = nx * x + ny * y + nz * z - dist
        nxt = front if d >= 0 else back
        if nxt < 0:
            leaf = -1 - nxt
            break
        node = nxt
    src, first, count = (int(v) for v in arrays.leafAmbient[leaf])
    if src < 0 or count == 0 or not all(math.isfinite(v) for v in point):
        return leaf, False, [0.0] * 18
    mins = [float(v) for v in arrays.leafBounds[src][:3]]
    maxs = [float(v) for v in arrays.leafBounds[src][3:]]
    acc, sum_w = [0.0] * 18, 0.0
    for s in range(first, first + count):
        q = [float(v) for v in arrays.samplePositions[s]]
        pos = [mins[a] + (q[a] / 255) * (maxs[a] - mins[a]) for a in range(3)]
        dx, dy, dz = x - pos[0], y - pos[1], z - pos[2]
        w = 1 / (dx * dx + dy * dy + dz * dz + 1)
        sum_w += w
        colours = arrays.sampleColors[s].reshape(6, 3)
        for f in range(6):
            scale = 2.0 ** int(arrays.sampleExponents[s][f])
            for ch in range(3):
                acc[3 * f + ch] += w * (float(colours[f][ch]) * scale)
    return leaf, True, [float(np.float32(a / sum_w)) for a in acc]


def _points(arrays: SidecarArrays, n: int, seed: int) -> np.ndarray:
    """Uniform in the world and around it, inside every leaf's box, on box corners and at integers (which
    hit axial planes and bounds exactly), a few NaN and infinite."""
    rng = np.random.default_rng(seed)
    b = arrays.leafBounds.astype(np.float64)
    lo, hi = b[:, :3].min(axis=0), b[:, 3:].max(axis=0)
    world = rng.uniform(lo - 32, hi + 32, size=(n, 3))
    inside = np.repeat(b[:, :3], 2, 0) + rng.random((2 * len(b), 3)) * np.repeat(b[:, 3:] - b[:, :3], 2, 0)
    corners = np.concatenate([np.where(np.array(c, dtype=bool), b[:, 3:], b[:, :3]) for c in ((0, 0, 0), (1, 1, 1))])
    points = np.concatenate([world, inside, corners, np.round(world[: n // 4])])
    rng.shuffle(points)
    points[::1009] = np.nan
    points[3::1009, 2] = -np.inf
    return points


@pytest.fixture(scope="module", params=real_map_params())
def real_map(request: pytest.FixtureRequest) -> Iterator[tuple[Path, object]]:
    require_real_maps()
    assert request.param is not None
    yield request.param, build_in_memory(request.param)


def test_lookup_is_the_plain_spec_at_many_points(real_map: tuple[Path, object]) -> None:
    bsp, result = real_map
    arrays = result.arrays  # type: ignore[attr-defined]
    points = _points(arrays, 40_000, seed=3)  # enough points for the start-node grid
    assert len(points) >= lookup_module.GRID_MIN
    got = lookup(arrays, points)
    step = max(1, len(points) // 1500)
    for i in range(0, len(points), step):
        leaf, lit, cube = plain_lookup(arrays, tuple(float(v) for v in points[i]))  # type: ignore[arg-type]
        where = f"{bsp.name} point {i} {points[i].tolist()}"
        assert int(got.leaf[i]) == leaf, where
        assert bool(got.lit[i]) == lit, where
        assert _same_bits(got.cube[i].reshape(18), np.array(cube, np.float32)), where


def _apply(setting: dict[str, Any], module: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    """Patch a test's shortcut setting in: ``threads`` caps the thread pool, every other name is ``module``'s."""
    for name, value in setting.items():
        if name == "threads":
            monkeypatch.setattr(threads, "THREADS", value)
        else:
            monkeypatch.setattr(module, name, value)


@pytest.mark.parametrize(
    "setting",
    [
        {"GRID_MIN": 10**12},  # the plain walk from the root
        {"GRID_LEVELS": 0, "GRID_POINTS_PER_CELL": 1},  # a fine grid without refinement
        {"GRID_POINTS_PER_CELL": 10**6},  # one cell
        {"DENSE_MIN": 1, "DENSE_BLOCK": 333},  # every leaf on its own, odd blocks
        {"DENSE_MIN": 10**9, "GATHER_BLOCK": 1000},  # every point gathered
        {"threads": 1},
    ],
    ids=lambda s: ",".join(f"{k}={v}" for k, v in s.items()),
)
def test_lookup_shortcuts_change_no_bit(
    real_map: tuple[Path, object], setting: dict[str, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, result = real_map
    arrays = result.arrays  # type: ignore[attr-defined]
    points = _points(arrays, 30_000, seed=4)
    default = lookup(arrays, points)
    _apply(setting, lookup_module, monkeypatch)
    other = lookup(arrays, points)
    assert np.array_equal(other.leaf, default.leaf)
    assert np.array_equal(other.lit, default.lit) and np.array_equal(other.solid, default.solid)
    assert np.array_equal(other.cube.view(np.uint32), default.cube.view(np.uint32))


def _lit_values(result: object) -> list[np.ndarray]:
    styles = result.world.light_styles  # type: ignore[attr-defined]
    off = L.style_values(styles, 0.0)
    off[0] = 0.0  # the baked props' values: every unstyled light leaves the lists
    return [L.style_values(styles, 0.0), L.style_values(styles, 0.75), off]


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """float32 arrays equal bit for bit, any two NaNs alike (a NaN's sign and payload are the CPU's)."""
    return bool(np.all((a.view(np.uint32) == b.view(np.uint32)) | (np.isnan(a) & np.isnan(b))))


def _assert_lighting_is_plain(arrays: SidecarArrays, points: np.ndarray, values: np.ndarray, where: str) -> None:
    got = L.compute_lighting(arrays, points, values)
    for i, point in enumerate(points):
        want = plain_lighting(arrays, tuple(float(v) for v in point), [float(v) for v in values])  # type: ignore[arg-type]
        at = f"{where} point {i} {point.tolist()}"
        lights = [int(v) for v in got.lights[i] if v >= 0]
        assert lights == want.lights, at
        assert int(got.candidates[i]) == want.candidates, at
        assert got.scores[i][: len(lights)].tolist() == want.scores, at
        assert _same_bits(got.cube[i].reshape(18), np.array(want.cube, np.float32)), at


def test_lighting_is_the_plain_spec_at_many_points(real_map: tuple[Path, object]) -> None:
    bsp, result = real_map
    arrays = result.arrays  # type: ignore[attr-defined]
    points = _points(arrays, 800, seed=5)[:1200]
    for k, values in enumerate(_lit_values(result)):
        _assert_lighting_is_plain(arrays, points, values, f"{bsp.name} values {k}")


@pytest.mark.parametrize(
    "setting",
    [
        {"_MERGE_MAX_POINTS": 0},  # no merged passes: one list per pass
        {"_MERGE_MAX_POINTS": 10**9, "_MERGE_SLACK": 10.0},  # everything merged that fits
        {"_PASS_ELEMENTS": 1},  # one point a pass
        {"threads": 1},
    ],
    ids=lambda s: ",".join(f"{k}={v}" for k, v in s.items()),
)
def test_lighting_shortcuts_change_no_bit(
    real_map: tuple[Path, object], setting: dict[str, float], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, result = real_map
    arrays = result.arrays  # type: ignore[attr-defined]
    points = _points(arrays, 3000, seed=6)
    values = _lit_values(result)[0]
    default = L.compute_lighting(arrays, points, values)
    _apply(setting, L, monkeypatch)
    other = L.compute_lighting(arrays, points, values)
    _assert_same_lighting(other, default)


def _assert_same_lighting(a: L.LightingResult, b: L.LightingResult) -> None:
    assert np.array_equal(a.cube.view(np.uint32), b.cube.view(np.uint32))
    assert np.array_equal(a.lights, b.lights) and np.array_equal(a.candidates, b.candidates)
    assert np.array_equal(a.scores.view(np.uint64), b.scores.view(np.uint64))
    assert np.array_equal(a.style_mask, b.style_mask)


def _hostile(arrays: SidecarArrays, case: str) -> SidecarArrays:
    """The map's arrays with lights no real map has, which the exact-zero fold must leave to the term by term
    one (:func:`leafcube.reference.lighting._rank_and_fold`): an infinite colour, a sun with a NaN direction,
    negative intensities."""
    params = arrays.lightParams.copy()
    info = arrays.lightInfo
    if case == "infinite":  # with style values of 1e300 (the test's): infinite colours and scores
        params[::7, 13:16] = (np.float32(1e-30), 0, 0)
    elif case == "nan sun":
        suns = np.flatnonzero(info[:, 0] == L.LIGHT_SKY)
        params[suns, 6] = np.nan
    elif case == "negative":
        params[::3, 3:6] *= -1
        params[::3, 4] = 0  # green 0: some of these still score > 0
    return SidecarArrays(**{**dict(arrays.items()), "lightParams": params})


@pytest.mark.parametrize("case", ["infinite", "nan sun", "negative"])
def test_hostile_lights_are_folded_term_by_term(real_map: tuple[Path, object], case: str) -> None:
    """Lights no real map has (:func:`_hostile`) give what the term-by-term fold gives. (With an infinite
    score the library, as before, leaves the light out of the local lights and the fold, where the plain
    reading of the spec ranks it first.)"""
    bsp, result = real_map
    arrays = result.arrays  # type: ignore[attr-defined]
    points = _points(arrays, 600, seed=8)
    values = np.full(L.STYLE_COUNT, 1e300 if case == "infinite" else 1.0)
    if len(arrays.lightParams) == 0:  # no light to make hostile: the spec's answer is the 1.0 cube, no lights
        got, base = L.compute_lighting(arrays, points, values), lookup(arrays, points)
        assert _same_bits(got.cube.reshape(-1, 18), base.cube.reshape(-1, 18)), bsp.name
        assert np.all(got.lights == -1) and not got.candidates.any(), bsp.name
        return
    hostile = _hostile(arrays, case)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        got = L.compute_lighting(hostile, points, values)
        cube, local, scores, candidates = full_list_lighting(hostile, points, values)
        if case == "negative":
            _assert_lighting_is_plain(hostile, points[:300], values, f"{bsp.name} {case}")
    assert _same_bits(got.cube.reshape(-1, 18), cube)
    assert np.array_equal(got.lights, local) and np.array_equal(got.candidates, candidates)
    assert np.array_equal(got.scores.view(np.uint64), scores.view(np.uint64))


def test_the_grid_is_used_and_skips_steps(real_map: tuple[Path, object]) -> None:
    """Not a test of bits (those are above) but that the shortcut is taken: on a real map most uniform
    points start below the root or in their leaf already."""
    _, result = real_map
    prep = lookup_module.PreparedArrays.from_arrays(result.arrays)  # type: ignore[attr-defined]
    assert prep.nodes.gridable
    points = _points(result.arrays, 40_000, seed=9)  # type: ignore[attr-defined]
    grid = lookup_module._Grid.over(prep, prep.nodes, points)
    assert grid is not None
    start = grid.start(points)
    assert np.mean(start != 0) > 0.5 or len(prep.children) < 8


def test_a_grid_cell_box_holds_its_points() -> None:
    """The padded box of the cell a point is given holds the point, at every magnitude a map can have."""
    rng = np.random.default_rng(10)
    for scale in (1e-3, 1.0, 3e4, 1e8):
        lo, hi = np.array([-scale, -2 * scale, 5 * scale]), np.array([scale, 7 * scale, 5 * scale])  # z flat
        points = rng.uniform(lo, hi, size=(20000, 3))
        points[:3000] = np.clip(np.round(points[:3000] * 7) / 7, lo, hi)  # on cell edges, in the grid
        for res in (1, 3, 64, 1000):
            size = (hi - lo) / res
            pad = size * 2.0**-20 + (np.abs(lo) + np.abs(hi)) * 2.0**-40
            inverse = np.divide(1.0, size, out=np.zeros(3), where=size > 0)
            index = np.clip(((points - lo) * inverse).astype(np.int64), 0, res - 1)
            box_lo, box_hi = lo + index * size - pad, lo + (index + 1) * size + pad
            assert np.all((box_lo <= points) & (points <= box_hi)), (scale, res)


def test_passes_cover_every_group_once() -> None:
    rng = np.random.default_rng(12)
    groups = []
    start = 0
    for size in rng.integers(1, 700, 60).tolist():
        cand = np.sort(rng.choice(40, rng.integers(1, 40), replace=False))
        groups.append((cand, np.arange(start, start + size)))
        start += size
    seen = []
    for cols, rows, members in L._passes(groups, 40):
        assert np.all(np.diff(cols) > 0)
        assert np.array_equal(rows, np.concatenate([r for _, r in members]))
        for cand, _ in members:
            assert np.isin(cand, cols).all()
        seen.append(rows)
    assert np.array_equal(np.sort(np.concatenate(seen)), np.arange(start))
