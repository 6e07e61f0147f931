//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, Chrome 136+: every function here is compiled when the module loads, not on its
// first call; a first answer calls most of them once, cold, and compiling them lazily was a large part of it.)
/**
 * The sidecar's manifest: read manifest.json (an object, its text or its bytes), check `format` and
 * `formatVersion` first, then check the whole layout once against the format's declaration (./format.js,
 * generated from pipeline/leafcube/sidecar/format.py) and return it as a frozen {@link SidecarLayout}, the value
 * the buffer and the lookups take.
 *
 * A sidecar of version X must have every count and array declared with `since` <= X (a newer minor reads with
 * every array this reader knows; the arrays, counts and keys it does not know are ignored).
 *
 * @module leafcube-client/manifest
 */

import { FORMAT } from './format.js';
import { isSha256Hex, toUint8Array, ZSTD_MAX_RATIO } from './buffer.js';
import { describeValue, fail } from './errors.js';
import { lightStylesProblem } from './lighting.js';

/** The `format` string of a sidecar manifest. */
export const FORMAT_NAME = FORMAT.name;
/**
 * The sidecar format version this reader implements (the declaration's). It reads any version of the same
 * major: a 1.0 sidecar has no lights, and the arrays of a newer minor that it does not know are ignored.
 */
export const FORMAT_VERSION = FORMAT.version;
/** The major format version this reader accepts. */
export const SUPPORTED_MAJOR_VERSION = Number(FORMAT.version.split('.')[0]);
/** Every array starts at a multiple of this many bytes from the start of the uncompressed buffer. */
export const ALIGNMENT = FORMAT.alignment;
/** The cube face order of the format (and of every cube this client writes). */
export const CUBE_FACE_ORDER = FORMAT.constants.cubeFaceOrder;
/**
 * The default limit on a sidecar's uncompressed buffer (256 MiB; `options.maxByteLength` changes it). A map within
 * the engine's limits (65,536 planes, nodes and leafs, at most 16 ambient samples a leaf) needs at most about
 * 31 MiB, so absurd counts are refused before anything is allocated.
 */
export const MAX_BUFFER_BYTES = 256 * 1024 * 1024;
/** The most world lights a sidecar may have (the declared maximum of counts.lights: visibleLights holds uint16). */
export const MAX_LIGHTS = /** @type {number} */ (FORMAT.counts.find((c) => c.key === 'lights')?.maximum);
/** The most bytes of manifest.json this reader parses (a real one is a few kilobytes). */
export const MAX_MANIFEST_BYTES = 1024 * 1024;

/** buffer.uri must be a plain file name beside the manifest: the declaration's one rule (Python's too). */
const PLAIN_FILE_NAME = new RegExp(FORMAT.constants.bufferUriPattern);

/**
 * Whether `name` is a plain file name beside the manifest, the only `buffer.uri` a sidecar may have: letters,
 * digits, `_`, `.` and `-`, not starting with `.` or `-` (no directory, scheme, query or "..").
 * @param {unknown} name
 * @returns {name is string}
 */
export function isPlainFileName(name) {
  return typeof name === 'string' && PLAIN_FILE_NAME.test(name);
}

/** @type {Readonly<Record<string, TypedArrayConstructor>>} */
const DTYPES = Object.freeze({
  int8: Int8Array,
  uint8: Uint8Array,
  int16: Int16Array,
  uint16: Uint16Array,
  int32: Int32Array,
  float32: Float32Array,
});

/**
 * @typedef {Int8ArrayConstructor | Uint8ArrayConstructor | Int16ArrayConstructor | Uint16ArrayConstructor |
 *   Int32ArrayConstructor | Float32ArrayConstructor} TypedArrayConstructor
 */

/**
 * The typed-array constructor of a dtype the format declares ("float32", "int32", "int16", "uint16", "uint8",
 * "int8").
 * @param {string} dtype
 * @returns {TypedArrayConstructor}
 */
export function typedArrayOf(dtype) {
  const Type = Object.hasOwn(DTYPES, dtype) ? DTYPES[dtype] : undefined;
  if (Type === undefined) fail('option', `dtype ${describeValue(dtype)} is not one of ${Object.keys(DTYPES).join(', ')}`);
  return Type;
}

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
 * @typedef {object} ArrayLayout One array of the buffer, checked.
 * @property {string} name
 * @property {string} dtype
 * @property {ReadonlyArray<number>} shape
 * @property {number} count elements (the product of the shape)
 * @property {number} byteOffset in the uncompressed buffer, a multiple of the alignment
 * @property {number} byteLength
 * @property {string | undefined} sha256
 */

