/**
 * Recording lookups for verification: each lookup's position, leaf, lit flag and cube (and, with
 * `{ lighting: true }`, its world lighting), kept in growable typed arrays and written as a msgpack
 * "leafcube.trace" that the Python side can compare against its own lookups.
 *
 * The recorder writes trace format 1.2, a msgpack map:
 * ```
 * { "format": "leafcube.trace", "formatVersion": "1.2", "manifestSha256": hex, "sidecarFormatVersion": "1.1",
 *   "bufferSha256": hex, "sourceSha256": hex, "sourceFileName": "map.bsp", "flavour": "hdr" | "ldr" | null,
 *   "count": N, "positions": bin(float64 LE, N*3), "leaf": bin(int32 LE, N), "lit": bin(uint8, N),
 *   "cube": bin(float32 LE, N*18) }
 * ```
 * `bufferSha256`, `sourceSha256`, `sourceFileName` and `flavour` (new in 1.2) are the sidecar manifest's
 * buffer.sha256 (the uncompressed arrays), source.sha256, source.fileName and lighting.flavour: what the
 * verifier identifies the sidecar by, whatever its compression. Traces 1.0 and 1.1 lack them (the verifier then
 * identifies the sidecar by manifestSha256 alone).
 *
 * A recorder made with `{ lighting: true }` adds, all together (trace 1.1 and later):
 * ```
 *   "lights": bin(int32 LE, N*4)          local-light indices in rank order, -1 padded
 *   "litCube": bin(float32 LE, N*18)      the folded cube (LightingResult.cube)
 *   "styleSet": bin(int32 LE, N)          the row of styleValues in force for each lookup
 *   "styleValues": bin(float64 LE, Q*64)  distinct style-value snapshots (a row is appended whenever the
 *                                         sidecar's lightStyles.version changed since the last record)
 *   "styleSetCount": Q
 * ```
 * `cube` stays the 1.0 ambient cube (LightingResult.ambientCube) and `lit` the 1.0 lit flag. A recorder without
 * lighting writes the fields above only (a cube-only trace).
 *
 * Static props (sidecar format 1.2): {@link LookupRecorder#recordProps} records each prop's lighting as the client
 * holds it (a `StaticPropLighting` result, not a new lookup) at its lighting origin, and the trace then also has
 * ```
 *   "prop": bin(int32 LE, N)              the static prop each lookup lit (-1: a plain lookup)
 * ```
 * which `leafcube replay` checks against the BSP's own props (the position must be that prop's lighting origin).
 * A trace without prop records has no `prop` field.
 *
 * @module leafcube-client/recorder
 */

import { encode, decode } from '@msgpack/msgpack';

import { LightingResult } from './lighting.js';

/** The `format` string of a trace. */
export const TRACE_FORMAT_NAME = 'leafcube.trace';
/** The trace format version the recorder writes, with or without lighting (a 1.0 or 1.1 verifier reads it too). */
export const TRACE_FORMAT_VERSION = '1.2';
/** The trace format version a recorder with `{ lighting: true }` writes: the same as without, since 1.2. */
export const TRACE_FORMAT_VERSION_LIGHTING = TRACE_FORMAT_VERSION;
/** The keys trace 1.1 adds, all present or all absent. */
const LIGHTING_KEYS = ['lights', 'litCube', 'styleSet', 'styleValues', 'styleSetCount'];
/** The keys trace 1.2 adds (the sidecar's identity), all present or all absent; required from 1.2 on. */
const IDENTITY_KEYS = ['bufferSha256', 'sourceSha256', 'sourceFileName', 'flavour'];
const SHA256_HEX = /^[0-9a-f]{64}$/;
const MAX_FILE_NAME = 1024;

const PREFIX = 'LookupRecorder: ';
const INITIAL_CAPACITY = 64;

/**
 * @typedef {import('./core.js').AmbientSidecar} AmbientSidecar
 */

