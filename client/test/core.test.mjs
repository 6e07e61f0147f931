import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { decompress } from 'fzstd';

import {
  AmbientSidecar,
  FORMAT,
  FORMAT_VERSION,
  LightingResult,
  SIDECAR_ERROR_CODES,
  SidecarError,
  createDecompressionStreamZstdDecoder,
  fzstdDecoder,
  isDecompressionStreamZstdSupported,
  isSidecarLayout,
  parseLayout,
  parseManifest,
  parseSidecar,
  parseSidecarAsync,
  sha256Hex,
} from '../src/core.js';
import { CONTENTS_SOLID } from '../src/lookup.js';
import {
  DECODED,
  NO_AMBIENT_TREE,
  TREE,
  buildSidecar,
  clone,
  lightTree,
  randomLights,
  randomTree,
  rawZstdFrame,
  referenceLookup,
  sha256,
  withLights,
} from './fixture.mjs';

const good = await buildSidecar();
const goodZstd = await buildSidecar(TREE, { compression: 'zstd' });

/** Parses the good fixture with a modified manifest. */
function withManifest(edit, source = good) {
  const m = clone(source.manifest);
  edit(m);
  return () => parseSidecar(m, source.stored);
}

/** Builds a fixture from a modified copy of TREE. */
async function withTree(edit) {
  const tree = clone(TREE);
  edit(tree);
  const s = await buildSidecar(tree);
  return () => parseSidecar(s.manifest, s.stored);
}

/** A SidecarError (of `code`, when given) whose message matches. */
const ERR = (re, code) => (e) => e instanceof SidecarError && e.message.startsWith('AmbientSidecar: ') && re.test(e.message) &&
  (code === undefined || e.code === code);

/** Bits of a float32, to compare results exactly (distinguishes -0 and every NaN payload). */
function bits(cube) {
  return Array.from(new Uint32Array(Float32Array.from(cube).buffer));
}

describe('parseSidecar: format and version', () => {
  it('parses the fixture into zero-copy views', () => {
    const s = parseSidecar(good.manifest, good.stored);
    assert.ok(s instanceof AmbientSidecar);
    assert.deepEqual({ ...s.counts }, {
      planes: 3, nodes: 3, leafs: 4, samples: 3, lights: 0, clusters: 0, visibleLights: 0,
      staticProps: 0, bakedMeshes: 0, bakedVertices: 0,
    });
    assert.equal(s.lightCount, 0);
    assert.equal(s.hasLights, false);
    assert.equal(s.formatVersion, '1.0');
    assert.equal(s.hasAmbient, true);
    assert.equal(s.lit, true);
    assert.equal(s.manifestSha256, null);
    assert.ok(s.arrays.planes instanceof Float32Array);
    assert.equal(s.arrays.planes.buffer, good.stored.buffer, 'the views share the caller buffer');
    assert.deepEqual(Array.from(s.arrays.nodes), TREE.nodes.flat());
    assert.deepEqual(Array.from(s.arrays.sampleExponents), TREE.sampleExponents.flat());
    assert.equal(s.arrays.sampleColors.length, 54);
    assert.ok(Object.isFrozen(s.arrays));
  });

  it('accepts the manifest as text, bytes or ArrayBuffer, and the buffer as ArrayBuffer', () => {
    for (const m of [good.manifestText, good.manifestBytes, good.manifestBytes.buffer]) {
      const s = parseSidecar(m, good.stored.buffer);
      assert.equal(s.findLeaf(1, 20, 0), 1);
    }
  });

  it('accepts any 1.x version and refuses other majors', () => {
    assert.equal(withManifest((m) => (m.formatVersion = '1.0'))().formatVersion, '1.0');
    // From 1.1 on the light arrays and counts are required.
    assert.throws(withManifest((m) => (m.formatVersion = '1.1')), ERR(/counts\.lights must be a non-negative integer/));
    assert.throws(withManifest((m) => (m.formatVersion = '1.42')), ERR(/counts\.lights/));
    assert.throws(withManifest((m) => (m.formatVersion = '2.0')), ERR(/version 2\.0 is not supported.*1\.x/));
    assert.throws(withManifest((m) => (m.formatVersion = '0.9')), ERR(/version 0\.9 is not supported/));
    assert.throws(withManifest((m) => (m.formatVersion = 1)), ERR(/not "MAJOR\.MINOR"/));
    assert.throws(withManifest((m) => (m.formatVersion = '1')), ERR(/not "MAJOR\.MINOR"/));
    assert.throws(withManifest((m) => delete m.formatVersion), ERR(/formatVersion undefined/));
    assert.equal(FORMAT_VERSION, '1.3');
  });

  it('checks format and version before anything else', () => {
    const bare = { format: 'leafcube.sidecar', formatVersion: '2.0' };
    assert.throws(() => parseSidecar(bare, new Uint8Array(0)), ERR(/version 2\.0 is not supported/));
    assert.throws(() => parseManifest({ format: 'gltf', counts: 'junk' }), ERR(/format is "gltf"/));
    assert.throws(() => parseManifest('{"format": "leafcube.sidecar", "formatVersion": "3.1"}'), ERR(/3\.1/));
  });

  it('refuses bad JSON, bad UTF-8 and non-objects', () => {
    assert.throws(() => parseSidecar('{"format":', good.stored), ERR(/not valid JSON/));
    assert.throws(() => parseSidecar(new Uint8Array([0x7b, 0xff, 0x7d]), good.stored), ERR(/UTF-8/));
    assert.throws(() => parseSidecar('[1, 2]', good.stored), ERR(/JSON object/));
    assert.throws(() => parseSidecar(42, good.stored), ERR(/manifest must be/));
    assert.throws(() => parseSidecar(good.manifest, 'bytes'), ERR(/buffer must be/));
  });

  it('refuses a big-endian manifest', () => {
    assert.throws(withManifest((m) => (m.byteOrder = 'big')), ERR(/byteOrder is "big"/));
  });

  it('refuses manifests that contradict the coordinates of format 1.0', () => {
    assert.throws(withManifest((m) => (m.coordinates.upAxis = '+y')), ERR(/upAxis/));
    assert.throws(withManifest((m) => m.coordinates.cubeFaceOrder.reverse()), ERR(/cubeFaceOrder/));
    assert.ok(withManifest((m) => delete m.coordinates)());
  });
});