/**
 * @typedef {object} SidecarLayout Everything the manifest says about the buffer, checked once (frozen). Made by
 * {@link parseLayout}; {@link parseSidecar}, {@link parseSidecarAsync} and the AmbientSidecar constructor take it
 * in place of a manifest and check nothing again.
 * @property {Record<string, any>} manifest the parsed manifest.json
 * @property {Uint8Array | null} manifestBytes manifest.json's bytes (UTF-8 of the text) when given as bytes or
 *   text, for manifestSha256; null when given as an object
 * @property {import('./format.js').FormatDeclaration} declaration the format declaration it was checked against
 * @property {string} version formatVersion
 * @property {Readonly<SidecarCounts>} counts every declared count (0 for those newer than the version)
 * @property {boolean} hasAmbient lighting.hasAmbient
 * @property {'none' | 'zstd'} compression
 * @property {string} uri buffer.uri, a plain file name beside the manifest
 * @property {number} byteLength uncompressed buffer length
 * @property {number} storedByteLength
 * @property {string | undefined} sha256
 * @property {string | undefined} storedSha256
 * @property {number} alignment
 * @property {number} maxByteLength the limit byteLength was checked against
 * @property {ReadonlyArray<Readonly<ArrayLayout>>} arrays every array of the version, in the declaration's order
 * @property {ReadonlyArray<Readonly<import('./lighting.js').LightStyleEntry>> | null} lightStyles the manifest's
 *   lightStyles (frozen copies), or null when the version has none or the manifest omits them
 */

/**
 * @typedef {object} CompiledFormat A declaration checked and prepared for reading manifests.
 * @property {import('./format.js').FormatDeclaration} declaration
 * @property {string} name
 * @property {number} major
 * @property {number} alignment
 * @property {ReadonlyArray<string>} cubeFaceOrder
 * @property {ReadonlyArray<{ symbol: string, key: string, since: readonly [number, number], minimum: number,
 *   maximum: number | null }>} counts
 * @property {ReadonlyArray<{ name: string, dtype: string, bytes: number, since: readonly [number, number],
 *   shape: ReadonlyArray<{ key: string | null, add: number }> }>} arrays
 * @property {ReadonlyMap<string, readonly [number, number]>} keys manifest key -> since
 */

const VERSION = /^(\d+)\.(\d+)$/;

/**
 * @param {unknown} v
 * @returns {v is number}
 */
function isCount(v) {
  return Number.isSafeInteger(v) && /** @type {number} */ (v) >= 0;
}

/**
 * @param {unknown} v
 * @returns {v is Record<string, any>}
 */
function isPlainObject(v) {
  return typeof v === 'object' && v !== null && !Array.isArray(v);
}

/**
 * @param {readonly [number, number]} a
 * @param {readonly [number, number]} b
 */
function versionAtMost(a, b) {
  return a[0] < b[0] || (a[0] === b[0] && a[1] <= b[1]);
}

/** @type {WeakMap<object, CompiledFormat>} */
const COMPILED = new WeakMap();

/**
 * Checks a format declaration and prepares it: counts with unique symbols and keys, arrays with unique names,
 * known dtypes and shapes of whole numbers and count symbols ("L", "C+1") no newer than the array.
 * @param {unknown} declaration
 * @returns {CompiledFormat}
 * @throws {SidecarError} 'option'
 */
