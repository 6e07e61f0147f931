/**
 * leafcube client lighting (sidecar format 1.1): the world lights the engine adds on top of the leaf ambient cube,
 * evaluated at a point exactly as the format's "Lighting at a point" prescribes (pipeline/leafcube/sidecar/__init__.py), and
 * the light styles (animated and switchable lights) that scale them.
 *
 * - {@link LightingResult}: what `AmbientSidecar#computeLighting` writes: up to four local lights for the shader
 *   and the cube with every other candidate folded in. Preallocated typed arrays; keep one per entity.
 * - {@link LightStyles}: the 64 style values (`sidecar.lightStyles`), played from the manifest's patterns at
 *   10 characters a second, or set by hand.
 * - {@link WorldLights}: the validated light arrays of one sidecar and the evaluation itself. `AmbientSidecar`
 *   builds it; most code never touches it.
 *
 * The light selection (which lights are candidates, the ranking, the fold into the cube) is the reading of the
 * public evidence that the format marks **[inferred]**: Valve's own selection code is not public. It is exactly
 * what `leafcube replay` recomputes, so traces recorded here can be checked bit for bit (but for `t ** exponent`).
 *
 * No three.js dependency.
 *
 * @module leafcube-client/lighting
 */

import { FORMAT } from './format.js';

// The format's shared constants (pipeline/leafcube/sidecar/format.py, generated into ./format.js): one declaration
// for the Python reference, the schema and this client.
const CONSTANTS = FORMAT.constants;

/** World light type 0: a surface (emissive face) light; a spot with the emitter cosine and 1 / max(1, d^2). */
export const LIGHT_SURFACE = CONSTANTS.lightTypes.surface;
/** World light type 1: a point light, 1 / (c + l d + q d^2). */
export const LIGHT_POINT = CONSTANTS.lightTypes.point;
/** World light type 2: a spotlight (a point light times the cone term). */
export const LIGHT_SPOT = CONSTANTS.lightTypes.spot;
/** World light type 3: a skylight (the sun), directional, only in leafs that see the sky. */
export const LIGHT_SKY = CONSTANTS.lightTypes.sky;
/** The most local lights a point gets (the engine shades up to four per model). */
export const MAX_LOCAL_LIGHTS = CONSTANTS.localLights;
/** The number of light styles (0..63). */
export const LIGHT_STYLE_COUNT = CONSTANTS.lightStyleCount;
/** Light style patterns play at this many characters a second ([inferred]). */
export const LIGHT_STYLE_RATE = CONSTANTS.lightStyleRate;
/** lightInfo flag 0x1 DWL_FLAGS_INAMBIENTCUBE: the light is already in the leaf cube where the leaf is lit. */
export const LIGHT_FLAG_IN_AMBIENT_CUBE = CONSTANTS.lightFlags.inAmbientCube;
/** leafVis flags: LEAF_FLAGS_SKY (0x1) and LEAF_FLAGS_SKY2D (0x4); the sun reaches a leaf with either. */
export const LEAF_FLAGS_SKY = CONSTANTS.leafFlags.sky;
/** leafVis flag LEAF_FLAGS_RADIAL (0x2). */
export const LEAF_FLAGS_RADIAL = CONSTANTS.leafFlags.radial;
/** leafVis flag LEAF_FLAGS_SKY2D (0x4). */
export const LEAF_FLAGS_SKY2D = CONSTANTS.leafFlags.sky2d;
/**
 * A surface light is not a candidate where its emitter cosine `e = -D . normal` is <= this (0.01, float64): the
 * engine's cut for a face seen edge-on (`ON_EPSILON / 10` in VRAD's copy of `Engine_WorldLightAngle`).
 */
const SURFACE_EMITTER_MIN = CONSTANTS.surfaceEmitterMin;
/** The light types are 0..LIGHT_TYPE_MAX. */
const LIGHT_TYPE_MAX = Math.max(...Object.values(CONSTANTS.lightTypes));
/** The testing style (63): always 'a' (off) unless set. */
const TESTING_STYLE = CONSTANTS.testingStyle;
/** Values per light in WorldLights' parameters: the 16 of lightParams, then the cone cut (coneCut). */
const LIGHT_STRIDE = 17;
/** Values per candidate in WorldLights' scratch: ux, uy, uz, cr, cg, cb, score, light. */
const CAND = 8;
/** Where a slot list entry keeps the light, the quadratic-only flag and the type (see listEntry). */
const ENTRY_LIGHT_SHIFT = 9;
const ENTRY_QUADRATIC = 1 << 8;
const ENTRY_TYPE_SHIFT = 6;

/**
 * The engine's built-in style patterns (Source SDK 2013 `world.cpp`, `CWorld::Precache`): style 0 "m" (constant),
 * 1..12 animated, 63 "a" (off, the testing style). Any other style defaults to "m". From the format's
 * `builtinPatterns`: 1 flicker (first variety), 2 slow strong pulse, 3 candle (first variety), 4 fast strobe,
 * 5 gentle pulse 1, 6 flicker (second variety), 7 candle (second variety), 8 candle (third variety), 9 slow strobe
 * (fourth variety), 10 fluorescent flicker, 11 slow pulse not fade to black, 12 underwater light mutation.
 * @type {Readonly<Record<number, string>>}
 */
export const BUILTIN_LIGHT_STYLES = Object.freeze({
  ...Object.fromEntries(CONSTANTS.builtinPatterns.map((pattern, style) => [style, pattern])),
  [TESTING_STYLE]: 'a',
});

const PATTERN = /^[a-z]+$/;

/** `CHAR_VALUE[c - 97] === (c - 97) * 22 / 264`, in float64, for 'a'..'z'. */
const CHAR_VALUE = new Float64Array(26);
for (let i = 0; i < 26; i++) CHAR_VALUE[i] = (i * 22) / 264;

/**
 * The value of a style pattern character: `(c - 'a') * 22 / 264` in float64 ('a' = 0, 'm' = 1, 'z' = 550 / 264).
 * @param {string} char one character 'a'..'z'
 * @returns {number}
 * @throws {RangeError} "LightStyles: ..." for anything else
 */
export function lightStyleValue(char) {
  if (typeof char !== 'string' || char.length !== 1 || !PATTERN.test(char)) {
    throw new RangeError(`LightStyles: a style character is one of 'a'..'z', got ${JSON.stringify(char)}`);
  }
  return CHAR_VALUE[char.charCodeAt(0) - 97];
}

/**
 * @typedef {object} LightStyleEntry One entry of the manifest's `lightStyles` (format 1.1).
 * @property {number} style 1..63
 * @property {string} pattern the default pattern, 'a'..'z'
 * @property {boolean} startsOn false: the style starts off ('a') until switched on
 * @property {readonly string[]} targetnames the light entities with this style
 */

