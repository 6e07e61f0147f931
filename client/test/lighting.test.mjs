import assert from 'node:assert/strict';
import path from 'node:path';
import { describe, it } from 'node:test';

import {
  AmbientSidecar,
  LightingResult,
  LightStyles,
  MAX_BUFFER_BYTES,
  parseManifest,
  parseSidecar,
  parseSidecarAsync,
} from '../src/core.js';
import { FORMAT } from '../src/format.js';
import * as lighting from '../src/lighting.js';
import { BUILTIN_LIGHT_STYLES, WorldLights, lightStyleValue } from '../src/lighting.js';
import {
  LIGHT_LEAF_VIS,
  LIGHT_TREE,
  TREE,
  buildSidecar,
  clone,
  defaultStyleValues,
  light,
  lightTree,
  randomLights,
  randomTree,
  referenceLighting,
  referenceLookup,
  sha256,
  withLights,
} from './fixture.mjs';
import { useSharedSidecars } from './shared-maps.mjs';

const good = await buildSidecar(lightTree(randomLights(5, 6), {
  lightStyles: [{ style: 32, pattern: 'mz', startsOn: true, targetnames: ['a'] }],
}));

const ERR = (re) => (e) => e instanceof Error && e.message.startsWith('AmbientSidecar: ') && re.test(e.message);
const STYLE_ERR = (re) => (e) => e instanceof Error && e.message.startsWith('LightStyles: ') && re.test(e.message);

/** Bits of float32 values, to compare exactly. */
const bits = (values) => Array.from(new Uint32Array(Float32Array.from(values).buffer));
const f32 = Math.fround;

// Points of LIGHT_TREE by leaf (see fixture.mjs).
const IN = {
  indoor: [16, 0, 0], // leaf 2: cluster 1, lit, no sky
  sky: [16, 32, 0], // leaf 1: cluster 0, lit, SKY
  sky2d: [-16, 0, 0], // leaf 3: cluster 2, lit, SKY2D
  open: [48, 0, 0], // leaf 4: cluster 7 (>= C: every light), unlit, RADIAL
  solid: [-16, 0, -32], // leaf 0: cluster -1 (every light), unlit
};

/** Parses LIGHT_TREE with these lights (and options for withLights). */
async function sidecarWith(lights, options = {}) {
  const tree = lightTree(lights, options);
  const built = await buildSidecar(tree);
  return { tree, built, sidecar: parseSidecar(built.manifest, built.stored) };
}

/** computeLighting at p into a fresh result. */
function at(sidecar, p) {
  return sidecar.computeLighting(p[0], p[1], p[2], new LightingResult());
}

/** Checks every field of `out` against referenceLighting, bit for bit. */
function assertMatchesReference(out, ref, where) {
  assert.equal(out.leaf, ref.leaf, `${where}: leaf`);
  assert.equal(out.lit, ref.lit, `${where}: lit`);
  assert.deepEqual(bits(out.ambientCube), bits(ref.ambientCube), `${where}: ambientCube`);
  assert.deepEqual(bits(out.cube), bits(ref.cube), `${where}: cube`);
  assert.equal(out.count, ref.local.length, `${where}: count`);
  assert.equal(out.candidates, ref.candidates, `${where}: candidates`);
  assert.equal(out.folded, ref.folded, `${where}: folded`);
  assert.deepEqual(Array.from(out.styleMask), ref.styleMask, `${where}: styleMask`);
  for (let i = 0; i < 4; i++) {
    const l = ref.local[i];
    if (l === undefined) {
      assert.equal(out.index[i], -1, `${where}: slot ${i} unused`);
      assert.equal(out.type[i], -1);
      assert.equal(out.score[i], 0);
      continue;
    }
    assert.equal(out.index[i], l.index, `${where}: index ${i}`);
    assert.equal(out.type[i], l.type, `${where}: type ${i}`);
    assert.ok(Object.is(out.score[i], l.score), `${where}: score ${i}: ${out.score[i]} vs ${l.score}`);
    assert.deepEqual(bits(out.position.subarray(3 * i, 3 * i + 3)), bits(l.position), `${where}: position ${i}`);
    assert.deepEqual(bits(out.direction.subarray(3 * i, 3 * i + 3)), bits(l.direction), `${where}: direction ${i}`);
    assert.deepEqual(bits(out.color.subarray(3 * i, 3 * i + 3)), bits(l.color), `${where}: color ${i}`);
    assert.deepEqual(bits(out.attenuation.subarray(4 * i, 4 * i + 4)), bits(l.attenuation), `${where}: attenuation ${i}`);
    assert.deepEqual(bits(out.cone.subarray(3 * i, 3 * i + 3)), bits(l.cone), `${where}: cone ${i}`);
  }
}

