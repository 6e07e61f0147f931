/**
 * leafcube client core: parse a sidecar (manifest.json + arrays.bin[.zst]) into zero-copy typed-array
 * views, look up Source leaf ambient cubes with the exact arithmetic of the sidecar format 1.0, and (format 1.1)
 * light a point with the map's world lights ({@link AmbientSidecar#computeLighting}, see ./lighting.js).
 *
 * This module has no three.js dependency: it runs in browsers, workers and Node alike.
 *
 * Two entry points:
 * - {@link parseSidecarAsync} (recommended): can verify the sha256 sums (`options.verifySha256`) and computes
 *   {@link AmbientSidecar#manifestSha256} from the manifest's bytes or text. It is asynchronous because it uses
 *   WebCrypto (`crypto.subtle.digest`), which browsers offer only in secure contexts (https, localhost).
 * - {@link parseSidecar}: synchronous, never hashes; `manifestSha256` is `null` unless the caller passes
 *   `options.manifestSha256`.
 *
 * All numbers in a sidecar are little-endian; this module refuses to run on a big-endian platform rather than
 * return wrong values.
 *
 * @module leafcube-client/core
 */

import { Decompress } from 'fzstd';

import { LightStyles, LightingResult, WorldLights, clearLighting, lightStylesProblem } from './lighting.js';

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

/** The `format` string of a sidecar manifest. */
export const FORMAT_NAME = 'leafcube.sidecar';
/**
 * The sidecar format version this reader implements (1.1: world lights). It reads any `1.x`: a 1.0 sidecar has
 * no lights, and the arrays of a minor version above 1.1 that it does not know are ignored.
 */
export const FORMAT_VERSION = '1.1';
/** The major format version this reader accepts. */
export const SUPPORTED_MAJOR_VERSION = 1;
/** Every array starts at a multiple of this many bytes from the start of the uncompressed buffer. */
export const ALIGNMENT = 16;
/** The cube face order of the format (and of every cube this module writes). */
export const CUBE_FACE_ORDER = Object.freeze(['+x', '-x', '+y', '-y', '+z', '-z']);
/**
 * The default limit on a sidecar's uncompressed buffer (256 MiB; `options.maxByteLength` changes it). A map within
 * the engine's limits (65,536 planes, nodes and leafs, at most 16 ambient samples a leaf) needs at most about
 * 31 MiB, so absurd counts are refused before anything is allocated.
 */
export const MAX_BUFFER_BYTES = 256 * 1024 * 1024;
/** The most world lights a sidecar may have (visibleLights holds uint16 indices). */
export const MAX_LIGHTS = 65535;
/** The most bytes of manifest.json this reader parses (a real one is a few kilobytes). */
export const MAX_MANIFEST_BYTES = 1024 * 1024;
/** No zstd frame inflates more than this (a 128 KiB block takes at least 4 bytes, as an RLE block). */
const ZSTD_MAX_RATIO = 32768;
/** buffer.uri must be a plain file name beside the manifest (the rule of the Python reader and of the loader). */
const PLAIN_FILE_NAME = /^[A-Za-z0-9_][A-Za-z0-9._-]*$/;

const PREFIX = 'AmbientSidecar: ';

const PLATFORM_IS_LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

/** @type {Readonly<Record<string, Int8ArrayConstructor | Uint8ArrayConstructor | Int16ArrayConstructor | Uint16ArrayConstructor | Int32ArrayConstructor | Float32ArrayConstructor>>} */
const DTYPES = Object.freeze({
  int8: Int8Array,
  uint8: Uint8Array,
  int16: Int16Array,
  uint16: Uint16Array,
  int32: Int32Array,
  float32: Float32Array,
});

/**
 * The arrays of format 1.0: name, dtype, and shape as a function of the counts.
 * @type {ReadonlyArray<readonly [string, string, (c: SidecarCounts) => number[]]>}
 */
const ARRAY_SPECS = Object.freeze([
  ['planes', 'float32', (c) => [c.planes, 4]],
  ['nodes', 'int32', (c) => [c.nodes, 3]],
  ['leafBounds', 'int16', (c) => [c.leafs, 6]],
  ['leafAmbient', 'int32', (c) => [c.leafs, 3]],
  ['samplePositions', 'uint8', (c) => [c.samples, 3]],
  ['sampleColors', 'uint8', (c) => [c.samples, 6, 3]],
  ['sampleExponents', 'int8', (c) => [c.samples, 6]],
]);

/**
 * The arrays format 1.1 adds (required when the minor version is >= 1; they come first in the buffer).
 * @type {ReadonlyArray<readonly [string, string, (c: SidecarCounts) => number[]]>}
 */
const LIGHT_ARRAY_SPECS = Object.freeze([
  ['leafVis', 'int16', (c) => [c.leafs, 2]],
  ['lightParams', 'float32', (c) => [c.lights, 16]],
  ['lightInfo', 'int32', (c) => [c.lights, 3]],
  ['clusterLights', 'int32', (c) => [c.clusters + 1, 2]],
  ['visibleLights', 'uint16', (c) => [c.visibleLights]],
]);

/** `QUANT[q] === q / 255`, the same float64 operation the format prescribes, done once. */
const QUANT = new Float64Array(256);
for (let q = 0; q < 256; q++) QUANT[q] = q / 255;

const SHA256_HEX = /^[0-9a-f]{64}$/;

/**
 * @typedef {object} SidecarCounts
 * @property {number} planes P
 * @property {number} nodes N
 * @property {number} leafs L
 * @property {number} samples S
 * @property {number} lights K (format 1.1; 0 for a 1.0 sidecar)
 * @property {number} clusters C (format 1.1; 0 for a 1.0 sidecar or a map without vis data)
 * @property {number} visibleLights M (format 1.1; 0 for a 1.0 sidecar)
 */