/**
 * Records lookups against one sidecar (identified by its manifestSha256). The hot path allocates only when the
 * arrays grow (capacity doubles, so appends are amortised O(1)).
 *
 * With `{ lighting: true }` each record is a {@link AmbientSidecar#computeLighting} at the sidecar's current
 * `lightStyles`, and the trace also holds the local lights, the folded cube and the style values
 * in force.
 *
 * @example
 * const recorder = new LookupRecorder();
 * for (const [x, y, z] of points) recorder.record(sidecar, x, y, z);
 * await fs.writeFile('trace.msgpack', recorder.toMsgpack());
 * @example
 * const recorder = new LookupRecorder(sidecar, { lighting: true });
 * sidecar.lightStyles.setOn('lamp_hall', false);
 * for (const [x, y, z] of points) recorder.record(sidecar, x, y, z);
 * sidecar.lightStyles.advance(2.5);             // a new row of styleValues for the records after this
 * for (const [x, y, z] of points) recorder.record(sidecar, x, y, z);
 */
export class LookupRecorder {
  #count = 0;
  #capacity = 0;
  /** @type {Float64Array} */
  #positions = new Float64Array(0);
  /** @type {Int32Array} */
  #leaf = new Int32Array(0);
  /** @type {Uint8Array} */
  #lit = new Uint8Array(0);
  /** @type {Float32Array} */
  #cube = new Float32Array(0);
  /** @type {string | null} */
  #manifestSha256 = null;
  /** @type {string | null} */
  #sidecarFormatVersion = null;
  /** @type {SidecarIdentity | null} */
  #identity = null;
  #lighting = false;
  /** @type {Int32Array} */
  #lights = new Int32Array(0);
  /** @type {Float32Array} */
  #litCube = new Float32Array(0);
  /** @type {Int32Array} */
  #styleSet = new Int32Array(0);
  /** @type {Float64Array} */
  #styleValues = new Float64Array(0);
  #styleSetCount = 0;
  /** @type {object | null} the LightStyles the last row was taken from */
  #lastStyles = null;
  #lastVersion = -1;
  /** @type {LightingResult | null} */
  #result = null;
  /** @type {Int32Array} the prop of each record, -1 for a plain lookup */
  #prop = new Int32Array(0);
  #props = 0;

  /**
   * @param {AmbientSidecar} [sidecar] binds the recorder to this sidecar now (otherwise the first record does)
   * @param {{ initialCapacity?: number, lighting?: boolean }} [options] `lighting`: record computeLighting
   *   results too (the trace's lighting fields)
   */
  constructor(sidecar, options = {}) {
    const capacity = options.initialCapacity ?? INITIAL_CAPACITY;
    if (!(Number.isSafeInteger(capacity) && capacity >= 1)) {
      throw new RangeError(`${PREFIX}initialCapacity must be a positive integer, got ${capacity}`);
    }
    const lighting = options.lighting ?? false;
    if (typeof lighting !== 'boolean') throw new TypeError(`${PREFIX}options.lighting must be a boolean`);
    this.#lighting = lighting;
    if (lighting) {
      this.#result = new LightingResult();
      this.#styleValues = new Float64Array(64 * 4);
    }
    this.#grow(capacity);
    if (sidecar !== undefined) this.#bind(sidecar);
  }

  /** Whether this recorder records lighting (made with `{ lighting: true }`; the trace's lighting fields). */
  get lighting() {
    return this.#lighting;
  }

  /** Number of lookups recorded. */
  get count() {
    return this.#count;
  }

  /** The manifestSha256 of the sidecar recorded against, or null before the first record. */
  get manifestSha256() {
    return this.#manifestSha256;
  }

  /** The formatVersion of that sidecar, or null before the first record. */
  get sidecarFormatVersion() {
    return this.#sidecarFormatVersion;
  }