function compileFormat(declaration) {
  if (typeof declaration === 'object' && declaration !== null) {
    const cached = COMPILED.get(declaration);
    if (cached !== undefined) return cached;
  }
  /** @param {string} message @returns {never} */
  const bad = (message) => fail('option', `options.format ${message}`);
  if (!isPlainObject(declaration)) bad(`must be a format declaration (like FORMAT), got ${describeValue(declaration)}`);
  const d = /** @type {Record<string, any>} */ (declaration);
  if (typeof d.name !== 'string' || d.name === '') bad(`name must be a non-empty string, got ${describeValue(d.name)}`);
  /** @param {unknown} v @param {string} where @returns {readonly [number, number]} */
  const versionOf = (v, where) => {
    const match = typeof v === 'string' ? VERSION.exec(v) : null;
    if (!match) bad(`${where} must be "MAJOR.MINOR", got ${describeValue(v)}`);
    return Object.freeze(/** @type {const} */ ([Number(match[1]), Number(match[2])]));
  };
  const version = versionOf(d.version, 'version');
  if (!(Number.isInteger(d.alignment) && d.alignment >= 4 && d.alignment <= 4096 && (d.alignment & (d.alignment - 1)) === 0)) {
    bad(`alignment must be a power of two in 4..4096, got ${describeValue(d.alignment)}`);
  }
  if (!Array.isArray(d.counts)) bad('counts must be an array');
  if (!Array.isArray(d.arrays)) bad('arrays must be an array');
  const keys = new Map();
  for (const [i, k] of (Array.isArray(d.keys) ? d.keys : []).entries()) {
    if (!isPlainObject(k) || typeof k.name !== 'string') bad(`keys[${i}] must be { name, since }`);
    keys.set(k.name, versionOf(k.since, `keys[${i}].since`));
  }
  const bySymbol = new Map();
  const counts = d.counts.map((/** @type {any} */ c, /** @type {number} */ i) => {
    const where = `counts[${i}]`;
    if (!isPlainObject(c)) bad(`${where} must be an object`);
    if (typeof c.symbol !== 'string' || !/^[A-Za-z_]\w*$/.test(c.symbol)) bad(`${where}.symbol must be a name, got ${describeValue(c.symbol)}`);
    if (typeof c.key !== 'string' || c.key === '') bad(`${where}.key must be a non-empty string`);
    if (bySymbol.has(c.symbol)) bad(`${where}.symbol ${c.symbol} is declared twice`);
    if ([...bySymbol.values()].some((x) => x.key === c.key)) bad(`${where}.key ${c.key} is declared twice`);
    if (!isCount(c.minimum)) bad(`${where}.minimum must be a non-negative integer`);
    if (!(c.maximum === null || c.maximum === undefined || (isCount(c.maximum) && c.maximum >= c.minimum))) {
      bad(`${where}.maximum must be null or an integer >= minimum`);
    }
    const compiled = Object.freeze({
      symbol: c.symbol, key: c.key, since: versionOf(c.since, `${where}.since`), minimum: c.minimum, maximum: c.maximum ?? null,
    });
    bySymbol.set(c.symbol, compiled);
    return compiled;
  });
  const names = new Set();
  const arrays = d.arrays.map((/** @type {any} */ a, /** @type {number} */ i) => {
    const where = `arrays[${i}]`;
    if (!isPlainObject(a)) bad(`${where} must be an object`);
    if (typeof a.name !== 'string' || a.name === '') bad(`${where}.name must be a non-empty string`);
    if (names.has(a.name)) bad(`${where}.name ${a.name} is declared twice`);
    names.add(a.name);
    const since = versionOf(a.since, `${where}.since`);
    if (!(typeof a.dtype === 'string' && Object.hasOwn(DTYPES, a.dtype))) {
      bad(`${where}.dtype ${describeValue(a.dtype)} is not one of ${Object.keys(DTYPES).join(', ')}`);
    }
    if (!Array.isArray(a.shape) || a.shape.length === 0) bad(`${where}.shape must be a non-empty array`);
    const shape = a.shape.map((/** @type {unknown} */ term) => {
      if (isCount(term)) return Object.freeze({ key: null, add: term });
      const match = typeof term === 'string' ? /^([A-Za-z_]\w*)(?:\s*\+\s*(\d+))?$/.exec(term) : null;
      const count = match ? bySymbol.get(match[1]) : undefined;
      if (!match || count === undefined) {
        bad(`${where}.shape term ${describeValue(term)} is not a whole number, a count symbol or "SYMBOL+n"`);
      }
      if (!versionAtMost(count.since, since)) bad(`${where} (since ${a.since}) uses count ${count.symbol}, which is newer`);
      return Object.freeze({ key: count.key, add: match[2] === undefined ? 0 : Number(match[2]) });
    });
    return Object.freeze({ name: a.name, dtype: a.dtype, bytes: DTYPES[a.dtype].BYTES_PER_ELEMENT, since, shape: Object.freeze(shape) });
  });
  const faces = d.constants?.cubeFaceOrder;
  /** @type {CompiledFormat} */
  const compiled = Object.freeze({
    declaration: /** @type {import('./format.js').FormatDeclaration} */ (declaration),
    name: d.name,
    major: version[0],
    alignment: d.alignment,
    cubeFaceOrder: Array.isArray(faces) ? faces : CUBE_FACE_ORDER,
    counts: Object.freeze(counts),
    arrays: Object.freeze(arrays),
    keys,
  });
  COMPILED.set(/** @type {object} */ (declaration), compiled);
  return compiled;
}

const DEFAULT_FORMAT = compileFormat(FORMAT);

/**
 * @param {unknown} format `options.format`
 * @returns {CompiledFormat}
 */
function formatOf(format) {
  return format === undefined || format === null || format === FORMAT ? DEFAULT_FORMAT : compileFormat(format);
}

/**
 * @param {unknown} v `options.maxByteLength`
 * @returns {number}
 */
function checkMaxByteLength(v) {
  if (v === undefined || v === null) return MAX_BUFFER_BYTES;
  if (!isCount(v)) fail('option', `options.maxByteLength must be a non-negative integer, got ${describeValue(v)}`);
  return v;
}

/** One strict UTF-8 decoder for every manifest (a decode without `stream` starts afresh each call). */
const UTF8 = new TextDecoder('utf-8', { fatal: true });

/**
 * Accepts the manifest as an object, JSON text, or the bytes of manifest.json.
 * @param {unknown} input
 * @returns {{ manifest: Record<string, any>, bytes: Uint8Array | null }}
 */
