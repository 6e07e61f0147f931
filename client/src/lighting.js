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
  /** @type {Float64Array} lightParams as float64 (the same values) */
  #params;
  /** @type {Int32Array} */
  #info;
  /** @type {Int32Array} */
  #clusterLights;
  /** @type {Uint16Array} */
  #visible;
  /** @type {number} C */
  #clusters;
  // Scratch of one evaluation: the candidates in list order, and the ranked local lights.
  /** @type {Int32Array} */
  #candLight;
  /** @type {Float64Array} ux, uy, uz per candidate */
  #candU;
  /** @type {Float64Array} cr, cg, cb per candidate */
  #candC;
  /** @type {Float64Array} */
  #candScore;
  /** @type {Uint8Array} 1 for the candidates that are local lights (cleared after each evaluation) */
  #candLocal;
  /** @type {Int32Array} the candidates that are local lights, best first */
  #top = new Int32Array(MAX_LOCAL_LIGHTS);
  /** @type {Float64Array} the folded cube before it is stored as float32 */
  #acc = new Float64Array(18);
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
    this.#params = Float64Array.from(lightParams);
    this.#info = lightInfo;
    this.#clusterLights = clusterLights;
    this.#visible = visibleLights;
    this.#clusters = C;
    this.#candLight = new Int32Array(longest);
    this.#candU = new Float64Array(3 * longest);
    this.#candC = new Float64Array(3 * longest);
    this.#candScore = new Float64Array(longest);
    this.#candLocal = new Uint8Array(longest);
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
      pool[start + gated++] = j;
    }
    let culled = 0;
    const b = this.#bounds;
    const l6 = 6 * leaf;
    for (let g = 0; g < gated; g++) {
      const j = pool[start + g];
      if (b !== null && cannotReach(P, 16 * j, info[3 * j], b, l6)) continue;
      pool[start + gated + culled++] = j;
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
   * and keeps every light with a score > 0 as a candidate (light, D, colour and score in the scratch arrays, in
   * list order), ranking the best four into `#top` as it goes. Not a candidate: a light at the point itself,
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
    const info = this.#info;
    const list = this.#pool;
    const candLight = this.#candLight;
    const candU = this.#candU;
    const candC = this.#candC;
    const candScore = this.#candScore;
    const top = this.#top;
    const point = this.#point;
    const x = point[0];
    const y = point[1];
    const z = point[2];
    let n = 0; // candidates
    for (let v = from; v < to; v++) {
      const j = list[v];
      const ji = 3 * j;
      const type = info[ji];
      const s = sv[info[ji + 1]];
      const p = 16 * j;
      const nx = P[p + 6];
      const ny = P[p + 7];
      const nz = P[p + 8];
      let ux;
      let uy;
      let uz;
      let k;
      if (type === LIGHT_SKY) {
        ux = -nx;
        uy = -ny;
        uz = -nz;
        k = s;
      } else {
        const dx = P[p] - x;
        const dy = P[p + 1] - y;
        const dz = P[p + 2] - z;
        const d2 = dx * dx + dy * dy + dz * dz;
        if (d2 === 0) continue;
        const d = Math.sqrt(d2);
        ux = dx / d;
        uy = dy / d;
        uz = dz / d;
        const radius = P[p + 12];
        if (radius > 0 && d > radius) continue;
        if (type === LIGHT_SURFACE) {
          const att = 1 / (d2 > 1 ? d2 : 1); // max(1, d2)
          const e = -(ux * nx + uy * ny + uz * nz);
          if (e <= SURFACE_EMITTER_MIN) continue; // edge-on (e <= 0.01) or behind
          k = s * att * e;
        } else {
          const den = P[p + 13] + P[p + 14] * d + P[p + 15] * d2;
          if (!(den > 0)) continue;
          const att = 1 / den;
          if (type === LIGHT_POINT) {
            k = s * att;
          } else {
            const dot = -(ux * nx + uy * ny + uz * nz);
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

      candLight[n] = j;
      candScore[n] = score;
      const c3 = 3 * n;
      candU[c3] = ux;
      candU[c3 + 1] = uy;
      candU[c3 + 2] = uz;
      candC[c3] = cr;
      candC[c3 + 1] = cg;
      candC[c3 + 2] = cb;
      // Lists ascend by light index, so a later light with the score of the fourth never displaces it: only a
      // higher score enters a full ranking (most lights of a long list do not).
      if (n < MAX_LOCAL_LIGHTS) rankCandidate(top, n, n, candLight, candScore);
      else if (score > candScore[top[MAX_LOCAL_LIGHTS - 1]]) rankCandidate(top, MAX_LOCAL_LIGHTS, n, candLight, candScore);
      n++;
    }
    return n;
  }

  /**
   * Spec step 4: `cube` = `ambient` plus every candidate that is not a local light, in list order, each on the
   * faces its direction D faces: `cube[face] += colour * max(0, D . axis)` (in float64, then stored as float32).
   * @param {number} n candidates
   * @param {number} ranked local lights (`#top[0..ranked)`)
   * @param {Float32Array} ambient the 1.0 cube
   * @param {Float32Array} cube written
   */
  #fold(n, ranked, ambient, cube) {
    const acc = this.#acc;
    const candU = this.#candU;
    const candC = this.#candC;
    const local = this.#candLocal;
    const top = this.#top;
    for (let i = 0; i < 18; i++) acc[i] = ambient[i];
    for (let r = 0; r < ranked; r++) local[top[r]] = 1;
    for (let c = 0; c < n; c++) {
      if (local[c] !== 0) continue;
      const c3 = 3 * c;
      const cr = candC[c3];
      const cg = candC[c3 + 1];
      const cb = candC[c3 + 2];
      for (let a = 0; a < 3; a++) {
        const u = candU[c3 + a];
        const f = 6 * a; // faces +axis at 6a, -axis at 6a + 3
        if (u > 0) {
          acc[f] += cr * u;
          acc[f + 1] += cg * u;
          acc[f + 2] += cb * u;
        } else {
          const t = -u;
          if (t > 0) {
            acc[f + 3] += cr * t;
            acc[f + 4] += cg * t;
            acc[f + 5] += cb * t;
          }
        }
      }
    }
    for (let r = 0; r < ranked; r++) local[top[r]] = 0;
    for (let i = 0; i < 18; i++) cube[i] = acc[i];
  }

  /**
   * The local lights into `out` in rank order; slots `ranked..3` unused (index -1, type -1, zeros).
   * @param {number} ranked
   * @param {Float64Array} sv
   * @param {LightingResult} out
   */
  #writeLocalLights(ranked, sv, out) {
    for (let r = 0; r < MAX_LOCAL_LIGHTS; r++) {
      if (r < ranked) this.#writeLocalLight(r, this.#top[r], sv, out);
      else clearLocalLight(out, r);
    }
  }

  /**
   * Candidate `c` as local light `r` of `out`: what the shader needs (LightingResult's per-light fields).
   * @param {number} r 0..3
   * @param {number} c
   * @param {Float64Array} sv
   * @param {LightingResult} out
   */
  #writeLocalLight(r, c, sv, out) {
    const P = this.#params;
    const j = this.#candLight[c];
    const p = 16 * j;
    const t = this.#info[3 * j];
    const s = sv[this.#info[3 * j + 1]];
    const { position, direction, color, attenuation, cone } = out;
    const r3 = 3 * r;
    const r4 = 4 * r;
    out.index[r] = j;
    out.type[r] = t;
    out.score[r] = this.#candScore[c];
    direction[r3] = P[p + 6];
    direction[r3 + 1] = P[p + 7];
    direction[r3 + 2] = P[p + 8];
    color[r3] = P[p + 3] * s;
    color[r3 + 1] = P[p + 4] * s;
    color[r3 + 2] = P[p + 5] * s;
    if (t === LIGHT_SKY) {
      position[r3] = 0;
      position[r3 + 1] = 0;
      position[r3 + 2] = 0;
      attenuation[r4] = 1;
      attenuation[r4 + 1] = 0;
      attenuation[r4 + 2] = 0;
      attenuation[r4 + 3] = 0;
    } else {
      position[r3] = P[p];
      position[r3 + 1] = P[p + 1];
      position[r3 + 2] = P[p + 2];
      if (t === LIGHT_SURFACE) {
        attenuation[r4] = 0;
        attenuation[r4 + 1] = 0;
        attenuation[r4 + 2] = 1;
      } else {
        attenuation[r4] = P[p + 13];
        attenuation[r4 + 1] = P[p + 14];
        attenuation[r4 + 2] = P[p + 15];
      }
      attenuation[r4 + 3] = P[p + 12];
    }
    if (t === LIGHT_SPOT) {
      cone[r3] = P[p + 9];
      cone[r3 + 1] = P[p + 10];
      cone[r3 + 2] = P[p + 11];
    } else if (t === LIGHT_SURFACE) {
      cone[r3] = 1;
      cone[r3 + 1] = 0;
      cone[r3 + 2] = 1;
    } else {
      cone[r3] = -1;
      cone[r3 + 1] = -2;
      cone[r3 + 2] = 1;
    }
  }
}

