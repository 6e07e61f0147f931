"""Unit tests of leafcube.reference.lookup on tiny designed maps: hand-computed numbers and ground truth."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from designed_maps import DIAGONAL, DIAGONAL_DIST, build_rooms, exact_point_on_plane, write_map
from leafcube.build import build_in_memory
from leafcube.reference.lookup import PreparedArrays, find_leaves, lookup, sample_cubes
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.sample import sample_map
from leafcube.testing.testmap import Borrow, BuiltMap, Leaf, Sample, Split, build_map, decode_cube, uniform_cube

# Two samples at the corners of the room's box (bytes 0 and 255 decode exactly to mins and maxs).
A = uniform_cube(200, 100, 50, -8)  # (0.78125, 0.390625, 0.1953125) on every face
B = ((16, 32, 64, -4), (0, 0, 0, 0), (255, 0, 0, -8), (0, 255, 0, -8), (0, 0, 255, -8), (1, 1, 1, 3))
SINGLE = ((7, 0, 255, -3), (1, 2, 3, 4), (100, 100, 100, -10), (0, 0, 0, 0), (255, 255, 255, 0), (9, 8, 7, -1))
BOX = ((0.0, 0.0, 0.0), (128.0, 32.0, 16.0))


def _exact(cube: Any) -> list[list[Fraction]]:
    """A cube's linear values as exact fractions (channel * 2^exponent)."""
    return [[Fraction(c) * Fraction(2) ** e for c in (r, g, b)] for r, g, b, e in cube]


def _blend(weights: list[Fraction], cubes: list[Any]) -> np.ndarray:
    """sum(w_i * cube_i) / sum(w_i) in exact arithmetic, rounded once to float32."""
    total = sum(weights)
    exact = [_exact(c) for c in cubes]
    out = [
        [sum(w * e[f][ch] for w, e in zip(weights, exact, strict=True)) / total for ch in range(3)] for f in range(6)
    ]
    return np.array([[float(v) for v in row] for row in out], dtype=np.float64).astype(np.float32)


def _weight(p: tuple[float, float, float], q: tuple[float, float, float]) -> Fraction:
    d2 = sum((Fraction(a) - Fraction(b)) ** 2 for a, b in zip(p, q, strict=True))
    return 1 / (d2 + 1)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[BuiltMap, SidecarArrays]:
    """x >= 64: "east" (borrows "room"); x < 64: "room", bounds (0,0,0)-(64,32,16), samples A at
    the mins corner and B at the maxs corner. y >= 24 inside east: "single", one sample."""
    tree = Split(
        0,
        64.0,
        Split(
            1,
            24.0,
            Leaf(samples=[Sample((10, 20, 30), SINGLE)], name="single"),
            Leaf(samples=Borrow("room"), name="east"),
        ),
        Leaf(samples=[Sample((0, 0, 0), A), Sample((255, 255, 255), B)], name="room"),
    )
    built = build_map(tree, BOX, hdr="none")
    assert built.leaf("room").mins == (0, 0, 0) and built.leaf("room").maxs == (64, 32, 16)
    path = write_map(tmp_path_factory.mktemp("tiny"), built, "tiny.bsp")
    return built, build_in_memory(path).arrays


@pytest.mark.parametrize(
    ("point", "label"),
    [
        ((1.0, 2.0, 2.0), "near A"),
        ((0.0, 0.0, 0.0), "on A"),
        ((64.0 - 1e-9, 32.0, 16.0), "almost on B"),
        ((32.0, 16.0, 8.0), "midway"),
        ((10.5, 30.25, 0.125), "off-grid"),
        ((63.0, 1.0, 15.0), "corner"),
    ],
)
def test_weighted_average_by_hand(point: tuple[float, float, float], label: str, tiny: Any) -> None:
    built, arrays = tiny
    weights = [_weight(point, (0, 0, 0)), _weight(point, (64, 32, 16))]
    expected = _blend(weights, [A, B])
    got = lookup(arrays, np.array([point]))
    assert got.leaf.tolist() == [built.names["room"]]
    assert got.lit.tolist() == [True]
    np.testing.assert_array_equal(got.cube[0], expected, err_msg=label)


