import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { Vector3 } from 'three';

import {
  SOURCE_UNITS_PER_METRE,
  SOURCE_UNIT_METRES,
  THREE_FACE_FROM_SOURCE,
  cubeToThreeFaceOrder,
  sourceToThreeDirection,
  sourceToThreePosition,
  threeToSourceDirection,
  threeToSourcePosition,
} from '../src/space.js';

describe('space', () => {
  it('maps Source (x, y, z) to three (x, z, -y)', () => {
    assert.deepEqual(sourceToThreePosition(1, 2, 3, { x: 0, y: 0, z: 0 }), { x: 1, y: 3, z: -2 });
    assert.deepEqual(sourceToThreeDirection(0, 0, 1, { x: 0, y: 0, z: 0 }), { x: 0, y: 1, z: 0 }, 'Source up is three up');
    assert.deepEqual(sourceToThreeDirection(0, 1, 0, { x: 0, y: 0, z: 0 }), { x: 0, y: 0, z: -1 }, 'Source left is three -Z');
  });

  it('keeps handedness (no mirroring): x cross y = z in both spaces', () => {
    const x = sourceToThreeDirection(1, 0, 0, new Vector3());
    const y = sourceToThreeDirection(0, 1, 0, new Vector3());
    const z = sourceToThreeDirection(0, 0, 1, new Vector3());
    assert.ok(new Vector3().crossVectors(x, y).equals(z));
  });

  it('round-trips positions and directions, writing into a THREE.Vector3', () => {
    const v = new Vector3();
    assert.equal(sourceToThreePosition(128, -64, 32, v, 16), v);
    assert.deepEqual(v.toArray(), [8, 2, 4]);
    assert.deepEqual(threeToSourcePosition(v.x, v.y, v.z, { x: 0, y: 0, z: 0 }, 16), { x: 128, y: -64, z: 32 });
    const d = threeToSourceDirection(0.6, 0, -0.8, { x: 0, y: 0, z: 0 });
    assert.deepEqual(d, { x: 0.6, y: 0.8, z: 0 });
    assert.deepEqual(sourceToThreeDirection(d.x, d.y, d.z, { x: 0, y: 0, z: 0 }), { x: 0.6, y: 0, z: -0.8 });
  });

  it('never produces -0 from a zero coordinate', () => {
    const v = sourceToThreePosition(0, 0, 0, { x: 1, y: 1, z: 1 });
    assert.ok(Object.is(v.z, 0));
    assert.ok(Object.is(threeToSourcePosition(0, 0, 0, { x: 1, y: 1, z: 1 }).y, 0));
  });

  it('scales metres: 1 Source unit is 1 inch', () => {
    assert.equal(SOURCE_UNIT_METRES, 0.0254);
    assert.ok(Math.abs(SOURCE_UNITS_PER_METRE - 39.37007874015748) < 1e-12);
    const v = sourceToThreePosition(100, 0, 0, new Vector3(), SOURCE_UNITS_PER_METRE);
    assert.ok(Math.abs(v.x - 2.54) < 1e-12, '100 units are 2.54 m');
    assert.throws(() => sourceToThreePosition(0, 0, 0, v, 0), /space: scale must be a positive/);
    assert.throws(() => threeToSourcePosition(0, 0, 0, v, NaN), RangeError);
  });

  it('reorders a cube to three face order [+X, -X, +Y, -Y, +Z, -Z]', () => {
    assert.deepEqual([...THREE_FACE_FROM_SOURCE], [0, 1, 4, 5, 3, 2]);
    const src = Float32Array.from({ length: 18 }, (_, i) => 10 * Math.floor(i / 3) + (i % 3));
    const out = cubeToThreeFaceOrder(src);
    assert.ok(out instanceof Float32Array);
    assert.deepEqual(Array.from(out), [0, 1, 2, 10, 11, 12, 40, 41, 42, 50, 51, 52, 30, 31, 32, 20, 21, 22]);
    const into = new Float64Array(18);
    assert.equal(cubeToThreeFaceOrder(src, into), into);
    assert.throws(() => cubeToThreeFaceOrder(src, src), /in place/);
    assert.throws(() => cubeToThreeFaceOrder(new Float32Array(6)), RangeError);
  });

  it('agrees with the direction mapping: the face each three axis looks at', () => {
    // Three face k faces three axis a_k; the Source face it takes must face the same world direction.
    const axes = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
    for (let k = 0; k < 6; k++) {
      const s = threeToSourceDirection(...axes[k], { x: 0, y: 0, z: 0 });
      assert.deepEqual([s.x, s.y, s.z], axes[THREE_FACE_FROM_SOURCE[k]], `three face ${k}`);
    }
  });
});
