"""The JS client's exact culling (WorldLights with leafBounds: per-(leaf, lit) lists without the lights that
cannot reach the leaf's box) gives what the full gated lists give (WorldLights without leafBounds), every
field of every LightingResult byte for byte, on every shared map at many points (uniform, inside every
leaf's box, at every box corner and on a face of every box).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, real_map_params, require_node, require_real_maps
from leafcube.build import build
from reference.test_culling import _points

COMPARE = """
import { readFileSync } from 'node:fs';
import { loadSidecar } from './src/node.js';
import { LightingResult, WorldLights } from './src/lighting.js';
const [dir, pointsPath] = process.argv.slice(1);
const sc = await loadSidecar(dir);
const b = readFileSync(pointsPath);
const pts = new Float64Array(b.buffer, b.byteOffset, b.byteLength / 8);
const { leafVis, lightParams, lightInfo, clusterLights, visibleLights, leafAmbient } = sc.arrays;
const full = new WorldLights({ leafVis, lightParams, lightInfo, clusterLights, visibleLights }, sc.counts);
const a = new LightingResult(), f = new LightingResult();
const fields = ['index', 'type', 'position', 'direction', 'color', 'attenuation', 'cone', 'score', 'styleMask', 'cube'];
let differ = 0, candidates = 0, evaluated = 0;
for (let i = 0; i < pts.length / 3; i++) {
  const x = pts[3 * i], y = pts[3 * i + 1], z = pts[3 * i + 2];
  sc.computeLighting(x, y, z, a);
  f.ambientCube.set(a.ambientCube);
  full.evaluate(a.leaf, leafAmbient[3 * a.leaf + 2] > 0, x, y, z, sc.lightStyles.values, f);
  let same = a.count === f.count && a.folded === f.folded && a.candidates === f.candidates;
  for (const k of fields) {
    const p = new Uint8Array(a[k].buffer), q = new Uint8Array(f[k].buffer);
    for (let j = 0; j < p.length; j++) if (p[j] !== q[j]) same = false;
  }
  if (!same) differ++;
  candidates += a.candidates;
  evaluated++;
}
console.log(JSON.stringify({ differ, candidates, evaluated }));
"""


@pytest.mark.parametrize("bsp", real_map_params())
def test_js_culling_is_bit_identical(bsp: Path | None, tmp_path: Path) -> None:
    require_real_maps()
    assert bsp is not None
    node = require_node()
    result = build(bsp, tmp_path / "sidecar")
    # A map without world lights (l4d2_tooltextures) runs too: both paths must give the cube alone.
    points = _points(result.arrays, seed=4)
    (tmp_path / "points.bin").write_bytes(np.ascontiguousarray(points, dtype="<f8").tobytes())
    proc = subprocess.run(
        [node, "--input-type=module", "-e", COMPARE, str(tmp_path / "sidecar"), str(tmp_path / "points.bin")],
        cwd=ROOT / "client",
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["evaluated"] == len(points)
    assert got["differ"] == 0
