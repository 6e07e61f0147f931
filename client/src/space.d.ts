/**
 * Conversions between Source space (Z up) and three.js space (Y up): three = (src.x, src.z, -src.y).
 * `scale` is Source units per scene unit (1 unit = 1 inch = 0.0254 m).
 * @module leafcube-client/space
 */

/** Anything with writable x, y, z (a THREE.Vector3 or a plain object). */
export interface XYZ {
  x: number;
  y: number;
  z: number;
}

/** Metres per Source unit (0.0254: 1 unit = 1 inch). */
export declare const SOURCE_UNIT_METRES: number;
/** Source units per metre (about 39.37): the `scale` for a scene in metres. */
export declare const SOURCE_UNITS_PER_METRE: number;
/** For each three.js cube face [+X, -X, +Y, -Y, +Z, -Z], the Source face it takes: [0, 1, 4, 5, 3, 2]. */
export declare const THREE_FACE_FROM_SOURCE: readonly number[];

/** A Source position to three.js scene space: (x, z, -y) / scale. */
export declare function sourceToThreePosition<T extends XYZ>(x: number, y: number, z: number, target: T, scale?: number): T;
/** A three.js scene position to Source: (x, -z, y) * scale. */
export declare function threeToSourcePosition<T extends XYZ>(x: number, y: number, z: number, target: T, scale?: number): T;
/** A Source direction (normal) to three.js: (x, z, -y). */
export declare function sourceToThreeDirection<T extends XYZ>(x: number, y: number, z: number, target: T): T;
/** A three.js direction (normal) to Source: (x, -z, y). */
export declare function threeToSourceDirection<T extends XYZ>(x: number, y: number, z: number, target: T): T;
/**
 * Reorders an 18-value cube from Source face order to three.js face order (not in place).
 * @returns out (default: a new Float32Array(18))
 */
export declare function cubeToThreeFaceOrder<T extends Float32Array | Float64Array | number[] = Float32Array>(
  srcCube: ArrayLike<number>,
  out?: T,
): T;