/**
 * @typedef {object} SidecarArrays Zero-copy views into the uncompressed buffer.
 * @property {Float32Array} planes [P, 4] normal x, y, z, dist
 * @property {Int32Array} nodes [N, 3] plane, children[0] (front), children[1] (back); child < 0 is leaf -1 - child
 * @property {Int16Array} leafBounds [L, 6] mins x, y, z, maxs x, y, z
 * @property {Int32Array} leafAmbient [L, 3] source leaf (-1: unlit), first sample, sample count
 * @property {Uint8Array} samplePositions [S, 3] quantised in the source leaf's bounds
 * @property {Uint8Array} sampleColors [S, 6, 3] r, g, b per face (+X, -X, +Y, -Y, +Z, -Z)
 * @property {Int8Array} sampleExponents [S, 6] signed exponent per face
 * @property {Int16Array} [leafVis] [L, 2] cluster (-1: none), flags (0x1 SKY, 0x2 RADIAL, 0x4 SKY2D) (1.1)
 * @property {Float32Array} [lightParams] [K, 16] origin, intensity, normal, stopdot, stopdot2, exponent, radius,
 *   constant, linear, quadratic attenuation (1.1)
 * @property {Int32Array} [lightInfo] [K, 3] type, style, flags (1.1)
 * @property {Int32Array} [clusterLights] [C + 1, 2] first, count into visibleLights; row 0: every light (1.1)
 * @property {Uint16Array} [visibleLights] [M] light indices, ascending within each list (1.1)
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
 */

/**
 * Throws an Error whose message starts with "AmbientSidecar: ".
 * @param {string} message
 * @param {unknown} [cause]
 * @returns {never}
 */
function fail(message, cause) {
  throw cause === undefined ? new Error(PREFIX + message) : new Error(PREFIX + message, { cause });
}

/** @param {unknown} v */
function isCount(v) {
  return Number.isSafeInteger(v) && /** @type {number} */ (v) >= 0;
}

/** @param {unknown} v */
function isPlainObject(v) {
  return typeof v === 'object' && v !== null && !Array.isArray(v);
}

function checkPlatform() {
  if (!PLATFORM_IS_LITTLE_ENDIAN) fail('this platform is big-endian; sidecar views need a little-endian platform');
}

/**
 * Accepts the manifest as an object, JSON text, or the bytes of manifest.json.
 * @param {unknown} input
 * @returns {{ manifest: Record<string, any>, bytes: Uint8Array | null }}
 */
function readManifest(input) {
  let text;
  let bytes = null;
  if (typeof input === 'string') {
    if (input.length > MAX_MANIFEST_BYTES) fail(`manifest.json is over ${MAX_MANIFEST_BYTES} bytes: not a leafcube manifest`);
    text = input;
    bytes = new TextEncoder().encode(input);
  } else if (input instanceof ArrayBuffer || ArrayBuffer.isView(input)) {
    bytes = toUint8Array(input);
    if (bytes.byteLength > MAX_MANIFEST_BYTES) {
      fail(`manifest.json is over ${MAX_MANIFEST_BYTES} bytes: not a leafcube manifest`);
    }
    try {
      text = new TextDecoder('utf-8', { fatal: true }).decode(bytes);
    } catch (e) {
      fail('manifest.json is not valid UTF-8', e);
    }
  } else if (isPlainObject(input)) {
    return { manifest: /** @type {Record<string, any>} */ (input), bytes: null };
  } else {
    fail('the manifest must be an object, JSON text, or the bytes of manifest.json');
  }
  let manifest;
  try {
    manifest = JSON.parse(text);
  } catch (e) {
    fail(`manifest.json is not valid JSON (${/** @type {Error} */ (e).message})`, e);
  }
  if (!isPlainObject(manifest)) fail('manifest.json must hold a JSON object');
  return { manifest, bytes };
}

/**
 * @param {ArrayBuffer | ArrayBufferView} data
 * @returns {Uint8Array}
 */
function toUint8Array(data) {
  // A plain Uint8Array view even for subclasses such as Node's Buffer, whose slice() does not copy.
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  if (ArrayBuffer.isView(data)) return new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  return fail('the buffer must be an ArrayBuffer or a typed array of the stored arrays file');
}

/**
 * Checks `format` and `formatVersion` (before anything else) and `byteOrder`.
 * @param {Record<string, any>} manifest
 * @returns {string} the format version
 */
function checkFormat(manifest) {
  if (manifest.format !== FORMAT_NAME) {
    fail(`manifest format is ${JSON.stringify(manifest.format)}, expected "${FORMAT_NAME}"`);
  }
  const version = manifest.formatVersion;
  const match = typeof version === 'string' ? /^(\d+)\.(\d+)$/.exec(version) : null;
  if (!match) fail(`manifest formatVersion ${JSON.stringify(version)} is not "MAJOR.MINOR"`);
  if (Number(match[1]) !== SUPPORTED_MAJOR_VERSION) {
    fail(
      `sidecar format version ${version} is not supported: this reader reads ${SUPPORTED_MAJOR_VERSION}.x ` +
        `(it implements ${FORMAT_VERSION})`,
    );
  }
  if (manifest.byteOrder !== 'little') {
    fail(`manifest byteOrder is ${JSON.stringify(manifest.byteOrder)}, expected "little"`);
  }
  return version;
}

/**
 * @typedef {object} ArrayLayout
 * @property {string} name
 * @property {string} dtype
 * @property {number} count
 * @property {number} byteOffset
 * @property {number} byteLength
 * @property {string | undefined} sha256
 */

/**
 * @typedef {object} SidecarLayout Everything the manifest says about the buffer, checked for consistency.
 * @property {string} version
 * @property {SidecarCounts} counts
 * @property {boolean} hasLights minor version >= 1: the 1.1 light arrays are present
 * @property {boolean} hasAmbient
 * @property {'none' | 'zstd'} compression
 * @property {number} byteLength uncompressed buffer length
 * @property {number} storedByteLength
 * @property {string | undefined} sha256
 * @property {string | undefined} storedSha256
 * @property {ArrayLayout[]} arrays
 */

