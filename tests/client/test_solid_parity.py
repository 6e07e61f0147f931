"""The JavaScript client says "in solid" exactly where Python does (format 1.2's leafContents).

For each sidecar, ``AmbientSidecar.findLeaf`` then ``isSolidLeaf`` and ``leafContents`` run in Node over the
same points as :func:`leafcube.reference.lookup.lookup`: random points over the world bounds and beyond them,
points far outside, every entity origin, NaN and infinite positions. The CONTENTS_SOLID mask is the same value
in both languages, and a 1.1 sidecar is never solid in either.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, real_map_params, require_node, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.bsp.world import read_entity_origins
from leafcube.build import build
from leafcube.reference import lookup as reference
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import FORMAT
from leafcube.testing.sample import sample_map_bytes

CLIENT = ROOT / "client"

# Reads a sidecar folder and a points file (little-endian float64 [N, 3]); writes leaf int32 [N], contents
# int32 [N] and solid uint8 [N], back to back, to the output file.
SCRIPT = """
import { readFileSync, writeFileSync } from 'node:fs';
import { parseSidecarAsync } from './src/core.js';
const [dir, pointsFile, outFile] = process.argv.slice(1);
const manifest = readFileSync(dir + '/manifest.json');
const stored = readFileSync(dir + '/' + JSON.parse(manifest).buffer.uri);
const sidecar = await parseSidecarAsync(manifest, stored, { verifySha256: true });
const raw = readFileSync(pointsFile);
const p = new Float64Array(raw.buffer, raw.byteOffset, raw.byteLength / 8);
const n = p.length / 3;
const leaf = new Int32Array(n);
const contents = new Int32Array(n);
const solid = new Uint8Array(n);
for (let i = 0; i < n; i++) {
  leaf[i] = sidecar.findLeaf(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
  contents[i] = sidecar.leafContents(leaf[i]);
  solid[i] = sidecar.isSolidLeaf(leaf[i]) ? 1 : 0;
}
const parts = [leaf, contents, solid].map((a) => Buffer.from(a.buffer));
writeFileSync(outFile, Buffer.concat(parts));
console.log(JSON.stringify({ version: sidecar.formatVersion, leafs: sidecar.counts.leafs }));
"""


def _js_solid(sidecar: Path, points: np.ndarray, tmp: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(leaf, contents, solid, formatVersion) from the JS client for ``points``."""
    points_file, out_file = tmp / "points.f64", tmp / "solid.bin"
    np.ascontiguousarray(points, dtype="<f8").tofile(points_file)
    run = subprocess.run(
        [require_node(), "--input-type=module", "-e", SCRIPT, str(sidecar), str(points_file), str(out_file)],
        cwd=CLIENT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    n = len(points)
    data = out_file.read_bytes()
    assert len(data) == 9 * n
    leaf = np.frombuffer(data, "<i4", n)
    contents = np.frombuffer(data, "<i4", n, 4 * n)
    solid = np.frombuffer(data, np.uint8, n, 8 * n).astype(bool)
    return leaf, contents, solid, json.loads(run.stdout)["version"]


def _points(arrays: SidecarArrays, origins: np.ndarray, n: int = 20000, seed: int = 7) -> np.ndarray:
    bounds = arrays.leafBounds.astype(np.float64)
    lo, hi = bounds[:, :3].min(0), bounds[:, 3:].max(0)
    margin = 0.25 * (hi - lo) + 64
    rng = np.random.default_rng(seed)
    far = np.array([[1e6, 1e6, 1e6], [-1e6, -1e6, -1e6], [0, 0, 1e5], [0, 0, -1e5], [*(hi + 4096)], [*(lo - 4096)]])
    bad = np.array([[np.nan, 0, 0], [0, np.inf, 0], [-np.inf, -np.inf, -np.inf]])
    return np.concatenate([rng.uniform(lo - margin, hi + margin, (n, 3)), far, origins.reshape(-1, 3), bad])


def _compare(bsp: Path, tmp: Path) -> tuple[np.ndarray, np.ndarray, SidecarArrays]:
    """Build ``bsp``'s sidecar, compare JS and Python on its points; (points, Python's solid, arrays)."""
    result = build(bsp, tmp / "sidecar")
    arrays = result.arrays
    origins = read_entity_origins(bsp)
    points = _points(arrays, origins)
    with np.errstate(invalid="ignore", over="ignore"):
        expected = lookup(arrays, points)
    leaf, contents, solid, version = _js_solid(tmp / "sidecar", points, tmp)
    assert version == FORMAT.version
    np.testing.assert_array_equal(leaf, expected.leaf, err_msg=f"{bsp.name}: leaf")
    np.testing.assert_array_equal(contents, arrays.leafContents[expected.leaf], err_msg=f"{bsp.name}: contents")
    np.testing.assert_array_equal(solid, expected.solid, err_msg=f"{bsp.name}: solid")
    return points, expected.solid, arrays


def test_the_mask_is_the_same_in_both_languages() -> None:
    script = (
        "import('./src/lookup.js').then((m) => "
        "console.log(JSON.stringify([m.CONTENTS_SOLID, m.AmbientSidecar.CONTENTS_SOLID])))"
    )
    node = require_node()
    out = subprocess.run([node, "-e", script], cwd=CLIENT, capture_output=True, text=True, timeout=60, check=True)
    assert json.loads(out.stdout) == [reference.CONTENTS_SOLID] * 2 and reference.CONTENTS_SOLID == 0x1


def test_client_matches_python_on_the_sample_map(tmp_path: Path) -> None:
    bsp = tmp_path / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    _, solid, _ = _compare(bsp, tmp_path)
    assert solid.any() and not solid.all()


@pytest.mark.parametrize("layout", ["inline", "per_leaf", "indexed"])
def test_client_matches_python_on_a_designed_map(tmp_path: Path, layout: str) -> None:
    built = build_rooms(layout, big_endian=layout == "per_leaf")
    _, solid, arrays = _compare(write_map(tmp_path, built), tmp_path)
    assert arrays.leafContents.tolist() == [leaf.contents for leaf in built.leaves]
    assert solid.any() and not solid.all()


@pytest.mark.parametrize("bsp", real_map_params())
def test_client_matches_python_on_every_shared_map(bsp: Path | None, tmp_path: Path) -> None:
    require_real_maps()
    assert bsp is not None
    _compare(bsp, tmp_path)
