/**
 * Local lights of a leafcube 1.1 LightingResult for the three.js layer: packing for the shader (21 vec4: header
 * count, scale; then per light position+type, direction+radius, color, constant/linear/quadratic,
 * stopdot/stopdot2/exponent; three world space, positions in scene units), the shader's formula on the CPU
 * (Source space), result helpers and style-change checks.
 * @module leafcube-client/three/lights
 */

import type { LightingResult } from '../core.js';

/** The most local lights per entity: 4. */
export declare const MAX_LOCAL_LIGHTS: 4;
/** vec4s per packed light: 5. */
export declare const LIGHT_VEC4S: 5;
/** vec4s of a packed set (header + 4 lights): 21. */
export declare const PACKED_LIGHTS_VEC4S: 21;
/** Floats of a packed set: 84. */
export declare const PACKED_LIGHTS_FLOATS: 84;
/** LightingResult.type values. */
export declare const LIGHT_TYPE: Readonly<{ SURFACE: 0; POINT: 1; SPOT: 2; SUN: 3 }>;

/** The LightingResult fields the three.js layer reads (the core's class, or a plain object with these arrays). */
export interface LightingResultLike {
  leaf: number;
  lit: boolean;
  /** 0..4 */
  count: number;
  folded?: number;
  candidates?: number;
  /** 18: the 1.0 cube alone */
  ambientCube: Float32Array;
  /** 18: the folded cube the shader uses */
  cube: Float32Array;
  index: Int32Array;
  /** 0 surface, 1 point, 2 spot, 3 sun */
  type: Int32Array;
  /** 12, Source units */
  position: Float32Array;
  /** 12, unit normals (spot axis, surface normal, direction the sun's light travels) */
  direction: Float32Array;
  /** 12, linear: intensity x style value */
  color: Float32Array;
  /** 16: constant, linear, quadratic, radius */
  attenuation: Float32Array;
  /** 12: stopdot, stopdot2, exponent */
  cone: Float32Array;
  score: Float64Array;
  /** 2 words: bit s set for every non-zero style touched */
  styleMask: Uint32Array;
}

/** The parts of LightStyles a style check reads. */
export interface LightStylesVersion {
  readonly version: number;
  readonly changedAt: Int32Array;
}

/** A new empty core LightingResult (what computeLighting requires). */
export declare function createLightingResult(): LightingResult;
/** Copies every field (no allocation). */
export declare function copyLightingResult<T extends LightingResultLike>(from: LightingResultLike, to: T): T;
/** Makes `out` a cube-only result (both cubes = cube, count 0, no style). */
export declare function setCubeOnlyResult<T extends LightingResultLike>(out: T, leaf: number, lit: boolean, cube: ArrayLike<number>): T;
/** Packs the local lights (Source -> three world space, positions / scale) into 84 floats. */
export declare function packLocalLights<T extends Float32Array | Float64Array | number[]>(
  result: LightingResultLike,
  scale: number,
  out: T,
  offset?: number,
): T;
/** packLocalLights with the scale already at out[offset + 1] (no float argument: no boxing). */
export declare function packLocalLightsAt<T extends Float32Array | Float64Array | number[]>(
  result: LightingResultLike,
  out: T,
  offset: number,
): T;
/** The shader's local-light diffuse term at P (Source units) with unit normal N (Source axes): writes r, g, b. */
export declare function evaluateLocalLights<T extends Float32Array | Float64Array | number[]>(
  result: LightingResultLike,
  px: number,
  py: number,
  pz: number,
  nx: number,
  ny: number,
  nz: number,
  out: T,
): T;
/** Whether a style the result touched changed after `version`. */
export declare function touchedStyleChanged(
  result: { styleMask: Uint32Array },
  styles: LightStylesVersion | null | undefined,
  version: number,
): boolean;
/** touchedStyleChanged for a two-word mask at `offset` of `mask`. */
export declare function styleMaskChanged(
  mask: Uint32Array,
  offset: number,
  styles: LightStylesVersion | null | undefined,
  version: number,
): boolean;
/** "#index type rgb r g b score s" for local light i. */
export declare function describeLocalLight(result: LightingResultLike, i: number): string;