/**
 * @param {unknown} v
 * @returns {number}
 */
function checkMaxByteLength(v) {
  if (v === undefined || v === null) return MAX_BUFFER_BYTES;
  if (!isCount(v)) fail('options.maxByteLength must be a non-negative integer');
  return /** @type {number} */ (v);
}

/**
 * Checks the whole manifest (format first) against itself: counts, lighting, coordinates, buffer (a plain file
 * name, at most `maxByteLength` bytes decoded, lengths a zstd frame can hold), lightStyles (1.1), and every known
 * array's dtype, shape, count, byteLength, alignment and bounds (the 1.1 light arrays too when the minor version
 * is >= 1), and that the buffer ends within 16 bytes of the last of them.
 * @param {Record<string, any>} manifest
 * @param {number} [maxByteLength]
 * @returns {SidecarLayout}
 */
function checkLayout(manifest, maxByteLength = MAX_BUFFER_BYTES) {
  const version = checkFormat(manifest);

  const hasLights = Number(version.split('.')[1]) >= 1;

  const c = manifest.counts;
  if (!isPlainObject(c)) fail('manifest counts is missing');
  const countKeys = ['planes', 'nodes', 'leafs', 'samples'];
  if (hasLights) countKeys.push('lights', 'clusters', 'visibleLights');
  for (const key of countKeys) {
    if (!isCount(c[key])) fail(`counts.${key} must be a non-negative integer, got ${JSON.stringify(c[key])}`);
  }
  if (hasLights && c.lights > MAX_LIGHTS) {
    fail(`counts.lights ${c.lights} is over ${MAX_LIGHTS}: visibleLights holds uint16 light indices`);
  }
  /** @type {SidecarCounts} */
  const counts = Object.freeze({
    planes: c.planes,
    nodes: c.nodes,
    leafs: c.leafs,
    samples: c.samples,
    lights: hasLights ? c.lights : 0,
    clusters: hasLights ? c.clusters : 0,
    visibleLights: hasLights ? c.visibleLights : 0,
  });
  if (counts.nodes < 1) fail('counts.nodes is 0: the tree needs at least its root node');
  if (counts.planes < 1) fail('counts.planes is 0: the nodes need at least one plane');
  if (counts.leafs < 1) fail('counts.leafs is 0: the tree needs at least one leaf');

  const lighting = manifest.lighting;
  if (!isPlainObject(lighting) || typeof lighting.hasAmbient !== 'boolean') {
    fail('manifest lighting.hasAmbient must be a boolean');
  }
  if (!lighting.hasAmbient && counts.samples !== 0) {
    fail(`lighting.hasAmbient is false but counts.samples is ${counts.samples}`);
  }

  const coords = manifest.coordinates;
  if (coords !== undefined) {
    if (!isPlainObject(coords)) fail('manifest coordinates must be an object');
    const expected = { units: 'source', upAxis: '+z', handedness: 'right', colour: 'linear' };
    for (const [key, value] of Object.entries(expected)) {
      if (coords[key] !== undefined && coords[key] !== value) {
        fail(`coordinates.${key} is ${JSON.stringify(coords[key])}, this reader needs ${JSON.stringify(value)}`);
      }
    }
    if (
      coords.cubeFaceOrder !== undefined &&
      JSON.stringify(coords.cubeFaceOrder) !== JSON.stringify(CUBE_FACE_ORDER)
    ) {
      fail(`coordinates.cubeFaceOrder must be ${JSON.stringify(CUBE_FACE_ORDER)}`);
    }
  }

  const b = manifest.buffer;
  if (!isPlainObject(b)) fail('manifest buffer is missing');
  if (b.compression !== 'none' && b.compression !== 'zstd') {
    fail(`buffer.compression ${JSON.stringify(b.compression)} is not "none" or "zstd"`);
  }
  if (typeof b.uri !== 'string' || b.uri === '') fail('buffer.uri must be a non-empty string');
  if (!PLAIN_FILE_NAME.test(b.uri)) {
    fail(`buffer.uri ${JSON.stringify(b.uri)} is not a plain file name beside the manifest`);
  }
  if (!isCount(b.byteLength)) fail('buffer.byteLength must be a non-negative integer');
  if (!isCount(b.storedByteLength)) fail('buffer.storedByteLength must be a non-negative integer');
  if (b.byteLength > maxByteLength) {
    fail(`buffer.byteLength ${b.byteLength} is over the ${maxByteLength}-byte limit (options.maxByteLength)`);
  }
  if (b.compression === 'none' && b.storedByteLength !== b.byteLength) {
    fail(`buffer is uncompressed but storedByteLength ${b.storedByteLength} != byteLength ${b.byteLength}`);
  }
  if (
    b.compression === 'zstd' &&
    !(b.byteLength <= ZSTD_MAX_RATIO * b.storedByteLength &&
      b.storedByteLength <= b.byteLength + Math.floor(b.byteLength / 256) + 512)
  ) {
    fail(`a ${b.storedByteLength}-byte zstd frame cannot hold buffer.byteLength ${b.byteLength}`);
  }
  for (const key of ['sha256', 'storedSha256']) {
    if (b[key] !== undefined && !(typeof b[key] === 'string' && SHA256_HEX.test(b[key]))) {
      fail(`buffer.${key} must be 64 lower-case hex digits`);
    }
  }

  if (hasLights) {
    if (manifest.lightStyles !== undefined) {
      const problem = lightStylesProblem(manifest.lightStyles);
      if (problem !== null) fail(`manifest ${problem}`);
    }
    if (manifest.worldLights !== undefined && !isPlainObject(manifest.worldLights)) {
      fail('manifest worldLights must be an object');
    }
  }

  const a = manifest.arrays;
  if (!isPlainObject(a)) fail('manifest arrays is missing');
  /** @type {ArrayLayout[]} */
  const arrays = [];
  for (const [name, dtype, shapeOf] of hasLights ? [...LIGHT_ARRAY_SPECS, ...ARRAY_SPECS] : ARRAY_SPECS) {
    const entry = a[name];
    if (!isPlainObject(entry)) fail(`arrays.${name} is missing`);
    const where = `arrays.${name}`;
    if (entry.dtype !== dtype) fail(`${where}.dtype is ${JSON.stringify(entry.dtype)}, expected "${dtype}"`);
    const shape = shapeOf(counts);
    if (!Array.isArray(entry.shape) || JSON.stringify(entry.shape) !== JSON.stringify(shape)) {
      fail(`${where}.shape is ${JSON.stringify(entry.shape)}, the counts give ${JSON.stringify(shape)}`);
    }
    const count = shape.reduce((x, y) => x * y, 1);
    if (entry.count !== count) fail(`${where}.count is ${JSON.stringify(entry.count)}, the shape gives ${count}`);
    const byteLength = count * DTYPES[dtype].BYTES_PER_ELEMENT;
    if (entry.byteLength !== byteLength) {
      fail(`${where}.byteLength is ${JSON.stringify(entry.byteLength)}, ${count} x ${dtype} is ${byteLength}`);
    }
    if (!isCount(entry.byteOffset)) fail(`${where}.byteOffset must be a non-negative integer`);
    if (entry.byteOffset % ALIGNMENT !== 0) {
      fail(`${where}.byteOffset ${entry.byteOffset} is not a multiple of ${ALIGNMENT}`);
    }
    if (entry.byteOffset + byteLength > b.byteLength) {
      fail(`${where} (bytes ${entry.byteOffset}..${entry.byteOffset + byteLength}) ends past the ` +
        `buffer's byteLength ${b.byteLength}`);
    }
    if (entry.sha256 !== undefined && !(typeof entry.sha256 === 'string' && SHA256_HEX.test(entry.sha256))) {
      fail(`${where}.sha256 must be 64 lower-case hex digits`);
    }
    arrays.push({ name, dtype, count, byteOffset: entry.byteOffset, byteLength, sha256: entry.sha256 });
  }
  const byOffset = arrays.filter((x) => x.byteLength > 0).sort((x, y) => x.byteOffset - y.byteOffset);
  for (let i = 1; i < byOffset.length; i++) {
    const prev = byOffset[i - 1];
    if (byOffset[i].byteOffset < prev.byteOffset + prev.byteLength) {
      fail(`arrays.${byOffset[i].name} overlaps arrays.${prev.name}`);
    }
  }
  const last = byOffset.reduce((end, x) => Math.max(end, x.byteOffset + x.byteLength), 0);
  const padded = Math.ceil(last / ALIGNMENT) * ALIGNMENT;
  if (b.byteLength > padded) {
    fail(`buffer.byteLength ${b.byteLength} runs past the arrays, which end at byte ${last} (at most ${padded})`);
  }

  return {
    version,
    counts,
    hasLights,
    hasAmbient: lighting.hasAmbient,
    compression: b.compression,
    byteLength: b.byteLength,
    storedByteLength: b.storedByteLength,
    sha256: b.sha256,
    storedSha256: b.storedSha256,
    arrays,
  };
}

