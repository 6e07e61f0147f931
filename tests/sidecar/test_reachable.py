"""Format 1.3's reachable samples: only the samples a walk from the world's root can use are kept,
and every lookup gives the bits format 1.2's full sample set gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from leafcube.bsp.world import read_world
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import ambient_arrays, flatten, reachable_samples


def _full(world_arrays: SidecarArrays, world) -> SidecarArrays:  # type: ignore[no-untyped-def]
    """The same sidecar with format 1.2's samples: every sample, the BSP's ranges of every leaf."""
    amb, pos, col, exp, _ = ambient_arrays(world, world_arrays.nodes[:, 1:].astype(np.int64), reachable_only=False)
    return world_arrays.replace(leafAmbient=amb, samplePositions=pos, sampleColors=col, sampleExponents=exp)


def _points(arrays: SidecarArrays, rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform points in the leafs' overall box, plus points inside every leaf's box."""
    b = arrays.leafBounds.astype(np.float64)
    lo, hi = b[:, :3].min(0) - 64, b[:, 3:].max(0) + 64
    uniform = rng.uniform(lo, hi, size=(n, 3))
    inside = b[:, :3] + rng.uniform(0, 1, size=(len(b), 3)) * (b[:, 3:] - b[:, :3])
    return np.concatenate([uniform, inside])


@pytest.mark.parametrize("bsp", real_map_params())
def test_every_lookup_is_unchanged_on_every_shared_map(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    world = read_world(bsp)
    arrays, _ = flatten(world)
    full = _full(arrays, world)
    assert len(arrays.sampleColors) <= len(full.sampleColors)
    points = _points(arrays, np.random.default_rng(16), 100_000)
    got, want = lookup(arrays, points), lookup(full, points)
    np.testing.assert_array_equal(got.leaf, want.leaf)
    np.testing.assert_array_equal(got.lit, want.lit)
    assert got.cube.tobytes() == want.cube.tobytes()  # bit for bit
    # Every leaf a node points to keeps its cube; the others are stored unlit.
    children = arrays.nodes[:, 1:]
    reached = np.unique(-1 - children[children < 0])
    for leaf in reached[:: max(1, len(reached) // 200)]:
        src, first, count = arrays.leafAmbient[leaf]
        fsrc, ffirst, fcount = full.leafAmbient[leaf]
        if fsrc < 0 or fcount == 0:
            assert (src, count) == (-1, 0)
            continue
        assert (src, count) == (fsrc, fcount)
        for name in ("sampleColors", "sampleExponents", "samplePositions"):
            kept, every = arrays[name][first : first + count], full[name][ffirst : ffirst + fcount]
            assert kept.tobytes() == every.tobytes(), (leaf, name)
    unreached = np.setdiff1d(np.arange(len(arrays.leafAmbient)), reached)
    assert (arrays.leafAmbient[unreached] == (-1, 0, 0)).all()


CASES = {
    # leafAmbient rows (source, first, count), children, samples -> expected rows, kept samples
    "unreached leaf dropped": ([(0, 0, 2), (1, 2, 3)], [-1], 5, [(0, 0, 2), (-1, 0, 0)], [0, 1]),
    "later range renumbered": ([(0, 0, 2), (1, 2, 3)], [-2], 5, [(-1, 0, 0), (1, 0, 3)], [2, 3, 4]),
    "borrowed from an unreached leaf": ([(1, 2, 3), (1, 2, 3)], [-1], 5, [(1, 0, 3), (-1, 0, 0)], [2, 3, 4]),
    "overlapping ranges": (
        [(0, 0, 3), (1, 1, 3), (2, 4, 1)],
        [-1, -2],
        5,
        [(0, 0, 3), (1, 1, 3), (-1, 0, 0)],
        [0, 1, 2, 3],
    ),
    "unlit reached leaf normalised": ([(-1, 0, 0), (1, 0, 0)], [-1, -2], 1, [(-1, 0, 0), (-1, 0, 0)], []),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_reachable_samples(case: str) -> None:
    rows, children, samples, want_rows, want_kept = CASES[case]
    got_rows, kept = reachable_samples(np.array(rows, np.int32), np.array(children, np.int64), samples)
    assert got_rows.dtype == np.int32 and got_rows.tolist() == [list(r) for r in want_rows]
    assert kept.tolist() == want_kept