def test_weighted_average_numbers_written_out(tiny: Any) -> None:
    """(1, 2, 2): d2 to A = 9, to B = 63^2 + 30^2 + 14^2 = 5065; weights 1/10 and 1/5066."""
    _, arrays = tiny
    got = lookup(arrays, np.array([[1.0, 2.0, 2.0]])).cube[0]
    # +X face, red: (0.78125/10 + 1/5066) / (1/10 + 1/5066) = (5066 * 0.78125 + 10) / 5076
    assert got[0, 0] == np.float32((5066 * 0.78125 + 10 * 1.0) / 5076)
    assert got[0, 2] == np.float32((5066 * 0.1953125 + 10 * 4.0) / 5076)
    # -X face: B is black there, so A's value scaled by A's share of the weight.
    assert got[1, 1] == np.float32(5066 * 0.390625 / 5076)
    # -Z face, B = 1 * 2^3 = 8 on every channel.
    assert got[5, 0] == np.float32((5066 * 0.78125 + 10 * 8.0) / 5076)
    # Midway every weight is equal: the plain mean.
    mid = lookup(arrays, np.array([[32.0, 16.0, 8.0]])).cube[0]
    np.testing.assert_array_equal(mid, ((decode_cube(A) + decode_cube(B)) / 2).astype(np.float32))
    # Not the nearest sample, and not 1/d2: at A's own position B still contributes 1/5377.
    on_a = lookup(arrays, np.array([[0.0, 0.0, 0.0]])).cube[0]
    assert on_a[5, 0] == np.float32((5377 * 0.78125 + 8.0) / 5378)
    assert on_a[5, 0] != np.float32(0.78125)


def test_borrowing_leaf_uses_the_lenders_samples_and_bounds(tiny: Any) -> None:
    built, arrays = tiny
    p = (100.0, 16.0, 8.0)  # in "east"
    got = lookup(arrays, np.array([p]))
    assert got.leaf.tolist() == [built.names["east"]] and got.lit.tolist() == [True]
    # d2 to A (0,0,0) = 100^2 + 16^2 + 8^2 = 10320; to B (64,32,16) = 36^2 + 16^2 + 8^2 = 1616.
    np.testing.assert_array_equal(got.cube[0], _blend([Fraction(1, 10321), Fraction(1, 1617)], [A, B]))


def test_single_sample_is_its_cube_everywhere(tiny: Any) -> None:
    built, arrays = tiny
    points = np.array([[70.0, 30.0, 1.0], [127.0, 24.0, 15.0], [64.0, 31.9, 8.0]])
    got = lookup(arrays, points)
    assert got.leaf.tolist() == [built.names["single"]] * 3 and got.lit.all()
    for cube in got.cube:
        np.testing.assert_array_equal(cube, decode_cube(SINGLE).astype(np.float32))


def test_sample_position_uses_the_leaf_bounds(tmp_path: Path) -> None:
    """A sample at bytes (51, 102, 204) in a (0,0,0)-(64,32,16) leaf sits at (12.8, 12.8, 12.8)."""
    tree = Split(0, 64.0, Leaf(), Leaf(samples=[Sample((51, 102, 204), A), Sample((255, 0, 0), B)], name="room"))
    built = build_map(tree, BOX, hdr="none")
    path = write_map(tmp_path, built, "pos.bsp")
    arrays = build_in_memory(path).arrays
    p = (12.8, 12.8, 12.8)
    pos_a = (Fraction(51, 255) * 64, Fraction(102, 255) * 32, Fraction(204, 255) * 16)
    assert pos_a == (Fraction(64, 5),) * 3
    weights = [_weight(p, tuple(float(v) for v in pos_a)), _weight(p, (64.0, 0.0, 0.0))]  # type: ignore[arg-type]
    got = lookup(arrays, np.array([p])).cube[0]
    np.testing.assert_allclose(got, _blend(weights, [A, B]), rtol=2**-22)
    assert weights[0] > Fraction(99, 100)  # p is (to float precision) on sample A


# --------------------------------------------------------------------------------------------
# Positions that are not numbers


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_nan_and_inf_positions_terminate_and_are_unlit(tiny: Any, tmp_path: Path) -> None:
    built, arrays = tiny
    nan, inf = np.nan, np.inf
    points = np.array(
        [
            [nan, 0.0, 0.0],
            [10.0, nan, 5.0],
            [10.0, 5.0, nan],
            [nan, nan, nan],
            [inf, 5.0, 5.0],
            [-inf, 5.0, 5.0],
            [10.0, inf, 5.0],
            [inf, inf, inf],
            [-inf, -inf, -inf],
            [inf, -inf, nan],
            [10.0, 5.0, 5.0],  # a normal point among them
        ]
    )
    got = lookup(arrays, points)
    assert got.lit.tolist() == [False] * 10 + [True]
    assert not got.cube[:10].any() and got.cube[10].any()
    assert not np.isnan(got.cube).any()
    # The walk: a NaN test goes to the back child, as vbsp's d >= 0 is false.
    np.testing.assert_array_equal(got.leaf, [built.leaf_at(p) for p in points])
    assert got.leaf[0] == built.names["room"]  # NaN x: back of x >= 64
    assert got.leaf[4] == built.leaf_at((1000.0, 5.0, 5.0))  # +inf x goes front like any large x
    # On the bigger map too: every point ends in a leaf, unlit.
    rooms = build_rooms("indexed")
    path = write_map(tmp_path, rooms)
    rooms_arrays = build_in_memory(path).arrays
    bad = lookup(rooms_arrays, points[:10])
    assert not bad.lit.any() and not bad.cube.any()
    np.testing.assert_array_equal(bad.leaf, [rooms.leaf_at(p) for p in points[:10]])
    assert ((bad.leaf >= 0) & (bad.leaf < len(rooms.leaves))).all()


