import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { decode } from '@msgpack/msgpack';

import { LightingResult, parseSidecar, parseSidecarAsync } from '../src/core.js';
import {
  LookupRecorder,
  TRACE_FORMAT_NAME,
  TRACE_FORMAT_VERSION,
  TRACE_FORMAT_VERSION_LIGHTING,
  decodeTrace,
} from '../src/recorder.js';
import { NO_AMBIENT_TREE, buildSidecar, clone, lightTree, randomLights, sha256 } from './fixture.mjs';

const fixture = await buildSidecar();
const sidecar = await parseSidecarAsync(fixture.manifestBytes, fixture.stored);

const POINTS = [
  [10, 20, 0], [10, 0, 0], [-10, 0, 0], [-10, 0, -20], [0, 16, -64], [NaN, 0, 0], [Infinity, 0, 0], [0, 0, 0],
];

/** Many points cycling through POINTS with small offsets. */
function points(n) {
  return Array.from({ length: n }, (_, i) => {
    const [x, y, z] = POINTS[i % POINTS.length];
    return [x + (i % 5) * 0.25, y - (i % 3) * 0.5, z];
  });
}

describe('LookupRecorder', () => {
  it('records lookups in growing typed arrays', () => {
    const recorder = new LookupRecorder(undefined, { initialCapacity: 2 });
    assert.equal(recorder.count, 0);
    assert.equal(recorder.manifestSha256, null);
    const pts = points(37);
    const out = new Float32Array(18);
    for (const [x, y, z] of pts) assert.equal(recorder.record(sidecar, x, y, z), sidecar.sampleAmbientCube(x, y, z, out));
    assert.equal(recorder.count, 37);
    assert.equal(recorder.manifestSha256, sha256(fixture.manifestBytes));
    assert.equal(recorder.sidecarFormatVersion, '1.0');
    assert.equal(recorder.positions.length, 111);
    assert.equal(recorder.cube.length, 37 * 18);
    pts.forEach(([x, y, z], i) => {
      assert.deepEqual(Array.from(recorder.positions.subarray(3 * i, 3 * i + 3)), [x, y, z]);
      assert.equal(recorder.leaf[i], sidecar.findLeaf(x, y, z));
      assert.equal(recorder.lit[i], sidecar.sampleAmbientCube(x, y, z, out) ? 1 : 0);
      assert.deepEqual(recorder.cube.subarray(18 * i, 18 * i + 18), out);
    });
    recorder.clear();
    assert.equal(recorder.count, 0);
  });

  it('writes the msgpack trace and decodes it back', () => {
    const recorder = new LookupRecorder(sidecar);
    const pts = points(100);
    for (const [x, y, z] of pts) recorder.record(sidecar, x, y, z);
    const bytes = recorder.toMsgpack();
    assert.ok(bytes instanceof Uint8Array);

    const raw = decode(bytes);
    assert.deepEqual(Object.keys(raw), [
      'format', 'formatVersion', 'manifestSha256', 'sidecarFormatVersion',
      'bufferSha256', 'sourceSha256', 'sourceFileName', 'flavour',
      'count', 'positions', 'leaf', 'lit', 'cube',
    ]);
    assert.equal(raw.format, TRACE_FORMAT_NAME);
    assert.equal(raw.format, 'leafcube.trace');
    assert.equal(raw.formatVersion, TRACE_FORMAT_VERSION);
    assert.equal(raw.formatVersion, '1.2');
    assert.equal(raw.manifestSha256, sha256(fixture.manifestBytes));
    assert.equal(raw.sidecarFormatVersion, '1.0');
    // The sidecar's identity, from its manifest: the uncompressed buffer, the source BSP, the flavour built.
    assert.equal(raw.bufferSha256, fixture.manifest.buffer.sha256);
    assert.equal(raw.bufferSha256, sha256(fixture.raw));
    assert.equal(raw.sourceSha256, fixture.manifest.source.sha256);
    assert.equal(raw.sourceFileName, 'fixture.bsp');
    assert.equal(raw.flavour, 'hdr');
    assert.equal(raw.count, 100);
    assert.equal(raw.positions.byteLength, 100 * 3 * 8);
    assert.equal(raw.leaf.byteLength, 100 * 4);
    assert.equal(raw.lit.byteLength, 100);
    assert.equal(raw.cube.byteLength, 100 * 18 * 4);
    // The bin fields are little-endian; read one value with a DataView, whatever its alignment.
    const dv = new DataView(raw.positions.buffer, raw.positions.byteOffset, raw.positions.byteLength);
    assert.equal(dv.getFloat64(8, true), pts[0][1]);

    const trace = decodeTrace(bytes);
    assert.equal(trace.count, 100);
    assert.deepEqual(trace.positions, recorder.positions);
    assert.deepEqual(trace.leaf, recorder.leaf);
    assert.deepEqual(trace.lit, recorder.lit);
    assert.deepEqual(trace.cube, recorder.cube);
    assert.equal(trace.positions.byteOffset % 8, 0);
    assert.equal(trace.bufferSha256, raw.bufferSha256);
    assert.equal(trace.sourceSha256, raw.sourceSha256);
    assert.equal(trace.sourceFileName, 'fixture.bsp');
    assert.equal(trace.flavour, 'hdr');
  });

  it('records the identity from the manifest: the same for every compression, null flavour when unlit', async () => {
    const zstd = await buildSidecar(undefined, { compression: 'zstd' });
    const zs = await parseSidecarAsync(zstd.manifestBytes, zstd.stored);
    const plain = new LookupRecorder(sidecar);
    const packed = new LookupRecorder(zs);
    assert.notEqual(plain.manifestSha256, packed.manifestSha256, 'another manifest');
    assert.deepEqual(packed.identity, plain.identity, 'the same arrays, the same source');
    assert.deepEqual(plain.identity, {
      bufferSha256: fixture.manifest.buffer.sha256,
      sourceSha256: fixture.manifest.source.sha256,
      sourceFileName: fixture.manifest.source.fileName,
      flavour: fixture.manifest.lighting.flavour,
    });
    plain.identity.flavour = 'ldr';
    assert.equal(plain.identity.flavour, 'hdr', 'a copy');
    assert.equal(new LookupRecorder().identity, null);

    const unlit = await buildSidecar(NO_AMBIENT_TREE);
    const us = await parseSidecarAsync(unlit.manifestBytes, unlit.stored);
    const raw = decode(new LookupRecorder(us).toMsgpack());
    assert.equal(raw.flavour, null);
    assert.ok(Object.hasOwn(raw, 'flavour'), 'an explicit nil');
    assert.equal(decodeTrace(new LookupRecorder(us).toMsgpack()).flavour, null);
  });

  it('refuses a sidecar whose manifest lacks what identifies it', async () => {
    const cases = [
      [(m) => { delete m.buffer.sha256; }, /buffer\.sha256/],
      [(m) => { m.buffer.sha256 = 'AB'.repeat(32); }, /buffer\.sha256/],
      [(m) => { delete m.source; }, /source\.sha256/],
      [(m) => { m.source.fileName = ''; }, /source\.fileName/],
      [(m) => { m.lighting.flavour = 'both'; }, /lighting\.flavour/],
    ];
    for (const [edit, re] of cases) {
      const manifest = clone(fixture.manifest);
      const s = parseSidecar(manifest, fixture.stored, { manifestSha256: sha256(fixture.manifestBytes) });
      edit(s.manifest);
      assert.throws(() => new LookupRecorder(s), new RegExp(`^Error: LookupRecorder: the sidecar's manifest has no valid ${re.source}`));
      const recorder = new LookupRecorder();
      assert.throws(() => recorder.record(s, 0, 0, 0), re);
      assert.equal(recorder.count, 0);
    }
  });

  it('writes an empty trace for a bound recorder', () => {
    const trace = decodeTrace(new LookupRecorder(sidecar).toMsgpack());
    assert.equal(trace.count, 0);
    assert.equal(trace.cube.length, 0);
    assert.throws(() => new LookupRecorder().toMsgpack(), /^Error: LookupRecorder: nothing recorded/);
  });

  it('refuses a sidecar without manifestSha256, and mixing sidecars', async () => {
    const anonymous = parseSidecar(fixture.manifest, fixture.stored);
    assert.throws(() => new LookupRecorder().record(anonymous, 0, 0, 0), /LookupRecorder: the sidecar has no manifestSha256/);
    const other = await buildSidecar(NO_AMBIENT_TREE);
    const otherSidecar = await parseSidecarAsync(other.manifestBytes, other.stored);
    const recorder = new LookupRecorder();
    recorder.record(sidecar, 1, 2, 3);
    assert.throws(() => recorder.record(otherSidecar, 1, 2, 3), /LookupRecorder: this trace records sidecar [0-9a-f]{64}, not/);
    assert.equal(recorder.count, 1);
    assert.throws(() => new LookupRecorder(undefined, { initialCapacity: 0 }), RangeError);
  });

  it('refuses traces that are not leafcube traces', async () => {
    const { encode } = await import('@msgpack/msgpack');
    assert.throws(() => decodeTrace(encode({ format: 'x' })), /decodeTrace: not a leafcube\.trace/);
    assert.throws(() => decodeTrace(encode({ format: 'leafcube.trace', formatVersion: '2.0' })), /not supported/);
    const good = decode(new LookupRecorder(sidecar).toMsgpack());
    assert.throws(() => decodeTrace(encode({ ...good, count: 1 })), /positions must be bin of 24 bytes/);
  });

  it('reads legacy traces without the identity, and refuses a 1.2 trace without it or with a bad one', async () => {
    const { encode } = await import('@msgpack/msgpack');
    const good = decode(new LookupRecorder(sidecar).toMsgpack());
    const legacy = { ...good, formatVersion: '1.1' };
    for (const key of ['bufferSha256', 'sourceSha256', 'sourceFileName', 'flavour']) delete legacy[key];
    const trace = decodeTrace(encode(legacy));
    assert.equal(trace.formatVersion, '1.1');
    assert.equal(trace.bufferSha256, undefined);
    assert.throws(() => decodeTrace(encode({ ...legacy, formatVersion: '1.2' })),
      /decodeTrace: trace 1\.2 needs the sidecar's identity: lacks bufferSha256, sourceSha256, sourceFileName, flavour/);
    const { sourceFileName, ...partial } = good;
    assert.ok(sourceFileName);
    assert.throws(() => decodeTrace(encode(partial)), /the identity fields come all together: .*lacks sourceFileName/);
    assert.throws(() => decodeTrace(encode({ ...good, bufferSha256: 'x' })), /bufferSha256 must be 64 lower-case hex digits/);
    assert.throws(() => decodeTrace(encode({ ...good, sourceSha256: 7 })), /sourceSha256 must be 64 lower-case hex digits/);
    assert.throws(() => decodeTrace(encode({ ...good, sourceFileName: '' })), /sourceFileName must be a string of 1 to 1024/);
    assert.throws(() => decodeTrace(encode({ ...good, flavour: 'HDR' })), /flavour must be 'hdr', 'ldr' or null/);
  });
});

const litFixture = await buildSidecar(lightTree(randomLights(31, 20), {
  lightStyles: [{ style: 32, pattern: 'abcm', startsOn: true, targetnames: ['lamp'] }],
}));

describe('LookupRecorder with lighting', () => {
  const LIT_POINTS = [[16, 0, 0], [16, 32, 0], [-16, 0, 0], [48, 0, 0], [-16, 0, -32], [NaN, 0, 0], [5, -40, 20]];

  it('records computeLighting: the 1.0 fields, local lights, the folded cube and the style rows', async () => {
    const s = await parseSidecarAsync(litFixture.manifestBytes, litFixture.stored);
    const recorder = new LookupRecorder(s, { lighting: true, initialCapacity: 1 });
    assert.equal(recorder.lighting, true);
    const expected = [];
    const r = new LightingResult();
    for (let pass = 0; pass < 3; pass++) {
      if (pass === 1) s.lightStyles.advance(0.1); // b: a new row
      if (pass === 2) s.lightStyles.advance(0.15); // still b: no change, no new row
      for (const [x, y, z] of LIT_POINTS) {
        s.computeLighting(x, y, z, r);
        expected.push({ leaf: r.leaf, lit: r.lit, ambient: Float32Array.from(r.ambientCube), cube: Float32Array.from(r.cube), index: Int32Array.from(r.index) });
        assert.equal(recorder.record(s, x, y, z), r.lit);
      }
    }
    const n = 3 * LIT_POINTS.length;
    assert.equal(recorder.count, n);
    assert.equal(recorder.styleSetCount, 2);
    assert.equal(recorder.styleValues.length, 128);
    assert.equal(recorder.styleValues[32], 0);
    assert.equal(recorder.styleValues[64 + 32], 22 / 264);
    assert.deepEqual(Array.from(recorder.styleSet), [...new Array(7).fill(0), ...new Array(14).fill(1)]);
    expected.forEach((e, i) => {
      assert.equal(recorder.leaf[i], e.leaf);
      assert.equal(recorder.lit[i], e.lit ? 1 : 0);
      assert.deepEqual(recorder.cube.subarray(18 * i, 18 * i + 18), e.ambient, 'cube is the 1.0 cube');
      assert.deepEqual(recorder.litCube.subarray(18 * i, 18 * i + 18), e.cube);
      assert.deepEqual(recorder.lights.subarray(4 * i, 4 * i + 4), e.index);
    });
    assert.ok(recorder.lights.some((j) => j >= 0), 'some points have local lights');

    const bytes = recorder.toMsgpack();
    const raw = decode(bytes);
    assert.deepEqual(Object.keys(raw), [
      'format', 'formatVersion', 'manifestSha256', 'sidecarFormatVersion',
      'bufferSha256', 'sourceSha256', 'sourceFileName', 'flavour',
      'count', 'positions', 'leaf', 'lit', 'cube',
      'lights', 'litCube', 'styleSet', 'styleValues', 'styleSetCount',
    ]);
    assert.equal(raw.formatVersion, TRACE_FORMAT_VERSION_LIGHTING);
    assert.equal(raw.formatVersion, '1.2');
    assert.equal(raw.bufferSha256, litFixture.manifest.buffer.sha256);
    assert.equal(raw.sidecarFormatVersion, '1.1');
    assert.equal(raw.lights.byteLength, n * 16);
    assert.equal(raw.litCube.byteLength, n * 72);
    assert.equal(raw.styleSet.byteLength, n * 4);
    assert.equal(raw.styleValues.byteLength, 2 * 64 * 8);
    assert.equal(raw.styleSetCount, 2);

    const trace = decodeTrace(bytes);
    assert.deepEqual(trace.lights, recorder.lights);
    assert.deepEqual(trace.litCube, recorder.litCube);
    assert.deepEqual(trace.styleSet, recorder.styleSet);
    assert.deepEqual(trace.styleValues, recorder.styleValues);
    assert.equal(trace.styleSetCount, 2);
    assert.deepEqual(trace.cube, recorder.cube);

    recorder.clear();
    assert.equal(recorder.styleSetCount, 0);
    recorder.record(s, 1, 2, 3);
    assert.equal(recorder.styleSetCount, 1, 'a fresh row after clear');
    assert.deepEqual(recorder.styleValues, s.lightStyles.values);
  });

  it('records a 1.0 sidecar with lighting as no lights, and without lighting writes no lighting fields', async () => {
    const lighting = new LookupRecorder(sidecar, { lighting: true });
    const plain = new LookupRecorder(sidecar);
    for (const [x, y, z] of points(20)) {
      lighting.record(sidecar, x, y, z);
      plain.record(sidecar, x, y, z);
    }
    assert.deepEqual(lighting.cube, plain.cube);
    assert.deepEqual(lighting.litCube, plain.cube);
    assert.ok(lighting.lights.every((j) => j === -1));
    assert.equal(decode(lighting.toMsgpack()).formatVersion, '1.2');
    const raw = decode(plain.toMsgpack());
    assert.equal(raw.formatVersion, '1.2');
    assert.equal(raw.lights, undefined);
    assert.equal(plain.lighting, false);
    assert.equal(plain.styleSetCount, 0);
    assert.equal(decodeTrace(plain.toMsgpack()).lights, undefined);
    assert.throws(() => new LookupRecorder(sidecar, { lighting: 'yes' }), /^TypeError: LookupRecorder: options\.lighting must be a boolean/);
  });

  it('refuses lighting fields that do not come together or do not agree', async () => {
    const { encode } = await import('@msgpack/msgpack');
    const s = await parseSidecarAsync(litFixture.manifestBytes, litFixture.stored);
    const recorder = new LookupRecorder(s, { lighting: true });
    for (const [x, y, z] of LIT_POINTS) recorder.record(s, x, y, z);
    const good = decode(recorder.toMsgpack());
    const without = (key) => Object.fromEntries(Object.entries(good).filter(([k]) => k !== key));
    assert.throws(() => decodeTrace(encode(without('styleValues'))), /decodeTrace: the lighting fields come all together: .*lacks styleValues/);
    assert.throws(() => decodeTrace(encode({ ...good, styleSetCount: 2 })), /styleValues must be bin of 1024 bytes/);
    assert.throws(() => decodeTrace(encode({ ...good, styleSetCount: -1 })), /styleSetCount must be a non-negative integer/);
    const badSet = new Uint8Array(good.styleSet);
    badSet[0] = 1;
    assert.throws(() => decodeTrace(encode({ ...good, styleSet: badSet })), /styleSet\[0\] is 1, outside \[0, 1\)/);
    const nan = new Uint8Array(good.styleValues);
    new DataView(nan.buffer).setFloat64(8, NaN, true);
    assert.throws(() => decodeTrace(encode({ ...good, styleValues: nan })), /styleValues must be finite/);
    assert.throws(() => decodeTrace(encode({ ...good, lights: new Uint8Array(4) })), /lights must be bin of 112 bytes/);
  });

  it('allocates nothing per record beyond growth', async (t) => {
    if (typeof globalThis.gc !== 'function') {
      t.skip('run node with --expose-gc (npm test does)');
      return;
    }
    const s = await parseSidecarAsync(litFixture.manifestBytes, litFixture.stored);
    const recorder = new LookupRecorder(s, { lighting: true, initialCapacity: 40_000 });
    const run = () => {
      recorder.clear();
      for (let i = 0; i < 20_000; i++) recorder.record(s, (i % 100) - 50, (i % 37) * 3 - 50, (i % 11) * 10 - 50);
    };
    for (let k = 0; k < 3; k++) run();
    // The fewest bytes over up to 8 runs: on a loaded machine V8's background compiler may leave the first runs
    // in baseline code, which boxes doubles (seen: 180 kB in one run, 2-4 kB in the next); a real per-record
    // allocation shows in every run.
    let grown = Infinity;
    for (let k = 0; k < 8 && grown >= 128 << 10; k++) {
      globalThis.gc();
      const before = process.memoryUsage().heapUsed;
      run();
      grown = Math.min(grown, process.memoryUsage().heapUsed - before);
    }
    t.diagnostic(`recorder with lighting: heap +${grown} bytes over 20000 records`);
    // A single 16-byte object per record would be 320 kB; a few kB is V8's own (code, feedback).
    assert.ok(grown < 128 << 10, `heap grew by ${grown} bytes over 20000 records`);
  });
});
