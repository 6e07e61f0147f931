/**
 * The lookups of a parsed sidecar: AmbientSidecar, its validated views and the allocation-free lookups in the
 * format's exact arithmetic (world lights through ./lighting.js).
 * @module leafcube-client/lookup
 */

import type { FormatDeclaration } from './format.js';
import type { LightingResult, LightStyles } from './lighting.js';
import type { SidecarCounts, SidecarLayout } from './manifest.js';

/**
 * bspflags.h CONTENTS_SOLID (0x1): a leaf whose leafContents has this bit is solid (outside the map or inside a
 * wall). The same value as Python's leafcube.reference.lookup.CONTENTS_SOLID.
 */
export declare const CONTENTS_SOLID: 0x1;

/** Zero-copy views of every array of a sidecar (the 1.1 ones only from 1.1, the 1.2 one only from 1.2). */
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
  /** (1.2) [L] dleaf_t contents of every leaf (CONTENTS_* bits as stored); solid where & CONTENTS_SOLID. */
  readonly leafContents?: Int32Array;
  /** Any other array of the declaration read with (`options.format`). */
  readonly [name: string]: ArrayBufferView | undefined;
}

/** Options of the AmbientSidecar constructor. */
export interface SidecarOptions {
  /** The sha256 hex of the manifest's bytes, when known. */
  manifestSha256?: string | null;
  /** With a raw manifest: the largest uncompressed buffer to accept (see LayoutOptions). */
  maxByteLength?: number | null;
  /** With a raw manifest: the declaration to read with (see LayoutOptions; for tests). */
  format?: FormatDeclaration | null;
}

/** Where a lookup writes its 18 values. */
export type CubeOutput = Float32Array | Float64Array | number[];

/**
 * A parsed, fully validated sidecar with allocation-free lookups in the format's exact arithmetic.
 * Create one with parseSidecar or parseSidecarAsync.
 */
export declare class AmbientSidecar {
  /** bspflags.h CONTENTS_SOLID (0x1): isSolidLeaf is `leafContents(leaf) & CONTENTS_SOLID`. */
  static readonly CONTENTS_SOLID: 0x1;
  /**
   * Views an already uncompressed buffer (byteOffset a multiple of 16) and validates every index. Takes a layout
   * from parseLayout as checked, or a raw manifest object, which it checks in full.
   * @throws SidecarError
   */
  constructor(manifest: SidecarLayout | Record<string, any>, data: Uint8Array, options?: SidecarOptions);
  /** The parsed manifest.json. */
  readonly manifest: Record<string, any>;
  /** The checked layout the sidecar was made from. */
  readonly layout: SidecarLayout;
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
  /**
   * (1.2) The static props (empty before 1.2), made once; the prop arrays are checked on this first use.
   * @throws SidecarError 'index' / 'manifest' for lying prop arrays
   */
  readonly staticProps: import('./props.js').StaticProps;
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
   * The contents of a leaf in [0, L) (dleaf_t's CONTENTS_* bits, from the 1.2 array leafContents); 0 for every
   * leaf of an older sidecar. Allocates nothing.
   * @throws RangeError "AmbientSidecar: ..." for a leaf outside [0, L)
   */
  leafContents(leaf: number): number;
  /**
   * Whether a leaf in [0, L) is solid (`leafContents(leaf) & CONTENTS_SOLID`): a point in it is outside the map
   * or inside a wall. Never true before format 1.2. Allocates nothing.
   * @throws RangeError "AmbientSidecar: ..." for a leaf outside [0, L)
   * @example
   * if (sidecar.isSolidLeaf(sidecar.findLeaf(x, y, z))) label.textContent = 'in solid';
   */
  isSolidLeaf(leaf: number): boolean;
  /**
   * The ambient cube at a point (Source units): 18 float32 values, faces +X, -X, +Y, -Y, +Z, -Z, each r, g, b,
   * linear, written into `out` from `offset`. Zeros and false when unlit or the position is NaN/infinite.
   */
  sampleAmbientCube(x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
  /**
   * Like sampleAmbientCube for a point already known to be in `leaf` (no tree walk). Allocates nothing but on a
   * leaf's first lit lookup (its samples' colours are decoded then, not at load, and kept).
   */
  sampleAmbientCubeInLeaf(leaf: number, x: number, y: number, z: number, out: CubeOutput, offset?: number): boolean;
  /**
   * The lighting at a point (Source units) with the current `lightStyles`: the 1.0 ambient cube, and the world
   * lights of the leaf's cluster list (the sun only where the leaf sees the sky; lights already in a lit leaf's
   * cube skipped) whose colour at the point has a luminance > 0. The four brightest (ties: lower index) are the
   * local lights, for the shader; every other candidate is folded into `out.cube`. Exact float64 arithmetic in
   * the spec's order, float32 results; allocates nothing after a leaf's first lookup. A 1.0 sidecar, a sidecar without lights, and a NaN or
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
