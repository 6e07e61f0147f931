/**
 * leafcube client core: parse a sidecar, look up Source leaf ambient cubes and (format 1.1) light a point with the
 * map's world lights (no three.js dependency).
 * @module leafcube-client/core
 */

import type { LightingResult, LightStyles } from './lighting.js';

export {
  BUILTIN_LIGHT_STYLES,
  LEAF_FLAGS_RADIAL,
  LEAF_FLAGS_SKY,
  LEAF_FLAGS_SKY2D,
  LIGHT_FLAG_IN_AMBIENT_CUBE,
  LIGHT_POINT,
  LIGHT_SKY,
  LIGHT_SPOT,
  LIGHT_STYLE_COUNT,
  LIGHT_STYLE_RATE,
  LIGHT_SURFACE,
  LightStyleEntry,
  LightStyles,
  LightingResult,
  lightStyleValue,
} from './lighting.js';

/** The `format` string of a sidecar manifest: "leafcube.sidecar". */
export declare const FORMAT_NAME: 'leafcube.sidecar';
/** The sidecar format version this reader implements ("1.1": world lights); it reads any 1.x (1.0: no lights). */
export declare const FORMAT_VERSION: '1.1';
/** The major format version this reader accepts (1). */
export declare const SUPPORTED_MAJOR_VERSION: 1;
/** Every array starts at a multiple of this many bytes (16) in the uncompressed buffer. */
export declare const ALIGNMENT: 16;
/** The cube face order of the format and of every cube written: +X, -X, +Y, -Y, +Z, -Z. */
export declare const CUBE_FACE_ORDER: readonly ['+x', '-x', '+y', '-y', '+z', '-z'];
/** The default limit on the uncompressed buffer (256 MiB); `maxByteLength` in the options changes it. */
export declare const MAX_BUFFER_BYTES: number;
/** The most bytes of manifest.json the reader parses (1 MiB). */
export declare const MAX_MANIFEST_BYTES: number;
/** The most world lights a sidecar may have (65535: visibleLights holds uint16 indices). */
export declare const MAX_LIGHTS: 65535;

/** P planes, N nodes, L leafs, S samples; (1.1) K lights, C clusters, M visible-light entries (0 in a 1.0 sidecar). */
export interface SidecarCounts {
  readonly planes: number;
  readonly nodes: number;
  readonly leafs: number;
  readonly samples: number;
  readonly lights: number;
  readonly clusters: number;
  readonly visibleLights: number;
}

/** Zero-copy views of every array of a sidecar (the 1.1 ones only in a 1.1 sidecar). */
export interface SidecarArrays {
  /** [P, 4] normal x, y, z, dist. */
  readonly planes: Float32Array;
  /** [N, 3] plane, children[0] (front), children[1] (back); a child < 0 is the leaf -1 - child. */
  readonly nodes: Int32Array;
  /** [L, 6] mins x, y, z, maxs x, y, z (Source units). */
  readonly leafBounds: Int16Array;
  /** [L, 3] source leaf (-1: unlit), first sample, sample count. */
  readonly leafAmbient: Int32Array;
  /** [S, 3] position quantised in the source leaf's bounds. */
  readonly samplePositions: Uint8Array;
  /** [S, 6, 3] r, g, b of each face (+X, -X, +Y, -Y, +Z, -Z). */
  readonly sampleColors: Uint8Array;
  /** [S, 6] signed exponent of each face. */
  readonly sampleExponents: Int8Array;
  /** (1.1) [L, 2] cluster (-1: none), flags (0x1 SKY, 0x2 RADIAL, 0x4 SKY2D). */
  readonly leafVis?: Int16Array;
  /**
   * (1.1) [K, 16] origin xyz, intensity rgb, normal xyz, stopdot, stopdot2, exponent, radius, constant, linear,
   * quadratic attenuation.
   */
  readonly lightParams?: Float32Array;
  /** (1.1) [K, 3] type (0 surface, 1 point, 2 spot, 3 sky), style 0..63, flags (0x1 INAMBIENTCUBE). */
  readonly lightInfo?: Int32Array;
  /** (1.1) [C + 1, 2] first, count into visibleLights; row 0 is every light, row c + 1 cluster c's. */
  readonly clusterLights?: Int32Array;
  /** (1.1) [M] light indices, ascending within each list. */
  readonly visibleLights?: Uint16Array;
}

/** Options of {@link parseSidecar} and {@link parseSidecarAsync}. */
export interface ParseOptions {
  /** Verify buffer.storedSha256, buffer.sha256 and every array's sha256 (parseSidecarAsync only). */
  verifySha256?: boolean;
  /** The manifest's sha256 hex when the caller already knows it (taken as given). */
  manifestSha256?: string | null;
  /** The largest uncompressed buffer to accept (default MAX_BUFFER_BYTES), checked before any allocation. */
  maxByteLength?: number;
}

/** manifest.json as a parsed object, its text, or its bytes. */
export type ManifestInput = object | string | ArrayBuffer | ArrayBufferView;
/** The arrays file exactly as stored (arrays.bin or arrays.bin.zst). */
export type BufferInput = ArrayBuffer | ArrayBufferView;
/** Where a lookup writes its 18 values. */
export type CubeOutput = Float32Array | Float64Array | number[];

