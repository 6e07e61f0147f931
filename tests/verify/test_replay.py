"""The verifier can fail: traces from deliberately wrong clients are each caught, stage named.

The traces are 1.2 (the sidecar named by content) unless a test says legacy.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from leafcube.build import build
from leafcube.cli import main
from leafcube.reference.lookup import find_leaves, lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.sample import sample_map_bytes
from leafcube.testing.trace import encode_trace, identity_of
from leafcube.verify.replay import replay
from leafcube.verify.trace import parse_trace, read_trace


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, SidecarArrays, bytes]:
    root = tmp_path_factory.mktemp("replay")
    bsp = root / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    result = build(bsp, root / "sidecar")
    return bsp, root, result.arrays, (root / "sidecar" / "manifest.json").read_bytes()


def _points(arrays: SidecarArrays, n: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(7)
    bounds = arrays.leafBounds.astype(np.float64)
    lo, hi = bounds[:, :3].min(axis=0), bounds[:, 3:].max(axis=0)
    random = rng.uniform(lo, hi, (n, 3))
    # Points exactly on every axial split plane, inside the plane's half of the world box.
    on_plane = []
    for plane_index, _, _ in arrays.nodes:
        normal, dist = arrays.planes[plane_index, :3], float(arrays.planes[plane_index, 3])
        axis = int(np.argmax(np.abs(normal)))
        if normal[axis] == 1.0:
            pts = rng.uniform(lo, hi, (20, 3))
            pts[:, axis] = dist
            on_plane.append(pts)
    return np.concatenate([random, *on_plane])


def _trace(
    manifest: bytes, points: np.ndarray, leaf: np.ndarray, lit: np.ndarray, cube: np.ndarray, legacy: bool = False
) -> bytes:
    """A trace against the sidecar with this manifest.json (1.2; ``legacy``: 1.0, named by the manifest sha256)."""
    sha = hashlib.sha256(manifest).hexdigest()
    return encode_trace(sha, points, leaf, lit, cube, "1.1", identity=None if legacy else identity_of(manifest))


def _nearest_sample_cubes(arrays: SidecarArrays, points: np.ndarray, leaves: np.ndarray) -> np.ndarray:
    """A wrong client: the nearest sample's cube instead of the weighted average."""
    out = np.zeros((len(points), 6, 3), dtype=np.float32)
    for i, (p, leaf) in enumerate(zip(points, leaves, strict=True)):
        src, first, count = (int(v) for v in arrays.leafAmbient[leaf])
        if src < 0:
            continue
        mins, maxs = arrays.leafBounds[src, :3].astype(float), arrays.leafBounds[src, 3:].astype(float)
        best, best_d = first, np.inf
        for s in range(first, first + count):
            pos = mins + (arrays.samplePositions[s] / 255) * (maxs - mins)
            d = float(np.sum((p - pos) ** 2))
            if d < best_d:
                best, best_d = s, d
        out[i] = arrays.sampleColors[best] * np.exp2(arrays.sampleExponents[best].astype(float))[:, None]
    return out


def _ties_to_back(arrays: SidecarArrays, points: np.ndarray) -> np.ndarray:
    """A wrong client: ``d > 0`` goes front, so a point on a plane goes to children[1]."""
    leaves = np.empty(len(points), dtype=np.int32)
    for i, (x, y, z) in enumerate(points):
        node = 0
        while node >= 0:
            p, front, back = (int(v) for v in arrays.nodes[node])
            nx, ny, nz, dist = (float(v) for v in arrays.planes[p])
            node = front if nx * x + ny * y + nz * z - dist > 0 else back
        leaves[i] = -1 - node
    return leaves


