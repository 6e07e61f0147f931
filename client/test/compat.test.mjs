/**
 * Older clients keep working. Each minor version's arrays come first in the buffer and a reader only checks that
 * the buffer ends right after the arrays it knows, so:
 *
 * - the format 1.0 reader (test/compat/core-1.0.js, a frozen copy of src/core.js before format 1.1) reads 1.1 and
 *   1.2 sidecars as the 1.0 sidecars they contain, with the same lookups as today's reader;
 * - the format 1.1 reader (test/compat/core-1.1/, frozen copies of src/{core,manifest,buffer,lookup,errors,lighting,
 *   format}.js before format 1.2) reads 1.2 sidecars as the 1.1 sidecars they contain, ignoring leafContents: the
 *   same leaves, cubes and lighting as it gives for that 1.1 sidecar, and the same leaves and cubes as today's
 *   reader (and the same lighting where the rules of lighting did not change since: no surface lights);
 * - today's reader reads every older minor: a 1.1 sidecar has no leafContents and no leaf is solid.
 */

import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import * as current from '../src/core.js';
import { FORMAT } from '../src/format.js';
import * as frozen10 from './compat/core-1.0.js';
import * as frozen11 from './compat/core-1.1/core.js';
import { buildSidecar, lightTree, randomLights, randomTree, withLights } from './fixture.mjs';

const bits = (values) => Array.from(new Uint32Array(Float32Array.from(values).buffer));
const bits64 = (values) => Array.from(new Uint32Array(Float64Array.from(values).buffer));

/** Contents for leaf i: solid, empty, window, solid|detail, water, grate|playerclip (raw bits a client may mask). */
const CONTENTS = [0x1, 0x0, 0x2, 0x8000001, 0x20, 0x10008];
const withContents = (tree) => ({ ...tree, leafContents: tree.leafBounds.map((_, i) => CONTENTS[i % CONTENTS.length]) });

/** The trees: LIGHT_TREE with lights (plain and zstd), a random tree with clusters, and one without surface lights. */
function trees() {
  const lit = lightTree(randomLights(21, 25), {
    lightStyles: [{ style: 32, pattern: 'az', startsOn: false, targetnames: ['lamp'] }],
  });
  const base = randomTree(6);
  const clusters = 4;
  const leafVis = base.leafBounds.map((_, i) => [(i % (clusters + 1)) - 1, i % 8]);
  const pvs = [[0, 1], [0, 1, 2], [1, 2, 3], [3]];
  const random = withLights(base, { lights: randomLights(22, 40, { clusters, extent: 4000 }), leafVis, pvs });
  const noSurface = withLights(base, {
    lights: randomLights(24, 60, { clusters, extent: 4000 }).filter((l) => l.type !== 'surface'),
    leafVis,
    pvs,
  });
  return {
    'LIGHT_TREE': [withContents(lit), {}, 150],
    'LIGHT_TREE, zstd': [withContents(lit), { compression: 'zstd' }, 150],
    'a random tree': [withContents(random), {}, 5000],
    'a random tree without surface lights': [withContents(noSurface), {}, 5000],
  };
}

/** Sidecars of every tree at `version`. */
async function fixtures(version) {
  const out = {};
  for (const [name, [tree, options, extent]] of Object.entries(trees())) {
    out[name] = { built: await buildSidecar(tree, { ...options, formatVersion: version }), extent, tree };
  }
  return out;
}

/** `count` points: four special ones (NaN, infinity, zero, -0), then random in [-extent, extent]^3. */
function points(count, extent, seed = 3) {
  let state = seed;
  const random = () => ((state = (Math.imul(state, 1103515245) + 12345) >>> 0) / 2 ** 32);
  const out = [[NaN, 0, 0], [Infinity, 1, 1], [0, 0, 0], [-0, 16, -8]];
  while (out.length < count) out.push([0, 1, 2].map(() => (random() - 0.5) * 2 * extent));
  return out;
}

/** Every field of a LightingResult, as bits where it is floating point. */
function lightingOf(r) {
  return {
    leaf: r.leaf, lit: r.lit, count: r.count, folded: r.folded, candidates: r.candidates,
    ambientCube: bits(r.ambientCube), cube: bits(r.cube), index: [...r.index], type: [...r.type],
    position: bits(r.position), direction: bits(r.direction), color: bits(r.color), attenuation: bits(r.attenuation),
    cone: bits(r.cone), score: bits64(r.score), styleMask: [...r.styleMask],
  };
}

