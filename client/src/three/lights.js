/**
 * The local lights of a leafcube 1.1 `LightingResult` for the three.js layer: how they are packed for the shader
 * (per entity in the uniform block, per instance in a data texture), the shader's formula on the CPU, and the
 * helpers an entity needs (a result of its own, style change checks).
 *
 * A LightingResult (client/src/core.js, `sidecar.computeLighting(x, y, z, out)`) holds, in Source space, the
 * folded cube and up to four local lights. Per pixel at surface point P with unit normal N (both Source space),
 * each local light i adds (the per-pixel terms of the spec's "Lighting at a point",
 * pipeline/leafcube/sidecar/__init__.py):
 *
 *     D = (position - P) / d, d = |position - P|         (sun: D = -direction)
 *     dist = 1 / (c + l d + q d^2)                        (surface: 1 / max(1, d^2); sun: 1); 0 when radius > 0, d > radius
 *     dot = -(D . direction)
 *     cone = 0 if dot <= stopdot2, 1 if dot >= stopdot, else ((dot - stopdot2) / (stopdot - stopdot2))^exponent
 *            (surface: cone = dot where dot > 0.01, else 0: FORMAT.constants.surfaceEmitterMin)
 *     diffuse += color * dist * cone * max(0, N . D)
 *
 * Distances are in Source units. The packed form is in three.js world space and scene units (positions divided by
 * the entity's `scale`, Source units per scene unit, and the scale itself stored so the shader measures `d` in
 * Source units again). Dot products do not change under the Source -> three rotation (x, y, z) -> (x, z, -y).
 *
 * Packed layout ({@link PACKED_LIGHTS_FLOATS} = 84 floats, 21 vec4):
 *
 *     vec4 0            count, scale, 0, 0
 *     vec4 1 + 5i + 0   position x, y, z (three world, scene units), type (0 surface, 1 point, 2 spot, 3 sun)
 *     vec4 1 + 5i + 1   direction x, y, z (three, unit), radius (Source units; 0: none)
 *     vec4 1 + 5i + 2   color r, g, b (linear), 0
 *     vec4 1 + 5i + 3   constant, linear, quadratic attenuation, 0
 *     vec4 1 + 5i + 4   stopdot, stopdot2, exponent, 0
 *
 * Unused lights are zeros.
 *
 * @module leafcube-client/three/lights
 */

import { LightingResult } from '../core.js';
import { FORMAT } from '../format.js';

const SURFACE_EMITTER_MIN = FORMAT.constants.surfaceEmitterMin;

/** The most local lights per entity (the engine's four). */
export const MAX_LOCAL_LIGHTS = FORMAT.constants.localLights;
/** vec4s per packed light. */
export const LIGHT_VEC4S = 5;
/** vec4s of one packed set: the header and four lights (21). */
export const PACKED_LIGHTS_VEC4S = 1 + MAX_LOCAL_LIGHTS * LIGHT_VEC4S;
/** Floats of one packed set (84). */
export const PACKED_LIGHTS_FLOATS = 4 * PACKED_LIGHTS_VEC4S;

/** Light types as in LightingResult.type. */
export const LIGHT_TYPE = Object.freeze({ SURFACE: 0, POINT: 1, SPOT: 2, SUN: 3 });
const TYPE_NAMES = Object.freeze(['surface', 'point', 'spot', 'sun']);

/**
 * @typedef {object} LightingResultLike The fields of a core LightingResult the three.js layer reads (a plain
 *   object with these typed arrays works too, e.g. a hand-made one in a test, for everything but computeLighting).
 * @property {number} leaf
 * @property {boolean} lit
 * @property {number} count 0..4
 * @property {number} [folded]
 * @property {number} [candidates]
 * @property {Float32Array} ambientCube 18
 * @property {Float32Array} cube 18: the folded cube
 * @property {Int32Array} index 4
 * @property {Int32Array} type 4
 * @property {Float32Array} position 12 (Source units)
 * @property {Float32Array} direction 12
 * @property {Float32Array} color 12
 * @property {Float32Array} attenuation 16: constant, linear, quadratic, radius
 * @property {Float32Array} cone 12: stopdot, stopdot2, exponent
 * @property {Float64Array} score 4
 * @property {Uint32Array} styleMask 2
 */