describe('format 1.1: parsing', () => {
  it('parses the light arrays into zero-copy views, after which the 1.0 arrays follow', async () => {
    const { built, sidecar: s } = await sidecarWith(randomLights(1, 12));
    assert.equal(s.formatVersion, '1.1');
    // A 1.1 sidecar's counts of newer arrays read as 0 (their zero fill means what 1.1 meant: no props).
    assert.deepEqual({ ...s.counts }, { planes: 4, nodes: 4, leafs: 5, samples: 3, lights: 12, clusters: 3,
      visibleLights: s.counts.visibleLights, staticProps: 0, bakedMeshes: 0, bakedVertices: 0 });
    assert.ok(s.counts.visibleLights > 12, 'row 0 and the cluster lists');
    assert.equal(s.lightCount, 12);
    assert.equal(s.hasLights, true);
    assert.ok(s.arrays.leafVis instanceof Int16Array);
    assert.ok(s.arrays.lightParams instanceof Float32Array);
    assert.ok(s.arrays.lightInfo instanceof Int32Array);
    assert.ok(s.arrays.clusterLights instanceof Int32Array);
    assert.ok(s.arrays.visibleLights instanceof Uint16Array);
    assert.equal(s.arrays.visibleLights.buffer, built.stored.buffer, 'zero-copy');
    assert.deepEqual(Array.from(s.arrays.leafVis), LIGHT_LEAF_VIS.flat());
    const a = built.manifest.arrays;
    assert.equal(a.leafVis.byteOffset, 0, 'the light arrays come first');
    assert.ok(a.visibleLights.byteOffset < a.planes.byteOffset);
    assert.equal(a.visibleLights.dtype, 'uint16');
  });

  it('parses zstd 1.1 sidecars and verifies every sum, the light arrays included', async () => {
    const tree = lightTree(randomLights(2, 9));
    const z = await buildSidecar(tree, { compression: 'zstd' });
    const s = await parseSidecarAsync(z.manifestBytes, z.stored, { verifySha256: true });
    assert.equal(s.lightCount, 9);
    const plain = await buildSidecar(tree);
    const bytes = plain.stored.slice();
    bytes[plain.manifest.arrays.lightParams.byteOffset] ^= 1;
    const m = clone(plain.manifest);
    m.buffer.sha256 = m.buffer.storedSha256 = sha256(bytes);
    await assert.rejects(parseSidecarAsync(m, bytes, { verifySha256: true }), ERR(/arrays\.lightParams\.sha256 mismatch/));
  });

  it('reads a 1.0 sidecar as having no lights, and a 1.1 one with K = 0', async () => {
    const old = await buildSidecar();
    const s = parseSidecar(old.manifest, old.stored);
    assert.equal(s.hasLights, false);
    assert.equal(s.arrays.lightParams, undefined);
    const none = await sidecarWith([]);
    assert.equal(none.sidecar.formatVersion, '1.1');
    assert.equal(none.sidecar.lightCount, 0);
    assert.equal(none.sidecar.hasLights, false);
    assert.deepEqual(Array.from(none.sidecar.arrays.clusterLights), [0, 0, 0, 0, 0, 0, 0, 0]);
  });

  it('builds lightStyles from the manifest (and the defaults without one)', async () => {
    const styles = [{ style: 32, pattern: 'z', startsOn: true, targetnames: ['lamp'] }];
    const { sidecar } = await sidecarWith([light({ style: 32 })], { lightStyles: styles });
    assert.ok(sidecar.lightStyles instanceof LightStyles);
    assert.deepEqual(sidecar.lightStyles.styles, styles);
    assert.equal(sidecar.lightStyles.values[32], 550 / 264);
    const old = await buildSidecar();
    assert.deepEqual(parseSidecar(old.manifest, old.stored).lightStyles.styles, []);
  });

  describe('refuses invalid light arrays at load', () => {
    const cases = [
      ['a visible light index >= K', (t) => (t.visibleLights[1] = 5), /visibleLights\[1\] is light 5, outside \[0, 5\)/],
      ['a list running past M', (t) => (t.clusterLights[2] = [t.visibleLights.length - 1, 2]), /clusterLights row 2 names visibleLights \d+\.\.\d+, outside \[0, \d+\]/],
      ['a negative first', (t) => (t.clusterLights[1] = [-1, 1]), /clusterLights row 1 names visibleLights -1\.\.0/],
      ['a negative count', (t) => (t.clusterLights[1] = [0, -1]), /clusterLights row 1/],
      ['a list that does not ascend', (t) => ([t.visibleLights[0], t.visibleLights[1]] = [1, 0]), /row 0: visibleLights 0\.\.5 do not strictly ascend/],
      ['a list with a repeated light', (t) => (t.visibleLights[1] = 0), /do not strictly ascend/],
      ['a light type 4', (t) => (t.lightInfo[2][0] = 4), /light 2 has type 4, outside 0\.\.3/],
      ['a light type -1', (t) => (t.lightInfo[0][0] = -1), /light 0 has type -1/],
      ['a style 64', (t) => (t.lightInfo[3][1] = 64), /light 3 has style 64, outside 0\.\.63/],
      ['a negative style', (t) => (t.lightInfo[3][1] = -1), /light 3 has style -1/],
      ['a NaN light parameter', (t) => (t.lightParams[1][5] = NaN), /light 1 holds NaN in lightParams/],
      ['an infinite light parameter', (t) => (t.lightParams[4][15] = -Infinity), /light 4 holds -Infinity/],
    ];
    const base = lightTree(randomLights(4, 5));
    for (const [name, edit, re] of cases) {
      it(name, async () => {
        const t = clone(base);
        t.lightParams = base.lightParams.map((row) => [...row]); // keep NaN / Infinity (JSON would not)
        edit(t);
        const b = await buildSidecar(t);
        assert.throws(() => parseSidecar(b.manifest, b.stored), ERR(re));
      });
    }
  });

  describe('refuses invalid 1.1 manifests', () => {
    const withManifest = (edit) => () => {
      const m = clone(good.manifest);
      edit(m);
      return parseSidecar(m, good.stored);
    };
    it('(accepts the fixture)', () => assert.ok(withManifest(() => {})()));
    const cases = [
      ['a missing light array', (m) => delete m.arrays.visibleLights, /arrays\.visibleLights is missing/],
      ['a wrong light dtype', (m) => (m.arrays.visibleLights.dtype = 'int16'), /visibleLights\.dtype is "int16", expected "uint16"/],
      ['a wrong light shape', (m) => (m.arrays.clusterLights.shape = [3, 2]), /clusterLights\.shape is \[3,2\], the counts give \[4,2\]/],
      ['a missing count', (m) => delete m.counts.visibleLights, /counts\.visibleLights must be a non-negative integer/],
      ['a count the arrays contradict', (m) => (m.counts.lights = 7), /arrays\.lightParams\.shape/],
      ['over 65535 lights', (m) => (m.counts.lights = 65536), /counts\.lights 65536 is over 65535/],
      ['overlapping light and 1.0 arrays', (m) => (m.arrays.planes.byteOffset = m.arrays.lightInfo.byteOffset), /overlaps/],
      ['lightStyles not an array', (m) => (m.lightStyles = {}), /manifest lightStyles must be an array/],
      ['a lightStyles style 0', (m) => (m.lightStyles[0].style = 0), /lightStyles\[0\]\.style must be an integer in 1\.\.63/],
      ['a bad pattern', (m) => (m.lightStyles[0].pattern = 'mZ'), /lightStyles\[0\]\.pattern must be a non-empty string/],
      ['an empty pattern', (m) => (m.lightStyles[0].pattern = ''), /pattern/],
      ['a non-boolean startsOn', (m) => (m.lightStyles[0].startsOn = 1), /startsOn must be a boolean/],
      ['bad targetnames', (m) => (m.lightStyles[0].targetnames = [1]), /targetnames must be an array of strings/],
      ['styles out of order', (m) => m.lightStyles.push({ ...m.lightStyles[0] }), /lightStyles\[1\]\.style 32 does not ascend/],
      ['a non-object worldLights', (m) => (m.worldLights = 'hdr'), /worldLights must be an object/],
    ];
    for (const [name, edit, re] of cases) it(`refuses ${name}`, () => assert.throws(withManifest(edit), ERR(re)));

    it('refuses bytes after the last array it knows, wherever that is', () => {
      const longer = new Uint8Array(good.stored.length + 32);
      longer.set(good.stored);
      const m = clone(good.manifest);
      m.buffer.byteLength = m.buffer.storedByteLength = longer.length;
      assert.throws(() => parseSidecar(m, longer), ERR(/runs past the arrays/));
      // The light arrays last: the buffer then ends right after them, and that is fine.
      const moved = clone(good.manifest);
      let end = good.manifest.buffer.byteLength;
      for (const name of ['leafVis', 'lightParams', 'lightInfo', 'clusterLights', 'visibleLights']) {
        moved.arrays[name].byteOffset = end;
        end = Math.ceil((end + moved.arrays[name].byteLength) / 16) * 16;
      }
      const bytes = new Uint8Array(end);
      bytes.set(good.stored);
      for (const name of ['leafVis', 'lightParams', 'lightInfo', 'clusterLights', 'visibleLights']) {
        const a = good.manifest.arrays[name];
        bytes.set(good.stored.subarray(a.byteOffset, a.byteOffset + a.byteLength), moved.arrays[name].byteOffset);
      }
      moved.buffer.byteLength = moved.buffer.storedByteLength = end;
      const s = parseSidecar(moved, bytes);
      const ref = parseSidecar(good.manifest, good.stored);
      const [r1, r2] = [new LightingResult(), new LightingResult()];
      s.computeLighting(16, 0, 0, r1);
      ref.computeLighting(16, 0, 0, r2);
      assert.deepEqual(bits(r1.cube), bits(r2.cube));
      assert.deepEqual(r1.index, r2.index);
    });

    it('refuses absurd light counts (laid out consistently) before allocating anything', () => {
      for (const [key, rows] of [['visibleLights', 2 ** 31], ['clusters', 2 ** 30]]) {
        const m = clone(good.manifest);
        m.counts[key] = rows;
        // Lay every array out again to agree with the counts.
        const shapes = {
          leafVis: [m.counts.leafs, 2], lightParams: [m.counts.lights, 16], lightInfo: [m.counts.lights, 3],
          clusterLights: [m.counts.clusters + 1, 2], visibleLights: [m.counts.visibleLights],
        };
        const size = { float32: 4, int32: 4, int16: 2, uint16: 2, uint8: 1, int8: 1 };
        let offset = 0;
        for (const [name, a] of Object.entries(m.arrays)) {
          if (shapes[name]) a.shape = shapes[name];
          a.count = a.shape.reduce((x, y) => x * y, 1);
          a.byteLength = a.count * size[a.dtype];
          offset = Math.ceil(offset / 16) * 16;
          a.byteOffset = offset;
          offset += a.byteLength;
        }
        m.buffer.byteLength = m.buffer.storedByteLength = offset;
        assert.ok(offset > MAX_BUFFER_BYTES);
        const before = process.memoryUsage().arrayBuffers;
        assert.throws(() => parseManifest(m), ERR(/buffer\.byteLength \d+ is over the \d+-byte limit/), key);
        assert.throws(() => parseSidecar(m, good.stored), ERR(/over the \d+-byte limit/), key);
        assert.ok(process.memoryUsage().arrayBuffers - before < 16 << 20);
      }
    });
  });

  it('checks the light arrays when WorldLights is built directly', async () => {
    const { sidecar } = await sidecarWith(randomLights(6, 3));
    const { leafVis, lightParams, lightInfo, clusterLights, visibleLights } = sidecar.arrays;
    const arrays = { leafVis, lightParams, lightInfo, clusterLights, visibleLights };
    assert.ok(new WorldLights(arrays, sidecar.counts));
    const info = Int32Array.from(lightInfo);
    info[0] = 9;
    assert.throws(() => new WorldLights({ ...arrays, lightInfo: info }, sidecar.counts), /^Error: WorldLights: light 0 has type 9/);
    assert.throws(() => new WorldLights(arrays, { ...sidecar.counts, lights: 2 }), /WorldLights: the light arrays do not have the shapes/);
  });
});