/**
 * Reads and checks a manifest on its own (format and version first, then the whole layout), before its buffer
 * is fetched. Throws "AmbientSidecar: ..." errors.
 */
export declare function parseManifest(manifest: ManifestInput, options?: { maxByteLength?: number }): Record<string, any>;

/**
 * Parses a sidecar synchronously: checks the format and version first (major 1), the manifest, the stored
 * length, decodes zstd, checks the arrays and every index, and returns zero-copy views. Does no hashing:
 * `verifySha256` is refused and `manifestSha256` is `options.manifestSha256` or null.
 * @throws Error "AmbientSidecar: ..."
 */
export declare function parseSidecar(manifest: ManifestInput, buffer: BufferInput, options?: ParseOptions): AmbientSidecar;

/**
 * Parses a sidecar like {@link parseSidecar}, verifies the sha256 sums when asked (WebCrypto), and sets
 * `manifestSha256` from the manifest's bytes or text (null where WebCrypto is unavailable).
 * Rejects with Error "AmbientSidecar: ...".
 */
export declare function parseSidecarAsync(
  manifest: ManifestInput,
  buffer: BufferInput,
  options?: ParseOptions,
): Promise<AmbientSidecar>;

/** The lower-case hex sha256 of some bytes, through WebCrypto (`crypto.subtle`). */
export declare function sha256Hex(data: ArrayBuffer | ArrayBufferView): Promise<string>;

/**
 * A parsed, fully validated sidecar with allocation-free lookups in the format's exact arithmetic.
 * Create one with {@link parseSidecar} or {@link parseSidecarAsync}.
 */
export declare class AmbientSidecar {
  /**
   * Validates and views an already uncompressed buffer (byteOffset a multiple of 16).
   * @throws Error "AmbientSidecar: ..."
   */
  constructor(
    manifest: Record<string, any>,
    data: Uint8Array,
    options?: { manifestSha256?: string | null; maxByteLength?: number },
  );
  /** The parsed manifest.json. */
  readonly manifest: Record<string, any>;
  /** The manifest's formatVersion, e.g. "1.1". */
  readonly formatVersion: string;
  /** P, N, L, S and (1.1) K, C, M. */
  readonly counts: SidecarCounts;
  /** K, the number of world lights (0 for a 1.0 sidecar). */
  readonly lightCount: number;
  /** Whether the sidecar has world lights (K > 0). */
  readonly hasLights: boolean;
  /** The style values computeLighting uses, from manifest.lightStyles (1.0: the built-in defaults). */
  readonly lightStyles: LightStyles;
  /** lighting.hasAmbient: false for a map without ambient light. */
  readonly hasAmbient: boolean;
  /** Alias of hasAmbient. */
  readonly lit: boolean;
  /** sha256 hex of the manifest.json bytes as loaded, or null when they were not available. */
  readonly manifestSha256: string | null;
  /** The uncompressed buffer (the views look into it). */
  readonly bytes: Uint8Array;
  /** Zero-copy typed-array views of every array. */
  readonly arrays: SidecarArrays;
  /**
   * The leaf holding a point (Source units): a tie goes to children[0], NaN to children[1]. At most N steps.
   * @returns a leaf index in [0, L)
   */
  findLeaf(x: number, y: number, z: number): number;
  /**
   * The ambient cube at a point (Source units): 18 float32 values, faces +X, -X, +Y, -Y, +Z, -Z, each r, g, b,
   * linear, written into `out` from `offset`. Zeros and false when unlit or the position is NaN/infinite.
   */
  sampleAmbientCube(x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
  /** Like sampleAmbientCube for a point already known to be in `leaf` (no tree walk). */
  sampleAmbientCubeInLeaf(leaf: number, x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
  /**
   * The lighting at a point (Source units) with the current `lightStyles`: the 1.0 ambient cube, and the world
   * lights of the leaf's cluster list (the sun only where the leaf sees the sky; lights already in a lit leaf's
   * cube skipped) whose colour at the point has a luminance > 0. The four brightest (ties: lower index) are the
   * local lights, for the shader; every other candidate is folded into `out.cube`. Exact float64 arithmetic in
   * the spec's order, float32 results; allocates nothing. A 1.0 sidecar, a sidecar without lights, and a NaN or
   * infinite position give no lights (`cube` = `ambientCube`).
   *
   * The selection is the public-evidence reading of the engine, marked [inferred] in the spec
   * (pipeline/leafcube/sidecar/__init__.py, "World lights" and "Lighting at a point").
   * @returns `out`
   * @throws TypeError "AmbientSidecar: ..." when `out` is not a LightingResult
   * @example
   * const lighting = new LightingResult();          // one per entity, reused
   * sidecar.lightStyles.advance(clock.elapsedTime);
   * sidecar.computeLighting(x, y, z, lighting);     // Source units
   * uploadCube(lighting.cube);                      // ambient + folded lights
   * for (let i = 0; i < lighting.count; i++) {      // up to four local lights, brightest first
   *   // lighting.type[i], position / direction / color (3 * i), attenuation (4 * i), cone (3 * i)
   * }
   */
  computeLighting(x: number, y: number, z: number, out: LightingResult): LightingResult;
}
