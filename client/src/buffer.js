//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, Chrome 136+: every function here is compiled when the module loads, not on its
// first call; a first answer calls most of them once, cold, and compiling them lazily was a large part of it.)
/**
 * The sidecar's buffer: the stored bytes checked against the layout, the zstd frame header checked and the frame
 * inflated (by fzstd, or by a decoder the caller injects), the result placed at a 16-byte-aligned offset, and the
 * sha256 sums verified through WebCrypto.
 *
 * @module leafcube-client/buffer
 */

import { Decompress } from 'fzstd';

import { describeValue, fail, SidecarError } from './errors.js';

/** No zstd frame inflates more than this (a 128 KiB block takes at least 4 bytes, as an RLE block). */
export const ZSTD_MAX_RATIO = 32768;

const SHA256_HEX = /^[0-9a-f]{64}$/;

const PLATFORM_IS_LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

/**
 * @typedef {(stored: Uint8Array, byteLength: number) => Uint8Array | Promise<Uint8Array>} ZstdDecoder
 * Decodes one zstd frame (`stored`, the whole stored file, its header already checked: it declares exactly
 * `byteLength` bytes of content, needs no dictionary and asks for a sane window) into exactly `byteLength` bytes.
 * Whatever it returns is checked again: anything but exactly `byteLength` bytes is refused.
 */

/**
 * Throws a 'platform' {@link SidecarError} on a big-endian platform: the sidecar views would read wrong values.
 */
export function checkPlatform() {
  if (!PLATFORM_IS_LITTLE_ENDIAN) fail('platform', 'this platform is big-endian; sidecar views need a little-endian platform');
}

/**
 * A plain Uint8Array view of some bytes (even of a subclass such as Node's Buffer, whose slice() does not copy).
 * @param {ArrayBuffer | ArrayBufferView} data
 * @returns {Uint8Array}
 */
export function toUint8Array(data) {
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  if (ArrayBuffer.isView(data)) return new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  return fail('buffer', `the buffer must be an ArrayBuffer or a typed array of the stored arrays file, got ${describeValue(data)}`);
}

/**
 * Whether `value` is a Promise-like (what {@link materialise} returns for an asynchronous decoder).
 * @param {unknown} value
 * @returns {value is PromiseLike<any>}
 */
export function isThenable(value) {
  return typeof value === 'object' && value !== null && typeof (/** @type {any} */ (value).then) === 'function';
}

/**
 * Reads the frame content size from a zstd frame header, and checks that the frame needs no dictionary and
 * that its window is not absurdly larger than the declared content (a cheap guard against memory bombs).
 * @param {Uint8Array} bytes
 * @param {number} byteLength the declared uncompressed length
 * @throws {SidecarError} 'zstd'
 */
export function checkZstdHeader(bytes, byteLength) {
  if (bytes.length < 6) fail('zstd', `the zstd buffer is only ${bytes.length} bytes long`);
  const magic = (bytes[0] | (bytes[1] << 8) | (bytes[2] << 16) | (bytes[3] << 24)) >>> 0;
  if (magic !== 0xfd2fb528) {
    fail('zstd', `the buffer is declared zstd but does not start with a zstd frame (magic 0x${magic.toString(16)}, ` +
      'expected 0xfd2fb528)');
  }
  const descriptor = bytes[4];
  const fcsFlag = descriptor >> 6;
  const singleSegment = (descriptor >> 5) & 1;
  const dictFlag = descriptor & 3;
  if (descriptor & 8) fail('zstd', 'the zstd frame header has its reserved bit set');
  if (dictFlag !== 0) fail('zstd', 'the zstd frame needs a dictionary');
  if (fcsFlag === 0 && !singleSegment) fail('zstd', 'the zstd frame header does not record the content size');
  let pos = 5;
  let windowSize = 0;
  if (!singleSegment) {
    const wd = bytes[pos++];
    const base = 2 ** (10 + (wd >> 3));
    windowSize = base + (base / 8) * (wd & 7);
  }
  const fcsBytes = fcsFlag === 0 ? 1 : 2 ** fcsFlag;
  if (bytes.length < pos + fcsBytes) fail('zstd', 'the zstd frame header is truncated');
  let contentSize = 0;
  for (let i = fcsBytes - 1; i >= 0; i--) contentSize = contentSize * 256 + bytes[pos + i];
  if (fcsBytes === 2) contentSize += 256;
  if (contentSize !== byteLength) {
    fail('zstd', `the zstd frame holds ${contentSize} bytes, the manifest declares buffer.byteLength ${byteLength}`);
  }
  if (windowSize > Math.max(2 * byteLength, 1 << 20)) {
    fail('zstd', `the zstd frame asks for a ${windowSize}-byte window for ${byteLength} bytes of content`);
  }
}

/**
 * The default {@link ZstdDecoder}: fzstd (pure JavaScript, synchronous, so {@link parseSidecar} can use it), streaming
 * into one buffer of exactly `byteLength` bytes and stopping as soon as the frame would inflate beyond it.
 * @type {ZstdDecoder}
 */