function readManifest(input) {
  let text;
  let bytes = null;
  if (typeof input === 'string') {
    if (input.length > MAX_MANIFEST_BYTES) {
      fail('manifest', `manifest.json is over ${MAX_MANIFEST_BYTES} bytes (${input.length} characters): not a leafcube manifest`);
    }
    text = input;
    bytes = new TextEncoder().encode(input);
  } else if (input instanceof ArrayBuffer || ArrayBuffer.isView(input)) {
    bytes = toUint8Array(input);
    if (bytes.byteLength > MAX_MANIFEST_BYTES) {
      fail('manifest', `manifest.json is over ${MAX_MANIFEST_BYTES} bytes (${bytes.byteLength}): not a leafcube manifest`);
    }
    try {
      text = UTF8.decode(bytes);
    } catch (e) {
      fail('manifest', 'manifest.json is not valid UTF-8', e);
    }
  } else if (isPlainObject(input)) {
    return { manifest: input, bytes: null };
  } else {
    fail('manifest', `the manifest must be an object, JSON text, or the bytes of manifest.json, got ${describeValue(input)}`);
  }
  let manifest;
  try {
    manifest = JSON.parse(text);
  } catch (e) {
    fail('manifest', `manifest.json is not valid JSON (${/** @type {Error} */ (e).message})`, e);
  }
  if (!isPlainObject(manifest)) fail('manifest', `manifest.json must hold a JSON object, got ${describeValue(manifest)}`);
  return { manifest, bytes };
}

/**
 * Checks `format` and `formatVersion` (before anything else) and `byteOrder`.
 * @param {Record<string, any>} manifest
 * @param {CompiledFormat} format
 * @returns {readonly [number, number]} the format version
 */
function checkFormat(manifest, format) {
  if (manifest.format !== format.name) {
    fail('format', `manifest format is ${describeValue(manifest.format)}, expected "${format.name}"`);
  }
  const version = manifest.formatVersion;
  const match = typeof version === 'string' ? VERSION.exec(version) : null;
  if (!match) fail('version', `manifest formatVersion ${describeValue(version)} is not "MAJOR.MINOR"`);
  if (Number(match[1]) !== format.major) {
    fail('version',
      `sidecar format version ${version} is not supported: this reader reads ${format.major}.x ` +
        `(it implements ${format.declaration.version})`,
    );
  }
  if (manifest.byteOrder !== 'little') {
    fail('manifest', `manifest byteOrder is ${describeValue(manifest.byteOrder)}, expected "little"`);
  }
  return [Number(match[1]), Number(match[2])];
}

/** @type {WeakSet<object>} every layout this module made */
const LAYOUTS = new WeakSet();

/**
 * Whether `value` is a {@link SidecarLayout} made by {@link parseLayout} (not merely an object that looks like one).
 * @param {unknown} value
 * @returns {value is SidecarLayout}
 */
export function isSidecarLayout(value) {
  return typeof value === 'object' && value !== null && LAYOUTS.has(value);
}

/**
 * Checks the whole manifest (format first) against itself and the declaration: counts (with their declared
 * minimum and maximum), lighting, coordinates, buffer (a plain file name, at most `maxByteLength` bytes decoded,
 * lengths a zstd frame can hold), lightStyles, worldLights, staticProps and lightingOrigins (from the version that
 * declares them), and every
 * array of the version's dtype, shape, count, byteLength, alignment and bounds, that no two overlap, and that
 * the buffer ends within one alignment of the last of them.
 * @param {Record<string, any>} manifest
 * @param {Uint8Array | null} manifestBytes
 * @param {CompiledFormat} format
 * @param {number} maxByteLength
 * @returns {SidecarLayout}
 */
