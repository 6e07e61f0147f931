"""compare()'s faster bookkeeping keeps its meaning: a cube differs where any value is ``!=`` (NaN differs,
-0 equals 0), stages are counted as before, and a decoded trace's arrays are the file's values."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from leafcube.build import build
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.sample import sample_map_bytes
from leafcube.testing.trace import encode_trace, identity_of
from leafcube.verify.replay import _rows_differing, compare
from leafcube.verify.trace import parse_trace


def test_rows_differing_is_a_row_wise_not_equal() -> None:
    rng = np.random.default_rng(1)
    a = rng.random((500, 18)).astype(np.float32)
    b = a.copy()
    b[3, 17] = np.nextafter(b[3, 17], 2)
    b[7, 0] = np.nan
    a[9, 5], b[9, 5] = 0.0, -0.0  # equal
    a[11, 2] = b[11, 2] = np.nan  # NaN != NaN
    want = np.any(a != b, axis=1)
    assert np.array_equal(_rows_differing(a, b), want)
    assert want[[3, 7, 11]].all() and not want[9]
    assert _rows_differing(a[:0], b[:0]).shape == (0,)


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[SidecarArrays, bytes]:
    root = tmp_path_factory.mktemp("compare")
    bsp = root / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    result = build(bsp, root / "sidecar")
    return result.arrays, (root / "sidecar" / "manifest.json").read_bytes()


def test_stages_are_counted_and_ordered(sample: tuple[SidecarArrays, bytes]) -> None:
    arrays, manifest = sample
    rng = np.random.default_rng(2)
    b = arrays.leafBounds.astype(np.float64)
    points = rng.uniform(b[:, :3].min(0), b[:, 3:].max(0), size=(3000, 3))
    right = lookup(arrays, points)
    leaf, lit, cube = right.leaf.copy(), right.lit.copy(), right.cube.copy()
    lit_rows = np.flatnonzero(right.lit)
    leaf[[0, 1]] = (leaf[[0, 1]] + 1) % len(arrays.leafAmbient)  # leaf stage (wins over the cube below)
    cube[0] += 1
    lit[lit_rows[5]] = False  # lit stage
    cube[lit_rows[6], 2, 1] += 1e-3  # cube (or borrowed leaf) stage
    zero = np.flatnonzero(~right.lit & (np.arange(len(points)) > 1))
    assert zero.size, "the sample map's world box has unlit points"
    cube[zero[0]] = -0.0  # -0 where 0 is expected: equal, no mismatch
    sha = hashlib.sha256(manifest).hexdigest()
    trace = parse_trace(encode_trace(sha, points, leaf, lit, cube, identity=identity_of(manifest)), "t")
    assert not trace.cube.flags.writeable  # a view of the decoded bytes, not a copy
    assert np.array_equal(trace.cube, cube) and np.array_equal(trace.positions, points)
    counts, shown = compare(arrays, trace, limit=10)
    assert counts["leaf"] == 2 and counts["lit"] == 1
    assert counts["cube"] + counts["borrowed leaf"] == 1
    assert sum(counts.values()) == 4
    assert [m.index for m in shown] == sorted(m.index for m in shown)
    assert {m.stage for m in shown} <= {"leaf", "lit", "cube", "borrowed leaf"}
    assert shown[0].stage == "leaf" and shown[0].index == 0
