import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import {
  AmbientSidecar,
  FORMAT_VERSION,
  parseManifest,
  parseSidecar,
  parseSidecarAsync,
  sha256Hex,
} from '../src/core.js';
import {
  DECODED,
  NO_AMBIENT_TREE,
  TREE,
  buildSidecar,
  clone,
  randomTree,
  rawZstdFrame,
  referenceLookup,
  sha256,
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

const ERR = (re) => (e) => e instanceof Error && e.message.startsWith('AmbientSidecar: ') && re.test(e.message);

/** Bits of a float32, to compare results exactly (distinguishes -0 and every NaN payload). */
function bits(cube) {
  return Array.from(new Uint32Array(Float32Array.from(cube).buffer));
}

describe('parseSidecar: format and version', () => {
  it('parses the fixture into zero-copy views', () => {
    const s = parseSidecar(good.manifest, good.stored);
    assert.ok(s instanceof AmbientSidecar);
    assert.deepEqual({ ...s.counts }, { planes: 3, nodes: 3, leafs: 4, samples: 3, lights: 0, clusters: 0, visibleLights: 0 });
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
    assert.equal(FORMAT_VERSION, '1.1');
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
