/**
 * leafcube client lighting (sidecar format 1.1): the world lights the engine adds on top of the leaf ambient cube,
 * evaluated at a point exactly as the format's "Lighting at a point" prescribes (pipeline/leafcube/sidecar/__init__.py),
 * and the light styles that scale them. No three.js dependency.
 *
 * The light selection (candidates, ranking, the fold into the cube) is the reading of the public evidence that
 * the spec marks [inferred]: Valve's own selection code is not public. It is what `leafcube replay` recomputes.
 * @module leafcube-client/lighting
 */

// The light types, flags and style constants below are the format's (FORMAT.constants of ./format.js, generated from
// pipeline/leafcube/sidecar/format.py); the literal types are their values in format 1.1.

/** World light type 0: a surface light (emitter cosine, 1 / max(1, d^2)). */
export declare const LIGHT_SURFACE: 0;
/** World light type 1: a point light, 1 / (c + l d + q d^2). */
export declare const LIGHT_POINT: 1;
/** World light type 2: a spotlight. */
export declare const LIGHT_SPOT: 2;
/** World light type 3: a skylight (the sun), directional. */
export declare const LIGHT_SKY: 3;
/** The most local lights a point gets (4). */
export declare const MAX_LOCAL_LIGHTS: 4;
/** The number of light styles (64). */
export declare const LIGHT_STYLE_COUNT: 64;
/** Style patterns play at this many characters a second (10, [inferred]). */
export declare const LIGHT_STYLE_RATE: 10;
/** lightInfo flag DWL_FLAGS_INAMBIENTCUBE (0x1). */
export declare const LIGHT_FLAG_IN_AMBIENT_CUBE: 1;
/** leafVis flag LEAF_FLAGS_SKY (0x1). */
export declare const LEAF_FLAGS_SKY: 1;
/** leafVis flag LEAF_FLAGS_RADIAL (0x2). */
export declare const LEAF_FLAGS_RADIAL: 2;
/** leafVis flag LEAF_FLAGS_SKY2D (0x4). */
export declare const LEAF_FLAGS_SKY2D: 4;

/** The engine's built-in style patterns (world.cpp): 0 "m", 1..12 animated, 63 "a". Other styles default to "m". */
export declare const BUILTIN_LIGHT_STYLES: Readonly<Record<number, string>>;

/**
 * The value of a pattern character: (c - 'a') * 22 / 264 in float64 ('a' = 0, 'm' = 1).
 * @throws RangeError "LightStyles: ..." for anything but one character 'a'..'z'
 */
export declare function lightStyleValue(char: string): number;

/** One entry of the manifest's `lightStyles` (format 1.1). */
export interface LightStyleEntry {
  /** 1..63. */
  readonly style: number;
  /** The default pattern, 'a'..'z'. */
  readonly pattern: string;
  /** false: the style starts off ('a') until switched on. */
  readonly startsOn: boolean;
  /** The light entities with this style. */
  readonly targetnames: readonly string[];
}

/** Why a manifest `lightStyles` value is invalid, or null when it is valid. */
export declare function lightStylesProblem(entries: unknown): string | null;

/**
 * The 64 light style values a sidecar's lights are scaled by (`sidecar.lightStyles`), and their animation.
 *
 * Initial state: each manifest style plays its pattern when `startsOn`, else 'a' (0); built-in styles 1..12 play
 * their pattern; style 0 and the others are 'm' (1.0), 63 'a'. A pattern plays at 10 characters a second from the
 * time it was set: character `pattern[floor((t - start) * 10) mod length]`, value `(c - 'a') * 22 / 264`.
 * Each call that changes a value increments `version` once and sets `changedAt[s]` for the styles that changed.
 * Errors are thrown with a "LightStyles: " prefix.
 *
 * @example
 * const styles = sidecar.lightStyles;
 * styles.setOn('lamp_hall', false);                   // by targetname
 * styles.setPattern(32, 'mmamammmmammamamaaamammma'); // from now
 * styles.setValue(33, 0.5);                           // fixed
 * styles.advance(clock.elapsedTime);                  // every frame (absolute seconds)
 * // an entity lit at version v with lighting.styleMask re-lights when, for a style s of the mask,
 * // styles.changedAt[s] > v
 */
export declare class LightStyles {
  /** @param styles the manifest's lightStyles (default: none) @throws Error "LightStyles: ..." */
  constructor(styles?: readonly LightStyleEntry[]);
  /** Current value of each style (float64, 64 values; style 0 is 1.0 unless set). Read-only by convention. */
  readonly values: Float64Array;
  /** The version at which each style last changed (0: never). */
  readonly changedAt: Int32Array;
  /** The manifest's lightStyles entries (frozen copies). */
  readonly styles: readonly LightStyleEntry[];
  /** Increments whenever any value changes (0 at the start). */
  readonly version: number;
  /** The time of the last advance, in seconds (0 at the start). */
  readonly time: number;
  /** The pattern a style plays now, or null when it holds a value from setValue. */
  patternOf(style: number): string | null;
  /** The styles of the light entities with this targetname, ascending (empty when none). */
  stylesOf(targetname: string): number[];
  /**
   * Plays `pattern` (non-empty, 'a'..'z') on `style` (0..63) from the current time.
   * @returns whether the style's value changed
   */
  setPattern(style: number, pattern: string): boolean;
  /**
   * Holds `style` (0..63) at a fixed finite value >= 0 (1 = 'm').
   * @returns whether the style's value changed
   */
  setValue(style: number, value: number): boolean;
  /**
   * Switches a style (0..63), or every style of the light entities with a targetname, on (the default pattern:
   * the manifest's, else the built-in one, else 'm') or off ('a'), from the current time.
   * @returns whether any value changed
   * @throws Error "LightStyles: ..." for an unknown targetname
   */
  setOn(styleOrTargetname: number | string, on: boolean): boolean;
  /**
   * Sets the time (absolute seconds since the start, finite; it may go back) and updates every animated style.
   * @returns whether any value changed
   */
  advance(timeSeconds: number): boolean;
}

