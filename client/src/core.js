//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, Chrome 136+: every function here is compiled when the module loads, not on its
// first call; a first answer calls most of them once, cold, and compiling them lazily was a large part of it.)
/**
 * leafcube client core: parse a sidecar (manifest.json + arrays.bin[.zst]) into zero-copy typed-array
 * views, look up Source leaf ambient cubes with the exact arithmetic of the sidecar format 1.0, and (format 1.1)
 * light a point with the map's world lights ({@link AmbientSidecar#computeLighting}, see ./lighting.js).
 *
 * This module has no three.js dependency: it runs in browsers, workers and Node alike. It is the public entry
 * point (`leafcube-client/core`) of three layers, each owning its data:
 * - ./manifest.js: reads manifest.json, checks format and version first, then the whole layout once, against
 *   the format's declaration (./format.js), and returns a frozen {@link SidecarLayout};
 * - ./buffer.js: the stored bytes, the zstd frame header and its decoding (fzstd by default, or
 *   `options.zstdDecoder`), 16-byte alignment, sha256 through WebCrypto;
 * - ./lookup.js: {@link AmbientSidecar}, the validated views and the allocation-free lookups.
 * Every refusal is a {@link SidecarError} (./errors.js) with a `code`.
 *
 * Two entry points:
 * - {@link parseSidecarAsync} (recommended): can verify the sha256 sums (`options.verifySha256`), computes
 *   {@link AmbientSidecar#manifestSha256} from the manifest's bytes or text, and takes an asynchronous
 *   `options.zstdDecoder`. It is asynchronous because it uses WebCrypto (`crypto.subtle.digest`), which browsers
 *   offer only in secure contexts (https, localhost).
 * - {@link parseSidecar}: synchronous, never hashes; `manifestSha256` is `null` unless the caller passes
 *   `options.manifestSha256`.
 * Both take the manifest as an object, text or bytes, or as the {@link SidecarLayout} {@link parseLayout} made
 * from it (which is not checked again).
 *
 * All numbers in a sidecar are little-endian; this module refuses to run on a big-endian platform rather than
 * return wrong values.
 *
 * @module leafcube-client/core
 */

import {
  checkManifestSha256,
  checkPlatform,
  checkZstdDecoder,
  isThenable,
  manifestSha256Of,
  materialise,
  toUint8Array,
  verifyHashes,
} from './buffer.js';
import { fail } from './errors.js';
import { AmbientSidecar } from './lookup.js';
import { parseLayout } from './manifest.js';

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
  LightStyles,
  LightingResult,
  lightStyleValue,
} from './lighting.js';
export { FORMAT } from './format.js';
export { SIDECAR_ERROR_CODES, SidecarError } from './errors.js';
export {
  ALIGNMENT,
  CUBE_FACE_ORDER,
  FORMAT_NAME,
  FORMAT_VERSION,
  MAX_BUFFER_BYTES,
  MAX_LIGHTS,
  MAX_MANIFEST_BYTES,
  SUPPORTED_MAJOR_VERSION,
  isPlainFileName,
  isSidecarLayout,
  parseLayout,
  parseManifest,
} from './manifest.js';
export {
  createDecompressionStreamZstdDecoder,
  fzstdDecoder,
  isDecompressionStreamZstdSupported,
  sha256Hex,
} from './buffer.js';
export { AmbientSidecar } from './lookup.js';

/**
 * @typedef {import('./manifest.js').SidecarLayout} SidecarLayout
 * @typedef {import('./manifest.js').SidecarCounts} SidecarCounts
 * @typedef {import('./lookup.js').SidecarArrays} SidecarArrays
 * @typedef {import('./buffer.js').ZstdDecoder} ZstdDecoder
 */

/**
 * @typedef {object} ParseOptions
 * @property {boolean} [verifySha256=false] Check `buffer.storedSha256`, `buffer.sha256` and every array's
 *   `sha256` (only {@link parseSidecarAsync}; {@link parseSidecar} refuses this option).
 * @property {string | null} [manifestSha256] The sha256 hex of the manifest's bytes, when the caller already knows
 *   it (it is taken as given). Without it, {@link parseSidecarAsync} computes it from a manifest passed as bytes or
 *   text, and it is `null` otherwise.
 * @property {number} [maxByteLength] The largest uncompressed buffer to accept, in bytes (default
 *   {@link MAX_BUFFER_BYTES}); a manifest declaring more is refused before anything is allocated or decoded.
 * @property {ZstdDecoder | null} [zstdDecoder] Decodes a zstd buffer: `(stored, byteLength) => Uint8Array |
 *   Promise<Uint8Array>` (default: {@link fzstdDecoder}; {@link createDecompressionStreamZstdDecoder} gives the
 *   browser's native one). The frame header is checked before it is called and its output must be exactly
 *   `byteLength` bytes. {@link parseSidecar} needs it to return synchronously.
 * @property {import('./format.js').FormatDeclaration} [format] The declaration to read with (default
 *   {@link FORMAT}). For tests of the declaration and of forward compatibility only: a declaration with an array of
 *   a newer minor version makes the reader require it in sidecars of that version and expose it in
 *   `sidecar.arrays`.
 */