  /**
   * What identifies that sidecar by content (from its manifest: buffer.sha256, source.sha256, source.fileName,
   * lighting.flavour), or null before the first record.
   * @returns {SidecarIdentity | null}
   */
  get identity() {
    return this.#identity === null ? null : { ...this.#identity };
  }

  /** Positions recorded, [count, 3] float64 (a view, valid until the next record). */
  get positions() {
    return this.#positions.subarray(0, 3 * this.#count);
  }

  /** Leaf of each lookup, int32 (a view, valid until the next record). */
  get leaf() {
    return this.#leaf.subarray(0, this.#count);
  }

  /** Lit flag of each lookup, 0 or 1 (a view, valid until the next record). */
  get lit() {
    return this.#lit.subarray(0, this.#count);
  }

  /** Cube of each lookup, [count, 18] float32 in Source face order (a view, valid until the next record). */
  get cube() {
    return this.#cube.subarray(0, 18 * this.#count);
  }

  /** Lighting only: local-light indices of each lookup, [count, 4] int32, -1 padded (a view). */
  get lights() {
    return this.#lights.subarray(0, 4 * this.#count);
  }

  /** Lighting only: the folded cube of each lookup, [count, 18] float32 (a view). */
  get litCube() {
    return this.#litCube.subarray(0, 18 * this.#count);
  }

  /** Lighting only: the styleValues row in force for each lookup, int32 (a view). */
  get styleSet() {
    return this.#styleSet.subarray(0, this.#count);
  }

  /** Lighting only: the distinct style-value snapshots, [styleSetCount, 64] float64 (a view). */
  get styleValues() {
    return this.#styleValues.subarray(0, 64 * this.#styleSetCount);
  }

  /** Lighting only: the number of styleValues rows. */
  get styleSetCount() {
    return this.#styleSetCount;
  }

  /** The static prop each lookup lit, -1 for a plain lookup (a view, valid until the next record). */
  get prop() {
    return this.#prop.subarray(0, this.#count);
  }

  /** How many records are static props' ({@link LookupRecorder#recordProps}). */
  get propCount() {
    return this.#props;
  }