describe('computeLighting: hand-computed cases', () => {
  it('a point light at known distances: 1 / (c + l d + q d^2), the local light fields', async () => {
    const { sidecar: s } = await sidecarWith([
      light({ origin: [26, 0, 0], intensity: [1, 0.5, 0.25], quadratic: 1, cluster: 1 }), // d = 10
      light({ origin: [16, 0, -4], intensity: [2, 2, 2], constant: 1, linear: 0.5, quadratic: 0.25, cluster: 1 }), // d = 4
    ]);
    const out = at(s, IN.indoor);
    assert.equal(out.leaf, 2);
    assert.equal(out.lit, true);
    assert.equal(out.count, 2);
    assert.equal(out.candidates, 2);
    assert.equal(out.folded, 0);
    // Light 1: den = 1 + 0.5 * 4 + 0.25 * 16 = 7, colour 2/7; light 0: 1/100 * (1, 0.5, 0.25).
    const score1 = 0.299 * (2 * (1 / 7)) + 0.587 * (2 * (1 / 7)) + 0.114 * (2 * (1 / 7));
    const score0 = 0.299 * (1 * (1 / 100)) + 0.587 * (0.5 * (1 / 100)) + 0.114 * (0.25 * (1 / 100));
    assert.deepEqual(Array.from(out.index), [1, 0, -1, -1]);
    assert.deepEqual(Array.from(out.type), [1, 1, -1, -1]);
    assert.deepEqual(Array.from(out.score), [score1, score0, 0, 0]);
    assert.deepEqual(Array.from(out.position.subarray(0, 6)), [16, 0, -4, 26, 0, 0]);
    assert.deepEqual(Array.from(out.color.subarray(0, 6)), [2, 2, 2, 1, 0.5, 0.25], 'intensity * style value');
    assert.deepEqual(Array.from(out.attenuation.subarray(0, 8)), [1, 0.5, 0.25, 0, 0, 0, 1, 0]);
    assert.deepEqual(Array.from(out.cone.subarray(0, 6)), [-1, -2, 1, -1, -2, 1]);
    assert.deepEqual(Array.from(out.direction.subarray(0, 3)), [0, 0, -1]);
    assert.deepEqual(bits(out.cube), bits(out.ambientCube), 'nothing folded');
    const cube = new Float32Array(18);
    s.sampleAmbientCube(...IN.indoor, cube);
    assert.deepEqual(bits(out.ambientCube), bits(cube), 'ambientCube is the 1.0 lookup');
  });

  it('a spotlight: full inside the inner cone, t or t ** exponent between, nothing outside or on the outer edge', async () => {
    const spot = (fields) => light({ type: 'spot', origin: [16, 0, 40], normal: [0, 0, -1], stopdot: 0.9, stopdot2: 0.5, cluster: 1, ...fields });
    const { sidecar: s } = await sidecarWith([
      spot({}), // 0: exponent 1
      spot({ exponent: 2, intensity: [0.5, 0.5, 0.5] }), // 1
      spot({ stopdot: 1, stopdot2: 0.5, intensity: [0.25, 0.25, 0.25] }), // 2: the inner edge at dot = 1
      spot({ stopdot: 1, stopdot2: 1, intensity: [4, 4, 4] }), // 3: the outer edge at dot = 1: never lit
    ]);
    // Straight below: dot = 1 >= stopdot: cone 1, k = 1/1600 (lights 0, 1, 2; 3 is on its outer edge).
    let out = at(s, IN.indoor);
    assert.deepEqual(Array.from(out.index), [0, 1, 2, -1]);
    assert.equal(out.score[0], 0.299 * (1 / 1600) + 0.587 * (1 / 1600) + 0.114 * (1 / 1600));
    assert.equal(out.score[2], 0.299 * (0.25 * (1 / 1600)) + 0.587 * (0.25 * (1 / 1600)) + 0.114 * (0.25 * (1 / 1600)));
    assert.deepEqual(Array.from(out.cone.subarray(0, 9)), [f32(0.9), 0.5, 1, f32(0.9), 0.5, 2, 1, 0.5, 1]);
    // Between the cones: (16, -30, 0): d = 50, dot = 0.8, t = (0.8 - 0.5) / (0.9 - 0.5) with float32 stopdots.
    out = at(s, [16, -30, 0]);
    const t = (0.8 - 0.5) / (f32(0.9) - 0.5);
    const dot = -((-30 / 50) * 0 + (40 / 50) * -1);
    assert.equal(dot, 0.8);
    assert.deepEqual(Array.from(out.index), [0, 1, 2, -1], 'light 3 (stopdot2 = 1) stays out');
    const k0 = (1 / 2500) * t;
    const k1 = (1 / 2500) * t ** 2;
    const k2 = (1 / 2500) * ((0.8 - 0.5) / (1 - 0.5));
    assert.equal(out.score[0], 0.299 * k0 + 0.587 * k0 + 0.114 * k0);
    assert.equal(out.score[1], 0.299 * (0.5 * k1) + 0.587 * (0.5 * k1) + 0.114 * (0.5 * k1));
    assert.equal(out.score[2], 0.299 * (0.25 * k2) + 0.587 * (0.25 * k2) + 0.114 * (0.25 * k2));
    assert.ok(k1 < k0, 'exponent 2 dims it below the linear cone');
    // Outside the outer cone: (16, -100, 0): dot = 40 / sqrt(11600) < 0.5.
    out = at(s, [16, -100, 0]);
    assert.equal(out.candidates, 0);
    // Level with the spot: dot = 0 <= stopdot2.
    assert.equal(at(s, [16, -30, 40]).candidates, 0);
  });

  it('a surface light: lit in front of its face, nothing behind it, 1 / max(1, d^2)', async () => {
    const { sidecar: s } = await sidecarWith([
      light({ type: 'surface', origin: [16, 0, 40], normal: [0, 0, -1], intensity: [3, 3, 3], radius: 100, cluster: 1 }),
    ]);
    let out = at(s, IN.indoor);
    assert.equal(out.count, 1);
    assert.equal(out.type[0], 0);
    assert.equal(out.score[0], 0.299 * (3 * (1 / 1600)) + 0.587 * (3 * (1 / 1600)) + 0.114 * (3 * (1 / 1600)));
    assert.deepEqual(Array.from(out.attenuation.subarray(0, 4)), [0, 0, 1, 100]);
    assert.deepEqual(Array.from(out.cone.subarray(0, 3)), [1, 0, 1]);
    // Closer than 1 unit: att = 1; e = 1.
    out = at(s, [16, 0, 39.5]);
    assert.equal(out.score[0], 0.299 * 3 + 0.587 * 3 + 0.114 * 3);
    // Behind the face (above it), and beside it (e = 0).
    assert.equal(at(s, [16, 0, 60]).candidates, 0);
    assert.equal(at(s, [16, -10, 40]).candidates, 0);
  });

  it('a surface light seen edge-on: nothing where e <= 0.01 (ON_EPSILON / 10), lit just above', async () => {
    // Engine_WorldLightAngle (Source SDK 2013 leaf_ambient_lighting.cpp) gives 0 when -D . normal <= ON_EPSILON / 10,
    // the double 0.1 / 10 = 0.01. The face at (16, 0, 40) faces down; each point is 0.5 below its plane at
    // y = -sqrt(0.25 / e^2 - 0.25), chosen so that the spec's float64 e is exactly the value named: at
    // y = -sqrt(2499.75), d2 = 2500 and e = 0.5 / 50 = 0.01; one ulp nearer, e is the float64 just above 0.01
    // (a float32 threshold, 0.0099999998, would keep both).
    const { sidecar: s } = await sidecarWith([
      light({ type: 'surface', origin: [16, 0, 40], normal: [0, 0, -1], intensity: [3, 3, 3], cluster: 1 }),
    ]);
    const cases = [
      [-55.55330550999122, 0.009],
      [-Math.sqrt(2499.75), 0.01],
      [-49.99749993749687, 0.010000000000000002],
      [-45.45179537135293, 0.011],
    ];
    for (const [y, e] of cases) {
      const p = [16, y, 39.5];
      // The premise, in the spec's operation order (dx = 0, normal (0, 0, -1)).
      const [dx, dy, dz] = [16 - p[0], 0 - p[1], 40 - p[2]];
      const d2 = dx * dx + dy * dy + dz * dz;
      const d = Math.sqrt(d2);
      assert.equal(-((dx / d) * 0 + (dy / d) * 0 + (dz / d) * -1), e, `e at y = ${y}`);
      const out = at(s, p);
      assert.equal(out.leaf, 2);
      if (e <= 0.01) {
        assert.equal(out.candidates, 0, `e = ${e}: cut`);
        assert.equal(out.count, 0);
        continue;
      }
      assert.equal(out.count, 1, `e = ${e}: lit`);
      const k = 1 * (1 / d2) * e; // s * att * e
      assert.equal(out.score[0], 0.299 * (3 * k) + 0.587 * (3 * k) + 0.114 * (3 * k));
      assert.ok(Math.abs(out.score[0] - 3 * 4 * e ** 3) < 1e-12 * out.score[0], 'att = (2 e)^2: score 12 e^3');
      assert.deepEqual(Array.from(out.cone.subarray(0, 3)), [1, 0, 1], 'the cone parameters do not carry the cut');
    }
  });

  it('the sun only in a leaf with SKY or SKY2D, at its style value, from -normal', async () => {
    const normal = [0.6, 0, -0.8];
    const { sidecar: s } = await sidecarWith([light({ type: 'sky', normal, intensity: [2, 1, 0.5], origin: [1, 2, 3], cluster: 1 })]);
    for (const [where, expected] of [['sky', 1], ['sky2d', 1], ['indoor', 0], ['open', 0], ['solid', 0]]) {
      const out = at(s, IN[where]);
      assert.equal(out.count, expected, where);
      if (expected) {
        assert.equal(out.type[0], 3);
        assert.equal(out.score[0], 0.299 * 2 + 0.587 * 1 + 0.114 * 0.5);
        assert.deepEqual(Array.from(out.position.subarray(0, 3)), [0, 0, 0]);
        assert.deepEqual(Array.from(out.direction.subarray(0, 3)), normal.map(f32), 'the direction the light travels');
        assert.deepEqual(Array.from(out.attenuation.subarray(0, 4)), [1, 0, 0, 0]);
        assert.deepEqual(Array.from(out.cone.subarray(0, 3)), [-1, -2, 1]);
      }
    }
  });

  it('skips a light that is not in the leaf cluster\'s list', async () => {
    // Cluster 2 sees only itself; clusters 0 and 1 do not see it; row 0 (leafs 0 and 4) has every light.
    const { sidecar: s } = await sidecarWith([light({ origin: [0, 0, 8], cluster: 2 })]);
    assert.equal(at(s, IN.indoor).candidates, 0);
    assert.equal(at(s, IN.sky).candidates, 0);
    assert.equal(at(s, IN.sky2d).candidates, 1);
    assert.equal(at(s, IN.open).candidates, 1);
    assert.equal(at(s, IN.solid).candidates, 1);
  });

  it('skips an INAMBIENTCUBE light only where the leaf is lit', async () => {
    const { sidecar: s } = await sidecarWith([light({ origin: [30, 0, 8], flags: 1, style: 5 })]);
    for (const [where, expected] of [['indoor', 0], ['sky', 0], ['sky2d', 0], ['open', 1], ['solid', 1]]) {
      const out = at(s, IN[where]);
      assert.equal(out.candidates, expected, where);
      // Skipped before it is considered: its style is not touched either.
      assert.equal(out.styleMask[0], expected ? 1 << 5 : 0, where);
    }
  });

  it('a style at value 0 removes its light (its style still marked), and switching it on adds it', async () => {
    const styles = [{ style: 32, pattern: 'm', startsOn: false, targetnames: ['lamp'] }];
    const { sidecar: s } = await sidecarWith([light({ origin: [26, 0, 0], style: 32, cluster: 1 })], { lightStyles: styles });
    let out = at(s, IN.indoor);
    assert.equal(s.lightStyles.values[32], 0);
    assert.equal(out.candidates, 0);
    assert.deepEqual(Array.from(out.styleMask), [0, 1]);
    s.lightStyles.setOn('lamp', true);
    out = at(s, IN.indoor);
    assert.equal(out.count, 1);
    s.lightStyles.setValue(32, 0.5);
    out = at(s, IN.indoor);
    assert.deepEqual(Array.from(out.color.subarray(0, 3)), [0.5, 0.5, 0.5]);
    const k = 0.5 * (1 / 100);
    assert.equal(out.score[0], 0.299 * (1 * k) + 0.587 * (1 * k) + 0.114 * (1 * k));
  });

  it('five candidates: four local lights, the fifth folded into the cube on the faces it faces', async () => {
    const p = IN.indoor;
    const near = (dx, dy, dz, fields = {}) => light({ origin: [p[0] + dx, p[1] + dy, p[2] + dz], cluster: 1, ...fields });
    const lights = [
      near(0, 0, 10), // 0: 1/100
      near(0, 0, -20), // 1: 1/400
      near(-30, 40, 0, { intensity: [2, 4, 8] }), // 2: the dimmest (at d = 50: 1/2500, luminance ~3.4)
      near(0, 15, 0), // 3: 1/225
      near(12, 0, 0), // 4: 1/144
    ];
    const { sidecar: s } = await sidecarWith(lights);
    const out = at(s, p);
    assert.equal(out.candidates, 5);
    assert.equal(out.count, 4);
    assert.equal(out.folded, 1);
    assert.deepEqual(Array.from(out.index), [0, 4, 3, 1]);
    // Light 2 is at D = (-30, 40, 0) / 50: faces -X (t = 0.6) and +Y (t = 0.8) only.
    const k = 1 / 2500;
    const c = [2 * k, 4 * k, 8 * k];
    const expected = Array.from(out.ambientCube);
    for (let ch = 0; ch < 3; ch++) {
      expected[3 + ch] = f32(out.ambientCube[3 + ch] + c[ch] * -(-30 / 50));
      expected[6 + ch] = f32(out.ambientCube[6 + ch] + c[ch] * (40 / 50));
    }
    assert.deepEqual(bits(out.cube), bits(expected));
    assert.notDeepEqual(bits(out.cube), bits(out.ambientCube));
  });

  it('ranks equal scores by lower light index', async () => {
    const p = IN.indoor;
    const ring = [[10, 0, 0], [-10, 0, 0], [0, 10, 0], [0, -10, 0], [0, 0, 10], [0, 0, -10]];
    const { sidecar: s } = await sidecarWith(ring.map(([dx, dy, dz]) => light({ origin: [p[0] + dx, p[1] + dy, p[2] + dz], cluster: 1 })));
    const out = at(s, p);
    assert.deepEqual(Array.from(out.index), [0, 1, 2, 3]);
    assert.equal(out.score[0], out.score[3]);
    assert.equal(out.folded, 2);
    // Lights 4 (+Z) and 5 (-Z) folded: +Z and -Z faces gain 1/100 each.
    for (let ch = 0; ch < 3; ch++) {
      assert.equal(out.cube[12 + ch], f32(out.ambientCube[12 + ch] + 0.01 * 1));
      assert.equal(out.cube[15 + ch], f32(out.ambientCube[15 + ch] + 0.01 * 1));
      assert.equal(out.cube[ch], out.ambientCube[ch]);
    }
  });

  it('cuts a light beyond its radius (not at it), and skips one exactly at the point', async () => {
    const p = IN.indoor;
    const { sidecar: s } = await sidecarWith([
      light({ origin: [p[0] + 20, p[1], p[2]], radius: 20, cluster: 1 }), // d == radius: kept
      light({ origin: [p[0], p[1] + 30, p[2]], radius: 20, cluster: 1 }), // d > radius: cut
      light({ origin: [...p], style: 7, cluster: 1 }), // d2 == 0: skipped, style still touched
    ]);
    const out = at(s, p);
    assert.deepEqual(Array.from(out.index), [0, -1, -1, -1]);
    assert.equal(out.candidates, 1);
    assert.equal(out.styleMask[0], 1 << 7);
    assert.equal(out.attenuation[3], 20);
  });

  it('marks every touched non-zero style in styleMask', async () => {
    const { sidecar: s } = await sidecarWith([0, 5, 31, 32, 40, 63].map((style, i) => light({ origin: [i, 100, 100], style })));
    const out = at(s, IN.open);
    assert.deepEqual(Array.from(out.styleMask), [((1 << 5) | (1 << 31)) >>> 0, ((1 << 0) | (1 << 8) | (1 << 31)) >>> 0]);
    assert.equal(out.candidates, 5, 'style 63 is off (a) by default; style 5 starts at j');
  });

  it('a 1.0 sidecar: no lights, cube = ambientCube', async () => {
    const old = await buildSidecar();
    const s = parseSidecar(old.manifest, old.stored);
    const out = new LightingResult();
    out.index.fill(7);
    out.cube.fill(9);
    for (const p of [[10, 20, 0], [10, 0, 0], [-10, 0, 0], [-10, 0, -20]]) {
      assert.equal(s.computeLighting(p[0], p[1], p[2], out), out);
      const ref = referenceLookup(TREE, ...p);
      assert.equal(out.leaf, ref.leaf);
      assert.equal(out.lit, ref.lit);
      assert.deepEqual(bits(out.ambientCube), bits(ref.cube));
      assert.deepEqual(bits(out.cube), bits(ref.cube));
      assert.equal(out.count, 0);
      assert.equal(out.candidates, 0);
      assert.deepEqual(Array.from(out.index), [-1, -1, -1, -1]);
      assert.deepEqual(Array.from(out.styleMask), [0, 0]);
    }
  });

  it('NaN and infinite positions: unlit, zero cubes, no lights (the sun neither)', async () => {
    const { sidecar: s } = await sidecarWith([light({ type: 'sky' }), light({ origin: [0, 0, 0] })]);
    for (const p of [[NaN, 0, 0], [16, Infinity, 0], [-Infinity, 0, 0], [0, 0, NaN]]) {
      const out = at(s, p);
      assert.equal(out.lit, false);
      assert.equal(out.count, 0);
      assert.ok(out.cube.every((v) => v === 0) && out.ambientCube.every((v) => v === 0));
    }
  });

  it('refuses an output that is not a LightingResult', async () => {
    const { sidecar: s } = await sidecarWith([]);
    assert.throws(() => s.computeLighting(0, 0, 0, new Float32Array(18)), (e) => e instanceof TypeError && /^AmbientSidecar: /.test(e.message));
    assert.throws(() => s.computeLighting(0, 0, 0), TypeError);
  });

  it('LightingResult: preallocated fields of the documented sizes', () => {
    const r = new LightingResult();
    const sizes = { ambientCube: [Float32Array, 18], cube: [Float32Array, 18], index: [Int32Array, 4], type: [Int32Array, 4],
      position: [Float32Array, 12], direction: [Float32Array, 12], color: [Float32Array, 12], attenuation: [Float32Array, 16],
      cone: [Float32Array, 12], score: [Float64Array, 4], styleMask: [Uint32Array, 2] };
    for (const [key, [Type, n]] of Object.entries(sizes)) {
      assert.ok(r[key] instanceof Type, key);
      assert.equal(r[key].length, n, key);
    }
    assert.deepEqual([r.leaf, r.lit, r.count, r.folded, r.candidates], [-1, false, 0, 0, 0]);
    assert.deepEqual(Array.from(r.index), [-1, -1, -1, -1]);
  });
});