describe('parseSidecar: sizes and layout', () => {
  it('refuses a stored buffer of the wrong length', () => {
    assert.throws(() => parseSidecar(good.manifest, good.stored.subarray(0, good.stored.length - 1)),
      ERR(/stored buffer is \d+ bytes, the manifest declares storedByteLength/));
    const longer = new Uint8Array(good.stored.length + 16);
    longer.set(good.stored);
    assert.throws(() => parseSidecar(good.manifest, longer), ERR(/storedByteLength/));
  });

  it('refuses an uncompressed buffer whose byteLength and storedByteLength differ', () => {
    assert.throws(withManifest((m) => (m.buffer.byteLength += 16)), ERR(/storedByteLength \d+ != byteLength/));
  });

  const cases = [
    ['dtype', (m) => (m.arrays.planes.dtype = 'float64'), /arrays\.planes\.dtype is "float64"/],
    ['shape', (m) => (m.arrays.nodes.shape = [3, 4]), /arrays\.nodes\.shape is \[3,4\], the counts give \[3,3\]/],
    ['counts', (m) => (m.counts.leafs = 5), /arrays\.leafBounds\.shape/],
    ['count', (m) => (m.arrays.leafAmbient.count = 11), /arrays\.leafAmbient\.count is 11/],
    ['byteLength', (m) => (m.arrays.sampleColors.byteLength = 53), /sampleColors\.byteLength is 53/],
    ['alignment', (m) => (m.arrays.samplePositions.byteOffset += 4), /not a multiple of 16/],
    ['bounds', (m) => (m.arrays.sampleExponents.byteOffset += 32), /ends past the buffer's byteLength/],
    ['overlap', (m) => (m.arrays.nodes.byteOffset = m.arrays.planes.byteOffset), /overlaps/],
    ['missing array', (m) => delete m.arrays.sampleColors, /arrays\.sampleColors is missing/],
    ['negative count', (m) => (m.counts.samples = -1), /counts\.samples must be a non-negative integer/],
    ['no nodes', (m) => (m.counts.nodes = 0), /counts\.nodes is 0/],
    ['compression', (m) => (m.buffer.compression = 'gzip'), /compression "gzip"/],
    ['hash format', (m) => (m.buffer.sha256 = 'ABC'), /buffer\.sha256 must be 64/],
    ['lighting', (m) => delete m.lighting.hasAmbient, /hasAmbient must be a boolean/],
    ['no ambient but samples', (m) => (m.lighting.hasAmbient = false), /hasAmbient is false but counts\.samples is 3/],
  ];
  for (const [name, edit, re] of cases) {
    it(`refuses a bad ${name}`, () => assert.throws(withManifest(edit), ERR(re)));
  }

  it('copies an unaligned buffer instead of failing', () => {
    const padded = new Uint8Array(good.stored.length + 3);
    padded.set(good.stored, 3);
    const s = parseSidecar(good.manifest, padded.subarray(3));
    assert.notEqual(s.arrays.planes.buffer, padded.buffer);
    assert.equal(s.findLeaf(-1, 0, 0), 3);
  });

  it('copies an unaligned Node Buffer (whose slice() is a view)', () => {
    const pooled = Buffer.alloc(good.stored.length + 5);
    pooled.set(good.stored, 5);
    const s = parseSidecar(good.manifestText, pooled.subarray(5));
    assert.equal(s.arrays.planes.byteOffset % 16, 0);
    assert.ok(!(s.bytes instanceof Buffer));
    assert.equal(s.findLeaf(10, 20, 0), 1);
  });

  it('views an aligned subarray without copying', () => {
    const padded = new Uint8Array(good.stored.length + 32);
    padded.set(good.stored, 32);
    const s = parseSidecar(good.manifest, padded.subarray(32));
    assert.equal(s.arrays.planes.buffer, padded.buffer);
    assert.equal(s.arrays.planes.byteOffset, 32);
    assert.equal(s.findLeaf(-1, 0, 0), 3);
  });
});

describe('parseSidecar: index validation', () => {
  const cases = [
    ['a plane index out of range', (t) => (t.nodes[2][0] = 3), /node 2 uses plane 3, outside \[0, 3\)/],
    ['a negative plane index', (t) => (t.nodes[0][0] = -1), /node 0 uses plane -1/],
    ['a child node out of range', (t) => (t.nodes[0][2] = 3), /node 0 child 1 is node 3, outside \[0, 3\)/],
    ['a child leaf out of range', (t) => (t.nodes[1][1] = -5), /node 1 child 0 is leaf 4, outside \[0, 4\)/],
    ['int32 min as a child', (t) => (t.nodes[1][1] = -(2 ** 31)), /is leaf 2147483647/],
    ['a cycle (a child before its parent)', (t) => (t.nodes[2][1] = 0), /node 2 child 0 is node 0, not after it/],
    ['a self-loop', (t) => (t.nodes[1][2] = 1), /node 1 child 1 is node 1, not after it/],
    ['an ambient source leaf out of range', (t) => (t.leafAmbient[2][0] = 4), /row 2 names source leaf 4/],
    ['an ambient source below -1', (t) => (t.leafAmbient[2][0] = -2), /row 2 names source leaf -2/],
    ['a sample range past S', (t) => (t.leafAmbient[3][2] = 2), /row 3 names samples 2\.\.4, outside \[0, 3\)/],
    ['a negative first sample', (t) => (t.leafAmbient[3][1] = -1), /row 3 names samples -1\.\.0/],
    ['an unlit row with samples', (t) => (t.leafAmbient[0][2] = 1), /row 0 is unlit \(source -1\) but not \(-1, 0, 0\)/],
  ];
  for (const [name, edit, re] of cases) {
    it(`refuses ${name}`, async () => assert.throws(await withTree(edit), ERR(re)));
  }

  it('refuses a source leaf with zero samples, as the Python reader does', async () => {
    assert.throws(await withTree((t) => (t.leafAmbient[3] = [3, 3, 0])), ERR(/leafAmbient row 3 names samples/));
    assert.throws(await withTree((t) => (t.leafAmbient[3] = [-1, 2, 0])), ERR(/leafAmbient row 3 is unlit/));
  });
});

describe('zstd', () => {
  it('decodes a zstd sidecar to the same arrays', () => {
    assert.equal(goodZstd.manifest.buffer.compression, 'zstd');
    assert.equal(goodZstd.manifest.buffer.uri, 'arrays.bin.zst');
    assert.notEqual(goodZstd.stored.length, good.stored.length);
    const a = parseSidecar(good.manifest, good.stored);
    const b = parseSidecar(goodZstd.manifest, goodZstd.stored);
    assert.deepEqual(b.bytes, a.bytes);
    assert.equal(b.arrays.planes.byteOffset % 16, 0);
    const ca = new Float32Array(18);
    const cb = new Float32Array(18);
    a.sampleAmbientCube(10, 0, 0, ca);
    b.sampleAmbientCube(10, 0, 0, cb);
    assert.deepEqual(bits(cb), bits(ca));
  });

  it('verifies the sha256 sums of a zstd sidecar', async () => {
    const s = await parseSidecarAsync(goodZstd.manifestBytes, goodZstd.stored, { verifySha256: true });
    assert.equal(s.findLeaf(0, 0, 0), 2);
  });

  /** A zstd sidecar whose stored file is `frame`. */
  function zstdWith(frame, byteLength = good.raw.length) {
    const m = clone(good.manifest);
    Object.assign(m.buffer, { compression: 'zstd', uri: 'arrays.bin.zst', byteLength, storedByteLength: frame.length });
    return () => parseSidecar(m, frame);
  }

  it('decodes a hand-made frame of raw blocks, with or without a content checksum', () => {
    assert.deepEqual(zstdWith(rawZstdFrame(good.raw, good.raw.length))().bytes, good.raw);
    assert.deepEqual(zstdWith(rawZstdFrame(good.raw, good.raw.length, { checksum: true }))().bytes, good.raw);
  });

  it('refuses a frame that inflates beyond the declared byteLength', () => {
    const bigger = new Uint8Array(good.raw.length + 1);
    bigger.set(good.raw);
    assert.throws(zstdWith(rawZstdFrame(bigger, good.raw.length)), ERR(/inflates beyond the declared buffer\.byteLength/));
  });

  it('refuses a frame that falls short of the declared byteLength', () => {
    const shorter = good.raw.subarray(0, good.raw.length - 16);
    assert.throws(zstdWith(rawZstdFrame(shorter, good.raw.length)), ERR(/inflated to \d+ bytes/));
  });

  it('refuses a frame whose content size differs from the manifest', () => {
    assert.throws(zstdWith(rawZstdFrame(good.raw, good.raw.length + 16)), ERR(/frame holds \d+ bytes/));
  });

  it('refuses data that is not a zstd frame, and a truncated frame', () => {
    assert.throws(zstdWith(good.stored), ERR(/does not start with a zstd frame/));
    assert.throws(zstdWith(goodZstd.stored.subarray(0, goodZstd.stored.length - 3)), ERR(/zstd decoding failed/));
    assert.throws(zstdWith(new Uint8Array([0x28, 0xb5])), ERR(/only 2 bytes/));
  });

  it('refuses a frame without a content size', () => {
    const frame = rawZstdFrame(good.raw, good.raw.length);
    const noSize = new Uint8Array([...frame.subarray(0, 4), 0x00, 0x50, ...frame.subarray(9)]);
    assert.throws(zstdWith(noSize), ERR(/does not record the content size/));
  });
});

describe('sha256', () => {
  it('computes manifestSha256 from the exact manifest bytes or text', async () => {
    const expected = sha256(good.manifestBytes);
    assert.equal((await parseSidecarAsync(good.manifestBytes, good.stored)).manifestSha256, expected);
    assert.equal((await parseSidecarAsync(good.manifestText, good.stored)).manifestSha256, expected);
    assert.equal((await parseSidecarAsync(good.manifest, good.stored)).manifestSha256, null);
    const given = 'ab'.repeat(32);
    assert.equal(parseSidecar(good.manifest, good.stored, { manifestSha256: given }).manifestSha256, given);
    assert.throws(() => parseSidecar(good.manifest, good.stored, { manifestSha256: 'xyz' }), ERR(/manifestSha256/));
    assert.equal(await sha256Hex(new Uint8Array(0)), sha256(new Uint8Array(0)));
    const shared = new Uint8Array(new SharedArrayBuffer(good.raw.length));
    shared.set(good.raw);
    assert.equal(await sha256Hex(shared), sha256(good.raw), 'shared memory is hashed through a copy');
  });

  it('verifies every sum when asked', async () => {
    const s = await parseSidecarAsync(good.manifestBytes, good.stored, { verifySha256: true });
    assert.equal(s.manifestSha256, sha256(good.manifestBytes));
  });

  it('reports which sum does not match', async () => {
    const corrupt = good.stored.slice();
    const { byteOffset } = good.manifest.arrays.sampleColors;
    corrupt[byteOffset] ^= 1;
    await assert.rejects(parseSidecarAsync(good.manifest, corrupt, { verifySha256: true }),
      ERR(/buffer\.storedSha256 mismatch/));
    const m = clone(good.manifest);
    m.buffer.storedSha256 = sha256(corrupt);
    await assert.rejects(parseSidecarAsync(m, corrupt, { verifySha256: true }), ERR(/buffer\.sha256 mismatch/));
    m.buffer.sha256 = sha256(corrupt);
    await assert.rejects(parseSidecarAsync(m, corrupt, { verifySha256: true }),
      ERR(/arrays\.sampleColors\.sha256 mismatch/));
    // Without verification a corrupt colour goes unnoticed (it breaks no index).
    assert.ok(await parseSidecarAsync(good.manifest, corrupt));
  });

  it('needs every sum to verify, and the async entry point', async () => {
    const m = clone(good.manifest);
    delete m.arrays.nodes.sha256;
    await assert.rejects(parseSidecarAsync(m, good.stored, { verifySha256: true }), ERR(/no arrays\.nodes\.sha256/));
    assert.throws(() => parseSidecar(good.manifest, good.stored, { verifySha256: true }), ERR(/use parseSidecarAsync/));
  });
});

describe('findLeaf', () => {
  const s = parseSidecar(good.manifest, good.stored);

  it('finds the leaf of interior points', () => {
    assert.equal(s.findLeaf(10, 20, 0), 1);
    assert.equal(s.findLeaf(10, 0, 0), 2);
    assert.equal(s.findLeaf(-10, 0, 0), 3);
    assert.equal(s.findLeaf(-10, 0, -20), 0);
    assert.equal(s.findLeaf(1e9, -1e9, 0), 2);
  });

  it('sends points exactly on a split plane to children[0]', () => {
    assert.equal(s.findLeaf(0, 0, 0), 2, 'x = 0 is in front of plane 0');
    assert.equal(s.findLeaf(-0, 0, 0), 2, 'so is x = -0');
    assert.equal(s.findLeaf(0, 16, 0), 1, 'y = 16 is in front of plane 1');
    assert.equal(s.findLeaf(5, 15.999999999999998, 0), 2);
    assert.equal(s.findLeaf(-5, 0, -8), 3, 'z = -8 is in front of plane 2');
    assert.equal(s.findLeaf(-5, 0, -8.000000000000002), 0);
    assert.equal(s.findLeaf(-Number.MIN_VALUE, 0, 0), 3);
  });

  it('returns leaf 0 as +0, never -0', () => {
    assert.ok(Object.is(s.findLeaf(-1, 0, -9), 0));
  });

  it('terminates on NaN and infinite positions (NaN goes to children[1])', () => {
    assert.equal(s.findLeaf(NaN, 0, 0), 0);
    assert.equal(s.findLeaf(1, NaN, 0), 0, '0 * NaN is NaN: every plane compares false');
    assert.equal(s.findLeaf(-1, 0, NaN), 0);
    assert.equal(s.findLeaf(Infinity, 0, 0), 2, '0 * Infinity is NaN at node 1');
    assert.equal(s.findLeaf(-Infinity, 0, 0), 0);
    assert.equal(s.findLeaf(1, Infinity, 0), 0);
  });
});

describe('leafContents and isSolidLeaf (format 1.2)', async () => {
  // TREE's leaves: 0 the solid error leaf, 1 empty, 2 window (0x2: not solid), 3 solid | detail (0x8000001).
  const contents = [1, 0, 2, 0x8000001];
  const noLights = withLights(TREE, { lights: [], leafVis: TREE.leafBounds.map(() => [-1, 0]) });
  const withContents = await buildSidecar({ ...noLights, leafContents: contents }, { formatVersion: '1.2' });
  const s = parseSidecar(withContents.manifest, withContents.stored);
  const old = parseSidecar(good.manifest, good.stored); // a 1.0 sidecar (as is every older one: no leafContents)

  it('gives the raw contents and solid where contents & CONTENTS_SOLID', () => {
    assert.equal(CONTENTS_SOLID, 1);
    assert.equal(AmbientSidecar.CONTENTS_SOLID, CONTENTS_SOLID);
    assert.ok(s.arrays.leafContents instanceof Int32Array);
    assert.deepEqual(Array.from(s.arrays.leafContents), contents);
    assert.deepEqual([0, 1, 2, 3].map((leaf) => s.leafContents(leaf)), contents);
    assert.deepEqual([0, 1, 2, 3].map((leaf) => s.isSolidLeaf(leaf)), [true, false, false, true]);
    assert.equal(s.isSolidLeaf(s.findLeaf(-10, 0, -20)), true, 'below the floor: leaf 0');
    assert.equal(s.isSolidLeaf(s.findLeaf(10, 20, 0)), false);
    // The leaf alone decides: a NaN position ends in leaf 0 here, which is solid.
    assert.equal(s.isSolidLeaf(s.findLeaf(NaN, 0, 0)), true);
  });

  it('reports no leaf solid in an older sidecar (contents 0: the zero fill)', () => {
    assert.equal(old.formatVersion, '1.0');
    assert.equal(old.arrays.leafContents, undefined);
    for (let leaf = 0; leaf < old.counts.leafs; leaf++) {
      assert.equal(old.leafContents(leaf), 0);
      assert.equal(old.isSolidLeaf(leaf), false);
    }
  });

  it('refuses a leaf outside [0, L)', () => {
    for (const sidecar of [s, old]) {
      for (const leaf of [-1, 4, 1.5, NaN, '1', undefined]) {
        assert.throws(() => sidecar.isSolidLeaf(/** @type {any} */ (leaf)), { name: 'RangeError', message: /AmbientSidecar: leaf .* is not in \[0, 4\)/ });
        assert.throws(() => sidecar.leafContents(/** @type {any} */ (leaf)), RangeError);
      }
    }
  });

  it('is required in a 1.2 manifest, with the shape [L]', () => {
    const missing = clone(withContents.manifest);
    delete missing.arrays.leafContents;
    assert.throws(() => parseSidecar(missing, withContents.stored), ERR(/arrays\.leafContents is missing/, 'layout'));
    const wrong = clone(withContents.manifest);
    wrong.arrays.leafContents.shape = [4, 1];
    assert.throws(() => parseSidecar(wrong, withContents.stored), ERR(/leafContents\.shape is \[4,1\], the counts give \[4\]/, 'layout'));
  });

  it('allocates nothing per call', (t) => {
    if (typeof globalThis.gc !== 'function') {
      t.skip('run node with --expose-gc (npm test does)');
      return;
    }
    const run = (n) => {
      let acc = 0;
      for (let i = 0; i < n; i++) {
        const leaf = s.findLeaf((i % 100) - 50, (i % 37) - 18, (i % 11) - 5);
        acc ^= (s.isSolidLeaf(leaf) ? 1 : 0) + (old.isSolidLeaf(leaf) ? 2 : 0) + s.leafContents(leaf); // stays a small int
      }
      return acc;
    };
    run(500_000); // warm-up: V8's optimising tiers allocate while they compile
    globalThis.gc();
    const before = process.memoryUsage().heapUsed;
    run(500_000);
    const grown = process.memoryUsage().heapUsed - before;
    assert.ok(grown < 1 << 20, `heap grew by ${grown} bytes over 500k calls`);
  });
});

describe('sampleAmbientCube', () => {
  const s = parseSidecar(good.manifest, good.stored);

  it('reproduces a single-sample leaf exactly', () => {
    const out = new Float32Array(18);
    assert.equal(s.sampleAmbientCube(-10, 0, 0, out), true);
    assert.deepEqual(Array.from(out), DECODED[2]);
  });

  it('weights two samples by 1 / (d^2 + 1) (hand numbers)', () => {
    // At sample 0's position (0, 16, -64): w0 = 1, sample 1 at (64, 64, 64) has d^2 = 22784.
    const out = new Float64Array(18);
    assert.equal(s.sampleAmbientCube(0, 16, -64, out), true);
    for (let j = 0; j < 18; j++) {
      const expected = (22785 * DECODED[0][j] + DECODED[1][j]) / 22786;
      assert.ok(Math.abs(out[j] - expected) <= Math.max(1e-6 * Math.abs(expected), 2 ** -149), `value ${j}: ${out[j]} vs ${expected}`);
      assert.equal(out[j], Math.fround(out[j]), 'values are float32');
    }
    assert.equal(out[0], Math.fround(0.78125 + (0.390625 - 0.78125) / 22786));
  });

  it('uses the borrowed leaf samples and that leaf bounds', () => {
    // (10, 0, 0) is in leaf 2, which borrows leaf 1: d0^2 = 100 + 256 + 4096 = 4452, d1^2 = 2916 + 4096 + 4096.
    const out = new Float32Array(18);
    assert.equal(s.sampleAmbientCube(10, 0, 0, out), true);
    for (let j = 0; j < 18; j++) {
      const expected = (11109 * DECODED[0][j] + 4453 * DECODED[1][j]) / 15562;
      assert.ok(Math.abs(out[j] - expected) <= Math.max(1e-6 * Math.abs(expected), 2 ** -149), `value ${j}: ${out[j]} vs ${expected}`);
    }
  });

  it('writes zeros and returns false for unlit leaves', () => {
    const out = new Float32Array(18).fill(3);
    assert.equal(s.sampleAmbientCube(-10, 0, -20, out), false);
    assert.deepEqual(Array.from(out), new Array(18).fill(0));
  });

  it('reports NaN and infinite positions unlit, with zeros', () => {
    const out = new Float64Array(18);
    for (const p of [[NaN, 0, 0], [1, NaN, 0], [Infinity, 0, 0], [1, 20, -Infinity], [-1, 0, NaN]]) {
      out.fill(5);
      assert.equal(s.sampleAmbientCube(p[0], p[1], p[2], out), false, String(p));
      assert.deepEqual(Array.from(out), new Array(18).fill(0));
    }
  });

  it('writes at an offset, and refuses a short output or a bad leaf', () => {
    const out = new Float32Array(40).fill(9);
    assert.equal(s.sampleAmbientCube(-10, 0, 0, out, 20), true);
    assert.deepEqual(Array.from(out.subarray(20, 38)), DECODED[2]);
    assert.equal(out[19], 9);
    assert.equal(out[38], 9);
    assert.throws(() => s.sampleAmbientCube(0, 0, 0, new Float32Array(17)), RangeError);
    assert.throws(() => s.sampleAmbientCube(0, 0, 0, out, 23), RangeError);
    assert.throws(() => s.sampleAmbientCubeInLeaf(4, 0, 0, 0, out), RangeError);
    assert.throws(() => s.sampleAmbientCubeInLeaf(1.5, 0, 0, 0, out), RangeError);
  });

  it('matches a literal implementation of the spec bit for bit', () => {
    let seed = 12345;
    const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
    const out = new Float32Array(18);
    const special = [0, -0, 16, -8, 64, -64, 1e-300, 0.1, 1 / 3];
    let lit = 0;
    for (let i = 0; i < 3000; i++) {
      const coord = () => (random() < 0.2 ? special[Math.floor(random() * special.length)] : (random() - 0.5) * 200);
      const [x, y, z] = [coord(), coord(), coord()];
      const ref = referenceLookup(TREE, x, y, z);
      assert.equal(s.findLeaf(x, y, z), ref.leaf);
      assert.equal(s.sampleAmbientCube(x, y, z, out), ref.lit);
      assert.deepEqual(bits(out), bits(ref.cube), `at ${[x, y, z]}`);
      lit += ref.lit;
    }
    assert.ok(lit > 1000, 'the random points hit lit leaves');
  });

  it('matches the literal spec on random trees with oblique planes', async () => {
    const out = new Float32Array(18);
    let seed = 99;
    const random = () => ((seed = (Math.imul(seed, 22695477) + 1) >>> 0) / 2 ** 32);
    for (const treeSeed of [1, 2, 5]) {
      const tree = randomTree(treeSeed);
      const { manifest, stored } = await buildSidecar(tree);
      const r = parseSidecar(manifest, stored);
      assert.ok(r.counts.nodes > 20 && r.counts.samples > 50, 'a tree of some size');
      const seen = new Set();
      for (let i = 0; i < 3000; i++) {
        // Half the points anywhere in the map, half near a random leaf's box (near some samples).
        const b = tree.leafBounds[Math.floor(random() * tree.leafBounds.length)];
        const [x, y, z] = random() < 0.5
          ? [0, 1, 2].map(() => (random() - 0.5) * 3000)
          : [0, 1, 2].map((a) => b[a] - 8 + random() * (b[a + 3] - b[a] + 16));
        const ref = referenceLookup(tree, x, y, z);
        assert.equal(r.findLeaf(x, y, z), ref.leaf);
        assert.equal(r.sampleAmbientCube(x, y, z, out), ref.lit);
        assert.deepEqual(bits(out), bits(ref.cube), `tree ${treeSeed} at ${[x, y, z]}`);
        seen.add(ref.leaf);
      }
      assert.ok(seen.size > 8, `many leaves visited (${seen.size})`);
    }
  });

  it('allocates nothing per lookup', (t) => {
    if (typeof globalThis.gc !== 'function') {
      t.skip('run node with --expose-gc (npm test does)');
      return;
    }
    const out = new Float32Array(18);
    const run = (n) => {
      let acc = 0;
      for (let i = 0; i < n; i++) acc += s.sampleAmbientCube((i % 100) - 50, (i % 37) - 18, (i % 11) - 5, out) ? 1 : 0;
      return acc;
    };
    run(50_000);
    globalThis.gc();
    const before = process.memoryUsage().heapUsed;
    run(500_000);
    const grown = process.memoryUsage().heapUsed - before;
    assert.ok(grown < 1 << 20, `heap grew by ${grown} bytes over 500k lookups`);
  });
});

describe('sample colours decoded on a leaf\'s first lookup', () => {
  // The constructor no longer decodes every sample: each leafAmbient row decodes its samples on its first lookup.
  // Whatever the order of first lookups, and however rows share samples, every answer is the literal spec's.
  const overlapping = clone(TREE);
  overlapping.leafAmbient[2] = [1, 1, 2]; // samples 1 and 2: shares sample 1 with leaf 1 and sample 2 with leaf 3
  overlapping.sampleExponents[1] = [127, -128, 0, 1, -1, 126]; // the int8 extremes (255 * 2 ** 127 is finite)
  const points = [[-10, 0, 0], [10, 30, 0], [10, 0, 0], [10, -30, 40], [-10, 0, 40], [0, 16, -64], [-10, 0, -20]];
  const orders = [[0, 1, 2, 3, 4, 5, 6], [6, 5, 4, 3, 2, 1, 0], [2, 0, 4, 1, 6, 3, 5], [3, 3, 1, 1, 2, 2, 0]];
  for (const [name, tree] of [['TREE', TREE], ['overlapping rows, extreme exponents', overlapping]]) {
    it(`${name}: every visit order gives the literal spec's bits`, async () => {
      const { manifest, stored } = await buildSidecar(tree);
      const out = new Float32Array(18);
      const leaves = new Set();
      for (const order of orders) {
        const s = parseSidecar(manifest, stored); // fresh: nothing decoded yet
        for (const k of [...order, ...order]) {
          const [x, y, z] = points[k];
          const ref = referenceLookup(tree, x, y, z);
          assert.equal(s.sampleAmbientCube(x, y, z, out), ref.lit, `${[x, y, z]}`);
          assert.deepEqual(bits(out), bits(ref.cube), `order ${order} at ${[x, y, z]}`);
          leaves.add(ref.leaf);
        }
      }
      assert.deepEqual([...leaves].sort(), [0, 1, 2, 3], 'the points reach every leaf');
    });
  }

  it('a NaN position or an unlit leaf first does not leave a leaf undecoded', async () => {
    const { manifest, stored } = await buildSidecar(overlapping);
    const s = parseSidecar(manifest, stored);
    const out = new Float32Array(18);
    assert.equal(s.sampleAmbientCube(-10, NaN, 0, out), false);
    assert.equal(s.sampleAmbientCube(-10, 0, -20, out), false);
    const ref = referenceLookup(overlapping, -10, 0, 0);
    assert.equal(s.sampleAmbientCube(-10, 0, 0, out), true);
    assert.deepEqual(bits(out), bits(ref.cube));
  });
});

describe('a map without ambient light', () => {
  it('parses empty sample arrays and reports every point unlit', async () => {
    const none = await buildSidecar(NO_AMBIENT_TREE);
    assert.equal(none.manifest.lighting.flavour, null);
    assert.equal(none.manifest.arrays.sampleColors.byteLength, 0);
    assert.deepEqual(none.manifest.arrays.sampleColors.shape, [0, 6, 3]);
    const s = await parseSidecarAsync(none.manifestBytes, none.stored, { verifySha256: true });
    assert.equal(s.hasAmbient, false);
    assert.equal(s.counts.samples, 0);
    const out = new Float32Array(18);
    for (const p of [[10, 20, 0], [10, 0, 0], [-10, 0, 0], [-10, 0, -20]]) {
      assert.equal(s.sampleAmbientCube(p[0], p[1], p[2], out), false);
    }
  });
});

describe('SidecarError', () => {
  it('is an Error with a code, a reason and, from a loader, a url', () => {
    const e = new SidecarError('zstd', 'the frame is short');
    assert.ok(e instanceof Error);
    assert.equal(e.name, 'SidecarError');
    assert.equal(e.message, 'AmbientSidecar: the frame is short');
    assert.equal(e.code, 'zstd');
    assert.equal(e.reason, 'the frame is short');
    assert.equal(e.url, null);
    const cause = new Error('inner');
    const f = new SidecarError('layout', 'bad', { url: 'http://h/m.json', cause });
    assert.equal(f.message, 'AmbientSidecar: http://h/m.json: bad');
    assert.equal(f.cause, cause);
    assert.throws(() => new SidecarError('nope', 'x'), TypeError);
    assert.deepEqual(SIDECAR_ERROR_CODES,
      ['format', 'version', 'manifest', 'layout', 'buffer', 'zstd', 'sha256', 'index', 'platform', 'option']);
  });

  it('carries the code of the layer that refused', async () => {
    const zstdFrame = (frame) => {
      const m = clone(good.manifest);
      Object.assign(m.buffer, { compression: 'zstd', uri: 'arrays.bin.zst', storedByteLength: frame.length });
      return () => parseSidecar(m, frame);
    };
    const cases = [
      ['format', () => parseManifest({ format: 'gltf' }), /format is "gltf", expected "leafcube\.sidecar"/],
      ['version', () => parseManifest({ format: 'leafcube.sidecar', formatVersion: '2.0' }), /2\.0 is not supported/],
      ['version', withManifest((m) => (m.formatVersion = '1')), /formatVersion "1" is not "MAJOR\.MINOR"/],
      ['manifest', () => parseSidecar('{', good.stored), /not valid JSON/],
      ['manifest', withManifest((m) => (m.byteOrder = 'big')), /byteOrder is "big", expected "little"/],
      ['manifest', withManifest((m) => (m.counts.planes = NaN)), /counts\.planes must be a non-negative integer, got NaN/],
      ['manifest', withManifest((m) => (m.buffer = 'x')), /manifest buffer must be an object, got "x"/],
      ['layout', withManifest((m) => (m.arrays.nodes.byteOffset += 4)), /not a multiple of 16/],
      ['layout', withManifest((m) => (m.buffer.byteLength = m.buffer.storedByteLength = 2 ** 40)), /over the \d+-byte limit/],
      ['buffer', () => parseSidecar(good.manifest, good.stored.subarray(1)), /stored buffer is \d+ bytes/],
      ['buffer', () => parseSidecar(good.manifest, [1, 2]), /buffer must be an ArrayBuffer or a typed array .*, got \[1,2\]/],
      ['zstd', zstdFrame(good.stored), /does not start with a zstd frame \(magic 0x[0-9a-f]+, expected 0xfd2fb528\)/],
      ['index', await withTree((t) => (t.nodes[0][2] = 3)), /node 0 child 1 is node 3/],
      ['option', () => parseSidecar(good.manifest, good.stored, { maxByteLength: -1 }), /options\.maxByteLength .* got -1/],
      ['option', () => parseSidecar(good.manifest, good.stored, { verifySha256: true }), /use parseSidecarAsync/],
      ['option', () => parseSidecar(good.manifest, good.stored, { manifestSha256: 'x' }), /manifestSha256 .* got "x"/],
    ];
    for (const [code, parse, re] of cases) assert.throws(parse, ERR(re, code), `${code} ${re}`);
    const corrupt = good.stored.slice();
    corrupt[0] ^= 1;
    await assert.rejects(parseSidecarAsync(good.manifest, corrupt, { verifySha256: true }), ERR(/mismatch/, 'sha256'));
    const lit = await buildSidecar(lightTree(randomLights(3, 4)));
    const m = clone(lit.manifest);
    const bytes = lit.stored.slice();
    new Int32Array(bytes.buffer, m.arrays.lightInfo.byteOffset, 3)[0] = 9;
    assert.throws(() => parseSidecar(m, bytes), ERR(/light 0 has type 9/, 'index'), 'WorldLights refusals are index errors');
  });
});

describe('parse once: the checked layout', () => {
  it('parseLayout returns a frozen layout that parsing takes as it is', () => {
    const layout = parseLayout(good.manifestBytes);
    assert.ok(isSidecarLayout(layout));
    for (const part of [layout, layout.counts, layout.arrays, ...layout.arrays, layout.arrays[0].shape]) assert.ok(Object.isFrozen(part));
    assert.equal(layout.version, '1.0');
    assert.equal(layout.uri, 'arrays.bin');
    assert.equal(layout.byteLength, good.raw.length);
    assert.equal(layout.declaration, FORMAT);
    assert.deepEqual(layout.arrays.map((a) => a.name), Object.keys(good.manifest.arrays));
    assert.deepEqual(layout.arrays.find((a) => a.name === 'sampleColors').shape, [3, 6, 3]);
    assert.equal(parseLayout(layout), layout);
    assert.equal(parseManifest(good.manifest), good.manifest);
    const s = parseSidecar(layout, good.stored);
    assert.equal(s.layout, layout);
    assert.equal(s.manifest, layout.manifest);
    assert.equal(s.findLeaf(10, 20, 0), 1);
  });

  it('reads the manifest once on every path', async () => {
    let reads = 0;
    const counting = () => new Proxy(clone(good.manifest), {
      get(target, key, receiver) {
        if (key === 'arrays') reads++;
        return Reflect.get(target, key, receiver);
      },
    });
    const paths = {
      parseSidecar: () => parseSidecar(counting(), good.stored),
      parseSidecarAsync: () => parseSidecarAsync(counting(), good.stored),
      constructor: () => new AmbientSidecar(counting(), good.raw),
      'parseLayout, then parseSidecar': () => parseSidecar(parseLayout(counting()), good.stored),
      'parseLayout, then parseSidecarAsync': () => parseSidecarAsync(parseLayout(counting()), good.stored),
    };
    for (const [name, parse] of Object.entries(paths)) {
      reads = 0;
      const s = await parse();
      assert.equal(s.findLeaf(-10, 0, 0), 3);
      assert.equal(reads, 1, `${name} checks the layout once`);
    }
  });

  it('takes a layout with its manifest bytes, for manifestSha256', async () => {
    const s = await parseSidecarAsync(parseLayout(good.manifestBytes), good.stored, { verifySha256: true });
    assert.equal(s.manifestSha256, sha256(good.manifestBytes));
    assert.equal((await parseSidecarAsync(parseLayout(good.manifest), good.stored)).manifestSha256, null);
  });

  it('the constructor still checks a raw manifest in full, and the buffer', () => {
    assert.throws(() => new AmbientSidecar({ ...clone(good.manifest), formatVersion: '2.0' }, good.raw), ERR(/version 2\.0/, 'version'));
    const m = clone(good.manifest);
    m.arrays.nodes.byteOffset += 4;
    assert.throws(() => new AmbientSidecar(m, good.raw), ERR(/not a multiple of 16/, 'layout'));
    assert.throws(() => new AmbientSidecar(good.manifest, good.raw, { maxByteLength: 10 }), ERR(/over the 10-byte limit/, 'layout'));
    assert.ok(new AmbientSidecar(good.manifest, good.raw));
    const layout = parseLayout(good.manifest);
    assert.throws(() => new AmbientSidecar(layout, good.raw.subarray(16)), ERR(/uncompressed buffer is \d+ bytes/, 'buffer'));
    const shifted = new Uint8Array(good.raw.length + 8).subarray(8);
    shifted.set(good.raw);
    assert.throws(() => new AmbientSidecar(layout, shifted), ERR(/byteOffset 8 is not a multiple of 16/, 'buffer'));
    assert.throws(() => new AmbientSidecar(layout, Array.from(good.raw)), ERR(/must be a Uint8Array/, 'buffer'));
  });

  it('checks a look-alike of a layout as the manifest it is', () => {
    const fake = { ...parseLayout(good.manifest) };
    assert.equal(isSidecarLayout(fake), false);
    assert.throws(() => parseSidecar(fake, good.stored), ERR(/manifest format is undefined, expected "leafcube\.sidecar"/, 'format'));
    assert.throws(() => new AmbientSidecar(Object.freeze(fake), good.raw), ERR(/manifest format is undefined/, 'format'));
  });

  it('refuses options that contradict the layout', () => {
    const layout = parseLayout(good.manifest);
    assert.throws(() => parseSidecar(layout, good.stored, { maxByteLength: 100 }), ERR(/over the 100-byte limit/, 'layout'));
    assert.throws(() => parseSidecar(layout, good.stored, { maxByteLength: 'x' }), ERR(/maxByteLength/, 'option'));
    assert.throws(() => parseSidecar(layout, good.stored, { format: { ...FORMAT } }), ERR(/options\.format is not the declaration/, 'option'));
    assert.ok(parseSidecar(layout, good.stored, { format: FORMAT, maxByteLength: layout.byteLength }));
  });
});

describe('zstd decoders', () => {
  /** A zstd sidecar whose stored file is `frame`. */
  function zstdManifest(frame) {
    const m = clone(good.manifest);
    Object.assign(m.buffer, { compression: 'zstd', uri: 'arrays.bin.zst', storedByteLength: frame.length });
    return m;
  }
  /** A decoder wrapping fzstd that records its calls. */
  function recording(calls, { async = false } = {}) {
    return (stored, byteLength) => {
      calls.push([stored.length, byteLength]);
      const out = fzstdDecoder(stored, byteLength);
      return async ? Promise.resolve(out) : out;
    };
  }

  it('decodes with a custom decoder: synchronous in parseSidecar, either in parseSidecarAsync', async () => {
    for (const async of [false, true]) {
      const calls = [];
      const zstdDecoder = recording(calls, { async });
      const s = await parseSidecarAsync(goodZstd.manifestBytes, goodZstd.stored, { zstdDecoder, verifySha256: true });
      assert.deepEqual(s.bytes, good.raw);
      assert.deepEqual(calls, [[goodZstd.stored.length, good.raw.length]]);
      if (!async) assert.deepEqual(parseSidecar(goodZstd.manifest, goodZstd.stored, { zstdDecoder }).bytes, good.raw);
    }
    // Uncompressed buffers never reach the decoder.
    const calls = [];
    assert.ok(parseSidecar(good.manifest, good.stored, { zstdDecoder: recording(calls) }));
    assert.deepEqual(calls, []);
  });

  it('checks the frame header before calling the decoder', () => {
    const frame = rawZstdFrame(good.raw, good.raw.length);
    const headers = [
      [good.stored, /does not start with a zstd frame/],
      [rawZstdFrame(good.raw, good.raw.length + 16), /frame holds \d+ bytes, the manifest declares buffer\.byteLength \d+/],
      [new Uint8Array([...frame.subarray(0, 4), frame[4] | 1, ...frame.subarray(5)]), /needs a dictionary/],
      [new Uint8Array([...frame.subarray(0, 4), 0x00, 0x50, ...frame.subarray(9)]), /does not record the content size/],
      [new Uint8Array([...frame.subarray(0, 4), 0x80, 0xf8, ...frame.subarray(5)]), /window/],
    ];
    for (const [stored, re] of headers) {
      const calls = [];
      assert.throws(() => parseSidecar(zstdManifest(stored), stored, { zstdDecoder: recording(calls) }), ERR(re, 'zstd'));
      assert.deepEqual(calls, [], `${re}: the decoder was not called`);
    }
  });

  it('refuses a decoder that gives other than exactly byteLength bytes', async () => {
    const m = goodZstd.manifest;
    const n = good.raw.length;
    const liars = [
      [() => new Uint8Array(n + 1), new RegExp(`inflated to ${n + 1} bytes, beyond the declared buffer\\.byteLength ${n}`)],
      [() => new Uint8Array(n - 16), new RegExp(`inflated to ${n - 16} bytes, short of the declared buffer\\.byteLength ${n}`)],
      [() => new Uint8Array(0), /inflated to 0 bytes, short of/],
      [() => 'bytes', /returned "bytes", not a Uint8Array/],
      [() => null, /returned null, not a Uint8Array/],
      [() => Array.from(good.raw), /returned .*, not a Uint8Array/],
      [() => {
        throw new Error('boom');
      }, /zstd decoding failed: boom/],
    ];
    for (const [decoder, re] of liars) {
      assert.throws(() => parseSidecar(m, goodZstd.stored, { zstdDecoder: decoder }), ERR(re, 'zstd'), String(re));
      await assert.rejects(parseSidecarAsync(m, goodZstd.stored, { zstdDecoder: async (...a) => decoder(...a) }), ERR(re, 'zstd'), String(re));
    }
    const thrown = new SidecarError('zstd', 'my own refusal');
    await assert.rejects(parseSidecarAsync(m, goodZstd.stored, { zstdDecoder: () => Promise.reject(thrown) }), (e) => e === thrown);
    await assert.rejects(parseSidecarAsync(m, goodZstd.stored, { zstdDecoder: () => Promise.reject(new Error('nope')) }),
      (e) => ERR(/zstd decoding failed: nope/, 'zstd')(e) && e.cause.message === 'nope');
  });

  it('accepts an ArrayBuffer or any view, and copies an unaligned one', () => {
    const s = parseSidecar(goodZstd.manifest, goodZstd.stored, { zstdDecoder: (stored, n) => fzstdDecoder(stored, n).buffer });
    assert.deepEqual(s.bytes, good.raw);
    const unaligned = (stored, n) => {
      const out = new Uint8Array(n + 3).subarray(3);
      out.set(fzstdDecoder(stored, n));
      return out;
    };
    const t = parseSidecar(goodZstd.manifest, goodZstd.stored, { zstdDecoder: unaligned });
    assert.equal(t.bytes.byteOffset % 16, 0);
    assert.deepEqual(t.bytes, good.raw);
  });

  it('refuses an asynchronous decoder in parseSidecar, and a decoder that is not a function', () => {
    assert.throws(() => parseSidecar(goodZstd.manifest, goodZstd.stored, { zstdDecoder: async (s, n) => fzstdDecoder(s, n) }),
      ERR(/returned a Promise, and parseSidecar is synchronous: use parseSidecarAsync/, 'option'));
    for (const bad of ['fzstd', 1, {}, true]) {
      assert.throws(() => parseSidecar(good.manifest, good.stored, { zstdDecoder: bad }), ERR(/zstdDecoder must be a function/, 'option'));
    }
    assert.ok(parseSidecar(goodZstd.manifest, goodZstd.stored, { zstdDecoder: null }), 'null: the default');
  });

  it("refuses the DecompressionStream decoder clearly where 'zstd' is not supported", (t) => {
    if (isDecompressionStreamZstdSupported()) {
      t.skip('this platform decodes zstd natively');
      return;
    }
    assert.throws(() => createDecompressionStreamZstdDecoder(), ERR(/does not support 'zstd'|has no DecompressionStream/, 'platform'));
  });

  it('streams DecompressionStream output into exactly byteLength bytes (with a stand-in stream)', async () => {
    const native = Object.getOwnPropertyDescriptor(globalThis, 'DecompressionStream');
    // A stand-in for a browser's DecompressionStream('zstd'): fzstd behind a TransformStream, in 1000-byte chunks,
    // with `extra` bytes after the content (a lying frame).
    let extra = 0;
    class StandIn {
      constructor(format) {
        if (format !== 'zstd') throw new TypeError(`unsupported format ${format}`);
        const chunks = [];
        const stream = new TransformStream({
          transform(chunk) {
            chunks.push(chunk);
          },
          flush(controller) {
            const all = new Uint8Array(chunks.reduce((n, c) => n + c.length, 0));
            let at = 0;
            for (const c of chunks) all.set(c, (at += c.length) - c.length);
            const out = decompress(all);
            for (let i = 0; i < out.length; i += 1000) controller.enqueue(out.slice(i, i + 1000));
            if (extra) controller.enqueue(new Uint8Array(extra));
          },
        });
        this.readable = stream.readable;
        this.writable = stream.writable;
      }
    }
    Object.defineProperty(globalThis, 'DecompressionStream', { value: StandIn, configurable: true, writable: true });
    try {
      assert.equal(isDecompressionStreamZstdSupported(), true);
      const zstdDecoder = createDecompressionStreamZstdDecoder();
      const s = await parseSidecarAsync(goodZstd.manifestBytes, goodZstd.stored, { zstdDecoder, verifySha256: true });
      assert.deepEqual(s.bytes, good.raw);
      extra = 1;
      await assert.rejects(parseSidecarAsync(goodZstd.manifest, goodZstd.stored, { zstdDecoder }), ERR(/inflates beyond the declared buffer\.byteLength/, 'zstd'));
      extra = 0;
      const truncated = goodZstd.stored.subarray(0, goodZstd.stored.length - 3);
      await assert.rejects(parseSidecarAsync(zstdManifest(truncated), truncated, { zstdDecoder }), ERR(/zstd decoding failed/, 'zstd'));
    } finally {
      if (native) Object.defineProperty(globalThis, 'DecompressionStream', native);
      else delete globalThis.DecompressionStream;
    }
  });
});

describe('the format declaration', async () => {
  // A format 1.4 that adds one array, laid out first (as 1.1 laid its light arrays out before 1.0's, and 1.2
  // leafContents before 1.1's).
  const DUMMY = { name: 'dummyRows', dtype: 'int16', shape: ['C+1', 3], since: '1.4', description: 'a dummy array of a later minor version' };
  const EXTENDED = { ...FORMAT, version: '1.4', arrays: [DUMMY, ...FORMAT.arrays] };
  const lit = lightTree(randomLights(8, 12), { lightStyles: [{ style: 32, pattern: 'az', startsOn: true, targetnames: ['lamp'] }] });
  const tree = { ...lit, leafContents: lit.leafBounds.map((_, i) => (i === 0 ? 1 : 0)) };
  const rows = tree.clusterLights.length;
  const dummyRows = Array.from({ length: rows }, (_, i) => [i, 7 * i - 3, 1000 + i]);
  const future = await buildSidecar({ ...tree, dummyRows }, { format: EXTENDED, formatVersion: '1.4' });
  const futureZstd = await buildSidecar({ ...tree, dummyRows }, { format: EXTENDED, formatVersion: '1.4', compression: 'zstd' });
  const present = await buildSidecar(tree, { formatVersion: FORMAT.version });

  it('is the generated one: the reader takes its arrays and counts from it', () => {
    assert.equal(FORMAT.version, FORMAT_VERSION);
    assert.ok(Object.isFrozen(FORMAT) && Object.isFrozen(FORMAT.arrays[0].shape));
    assert.deepEqual(parseLayout(present.manifest).arrays.map((a) => a.name), FORMAT.arrays.map((a) => a.name));
    assert.deepEqual(Object.keys(present.manifest.arrays), FORMAT.arrays.map((a) => a.name), 'the fixture writes it too');
    // The counts' limits come from the declaration.
    const fewer = { ...FORMAT, counts: FORMAT.counts.map((c) => (c.key === 'lights' ? { ...c, maximum: 10 } : c)) };
    assert.throws(() => parseSidecar(present.manifest, present.stored, { format: fewer }), ERR(/counts\.lights 12 is over 10/, 'manifest'));
    const more = { ...FORMAT, counts: FORMAT.counts.map((c) => (c.key === 'samples' ? { ...c, minimum: 4 } : c)) };
    assert.throws(() => parseSidecar(present.manifest, present.stored, { format: more }), ERR(/counts\.samples is 3, under the format's minimum of 4/, 'manifest'));
  });

  it('lays the dummy array out first', () => {
    assert.equal(future.manifest.formatVersion, '1.4');
    assert.equal(future.manifest.arrays.dummyRows.byteOffset, 0);
    assert.deepEqual(future.manifest.arrays.dummyRows.shape, [rows, 3]);
    assert.ok(future.manifest.arrays.leafContents.byteOffset > 0);
  });

  it('(a) the default reader reads a 1.4 sidecar, ignoring the array it does not know', async () => {
    const ref = parseSidecar(present.manifest, present.stored);
    const sidecars = [
      parseSidecar(future.manifest, future.stored),
      await parseSidecarAsync(future.manifestBytes, future.stored, { verifySha256: true }),
      await parseSidecarAsync(futureZstd.manifestBytes, futureZstd.stored, { verifySha256: true }),
    ];
    for (const s of sidecars) {
      assert.equal(s.formatVersion, '1.4');
      assert.equal(s.arrays.dummyRows, undefined);
      assert.deepEqual(Object.keys(s.arrays), Object.keys(ref.arrays));
      assert.deepEqual({ ...s.counts }, { ...ref.counts });
      for (const name of Object.keys(ref.arrays)) assert.deepEqual(s.arrays[name], ref.arrays[name], name);
      assert.deepEqual(s.lightStyles.styles, ref.lightStyles.styles);
      assert.equal(s.lightCount, 12);
      let seed = 17;
      const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
      const [a, b] = [new Float32Array(18), new Float32Array(18)];
      const [la, lb] = [new LightingResult(), new LightingResult()];
      for (let i = 0; i < 2000; i++) {
        const [x, y, z] = [0, 1, 2].map(() => (random() - 0.5) * 200);
        assert.equal(s.findLeaf(x, y, z), ref.findLeaf(x, y, z));
        assert.equal(s.sampleAmbientCube(x, y, z, a), ref.sampleAmbientCube(x, y, z, b));
        assert.deepEqual(bits(a), bits(b));
        s.computeLighting(x, y, z, la);
        ref.computeLighting(x, y, z, lb);
        assert.deepEqual(bits(la.cube), bits(lb.cube));
        assert.deepEqual([la.count, la.folded, ...la.index], [lb.count, lb.folded, ...lb.index]);
      }
    }
  });

  it('(b) a reader given the extended declaration exposes the dummy array', async () => {
    for (const s of [
      parseSidecar(future.manifest, future.stored, { format: EXTENDED }),
      await parseSidecarAsync(futureZstd.manifestBytes, futureZstd.stored, { format: EXTENDED, verifySha256: true }),
      new AmbientSidecar(future.manifest, future.raw, { format: EXTENDED }),
    ]) {
      assert.ok(s.arrays.dummyRows instanceof Int16Array);
      assert.deepEqual(Array.from(s.arrays.dummyRows), dummyRows.flat());
      assert.deepEqual(s.layout.arrays.find((a) => a.name === 'dummyRows').shape, [rows, 3]);
      assert.equal(s.layout.declaration, EXTENDED);
      assert.deepEqual(Object.keys(s.arrays), ['dummyRows', ...FORMAT.arrays.map((a) => a.name)]);
      assert.equal(s.findLeaf(10, 20, 0), 1);
    }
    assert.equal(parseSidecar(future.manifest, future.stored, { format: EXTENDED }).arrays.dummyRows.buffer, future.stored.buffer, 'zero-copy');
    assert.deepEqual(parseLayout(future.manifestText, { format: EXTENDED }).arrays[0].name, 'dummyRows');
  });

  it('(b) requires and checks the dummy array in a 1.4 sidecar, and not in a 1.3 one', async () => {
    const m = clone(future.manifest);
    delete m.arrays.dummyRows;
    assert.throws(() => parseSidecar(m, future.stored, { format: EXTENDED }), ERR(/arrays\.dummyRows is missing/, 'layout'));
    assert.ok(parseSidecar(m, future.stored), 'the default reader does not need it');
    const wrong = clone(future.manifest);
    wrong.arrays.dummyRows.shape = [rows - 1, 3];
    assert.throws(() => parseSidecar(wrong, future.stored, { format: EXTENDED }),
      ERR(new RegExp(`dummyRows\\.shape is \\[${rows - 1},3\\], the counts give \\[${rows},3\\]`), 'layout'));
    const s = parseSidecar(present.manifest, present.stored, { format: EXTENDED });
    assert.equal(s.arrays.dummyRows, undefined);
    // Its sum is verified like any other.
    const corrupt = future.stored.slice();
    corrupt[0] ^= 1;
    const c = clone(future.manifest);
    c.buffer.sha256 = c.buffer.storedSha256 = sha256(corrupt);
    assert.ok(await parseSidecarAsync(c, corrupt, { verifySha256: true }), 'the default reader does not hash it');
    await assert.rejects(parseSidecarAsync(c, corrupt, { format: EXTENDED, verifySha256: true }), ERR(/arrays\.dummyRows\.sha256 mismatch/, 'sha256'));
  });

  it('refuses a declaration it cannot read with', () => {
    const bad = [
      [42, /must be a format declaration/],
      [{ ...FORMAT, version: 'one' }, /version must be "MAJOR\.MINOR"/],
      [{ ...FORMAT, alignment: 3 }, /alignment must be a power of two/],
      [{ ...FORMAT, arrays: [{ ...DUMMY, dtype: 'float64' }, ...FORMAT.arrays] }, /dtype "float64" is not one of/],
      [{ ...FORMAT, arrays: [{ ...DUMMY, shape: ['Z', 1] }, ...FORMAT.arrays] }, /shape term "Z" is not/],
      [{ ...FORMAT, arrays: [{ ...DUMMY, shape: ['K', 1], since: '1.0' }, ...FORMAT.arrays] }, /uses count K, which is newer/],
      [{ ...FORMAT, arrays: [{ ...DUMMY, name: 'planes' }, ...FORMAT.arrays] }, /name planes is declared twice/],
      [{ ...FORMAT, counts: [...FORMAT.counts, { ...FORMAT.counts[0], key: 'other' }] }, /symbol P is declared twice/],
    ];
    for (const [format, re] of bad) {
      assert.throws(() => parseSidecar(good.manifest, good.stored, { format }), ERR(re, 'option'), String(re));
    }
    const noPlanes = { ...FORMAT, arrays: FORMAT.arrays.filter((a) => a.name !== 'planes') };
    const m = clone(good.manifest);
    delete m.arrays.planes;
    assert.throws(() => parseSidecar(m, good.stored, { format: noPlanes }), ERR(/no planes array, which lookups need/, 'option'));
  });
});