/**
 * Why a manifest `lightStyles` value is invalid, or null when it is valid (an array of entries with styles
 * 1..63, strictly ascending, non-empty 'a'..'z' patterns, boolean startsOn, and string targetnames).
 * @param {unknown} entries
 * @returns {string | null}
 */
export function lightStylesProblem(entries) {
  if (!Array.isArray(entries)) return 'lightStyles must be an array';
  let previous = 0;
  for (let i = 0; i < entries.length; i++) {
    const e = entries[i];
    const where = `lightStyles[${i}]`;
    if (typeof e !== 'object' || e === null || Array.isArray(e)) return `${where} must be an object`;
    if (!(Number.isInteger(e.style) && e.style >= 1 && e.style < LIGHT_STYLE_COUNT)) {
      return `${where}.style must be an integer in 1..${LIGHT_STYLE_COUNT - 1}, got ${JSON.stringify(e.style)}`;
    }
    if (e.style <= previous) return `${where}.style ${e.style} does not ascend (after ${previous})`;
    previous = e.style;
    if (typeof e.pattern !== 'string' || !PATTERN.test(e.pattern)) {
      return `${where}.pattern must be a non-empty string of 'a'..'z', got ${JSON.stringify(e.pattern)}`;
    }
    if (typeof e.startsOn !== 'boolean') return `${where}.startsOn must be a boolean`;
    if (!Array.isArray(e.targetnames) || !e.targetnames.every((/** @type {unknown} */ t) => typeof t === 'string')) {
      return `${where}.targetnames must be an array of strings`;
    }
  }
  return null;
}

/**
 * The 64 light style values a sidecar's lights are scaled by, and their animation.
 *
 * Initial state (time 0): each style of the manifest's `lightStyles` plays its `pattern` when `startsOn`, else it
 * is 'a' (0); the built-in styles 1..12 play their {@link BUILTIN_LIGHT_STYLES} pattern; style 0 and every other
 * style are 'm' (1.0), style 63 'a' (0). A pattern plays at {@link LIGHT_STYLE_RATE} characters a second from the
 * time it was set (0 for the initial patterns): at time t the character is
 * `pattern[floor((t - start) * 10) mod length]`, and its value `(c - 'a') * 22 / 264` ('m' = 1.0). The animation
 * and the value scale are [inferred] (see the format spec).
 *
 * `version` counts the changes: each call that changes at least one value increments it once, and sets
 * `changedAt[s]` to it for every style `s` that changed. An entity lit at version `v` with
 * `LightingResult#styleMask` needs re-lighting when a style `s` of its mask has `changedAt[s] > v`.
 *
 * Errors are thrown with a "LightStyles: " prefix.
 *
 * @example
 * const styles = sidecar.lightStyles;          // made from manifest.lightStyles
 * styles.setOn('lamp_hall', false);            // the hall lamps off ('a'), by their targetname
 * styles.setPattern(32, 'mmamammmmammamamaaamammma');  // a fluorescent flicker, from now
 * styles.setValue(33, 0.5);                    // half brightness, not animated
 * function frame(seconds) {
 *   styles.advance(seconds);                   // absolute time since the start
 *   for (const e of entities) {
 *     const m = e.lighting.styleMask;           // from the entity's last computeLighting
 *     if (e.moved || stylesChanged(m, e.litAtVersion)) {
 *       sidecar.computeLighting(e.x, e.y, e.z, e.lighting);
 *       e.litAtVersion = styles.version;
 *     }
 *   }
 * }
 * function stylesChanged(mask, version) {
 *   for (let s = 1; s < 64; s++) {
 *     if ((mask[s >> 5] >>> (s & 31)) & 1 && styles.changedAt[s] > version) return true;
 *   }
 *   return false;
 * }
 */
export class LightStyles {
  /** Current value of each style (float64; style 0 is 1.0 unless set). */
  values = new Float64Array(LIGHT_STYLE_COUNT);
  /** The version at which each style last changed (0: never). */
  changedAt = new Int32Array(LIGHT_STYLE_COUNT);
  /** @type {ReadonlyArray<Readonly<LightStyleEntry>>} */
  styles;
  /** @type {Array<string | null>} the playing pattern of each style, or null for a fixed value */
  #patterns = new Array(LIGHT_STYLE_COUNT).fill(null);
  /** @type {string[]} the pattern `setOn(style, true)` restores */
  #defaults = new Array(LIGHT_STYLE_COUNT).fill('m');
  /** start time of each style's pattern */
  #start = new Float64Array(LIGHT_STYLE_COUNT);
  #time = 0;
  #version = 0;
  /** @type {Map<string, number[]>} targetname -> styles */
  #byName = new Map();

  /**
   * @param {readonly LightStyleEntry[]} [styles=[]] the manifest's `lightStyles` (absent in format 1.0: none)
   * @throws {Error} "LightStyles: ..." when the entries are invalid
   */
  constructor(styles = []) {
    const problem = lightStylesProblem(styles);
    if (problem !== null) throw new Error(`LightStyles: ${problem}`);
    /** The manifest's lightStyles entries (frozen copies): style, pattern, startsOn, targetnames. */
    this.styles = Object.freeze(
      styles.map((e) =>
        Object.freeze({
          style: e.style,
          pattern: e.pattern,
          startsOn: e.startsOn,
          targetnames: Object.freeze([...e.targetnames]),
        }),
      ),
    );
    for (const [style, pattern] of Object.entries(BUILTIN_LIGHT_STYLES)) this.#defaults[Number(style)] = pattern;
    for (let s = 0; s < LIGHT_STYLE_COUNT; s++) this.#patterns[s] = this.#defaults[s];
    for (const e of this.styles) {
      this.#defaults[e.style] = e.pattern;
      this.#patterns[e.style] = e.startsOn ? e.pattern : 'a';
      for (const name of e.targetnames) {
        const list = this.#byName.get(name);
        if (list === undefined) this.#byName.set(name, [e.style]);
        else if (!list.includes(e.style)) list.push(e.style);
      }
    }
    for (let s = 0; s < LIGHT_STYLE_COUNT; s++) this.values[s] = this.#valueAt(s);
  }

  /** Increments whenever any value changes (0 at the start). */
  get version() {
    return this.#version;
  }

  /** The time of the last {@link LightStyles#advance}, in seconds (0 at the start). */
  get time() {
    return this.#time;
  }

  /**
   * The pattern a style plays now, or null when it holds a value set by {@link LightStyles#setValue}.
   * @param {number} style 0..63
   * @returns {string | null}
   */
  patternOf(style) {
    return this.#patterns[checkStyle(style)];
  }