/**
 * The lighting at a point, as `AmbientSidecar#computeLighting` writes it: every field is preallocated (keep one
 * per entity). Cubes in Source face order (+X, -X, +Y, -Y, +Z, -Z), r, g, b, linear; positions and directions
 * in Source units and axes (Z up). Local light i < count in rank order; slots >= count hold index -1, type -1
 * and zeros.
 *
 * Per-pixel shading of local light i at P with unit normal N: D = (position - P) / d (sun: -direction);
 * distance 1 / (c + l d + q d^2) (surface: 1 / max(1, d^2); sun: 1), 0 when radius > 0 and d > radius;
 * dot = -(D . direction); cone 0 if dot <= stopdot2, 1 if dot >= stopdot, else
 * ((dot - stopdot2) / (stopdot - stopdot2)) ** exponent (a surface light: cone = dot where dot > 0.01, else 0,
 * `FORMAT.constants.surfaceEmitterMin`); diffuse += color * distance * cone * max(0, N . D).
 */
export declare class LightingResult {
  constructor();
  /** The leaf holding the point. */
  leaf: number;
  /** Whether the 1.0 lookup is lit (false for a NaN / infinite position). */
  lit: boolean;
  /** Local lights, 0..4. */
  count: number;
  /** Candidates folded into `cube`. */
  folded: number;
  /** count + folded. */
  candidates: number;
  /** The 1.0 ambient cube alone (18). */
  readonly ambientCube: Float32Array;
  /** Ambient plus every folded candidate (18). */
  readonly cube: Float32Array;
  /** Light index of each local light, -1 when unused (4). */
  readonly index: Int32Array;
  /** 0 surface, 1 point, 2 spot, 3 sun; -1 when unused (4). */
  readonly type: Int32Array;
  /** Origin x, y, z per light (Source units; sun 0, 0, 0) (12). */
  readonly position: Float32Array;
  /** Unit normal per light: spot axis, surface normal, or the direction the sun's light travels (12). */
  readonly direction: Float32Array;
  /** intensity * style value, linear (12). */
  readonly color: Float32Array;
  /** constant, linear, quadratic, radius per light; surface 0, 0, 1, radius (max(1, d^2)); sun 1, 0, 0, 0 (16). */
  readonly attenuation: Float32Array;
  /** stopdot, stopdot2, exponent per light; point and sun -1, -2, 1; surface 1, 0, 1 (12). */
  readonly cone: Float32Array;
  /** The ranking score per local light (float64) (4). */
  readonly score: Float64Array;
  /** Bit s (word s >> 5, bit s & 31) for every non-zero style considered at the point (2). */
  readonly styleMask: Uint32Array;
}

/** The format 1.1 light arrays (zero-copy views). */
export interface WorldLightArrays {
  readonly leafVis: Int16Array;
  readonly lightParams: Float32Array;
  readonly lightInfo: Int32Array;
  readonly clusterLights: Int32Array;
  readonly visibleLights: Uint16Array;
  /**
   * [L, 6] leaf bounds: with them, a point inside its leaf's box skips the lights that are a candidate nowhere in
   * the box (radius sphere missing it; surface light or narrow spot with the box behind it): the same bits.
   */
  readonly leafBounds?: Int16Array;
}

/**
 * The validated world lights of one sidecar and their evaluation (spec steps 1-4 after the 1.0 lookup), with
 * scratch sized for the longest list. AmbientSidecar builds one; use `AmbientSidecar#computeLighting`.
 */
export declare class WorldLights {
  /**
   * Validates the arrays (types 0..3, styles 0..63, finite parameters, list ranges inside [0, M], indices < K,
   * lists strictly ascending); `fail` throws the error (default: Error "WorldLights: ...").
   */
  constructor(
    arrays: WorldLightArrays,
    counts: { readonly leafs: number; readonly lights: number; readonly clusters: number; readonly visibleLights: number },
    fail?: (message: string) => never,
  );
  /** K. */
  readonly count: number;
  /** The longest light list. */
  readonly longestList: number;
  /** The clusterLights row a leaf uses (cluster + 1 when 0 <= cluster < C, else 0). */
  listRow(leaf: number): number;
  /**
   * Steps 1 (the list) to 4 at a point in `leaf` from `out.ambientCube`; `leafLit` is the leaf's
   * sample count > 0. Allocates nothing but the first time a (leaf, leafLit) pair is met (its light lists).
   */
  evaluate(leaf: number, leafLit: boolean, x: number, y: number, z: number, styleValues: Float64Array, out: LightingResult): void;
}

/** Writes "no world lights" into `out` (cube = ambientCube, no local lights, empty styleMask). */
export declare function clearLighting(out: LightingResult): void;
