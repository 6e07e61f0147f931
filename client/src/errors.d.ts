/**
 * The error every refusal of a sidecar throws: a SidecarError, whose `code` says which layer refused and whose
 * message starts with "AmbientSidecar: ".
 * @module leafcube-client/errors
 */

/**
 * Which layer refused:
 * - `'format'`: the manifest's `format` is not "leafcube.sidecar".
 * - `'version'`: `formatVersion` is not "MAJOR.MINOR", or of a major version this reader does not read.
 * - `'manifest'`: manifest.json is unreadable (too large, not UTF-8, not JSON, not an object), or a field is
 *   invalid (byteOrder, counts, lighting, coordinates, buffer, lightStyles, worldLights).
 * - `'layout'`: the arrays and the buffer do not fit together (dtype, shape, count, byteLength, alignment,
 *   bounds, overlaps, bytes after the last array, over `maxByteLength`, lengths no zstd frame can have).
 * - `'buffer'`: the bytes handed in are not bytes, or not the declared length.
 * - `'zstd'`: the frame header is unacceptable, decoding failed, or the decoder gave other than `byteLength` bytes.
 * - `'sha256'`: `verifySha256` found a sum missing or not matching.
 * - `'index'`: an index or value a lookup cannot follow (plane, child, leaf, sample, light, cycle, non-finite).
 * - `'platform'`: big-endian, no WebCrypto, or no zstd DecompressionStream.
 * - `'option'`: an invalid option (maxByteLength, manifestSha256, verifySha256 with parseSidecar, zstdDecoder,
 *   format), or an asynchronous decoder given to the synchronous parseSidecar.
 */
export type SidecarErrorCode =
  | 'format'
  | 'version'
  | 'manifest'
  | 'layout'
  | 'buffer'
  | 'zstd'
  | 'sha256'
  | 'index'
  | 'platform'
  | 'option';

/** Every SidecarErrorCode, in the order above. */
export declare const SIDECAR_ERROR_CODES: ReadonlyArray<SidecarErrorCode>;

/**
 * A refused sidecar (or an option or platform that cannot read one). `message` is
 * "AmbientSidecar: " + (`url` + ": " when known) + `reason`.
 */
export declare class SidecarError extends Error {
  /**
   * @param code one of SIDECAR_ERROR_CODES (another throws a TypeError)
   * @param reason what was expected and what was found, without the prefix
   */
  constructor(code: SidecarErrorCode, reason: string, options?: { cause?: unknown; url?: string | null });
  readonly name: 'SidecarError';
  /** Which layer refused. */
  readonly code: SidecarErrorCode;
  /** What was expected and what was found (the message without its prefix and URL). */
  readonly reason: string;
  /** The URL of the file refused, when a loader knows it; otherwise null. */
  readonly url: string | null;
}

/** Throws a SidecarError. */
export declare function fail(code: SidecarErrorCode, reason: string, cause?: unknown): never;

/** The same error with the URL of its file (the original as its cause); one that has a URL is returned as it is. */
export declare function withUrl(error: SidecarError, url: string): SidecarError;

/** A value found where another was expected, for a message: a number as written, else JSON, at most 80 characters. */
export declare function describeValue(value: unknown): string;