/**
 * Reads the frame content size from a zstd frame header, and checks that the frame needs no dictionary and
 * that its window is not absurdly larger than the declared content (a cheap guard against memory bombs).
 * @param {Uint8Array} bytes
 * @param {number} byteLength the declared uncompressed length
 */
function checkZstdHeader(bytes, byteLength) {
  if (bytes.length < 6) fail(`the zstd buffer is only ${bytes.length} bytes long`);
  const magic = (bytes[0] | (bytes[1] << 8) | (bytes[2] << 16) | (bytes[3] << 24)) >>> 0;
  if (magic !== 0xfd2fb528) fail('the buffer is declared zstd but does not start with a zstd frame');
  const descriptor = bytes[4];
  const fcsFlag = descriptor >> 6;
  const singleSegment = (descriptor >> 5) & 1;
  const dictFlag = descriptor & 3;
  if (descriptor & 8) fail('the zstd frame header has its reserved bit set');
  if (dictFlag !== 0) fail('the zstd frame needs a dictionary');
  if (fcsFlag === 0 && !singleSegment) fail('the zstd frame header does not record the content size');
  let pos = 5;
  let windowSize = 0;
  if (!singleSegment) {
    const wd = bytes[pos++];
    const base = 2 ** (10 + (wd >> 3));
    windowSize = base + (base / 8) * (wd & 7);
  }
  const fcsBytes = fcsFlag === 0 ? 1 : 2 ** fcsFlag;
  if (bytes.length < pos + fcsBytes) fail('the zstd frame header is truncated');
  let contentSize = 0;
  for (let i = fcsBytes - 1; i >= 0; i--) contentSize = contentSize * 256 + bytes[pos + i];
  if (fcsBytes === 2) contentSize += 256;
  if (contentSize !== byteLength) {
    fail(`the zstd frame holds ${contentSize} bytes, the manifest declares buffer.byteLength ${byteLength}`);
  }
  if (windowSize > Math.max(2 * byteLength, 1 << 20)) {
    fail(`the zstd frame asks for a ${windowSize}-byte window for ${byteLength} bytes of content`);
  }
}

/**
 * Decodes a zstd frame into a fresh buffer of exactly `byteLength` bytes; refuses a frame that inflates beyond
 * it or falls short of it.
 * @param {Uint8Array} stored
 * @param {number} byteLength
 * @returns {Uint8Array}
 */
