import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { decode } from '@msgpack/msgpack';

import { parseSidecar, parseSidecarAsync } from '../src/core.js';
import { LookupRecorder, TRACE_FORMAT_NAME, TRACE_FORMAT_VERSION, decodeTrace } from '../src/recorder.js';
import { NO_AMBIENT_TREE, buildSidecar, sha256 } from './fixture.mjs';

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
      'format', 'formatVersion', 'manifestSha256', 'sidecarFormatVersion', 'count', 'positions', 'leaf', 'lit', 'cube',
    ]);
    assert.equal(raw.format, TRACE_FORMAT_NAME);
    assert.equal(raw.format, 'leafcube.trace');
    assert.equal(raw.formatVersion, TRACE_FORMAT_VERSION);
    assert.equal(raw.manifestSha256, sha256(fixture.manifestBytes));
    assert.equal(raw.sidecarFormatVersion, '1.0');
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
});