  /**
   * Looks a point up in `sidecar` and records it.
   * @param {AmbientSidecar} sidecar must be the same sidecar (same manifestSha256) for every record
   * @param {number} x Source units
   * @param {number} y
   * @param {number} z
   * @returns {boolean} whether the point is lit
   * @throws {Error} "LookupRecorder: ..." when the sidecar has no manifestSha256, its manifest lacks what identifies
   *   it, or it differs from earlier records
   */
  record(sidecar, x, y, z) {
    if (this.#manifestSha256 === null || sidecar.manifestSha256 !== this.#manifestSha256) this.#bind(sidecar);
    const i = this.#count;
    if (i === this.#capacity) this.#grow(2 * this.#capacity);
    let leaf;
    let lit;
    if (this.#lighting) {
      const r = /** @type {LightingResult} */ (this.#result);
      sidecar.computeLighting(x, y, z, r);
      leaf = r.leaf;
      lit = r.lit;
      this.#cube.set(r.ambientCube, 18 * i);
      this.#litCube.set(r.cube, 18 * i);
      this.#lights.set(r.index, 4 * i);
      this.#styleSet[i] = this.#styleRow(sidecar.lightStyles);
    } else {
      leaf = sidecar.findLeaf(x, y, z);
      lit = sidecar.sampleAmbientCubeInLeaf(leaf, x, y, z, this.#cube, 18 * i);
    }
    this.#positions[3 * i] = x;
    this.#positions[3 * i + 1] = y;
    this.#positions[3 * i + 2] = z;
    this.#leaf[i] = leaf;
    this.#lit[i] = lit ? 1 : 0;
    this.#prop[i] = -1;
    this.#count = i + 1;
    return lit;
  }

  /**
   * Records the lighting a client holds for static props (sidecar format 1.2): for each prop (default every one),
   * `lighting.result(i)` as it is (call `lighting.refresh()` after changing styles, as a renderer does), at the
   * prop's lighting origin, tagged with the prop's index (the trace's `prop` field). With `{ lighting: true }` the
   * local lights, folded cube and the style values in force; otherwise the ambient cube alone.
   * @param {AmbientSidecar} sidecar the sidecar `lighting` was made for
   * @param {import('./props.js').StaticPropLighting} lighting
   * @param {ArrayLike<number>} [props] prop indices (default 0 .. lighting.count - 1)
   * @returns {number} how many were recorded
   * @throws {Error} "LookupRecorder: ..." when `lighting` is not the sidecar's, or as {@link LookupRecorder#record}
   */
  recordProps(sidecar, lighting, props) {
    if (lighting?.sidecar !== sidecar || typeof lighting.result !== 'function') {
      throw new Error(`${PREFIX}recordProps needs the sidecar's own StaticPropLighting`);
    }
    if (this.#manifestSha256 === null || sidecar.manifestSha256 !== this.#manifestSha256) this.#bind(sidecar);
    const n = props === undefined ? lighting.count : props.length;
    const origins = lighting.props.lightingOrigins;
    for (let j = 0; j < n; j++) {
      const p = props === undefined ? j : props[j];
      const r = lighting.result(p); // checks p
      const i = this.#count;
      if (i === this.#capacity) this.#grow(2 * this.#capacity);
      this.#cube.set(r.ambientCube, 18 * i);
      if (this.#lighting) {
        this.#litCube.set(r.cube, 18 * i);
        this.#lights.set(r.index, 4 * i);
        this.#styleSet[i] = this.#styleRow(sidecar.lightStyles);
      }
      this.#positions[3 * i] = origins[3 * p];
      this.#positions[3 * i + 1] = origins[3 * p + 1];
      this.#positions[3 * i + 2] = origins[3 * p + 2];
      this.#leaf[i] = r.leaf;
      this.#lit[i] = r.lit ? 1 : 0;
      this.#prop[i] = p;
      this.#count = i + 1;
      this.#props++;
    }
    return n;
  }

  /**
   * The styleValues row of the current style values (a new row when they changed since the last record).
   * @param {import('./lighting.js').LightStyles} styles
   */
  #styleRow(styles) {
    if (styles !== this.#lastStyles || styles.version !== this.#lastVersion || this.#styleSetCount === 0) {
      const q = this.#styleSetCount;
      if (64 * (q + 1) > this.#styleValues.length) {
        const grown = new Float64Array(2 * this.#styleValues.length);
        grown.set(this.#styleValues);
        this.#styleValues = grown;
      }
      this.#styleValues.set(styles.values, 64 * q);
      this.#styleSetCount = q + 1;
      this.#lastStyles = styles;
      this.#lastVersion = styles.version;
    }
    return this.#styleSetCount - 1;
  }

  /** Forgets every record and style-value row (keeps the capacity and the sidecar binding). */
  clear() {
    this.#count = 0;
    this.#props = 0;
    this.#styleSetCount = 0;
    this.#lastStyles = null;
    this.#lastVersion = -1;
  }

  /**
   * The trace as msgpack (see the module doc). The bin fields are the typed arrays' little-endian bytes,
   * trimmed to `count`.
   * @returns {Uint8Array}
   */
  toMsgpack() {
    if (this.#manifestSha256 === null) {
      throw new Error(`${PREFIX}nothing recorded and no sidecar given: the trace needs the manifestSha256`);
    }
    const n = this.#count;
    /** @type {Record<string, unknown>} */
    const trace = {
      format: TRACE_FORMAT_NAME,
      formatVersion: TRACE_FORMAT_VERSION,
      manifestSha256: this.#manifestSha256,
      sidecarFormatVersion: this.#sidecarFormatVersion,
      ...(/** @type {SidecarIdentity} */ (this.#identity)),
      count: n,
      positions: bytesOf(this.#positions, 3 * n),
      leaf: bytesOf(this.#leaf, n),
      lit: bytesOf(this.#lit, n),
      cube: bytesOf(this.#cube, 18 * n),
    };
    if (this.#lighting) {
      trace.lights = bytesOf(this.#lights, 4 * n);
      trace.litCube = bytesOf(this.#litCube, 18 * n);
      trace.styleSet = bytesOf(this.#styleSet, n);
      trace.styleValues = bytesOf(this.#styleValues, 64 * this.#styleSetCount);
      trace.styleSetCount = this.#styleSetCount;
    }
    if (this.#props > 0) trace.prop = bytesOf(this.#prop, n);
    return encode(trace);
  }

  /** @param {AmbientSidecar} sidecar */
  #bind(sidecar) {
    const sha = sidecar?.manifestSha256;
    if (typeof sha !== 'string') {
      throw new Error(`${PREFIX}the sidecar has no manifestSha256: parse it with parseSidecarAsync from the ` +
        'manifest bytes or text (or pass options.manifestSha256)');
    }
    if (this.#manifestSha256 !== null && sha !== this.#manifestSha256) {
      throw new Error(`${PREFIX}this trace records sidecar ${this.#manifestSha256}, not ${sha}`);
    }
    const identity = identityOf(sidecar.manifest);
    this.#manifestSha256 = sha;
    this.#sidecarFormatVersion = sidecar.formatVersion;
    this.#identity = identity;
  }

  /** @param {number} capacity */
  #grow(capacity) {
    const n = this.#count;
    const positions = new Float64Array(3 * capacity);
    const leaf = new Int32Array(capacity);
    const lit = new Uint8Array(capacity);
    const cube = new Float32Array(18 * capacity);
    const prop = new Int32Array(capacity);
    prop.set(this.#prop.subarray(0, n));
    this.#prop = prop;
    positions.set(this.#positions.subarray(0, 3 * n));
    leaf.set(this.#leaf.subarray(0, n));
    lit.set(this.#lit.subarray(0, n));
    cube.set(this.#cube.subarray(0, 18 * n));
    this.#positions = positions;
    this.#leaf = leaf;
    this.#lit = lit;
    this.#cube = cube;
    if (this.#lighting) {
      const lights = new Int32Array(4 * capacity);
      const litCube = new Float32Array(18 * capacity);
      const styleSet = new Int32Array(capacity);
      lights.set(this.#lights.subarray(0, 4 * n));
      litCube.set(this.#litCube.subarray(0, 18 * n));
      styleSet.set(this.#styleSet.subarray(0, n));
      this.#lights = lights;
      this.#litCube = litCube;
      this.#styleSet = styleSet;
    }
    this.#capacity = capacity;
  }
}

/**
 * @typedef {object} SidecarIdentity What a trace 1.2 identifies its sidecar by, from the sidecar's manifest.
 * @property {string} bufferSha256 buffer.sha256: the sha256 hex of the uncompressed buffer (the arrays)
 * @property {string} sourceSha256 source.sha256: the sha256 hex of the BSP it was built from
 * @property {string} sourceFileName source.fileName
 * @property {'hdr' | 'ldr' | null} flavour lighting.flavour: the flavour built, null when unlit
 */

/**
 * The identity of a sidecar, from its parsed manifest.
 * @param {Record<string, any> | undefined} manifest
 * @returns {SidecarIdentity}
 */
function identityOf(manifest) {
  const bad = (/** @type {string} */ what) => new Error(`${PREFIX}the sidecar's manifest has no valid ${what}: ` +
    'a trace names its sidecar by buffer.sha256, source.sha256, source.fileName and lighting.flavour');
  const bufferSha256 = manifest?.buffer?.sha256;
  if (typeof bufferSha256 !== 'string' || !SHA256_HEX.test(bufferSha256)) throw bad('buffer.sha256');
  const sourceSha256 = manifest?.source?.sha256;
  if (typeof sourceSha256 !== 'string' || !SHA256_HEX.test(sourceSha256)) throw bad('source.sha256');
  const sourceFileName = manifest?.source?.fileName;
  if (typeof sourceFileName !== 'string' || sourceFileName.length < 1 || sourceFileName.length > MAX_FILE_NAME) {
    throw bad('source.fileName');
  }
  const flavour = manifest?.lighting?.flavour;
  if (flavour !== 'hdr' && flavour !== 'ldr' && flavour !== null) throw bad('lighting.flavour');
  return { bufferSha256, sourceSha256, sourceFileName, flavour };
}

/**
 * @param {Float64Array | Float32Array | Int32Array | Uint8Array} array
 * @param {number} length elements
 */
function bytesOf(array, length) {
  return new Uint8Array(array.buffer, array.byteOffset, length * array.BYTES_PER_ELEMENT);
}

/**
 * @typedef {object} Trace A decoded trace, with aligned typed arrays (copied out of the msgpack).
 * @property {string} format
 * @property {string} formatVersion
 * @property {string} manifestSha256
 * @property {string} sidecarFormatVersion
 * @property {string} [bufferSha256] (1.2) the sidecar manifest's buffer.sha256
 * @property {string} [sourceSha256] (1.2) its source.sha256
 * @property {string} [sourceFileName] (1.2) its source.fileName
 * @property {'hdr' | 'ldr' | null} [flavour] (1.2) its lighting.flavour
 * @property {number} count
 * @property {Float64Array} positions [count, 3]
 * @property {Int32Array} leaf
 * @property {Uint8Array} lit
 * @property {Float32Array} cube [count, 18]
 * @property {Int32Array} [lights] (1.1, lighting) [count, 4] local-light indices, -1 padded
 * @property {Float32Array} [litCube] (1.1, lighting) [count, 18] the folded cube
 * @property {Int32Array} [styleSet] (1.1, lighting) the styleValues row of each lookup, in [0, styleSetCount)
 * @property {Float64Array} [styleValues] (1.1, lighting) [styleSetCount, 64]
 * @property {number} [styleSetCount] (1.1, lighting)
 * @property {Int32Array} [prop] (static props) the prop each lookup lit, -1 for a plain lookup
 */

/**
 * Decodes a trace written by {@link LookupRecorder#toMsgpack} and checks its fields. msgpack bin fields are
 * usually not aligned, so each is copied before it is viewed.
 * @param {ArrayLike<number> | ArrayBuffer | Uint8Array} bytes
 * @returns {Trace}
 * @throws {Error} "decodeTrace: ..." for anything that is not a valid trace 1.x
 */
export function decodeTrace(bytes) {
  const t = /** @type {Record<string, any>} */ (decode(/** @type {any} */ (bytes)));
  const bad = (/** @type {string} */ msg) => new Error(`decodeTrace: ${msg}`);
  if (typeof t !== 'object' || t === null || t.format !== TRACE_FORMAT_NAME) throw bad('not a leafcube.trace');
  if (typeof t.formatVersion !== 'string' || !t.formatVersion.startsWith('1.')) {
    throw bad(`trace formatVersion ${JSON.stringify(t.formatVersion)} is not supported (1.x)`);
  }
  const n = t.count;
  if (!(Number.isSafeInteger(n) && n >= 0)) throw bad('count must be a non-negative integer');
  /**
   * @template {Float64ArrayConstructor | Int32ArrayConstructor | Uint8ArrayConstructor | Float32ArrayConstructor} C
   * @param {string} key
   * @param {C} Type
   * @param {number} length
   * @returns {InstanceType<C>}
   */
  const field = (key, Type, length) => {
    const raw = t[key];
    if (!(raw instanceof Uint8Array) || raw.byteLength !== length * Type.BYTES_PER_ELEMENT) {
      throw bad(`${key} must be bin of ${length * Type.BYTES_PER_ELEMENT} bytes`);
    }
    // new Uint8Array(raw) copies (raw.slice() would not for a Node Buffer) into a fresh, aligned buffer.
    return /** @type {InstanceType<C>} */ (new Type(new Uint8Array(raw).buffer));
  };
  /** @type {Trace} */
  const trace = {
    format: t.format,
    formatVersion: t.formatVersion,
    manifestSha256: t.manifestSha256,
    sidecarFormatVersion: t.sidecarFormatVersion,
    count: n,
    positions: field('positions', Float64Array, 3 * n),
    leaf: field('leaf', Int32Array, n),
    lit: field('lit', Uint8Array, n),
    cube: field('cube', Float32Array, 18 * n),
  };
  const identity = IDENTITY_KEYS.filter((key) => t[key] !== undefined);
  const minor = Number(t.formatVersion.slice(2));
  if (identity.length === 0 && minor >= 2) {
    throw bad(`trace ${t.formatVersion} needs the sidecar's identity: lacks ${IDENTITY_KEYS.join(', ')}`);
  }
  if (identity.length > 0) {
    if (identity.length !== IDENTITY_KEYS.length) {
      throw bad(`the identity fields come all together: has ${identity.join(', ')}, lacks ` +
        `${IDENTITY_KEYS.filter((key) => t[key] === undefined).join(', ')}`);
    }
    for (const key of ['bufferSha256', 'sourceSha256']) {
      if (typeof t[key] !== 'string' || !SHA256_HEX.test(t[key])) throw bad(`${key} must be 64 lower-case hex digits`);
    }
    if (typeof t.sourceFileName !== 'string' || t.sourceFileName.length < 1 || t.sourceFileName.length > MAX_FILE_NAME) {
      throw bad(`sourceFileName must be a string of 1 to ${MAX_FILE_NAME} characters`);
    }
    if (t.flavour !== 'hdr' && t.flavour !== 'ldr' && t.flavour !== null) throw bad("flavour must be 'hdr', 'ldr' or null");
    trace.bufferSha256 = t.bufferSha256;
    trace.sourceSha256 = t.sourceSha256;
    trace.sourceFileName = t.sourceFileName;
    trace.flavour = t.flavour;
  }
  const present = LIGHTING_KEYS.filter((key) => t[key] !== undefined);
  if (present.length > 0) {
    if (present.length !== LIGHTING_KEYS.length) {
      throw bad(`the lighting fields come all together: has ${present.join(', ')}, lacks ` +
        `${LIGHTING_KEYS.filter((key) => t[key] === undefined).join(', ')}`);
    }
    const q = t.styleSetCount;
    if (!(Number.isSafeInteger(q) && q >= 0)) throw bad('styleSetCount must be a non-negative integer');
    trace.lights = field('lights', Int32Array, 4 * n);
    trace.litCube = field('litCube', Float32Array, 18 * n);
    trace.styleSet = field('styleSet', Int32Array, n);
    trace.styleValues = field('styleValues', Float64Array, 64 * q);
    trace.styleSetCount = q;
    for (let i = 0; i < n; i++) {
      if (!(trace.styleSet[i] >= 0 && trace.styleSet[i] < q)) {
        throw bad(`styleSet[${i}] is ${trace.styleSet[i]}, outside [0, ${q})`);
      }
    }
    for (let i = 0; i < 4 * n; i++) {
      if (trace.lights[i] < -1) throw bad(`lights[${i}] is ${trace.lights[i]}, below -1`);
    }
    if (!trace.styleValues.every(Number.isFinite)) throw bad('styleValues must be finite');
  }
  if (t.prop !== undefined) {
    trace.prop = field('prop', Int32Array, n);
    for (let i = 0; i < n; i++) if (trace.prop[i] < -1) throw bad(`prop[${i}] is ${trace.prop[i]}, below -1`);
  }
  return trace;
}