describe('computeLighting against the literal spec', () => {
  it('matches bit for bit on random lights of every kind (LIGHT_TREE, 30 lights, styles)', async () => {
    const styles = [
      { style: 32, pattern: 'abcz', startsOn: true, targetnames: ['a'] },
      { style: 33, pattern: 'm', startsOn: false, targetnames: ['b'] },
      { style: 40, pattern: 'zzm', startsOn: true, targetnames: [] },
    ];
    let seed = 77;
    const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
    let folded = 0;
    let local = 0;
    for (const lightSeed of [1, 2, 3]) {
      const { tree, sidecar: s } = await sidecarWith(randomLights(lightSeed, 30), { lightStyles: styles });
      const out = new LightingResult();
      for (let i = 0; i < 2500; i++) {
        if (i % 500 === 0) s.lightStyles.advance(i / 37);
        const [x, y, z] = [0, 1, 2].map(() => (random() - 0.5) * 300);
        s.computeLighting(x, y, z, out);
        assertMatchesReference(out, referenceLighting(tree, x, y, z, s.lightStyles.values), `seed ${lightSeed} at ${[x, y, z]}`);
        folded += out.folded;
        local += out.count;
      }
    }
    assert.ok(folded > 10000 && local > 10000, `lights folded (${folded}) and local (${local})`);
  });

  it('matches bit for bit on random trees with random leaf clusters and flags', async () => {
    let seed = 5;
    const random = () => ((seed = (Math.imul(seed, 22695477) + 1) >>> 0) / 2 ** 32);
    for (const treeSeed of [3, 4]) {
      const base = randomTree(treeSeed);
      const clusters = 6;
      const leafVis = base.leafBounds.map(() => [Math.floor(random() * (clusters + 2)) - 1, Math.floor(random() * 8)]);
      const pvs = Array.from({ length: clusters }, (_, c) => Array.from({ length: clusters }, (_, d) => d).filter((d) => d === c || random() < 0.4));
      const tree = withLights(base, { lights: randomLights(treeSeed, 40, { clusters, extent: 4000 }), leafVis, pvs });
      const built = await buildSidecar(tree);
      const s = parseSidecar(built.manifest, built.stored);
      const out = new LightingResult();
      const sv = defaultStyleValues();
      assert.deepEqual(Array.from(s.lightStyles.values), Array.from(sv), 'the default style values');
      for (let i = 0; i < 2000; i++) {
        const b = tree.leafBounds[Math.floor(random() * tree.leafBounds.length)];
        const [x, y, z] = [0, 1, 2].map((a) => b[a] - 8 + random() * (b[a + 3] - b[a] + 16));
        s.computeLighting(x, y, z, out);
        assertMatchesReference(out, referenceLighting(tree, x, y, z, sv), `tree ${treeSeed} at ${[x, y, z]}`);
      }
    }
  });

  it('allocates nothing per call', async (t) => {
    if (typeof globalThis.gc !== 'function') {
      t.skip('run node with --expose-gc (npm test does)');
      return;
    }
    const { sidecar: s } = await sidecarWith(randomLights(9, 30));
    const out = new LightingResult();
    // Small-integer coordinates: V8 passes them unboxed, so the loop makes garbage only if computeLighting does.
    // (Fractional coordinates computed in the caller are boxed at the call site, for the 1.0 lookup as well.)
    const run = (n) => {
      let c = 0;
      for (let i = 0; i < n; i++) {
        s.computeLighting((i % 100) - 50, (i % 37) * 3 - 50, (i % 11) * 10 - 50, out);
        c += out.count + out.folded;
      }
      return c;
    };
    assert.ok(run(50_000) > 50_000, 'lights are found and folded');
    const n = 300_000;
    let collections = Infinity;
    let grown = Infinity;
    // The fewest over up to 8 runs (at least 3): on a loaded machine V8's background compiler may leave the first
    // runs in baseline code, which boxes doubles; a real per-call allocation shows in every run.
    for (let k = 0; k < 8 && (k < 3 || collections > 1 || grown >= 128 << 10); k++) {
      collections = Math.min(collections, await countGarbageCollections(() => run(n)));
      globalThis.gc();
      const before = process.memoryUsage().heapUsed;
      run(20_000);
      grown = Math.min(grown, process.memoryUsage().heapUsed - before);
    }
    t.diagnostic(`computeLighting: ${collections} collections over ${n} calls, heap +${grown} bytes over 20000`);
    // One small array per call would cause about 30 collections over 300k calls and ~500 kB over 20k (one boxed
    // double, 16 bytes, 320 kB); a few kB is V8's own (code, feedback).
    assert.ok(collections <= 1, `${collections} garbage collections over ${n} calls`);
    assert.ok(grown < 128 << 10, `heap grew by ${grown} bytes over 20000 calls`);
  });
});