const ARRAYS_1_0 = ['leafAmbient', 'leafBounds', 'nodes', 'planes', 'sampleColors', 'sampleExponents', 'samplePositions'];
const ARRAYS_1_1 = [...ARRAYS_1_0, 'clusterLights', 'leafVis', 'lightInfo', 'lightParams', 'visibleLights'].sort();

describe('the format 1.0 reader on 1.1 and 1.2 sidecars', async () => {
  assert.equal(frozen10.FORMAT_VERSION, '1.0');
  assert.equal(current.FORMAT_VERSION, FORMAT.version);
  assert.equal(current.FORMAT_VERSION, '1.3');

  for (const version of ['1.1', '1.2']) {
    const built = await fixtures(version);
    for (const [name, { built: b, extent }] of Object.entries(built)) {
      it(`reads ${name} at ${version} (with ${b.manifest.counts.lights} lights) and looks up the same leaves and cubes`, async () => {
        assert.equal(b.manifest.formatVersion, version);
        assert.ok(b.manifest.counts.lights > 0 && b.manifest.arrays.visibleLights.byteLength > 0);
        assert.equal('leafContents' in b.manifest.arrays, version === '1.2');
        const old = await frozen10.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
        const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
        assert.equal(old.formatVersion, version);
        assert.equal(old.manifestSha256, now.manifestSha256);
        assert.deepEqual(Object.keys(old.arrays).sort(), ARRAYS_1_0);
        assert.deepEqual({ ...old.counts }, { planes: now.counts.planes, nodes: now.counts.nodes, leafs: now.counts.leafs, samples: now.counts.samples });

        const a = new Float32Array(18);
        const c = new Float32Array(18);
        const lighting = new current.LightingResult();
        let lit = 0;
        for (const [x, y, z] of points(3000, extent)) {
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
  }

  it('also refuses what it refused before (another major version)', async () => {
    const { built: b } = (await fixtures('1.2'))['LIGHT_TREE'];
    const m = { ...b.manifest, formatVersion: '2.0' };
    assert.throws(() => frozen10.parseSidecar(m, b.stored), /AmbientSidecar: sidecar format version 2\.0 is not supported/);
  });
});

describe('the format 1.1 reader on 1.2 sidecars', async () => {
  assert.equal(frozen11.FORMAT_VERSION, '1.1');
  assert.equal(frozen11.FORMAT.version, '1.1');
  assert.ok(!frozen11.FORMAT.arrays.some((a) => a.name === 'leafContents'), 'the frozen reader predates leafContents');
  const newer = await fixtures('1.2');
  const older = await fixtures('1.1');

  for (const [name, { built: b, extent, tree }] of Object.entries(newer)) {
    it(`reads ${name} ignoring leafContents: the lookups and lighting of the 1.1 sidecar it contains`, async () => {
      const b11 = older[name].built;
      assert.equal(b.manifest.formatVersion, '1.2');
      assert.ok(b.manifest.arrays.leafContents.byteLength > 0);
      // The 1.2 buffer is the 1.1 buffer with leafContents in front: every 1.1 array's bytes are the same.
      for (const array of ARRAYS_1_1) assert.equal(b.manifest.arrays[array].sha256, b11.manifest.arrays[array].sha256, array);

      const old = await frozen11.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
      const old11 = await frozen11.parseSidecarAsync(b11.manifestBytes, b11.stored, { verifySha256: true });
      const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
      assert.equal(old.formatVersion, '1.2');
      assert.deepEqual(Object.keys(old.arrays).sort(), ARRAYS_1_1);
      // The 1.1 reader's counts are today's but for the 1.2 counts it does not know.
      assert.deepEqual({ ...old.counts }, Object.fromEntries(Object.keys(old.counts).map((k) => [k, now.counts[k]])));
      assert.equal(old.lightCount, now.lightCount);
      assert.deepEqual([...old.lightStyles.values], [...now.lightStyles.values]);
      assert.equal(typeof old.isSolidLeaf, 'undefined');
      assert.equal(typeof now.isSolidLeaf, 'function');

      // Surface lights are the one place the lighting rules changed after 1.1 (the emitter cut at 0.01, not 0);
      // without them today's reader lights every point as the 1.1 reader does.
      const sameRules = !tree.lightInfo.some(([type]) => type === 0);
      const a = new Float32Array(18);
      const c = new Float32Array(18);
      const r = new frozen11.LightingResult();
      const r11 = new frozen11.LightingResult();
      const rNow = new current.LightingResult();
      let candidates = 0;
      for (const [x, y, z] of points(3000, extent, 5)) {
        const leaf = old.findLeaf(x, y, z);
        assert.equal(old11.findLeaf(x, y, z), leaf);
        assert.equal(now.findLeaf(x, y, z), leaf);
        const lit = old.sampleAmbientCube(x, y, z, a);
        assert.equal(now.sampleAmbientCube(x, y, z, c), lit);
        assert.deepEqual(bits(c), bits(a), `${name} at ${[x, y, z]}`);
        old.computeLighting(x, y, z, r);
        old11.computeLighting(x, y, z, r11);
        now.computeLighting(x, y, z, rNow);
        assert.deepEqual(lightingOf(r), lightingOf(r11), `${name} at ${[x, y, z]}`);
        if (sameRules) assert.deepEqual(lightingOf(rNow), lightingOf(r), `${name} at ${[x, y, z]}`);
        else assert.deepEqual(bits(rNow.ambientCube), bits(r.ambientCube));
        candidates += r.candidates;
      }
      assert.ok(candidates > 1000, `candidate lights (${candidates})`);
    });
  }

  it('is tested with and without surface lights', () => {
    const surface = Object.values(newer).map(({ tree }) => tree.lightInfo.some(([type]) => type === 0));
    assert.ok(surface.includes(true) && surface.includes(false));
  });

  it('also refuses what it refused before (another major version)', async () => {
    const { built: b } = newer['LIGHT_TREE'];
    const m = { ...b.manifest, formatVersion: '2.0' };
    assert.throws(() => frozen11.parseSidecar(m, b.stored), /sidecar format version 2\.0 is not supported/);
  });
});

describe("today's reader on older minor versions", async () => {
  const newer = await fixtures('1.2');
  const older = await fixtures('1.1');
  for (const [name, { built: b, tree }] of Object.entries(newer)) {
    it(`${name}: 1.2 reports each leaf's contents and solid flag; 1.1 has none solid`, async () => {
      const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
      const now11 = await current.parseSidecarAsync(older[name].built.manifestBytes, older[name].built.stored);
      assert.equal(now11.arrays.leafContents, undefined);
      assert.deepEqual([...now.arrays.leafContents], tree.leafContents);
      for (let leaf = 0; leaf < now.counts.leafs; leaf++) {
        assert.equal(now.leafContents(leaf), tree.leafContents[leaf]);
        assert.equal(now.isSolidLeaf(leaf), (tree.leafContents[leaf] & 1) === 1);
        assert.equal(now11.leafContents(leaf), 0);
        assert.equal(now11.isSolidLeaf(leaf), false);
      }
    });
  }
});

describe('a later minor version (an unknown array laid out first)', () => {
  it('is read by the 1.0, 1.1 and current readers alike', async () => {
    const extended = {
      ...FORMAT,
      version: '1.3',
      arrays: [{ name: 'later', dtype: 'uint8', shape: ['L', 5], since: '1.3', description: 'a dummy array' }, ...FORMAT.arrays],
    };
    const tree = withContents(lightTree(randomLights(23, 10)));
    const later = tree.leafBounds.map((_, i) => [i, i + 1, i + 2, i + 3, i + 4]);
    const b = await buildSidecar({ ...tree, later }, { format: extended, formatVersion: '1.3', compression: 'zstd' });
    const readers = [
      await frozen10.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true }),
      await frozen11.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true }),
    ];
    const now = await current.parseSidecarAsync(b.manifestBytes, b.stored, { verifySha256: true });
    assert.equal(now.formatVersion, '1.3');
    assert.equal(now.arrays.later, undefined);
    assert.deepEqual([...now.arrays.leafContents], tree.leafContents);
    const a = new Float32Array(18);
    const c = new Float32Array(18);
    for (const old of readers) {
      assert.equal(old.formatVersion, '1.3');
      for (let i = 0; i < 500; i++) {
        const [x, y, z] = [(i % 23) * 6 - 66, (i % 17) * 8 - 64, (i % 13) * 10 - 60];
        assert.equal(now.findLeaf(x, y, z), old.findLeaf(x, y, z));
        assert.equal(now.sampleAmbientCube(x, y, z, c), old.sampleAmbientCube(x, y, z, a));
        assert.deepEqual(bits(c), bits(a));
      }
    }
  });
});