function inflateZstd(stored, byteLength) {
  checkZstdHeader(stored, byteLength);
  const out = new Uint8Array(byteLength);
  let written = 0;
  let overflow = false;
  const decoder = new Decompress((chunk) => {
    if (chunk.length > byteLength - written) {
      overflow = true;
      throw new Error('overflow');
    }
    out.set(chunk, written);
    written += chunk.length;
  });
  try {
    decoder.push(stored, true);
  } catch (e) {
    if (overflow) fail(`the zstd frame inflates beyond the declared buffer.byteLength ${byteLength}`);
    fail(`zstd decoding failed: ${/** @type {Error} */ (e).message}`, e);
  }
  if (written !== byteLength) {
    fail(`the zstd frame inflated to ${written} bytes, the manifest declares buffer.byteLength ${byteLength}`);
  }
  return out;
}

/**
 * Checks the stored length and returns the uncompressed buffer as bytes whose byteOffset is a multiple of 16
 * (a view of the caller's bytes when possible, otherwise a copy).
 * @param {SidecarLayout} layout
 * @param {Uint8Array} stored
 * @returns {Uint8Array}
 */
function materialise(layout, stored) {
  if (stored.byteLength !== layout.storedByteLength) {
    fail(`the stored buffer is ${stored.byteLength} bytes, the manifest declares storedByteLength ` +
      `${layout.storedByteLength}`);
  }
  if (layout.compression === 'zstd') return inflateZstd(stored, layout.byteLength);
  return stored.byteOffset % ALIGNMENT === 0 ? stored : new Uint8Array(stored);
}

/**
 * The lower-case hex sha256 of some bytes, through WebCrypto.
 * @param {ArrayBuffer | ArrayBufferView} data
 * @returns {Promise<string>}
 */
export async function sha256Hex(data) {
  const subtle = globalThis.crypto?.subtle;
  if (!subtle) {
    fail('crypto.subtle is unavailable (browsers provide it only in secure contexts: https or localhost)');
  }
  let bytes = toUint8Array(data);
  // WebCrypto refuses views of shared memory: hash a copy.
  if (typeof SharedArrayBuffer !== 'undefined' && bytes.buffer instanceof SharedArrayBuffer) bytes = new Uint8Array(bytes);
  const digest = new Uint8Array(await subtle.digest('SHA-256', /** @type {Uint8Array<ArrayBuffer>} */ (bytes)));
  let hex = '';
  for (const byte of digest) hex += byte.toString(16).padStart(2, '0');
  return hex;
}

/**
 * @param {SidecarLayout} layout
 * @param {Uint8Array} stored
 * @param {Uint8Array} data
 */
async function verifyHashes(layout, stored, data) {
  /** @type {Array<[string, string | undefined, Uint8Array]>} */
  const checks = [
    ['buffer.storedSha256', layout.storedSha256, stored],
    ['buffer.sha256', layout.sha256, data],
    ...layout.arrays.map(
      (a) => /** @type {[string, string | undefined, Uint8Array]} */ ([
        `arrays.${a.name}.sha256`,
        a.sha256,
        data.subarray(a.byteOffset, a.byteOffset + a.byteLength),
      ]),
    ),
  ];
  for (const [what, expected, bytes] of checks) {
    if (expected === undefined) fail(`verifySha256 was asked for but the manifest has no ${what}`);
    const actual = await sha256Hex(bytes);
    if (actual !== expected) fail(`${what} mismatch: the data hashes to ${actual}, the manifest says ${expected}`);
  }
}

/** @param {unknown} v */
function checkGivenSha(v) {
  if (v === undefined || v === null) return null;
  if (typeof v !== 'string' || !SHA256_HEX.test(v)) fail('options.manifestSha256 must be 64 lower-case hex digits');
  return v;
}

/**
 * Reads and checks a manifest on its own, before its buffer is fetched: `format` and `formatVersion` first, then
 * counts, lighting, coordinates, buffer and array layout. Used by loaders to refuse a sidecar early and to learn
 * `buffer.uri`.
 * @param {object | string | ArrayBuffer | ArrayBufferView} manifest manifest.json as an object, text or bytes
 * @param {{ maxByteLength?: number }} [options] see {@link ParseOptions}
 * @returns {Record<string, any>} the parsed manifest object
 * @throws {Error} "AmbientSidecar: ..." when the manifest is invalid or of another major version
 */
export function parseManifest(manifest, options = {}) {
  const { manifest: m } = readManifest(manifest);
  checkLayout(m, checkMaxByteLength(options.maxByteLength));
  return m;
}

/**
 * Parses a sidecar synchronously. Checks `format` and `formatVersion` first (major 1 only), then the manifest,
 * the stored length, zstd-decodes when compressed, checks the arrays and validates every index, and returns
 * zero-copy views. It does no hashing: `options.verifySha256` is refused (use {@link parseSidecarAsync}), and
 * `manifestSha256` is `options.manifestSha256` or `null`.
 *
 * @param {object | string | ArrayBuffer | ArrayBufferView} manifest manifest.json as a parsed object, its text
 *   or its bytes
 * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file exactly as stored (compressed or not)
 * @param {ParseOptions} [options]
 * @returns {AmbientSidecar}
 * @throws {Error} "AmbientSidecar: ..." for anything invalid
 * @example
 * import { parseSidecar } from 'leafcube-client/core';
 * const sidecar = parseSidecar(manifestText, arraysBytes);
 * const cube = new Float32Array(18);
 * const lit = sidecar.sampleAmbientCube(x, y, z, cube);
 */
export function parseSidecar(manifest, buffer, options = {}) {
  checkPlatform();
  if (options.verifySha256) fail('verifySha256 needs WebCrypto, which is asynchronous: use parseSidecarAsync');
  const { manifest: m } = readManifest(manifest);
  const maxByteLength = checkMaxByteLength(options.maxByteLength);
  const layout = checkLayout(m, maxByteLength);
  const data = materialise(layout, toUint8Array(buffer));
  return new AmbientSidecar(m, data, { manifestSha256: checkGivenSha(options.manifestSha256), maxByteLength });
}