/**
 * A new empty LightingResult (the core's class, which `sidecar.computeLighting` requires): count 0, index and type
 * -1. Keep one per entity and reuse it.
 * @returns {LightingResult}
 * @example
 * const result = createLightingResult();
 * sidecar.computeLighting(x, y, z, result);
 */
export function createLightingResult() {
  return new LightingResult();
}

/**
 * Copies one LightingResult(-like) into another (no allocation).
 * @template {LightingResultLike} T
 * @param {LightingResultLike} from
 * @param {T} to
 * @returns {T} to
 */
export function copyLightingResult(from, to) {
  checkCount(from.count, 'copyLightingResult');
  to.leaf = from.leaf;
  to.lit = from.lit;
  to.count = from.count;
  to.folded = from.folded ?? 0;
  to.candidates = from.candidates ?? from.count;
  to.ambientCube.set(from.ambientCube);
  to.cube.set(from.cube);
  to.index.set(from.index);
  to.type.set(from.type);
  to.position.set(from.position);
  to.direction.set(from.direction);
  to.color.set(from.color);
  to.attenuation.set(from.attenuation);
  to.cone.set(from.cone);
  to.score.set(from.score);
  to.styleMask.set(from.styleMask);
  return to;
}

/**
 * Makes `out` the cube-only result of a 1.0 lookup: both cubes = `cube`, no local light, no style touched.
 * @template {LightingResultLike} T
 * @param {T} out
 * @param {number} leaf
 * @param {boolean} lit
 * @param {ArrayLike<number>} cube 18 linear values, Source face order
 * @returns {T} out
 */
export function setCubeOnlyResult(out, leaf, lit, cube) {
  out.leaf = leaf;
  out.lit = lit;
  out.count = 0;
  out.folded = 0;
  out.candidates = 0;
  for (let j = 0; j < 18; j++) {
    out.ambientCube[j] = cube[j];
    out.cube[j] = cube[j];
  }
  out.index.fill(-1);
  out.type.fill(-1);
  out.styleMask[0] = 0;
  out.styleMask[1] = 0;
  return out;
}

/**
 * @param {number} count
 * @param {string} where
 */
function checkCount(count, where) {
  if (!(Number.isInteger(count) && count >= 0 && count <= MAX_LOCAL_LIGHTS)) {
    throw new RangeError(`${where}: count must be an integer in [0, ${MAX_LOCAL_LIGHTS}], got ${count}`);
  }
}

/**
 * Packs the local lights of a result for the shader (layout in the module description): Source positions and
 * directions to three.js world space, positions in scene units. No allocation.
 * @template {Float32Array | Float64Array | number[]} T
 * @param {LightingResultLike} result
 * @param {number} scale Source units per scene unit (1, or SOURCE_UNITS_PER_METRE for metres)
 * @param {T} out receives {@link PACKED_LIGHTS_FLOATS} values from `offset`
 * @param {number} [offset=0]
 * @returns {T} out
 * @example
 * const packed = packLocalLights(result, SOURCE_UNITS_PER_METRE, new Float32Array(PACKED_LIGHTS_FLOATS));
 */
export function packLocalLights(result, scale, out, offset = 0) {
  if (!(Number.isFinite(scale) && scale > 0)) {
    throw new RangeError(`packLocalLights: scale must be a positive finite number of Source units per scene unit, got ${scale}`);
  }
  out[offset + 1] = scale;
  return packLocalLightsAt(result, out, offset);
}