  /**
   * The styles of the light entities with this targetname (from the manifest), ascending; empty when none.
   * @param {string} targetname
   * @returns {number[]}
   */
  stylesOf(targetname) {
    return [...(this.#byName.get(targetname) ?? [])].sort((a, b) => a - b);
  }

  /**
   * Plays `pattern` on `style` from the current time (its first character now).
   * @param {number} style 0..63
   * @param {string} pattern a non-empty string of 'a'..'z'
   * @returns {boolean} whether the style's value changed
   */
  setPattern(style, pattern) {
    checkStyle(style);
    if (typeof pattern !== 'string' || !PATTERN.test(pattern)) {
      throw new RangeError(`LightStyles: a pattern is a non-empty string of 'a'..'z', got ${JSON.stringify(pattern)}`);
    }
    this.#patterns[style] = pattern;
    this.#start[style] = this.#time;
    return this.#commit(this.#update(style, this.#valueAt(style)));
  }

  /**
   * Holds `style` at a fixed value (no animation) until the next setPattern / setOn.
   * @param {number} style 0..63
   * @param {number} value finite, >= 0 (1 = 'm', the normal brightness)
   * @returns {boolean} whether the style's value changed
   */
  setValue(style, value) {
    checkStyle(style);
    if (!(typeof value === 'number' && Number.isFinite(value) && value >= 0)) {
      throw new RangeError(`LightStyles: a style value must be a finite number >= 0, got ${value}`);
    }
    this.#patterns[style] = null;
    return this.#commit(this.#update(style, value));
  }

  /**
   * Switches a style on (its default pattern: the manifest's, else the built-in one, else 'm') or off ('a'),
   * from the current time. A string names every style of the light entities with that targetname.
   * @param {number | string} styleOrTargetname a style 0..63 or a targetname from the manifest
   * @param {boolean} on
   * @returns {boolean} whether any value changed
   * @throws {Error} "LightStyles: ..." for an unknown targetname, a bad style or a non-boolean `on`
   */
  setOn(styleOrTargetname, on) {
    if (typeof on !== 'boolean') throw new TypeError(`LightStyles: setOn needs on = true or false, got ${on}`);
    let styles;
    if (typeof styleOrTargetname === 'string') {
      styles = this.#byName.get(styleOrTargetname);
      if (styles === undefined) {
        throw new Error(`LightStyles: no light style has the targetname ${JSON.stringify(styleOrTargetname)}`);
      }
    } else {
      styles = [checkStyle(styleOrTargetname)];
    }
    let changed = false;
    for (const s of styles) {
      this.#patterns[s] = on ? this.#defaults[s] : 'a';
      this.#start[s] = this.#time;
      changed = this.#update(s, this.#valueAt(s)) || changed;
    }
    return this.#commit(changed);
  }

  /**
   * Sets the time and updates every animated style.
   * @param {number} timeSeconds absolute seconds since the start (finite; it may go back)
   * @returns {boolean} whether any value changed
   */
  advance(timeSeconds) {
    if (!(typeof timeSeconds === 'number' && Number.isFinite(timeSeconds))) {
      throw new RangeError(`LightStyles: advance needs a finite time in seconds, got ${timeSeconds}`);
    }
    this.#time = timeSeconds;
    let changed = false;
    for (let s = 0; s < LIGHT_STYLE_COUNT; s++) {
      const pattern = this.#patterns[s];
      if (pattern !== null && pattern.length > 1) changed = this.#update(s, this.#valueAt(s)) || changed;
    }
    return this.#commit(changed);
  }

  /**
   * The value of style `s`'s pattern at the current time.
   * @param {number} s
   */
  #valueAt(s) {
    const pattern = /** @type {string} */ (this.#patterns[s]);
    const n = pattern.length;
    let i = 0;
    if (n > 1) {
      const frame = Math.floor((this.#time - this.#start[s]) * LIGHT_STYLE_RATE);
      i = ((frame % n) + n) % n;
    }
    return CHAR_VALUE[pattern.charCodeAt(i) - 97];
  }

  /**
   * Stores a value; marks the style changed (at the next version) when it differs.
   * @param {number} s
   * @param {number} value
   */
  #update(s, value) {
    if (this.values[s] === value) return false;
    this.values[s] = value;
    this.changedAt[s] = this.#version + 1;
    return true;
  }

  /** @param {boolean} changed */
  #commit(changed) {
    if (changed) this.#version++;
    return changed;
  }
}

/**
 * @param {unknown} style
 * @returns {number}
 */
function checkStyle(style) {
  const s = /** @type {number} */ (style);
  if (!(Number.isInteger(style) && s >= 0 && s < LIGHT_STYLE_COUNT)) {
    throw new RangeError(`LightStyles: a style is an integer in 0..${LIGHT_STYLE_COUNT - 1}, got ${style}`);
  }
  return s;
}

/**
 * The lighting at a point, as {@link AmbientSidecar#computeLighting} writes it: every field is preallocated, so
 * keep one per entity and reuse it. Cubes are in Source face order (+X, -X, +Y, -Y, +Z, -Z), r, g, b, linear;
 * positions and directions in Source units and axes (Z up).
 *
 * Local light `i < count` (rank order, brightest first) for the shader, at a surface point P with unit normal N:
 * `D = (position - P) / d`, `d = |position - P|` (sun: `D = -direction`); distance term
 * `1 / (c + l d + q d^2)` (surface: `1 / max(1, d^2)`; sun: 1), 0 when `radius > 0` and `d > radius`;
 * `dot = -(D . direction)`; cone 0 when `dot <= stopdot2`, 1 when `dot >= stopdot`, else
 * `((dot - stopdot2) / (stopdot - stopdot2)) ** exponent` (surface: the emitter term `dot` where `dot > 0.01`, else
 * 0, `FORMAT.constants.surfaceEmitterMin`: a threshold, not the spot's ramp); diffuse +=
 * `color * distance * cone * max(0, N . D)`, on top of the irradiance of `cube`.
 *
 * Slots `i >= count` hold index -1, type -1 and zeros.
 */
export class LightingResult {
  /** The leaf holding the point. */
  leaf = -1;
  /** Whether the 1.0 lookup is lit (false also for a NaN or infinite position, whose ambientCube is zeros). */
  lit = false;
  /** Local lights, 0..4. */
  count = 0;
  /** Candidates folded into `cube` (every candidate that is not a local light). */
  folded = 0;
  /** Candidates: `count + folded`. */
  candidates = 0;
  /** The 1.0 ambient cube alone (18 floats). */
  ambientCube = new Float32Array(18);
  /** The ambient cube plus every folded candidate (18 floats): what the shader's cube term uses. */
  cube = new Float32Array(18);
  /** Light index of each local light (into the sidecar's lightParams / lightInfo), -1 when unused. */
  index = new Int32Array(MAX_LOCAL_LIGHTS).fill(-1);
  /** Type of each local light: 0 surface, 1 point, 2 spot, 3 sun (directional); -1 when unused. */
  type = new Int32Array(MAX_LOCAL_LIGHTS).fill(-1);
  /** Origin x, y, z of each local light (Source units; sun: 0, 0, 0). */
  position = new Float32Array(3 * MAX_LOCAL_LIGHTS);
  /**
   * Unit normal x, y, z of each local light: the spot axis (where the spot points), the surface normal, or the
   * direction the sun's light travels (the sun is at -direction).
   */
  direction = new Float32Array(3 * MAX_LOCAL_LIGHTS);
  /** Colour r, g, b of each local light: intensity times the current style value (linear). */
  color = new Float32Array(3 * MAX_LOCAL_LIGHTS);
  /**
   * constant, linear, quadratic, radius of each local light (radius 0: none). Surface: 0, 0, 1, radius, with the
   * denominator max(1, d^2); sun: 1, 0, 0, 0.
   */
  attenuation = new Float32Array(4 * MAX_LOCAL_LIGHTS);
  /**
   * stopdot, stopdot2, exponent of each local light. Point and sun: -1, -2, 1 (the cone is always 1); surface:
   * 1, 0, 1, though its term is the emitter cosine `-D . direction` where that is > 0.01 and 0 elsewhere (the cut
   * the ranking applies; a shader branches on the type); spot: the stored values.
   */
  cone = new Float32Array(3 * MAX_LOCAL_LIGHTS);
  /** The ranking score of each local light (float64): luminance of its colour at the point. */
  score = new Float64Array(MAX_LOCAL_LIGHTS);
  /**
   * Bit `s` (word `s >> 5`, bit `s & 31`) is set for every non-zero style of a light considered at this point
   * (spec step 2, even when the light then contributes nothing), so the entity can be re-lit when one changes.
   */
  styleMask = new Uint32Array(2);
}

/**
 * @typedef {object} WorldLightArrays The format 1.1 light arrays (zero-copy views).
 * @property {Int16Array} leafVis [L, 2] cluster (-1: none), flags
 * @property {Float32Array} lightParams [K, 16] origin, intensity, normal, stopdot, stopdot2, exponent, radius,
 *   constant, linear, quadratic
 * @property {Int32Array} lightInfo [K, 3] type, style, flags
 * @property {Int32Array} clusterLights [C + 1, 2] first, count into visibleLights
 * @property {Uint16Array} visibleLights [M] light indices, ascending within each list
 * @property {Int16Array} [leafBounds] [L, 6] mins x, y, z, maxs x, y, z of every leaf: with it, a point inside its
 *   leaf's bounds skips every light whose radius sphere misses them (exact: see WorldLights#evaluate)
 */

/**
 * The validated world lights of one sidecar and their evaluation at a point (spec steps 1-4 after the 1.0
 * lookup), with scratch arrays sized for the longest light list, so an evaluation allocates nothing.
 * `AmbientSidecar` builds one for a 1.1 sidecar; use {@link AmbientSidecar#computeLighting}.
 *
 * The constructor validates everything an evaluation indexes: lightInfo types 0..3 and styles 0..63, finite
 * lightParams, clusterLights ranges inside [0, M], visibleLights entries in [0, K) and strictly ascending within
 * each list (so no list is longer than min(K, 65536)).
 */
export class WorldLights {
  /** @type {Int16Array} */
  #leafVis;
  /**
   * @type {Float64Array} per light ({@link LIGHT_STRIDE} values): its 16 lightParams as float64 (the same values),
   * then its cone cut (see {@link coneCut})
   */
  #params;
  /** @type {Int32Array} */
  #info;
  /** @type {Int32Array} */
  #clusterLights;
  /** @type {Uint16Array} */
  #visible;
  /** @type {number} C */
  #clusters;
  // Scratch of one evaluation: the candidates in list order, and the ranked local lights. One array for every
  // candidate field (not one per field): the light loop then keeps fewer typed arrays (a base and a length each)
  // in registers, which made it about 1.3x faster.
  /** @type {Float64Array} per candidate ({@link CAND} values): ux, uy, uz, cr, cg, cb, score, light */
  #cand;
  /** @type {Float32Array} per light (16 values): what a local light gives the shader but its colour (shaderRecord) */
  #records;
  /** @type {Int32Array} the candidates that are local lights, best first */
  #top = new Int32Array(MAX_LOCAL_LIGHTS);
  /** @type {Float64Array} x, y, z of the point being evaluated */
  #point = new Float64Array(3);
  // The light lists of each (leaf, lit) slot `2 * leaf + lit`, made the first time a slot is evaluated: the
  // cluster's list through the two gates (sky, INAMBIENTCUBE), then that list without the lights whose radius
  // sphere misses the leaf's bounds, both in list order, in #pool.
  /** @type {Int32Array} where a slot's lists start in #pool, -1: not made yet */
  #slotStart;
  /** @type {Int32Array} the length of a slot's gated list (its culled list follows it) */
  #slotGated;
  /** @type {Int32Array} the length of a slot's culled list */
  #slotCulled;
  /** @type {Uint32Array} a slot's styleMask words (the non-zero styles of its gated list) */
  #slotMask;
  /** @type {Int32Array} */
  #pool;
  #poolUsed = 0;
  /** @type {Int16Array | null} leafBounds, or null (no culling) */
  #bounds;

  /**
   * @param {WorldLightArrays} arrays
   * @param {{ leafs: number, lights: number, clusters: number, visibleLights: number }} counts L, K, C, M
   * @param {(message: string) => never} [fail] throws the validation error (default: an Error "WorldLights: ...")
   */
  constructor(arrays, counts, fail = (message) => { throw new Error(`WorldLights: ${message}`); }) {
    const { leafVis, lightParams, lightInfo, clusterLights, visibleLights, leafBounds } = arrays;
    const { leafs: L, lights: K, clusters: C, visibleLights: M } = counts;
    if (leafVis.length !== 2 * L || lightParams.length !== 16 * K || lightInfo.length !== 3 * K ||
        clusterLights.length !== 2 * (C + 1) || visibleLights.length !== M ||
        (leafBounds !== undefined && leafBounds.length !== 6 * L)) {
      fail('the light arrays do not have the shapes of the counts');
    }
    for (let j = 0; j < K; j++) {
      const type = lightInfo[3 * j];
      const style = lightInfo[3 * j + 1];
      if (!(type >= 0 && type <= LIGHT_TYPE_MAX)) fail(`light ${j} has type ${type}, outside 0..${LIGHT_TYPE_MAX}`);
      if (!(style >= 0 && style < LIGHT_STYLE_COUNT)) {
        fail(`light ${j} has style ${style}, outside 0..${LIGHT_STYLE_COUNT - 1}`);
      }
    }
    for (let i = 0; i < lightParams.length; i++) {
      if (!Number.isFinite(lightParams[i])) {
        fail(`light ${(i / 16) | 0} holds ${lightParams[i]} in lightParams: light parameters must be finite`);
      }
    }
    for (let i = 0; i < M; i++) {
      if (visibleLights[i] >= K) fail(`visibleLights[${i}] is light ${visibleLights[i]}, outside [0, ${K})`);
    }
    // run[i]: the length of the strictly ascending run of visibleLights starting at i (O(M) however the
    // ranges overlap).
    const run = new Int32Array(M);
    for (let i = M - 1; i >= 0; i--) run[i] = i + 1 < M && visibleLights[i] < visibleLights[i + 1] ? run[i + 1] + 1 : 1;
    let longest = 0;
    for (let row = 0; row <= C; row++) {
      const first = clusterLights[2 * row];
      const count = clusterLights[2 * row + 1];
      if (!(first >= 0 && count >= 0 && first + count <= M)) {
        fail(`clusterLights row ${row} names visibleLights ${first}..${first + count}, outside [0, ${M}]`);
      }
      if (count > 0 && run[first] < count) {
        fail(`clusterLights row ${row}: visibleLights ${first}..${first + count} do not strictly ascend`);
      }
      if (count > longest) longest = count;
    }

    this.#leafVis = leafVis;
    const P = new Float64Array(LIGHT_STRIDE * K);
    for (let j = 0; j < K; j++) {
      for (let i = 0; i < 16; i++) P[LIGHT_STRIDE * j + i] = lightParams[16 * j + i];
      P[LIGHT_STRIDE * j + 16] = coneCut(P, LIGHT_STRIDE * j, lightInfo[3 * j]);
    }
    this.#params = P;
    this.#info = lightInfo;
    this.#clusterLights = clusterLights;
    this.#visible = visibleLights;
    this.#clusters = C;
    this.#cand = new Float64Array(CAND * longest);
    this.#records = new Float32Array(16 * K);
    for (let j = 0; j < K; j++) shaderRecord(P, LIGHT_STRIDE * j, lightInfo[3 * j], this.#records, 16 * j);
    this.#bounds = leafBounds ?? null;
    this.#slotStart = new Int32Array(2 * L).fill(-1);
    this.#slotGated = new Int32Array(2 * L);
    this.#slotCulled = new Int32Array(2 * L);
    this.#slotMask = new Uint32Array(4 * L);
    this.#pool = new Int32Array(2 * longest + 16);
    /** K. */
    this.count = K;
    /** The longest light list (the scratch size). */
    this.longestList = longest;
  }

  /**
   * The row of clusterLights a leaf uses: `cluster + 1` when `0 <= cluster < C`, else 0 (every light).
   * @param {number} leaf in [0, L)
   * @returns {number}
   */
  listRow(leaf) {
    const cluster = this.#leafVis[2 * leaf];
    return cluster >= 0 && cluster < this.#clusters ? cluster + 1 : 0;
  }

  /**
   * Spec steps 1 (the list) to 4 at (x, y, z) in `leaf`, from `out.ambientCube` (the 1.0 cube, already written):
   * writes the local lights, `cube`, `count`, `folded`, `candidates` and `styleMask` of `out`. Allocates nothing
   * but the first time a (leaf, leafLit) pair is evaluated, when its light lists are made and kept.
   *
   * Exact culling, the same answer bit for bit: the lists hold the leaf's cluster list without the lights its gates
   * skip (the sun where the leaf sees no sky, INAMBIENTCUBE lights where it is lit); for a point inside the leaf's
   * `leafBounds` (closed box, float64 compares) also without every non-sun light with `radius > 0` farther than
   * `radius` from the box. That distance, `sqrt(gx*gx + gy*gy + gz*gz)` with `g` the per-axis gap from the origin to
   * the box, is computed in the order of the per-point `d`, and rounding is monotonic, so for any point in the box
   * `d >= ` it `> radius`: the per-point test would skip the light too. A point outside its leaf's box (a leaf's
   * bounds need not hold every point the walk puts in it) uses the gated list alone. `styleMask` is the gated list's.
   * Per point, two more exact shortcuts (each gives the spec's value or skips a light the spec skips): a surface or
   * spot light surely outside its cut is skipped before the divisions (coneCut), and a distance term whose constant
   * and linear parts are 0 is `quadratic * d2` (listEntry).
   * @param {number} leaf in [0, L) (the 1.0 walk's)
   * @param {boolean} leafLit the leaf's leafAmbient count > 0 (the spec's `lit`)
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float64Array} sv the 64 style values
   * @param {LightingResult} out
   */
  evaluate(leaf, leafLit, x, y, z, sv, out) {
    // The point goes through a scratch array: a double passed to or returned from a call that is not inlined is
    // boxed (an allocation), so the parts below take and return only integers, booleans and arrays.
    const point = this.#point;
    point[0] = x;
    point[1] = y;
    point[2] = z;
    const slot = 2 * leaf + (leafLit ? 1 : 0);
    if (this.#slotStart[slot] < 0) this.#makeSlot(leaf, leafLit, slot);
    const b = this.#bounds;
    const l6 = 6 * leaf;
    const inside = b !== null && x >= b[l6] && x <= b[l6 + 3] && y >= b[l6 + 1] && y <= b[l6 + 4] &&
      z >= b[l6 + 2] && z <= b[l6 + 5];
    const start = this.#slotStart[slot];
    const gated = this.#slotGated[slot];
    const n = inside
      ? this.#gatherAndRank(start + gated, start + gated + this.#slotCulled[slot], sv)
      : this.#gatherAndRank(start, start + gated, sv);
    out.styleMask[0] = this.#slotMask[2 * slot];
    out.styleMask[1] = this.#slotMask[2 * slot + 1];
    // Every candidate is ranked while fewer than four are: the best min(n, 4) are the local lights.
    const ranked = n < MAX_LOCAL_LIGHTS ? n : MAX_LOCAL_LIGHTS;
    this.#fold(n, ranked, out.ambientCube, out.cube);
    this.#writeLocalLights(ranked, sv, out);
    out.count = ranked;
    out.folded = n - ranked;
    out.candidates = n;
  }

  /**
   * Makes the lists of a (leaf, leafLit) slot (see {@link WorldLights#evaluate}): the gated list, the culled list
   * and the styleMask, appended to #pool (which doubles when full).
   * @param {number} leaf
   * @param {boolean} leafLit
   * @param {number} slot `2 * leaf + leafLit`
   */
  #makeSlot(leaf, leafLit, slot) {
    const P = this.#params;
    const info = this.#info;
    const visible = this.#visible;
    const row = this.listRow(leaf);
    const first = this.#clusterLights[2 * row];
    const count = this.#clusterLights[2 * row + 1];
    if (this.#poolUsed + 2 * count > this.#pool.length) {
      const grown = new Int32Array(Math.max(2 * this.#pool.length, this.#poolUsed + 2 * count));
      grown.set(this.#pool.subarray(0, this.#poolUsed));
      this.#pool = grown;
    }
    const pool = this.#pool;
    const start = this.#poolUsed;
    const sunVisible = (this.#leafVis[2 * leaf + 1] & (LEAF_FLAGS_SKY | LEAF_FLAGS_SKY2D)) !== 0;
    let mask0 = 0;
    let mask1 = 0;
    let gated = 0;
    for (let v = first; v < first + count; v++) {
      const j = visible[v];
      const type = info[3 * j];
      const style = info[3 * j + 1];
      if (type === LIGHT_SKY && !sunVisible) continue;
      if ((info[3 * j + 2] & LIGHT_FLAG_IN_AMBIENT_CUBE) !== 0 && leafLit) continue;
      if (style !== 0) {
        if (style < 32) mask0 |= 1 << style;
        else mask1 |= 1 << (style - 32);
      }
      const p = LIGHT_STRIDE * j;
      pool[start + gated++] = listEntry(j, type, style, P[p + 13] === 0 && P[p + 14] === 0);
    }
    let culled = 0;
    const b = this.#bounds;
    const l6 = 6 * leaf;
    for (let g = 0; g < gated; g++) {
      const entry = pool[start + g];
      if (b !== null && cannotReach(P, LIGHT_STRIDE * (entry >> ENTRY_LIGHT_SHIFT), (entry >> ENTRY_TYPE_SHIFT) & 3, b, l6)) continue;
      pool[start + gated + culled++] = entry;
    }
    this.#poolUsed = start + gated + culled;
    this.#slotGated[slot] = gated;
    this.#slotCulled[slot] = culled;
    this.#slotMask[2 * slot] = mask0;
    this.#slotMask[2 * slot + 1] = mask1;
    this.#slotStart[slot] = start;
  }

  /**
   * Spec steps 2 and 3 at `#point` over the lights `#pool[from..to)` (a slot's list, already gated: see
   * {@link WorldLights#evaluate}), in order: computes each light's direction D from the point (the sun: -normal),
   * its colour `intensity * style * distance term * cone or emitter term` and its score (the colour's luminance),
   * and keeps every light with a score > 0 as a candidate (D, colour, score and light in `#cand`, in list order);
   * then ranks the best four into `#top` (spec step 3). Not a candidate: a light at the point itself,
   * beyond its radius, seen edge-on or from behind (surface: emitter cosine <= 0.01), with a distance denominator
   * <= 0, or outside its cone (spot). One loop with no call per light: V8 does not inline a function the size of
   * the light term, and a call per light made the evaluation about 12% slower.
   * @param {number} from
   * @param {number} to
   * @param {Float64Array} sv
   * @returns {number} the number of candidates
   */
  #gatherAndRank(from, to, sv) {
    const P = this.#params;
    const list = this.#pool;
    const cand = this.#cand;
    const point = this.#point;
    const x = point[0];
    const y = point[1];
    const z = point[2];
    let n = 0; // candidates
    for (let v = from; v < to; v++) {
      const entry = list[v];
      const type = (entry >> ENTRY_TYPE_SHIFT) & 3;
      const s = sv[entry & 63];
      const p = (entry >> ENTRY_LIGHT_SHIFT) * LIGHT_STRIDE;
      let ux;
      let uy;
      let uz;
      let k;
      if (type === LIGHT_SKY) {
        ux = -P[p + 6];
        uy = -P[p + 7];
        uz = -P[p + 8];
        k = s;
      } else {
        const dx = P[p] - x;
        const dy = P[p + 1] - y;
        const dz = P[p + 2] - z;
        const d2 = dx * dx + dy * dy + dz * dz;
        if (d2 === 0) continue;
        const d = Math.sqrt(d2);
        const radius = P[p + 12];
        if (radius > 0 && d > radius) continue;
        // A surface or spot light whose cosine is surely at or below its cut is skipped before the divisions
        // (see coneCut: exact, the spec's own test below would skip it too).
        if (type !== LIGHT_POINT && -(dx * P[p + 6] + dy * P[p + 7] + dz * P[p + 8]) < P[p + 16] * d) continue;
        ux = dx / d;
        uy = dy / d;
        uz = dz / d;
        if (type === LIGHT_SURFACE) {
          const att = 1 / (d2 > 1 ? d2 : 1); // max(1, d2)
          const e = -(ux * P[p + 6] + uy * P[p + 7] + uz * P[p + 8]);
          if (e <= SURFACE_EMITTER_MIN) continue; // edge-on (e <= 0.01) or behind
          k = s * att * e;
        } else {
          // With constant and linear both 0 (or -0), `constant + linear * d` is 0 and the sum is exactly
          // `quadratic * d2` (d is finite; d2 = Infinity gives att = 0, no candidate, either way), which does not
          // wait for the sqrt: the common point and spot lights (_quadratic_attn alone) finish sooner.
          const den = (entry & ENTRY_QUADRATIC) !== 0 ? P[p + 15] * d2 : P[p + 13] + P[p + 14] * d + P[p + 15] * d2;
          if (!(den > 0)) continue;
          const att = 1 / den;
          if (type === LIGHT_POINT) {
            k = s * att;
          } else {
            const dot = -(ux * P[p + 6] + uy * P[p + 7] + uz * P[p + 8]);
            const stopdot = P[p + 9];
            const stopdot2 = P[p + 10];
            if (dot <= stopdot2) continue;
            let cone = 1;
            if (!(dot >= stopdot)) {
              const t = (dot - stopdot2) / (stopdot - stopdot2);
              const exponent = P[p + 11];
              cone = exponent === 1 ? t : t ** exponent;
            }
            k = s * att * cone;
          }
        }
      }
      const cr = P[p + 3] * k;
      const cg = P[p + 4] * k;
      const cb = P[p + 5] * k;
      const score = 0.299 * cr + 0.587 * cg + 0.114 * cb;
      if (!(score > 0)) continue;
      const c = n * CAND;
      cand[c] = ux;
      cand[c + 1] = uy;
      cand[c + 2] = uz;
      cand[c + 3] = cr;
      cand[c + 4] = cg;
      cand[c + 5] = cb;
      cand[c + 6] = score;
      cand[c + 7] = entry >> ENTRY_LIGHT_SHIFT;
      n++;
    }
    // Spec step 3, a pass of its own (in the light loop it cost more than it does here), the best four (the
    // format's localLights) in locals: an insertion into an array cost twice as much (a long list of
    // cs_crackhouse's makes about 20 insertions).
    // Lists ascend by light index, so a later light with the score of one already ranked goes after it: a strict
    // `>` keeps ties by the lower index. Every candidate is ranked while fewer than four are (a score > 0 is
    // > -Infinity).
    let s0 = -Infinity, s1 = -Infinity, s2 = -Infinity, s3 = -Infinity;
    let i0 = -1, i1 = -1, i2 = -1, i3 = -1;
    for (let c = 0; c < n; c++) {
      const score = cand[c * CAND + 6];
      if (score > s3) {
        if (score > s1) {
          s3 = s2; i3 = i2;
          if (score > s0) {
            s2 = s1; i2 = i1; s1 = s0; i1 = i0; s0 = score; i0 = c;
          } else {
            s2 = s1; i2 = i1; s1 = score; i1 = c;
          }
        } else if (score > s2) {
          s3 = s2; i3 = i2; s2 = score; i2 = c;
        } else {
          s3 = score; i3 = c;
        }
      }
    }
    const top = this.#top;
    top[0] = i0;
    top[1] = i1;
    top[2] = i2;
    top[3] = i3;
    return n;
  }

  /**
   * Spec step 4: `cube` = `ambient` plus every candidate that is not a local light, in list order, each on the
   * faces its direction D faces: `cube[face] += colour * max(0, D . axis)` (in float64, then stored as float32).
   * The 18 sums are locals, not an array: an array's load-add-store per term chains the faces through memory
   * (about 2x slower on long lists). A term is added only where its `t > 0`, as the spec says (adding a zero
   * product instead is not exact: `-0 + 0`, `Infinity * 0`). The local lights are skipped by their score, negated
   * during the fold (candidates have scores > 0).
   * @param {number} n candidates
   * @param {number} ranked local lights (`#top[0..ranked)`)
   * @param {Float32Array} ambient the 1.0 cube
   * @param {Float32Array} cube written
   */
  #fold(n, ranked, ambient, cube) {
    const cand = this.#cand;
    const top = this.#top;
    let a0 = ambient[0], a1 = ambient[1], a2 = ambient[2], a3 = ambient[3], a4 = ambient[4], a5 = ambient[5];
    let a6 = ambient[6], a7 = ambient[7], a8 = ambient[8], a9 = ambient[9], a10 = ambient[10], a11 = ambient[11];
    let a12 = ambient[12], a13 = ambient[13], a14 = ambient[14], a15 = ambient[15], a16 = ambient[16];
    let a17 = ambient[17];
    if (n > ranked) {
      for (let r = 0; r < ranked; r++) cand[top[r] * CAND + 6] = -cand[top[r] * CAND + 6];
      for (let c = 0, end = n * CAND; c < end; c += CAND) {
        if (!(cand[c + 6] > 0)) continue; // a local light
        const ux = cand[c];
        const uy = cand[c + 1];
        const uz = cand[c + 2];
        const cr = cand[c + 3];
        const cg = cand[c + 4];
        const cb = cand[c + 5];
        // Faces +X, -X at 0 and 3, +Y, -Y at 6 and 9, +Z, -Z at 12 and 15; t = -u on a minus face.
        if (ux > 0) {
          a0 += cr * ux; a1 += cg * ux; a2 += cb * ux;
        } else if (-ux > 0) {
          const t = -ux;
          a3 += cr * t; a4 += cg * t; a5 += cb * t;
        }
        if (uy > 0) {
          a6 += cr * uy; a7 += cg * uy; a8 += cb * uy;
        } else if (-uy > 0) {
          const t = -uy;
          a9 += cr * t; a10 += cg * t; a11 += cb * t;
        }
        if (uz > 0) {
          a12 += cr * uz; a13 += cg * uz; a14 += cb * uz;
        } else if (-uz > 0) {
          const t = -uz;
          a15 += cr * t; a16 += cg * t; a17 += cb * t;
        }
      }
      for (let r = 0; r < ranked; r++) cand[top[r] * CAND + 6] = -cand[top[r] * CAND + 6];
    }
    cube[0] = a0; cube[1] = a1; cube[2] = a2; cube[3] = a3; cube[4] = a4; cube[5] = a5;
    cube[6] = a6; cube[7] = a7; cube[8] = a8; cube[9] = a9; cube[10] = a10; cube[11] = a11;
    cube[12] = a12; cube[13] = a13; cube[14] = a14; cube[15] = a15; cube[16] = a16; cube[17] = a17;
  }

  /**
   * The local lights into `out` in rank order; slots `ranked..3` unused (index -1, type -1, zeros). Each light's
   * position, direction, attenuation and cone come from its {@link shaderRecord}, made once; its colour is
   * `intensity * s` now (the style may have changed).
   * @param {number} ranked
   * @param {Float64Array} sv
   * @param {LightingResult} out
   */
  #writeLocalLights(ranked, sv, out) {
    const P = this.#params;
    const cand = this.#cand;
    const top = this.#top;
    const info = this.#info;
    const rec = this.#records;
    const { index, type, score, position, direction, color, attenuation, cone } = out;
    for (let r = 0; r < ranked; r++) {
      const r3 = 3 * r;
      const r4 = 4 * r;
      const c = top[r] * CAND;
      const j = cand[c + 7] | 0; // an int32 index (a double one is slower on every access)
      const p = LIGHT_STRIDE * j;
      const q = 16 * j;
      const s = sv[info[3 * j + 1]];
      index[r] = j;
      type[r] = info[3 * j];
      score[r] = cand[c + 6];
      color[r3] = P[p + 3] * s;
      color[r3 + 1] = P[p + 4] * s;
      color[r3 + 2] = P[p + 5] * s;
      position[r3] = rec[q];
      position[r3 + 1] = rec[q + 1];
      position[r3 + 2] = rec[q + 2];
      direction[r3] = rec[q + 3];
      direction[r3 + 1] = rec[q + 4];
      direction[r3 + 2] = rec[q + 5];
      attenuation[r4] = rec[q + 6];
      attenuation[r4 + 1] = rec[q + 7];
      attenuation[r4 + 2] = rec[q + 8];
      attenuation[r4 + 3] = rec[q + 9];
      cone[r3] = rec[q + 10];
      cone[r3 + 1] = rec[q + 11];
      cone[r3 + 2] = rec[q + 12];
    }
    // Straight stores per slot: loops over the flat ranges took about twice as long.
    for (let r = ranked; r < MAX_LOCAL_LIGHTS; r++) {
      const r3 = 3 * r;
      const r4 = 4 * r;
      index[r] = -1;
      type[r] = -1;
      score[r] = 0;
      color[r3] = 0; color[r3 + 1] = 0; color[r3 + 2] = 0;
      position[r3] = 0; position[r3 + 1] = 0; position[r3 + 2] = 0;
      direction[r3] = 0; direction[r3 + 1] = 0; direction[r3 + 2] = 0;
      attenuation[r4] = 0; attenuation[r4 + 1] = 0; attenuation[r4 + 2] = 0; attenuation[r4 + 3] = 0;
      cone[r3] = 0; cone[r3 + 1] = 0; cone[r3 + 2] = 0;
    }
  }
}

/**
 * Writes what the shader needs of a light but its colour into `rec[q..q + 13)` (float32, as the LightingResult
 * fields it is copied to): position 3 (the sun: 0, 0, 0), direction 3, attenuation 4 (constant, linear, quadratic,
 * radius; surface: 0, 0, 1, radius; sun: 1, 0, 0, 0) and cone 3 (spot: stopdot, stopdot2, exponent; surface:
 * 1, 0, 1; point and sun: -1, -2, 1). See {@link LightingResult}.
 * @param {Float64Array} P the lights' parameters
 * @param {number} p LIGHT_STRIDE * light
 * @param {number} t the light's type
 * @param {Float32Array} rec written
 * @param {number} q 16 * light
 */
function shaderRecord(P, p, t, rec, q) {
  const sky = t === LIGHT_SKY;
  const surface = t === LIGHT_SURFACE;
  const spot = t === LIGHT_SPOT;
  for (let a = 0; a < 3; a++) {
    rec[q + a] = sky ? 0 : P[p + a];
    rec[q + 3 + a] = P[p + 6 + a];
  }
  rec[q + 6] = sky ? 1 : surface ? 0 : P[p + 13];
  rec[q + 7] = sky || surface ? 0 : P[p + 14];
  rec[q + 8] = sky ? 0 : surface ? 1 : P[p + 15];
  rec[q + 9] = sky ? 0 : P[p + 12];
  rec[q + 10] = spot ? P[p + 9] : surface ? 1 : -1;
  rec[q + 11] = spot ? P[p + 10] : surface ? 0 : -2;
  rec[q + 12] = spot ? P[p + 11] : 1;
}

/**
 * The cone cut of a surface or spot light (else -Infinity): a value `m` such that at any point where the light's
 * `dx, dy, dz` and `d` (as the spec computes them, d > 0) give `-(dx*nx + dy*ny + dz*nz) < m * d` (in float64),
 * the spec would skip the light: its cosine `-(ux*nx + uy*ny + uz*nz)` with `ux = dx / d` is at most its cut,
 * 0.01 for a surface light (`e <= 0.01`), `stopdot2` for a spot (`dot <= stopdot2`). It is the cut less
 * `1e-9 * (|nx| + |ny| + |nz| + |cut|)`, far more than the rounding of both sums (a few 2^-53 of
 * `(|nx| + |ny| + |nz|) * d`, as `|dx| <= d` about) and of `m * d`; so the light loop skips those lights before its
 * four divisions, with the same answer bit for bit. A NaN side compares false (no skip); `d = Infinity` skips only
 * for `m > 0`, where the cosine is 0 (finite dx: `dx / d = 0`) or the light is no candidate (infinite dx: NaN).
 * @param {Float64Array} P the lights' parameters
 * @param {number} p LIGHT_STRIDE * light
 * @param {number} type
 * @returns {number}
 */
function coneCut(P, p, type) {
  const cut = type === LIGHT_SURFACE ? SURFACE_EMITTER_MIN : type === LIGHT_SPOT ? P[p + 10] : NaN;
  if (Number.isNaN(cut)) return -Infinity;
  return cut - 1e-9 * (Math.abs(P[p + 6]) + Math.abs(P[p + 7]) + Math.abs(P[p + 8]) + Math.abs(cut));
}

/**
 * Whether light `p / LIGHT_STRIDE` (of `type`) is never a candidate at any point of the box `b[l6..l6 + 6)`, so that the
 * per-point tests would skip it everywhere in it (see {@link WorldLights#evaluate}):
 * - radius: a non-sun light with `radius > 0` farther than `radius` from the box (the box distance is rounded as
 *   the per-point `d` is and never exceeds it);
 * - behind: a surface light, or a spot whose `stopdot2 >= 1e-9` (a cone narrower than a half-space), with the whole
 *   box behind its plane: `(c - origin) . normal < 0` at every corner `c` by more than a bound on the rounding of
 *   that sum, so that at every point the exact emitter cosine / spot dot is negative and the computed one (within
 *   about 2e-15 of it: unit vectors, a few roundings) is at most 0.01 (surface) or `stopdot2` (spot).
 * @param {Float64Array} P the lights' parameters (WorldLights#params)
 * @param {number} p LIGHT_STRIDE * light
 * @param {number} type
 * @param {Int16Array} b leafBounds
 * @param {number} l6 6 * leaf
 * @returns {boolean}
 */
function cannotReach(P, p, type, b, l6) {
  if (type === LIGHT_SKY) return false;
  const radius = P[p + 12];
  if (radius > 0) {
    const gx = axisGap(P[p], b[l6], b[l6 + 3]);
    const gy = axisGap(P[p + 1], b[l6 + 1], b[l6 + 4]);
    const gz = axisGap(P[p + 2], b[l6 + 2], b[l6 + 5]);
    if (Math.sqrt(gx * gx + gy * gy + gz * gz) > radius) return true;
  }
  if (type === LIGHT_SURFACE || (type === LIGHT_SPOT && P[p + 10] >= 1e-9)) {
    let most = 0; // the largest (c - origin) . normal over the corners: axis by axis, the larger end
    let scale = 1;
    for (let a = 0; a < 3; a++) {
      const n = P[p + 6 + a];
      const lo = (b[l6 + a] - P[p + a]) * n;
      const hi = (b[l6 + 3 + a] - P[p + a]) * n;
      most += lo > hi ? lo : hi;
      scale += Math.abs(lo) + Math.abs(hi);
    }
    if (most < -1e-9 * scale) return true;
  }
  return false;
}

/**
 * The gap from `o` to the interval [lo, hi] along one axis (0 inside), rounded as the per-point `dx` is: for a point
 * `p` in [lo, hi], `|o - p|` (rounded) is never smaller.
 * @param {number} o
 * @param {number} lo
 * @param {number} hi
 * @returns {number}
 */
function axisGap(o, lo, hi) {
  return o < lo ? lo - o : o > hi ? o - hi : 0;
}

/**
 * A slot list entry: the light, its type, its style and whether its constant and linear attenuation are both 0,
 * in one int32 (`light << 9 | quadraticOnly << 8 | type << 6 | style`), so the light loop reads one array for all
 * of them (light < 65536: visibleLights is uint16; type 0..3, style 0..63: validated).
 * @param {number} light
 * @param {number} type
 * @param {number} style
 * @param {boolean} quadraticOnly
 * @returns {number}
 */
function listEntry(light, type, style, quadraticOnly) {
  return (light << ENTRY_LIGHT_SHIFT) | (quadraticOnly ? ENTRY_QUADRATIC : 0) | (type << ENTRY_TYPE_SHIFT) | style;
}

/**
 * Writes "no world lights" into `out` after its ambientCube is set: cube = ambientCube, no local lights, an empty
 * styleMask (a 1.0 sidecar, or one with K = 0).
 * @param {LightingResult} out
 */
export function clearLighting(out) {
  out.cube.set(out.ambientCube);
  out.index.fill(-1);
  out.type.fill(-1);
  out.position.fill(0);
  out.direction.fill(0);
  out.color.fill(0);
  out.attenuation.fill(0);
  out.cone.fill(0);
  out.score.fill(0);
  out.styleMask.fill(0);
  out.count = 0;
  out.folded = 0;
  out.candidates = 0;
}