export function fzstdDecoder(stored, byteLength) {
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
    if (overflow) fail('zstd', `the zstd frame inflates beyond the declared buffer.byteLength ${byteLength}`);
    throw e;
  }
  return written === byteLength ? out : out.subarray(0, written);
}

/**
 * Whether this platform's `DecompressionStream` decodes zstd (`new DecompressionStream('zstd')` does not throw).
 * @returns {boolean}
 */
export function isDecompressionStreamZstdSupported() {
  if (typeof globalThis.DecompressionStream !== 'function') return false;
  try {
    new globalThis.DecompressionStream(/** @type {any} */ ('zstd'));
    return true;
  } catch {
    return false;
  }
}

/**
 * A {@link ZstdDecoder} that uses the platform's native `DecompressionStream('zstd')` (asynchronous: for
 * {@link parseSidecarAsync} and the loader). It reads the output as it comes into one buffer of exactly
 * `byteLength` bytes and cancels the stream as soon as the frame would inflate beyond it.
 * @returns {ZstdDecoder}
 * @throws {SidecarError} 'platform' where `DecompressionStream` does not support zstd
 * @example
 * const loader = new AmbientSidecarLoader();
 * if (isDecompressionStreamZstdSupported()) loader.setZstdDecoder(createDecompressionStreamZstdDecoder());
 */
export function createDecompressionStreamZstdDecoder() {
  if (!isDecompressionStreamZstdSupported()) {
    fail('platform', typeof globalThis.DecompressionStream !== 'function'
      ? 'this platform has no DecompressionStream: use the default (fzstd) zstd decoder'
      : "this platform's DecompressionStream does not support 'zstd': use the default (fzstd) zstd decoder");
  }
  return async function decompressionStreamDecoder(stored, byteLength) {
    const stream = new globalThis.DecompressionStream(/** @type {any} */ ('zstd'));
    const writer = stream.writable.getWriter();
    const reader = stream.readable.getReader();
    // Shared memory cannot be handed to a stream: write a copy.
    const input = typeof SharedArrayBuffer !== 'undefined' && stored.buffer instanceof SharedArrayBuffer
      ? new Uint8Array(stored) : stored;
    // Errors of the input side also error the output side, where they are reported.
    writer.write(/** @type {Uint8Array<ArrayBuffer>} */ (input)).then(() => writer.close()).catch(() => {});
    const out = new Uint8Array(byteLength);
    let written = 0;
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      if (value.length > byteLength - written) {
        reader.cancel().catch(() => {});
        fail('zstd', `the zstd frame inflates beyond the declared buffer.byteLength ${byteLength}`);
      }
      out.set(value, written);
      written += value.length;
    }
    return written === byteLength ? out : out.subarray(0, written);
  };
}

/**
 * Checks `options.zstdDecoder`: undefined or null for the default ({@link fzstdDecoder}), or a function.
 * @param {unknown} decoder
 * @returns {ZstdDecoder}
 * @throws {SidecarError} 'option'
 */
export function checkZstdDecoder(decoder) {
  if (decoder === undefined || decoder === null) return fzstdDecoder;
  if (typeof decoder !== 'function') {
    fail('option', `zstdDecoder must be a function (stored, byteLength) => Uint8Array | Promise<Uint8Array>, got ${describeValue(decoder)}`);
  }
  return /** @type {ZstdDecoder} */ (decoder);
}

/**
 * Checks what a decoder gave: exactly `byteLength` bytes, at a byteOffset that is a multiple of `alignment`
 * (copied when not).
 * @param {unknown} result
 * @param {number} byteLength
 * @param {number} alignment
 * @returns {Uint8Array}
 */
function checkInflated(result, byteLength, alignment) {
  if (!(result instanceof ArrayBuffer || ArrayBuffer.isView(result))) {
    fail('zstd', `the zstd decoder returned ${describeValue(result)}, not a Uint8Array`);
  }
  const bytes = toUint8Array(/** @type {ArrayBuffer | ArrayBufferView} */ (result));
  if (bytes.byteLength !== byteLength) {
    fail('zstd', `the zstd frame inflated to ${bytes.byteLength} bytes, ` +
      `${bytes.byteLength > byteLength ? 'beyond' : 'short of'} the declared buffer.byteLength ${byteLength}`);
  }
  return bytes.byteOffset % alignment === 0 ? bytes : new Uint8Array(bytes);
}

/**
 * @param {unknown} e
 * @returns {never}
 */
function decodingFailed(e) {
  if (e instanceof SidecarError) throw e;
  return fail('zstd', `zstd decoding failed: ${e instanceof Error ? e.message : String(e)}`, e);
}

/**
 * Checks the frame header, then decodes with `decoder` and checks its output (exactly `byteLength` bytes).
 * Synchronous when the decoder is.
 * @param {Uint8Array} stored
 * @param {number} byteLength
 * @param {ZstdDecoder} decoder
 * @param {number} alignment
 * @returns {Uint8Array | Promise<Uint8Array>}
 */