/** How many garbage collections happen while `f` runs (synchronously). */
async function countGarbageCollections(f) {
  const { PerformanceObserver } = await import('node:perf_hooks');
  let count = 0;
  let counting = false;
  const observer = new PerformanceObserver((list) => {
    if (counting) count += list.getEntries().length;
  });
  observer.observe({ entryTypes: ['gc'] });
  globalThis.gc();
  await new Promise((r) => setTimeout(r, 20));
  counting = true;
  f();
  await new Promise((r) => setTimeout(r, 20));
  counting = false;
  observer.disconnect();
  return count;
}

describe('the lighting constants', () => {
  it('keep their values, taken from the format declaration (FORMAT.constants in format.js)', () => {
    const literal = {
      LIGHT_SURFACE: 0,
      LIGHT_POINT: 1,
      LIGHT_SPOT: 2,
      LIGHT_SKY: 3,
      MAX_LOCAL_LIGHTS: 4,
      LIGHT_STYLE_COUNT: 64,
      LIGHT_STYLE_RATE: 10,
      LIGHT_FLAG_IN_AMBIENT_CUBE: 0x1,
      LEAF_FLAGS_SKY: 0x1,
      LEAF_FLAGS_RADIAL: 0x2,
      LEAF_FLAGS_SKY2D: 0x4,
    };
    for (const [name, value] of Object.entries(literal)) assert.equal(lighting[name], value, name);
    // Source SDK 2013 world.cpp, CWorld::Precache; 63 is the testing style ('a').
    assert.deepEqual(BUILTIN_LIGHT_STYLES, {
      0: 'm',
      1: 'mmnmmommommnonmmonqnmmo',
      2: 'abcdefghijklmnopqrstuvwxyzyxwvutsrqponmlkjihgfedcba',
      3: 'mmmmmaaaaammmmmaaaaaabcdefgabcdefg',
      4: 'mamamamamama',
      5: 'jklmnopqrstuvwxyzyxwvutsrqponmlkj',
      6: 'nmonqnmomnmomomno',
      7: 'mmmaaaabcdefgmmmmaaaammmaamm',
      8: 'mmmaaammmaaammmabcdefaaaammmmabcdefmmmaaaa',
      9: 'aaaaaaaazzzzzzzz',
      10: 'mmamammmmammamamaaamammma',
      11: 'abcdefghijklmnopqrrqponmlkjihgfedcba',
      12: 'mmnnmmnnnmmnn',
      63: 'a',
    });
    assert.ok(Object.isFrozen(BUILTIN_LIGHT_STYLES));
    const c = FORMAT.constants;
    assert.deepEqual(
      [lighting.LIGHT_SURFACE, lighting.LIGHT_POINT, lighting.LIGHT_SPOT, lighting.LIGHT_SKY],
      [c.lightTypes.surface, c.lightTypes.point, c.lightTypes.spot, c.lightTypes.sky],
    );
    assert.deepEqual([lighting.LEAF_FLAGS_SKY, lighting.LEAF_FLAGS_RADIAL, lighting.LEAF_FLAGS_SKY2D],
      [c.leafFlags.sky, c.leafFlags.radial, c.leafFlags.sky2d]);
    assert.equal(lighting.LIGHT_FLAG_IN_AMBIENT_CUBE, c.lightFlags.inAmbientCube);
    assert.equal(lighting.LIGHT_STYLE_COUNT, c.lightStyleCount);
    assert.equal(lighting.LIGHT_STYLE_RATE, c.lightStyleRate);
    assert.deepEqual(c.builtinPatterns.map((_, s) => BUILTIN_LIGHT_STYLES[s]), c.builtinPatterns);
    assert.equal(BUILTIN_LIGHT_STYLES[c.testingStyle], 'a');
  });
});

