/**
 * Static props (sidecar format 1.2): placement as zero-copy typed-array views (StaticProps, `sidecar.staticProps`)
 * and lighting at each prop's lighting origin (StaticPropLighting: one LightingResult per prop, computed once,
 * re-lit only when a style it touched changes). No three.js dependency. `AmbientSidecar#staticProps` is a getter of
 * the sidecar class (staticPropsOf(sidecar)); the prop arrays are checked on first use, as the Python reader does.
 * @module leafcube-client/props
 */

import type { LightingResult } from './lighting.js';
import type { StaticPropsInfo } from './manifest.js';

/** propInfo column 3: the sprp record's stored lightingOrigin (flag 0x2: an info_lighting). */
export declare const LIGHTING_ORIGIN_STORED: 0;
/** propInfo column 3: the MDL's illumposition through the prop's angles, origin and scale. */
export declare const LIGHTING_ORIGIN_ILLUMPOSITION: 1;
/** propInfo column 3: no MDL found: the pipeline's fallback (README, "Static props"). */
export declare const LIGHTING_ORIGIN_FALLBACK: 2;

/** The STATIC_PROP_* flags (gamebspfile.h) as propInfo column 2 stores them. */
export declare const STATIC_PROP_FLAGS: Readonly<{
  FADES: 0x1;
  USE_LIGHTING_ORIGIN: 0x2;
  NO_DRAW: 0x4;
  IGNORE_NORMALS: 0x8;
  NO_SHADOW: 0x10;
  SCREEN_SPACE_FADE: 0x20;
  NO_PER_VERTEX_LIGHTING: 0x40;
  NO_SELF_SHADOWING: 0x80;
  NO_PER_TEXEL_LIGHTING: 0x100;
}>;

/** The linear value of each stored .vhv byte: Math.fround((2 * c / 255) ** 2.2) (256 values). */
export declare const BAKED_COLOR_LINEAR: Float32Array;

/** One baked mesh of a prop (a .vhv mesh header): its LOD, first row in bakedColors and vertex count. */
export interface BakedMesh {
  lod: number;
  first: number;
  count: number;
}

/**
 * A sidecar's static props: zero-copy views of its format 1.2 prop arrays (empty before 1.2 or when the map's
 * props were not decoded: see `manifestInfo.reason`). Read-only by convention.
 */
export declare class StaticProps {
  /**
   * Checks the prop arrays once, as the Python reader's validate_prop_indices (same rules, same messages). Prefer
   * staticPropsOf(sidecar) / `sidecar.staticProps`.
   * @throws TypeError "StaticProps: ..." for anything but an AmbientSidecar; SidecarError 'index' naming the array
   *   and row (a model outside staticProps.models, a source outside 0..2, a propBaked or bakedMeshes range outside,
   *   overlapping or out of order) or 'manifest' (lightingOriginSources or baked.props not the arrays' counts)
   */
  constructor(sidecar: import('./lookup.js').AmbientSidecar);
  readonly sidecar: import('./lookup.js').AmbientSidecar;
  /** R, the number of props. */
  readonly count: number;
  /** [R, 3] origin (Source units). */
  readonly origins: Float32Array;
  /** [R, 3] pitch, yaw, roll (degrees). */
  readonly angles: Float32Array;
  /** [R] uniform scale. */
  readonly scales: Float32Array;
  /** [R, 2] fadeMinDist, fadeMaxDist. */
  readonly fades: Float32Array;
  /** [R, 4] model, skin, flags, lighting-origin source. */
  readonly info: Int32Array;
  /** [R, 3] the point each prop is lit at (Source units). */
  readonly lightingOrigins: Float32Array;
  /** [R, 2] first row in bakedMeshes, row count (0, 0: not baked). */
  readonly baked: Int32Array;
  /** [Q, 3] lod, first row in bakedColors, vertex count (the .vhv's mesh headers, file order). */
  readonly bakedMeshes: Int32Array;
  /** [V, 4] r, g, b, a as stored. */
  readonly bakedColors: Uint8Array;
  /** The manifest's staticProps, or null before format 1.2. */
  readonly manifestInfo: Readonly<StaticPropsInfo> | null;
  /** The model dictionary, paths as stored. */
  readonly models: readonly string[];
  /** Model index of prop i. @throws RangeError for i outside [0, count) (as every accessor) */
  model(i: number): number;
  /** Model path of prop i ('' with an empty dictionary). */
  modelName(i: number): string;
  skin(i: number): number;
  /** STATIC_PROP_* flags, unsigned. */
  flags(i: number): number;
  /** LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_ILLUMPOSITION or LIGHTING_ORIGIN_FALLBACK. */
  lightingOriginSource(i: number): number;
  /** Whether VRAD's per-vertex colours of prop i are in the sidecar. */
  isBaked(i: number): boolean;
  /** The baked meshes of prop i in the .vhv's order (empty when not baked). */
  bakedMeshesOf(i: number): BakedMesh[];
  /** Vertices of prop i's baked meshes at one LOD (default 0): a mesh in the model's .dx80.vtx strip-group order. */
  bakedVertexCount(i: number, lod?: number): number;
  /**
   * Prop i's colours at one LOD decoded to linear RGB, 3 floats per vertex, the LOD's meshes back to back (vertex k
   * is the k-th vertex of the model's .dx80.vtx strip groups at that LOD). @throws RangeError when `out` is short
   */
  bakedLinearColors(i: number, lod?: number, out?: Float32Array): Float32Array;
}

/** The sidecar's StaticProps, made once per sidecar (also `sidecar.staticProps`). @throws SidecarError as new StaticProps */
export declare function staticPropsOf(sidecar: import('./lookup.js').AmbientSidecar): StaticProps;

/**
 * Every prop lit at its lighting origin: one LightingResult per prop, computed at construction with the sidecar's
 * lightStyles exactly as `sidecar.computeLighting` gives it there (and `leafcube props` in Python), re-lit by
 * refresh() only when a style in its styleMask changed.
 */
export declare class StaticPropLighting {
  /** @throws TypeError when `props` is not the sidecar's own StaticProps */
  constructor(sidecar: import('./lookup.js').AmbientSidecar, props?: StaticProps);
  readonly sidecar: import('./lookup.js').AmbientSidecar;
  readonly props: StaticProps;
  /** R. */
  readonly count: number;
  /** Prop i's lighting (the same object every time). @throws RangeError for i outside [0, count) */
  result(i: number): LightingResult;
  /** The LightStyles version prop i's result is valid for. */
  versionOf(i: number): number;
  /** Re-lights the props whose touched styles changed; returns how many (their indices: relit()). No allocation. */
  refresh(): number;
  /** The props the last refresh re-lit (a view, valid until the next refresh). */
  relit(): Int32Array;
  /**
   * [inferred] Prop i's run-time lighting as a baked prop: no ambient cube, only the styled lights (style 0 at 0),
   * recomputed only when a style it touched changed. Python: leafcube.reference.props.baked_prop_lighting.
   */
  bakedLighting(i: number): LightingResult;
}