/**
 * Parses a sidecar like {@link parseSidecar}, and also (asynchronously, through WebCrypto) verifies the sha256
 * sums when `options.verifySha256` is set, and sets `manifestSha256` from the manifest's exact bytes (or the
 * UTF-8 encoding of its text) when the manifest is not passed as an object. Where WebCrypto is unavailable
 * (a browser page on a plain-http host) `manifestSha256` stays null, and `verifySha256` fails.
 *
 * @param {object | string | ArrayBuffer | ArrayBufferView} manifest manifest.json as a parsed object, its text
 *   or (best, for an exact manifestSha256) its bytes
 * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file exactly as stored (compressed or not)
 * @param {ParseOptions} [options]
 * @returns {Promise<AmbientSidecar>}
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
  const { manifest: m, bytes } = readManifest(manifest);
  const maxByteLength = checkMaxByteLength(options.maxByteLength);
  const layout = checkLayout(m, maxByteLength);
  const stored = toUint8Array(buffer);
  const data = materialise(layout, stored);
  if (options.verifySha256) await verifyHashes(layout, stored, data);
  let manifestSha256 = checkGivenSha(options.manifestSha256);
  if (manifestSha256 === null && bytes !== null && globalThis.crypto?.subtle) {
    manifestSha256 = await sha256Hex(bytes);
  }
  return new AmbientSidecar(m, data, { manifestSha256, maxByteLength });
}

/**
 * A parsed sidecar: the BSP tree and the leaf ambient samples of one map, with allocation-free lookups.
 *
 * Create one with {@link parseSidecar} or {@link parseSidecarAsync}. The constructor itself takes an
 * already-uncompressed buffer and validates it fully, so no instance can hold indices that make a lookup run
 * away: plane indices are in [0, P), node children are node indices in [0, N) greater than their parent
 * (pre-order, hence no cycles), leaf children are in [0, L), and each leafAmbient row is unlit
 * (source -1, count 0) or names a leaf in [0, L) and a sample range inside [0, S).
 *
 * Lookups follow the format's arithmetic exactly (float64, the prescribed operation order, a final float32
 * rounding), so every client gets the same bits.
 */
export class AmbientSidecar {
  /** @type {Float64Array} planes as float64 (the same values), for the walk */
  #planes;
  /** @type {Int32Array} */
  #nodes;
  /** @type {number} */
  #nodeCount;
  /** @type {Int16Array} */
  #bounds;
  /** @type {Int32Array} */
  #ambient;
  /** @type {number} */
  #leafCount;
  /** @type {Uint8Array} */
  #positions;
  /** @type {Float64Array} decoded `colour * 2 ** exponent`, [S, 18] */
  #colors;
  /** @type {WorldLights | null} the 1.1 lights (null for a 1.0 sidecar) */
  #lights = null;

  /**
   * @param {Record<string, any>} manifest the parsed manifest.json
   * @param {Uint8Array} data the uncompressed buffer; its byteOffset must be a multiple of 16
   * @param {{ manifestSha256?: string | null, maxByteLength?: number }} [options]
   */
  constructor(manifest, data, options = {}) {
    checkPlatform();
    const layout = checkLayout(manifest, checkMaxByteLength(options.maxByteLength));
    if (!(data instanceof Uint8Array)) fail('the uncompressed buffer must be a Uint8Array');
    if (data.byteLength !== layout.byteLength) {
      fail(`the uncompressed buffer is ${data.byteLength} bytes, the manifest declares byteLength ` +
        `${layout.byteLength}`);
    }
    if (data.byteOffset % ALIGNMENT !== 0) fail(`the uncompressed buffer's byteOffset is not a multiple of ${ALIGNMENT}`);

    /** The parsed manifest.json. */
    this.manifest = manifest;
    /** The manifest's formatVersion, e.g. "1.1". */
    this.formatVersion = layout.version;
    /** P, N, L, S and (1.1) K, C, M. @type {Readonly<SidecarCounts>} */
    this.counts = layout.counts;
    /** `lighting.hasAmbient`: false for a map without ambient light (every leaf unlit). */
    this.hasAmbient = layout.hasAmbient;
    /** The sha256 hex of the manifest.json bytes as loaded, or null when they were not available. */
    this.manifestSha256 = checkGivenSha(options.manifestSha256);
    /** The uncompressed buffer's bytes (the views below look into it). */
    this.bytes = data;

    /** @type {Record<string, ArrayBufferView>} */
    const views = {};
    for (const a of layout.arrays) {
      views[a.name] = new DTYPES[a.dtype](data.buffer, data.byteOffset + a.byteOffset, a.count);
    }
    /** Zero-copy typed-array views of every array. @type {Readonly<SidecarArrays>} */
    this.arrays = /** @type {Readonly<SidecarArrays>} */ (Object.freeze(views));

    validateIndices(this.arrays, this.counts);
    if (layout.hasLights) {
      const { leafVis, lightParams, lightInfo, clusterLights, visibleLights } = /** @type {Required<SidecarArrays>} */ (this.arrays);
      this.#lights = new WorldLights({ leafVis, lightParams, lightInfo, clusterLights, visibleLights }, this.counts, fail);
    }
    /** K, the number of world lights (0 for a 1.0 sidecar). */
    this.lightCount = this.counts.lights;
    /** Whether the sidecar has world lights (K > 0). */
    this.hasLights = this.lightCount > 0;
    /**
     * The 64 light style values {@link AmbientSidecar#computeLighting} uses, from `manifest.lightStyles` (none
     * in 1.0: the built-in defaults). Animate or switch them here.
     * @type {LightStyles}
     */
    this.lightStyles = new LightStyles(layout.hasLights && manifest.lightStyles !== undefined ? manifest.lightStyles : []);

    const { planes, nodes, leafBounds, leafAmbient, samplePositions, sampleColors, sampleExponents } = this.arrays;
    this.#planes = Float64Array.from(planes);
    this.#nodes = nodes;
    this.#nodeCount = this.counts.nodes;
    this.#bounds = leafBounds;
    this.#ambient = leafAmbient;
    this.#leafCount = this.counts.leafs;
    this.#positions = samplePositions;
    const colors = new Float64Array(sampleColors.length);
    for (let i = 0; i < colors.length; i++) colors[i] = sampleColors[i] * 2 ** sampleExponents[(i / 3) | 0];
    this.#colors = colors;
  }

