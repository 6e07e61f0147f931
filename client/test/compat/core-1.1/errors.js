// Frozen copy of client/src/errors.js at format 1.1 (commit 6f2ff58), kept unchanged for test/compat.test.mjs: a 1.1
// reader must read a 1.2 sidecar as the 1.1 sidecar it contains. Do not edit (except this header); the live
// reader is src/.

/**
 * The error every refusal of a sidecar throws: {@link SidecarError}, an Error whose `code` says which layer
 * refused and whose message starts with "AmbientSidecar: ".
 *
 * @module leafcube-client/errors
 */

const PREFIX = 'AmbientSidecar: ';

/**
 * @typedef {'format' | 'version' | 'manifest' | 'layout' | 'buffer' | 'zstd' | 'sha256' | 'index' | 'platform' |
 *   'option'} SidecarErrorCode
 */

/**
 * The codes a {@link SidecarError} carries, each naming what was refused:
 * - `'format'`: the manifest's `format` is not "leafcube.sidecar" (not a leafcube manifest at all).
 * - `'version'`: `formatVersion` is not "MAJOR.MINOR", or its major version is not the one this reader reads.
 * - `'manifest'`: manifest.json is unreadable (too large, not UTF-8, not JSON, not an object) or one of its
 *   fields is invalid (byteOrder, counts, lighting, coordinates, buffer, lightStyles, worldLights).
 * - `'layout'`: the arrays and the buffer do not fit together: an array's dtype, shape, count, byteLength,
 *   alignment or bounds, overlapping arrays, bytes after the last array, a buffer over `maxByteLength`, or stored
 *   and uncompressed lengths no buffer (or zstd frame) can have.
 * - `'buffer'`: the bytes handed in are not bytes, or not the length the manifest declares.
 * - `'zstd'`: the zstd frame header is unacceptable (no content size, another size, a dictionary, a huge
 *   window), decoding failed, or the decoder gave other than exactly `buffer.byteLength` bytes.
 * - `'sha256'`: `verifySha256` found a sum missing or not matching.
 * - `'index'`: the arrays hold an index or value a lookup cannot follow (a plane, child, leaf, sample or light
 *   out of range, a cycle, a non-finite plane or light parameter, a light list that does not ascend).
 * - `'platform'`: this platform cannot read sidecars as asked (big-endian, no WebCrypto, no zstd
 *   DecompressionStream).
 * - `'option'`: an option is invalid (maxByteLength, manifestSha256, verifySha256 with parseSidecar,
 *   zstdDecoder, format), or a synchronous parse was given an asynchronous decoder.
 * @type {ReadonlyArray<SidecarErrorCode>}
 */
export const SIDECAR_ERROR_CODES = Object.freeze([
  'format', 'version', 'manifest', 'layout', 'buffer', 'zstd', 'sha256', 'index', 'platform', 'option',
]);

/**
 * A refused sidecar (or an option or platform that cannot read one). `message` is
 * "AmbientSidecar: " + (`url` + ": " when known) + `reason`.
 *
 * @example
 * try {
 *   sidecar = await new AmbientSidecarLoader().loadAsync(url);
 * } catch (e) {
 *   if (e instanceof SidecarError && e.code === 'version') showUpgradeHint(e.url);
 *   else throw e;
 * }
 */
export class SidecarError extends Error {
  /**
   * @param {SidecarErrorCode} code one of {@link SIDECAR_ERROR_CODES}
   * @param {string} reason what was expected and what was found, without the "AmbientSidecar: " prefix
   * @param {{ cause?: unknown, url?: string | null }} [options] the underlying error; the URL of the file refused
   */
  constructor(code, reason, options = {}) {
    if (!SIDECAR_ERROR_CODES.includes(code)) {
      throw new TypeError(`SidecarError: code ${JSON.stringify(code)} is not one of ${SIDECAR_ERROR_CODES.join(', ')}`);
    }
    const url = options.url ?? null;
    const message = PREFIX + (url === null ? '' : `${url}: `) + reason;
    super(message, options.cause === undefined ? undefined : { cause: options.cause });
    this.name = 'SidecarError';
    /** Which layer refused; one of {@link SIDECAR_ERROR_CODES}. @type {SidecarErrorCode} */
    this.code = code;
    /** What was expected and what was found (the message without its prefix and URL). */
    this.reason = reason;
    /** The URL of the file refused, when a loader knows it; otherwise null. @type {string | null} */
    this.url = url;
  }
}

/**
 * Throws a {@link SidecarError}.
 * @param {SidecarErrorCode} code
 * @param {string} reason
 * @param {unknown} [cause]
 * @returns {never}
 */
export function fail(code, reason, cause) {
  throw new SidecarError(code, reason, cause === undefined ? {} : { cause });
}

/**
 * The same error with the URL of the file it is about (once: an error that already has a URL is returned as it
 * is). The original error becomes the cause.
 * @param {SidecarError} error
 * @param {string} url
 * @returns {SidecarError}
 */
export function withUrl(error, url) {
  if (error.url !== null) return error;
  return new SidecarError(error.code, error.reason, { url, cause: error });
}

/**
 * A short description of a value found where another was expected, for messages: a number as JavaScript
 * writes it (NaN, Infinity), anything else as JSON (or its type when it has none), at most 80 characters.
 * @param {unknown} value
 * @returns {string}
 */
export function describeValue(value) {
  let text;
  if (typeof value === 'number' || typeof value === 'bigint' || value === undefined) {
    text = String(value);
  } else {
    try {
      text = JSON.stringify(value);
    } catch {
      text = undefined;
    }
    text ??= `a ${typeof value}`;
  }
  return text.length > 80 ? `${text.slice(0, 77)}...` : text;
}