describe('LightStyles', () => {
  const MANIFEST_STYLES = [
    { style: 5, pattern: 'ab', startsOn: true, targetnames: [] }, // a built-in style the map overrides
    { style: 32, pattern: 'abc', startsOn: true, targetnames: ['lamp', 'hall'] },
    { style: 33, pattern: 'z', startsOn: false, targetnames: ['lamp'] },
    { style: 34, pattern: 'mmaz', startsOn: false, targetnames: ['cellar'] },
  ];

  it('starts from the manifest (startsOn false: 0), the built-ins and the defaults', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    const v = st.values;
    assert.ok(v instanceof Float64Array && v.length === 64);
    assert.equal(v[0], 1, 'style 0');
    assert.equal(v[5], 0, 'the manifest pattern ab, at a');
    assert.equal(v[32], 0, 'abc at a');
    assert.equal(v[33], 0, 'starts off');
    assert.equal(v[34], 0);
    assert.equal(v[2], 0, 'built-in 2 starts at a');
    assert.equal(v[6], (13 * 22) / 264, 'built-in 6 starts at n');
    assert.equal(v[12], 1, 'built-in 12 starts at m');
    assert.equal(v[13], 1);
    assert.equal(v[62], 1);
    assert.equal(v[63], 0, 'style 63 is a');
    assert.deepEqual(Array.from(new LightStyles().values), Array.from(defaultStyleValues()));
    assert.equal(st.version, 0);
    assert.deepEqual(Array.from(st.changedAt), new Array(64).fill(0));
    assert.equal(st.styles.length, 4);
    assert.ok(Object.isFrozen(st.styles) && Object.isFrozen(st.styles[1].targetnames));
    assert.equal(BUILTIN_LIGHT_STYLES[10], 'mmamammmmammamamaaamammma');
  });

  it('values are (c - a) * 22 / 264 in float64', () => {
    assert.equal(lightStyleValue('a'), 0);
    assert.equal(lightStyleValue('m'), 1);
    assert.equal(lightStyleValue('z'), 550 / 264);
    assert.equal(lightStyleValue('b'), 22 / 264);
    for (const bad of ['A', '', 'ab', '{', 7]) assert.throws(() => lightStyleValue(bad), STYLE_ERR(/character/));
  });

  it('advances at 10 characters a second, wrapping, from time 0 (and back)', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    const seen = [];
    for (const t of [0, 0.05, 0.1, 0.25, 0.3, 0.55, 10.05, 0]) {
      st.advance(t);
      seen.push([st.values[32], st.values[5], st.values[2]]);
    }
    const [a, b, c] = [0, 22 / 264, 44 / 264];
    assert.deepEqual(seen.map((x) => x[0]), [a, a, b, c, a, c, b, a], 'abc: frame = floor(t * 10) mod 3');
    assert.deepEqual(seen.map((x) => x[1]), [a, a, b, a, b, b, a, a], 'ab (the manifest overrides built-in 5)');
    // Built-in 2 (51 characters): frames 0, 0, 1, 2, 3, 5, 100 -> 49 ('b'), 0.
    assert.deepEqual(seen.map((x) => x[2]), [a, a, b, c, (3 * 22) / 264, (5 * 22) / 264, b, a], 'built-in 2');
    assert.equal(st.time, 0);
    assert.equal(st.values[33], 0, 'an off style does not animate');
    assert.throws(() => st.advance(NaN), STYLE_ERR(/finite time/));
    assert.throws(() => st.advance('1'), STYLE_ERR(/finite time/));
  });

  it('setPattern restarts from the current time; setValue holds a value', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    st.advance(1.04);
    assert.equal(st.setPattern(40, 'az'), true, 'm -> a');
    assert.equal(st.values[40], 0);
    st.advance(1.1);
    assert.equal(st.values[40], 0, 'frame floor(0.06 * 10) = 0');
    st.advance(1.15);
    assert.equal(st.values[40], 550 / 264);
    assert.equal(st.patternOf(40), 'az');
    assert.equal(st.setValue(40, 0.25), true);
    assert.equal(st.patternOf(40), null);
    st.advance(7.3);
    assert.equal(st.values[40], 0.25, 'not animated');
    assert.equal(st.setValue(40, 0.25), false, 'no change');
    assert.equal(st.setValue(0, 0), true, 'style 0 too');
    assert.equal(st.values[0], 0);
  });

  it('setOn by style or targetname: the default pattern, or a', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    assert.deepEqual(st.stylesOf('lamp'), [32, 33]);
    assert.deepEqual(st.stylesOf('nobody'), []);
    assert.equal(st.setOn('lamp', true), true);
    assert.equal(st.values[33], 550 / 264, 'z');
    assert.equal(st.patternOf(32), 'abc');
    assert.equal(st.setOn('hall', false), false, '32 was already at a');
    assert.equal(st.patternOf(32), 'a');
    st.advance(0.2);
    assert.equal(st.values[32], 0, 'off does not animate');
    assert.equal(st.setOn(34, true), true, 'mmaz from now: m');
    assert.equal(st.values[34], 1);
    assert.equal(st.setOn(3, false), true, 'a built-in style');
    assert.equal(st.setOn(3, true), true, 'back to its built-in pattern (starts at m)');
    assert.equal(st.patternOf(3), BUILTIN_LIGHT_STYLES[3]);
    assert.equal(st.setOn(50, false), true);
    assert.equal(st.setOn(50, true), true, 'm');
    assert.equal(st.values[50], 1);
    assert.throws(() => st.setOn('nobody', true), STYLE_ERR(/no light style has the targetname "nobody"/));
    assert.throws(() => st.setOn(32, 1), STYLE_ERR(/true or false/));
  });

  it('version counts the changing calls; changedAt records each style\'s', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    assert.equal(st.advance(0.05), false);
    assert.equal(st.version, 0);
    assert.equal(st.advance(0.1), true, 'abc -> b, ab -> b, built-ins move');
    assert.equal(st.version, 1);
    assert.equal(st.changedAt[32], 1);
    assert.equal(st.changedAt[5], 1);
    assert.equal(st.changedAt[33], 0);
    assert.equal(st.changedAt[40], 0);
    st.setOn('lamp', true); // 33: a -> z; 32 restarts at a (it was b): both change, one version
    assert.equal(st.version, 2);
    assert.equal(st.changedAt[33], 2);
    assert.equal(st.changedAt[32], 2);
    st.setValue(40, 1); // unchanged
    assert.equal(st.version, 2);
    assert.equal(st.changedAt[40], 0);
    st.setValue(40, 3);
    assert.equal(st.version, 3);
    assert.equal(st.changedAt[40], 3);
    assert.equal(st.changedAt[32], 2);
  });

  it('refuses bad arguments with "LightStyles: " errors', () => {
    const st = new LightStyles(MANIFEST_STYLES);
    for (const style of [64, -1, 1.5, '3', NaN, null]) {
      assert.throws(() => st.setPattern(style, 'a'), STYLE_ERR(/a style is an integer in 0\.\.63/));
      assert.throws(() => st.setValue(style, 1), STYLE_ERR(/0\.\.63/));
    }
    for (const pattern of ['', 'A', 'ab1', 'm ', 5, null]) {
      assert.throws(() => st.setPattern(1, pattern), STYLE_ERR(/non-empty string of 'a'\.\.'z'/));
    }
    for (const value of [NaN, -1, Infinity, '1', -0.001]) {
      assert.throws(() => st.setValue(1, value), STYLE_ERR(/finite number >= 0/));
    }
    assert.throws(() => st.setOn(64, true), STYLE_ERR(/0\.\.63/));
    assert.throws(() => new LightStyles([{ style: 0, pattern: 'm', startsOn: true, targetnames: [] }]), STYLE_ERR(/style must be an integer in 1\.\.63/));
    assert.throws(() => new LightStyles('m'), STYLE_ERR(/must be an array/));
    assert.equal(st.version, 0, 'nothing changed');
  });

  it('drives a sidecar: re-light when a touched style changed after the entity\'s version', async () => {
    const styles = [{ style: 32, pattern: 'mz', startsOn: true, targetnames: ['lamp'] }];
    const { sidecar: s } = await sidecarWith([light({ origin: [26, 0, 0], style: 32, cluster: 1 }), light({ origin: [0, 0, 100], cluster: 1 })], { lightStyles: styles });
    const out = new LightingResult();
    s.computeLighting(...IN.indoor, out);
    const litAt = s.lightStyles.version;
    const stale = () => {
      for (let st = 1; st < 64; st++) {
        if ((out.styleMask[st >> 5] >>> (st & 31)) & 1 && s.lightStyles.changedAt[st] > litAt) return true;
      }
      return false;
    };
    assert.equal(stale(), false);
    s.lightStyles.setValue(33, 2);
    assert.equal(stale(), false, 'an unrelated style');
    s.lightStyles.advance(0.1);
    assert.equal(stale(), true);
    const before = out.score[0];
    s.computeLighting(...IN.indoor, out);
    assert.ok(out.score[0] > before);
  });
});