  /** Alias of {@link AmbientSidecar#hasAmbient}. */
  get lit() {
    return this.hasAmbient;
  }

  /**
   * The lighting at a point (Source units): the 1.0 ambient cube, and the map's world lights the engine adds on
   * top of it, with the current {@link AmbientSidecar#lightStyles} values, exactly as the format's "Lighting at a
   * point" prescribes (float64, its operation order, float32 results): the candidates are the lights of the
   * leaf's cluster list (the sun only in a leaf that sees the sky, lights already in a lit leaf's cube skipped)
   * whose colour at the point has a luminance > 0; the four brightest (ties: lower index) are the local lights,
   * for the shader, and every other candidate is folded into `out.cube`. Allocates nothing.
   *
   * The selection is the public-evidence reading of the engine, marked [inferred] in the spec
   * (pipeline/leafcube/sidecar/__init__.py, "World lights" and "Lighting at a point"): Valve's own code is not public.
   * A 1.0 sidecar (or one without lights) gives `out.cube` = `out.ambientCube` and no local lights; so does a NaN
   * or infinite position (reported unlit, with zero cubes).
   *
   * @param {number} x Source units
   * @param {number} y
   * @param {number} z
   * @param {LightingResult} out receives everything (its arrays are reused; keep one per entity)
   * @returns {LightingResult} `out`
   * @throws {TypeError} "AmbientSidecar: ..." when `out` is not a LightingResult
   * @example
   * import { parseSidecarAsync, LightingResult } from 'leafcube-client/core';
   * const sidecar = await parseSidecarAsync(manifestBytes, arrays);
   * const lighting = new LightingResult();             // one per entity, reused
   * sidecar.lightStyles.advance(clock.elapsedTime);    // animated / switched styles
   * sidecar.computeLighting(x, y, z, lighting);        // Source units (threeToSourcePosition)
   * uploadCube(lighting.cube);                         // ambient + folded lights, faces +X, -X, +Y, -Y, +Z, -Z
   * for (let i = 0; i < lighting.count; i++) {         // up to four local lights, brightest first
   *   const type = lighting.type[i];                   // 0 surface, 1 point, 2 spot, 3 sun
   *   const color = lighting.color.subarray(3 * i, 3 * i + 3);
   *   // position, direction, attenuation (c, l, q, radius), cone (stopdot, stopdot2, exponent) likewise
   * }
   */
  computeLighting(x, y, z, out) {
    if (!(out instanceof LightingResult)) throw new TypeError(`${PREFIX}computeLighting needs a LightingResult to write into`);
    const leaf = this.findLeaf(x, y, z);
    out.leaf = leaf;
    out.lit = this.sampleAmbientCubeInLeaf(leaf, x, y, z, out.ambientCube, 0);
    const lights = this.#lights;
    if (lights === null || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      // No lights, and none at a NaN or infinite position, which is reported unlit (as pipeline/leafcube/reference/lighting.py).
      clearLighting(out);
    } else {
      // The spec's `lit`: the leaf's sample count (not the position's finiteness, which only zeroes the cube).
      lights.evaluate(leaf, this.#ambient[3 * leaf + 2] > 0, x, y, z, this.lightStyles.values, out);
    }
    return out;
  }

  /**
   * Walks the BSP tree from the root to the leaf holding a point (Source units). A point exactly on a plane
   * goes to children[0]; a NaN coordinate goes to children[1]. Always terminates (at most N steps).
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @returns {number} the leaf index, in [0, L)
   */
  findLeaf(x, y, z) {
    const nodes = this.#nodes;
    const planes = this.#planes;
    let i = 0;
    for (let steps = this.#nodeCount; steps > 0; steps--) {
      const n = 3 * i;
      const p = 4 * nodes[n];
      const d = planes[p] * x + planes[p + 1] * y + planes[p + 2] * z - planes[p + 3];
      const next = d >= 0 ? nodes[n + 1] : nodes[n + 2];
      if (next < 0) return -1 - next;
      i = next;
    }
    // Unreachable: validation proved every child index is greater than its parent's.
    throw new Error(`${PREFIX}the walk did not reach a leaf in ${this.#nodeCount} steps`);
  }

  /**
   * The ambient cube at a point (Source units): finds the leaf, then {@link AmbientSidecar#sampleAmbientCubeInLeaf}.
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float32Array | Float64Array | number[]} out receives 18 values: faces +X, -X, +Y, -Y, +Z, -Z, each
   *   r, g, b, linear
   * @param {number} [offset=0] index in `out` of the first value
   * @returns {boolean} whether the point is lit (false: the 18 values are zeros)
   */
  sampleAmbientCube(x, y, z, out, offset = 0) {
    return this.sampleAmbientCubeInLeaf(this.findLeaf(x, y, z), x, y, z, out, offset);
  }

  /**
   * The ambient cube at a point known to be in `leaf`: the inverse-squared-distance weighted average of the
   * leaf's samples (or those of the leaf it borrows from), in the format's exact arithmetic, rounded to float32.
   * Unlit (zeros, false) when the leaf has no ambient light or a coordinate is NaN or infinite.
   * Allocates nothing.
   * @param {number} leaf a leaf index in [0, L), normally from {@link AmbientSidecar#findLeaf}
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float32Array | Float64Array | number[]} out receives 18 values (see sampleAmbientCube)
   * @param {number} [offset=0] index in `out` of the first value
   * @returns {boolean} lit
   */
  sampleAmbientCubeInLeaf(leaf, x, y, z, out, offset = 0) {
    if (!(Number.isInteger(leaf) && leaf >= 0 && leaf < this.#leafCount)) {
      throw new RangeError(`${PREFIX}leaf ${leaf} is not in [0, ${this.#leafCount})`);
    }
    if (!(Number.isInteger(offset) && offset >= 0 && offset + 18 <= out.length)) {
      throw new RangeError(`${PREFIX}out needs 18 values from offset ${offset}, it holds ${out.length}`);
    }
    const ambient = this.#ambient;
    const row = 3 * leaf;
    const src = ambient[row];
    const first = ambient[row + 1];
    const count = ambient[row + 2];
    if (src < 0 || count === 0 || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      for (let j = 0; j < 18; j++) out[offset + j] = 0;
      return false;
    }
    const bounds = this.#bounds;
    const b = 6 * src;
    const minX = bounds[b];
    const minY = bounds[b + 1];
    const minZ = bounds[b + 2];
    const extX = bounds[b + 3] - minX;
    const extY = bounds[b + 4] - minY;
    const extZ = bounds[b + 5] - minZ;
    const positions = this.#positions;
    const colors = this.#colors;
    // Eighteen scalar accumulators rather than an array: V8 keeps them in registers (about 1.5x
    // faster than a Float64Array accumulator); the sums and their order are the spec's.
    let a0 = 0, a1 = 0, a2 = 0, a3 = 0, a4 = 0, a5 = 0, a6 = 0, a7 = 0, a8 = 0;
    let a9 = 0, a10 = 0, a11 = 0, a12 = 0, a13 = 0, a14 = 0, a15 = 0, a16 = 0, a17 = 0;
    let sumW = 0;
    for (let s = first, end = first + count; s < end; s++) {
      const q = 3 * s;
      const dx = x - (minX + QUANT[positions[q]] * extX);
      const dy = y - (minY + QUANT[positions[q + 1]] * extY);
      const dz = z - (minZ + QUANT[positions[q + 2]] * extZ);
      const w = 1 / (dx * dx + dy * dy + dz * dz + 1);
      sumW += w;
      const c = 18 * s;
      a0 += w * colors[c]; a1 += w * colors[c + 1]; a2 += w * colors[c + 2];
      a3 += w * colors[c + 3]; a4 += w * colors[c + 4]; a5 += w * colors[c + 5];
      a6 += w * colors[c + 6]; a7 += w * colors[c + 7]; a8 += w * colors[c + 8];
      a9 += w * colors[c + 9]; a10 += w * colors[c + 10]; a11 += w * colors[c + 11];
      a12 += w * colors[c + 12]; a13 += w * colors[c + 13]; a14 += w * colors[c + 14];
      a15 += w * colors[c + 15]; a16 += w * colors[c + 16]; a17 += w * colors[c + 17];
    }
    const o = offset;
    out[o] = Math.fround(a0 / sumW); out[o + 1] = Math.fround(a1 / sumW); out[o + 2] = Math.fround(a2 / sumW);
    out[o + 3] = Math.fround(a3 / sumW); out[o + 4] = Math.fround(a4 / sumW); out[o + 5] = Math.fround(a5 / sumW);
    out[o + 6] = Math.fround(a6 / sumW); out[o + 7] = Math.fround(a7 / sumW); out[o + 8] = Math.fround(a8 / sumW);
    out[o + 9] = Math.fround(a9 / sumW); out[o + 10] = Math.fround(a10 / sumW); out[o + 11] = Math.fround(a11 / sumW);
    out[o + 12] = Math.fround(a12 / sumW); out[o + 13] = Math.fround(a13 / sumW);
    out[o + 14] = Math.fround(a14 / sumW); out[o + 15] = Math.fround(a15 / sumW);
    out[o + 16] = Math.fround(a16 / sumW); out[o + 17] = Math.fround(a17 / sumW);
    return true;
  }
}

/**
 * Proves that no lookup can index out of bounds or loop.
 * @param {SidecarArrays} arrays
 * @param {SidecarCounts} counts
 */
function validateIndices(arrays, counts) {
  const { planes: P, nodes: N, leafs: L, samples: S } = counts;
  const planes = arrays.planes;
  for (let i = 0; i < planes.length; i++) {
    if (!Number.isFinite(planes[i])) fail(`plane ${(i / 4) | 0} holds ${planes[i]}: planes must be finite`);
  }
  const nodes = arrays.nodes;
  for (let i = 0; i < N; i++) {
    const plane = nodes[3 * i];
    if (!(plane >= 0 && plane < P)) fail(`node ${i} uses plane ${plane}, outside [0, ${P})`);
    for (let k = 1; k <= 2; k++) {
      const child = nodes[3 * i + k];
      if (child >= 0) {
        if (child >= N) fail(`node ${i} child ${k - 1} is node ${child}, outside [0, ${N})`);
        if (child <= i) {
          fail(`node ${i} child ${k - 1} is node ${child}, not after it in pre-order (a cycle or a bad tree)`);
        }
      } else if (-1 - child >= L) {
        fail(`node ${i} child ${k - 1} is leaf ${-1 - child}, outside [0, ${L})`);
      }
    }
  }
  const ambient = arrays.leafAmbient;
  for (let leaf = 0; leaf < L; leaf++) {
    const src = ambient[3 * leaf];
    const first = ambient[3 * leaf + 1];
    const count = ambient[3 * leaf + 2];
    // The same rule as pipeline/leafcube/sidecar/read.py: unlit is exactly (-1, 0, 0), lit has samples.
    if (src === -1) {
      if (count !== 0 || first !== 0) fail(`leafAmbient row ${leaf} is unlit (source -1) but not (-1, 0, 0)`);
    } else if (!(src >= 0 && src < L)) {
      fail(`leafAmbient row ${leaf} names source leaf ${src}, outside [-1, ${L})`);
    } else if (!(first >= 0 && count >= 1 && first + count <= S)) {
      fail(`leafAmbient row ${leaf} names samples ${first}..${first + count}, outside [0, ${S})`);
    }
  }
}
