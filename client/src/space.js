/**
 * Conversions between Source space (right-handed, Z up, +X forward, +Y left) and three.js space (right-handed,
 * Y up): `three = (src.x, src.z, -src.y)`. Swapping y and z alone would mirror the map.
 *
 * Lengths: this module takes 1 Source unit = 1 inch = 0.0254 m (Valve's map scale; the "16 units per foot" often
 * quoted is the character scale, 0.75 inch a unit: pass your own `scale` for it). `scale` below is the number of
 * Source units per scene unit: 1 when the scene is in Source units, {@link SOURCE_UNITS_PER_METRE} (about 39.37)
 * when the scene is in metres. Directions (normals) carry no scale. Keep lighting maths (the lookup's +1 in the
 * weight) in Source units: convert a scene position to Source before calling `sampleAmbientCube`.
 *
 * No three.js import: `target` is anything with writable `x`, `y`, `z` (a THREE.Vector3 or a plain object).
 *
 * @module leafcube-client/space
 */

/** Metres per Source unit (1 unit = 1 inch). */
export const SOURCE_UNIT_METRES = 0.0254;
/** Source units per metre (about 39.37): the `scale` for a scene in metres. */
export const SOURCE_UNITS_PER_METRE = 1 / 0.0254;

/**
 * For each three.js cube face [+X, -X, +Y, -Y, +Z, -Z], the Source face it takes
 * (Source order +X, -X, +Y, -Y, +Z, -Z): three +Y is Source +Z, three +Z is Source -Y.
 */
export const THREE_FACE_FROM_SOURCE = Object.freeze([0, 1, 4, 5, 3, 2]);

/**
 * @typedef {{ x: number, y: number, z: number }} XYZ
 */

/**
 * @param {number} scale
 */
function checkScale(scale) {
  if (!(Number.isFinite(scale) && scale > 0)) {
    throw new RangeError(`space: scale must be a positive finite number of Source units per scene unit, got ${scale}`);
  }
}

/**
 * A Source position to three.js scene space: `(x, z, -y) / scale`.
 * @template {XYZ} T
 * @param {number} x Source x
 * @param {number} y Source y
 * @param {number} z Source z
 * @param {T} target receives the result (e.g. a THREE.Vector3)
 * @param {number} [scale=1] Source units per scene unit
 * @returns {T} target
 * @example
 * sourceToThreePosition(128, 64, 32, new THREE.Vector3(), SOURCE_UNITS_PER_METRE); // metres
 */
export function sourceToThreePosition(x, y, z, target, scale = 1) {
  checkScale(scale);
  target.x = x / scale;
  target.y = z / scale;
  target.z = (0 - y) / scale;
  return target;
}

/**
 * A three.js scene position to Source: `(x, -z, y) * scale`.
 * @template {XYZ} T
 * @param {number} x scene x
 * @param {number} y scene y
 * @param {number} z scene z
 * @param {T} target receives the Source position
 * @param {number} [scale=1] Source units per scene unit
 * @returns {T} target
 * @example
 * const p = threeToSourcePosition(mesh.position.x, mesh.position.y, mesh.position.z, {x: 0, y: 0, z: 0}, scale);
 * sidecar.sampleAmbientCube(p.x, p.y, p.z, cube);
 */
export function threeToSourcePosition(x, y, z, target, scale = 1) {
  checkScale(scale);
  target.x = x * scale;
  target.y = (0 - z) * scale;
  target.z = y * scale;
  return target;
}

/**
 * A Source direction (a normal) to three.js: `(x, z, -y)`, no scale.
 * @template {XYZ} T
 * @param {number} x
 * @param {number} y
 * @param {number} z
 * @param {T} target
 * @returns {T} target
 */
export function sourceToThreeDirection(x, y, z, target) {
  target.x = x;
  target.y = z;
  target.z = 0 - y;
  return target;
}

/**
 * A three.js direction (a normal) to Source: `(x, -z, y)`, no scale.
 * @template {XYZ} T
 * @param {number} x
 * @param {number} y
 * @param {number} z
 * @param {T} target
 * @returns {T} target
 */
export function threeToSourceDirection(x, y, z, target) {
  target.x = x;
  target.y = 0 - z;
  target.z = y;
  return target;
}

/**
 * Reorders an 18-value ambient cube from Source face order to three.js face order [+X, -X, +Y, -Y, +Z, -Z]
 * (three face k takes Source face {@link THREE_FACE_FROM_SOURCE}[k]; each face r, g, b). Values are not changed.
 * `out` must not be `srcCube` itself.
 * @template {Float32Array | Float64Array | number[]} T
 * @param {ArrayLike<number>} srcCube 18 values in Source face order
 * @param {T} [out] receives 18 values (default: a new Float32Array(18))
 * @returns {T} out
 */
export function cubeToThreeFaceOrder(srcCube, out = /** @type {T} */ (new Float32Array(18))) {
  if (srcCube.length < 18 || out.length < 18) {
    throw new RangeError('space: cubeToThreeFaceOrder needs 18 values in and out');
  }
  if (/** @type {unknown} */ (out) === srcCube) throw new Error('space: cubeToThreeFaceOrder cannot work in place');
  for (let face = 0; face < 6; face++) {
    const from = 3 * THREE_FACE_FROM_SOURCE[face];
    out[3 * face] = srcCube[from];
    out[3 * face + 1] = srcCube[from + 1];
    out[3 * face + 2] = srcCube[from + 2];
  }
  return out;
}
