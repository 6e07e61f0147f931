/**
 * Recording lookups into a msgpack "leafcube.trace" (format 1.2: the sidecar named by its manifest sha256 and by
 * content; with `{ lighting: true }` the local lights, the folded cube and the style values too).
 * @module leafcube-client/recorder
 */

import type { AmbientSidecar } from './core.js';

/** The `format` string of a trace: "leafcube.trace". */
export declare const TRACE_FORMAT_NAME: 'leafcube.trace';
/** The trace format version the recorder writes, with or without lighting: "1.2". */
export declare const TRACE_FORMAT_VERSION: '1.2';
/** The trace format version a recorder with `{ lighting: true }` writes: the same, "1.2". */
export declare const TRACE_FORMAT_VERSION_LIGHTING: '1.2';

/** What a trace 1.2 identifies its sidecar by, copied from the sidecar's manifest. */
export interface SidecarIdentity {
  /** buffer.sha256: sha256 hex of the uncompressed buffer (the arrays; compression never changes it). */
  bufferSha256: string;
  /** source.sha256: sha256 hex of the BSP the sidecar was built from. */
  sourceSha256: string;
  /** source.fileName. */
  sourceFileName: string;
  /** lighting.flavour: the flavour built, null when unlit. */
  flavour: 'hdr' | 'ldr' | null;
}

/** A decoded trace, with aligned typed arrays. */
export interface Trace {
  format: 'leafcube.trace';
  formatVersion: string;
  manifestSha256: string;
  sidecarFormatVersion: string;
  /** (1.2) the sidecar manifest's buffer.sha256. */
  bufferSha256?: string;
  /** (1.2) its source.sha256. */
  sourceSha256?: string;
  /** (1.2) its source.fileName. */
  sourceFileName?: string;
  /** (1.2) its lighting.flavour. */
  flavour?: 'hdr' | 'ldr' | null;
  count: number;
  /** [count, 3] float64 Source positions. */
  positions: Float64Array;
  leaf: Int32Array;
  /** 0 or 1. */
  lit: Uint8Array;
  /** [count, 18] float32, Source face order (the 1.0 ambient cube). */
  cube: Float32Array;
  /** (1.1, lighting) [count, 4] local-light indices in rank order, -1 padded. */
  lights?: Int32Array;
  /** (1.1, lighting) [count, 18] the folded cube. */
  litCube?: Float32Array;
  /** (1.1, lighting) the styleValues row of each lookup, in [0, styleSetCount). */
  styleSet?: Int32Array;
  /** (1.1, lighting) [styleSetCount, 64] distinct style-value snapshots. */
  styleValues?: Float64Array;
  /** (1.1, lighting) Q. */
  styleSetCount?: number;
  /** (static props) the prop each lookup lit, -1 for a plain lookup. */
  prop?: Int32Array;
}

/**
 * Records lookups against one sidecar in growable typed arrays (capacity doubles). With `{ lighting: true }` each
 * record is a computeLighting at the sidecar's current lightStyles (the trace's lighting fields).
 */
export declare class LookupRecorder {
  /** @param sidecar binds the recorder now (otherwise the first record does) */
  constructor(sidecar?: AmbientSidecar, options?: { initialCapacity?: number; lighting?: boolean });
  /** Whether this recorder records lighting (the trace's lighting fields). */
  readonly lighting: boolean;
  /** Lighting: [count, 4] local-light indices, -1 padded (a view). */
  readonly lights: Int32Array;
  /** Lighting: [count, 18] folded cubes (a view). */
  readonly litCube: Float32Array;
  /** Lighting: the styleValues row of each lookup (a view). */
  readonly styleSet: Int32Array;
  /** Lighting: [styleSetCount, 64] style-value snapshots (a view). */
  readonly styleValues: Float64Array;
  /** Lighting: the number of styleValues rows. */
  readonly styleSetCount: number;
  /** Number of lookups recorded. */
  readonly count: number;
  /** manifestSha256 of the sidecar recorded against, or null before binding. */
  readonly manifestSha256: string | null;
  /** formatVersion of that sidecar, or null before binding. */
  readonly sidecarFormatVersion: string | null;
  /** What identifies that sidecar by content (a copy, from its manifest), or null before binding. */
  readonly identity: SidecarIdentity | null;
  /** [count, 3] positions (a view, valid until the next record). */
  readonly positions: Float64Array;
  /** Leaf of each lookup (a view). */
  readonly leaf: Int32Array;
  /** Lit flag of each lookup, 0 or 1 (a view). */
  readonly lit: Uint8Array;
  /** [count, 18] cubes (a view). */
  readonly cube: Float32Array;
  /**
   * Looks a point up and records it.
   * @throws Error "LookupRecorder: ..." when the sidecar has no manifestSha256, its manifest lacks buffer.sha256,
   *   source.sha256, source.fileName or lighting.flavour, or it differs from earlier records
   * @returns lit
   */
  record(sidecar: AmbientSidecar, x: number, y: number, z: number): boolean;
  /** The static prop each lookup lit, -1 for a plain lookup (a view). */
  readonly prop: Int32Array;
  /** How many records are static props'. */
  readonly propCount: number;
  /**
   * Records the lighting the client holds for static props (format 1.2): `lighting.result(i)` as it is, at each prop's
   * lighting origin (default every prop), tagged with the prop (the trace's `prop` field); with `{ lighting: true }`
   * the lights, folded cube and style values too. Call `lighting.refresh()` after changing styles first.
   * @throws Error "LookupRecorder: ..." when `lighting` is not the sidecar's own
   * @returns how many were recorded
   */
  recordProps(sidecar: AmbientSidecar, lighting: import('./props.js').StaticPropLighting, props?: ArrayLike<number>): number;
  /** Forgets every record and style row (keeps capacity and binding). */
  clear(): void;
  /** The trace as msgpack bytes. */
  toMsgpack(): Uint8Array;
}

/**
 * Decodes and checks a trace written by LookupRecorder#toMsgpack (copies the bin fields so they are aligned).
 * @throws Error "decodeTrace: ..."
 */
export declare function decodeTrace(bytes: ArrayLike<number> | ArrayBuffer | Uint8Array): Trace;