def test_a_correct_trace_replays_clean(sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    bsp, _, arrays, manifest = sample
    points = _points(arrays)
    r = lookup(arrays, points)
    path = tmp_path / "trace.msgpack"
    path.write_bytes(_trace(manifest, points, r.leaf, r.lit, r.cube))
    report = replay(bsp, read_trace(path))
    assert report.ok and report.lookups == len(points)
    assert report.sidecar["matches"] and report.sidecar["builtFlavour"] == "hdr"
    assert main(["replay", str(bsp), str(path)]) == 0
    assert "OK" in capsys.readouterr().out


@pytest.mark.parametrize("wrong", ["nearest sample", "swapped faces", "ties to children[1]", "lit flag"])
def test_wrong_clients_are_caught_and_the_stage_named(sample, tmp_path: Path, wrong: str) -> None:  # type: ignore[no-untyped-def]
    bsp, _, arrays, manifest = sample
    points = _points(arrays)
    r = lookup(arrays, points)
    leaf, lit, cube = r.leaf.copy(), r.lit.copy(), r.cube.copy()
    if wrong == "nearest sample":
        cube = _nearest_sample_cubes(arrays, points, leaf)
        stages = {"cube", "borrowed leaf"}
    elif wrong == "swapped faces":
        cube = cube[:, [0, 1, 3, 2, 4, 5], :]  # +Y and -Y exchanged
        stages = {"cube", "borrowed leaf"}
    elif wrong == "ties to children[1]":
        leaf = _ties_to_back(arrays, points)
        assert np.any(leaf != r.leaf), "the point set must contain points on split planes"
        stages = {"leaf"}
    else:
        lit[: len(lit) // 2] = ~lit[: len(lit) // 2]
        stages = {"lit"}
    report = replay(bsp, parse_trace(_trace(manifest, points, leaf, lit, cube), "wrong"))
    assert not report.ok
    assert report.sidecar["matches"]
    caught = {stage for stage, n in report.counts.items() if n}
    assert caught and caught <= stages, report.counts
    assert report.mismatches and report.mismatches[0].stage in stages
    json_out = tmp_path / "trace.msgpack"
    json_out.write_bytes(_trace(manifest, points, leaf, lit, cube))
    assert main(["replay", str(bsp), str(json_out), "--json"]) == 1


def test_borrowed_leaf_mismatches_are_named(sample) -> None:  # type: ignore[no-untyped-def]
    bsp, _, arrays, manifest = sample
    points = _points(arrays)
    r = lookup(arrays, points)
    borrowing = arrays.leafAmbient[r.leaf, 0] != r.leaf
    assert borrowing.any() and (r.lit & borrowing).any()
    cube = r.cube.copy()
    cube[borrowing & r.lit] *= 2
    report = replay(bsp, parse_trace(_trace(manifest, points, r.leaf, r.lit, cube), "t"))
    assert report.counts["borrowed leaf"] == int(
        (borrowing & r.lit & (r.cube.reshape(len(points), -1) != 0).any(1)).sum()
    )
    assert report.counts["cube"] == 0


@pytest.mark.parametrize("legacy", [False, True], ids=["1.2", "legacy"])
def test_a_trace_from_another_revision_is_reported_stale(sample, tmp_path: Path, legacy: bool) -> None:  # type: ignore[no-untyped-def]
    bsp, _, arrays, _ = sample
    other_bsp = tmp_path / "then" / bsp.name
    other_bsp.parent.mkdir()
    other_bsp.write_bytes(sample_map_bytes()[:-4] + b"\x01\x02\x03\x04")  # same tree, other bytes: other sha256
    other = build(other_bsp, tmp_path / "other")
    points = _points(arrays, 500)
    r = lookup(other.arrays, points)
    manifest = (tmp_path / "other" / "manifest.json").read_bytes()
    report = replay(bsp, parse_trace(_trace(manifest, points, r.leaf, r.lit, r.cube, legacy), "t"))
    assert not report.sidecar["matches"] and "stale" in report.sidecar["reason"]
    assert report.sidecar["status"] == ("stale or foreign" if legacy else "stale")
    assert not report.ok


def test_a_trace_from_another_map_is_caught(tmp_path: Path, sample) -> None:  # type: ignore[no-untyped-def]
    from conftest import real_map_paths, require_real_maps

    require_real_maps()
    bsp, _, arrays, _ = sample
    real = real_map_paths()[0]
    other = build(real, tmp_path / "real")
    manifest = (tmp_path / "real" / "manifest.json").read_bytes()
    points = _points(arrays, 2000)
    leaves = find_leaves(other.arrays, points)
    r = lookup(other.arrays, points)
    report = replay(bsp, parse_trace(_trace(manifest, points, leaves, r.lit, r.cube), "t"))
    assert not report.ok and not report.sidecar["matches"]
    assert report.sidecar["status"] == "foreign" and real.name in report.sidecar["reason"]
    assert report.counts["leaf"] > 0


def test_a_million_lookup_trace_round_trips(sample) -> None:  # type: ignore[no-untyped-def]
    _, _, arrays, manifest = sample
    points = np.random.default_rng(0).uniform(-64, 1600, (1_000_000, 3))
    r = lookup(arrays, points)
    trace = parse_trace(_trace(manifest, points, r.leaf, r.lit, r.cube), "t")
    assert trace.count == 1_000_000
    np.testing.assert_array_equal(trace.cube, r.cube)