/**
 * Parses a sidecar synchronously. Checks `format` and `formatVersion` first (major 1 only), then the manifest,
 * the stored length, zstd-decodes when compressed, checks the arrays and validates every index, and returns
 * zero-copy views. It does no hashing: `options.verifySha256` is refused (use {@link parseSidecarAsync}), and
 * `manifestSha256` is `options.manifestSha256` or `null`.
 *
 * @param {object | string | ArrayBuffer | ArrayBufferView | SidecarLayout} manifest manifest.json as a parsed
 *   object, its text or its bytes, or the layout {@link parseLayout} made of it
 * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file exactly as stored (compressed or not)
 * @param {ParseOptions} [options]
 * @returns {AmbientSidecar}
 * @throws {SidecarError} "AmbientSidecar: ..." for anything invalid
 * @example
 * import { parseSidecar } from 'leafcube-client/core';
 * const sidecar = parseSidecar(manifestText, arraysBytes);
 * const cube = new Float32Array(18);
 * const lit = sidecar.sampleAmbientCube(x, y, z, cube);
 */
export function parseSidecar(manifest, buffer, options = {}) {
  checkPlatform();
  if (options.verifySha256) fail('option', 'verifySha256 needs WebCrypto, which is asynchronous: use parseSidecarAsync');
  const decoder = checkZstdDecoder(options.zstdDecoder);
  const manifestSha256 = checkManifestSha256(options.manifestSha256);
  const layout = parseLayout(manifest, options);
  const data = materialise(layout, toUint8Array(buffer), decoder);
  if (isThenable(data)) {
    data.then(undefined, () => {}); // its outcome no longer matters
    fail('option', 'options.zstdDecoder returned a Promise, and parseSidecar is synchronous: use parseSidecarAsync');
  }
  return new AmbientSidecar(layout, data, { manifestSha256 });
}

/**
 * Parses a sidecar like {@link parseSidecar}, and also (asynchronously, through WebCrypto) verifies the sha256
 * sums when `options.verifySha256` is set, and sets `manifestSha256` from the manifest's exact bytes (or the
 * UTF-8 encoding of its text) when the manifest is not passed as an object. Where WebCrypto is unavailable
 * (a browser page on a plain-http host) `manifestSha256` stays null, and `verifySha256` fails.
 *
 * @param {object | string | ArrayBuffer | ArrayBufferView | SidecarLayout} manifest manifest.json as a parsed
 *   object, its text or (best, for an exact manifestSha256) its bytes, or the layout {@link parseLayout} made of it
 * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file exactly as stored (compressed or not)
 * @param {ParseOptions} [options]
 * @returns {Promise<AmbientSidecar>}
 * @throws {SidecarError} (rejects with) "AmbientSidecar: ..." for anything invalid
 * @example
 * import { parseSidecarAsync } from 'leafcube-client/core';
 * const [manifestBytes, arrays] = await Promise.all([
 *   fetch(`${dir}/manifest.json`).then((r) => r.arrayBuffer()),
 *   fetch(`${dir}/arrays.bin.zst`).then((r) => r.arrayBuffer()),
 * ]);
 * const sidecar = await parseSidecarAsync(manifestBytes, arrays, { verifySha256: true });
 */
export async function parseSidecarAsync(manifest, buffer, options = {}) {
  checkPlatform();
  const decoder = checkZstdDecoder(options.zstdDecoder);
  const manifestSha256 = checkManifestSha256(options.manifestSha256);
  const layout = parseLayout(manifest, options);
  // Started before the decode and the index checks, and awaited after them: the digest runs beside them.
  const hash = manifestSha256 === null ? manifestSha256Of(layout) : null;
  const stored = toUint8Array(buffer);
  const data = await materialise(layout, stored, decoder);
  if (options.verifySha256) await verifyHashes(layout, stored, data);
  const sidecar = new AmbientSidecar(layout, data, { manifestSha256 });
  // Set once, here, before anyone else sees the sidecar (the property is read-only to its users).
  if (hash !== null) /** @type {{ manifestSha256: string | null }} */ (sidecar).manifestSha256 = await hash;
  return sidecar;
}