export function inflateZstd(stored, byteLength, decoder, alignment) {
  checkZstdHeader(stored, byteLength);
  let result;
  try {
    result = decoder(stored, byteLength);
  } catch (e) {
    decodingFailed(e);
  }
  if (isThenable(result)) {
    return Promise.resolve(result).then((r) => checkInflated(r, byteLength, alignment), decodingFailed);
  }
  return checkInflated(result, byteLength, alignment);
}

/**
 * Checks the stored length and returns the uncompressed buffer as bytes whose byteOffset is a multiple of the
 * layout's alignment (a view of the caller's bytes when possible, otherwise a copy). Synchronous unless the
 * decoder of a zstd buffer is asynchronous.
 * @param {import('./manifest.js').SidecarLayout} layout
 * @param {Uint8Array} stored the arrays file as stored
 * @param {ZstdDecoder} [decoder]
 * @returns {Uint8Array | Promise<Uint8Array>}
 */
export function materialise(layout, stored, decoder = fzstdDecoder) {
  if (stored.byteLength !== layout.storedByteLength) {
    fail('buffer', `the stored buffer is ${stored.byteLength} bytes, the manifest declares storedByteLength ` +
      `${layout.storedByteLength}`);
  }
  if (layout.compression === 'zstd') return inflateZstd(stored, layout.byteLength, decoder, layout.alignment);
  return stored.byteOffset % layout.alignment === 0 ? stored : new Uint8Array(stored);
}

/**
 * The lower-case hex sha256 of some bytes, through WebCrypto.
 * @param {ArrayBuffer | ArrayBufferView} data
 * @returns {Promise<string>}
 * @throws {SidecarError} 'platform' where `crypto.subtle` is unavailable
 */
export async function sha256Hex(data) {
  const subtle = globalThis.crypto?.subtle;
  if (!subtle) {
    fail('platform', 'crypto.subtle is unavailable (browsers provide it only in secure contexts: https or localhost)');
  }
  let bytes = toUint8Array(data);
  // WebCrypto refuses views of shared memory: hash a copy.
  if (typeof SharedArrayBuffer !== 'undefined' && bytes.buffer instanceof SharedArrayBuffer) bytes = new Uint8Array(bytes);
  const digest = new Uint8Array(await subtle.digest('SHA-256', /** @type {Uint8Array<ArrayBuffer>} */ (bytes)));
  let hex = '';
  for (const byte of digest) hex += byte.toString(16).padStart(2, '0');
  return hex;
}

/** @type {WeakMap<object, Promise<string>>} the manifest hash of each layout, once started */
const MANIFEST_HASHES = new WeakMap();

/**
 * The sha256 hex of a checked layout's manifest bytes (its `manifestSha256`), started on the first call for that
 * layout and shared by every later one: the loader starts it as soon as the manifest is checked, and
 * parseSidecarAsync before the buffer's decode and index checks, so the digest (WebCrypto, off the main thread)
 * runs beside them instead of after. A failure is reported to whoever awaits it (never as an unhandled rejection).
 * @param {import('./manifest.js').SidecarLayout} layout
 * @returns {Promise<string> | null} null when the layout has no manifest bytes (made from an object) or there is
 *   no WebCrypto (a page on a plain-http host)
 */
export function manifestSha256Of(layout) {
  if (layout.manifestBytes === null || !globalThis.crypto?.subtle) return null;
  let hash = MANIFEST_HASHES.get(layout);
  if (hash === undefined) {
    hash = sha256Hex(layout.manifestBytes);
    hash.catch(() => {});
    MANIFEST_HASHES.set(layout, hash);
  }
  return hash;
}

/**
 * Verifies `buffer.storedSha256`, `buffer.sha256` and every array's sha256 of the layout.
 * @param {import('./manifest.js').SidecarLayout} layout
 * @param {Uint8Array} stored
 * @param {Uint8Array} data the uncompressed buffer
 * @throws {SidecarError} 'sha256'
 */
export async function verifyHashes(layout, stored, data) {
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
    if (expected === undefined) fail('sha256', `verifySha256 was asked for but the manifest has no ${what}`);
    const actual = await sha256Hex(bytes);
    if (actual !== expected) fail('sha256', `${what} mismatch: the data hashes to ${actual}, the manifest says ${expected}`);
  }
}

/**
 * Whether a value is 64 lower-case hex digits.
 * @param {unknown} value
 * @returns {boolean}
 */
export function isSha256Hex(value) {
  return typeof value === 'string' && SHA256_HEX.test(value);
}

/**
 * Checks `options.manifestSha256`: undefined or null (unknown), or 64 lower-case hex digits.
 * @param {unknown} value
 * @returns {string | null}
 * @throws {SidecarError} 'option'
 */
export function checkManifestSha256(value) {
  if (value === undefined || value === null) return null;
  if (!isSha256Hex(value)) {
    fail('option', `options.manifestSha256 must be 64 lower-case hex digits, got ${describeValue(value)}`);
  }
  return /** @type {string} */ (value);
}