/**
 * {@link packLocalLights} with the scale already stored at `out[offset + 1]` (and used as stored, so a Float32Array
 * gets positions divided by the float32 scale the shader multiplies by). No double crosses a call boundary here:
 * V8 boxes a float argument of a call it does not inline, and this runs once per entity update.
 * @template {Float32Array | Float64Array | number[]} T
 * @param {LightingResultLike} result
 * @param {T} out
 * @param {number} offset
 * @returns {T} out
 */
export function packLocalLightsAt(result, out, offset) {
  const scale = out[offset + 1];
  if (!(scale > 0 && scale < Infinity)) {
    throw new RangeError(`packLocalLights: scale must be a positive finite number of Source units per scene unit, got ${scale}`);
  }
  const count = result.count;
  checkCount(count, 'packLocalLights');
  out[offset] = count;
  out[offset + 2] = 0;
  out[offset + 3] = 0;
  const { type, position, direction, color, attenuation, cone } = result;
  for (let i = 0; i < MAX_LOCAL_LIGHTS; i++) {
    const o = offset + 4 + 4 * LIGHT_VEC4S * i;
    if (i >= count) {
      for (let k = 0; k < 4 * LIGHT_VEC4S; k++) out[o + k] = 0;
      continue;
    }
    const p = 3 * i;
    const a = 4 * i;
    // Source (x, y, z) -> three (x, z, -y); positions / scale.
    out[o] = position[p] / scale;
    out[o + 1] = position[p + 2] / scale;
    out[o + 2] = (0 - position[p + 1]) / scale;
    out[o + 3] = type[i];
    out[o + 4] = direction[p];
    out[o + 5] = direction[p + 2];
    out[o + 6] = 0 - direction[p + 1];
    out[o + 7] = attenuation[a + 3];
    out[o + 8] = color[p];
    out[o + 9] = color[p + 1];
    out[o + 10] = color[p + 2];
    out[o + 11] = 0;
    out[o + 12] = attenuation[a];
    out[o + 13] = attenuation[a + 1];
    out[o + 14] = attenuation[a + 2];
    out[o + 15] = 0;
    out[o + 16] = cone[p];
    out[o + 17] = cone[p + 1];
    out[o + 18] = cone[p + 2];
    out[o + 19] = 0;
  }
  return out;
}

/**
 * The shader's local-light term on the CPU, in Source space (for tests and tools): the diffuse light the local
 * lights of `result` add at surface point P with unit normal N. Allocates nothing.
 * @template {Float32Array | Float64Array | number[]} T
 * @param {LightingResultLike} result
 * @param {number} px P in Source units
 * @param {number} py
 * @param {number} pz
 * @param {number} nx N, Source axes, unit length
 * @param {number} ny
 * @param {number} nz
 * @param {T} out receives r, g, b (added to nothing: overwritten)
 * @returns {T} out
 * @example
 * evaluateLocalLights(entity.lighting, p.x, p.y, p.z, 0, 0, 1, rgb); // what an upward face at p gets
 */
