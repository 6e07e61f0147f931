/**
 * Recording lookups into a msgpack "leafcube.trace" (format 1.0).
 * @module leafcube-client/recorder
 */

import type { AmbientSidecar } from './core.js';

/** The `format` string of a trace: "leafcube.trace". */
export declare const TRACE_FORMAT_NAME: 'leafcube.trace';
/** The trace format version written: "1.0". */
export declare const TRACE_FORMAT_VERSION: '1.0';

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
  /** [count, 18] float32, Source face order. */
  cube: Float32Array;
}

/** Records lookups against one sidecar in growable typed arrays (capacity doubles). */
export declare class LookupRecorder {
  /** @param sidecar binds the recorder now (otherwise the first record does) */
  constructor(sidecar?: AmbientSidecar, options?: { initialCapacity?: number });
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
  /** Forgets every record (keeps capacity and binding). */
  clear(): void;
  /** The trace as msgpack bytes. */
  toMsgpack(): Uint8Array;
}

/**
 * Decodes and checks a trace written by LookupRecorder#toMsgpack (copies the bin fields so they are aligned).
 * @throws Error "decodeTrace: ..."
 */
export declare function decodeTrace(bytes: ArrayLike<number> | ArrayBuffer | Uint8Array): Trace;