def test_walk_is_bounded_on_a_malformed_tree(tiny: Any) -> None:
    _, arrays = tiny
    nodes = arrays.nodes.copy()
    nodes[0, 2] = 0  # the root's back child is the root: a loop no reader would accept
    looped = SidecarArrays(**{**dict(arrays.items()), "nodes": nodes})
    leaves = find_leaves(looped, np.array([[1.0, 1.0, 1.0], [100.0, 30.0, 1.0]]))
    assert leaves.dtype == np.int32 and leaves[0] == 0  # gave up: leaf 0


def test_empty_and_single_point_inputs(tiny: Any) -> None:
    built, arrays = tiny
    got = lookup(arrays, np.zeros((0, 3)))
    assert got.leaf.shape == (0,) and got.lit.shape == (0,) and got.cube.shape == (0, 6, 3)
    assert got.cube.dtype == np.float32
    one = lookup(arrays, np.array([100.0, 30.0, 1.0]))
    assert one.leaf.tolist() == [built.names["single"]]
    lit, cube = sample_cubes(arrays, np.array([[1.0, 2.0, 2.0]]), np.array([built.names["room"]], dtype=np.int32))
    np.testing.assert_array_equal(cube, lookup(arrays, np.array([[1.0, 2.0, 2.0]])).cube)
    assert lit.tolist() == [True]


# --------------------------------------------------------------------------------------------
# Planes


def test_point_exactly_on_a_non_axial_plane(tmp_path: Path) -> None:
    built = build_rooms("indexed")
    arrays = build_in_memory(write_map(tmp_path, built)).arrays
    on = exact_point_on_plane(DIAGONAL, DIAGONAL_DIST, ((0, 64, 0), (256, 256, 256)))
    n = np.float32(DIAGONAL).astype(np.float64)
    # d is exactly zero in any evaluation order: the products and the sum are exact.
    assert Fraction(float(n[0])) * Fraction(on[0]) + Fraction(float(n[1])) * Fraction(on[1]) == Fraction(DIAGONAL_DIST)
    assert n[0] * on[0] + n[1] * on[1] + n[2] * on[2] - np.float32(DIAGONAL_DIST) == 0.0
    step = 2.0**-30  # far above the rounding error of d (about 1e-13 here)
    behind = np.array([on[0] - step, on[1], on[2]])
    ahead = np.array([on[0] + step, on[1], on[2]])
    got = lookup(arrays, np.stack([on, behind, ahead])).leaf.tolist()
    assert got == [built.names["ne_corner"], built.names["north"], built.names["ne_corner"]]


def _float_zero_points(normal: tuple[float, ...], dist: float, ys: np.ndarray, z: float) -> np.ndarray:
    """Points where ``nx*x + ny*y + nz*z - dist`` (left to right, float64) is exactly 0.0.

    Some planes (here nx == ny, dist/nx not dyadic) hold no point exactly; these points are on
    the plane as the format's arithmetic sees it.
    """
    nx, ny, nz = normal
    found = []
    for y in ys.tolist():
        x0 = (dist - ny * y - nz * z) / nx
        for x in (x0, *np.nextafter(x0, [-np.inf, np.inf]).tolist()):
            if nx * x + ny * y + nz * z - dist == 0.0:
                found.append((x, y, z))
                break
    return np.array(found)


def test_points_on_the_sample_maps_diagonal(tmp_path: Path) -> None:
    """The sample map's wall x + y = 1792 (normal sqrt(0.5) in float32): points on it go front."""
    m = sample_map()
    arrays = build_in_memory(write_map(tmp_path, m, "sample.bsp")).arrays
    diagonal = next(p for p in m.planes if np.count_nonzero(p["normal"]) == 2 and p["normal"][0] > 0)
    normal = tuple(float(v) for v in diagonal["normal"])
    on = _float_zero_points(normal, float(diagonal["dist"]), np.linspace(260.5, 500.5, 200), 100.0)
    assert len(on) >= 20
    front, back = m.names["room_b_corner"], m.names["room_b"]
    assert lookup(arrays, on).leaf.tolist() == [front] * len(on)
    assert [m.leaf_at(p) for p in on] == [front] * len(on)  # the ground truth agrees
    off = on - [2.0**-30, 0.0, 0.0]
    assert lookup(arrays, off).leaf.tolist() == [back] * len(on)


# --------------------------------------------------------------------------------------------
# Many random points against the builder's ground truth