export function evaluateLocalLights(result, px, py, pz, nx, ny, nz, out) {
  let r = 0;
  let g = 0;
  let b = 0;
  const { type, position, direction, color, attenuation, cone } = result;
  for (let i = 0, n = result.count; i < n; i++) {
    const p = 3 * i;
    const a = 4 * i;
    const t = type[i];
    const ax = direction[p];
    const ay = direction[p + 1];
    const az = direction[p + 2];
    let ux;
    let uy;
    let uz;
    let dist;
    if (t === LIGHT_TYPE.SUN) {
      ux = 0 - ax;
      uy = 0 - ay;
      uz = 0 - az;
      dist = 1;
    } else {
      const dx = position[p] - px;
      const dy = position[p + 1] - py;
      const dz = position[p + 2] - pz;
      const d2 = dx * dx + dy * dy + dz * dz;
      const d = Math.sqrt(d2);
      if (d === 0) continue;
      ux = dx / d;
      uy = dy / d;
      uz = dz / d;
      const radius = attenuation[a + 3];
      if (radius > 0 && d > radius) continue;
      if (t === LIGHT_TYPE.SURFACE) dist = 1 / Math.max(1, d2);
      else {
        const den = attenuation[a] + attenuation[a + 1] * d + attenuation[a + 2] * d2;
        if (!(den > 0)) continue;
        dist = 1 / den;
      }
    }
    const dot = -(ux * ax + uy * ay + uz * az);
    let k;
    if (t === LIGHT_TYPE.SURFACE) {
      // The emitter cosine itself, 0 where the face is seen at most SURFACE_EMITTER_MIN (0.01) edge-on: a
      // threshold, as the engine and the shader cut it, not the spot's ramp.
      if (!(dot > SURFACE_EMITTER_MIN)) continue;
      k = dot;
    } else {
      const stopdot = cone[p];
      const stopdot2 = cone[p + 1];
      if (dot <= stopdot2) continue;
      else if (dot >= stopdot) k = 1;
      else k = ((dot - stopdot2) / (stopdot - stopdot2)) ** cone[p + 2];
    }
    const lambert = nx * ux + ny * uy + nz * uz;
    if (!(lambert > 0)) continue;
    const w = dist * k * lambert;
    r += color[p] * w;
    g += color[p + 1] * w;
    b += color[p + 2] * w;
  }
  out[0] = r;
  out[1] = g;
  out[2] = b;
  return out;
}

/**
 * Whether a style touched by a lighting result changed after `version` (LightingResult.styleMask: bit s set and
 * `styles.changedAt[s] > version`). Allocates nothing.
 * @param {{ styleMask: Uint32Array }} result
 * @param {{ version: number, changedAt: Int32Array } | null | undefined} styles the sidecar's LightStyles
 * @param {number} version the LightStyles version the result was computed at
 * @returns {boolean}
 * @example
 * if (sidecar.lightStyles.advance(t) && touchedStyleChanged(result, sidecar.lightStyles, litAt)) relight();
 */
export function touchedStyleChanged(result, styles, version) {
  return styleMaskChanged(result.styleMask, 0, styles, version);
}

/**
 * {@link touchedStyleChanged} for a style mask stored at `offset` of a word array (two words: styles 0-31, 32-63),
 * e.g. {@link InstanceLights#styleMask}.
 * @param {Uint32Array} mask
 * @param {number} offset index of the first word
 * @param {{ version: number, changedAt: Int32Array } | null | undefined} styles
 * @param {number} version
 * @returns {boolean}
 */
export function styleMaskChanged(mask, offset, styles, version) {
  if (styles === null || styles === undefined || styles.version === version) return false;
  const changedAt = styles.changedAt;
  for (let w = 0; w < 2; w++) {
    let m = mask[offset + w] | 0;
    while (m !== 0) {
      const low = m & -m;
      const s = (w << 5) | (31 - Math.clz32(low));
      if (changedAt[s] > version) return true;
      m ^= low;
    }
  }
  return false;
}

/**
 * A one-line description of local light i of a result (for HUDs and logs): index, type, colour, score.
 * @param {LightingResultLike} result
 * @param {number} i 0 .. count-1
 * @returns {string} e.g. "#12 point rgb 0.812 0.650 0.420 score 0.6934"
 */
export function describeLocalLight(result, i) {
  checkCount(i, 'describeLocalLight');
  const c = result.color;
  const name = TYPE_NAMES[result.type[i]] ?? `type ${result.type[i]}`;
  return `#${result.index[i]} ${name} rgb ${c[3 * i].toFixed(3)} ${c[3 * i + 1].toFixed(3)} ${c[3 * i + 2].toFixed(3)} ` +
    `score ${Number(result.score[i]).toPrecision(4)}`;
}
