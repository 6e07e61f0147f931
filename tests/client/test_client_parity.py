"""The JavaScript client answers every lookup exactly as Python does, on every shared map.

``node client/bin/trace.mjs`` records lookups from a sidecar; ``leafcube replay`` recomputes them
from the BSP; and the trace is also compared directly with leafcube.reference.lookup. Points: random in the
world bounds, exactly on axial split planes and node-box corners, inside borrowing leaves, and every
entity origin.

With ``--lighting`` the client also records world lighting (sidecar 1.1): the same local lights in
the same order and the same folded cube as leafcube.reference.lighting (to float32 precision: a spot's
``t ** exponent`` may round differently in V8 and numpy), under the same style values.
"""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, real_map_params, require_node, require_real_maps
from leafcube.build import build
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.sample import sample_map_bytes
from leafcube.verify.replay import replay
from leafcube.verify.trace import read_trace
from plain_reference import PlainBsp
from points import entity_points, random_points, split_plane_points

TRACE_JS = ROOT / "client" / "bin" / "trace.mjs"


def _borrowing_points(arrays: SidecarArrays, per_leaf: int = 8, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    leaves = np.flatnonzero(
        (arrays.leafAmbient[:, 0] >= 0) & (arrays.leafAmbient[:, 0] != np.arange(len(arrays.leafAmbient)))
    )
    if leaves.size == 0:
        return np.zeros((0, 3))
    bounds = arrays.leafBounds[leaves].astype(np.float64)
    lo, hi = np.repeat(bounds[:, :3], per_leaf, 0), np.repeat(bounds[:, 3:], per_leaf, 0)
    return lo + rng.random(lo.shape) * (hi - lo)


def _trace_and_compare(
    node: str,
    bsp: Path,
    sidecar: Path,
    arrays: SidecarArrays,
    points: np.ndarray,
    tmp: Path,
    lighting: list[str] | None = None,
) -> None:
    """Record with trace.mjs (``lighting``: its --lighting options) and compare with Python."""
    points_file, trace_file = tmp / "points.f64", tmp / "trace.msgpack"
    points.astype("<f8").tofile(points_file)
    options = [] if lighting is None else ["--lighting", *lighting]
    run = subprocess.run(
        [node, str(TRACE_JS), str(sidecar), str(points_file), "-o", str(trace_file), *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    trace = read_trace(trace_file)
    assert trace.count == len(points)
    assert trace.manifest_sha256 == hashlib.sha256((sidecar / "manifest.json").read_bytes()).hexdigest()
    expected = lookup(arrays, points)
    np.testing.assert_array_equal(trace.positions, points)
    np.testing.assert_array_equal(trace.leaf, expected.leaf, err_msg=f"{bsp.name}: leaf")
    np.testing.assert_array_equal(trace.lit, expected.lit, err_msg=f"{bsp.name}: lit")
    np.testing.assert_array_equal(trace.cube, expected.cube, err_msg=f"{bsp.name}: cube")
    if lighting is not None:
        assert trace.lighting is not None and len(trace.lighting.style_values) == 1
        values = trace.lighting.style_values[0]
        lit = compute_lighting(arrays, points, values)
        np.testing.assert_array_equal(trace.lighting.lights, lit.lights, err_msg=f"{bsp.name}: local lights")
        np.testing.assert_allclose(
            trace.lighting.lit_cube, lit.cube, rtol=2.5e-7, atol=0, err_msg=f"{bsp.name}: folded cube"
        )
    report = replay(bsp, trace)
    assert report.ok, report.to_dict()


@pytest.mark.parametrize("compress", ["none", "zstd"])
def test_client_matches_python_on_the_sample_map(tmp_path: Path, compress: str) -> None:
    node = require_node()
    bsp = tmp_path / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    result = build(bsp, tmp_path / "sidecar", compression=compress)
    arrays = result.arrays
    lo = arrays.leafBounds[:, :3].min(0).astype(float) - 16
    hi = arrays.leafBounds[:, 3:].max(0).astype(float) + 16
    points = np.concatenate(
        [
            np.random.default_rng(0).uniform(lo, hi, (20000, 3)),
            _borrowing_points(arrays),
            np.array([[np.nan, 0, 0], [np.inf, 1, 2], [0, -np.inf, 0]]),
        ]
    )
    _trace_and_compare(node, bsp, tmp_path / "sidecar", arrays, points, tmp_path)


@pytest.mark.parametrize(
    ("options", "seconds", "overrides"),
    [([], 0.0, {}), (["--time", "0.35"], 0.35, {}), (["--off", "desk_lamp", "--time", "1.25"], 1.25, {32: 0.0}),
     (["--style", "10=0.5"], 0.0, {10: 0.5})],
)  # fmt: skip
def test_client_lighting_matches_python_on_the_sample_map(
    tmp_path: Path, options: list[str], seconds: float, overrides: dict[int, float]
) -> None:
    node = require_node()
    bsp = tmp_path / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    result = build(bsp, tmp_path / "sidecar", compression="zstd")
    arrays = result.arrays
    lo = arrays.leafBounds[:, :3].min(0).astype(float) - 16
    hi = arrays.leafBounds[:, 3:].max(0).astype(float) + 16
    points = np.concatenate(
        [np.random.default_rng(5).uniform(lo, hi, (20000, 3)), np.array([[np.nan, 0, 0], [0, np.inf, 0]])]
    )
    _trace_and_compare(node, bsp, tmp_path / "sidecar", arrays, points, tmp_path, lighting=options)
    # The client's style values are the manifest's defaults played to the same time.
    expected = style_values(result.files.manifest.light_styles, seconds)
    for style, value in overrides.items():
        expected[style] = value
    recorded = read_trace(tmp_path / "trace.msgpack").lighting
    assert recorded is not None
    np.testing.assert_array_equal(recorded.style_values[0], expected)


@pytest.mark.parametrize("bsp", real_map_params())
def test_client_matches_python_on_every_shared_map(bsp: Path | None, tmp_path: Path) -> None:
    require_real_maps()
    assert bsp is not None
    node = require_node()
    ref = PlainBsp(bsp)
    result = build(bsp, tmp_path / "sidecar", compression="zstd")
    points = np.concatenate(
        [
            random_points(ref, 20000, seed=1),
            split_plane_points(ref),
            entity_points(ref),
            _borrowing_points(result.arrays),
        ]
    )
    _trace_and_compare(node, bsp, tmp_path / "sidecar", result.arrays, points, tmp_path)
    _trace_and_compare(node, bsp, tmp_path / "sidecar", result.arrays, points, tmp_path, lighting=["--time", "0.65"])