describe('AmbientSidecar constructor', () => {
  it('builds the lights from an uncompressed buffer as parseSidecar does', async () => {
    const { built } = await sidecarWith(randomLights(11, 4));
    const s = new AmbientSidecar(built.manifest, built.raw);
    assert.equal(s.lightCount, 4);
    assert.equal(at(s, IN.open).leaf, 4);
    assert.ok(LIGHT_TREE.nodes.length === s.counts.nodes);
  });
});

describe('WorldLights: exact culling by leaf bounds', () => {
  // One leaf, the box 0..64 on every axis, in cluster 0; lights that reach it exactly at its +x face, miss it by one
  // ulp of the radius, or have it behind their plane.
  const radiusUnder = 100 - 2 ** -17; // the float32 just under 100 (its ulp in [64, 128) is 2^-17)
  const params = [
    // origin, intensity, normal, stopdot, stopdot2, exponent, radius, constant, linear, quadratic
    [164, 32, 32, 50, 50, 50, 0, 0, 1, 0.9, 0, 1, 100, 0, 0, 1], // reaches (64, 32, 32) at d = radius: kept
    [164, 32, 32, 50, 50, 50, 0, 0, 1, 0.9, 0, 1, radiusUnder, 0, 0, 1], // farther than its radius everywhere
    [32, 32, 70, 50, 50, 50, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1], // a surface facing up, the box below it: behind
    [32, 32, 70, 50, 50, 50, 0, 0, -1, 0, 0, 1, 0, 0, 0, 1], // facing down: kept
    [32, 32, 70, 50, 50, 50, 0, 0, 1, 0.9, 0.5, 1, 0, 0, 0, 1], // a narrow spot facing up: behind
  ];
  const types = [lighting.LIGHT_POINT, lighting.LIGHT_POINT, lighting.LIGHT_SURFACE, lighting.LIGHT_SURFACE, lighting.LIGHT_SPOT];
  const arrays = {
    leafVis: new Int16Array([0, 0]),
    lightParams: new Float32Array(params.flat()),
    lightInfo: new Int32Array(types.flatMap((t, j) => [t, j === 3 ? 5 : 0, 0])),
    clusterLights: new Int32Array([0, 5, 0, 5]),
    visibleLights: new Uint16Array([0, 1, 2, 3, 4]),
  };
  const counts = { leafs: 1, lights: 5, clusters: 1, visibleLights: 5 };
  const culled = new WorldLights({ ...arrays, leafBounds: new Int16Array([0, 0, 0, 64, 64, 64]) }, counts);
  const full = new WorldLights(arrays, counts);
  const sv = new LightStyles().values;
  const points = [[64, 32, 32], [0, 0, 0], [64, 64, 64], [10, 20, 30], [63.5, 1, 2], [65, 32, 32], [-1, 5, 5], [32, 32, 200]];

  it('gives every field of the full lists, bit for bit, inside and outside the box', () => {
    for (const [x, y, z] of points) {
      for (const leafLit of [false, true]) {
        const a = new LightingResult();
        const b = new LightingResult();
        a.ambientCube.fill(0.25);
        b.ambientCube.fill(0.25);
        culled.evaluate(0, leafLit, x, y, z, sv, a);
        full.evaluate(0, leafLit, x, y, z, sv, b);
        assert.deepEqual({ ...a }, { ...b }, `at ${x}, ${y}, ${z}`);
      }
    }
  });

  it('keeps the light that reaches the box exactly at its radius, and the style mask of every gated light', () => {
    const a = new LightingResult();
    culled.evaluate(0, false, 64, 32, 32, sv, a);
    assert.ok([...a.index].includes(0), 'light 0 at d = radius is a candidate');
    assert.ok(![...a.index].includes(1) && ![...a.index].includes(2) && ![...a.index].includes(4));
    assert.equal(a.styleMask[0], 1 << 5, 'style 5 of light 3');
  });
});

