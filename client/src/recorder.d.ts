/**
 * Recording lookups into a msgpack "leafcube.trace" (format 1.0; 1.1 with `{ lighting: true }`: the local lights,
 * the folded cube and the style values too).
 * @module leafcube-client/recorder
 */

import type { AmbientSidecar } from './core.js';

/** The `format` string of a trace: "leafcube.trace". */
export declare const TRACE_FORMAT_NAME: 'leafcube.trace';
/** The trace format version a recorder without lighting writes: "1.0". */
export declare const TRACE_FORMAT_VERSION: '1.0';
/** The trace format version a recorder with `{ lighting: true }` writes: "1.1". */
export declare const TRACE_FORMAT_VERSION_LIGHTING: '1.1';

/** A decoded trace, with aligned typed arrays. */
export interface Trace {
  format: 'leafcube.trace';
  formatVersion: string;
  manifestSha256: string;
  sidecarFormatVersion: string;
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
}

/**
 * Records lookups against one sidecar in growable typed arrays (capacity doubles). With `{ lighting: true }` each
 * record is a computeLighting at the sidecar's current lightStyles (trace 1.1).
 */
export declare class LookupRecorder {
  /** @param sidecar binds the recorder now (otherwise the first record does) */
  constructor(sidecar?: AmbientSidecar, options?: { initialCapacity?: number; lighting?: boolean });
  /** Whether this recorder records lighting (trace 1.1). */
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
   * @throws Error "LookupRecorder: ..." when the sidecar has no manifestSha256 or differs from earlier records
   * @returns lit
   */
  record(sidecar: AmbientSidecar, x: number, y: number, z: number): boolean;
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
