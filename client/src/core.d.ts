/**
 * leafcube client core: parse a sidecar, look up Source leaf ambient cubes and (format 1.1) light a point with the
 * map's world lights (no three.js dependency). The public entry point of ./manifest.js (the checked layout),
 * ./buffer.js (zstd, alignment, sha256) and ./lookup.js (AmbientSidecar); every refusal is a SidecarError.
 * @module leafcube-client/core
 */

import type { FormatDeclaration } from './format.js';
import type { BufferInput, ZstdDecoder } from './buffer.js';
import type { AmbientSidecar } from './lookup.js';
import type { LayoutOptions, ManifestInput, SidecarLayout } from './manifest.js';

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
export { FORMAT, ArrayDeclaration, CountDeclaration, FormatDeclaration } from './format.js';
export { SIDECAR_ERROR_CODES, SidecarError, SidecarErrorCode } from './errors.js';
export {
  ALIGNMENT,
  ArrayLayout,
  CUBE_FACE_ORDER,
  FORMAT_NAME,
  FORMAT_VERSION,
  LayoutOptions,
  MAX_BUFFER_BYTES,
  MAX_LIGHTS,
  MAX_MANIFEST_BYTES,
  ManifestInput,
  SUPPORTED_MAJOR_VERSION,
  SidecarCounts,
  SidecarLayout,
  isPlainFileName,
  isSidecarLayout,
  parseLayout,
  parseManifest,
} from './manifest.js';
export {
  BufferInput,
  ZstdDecoder,
  createDecompressionStreamZstdDecoder,
  fzstdDecoder,
  isDecompressionStreamZstdSupported,
  sha256Hex,
} from './buffer.js';
export { AmbientSidecar, CubeOutput, SidecarArrays, SidecarOptions } from './lookup.js';

/** Options of parseSidecar and parseSidecarAsync. */
export interface ParseOptions extends LayoutOptions {
  /** Verify buffer.storedSha256, buffer.sha256 and every array's sha256 (parseSidecarAsync only). */
  verifySha256?: boolean;
  /** The manifest's sha256 hex when the caller already knows it (taken as given). */
  manifestSha256?: string | null;
  /** The largest uncompressed buffer to accept (default MAX_BUFFER_BYTES), checked before any allocation. */
  maxByteLength?: number | null;
  /**
   * Decodes a zstd buffer (default fzstdDecoder; createDecompressionStreamZstdDecoder() gives the browser's
   * native one). The frame header is checked before it runs, and its output must be exactly `byteLength` bytes.
   * parseSidecar needs it to return synchronously.
   */
  zstdDecoder?: ZstdDecoder | null;
  /**
   * The format declaration to read with (default FORMAT). For tests of the declaration and of forward
   * compatibility only.
   */
  format?: FormatDeclaration | null;
}

/**
 * Parses a sidecar synchronously: checks the format and version first (major 1), the manifest, the stored
 * length, decodes zstd, checks the arrays and every index, and returns zero-copy views. Does no hashing:
 * `verifySha256` is refused and `manifestSha256` is `options.manifestSha256` or null. Takes the layout
 * parseLayout made in place of the manifest without checking it again.
 * @throws SidecarError "AmbientSidecar: ..."
 */
export declare function parseSidecar(
  manifest: ManifestInput | SidecarLayout,
  buffer: BufferInput,
  options?: ParseOptions,
): AmbientSidecar;

/**
 * Parses a sidecar like parseSidecar, verifies the sha256 sums when asked (WebCrypto), sets `manifestSha256`
 * from the manifest's bytes or text (null where WebCrypto is unavailable), and takes an asynchronous zstdDecoder.
 * Rejects with SidecarError "AmbientSidecar: ...".
 */
export declare function parseSidecarAsync(
  manifest: ManifestInput | SidecarLayout,
  buffer: BufferInput,
  options?: ParseOptions,
): Promise<AmbientSidecar>;