// ----------------------------------------------------------------------------------------------------------------
// The light loop's exact shortcuts at their edges: the cone cut (a spot's stopdot2, a surface's 0.01) tested
// before the divisions, and the quadratic-only distance term (constant and linear 0 or -0).

describe('computeLighting at the edges of its exact shortcuts', () => {
  /** Points at angle phi from a light's axis (its normal, reversed for the side it lights), radius r. */
  function around(origin, normal, phi, r) {
    const stored = normal.map(Math.fround); // the sidecar's float32 normal: the cosine is the stored one's
    const len = Math.hypot(...stored);
    const n = stored.map((c) => c / len);
    const t = [n[1], -n[0], 0].map((c) => c / Math.hypot(n[0], n[1])); // perpendicular to n
    // D = (origin - P) / d is the light seen from P; dot = -(D . n) = cos(phi) at P = origin + r (cos phi n + sin phi t).
    return [0, 1, 2].map((a) => origin[a] + r * (Math.cos(phi) * n[a] + Math.sin(phi) * t[a]));
  }

  it('matches the literal spec bit for bit where the cosine is within 1e-15..1e-6 of the cut', async () => {
    const origin = [40, 3.25, 1.5];
    const normal = [0.8, 0.35, -0.3]; // not unit: the cut's margin scales with |nx| + |ny| + |nz|
    const len = Math.hypot(...normal.map(Math.fround));
    const quadraticOnly = [
      light({ type: 'point', origin: [44, 3, 1], constant: -0, linear: -0, quadratic: 0.5 }),
      light({ type: 'point', origin: [44, 5, 2], constant: 0, linear: 0, quadratic: -0 }), // den = -0: never lit
    ];
    const cases = [
      [light({ type: 'spot', origin, normal, stopdot: 0.95, stopdot2: 0.7, quadratic: 0.01 }), 0.7],
      [light({ type: 'spot', origin, normal, stopdot: 0.5, stopdot2: -0.25, exponent: 2, constant: 1, linear: 0.1 }), -0.25],
      [light({ type: 'surface', origin, normal, intensity: [30, 20, 10] }), 0.01],
    ];
    for (const [cutLight, cut] of cases) {
      const { tree, sidecar: s } = await sidecarWith([cutLight, ...quadraticOnly]);
      const sv = s.lightStyles.values;
      const out = new LightingResult();
      const sides = { lit: 0, cut: 0 };
      for (const delta of [0, 1e-15, -1e-15, 1e-13, -1e-13, 1e-10, -1e-10, 1e-8, -1e-8, 1e-6, -1e-6]) {
        const phi = Math.acos(Math.fround(cut) / len) + delta;
        for (const r of [0.5, 3, 17.25, 60]) {
          const [x, y, z] = around(origin, normal, phi, r);
          s.computeLighting(x, y, z, out);
          assertMatchesReference(out, referenceLighting(tree, x, y, z, sv), `cut ${cut}, delta ${delta}, r ${r}`);
          if ([...out.index].includes(0)) sides.lit++;
          else sides.cut++;
          assert.ok(![...out.index].includes(2), 'a zero denominator is no candidate');
        }
      }
      assert.ok(sides.lit >= 8 && sides.cut >= 8, `cut ${cut}: points on both sides (${JSON.stringify(sides)})`);
    }
  });
});

// ----------------------------------------------------------------------------------------------------------------
// The shared maps (../shared/maps, or LEAFCUBE_SHARED_MAPS), built by the Python pipeline (.venv/bin/leafcube):
// computeLighting is the literal spec (fixture.mjs referenceLighting, which shares no code with the client) bit
// for bit, every field, at points uniform over the map, inside random leaf boxes and at box corners.

describe('computeLighting on the shared maps, against the literal spec', () => {
  const POINTS = 1500;
  const shared = useSharedSidecars('leafcube-lighting-maps-');

  /** The sidecar's arrays as the fixture's Tree (rows of plain numbers), for referenceLighting. */
  function treeOf(sc) {
    const rows = (a, w) => Array.from({ length: a.length / w }, (_, i) => Array.from(a.subarray(w * i, w * i + w)));
    const a = sc.arrays;
    return {
      planes: rows(a.planes, 4), nodes: rows(a.nodes, 3), leafBounds: rows(a.leafBounds, 6),
      leafAmbient: rows(a.leafAmbient, 3), samplePositions: rows(a.samplePositions, 3),
      sampleColors: rows(a.sampleColors, 18).map((r) => rows(Uint8Array.from(r), 3)),
      sampleExponents: rows(a.sampleExponents, 6), leafVis: rows(a.leafVis, 2), lightParams: rows(a.lightParams, 16),
      lightInfo: rows(a.lightInfo, 3), clusterLights: rows(a.clusterLights, 2), visibleLights: Array.from(a.visibleLights),
    };
  }

  it('matches bit for bit on every shared map, with the default and with animated styles', async (t) => {
    if (shared.skipReason !== null) return t.skip(shared.skipReason);
    assert.ok(shared.maps.length >= 10, `${shared.maps.length} maps`);
    const { loadSidecar } = await import('../src/node.js');
    let seed = 11;
    const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
    const totals = { candidates: 0, folded: 0, maps: 0 };
    for (const map of shared.maps) {
      const s = await loadSidecar(path.join(shared.dir, map.replace(/\.bsp$/, '')));
      if (!s.hasLights) continue;
      const tree = treeOf(s);
      const b = tree.leafBounds;
      const lo = [0, 1, 2].map((i) => Math.min(...b.map((r) => r[i])));
      const hi = [0, 1, 2].map((i) => Math.max(...b.map((r) => r[i + 3])));
      const out = new LightingResult();
      for (let i = 0; i < POINTS; i++) {
        if (i === POINTS / 2) s.lightStyles.advance(3.45); // the animated styles move on (and some go off)
        let p;
        const box = b[Math.floor(random() * b.length)];
        if (i % 3 === 0) p = [0, 1, 2].map((a) => lo[a] + random() * (hi[a] - lo[a])); // uniform
        else if (i % 3 === 1) p = [0, 1, 2].map((a) => box[a] + random() * (box[a + 3] - box[a])); // inside a box
        else p = [0, 1, 2].map((a) => box[random() < 0.5 ? a : a + 3]); // a corner of a box
        const [x, y, z] = p;
        s.computeLighting(x, y, z, out);
        assertMatchesReference(out, referenceLighting(tree, x, y, z, s.lightStyles.values), `${map} at ${p}`);
        totals.candidates += out.candidates;
        totals.folded += out.folded;
      }
      totals.maps++;
    }
    assert.ok(totals.maps >= 10 && totals.folded > 10000, `maps with lights, folded lights: ${JSON.stringify(totals)}`);
  });
});