def _truth_leaves(m: BuiltMap, points: np.ndarray) -> np.ndarray:
    """BuiltMap.leaf_at, vectorised (checked against it below)."""
    node = np.full(len(points), int(m.models[0]["headnode"]), dtype=np.int64)
    active = np.ones(len(points), dtype=bool)
    while active.any():
        idx = np.flatnonzero(active)
        rec = m.nodes[node[idx]]
        plane = m.planes[rec["planenum"]]
        normal = plane["normal"].astype(np.float64)
        d = (normal * points[idx]).sum(axis=1) - plane["dist"].astype(np.float64)
        nxt = np.where(d >= 0, rec["children"][:, 0], rec["children"][:, 1])
        node[idx] = nxt
        active[idx] = nxt >= 0
    return (-1 - node).astype(np.int32)


def _truth_cubes(m: BuiltMap, points: np.ndarray, leaves: np.ndarray, flavour: str) -> tuple[np.ndarray, np.ndarray]:
    """BuiltMap.ambient_at, vectorised per leaf (checked against it below)."""
    lit = np.zeros(len(points), dtype=bool)
    cubes = np.zeros((len(points), 6, 3), dtype=np.float32)
    for leaf in np.unique(leaves):
        amb = getattr(m.leaves[leaf], flavour)
        if amb is None or amb.source is None or not amb.samples:
            continue
        rows = np.flatnonzero(leaves == leaf)
        pos = m.sample_positions(int(leaf), flavour)  # type: ignore[arg-type]
        values = np.stack([decode_cube(s.cube) for s in amb.samples])
        w = 1.0 / (((points[rows, None, :] - pos[None, :, :]) ** 2).sum(axis=2) + 1.0)
        cubes[rows] = (np.einsum("nk,kfc->nfc", w, values) / w.sum(axis=1)[:, None, None]).astype(np.float32)
        lit[rows] = True
    return lit, cubes


@pytest.mark.parametrize("which", ["sample-hdr", "sample-ldr", "rooms-ldr", "rooms-hdr", "rooms-per_leaf"])
def test_random_points_against_ground_truth(which: str, tmp_path: Path) -> None:
    name, variant = which.split("-")
    if name == "sample":
        m, flavour = sample_map(), variant
        lo, hi = np.array([-64.0, -64.0, -64.0]), np.array([1600.0, 1152.0, 320.0])
    else:
        layout = "per_leaf" if variant == "per_leaf" else "indexed"
        m, flavour = build_rooms(layout), "ldr" if variant == "per_leaf" else variant
        lo, hi = np.array([-256.0, -256.0, 0.0]), np.array([256.0, 256.0, 256.0])
    arrays = build_in_memory(write_map(tmp_path, m), flavour=flavour).arrays  # type: ignore[arg-type]
    rng = np.random.default_rng(12345)
    margin = 0.1 * (hi - lo)
    n = 100_000 if which == "sample-hdr" else 20_000
    points = rng.uniform(lo - margin, hi + margin, size=(n, 3))
    points[: n // 10] = np.round(points[: n // 10])  # integers hit planes and bounds exactly
    leaves = _truth_leaves(m, points)
    lit, cubes = _truth_cubes(m, points, leaves, flavour)
    # The vectorised truth is the builder's own, point for point, on a subset.
    for i in range(0, n, n // 500):
        assert leaves[i] == m.leaf_at(points[i])
        ref = m.ambient_at(points[i], flavour)  # type: ignore[arg-type]
        assert lit[i] == (ref is not None)
        if ref is not None:
            np.testing.assert_array_equal(cubes[i], np.asarray(ref).astype(np.float32))
    got = lookup(arrays, points)
    # Chunking and the prepared (widened) arrays do not change a bit.
    again = lookup(PreparedArrays.from_arrays(arrays), points[:5000], chunk=97)
    for a, b in ((again.leaf, got.leaf[:5000]), (again.lit, got.lit[:5000]), (again.cube, got.cube[:5000])):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(got.leaf, leaves)
    np.testing.assert_array_equal(got.lit, lit)
    # solid: the truth leaf's contents has CONTENTS_SOLID (the rooms' corner, shaft and wall; leaf 0).
    contents = np.array([leaf.contents for leaf in m.leaves])
    np.testing.assert_array_equal(got.solid, (contents[leaves] & 1) == 1)
    np.testing.assert_array_equal(again.solid, got.solid[:5000])
    assert got.solid.any() and not got.solid.all()
    mismatch = np.flatnonzero(np.any(got.cube != cubes, axis=(1, 2)))
    assert mismatch.size == 0, f"{mismatch.size} cubes differ, first at {points[mismatch[0]]}"
    assert lit.mean() > 0.5 and len(np.unique(leaves)) >= len(m.leaves) - 3