function checkLayout(manifest, manifestBytes, format, maxByteLength) {
  // Plain indexed loops and no per-call closures: a first answer runs this once, cold, mostly in the interpreter,
  // where every iterator, closure and JSON.stringify is paid in full. The checks and their order are unchanged.
  const version = checkFormat(manifest, format);

  const c = manifest.counts;
  if (!isPlainObject(c)) fail('manifest', `manifest counts must be an object, got ${describeValue(c)}`);
  const declaredCounts = format.counts;
  for (let i = 0; i < declaredCounts.length; i++) {
    const { key, since } = declaredCounts[i];
    if (versionAtMost(since, version) && !isCount(c[key])) {
      fail('manifest', `counts.${key} must be a non-negative integer, got ${describeValue(c[key])}`);
    }
  }
  /** @type {Record<string, number>} */
  const countValues = {};
  for (let i = 0; i < declaredCounts.length; i++) {
    const { key, since, minimum, maximum } = declaredCounts[i];
    if (!versionAtMost(since, version)) {
      countValues[key] = 0;
      continue;
    }
    if (maximum !== null && c[key] > maximum) fail('manifest', `counts.${key} ${c[key]} is over ${maximum}, the format's maximum`);
    if (c[key] < minimum) fail('manifest', `counts.${key} is ${c[key]}, under the format's minimum of ${minimum}`);
    countValues[key] = c[key];
  }
  const counts = /** @type {Readonly<SidecarCounts>} */ (Object.freeze(countValues));

  const lighting = manifest.lighting;
  if (!isPlainObject(lighting) || typeof lighting.hasAmbient !== 'boolean') {
    fail('manifest', `manifest lighting.hasAmbient must be a boolean, got ${describeValue(isPlainObject(lighting) ? lighting.hasAmbient : lighting)}`);
  }
  if (!lighting.hasAmbient && countValues.samples !== 0) {
    fail('manifest', `lighting.hasAmbient is false but counts.samples is ${countValues.samples}`);
  }

  const coords = manifest.coordinates;
  if (coords !== undefined) {
    if (!isPlainObject(coords)) fail('manifest', `manifest coordinates must be an object, got ${describeValue(coords)}`);
    for (let i = 0; i < COORDINATES.length; i++) {
      const [key, value] = COORDINATES[i];
      if (coords[key] !== undefined && coords[key] !== value) {
        fail('manifest', `coordinates.${key} is ${describeValue(coords[key])}, this reader needs ${JSON.stringify(value)}`);
      }
    }
    const faces = coords.cubeFaceOrder;
    if (faces !== undefined && !sameElements(faces, format.cubeFaceOrder)) {
      fail('manifest', `coordinates.cubeFaceOrder is ${describeValue(faces)}, it must be ` +
        `${JSON.stringify(format.cubeFaceOrder)}`);
    }
  }

  const b = manifest.buffer;
  if (!isPlainObject(b)) fail('manifest', `manifest buffer must be an object, got ${describeValue(b)}`);
  if (b.compression !== 'none' && b.compression !== 'zstd') {
    fail('manifest', `buffer.compression ${describeValue(b.compression)} is not "none" or "zstd"`);
  }
  if (typeof b.uri !== 'string' || b.uri === '') fail('manifest', `buffer.uri must be a non-empty string, got ${describeValue(b.uri)}`);
  if (!isPlainFileName(b.uri)) {
    fail('manifest', `buffer.uri ${JSON.stringify(b.uri)} is not a plain file name beside the manifest`);
  }
  if (!isCount(b.byteLength)) fail('manifest', `buffer.byteLength must be a non-negative integer, got ${describeValue(b.byteLength)}`);
  if (!isCount(b.storedByteLength)) {
    fail('manifest', `buffer.storedByteLength must be a non-negative integer, got ${describeValue(b.storedByteLength)}`);
  }
  if (b.byteLength > maxByteLength) {
    fail('layout', `buffer.byteLength ${b.byteLength} is over the ${maxByteLength}-byte limit (options.maxByteLength)`);
  }
  if (b.compression === 'none' && b.storedByteLength !== b.byteLength) {
    fail('layout', `buffer is uncompressed but storedByteLength ${b.storedByteLength} != byteLength ${b.byteLength}`);
  }
  if (
    b.compression === 'zstd' &&
    !(b.byteLength <= ZSTD_MAX_RATIO * b.storedByteLength &&
      b.storedByteLength <= b.byteLength + Math.floor(b.byteLength / 256) + 512)
  ) {
    fail('layout', `a ${b.storedByteLength}-byte zstd frame cannot hold buffer.byteLength ${b.byteLength}`);
  }
  if (b.sha256 !== undefined && !isSha256Hex(b.sha256)) {
    fail('manifest', `buffer.sha256 must be 64 lower-case hex digits, got ${describeValue(b.sha256)}`);
  }
  if (b.storedSha256 !== undefined && !isSha256Hex(b.storedSha256)) {
    fail('manifest', `buffer.storedSha256 must be 64 lower-case hex digits, got ${describeValue(b.storedSha256)}`);
  }

  let lightStyles = null;
  if (hasKey(format, 'lightStyles', version) && manifest.lightStyles !== undefined) {
    const problem = lightStylesProblem(manifest.lightStyles);
    if (problem !== null) fail('manifest', `manifest ${problem}`);
    lightStyles = Object.freeze(manifest.lightStyles.map(frozenLightStyle));
  }
  if (hasKey(format, 'worldLights', version) && manifest.worldLights !== undefined && !isPlainObject(manifest.worldLights)) {
    fail('manifest', `manifest worldLights must be an object, got ${describeValue(manifest.worldLights)}`);
  }
  const staticProps = hasKey(format, 'staticProps', version) && manifest.staticProps !== undefined
    ? checkStaticProps(manifest.staticProps)
    : null;
  const lightingOrigins = hasKey(format, 'lightingOrigins', version) && manifest.lightingOrigins !== undefined
    ? checkLightingOrigins(manifest.lightingOrigins)
    : null;

  const a = manifest.arrays;
  if (!isPlainObject(a)) fail('layout', `manifest arrays must be an object, got ${describeValue(a)}`);
  const alignment = format.alignment;
  const declaredArrays = format.arrays;
  /** @type {Readonly<ArrayLayout>[]} */
  const arrays = [];
  // Whether the arrays so far are in ascending byteOffset order (as leafcube writes them): then the overlap check
  // below needs no sort.
  let ascending = true;
  let lastOffset = -1;
  for (let s = 0; s < declaredArrays.length; s++) {
    const spec = declaredArrays[s];
    if (!versionAtMost(spec.since, version)) continue;
    const array = checkArray(spec, a[spec.name], countValues, alignment, b.byteLength);
    if (array.byteLength > 0) {
      if (array.byteOffset < lastOffset) ascending = false;
      lastOffset = array.byteOffset;
    }
    arrays.push(array);
  }
  const byOffset = arrays.filter(hasBytes);
  if (!ascending) byOffset.sort(byByteOffset);
  let last = 0;
  for (let i = 0; i < byOffset.length; i++) {
    const x = byOffset[i];
    if (i > 0) {
      const prev = byOffset[i - 1];
      if (x.byteOffset < prev.byteOffset + prev.byteLength) {
        fail('layout', `arrays.${x.name} (from byte ${x.byteOffset}) overlaps arrays.${prev.name} ` +
          `(bytes ${prev.byteOffset}..${prev.byteOffset + prev.byteLength})`);
      }
    }
    if (x.byteOffset + x.byteLength > last) last = x.byteOffset + x.byteLength;
  }
  const padded = Math.ceil(last / alignment) * alignment;
  if (b.byteLength > padded) {
    fail('layout', `buffer.byteLength ${b.byteLength} runs past the arrays, which end at byte ${last} (at most ${padded})`);
  }

  /** @type {SidecarLayout} */
  const layout = Object.freeze({
    manifest,
    manifestBytes,
    declaration: format.declaration,
    version: /** @type {string} */ (manifest.formatVersion),
    counts,
    hasAmbient: /** @type {boolean} */ (lighting.hasAmbient),
    compression: b.compression,
    uri: b.uri,
    byteLength: b.byteLength,
    storedByteLength: b.storedByteLength,
    sha256: b.sha256,
    storedSha256: b.storedSha256,
    alignment,
    maxByteLength,
    arrays: Object.freeze(arrays),
    lightStyles,
    staticProps,
    lightingOrigins,
  });
  LAYOUTS.add(layout);
  return layout;
}

