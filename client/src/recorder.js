/**
 * Recording lookups for verification: each lookup's position, leaf, lit flag and cube, kept in growable typed
 * arrays and written as a msgpack "leafcube.trace" that the Python side can compare against its own lookups.
 *
 * Trace format 1.0, a msgpack map:
 * ```
 * { "format": "leafcube.trace", "formatVersion": "1.0", "manifestSha256": hex, "sidecarFormatVersion": "1.0",
 *   "count": N, "positions": bin(float64 LE, N*3), "leaf": bin(int32 LE, N), "lit": bin(uint8, N),
 *   "cube": bin(float32 LE, N*18) }
 * ```
 *
 * @module leafcube-client/recorder
 */

import { encode, decode } from '@msgpack/msgpack';

/** The `format` string of a trace. */
export const TRACE_FORMAT_NAME = 'leafcube.trace';
/** The trace format version written. */
export const TRACE_FORMAT_VERSION = '1.0';

const PREFIX = 'LookupRecorder: ';
const INITIAL_CAPACITY = 64;

/**
 * @typedef {import('./core.js').AmbientSidecar} AmbientSidecar
 */

/**
 * Records lookups against one sidecar (identified by its manifestSha256). The hot path allocates only when the
 * arrays grow (capacity doubles, so appends are amortised O(1)).
 *
 * @example
 * const recorder = new LookupRecorder();
 * for (const [x, y, z] of points) recorder.record(sidecar, x, y, z);
 * await fs.writeFile('trace.msgpack', recorder.toMsgpack());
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

  /**
   * @param {AmbientSidecar} [sidecar] binds the recorder to this sidecar now (otherwise the first record does)
   * @param {{ initialCapacity?: number }} [options]
   */
  constructor(sidecar, options = {}) {
    const capacity = options.initialCapacity ?? INITIAL_CAPACITY;
    if (!(Number.isSafeInteger(capacity) && capacity >= 1)) {
      throw new RangeError(`${PREFIX}initialCapacity must be a positive integer, got ${capacity}`);
    }
    this.#grow(capacity);
    if (sidecar !== undefined) this.#bind(sidecar);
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

  /**
   * Looks a point up in `sidecar` and records it.
   * @param {AmbientSidecar} sidecar must be the same sidecar (same manifestSha256) for every record
   * @param {number} x Source units
   * @param {number} y
   * @param {number} z
   * @returns {boolean} whether the point is lit
   * @throws {Error} "LookupRecorder: ..." when the sidecar has no manifestSha256 or differs from earlier records
   */
  record(sidecar, x, y, z) {
    if (this.#manifestSha256 === null || sidecar.manifestSha256 !== this.#manifestSha256) this.#bind(sidecar);
    const i = this.#count;
    if (i === this.#capacity) this.#grow(2 * this.#capacity);
    const leaf = sidecar.findLeaf(x, y, z);
    const lit = sidecar.sampleAmbientCubeInLeaf(leaf, x, y, z, this.#cube, 18 * i);
    this.#positions[3 * i] = x;
    this.#positions[3 * i + 1] = y;
    this.#positions[3 * i + 2] = z;
    this.#leaf[i] = leaf;
    this.#lit[i] = lit ? 1 : 0;
    this.#count = i + 1;
    return lit;
  }

  /** Forgets every record (keeps the capacity and the sidecar binding). */
  clear() {
    this.#count = 0;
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
    return encode({
      format: TRACE_FORMAT_NAME,
      formatVersion: TRACE_FORMAT_VERSION,
      manifestSha256: this.#manifestSha256,
      sidecarFormatVersion: this.#sidecarFormatVersion,
      count: n,
      positions: bytesOf(this.#positions, 3 * n),
      leaf: bytesOf(this.#leaf, n),
      lit: bytesOf(this.#lit, n),
      cube: bytesOf(this.#cube, 18 * n),
    });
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
    this.#manifestSha256 = sha;
    this.#sidecarFormatVersion = sidecar.formatVersion;
  }

  /** @param {number} capacity */
  #grow(capacity) {
    const n = this.#count;
    const positions = new Float64Array(3 * capacity);
    const leaf = new Int32Array(capacity);
    const lit = new Uint8Array(capacity);
    const cube = new Float32Array(18 * capacity);
    positions.set(this.#positions.subarray(0, 3 * n));
    leaf.set(this.#leaf.subarray(0, n));
    lit.set(this.#lit.subarray(0, n));
    cube.set(this.#cube.subarray(0, 18 * n));
    this.#positions = positions;
    this.#leaf = leaf;
    this.#lit = lit;
    this.#cube = cube;
    this.#capacity = capacity;
  }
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
 * @property {number} count
 * @property {Float64Array} positions [count, 3]
 * @property {Int32Array} leaf
 * @property {Uint8Array} lit
 * @property {Float32Array} cube [count, 18]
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
  return {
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
}
