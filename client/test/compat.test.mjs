/**
 * Older clients keep working: the format 1.0 reader (test/compat/core-1.0.js, a frozen copy of src/core.js before
 * format 1.1) reads 1.1 sidecars with world lights as the 1.0 sidecars they contain, with the same lookups as the
 * 1.1 reader, because the 1.1 light arrays come first in the buffer and the 1.0 reader only checks that the
 * buffer ends right after the arrays it knows.
 */

import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import * as current from '../src/core.js';
import { FORMAT } from '../src/format.js';
import * as frozen from './compat/core-1.0.js';
import { buildSidecar, lightTree, randomLights, randomTree, withLights } from './fixture.mjs';

const bits = (values) => Array.from(new Uint32Array(Float32Array.from(values).buffer));

/** Three 1.1 sidecars with lights: LIGHT_TREE (plain and zstd) and a random tree with clusters. */
async function fixtures() {
  const lit = lightTree(randomLights(21, 25), {
    lightStyles: [{ style: 32, pattern: 'az', startsOn: false, targetnames: ['lamp'] }],
  });
  const base = randomTree(6);
  const clusters = 4;
  const random = withLights(base, {
    lights: randomLights(22, 40, { clusters, extent: 4000 }),
    leafVis: base.leafBounds.map((_, i) => [(i % (clusters + 1)) - 1, i % 8]),
    pvs: [[0, 1], [0, 1, 2], [1, 2, 3], [3]],
  });
  return {
    'LIGHT_TREE': await buildSidecar(lit),
    'LIGHT_TREE, zstd': await buildSidecar(lit, { compression: 'zstd' }),
    'a random tree': await buildSidecar(random),
  };
}

describe('the format 1.0 reader on 1.1 sidecars', async () => {
  const built = await fixtures();
  assert.equal(frozen.FORMAT_VERSION, '1.0');
  assert.equal(current.FORMAT_VERSION, '1.1');

  for (const [name, b] of Object.entries(built)) {
    it(`reads ${name} (with ${b.manifest.counts.lights} lights) and looks up the same leaves and cubes`, async () => {
      assert.equal(b.manifest.formatVersion, '1.1');
      assert.ok(b.manifest.counts.lights > 0 && b.manifest.arrays.visibleLights.byteLength > 0);
      const old = await frozen.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
      const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
      assert.equal(old.formatVersion, '1.1');
      assert.equal(old.manifestSha256, now.manifestSha256);
      assert.deepEqual(Object.keys(old.arrays).sort(), ['leafAmbient', 'leafBounds', 'nodes', 'planes', 'sampleColors', 'sampleExponents', 'samplePositions']);
      assert.deepEqual({ ...old.counts }, { planes: now.counts.planes, nodes: now.counts.nodes, leafs: now.counts.leafs, samples: now.counts.samples });

      let seed = 3;
      const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
      const extent = name === 'a random tree' ? 5000 : 150;
      const a = new Float32Array(18);
      const c = new Float32Array(18);
      const lighting = new current.LightingResult();
      let lit = 0;
      for (let i = 0; i < 3000; i++) {
        const [x, y, z] = i < 4 ? [[NaN, 0, 0], [Infinity, 1, 1], [0, 0, 0], [-0, 16, -8]][i] : [0, 1, 2].map(() => (random() - 0.5) * 2 * extent);
        const leaf = old.findLeaf(x, y, z);
        assert.equal(now.findLeaf(x, y, z), leaf);
        const litOld = old.sampleAmbientCube(x, y, z, a);
        assert.equal(now.sampleAmbientCube(x, y, z, c), litOld);
        assert.deepEqual(bits(c), bits(a), `${name} at ${[x, y, z]}`);
        now.computeLighting(x, y, z, lighting);
        assert.equal(lighting.leaf, leaf);
        assert.deepEqual(bits(lighting.ambientCube), bits(a));
        lit += litOld ? 1 : 0;
      }
      assert.ok(lit > 500, `lit points (${lit})`);
    });
  }

  it('also refuses what it refused before (another major version)', async () => {
    const b = built['LIGHT_TREE'];
    const m = { ...b.manifest, formatVersion: '2.0' };
    assert.throws(() => frozen.parseSidecar(m, b.stored), /AmbientSidecar: sidecar format version 2\.0 is not supported/);
  });

  it('reads a later minor version (an unknown array laid out first) as the current reader does', async () => {
    const extended = {
      ...FORMAT,
      version: '1.2',
      arrays: [{ name: 'later', dtype: 'uint8', shape: ['L', 5], since: '1.2', description: 'a dummy array' }, ...FORMAT.arrays],
    };
    const tree = lightTree(randomLights(23, 10));
    const later = tree.leafBounds.map((_, i) => [i, i + 1, i + 2, i + 3, i + 4]);
    const b = await buildSidecar({ ...tree, later }, { format: extended, formatVersion: '1.2', compression: 'zstd' });
    const old = await frozen.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
    const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
    assert.equal(old.formatVersion, '1.2');
    assert.equal(now.arrays.later, undefined);
    const a = new Float32Array(18);
    const c = new Float32Array(18);
    for (let i = 0; i < 500; i++) {
      const [x, y, z] = [(i % 23) * 6 - 66, (i % 17) * 8 - 64, (i % 13) * 10 - 60];
      assert.equal(now.findLeaf(x, y, z), old.findLeaf(x, y, z));
      assert.equal(now.sampleAmbientCube(x, y, z, c), old.sampleAmbientCube(x, y, z, a));
      assert.deepEqual(bits(c), bits(a));
    }
  });
});