/**
 * Checks one array's manifest entry against its declaration and the counts: dtype, shape, count, byteLength,
 * byteOffset (aligned) and bounds, sha256 (a function of its own, called per array, so that the loop over the
 * arrays stays small).
 * @param {CompiledFormat['arrays'][number]} spec
 * @param {unknown} entry `manifest.arrays[spec.name]`
 * @param {Record<string, number>} countValues
 * @param {number} alignment
 * @param {number} bufferByteLength
 * @returns {Readonly<ArrayLayout>}
 */
function checkArray(spec, entry, countValues, alignment, bufferByteLength) {
  const { name, dtype } = spec;
  if (!isPlainObject(entry)) fail('layout', `arrays.${name} is missing${entry === undefined ? '' : ` (found ${describeValue(entry)})`}`);
  if (entry.dtype !== dtype) fail('layout', `arrays.${name}.dtype is ${describeValue(entry.dtype)}, expected "${dtype}"`);
  const terms = spec.shape;
  /** @type {number[]} */
  const shape = [];
  let count = 1;
  for (let t = 0; t < terms.length; t++) {
    const term = terms[t];
    const n = term.key === null ? term.add : countValues[term.key] + term.add;
    shape.push(n);
    count *= n;
  }
  const found = entry.shape;
  if (!sameElements(found, shape)) {
    fail('layout', `arrays.${name}.shape is ${describeValue(found)}, the counts give ${JSON.stringify(shape)}`);
  }
  if (entry.count !== count) fail('layout', `arrays.${name}.count is ${describeValue(entry.count)}, the shape gives ${count}`);
  const byteLength = count * spec.bytes;
  if (entry.byteLength !== byteLength) {
    fail('layout', `arrays.${name}.byteLength is ${describeValue(entry.byteLength)}, ${count} x ${dtype} is ${byteLength}`);
  }
  const byteOffset = entry.byteOffset;
  if (!isCount(byteOffset)) fail('layout', `arrays.${name}.byteOffset must be a non-negative integer, got ${describeValue(byteOffset)}`);
  if (byteOffset % alignment !== 0) {
    fail('layout', `arrays.${name}.byteOffset ${byteOffset} is not a multiple of ${alignment}`);
  }
  if (byteOffset + byteLength > bufferByteLength) {
    fail('layout', `arrays.${name} (bytes ${byteOffset}..${byteOffset + byteLength}) ends past the ` +
      `buffer's byteLength ${bufferByteLength}`);
  }
  const sha256 = entry.sha256;
  if (sha256 !== undefined && !isSha256Hex(sha256)) {
    fail('layout', `arrays.${name}.sha256 must be 64 lower-case hex digits, got ${describeValue(sha256)}`);
  }
  return Object.freeze({ name, dtype, shape: Object.freeze(shape), count, byteOffset, byteLength, sha256 });
}

/** The coordinate conventions a manifest may state, and the only values this reader takes. */
const COORDINATES = Object.freeze(/** @type {const} */ ([['units', 'source'], ['upAxis', '+z'], ['handedness', 'right'], ['colour', 'linear']]));