/**
 * Whether light `p / 16` (of `type`) is never a candidate at any point of the box `b[l6..l6 + 6)`, so that the
 * per-point tests would skip it everywhere in it (see {@link WorldLights#evaluate}):
 * - radius: a non-sun light with `radius > 0` farther than `radius` from the box (the box distance is rounded as
 *   the per-point `d` is and never exceeds it);
 * - behind: a surface light, or a spot whose `stopdot2 >= 1e-9` (a cone narrower than a half-space), with the whole
 *   box behind its plane: `(c - origin) . normal < 0` at every corner `c` by more than a bound on the rounding of
 *   that sum, so that at every point the exact emitter cosine / spot dot is negative and the computed one (within
 *   about 2e-15 of it: unit vectors, a few roundings) is at most 0.01 (surface) or `stopdot2` (spot).
 * @param {Float64Array} P lightParams
 * @param {number} p 16 * light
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
 * Inserts candidate `c` into the ranking `top[0..ranked)` (score descending, ties by the lower light index),
 * keeping the best four.
 * @param {Int32Array} top candidate numbers, best first
 * @param {number} ranked entries of `top` before the insertion (min(c, 4))
 * @param {number} c
 * @param {Int32Array} candLight
 * @param {Float64Array} candScore
 */
function rankCandidate(top, ranked, c, candLight, candScore) {
  const score = candScore[c];
  const j = candLight[c];
  let at = ranked;
  while (at > 0) {
    const other = top[at - 1];
    const os = candScore[other];
    if (score > os || (score === os && j < candLight[other])) at--;
    else break;
  }
  if (at < MAX_LOCAL_LIGHTS) {
    for (let r = ranked < MAX_LOCAL_LIGHTS ? ranked : MAX_LOCAL_LIGHTS - 1; r > at; r--) top[r] = top[r - 1];
    top[at] = c;
  }
}

/**
 * Slot `r` of `out` unused: index -1, type -1, zeros.
 * @param {LightingResult} out
 * @param {number} r
 */
function clearLocalLight(out, r) {
  const r3 = 3 * r;
  const r4 = 4 * r;
  out.index[r] = -1;
  out.type[r] = -1;
  for (let i = 0; i < 3; i++) {
    out.position[r3 + i] = 0;
    out.direction[r3 + i] = 0;
    out.color[r3 + i] = 0;
    out.cone[r3 + i] = 0;
  }
  for (let i = 0; i < 4; i++) out.attenuation[r4 + i] = 0;
  out.score[r] = 0;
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