/**
 * Whether the format declares manifest key `name` in `version` or earlier.
 * @param {CompiledFormat} format
 * @param {string} name
 * @param {readonly [number, number]} version
 */
function hasKey(format, name, version) {
  const since = format.keys.get(name);
  return since !== undefined && versionAtMost(since, version);
}

/**
 * Whether `found` is an array of exactly the values of `expected`, in order (===: what the JSON of both agreeing
 * means for a shape or a list of names, without making the JSON).
 * @param {unknown} found
 * @param {ReadonlyArray<number | string>} expected
 */
function sameElements(found, expected) {
  if (!Array.isArray(found) || found.length !== expected.length) return false;
  for (let i = 0; i < expected.length; i++) if (found[i] !== expected[i]) return false;
  return true;
}

/** @param {Readonly<ArrayLayout>} x */
const hasBytes = (x) => x.byteLength > 0;
/** @param {Readonly<ArrayLayout>} x @param {Readonly<ArrayLayout>} y */
const byByteOffset = (x, y) => x.byteOffset - y.byteOffset;

/**
 * A frozen copy of one (checked) lightStyles entry.
 * @param {import('./lighting.js').LightStyleEntry} e
 * @returns {Readonly<import('./lighting.js').LightStyleEntry>}
 */
function frozenLightStyle(e) {
  return Object.freeze({ style: e.style, pattern: e.pattern, startsOn: e.startsOn, targetnames: Object.freeze([...e.targetnames]) });
}

/** @param {unknown} v @returns {v is string | null} */
const isStringOrNull = (v) => v === null || typeof v === 'string';
/** @param {unknown} v @returns {v is number[] | null} */
const isVectorOrNull = (v) => v === null ||
  (Array.isArray(v) && v.length === 3 && v.every((x) => typeof x === 'number' && Number.isFinite(x)));
/** @param {unknown} v @returns {v is number | null} */
const isCountOrNull = (v) => v === null || isCount(v);

/**
 * A deep copy of a JSON value, every object and array in it frozen. Arrays are copied by `map` (holes stay
 * holes), objects key by key in their own enumerable order (an own "__proto__" key stays an own data property).
 * @param {any} value
 * @returns {any}
 */
function deepFrozenCopy(value) {
  if (typeof value !== 'object' || value === null) return value;
  if (Array.isArray(value)) return Object.freeze(value.map(deepFrozenCopy));
  /** @type {Record<string, any>} */
  const copy = {};
  const keys = Object.keys(value);
  for (let i = 0; i < keys.length; i++) {
    const key = keys[i];
    if (key === '__proto__') {
      Object.defineProperty(copy, key, { value: deepFrozenCopy(value[key]), writable: true, enumerable: true, configurable: true });
    } else {
      copy[key] = deepFrozenCopy(value[key]);
    }
  }
  return Object.freeze(copy);
}

/**
 * Checks the manifest's `staticProps` (format 1.2) and returns a frozen copy: the sprp lump read, the model
 * dictionary with what was found for each entry, the lighting-origin source counts, the fallback rule and the
 * baked lighting (the prose spec in pipeline/leafcube/sidecar/__init__.py, "Static props").
 * @param {unknown} p
 * @returns {Readonly<import('./manifest.d.ts').StaticPropsInfo>}
 */
function checkStaticProps(p) {
  const bad = (/** @type {string} */ what) => fail('manifest', `manifest staticProps.${what}`);
  if (!isPlainObject(p)) fail('manifest', `manifest staticProps must be an object, got ${describeValue(p)}`);
  if (!isCountOrNull(p.lumpVersion)) bad(`lumpVersion must be a non-negative integer or null, got ${describeValue(p.lumpVersion)}`);
  if (!isCountOrNull(p.recordSize)) bad(`recordSize must be a non-negative integer or null, got ${describeValue(p.recordSize)}`);
  if (typeof p.compressed !== 'boolean') bad(`compressed must be true or false, got ${describeValue(p.compressed)}`);
  if (!isStringOrNull(p.reason)) bad(`reason must be a string or null, got ${describeValue(p.reason)}`);
  if (!Array.isArray(p.models) || !p.models.every((m) => typeof m === 'string')) {
    bad(`models must be a list of strings, got ${describeValue(p.models)}`);
  }
  if (!Array.isArray(p.modelFiles) || p.modelFiles.length !== p.models.length) {
    bad(`modelFiles must be a list of ${p.models.length} entries (one per model), got ${describeValue(p.modelFiles)}`);
  }
  for (let i = 0; i < p.modelFiles.length; i++) {
    const f = p.modelFiles[i];
    if (!isPlainObject(f) || !(f.foundIn === 'pakfile' || f.foundIn === 'gameDir' || f.foundIn === null) ||
      !isVectorOrNull(f.illumPosition) || !isStringOrNull(f.problem)) {
      bad(`modelFiles[${i}] must be { foundIn: "pakfile" | "gameDir" | null, illumPosition: [x, y, z] | null, ` +
        `problem: string | null }, got ${describeValue(f)}`);
    }
  }
  const o = p.lightingOriginSources;
  if (!isPlainObject(o) || !(isCount(o.stored) && isCount(o.illumposition) && isCount(o.fallback))) {
    bad(`lightingOriginSources must be { stored, illumposition, fallback } counts, got ${describeValue(o)}`);
  }
  if (typeof p.fallback !== 'string') bad(`fallback must be a string, got ${describeValue(p.fallback)}`);
  const b = p.baked;
  if (!isPlainObject(b) || !(b.flavour === 'hdr' || b.flavour === 'ldr' || b.flavour === null) || !isCount(b.props) ||
    !isStringOrNull(b.reason) || !Array.isArray(b.refused) || !Array.isArray(b.missing) || !b.missing.every(isCount)) {
    bad(`baked must be { flavour: "hdr" | "ldr" | null, props, refused: [...], missing: [...], reason }, ` +
      `got ${describeValue(b)}`);
  }
  for (let i = 0; i < b.refused.length; i++) {
    const r = b.refused[i];
    if (!isPlainObject(r) || !isCount(r.prop) || typeof r.file !== 'string' || typeof r.reason !== 'string') {
      bad(`baked.refused[${i}] must be { prop, file, reason }, got ${describeValue(r)}`);
    }
  }
  return deepFrozenCopy(p);
}

/**
 * Checks the manifest's `lightingOrigins` (format 1.2: entities with a `lightingorigin` keyvalue and their
 * info_lighting's origin, or null and why) and returns a frozen copy.
 * @param {unknown} list
 * @returns {ReadonlyArray<Readonly<import('./manifest.d.ts').EntityLightingOrigin>>}
 */
function checkLightingOrigins(list) {
  if (!Array.isArray(list)) fail('manifest', `manifest lightingOrigins must be a list, got ${describeValue(list)}`);
  for (let i = 0; i < list.length; i++) {
    const e = list[i];
    if (!isPlainObject(e) || !isStringOrNull(e.targetname) || !isStringOrNull(e.classname) ||
      typeof e.infoLighting !== 'string' || !isVectorOrNull(e.origin) || !isStringOrNull(e.problem)) {
      fail('manifest', `manifest lightingOrigins[${i}] must be { targetname, classname, infoLighting, origin: ` +
        `[x, y, z] | null, problem }, got ${describeValue(e)}`);
    }
  }
  return deepFrozenCopy(list);
}

/**
 * @typedef {object} LayoutOptions
 * @property {number} [maxByteLength] the largest uncompressed buffer to accept, in bytes (default
 *   {@link MAX_BUFFER_BYTES}); a manifest declaring more is refused before anything is allocated or decoded
 * @property {import('./format.js').FormatDeclaration} [format] the declaration to read with (default FORMAT).
 *   For tests of the declaration and of forward compatibility: a declaration with an array of a newer minor
 *   version makes the reader require it in sidecars of that version and expose its view in `sidecar.arrays`.
 */

/**
 * Reads and checks a manifest once, before its buffer is fetched: `format` and `formatVersion` first, then counts,
 * lighting, coordinates, buffer, lightStyles and the layout of every array of the version. Given a layout this
 * module made, returns it (after checking that `options` do not contradict it).
 * @param {unknown} manifest manifest.json as an object, its text or its bytes, or a SidecarLayout
 * @param {LayoutOptions} [options]
 * @returns {SidecarLayout}
 * @throws {SidecarError} 'format', 'version', 'manifest', 'layout' or 'option'
 */
export function parseLayout(manifest, options = {}) {
  if (isSidecarLayout(manifest)) {
    if (options.format !== undefined && options.format !== null && options.format !== manifest.declaration) {
      fail('option', 'options.format is not the declaration the layout was checked against');
    }
    if (options.maxByteLength !== undefined && options.maxByteLength !== null) {
      const maxByteLength = checkMaxByteLength(options.maxByteLength);
      if (manifest.byteLength > maxByteLength) {
        fail('layout', `buffer.byteLength ${manifest.byteLength} is over the ${maxByteLength}-byte limit (options.maxByteLength)`);
      }
    }
    return manifest;
  }
  const format = formatOf(options.format);
  const maxByteLength = checkMaxByteLength(options.maxByteLength);
  const { manifest: m, bytes } = readManifest(manifest);
  return checkLayout(m, bytes, format, maxByteLength);
}

/**
 * Reads and checks a manifest on its own, before its buffer is fetched (see {@link parseLayout}), and returns the
 * parsed manifest object. Used by loaders to refuse a sidecar early and to learn `buffer.uri`; {@link parseLayout}
 * returns the checked layout, which parsing then takes without checking it again.
 * @param {unknown} manifest manifest.json as an object, its text or its bytes
 * @param {LayoutOptions} [options]
 * @returns {Record<string, any>} the parsed manifest object
 * @throws {SidecarError} when the manifest is invalid or of another major version
 */
export function parseManifest(manifest, options = {}) {
  return parseLayout(manifest, options).manifest;
}
