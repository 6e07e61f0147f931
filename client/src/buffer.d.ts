/**
 * The sidecar's buffer: the stored bytes checked against the layout, the zstd frame header checked and the frame
 * inflated (fzstd, or an injected decoder), 16-byte alignment, sha256 through WebCrypto.
 * @module leafcube-client/buffer
 */

import type { SidecarLayout } from './manifest.js';

/** No zstd frame inflates more than this many times its size (32768). */
export declare const ZSTD_MAX_RATIO: number;

/** The arrays file exactly as stored (arrays.bin or arrays.bin.zst). */
export type BufferInput = ArrayBuffer | ArrayBufferView;

/**
 * Decodes one zstd frame (the whole stored file; its header already checked: exactly `byteLength` bytes of
 * content, no dictionary, a sane window) into exactly `byteLength` bytes. Its output is checked again: anything but
 * exactly `byteLength` bytes is refused ('zstd'). An ArrayBuffer or any view is accepted; an unaligned one is copied.
 */
export type ZstdDecoder = (stored: Uint8Array, byteLength: number) => Uint8Array | Promise<Uint8Array>;

/** Throws a 'platform' SidecarError on a big-endian platform. */
export declare function checkPlatform(): void;

/** A plain Uint8Array view of some bytes (also of a Node Buffer); a 'buffer' SidecarError for anything else. */
export declare function toUint8Array(data: ArrayBuffer | ArrayBufferView): Uint8Array;

/** Whether a value is Promise-like. */
export declare function isThenable(value: unknown): value is PromiseLike<any>;

/**
 * Checks a zstd frame header: the magic, no reserved bit, no dictionary, a content size equal to `byteLength`, a
 * window at most max(2 byteLength, 1 MiB). Throws a 'zstd' SidecarError.
 */
export declare function checkZstdHeader(bytes: Uint8Array, byteLength: number): void;

/** The default ZstdDecoder: fzstd (synchronous), into one buffer of exactly `byteLength` bytes. */
export declare function fzstdDecoder(stored: Uint8Array, byteLength: number): Uint8Array;

/** Whether `new DecompressionStream('zstd')` works here. */
export declare function isDecompressionStreamZstdSupported(): boolean;

/**
 * A ZstdDecoder using the platform's `DecompressionStream('zstd')` (asynchronous: parseSidecarAsync and the
 * loader), stopping as soon as the output would pass `byteLength`.
 * @throws SidecarError 'platform' where DecompressionStream does not support zstd
 */
export declare function createDecompressionStreamZstdDecoder(): ZstdDecoder;

/** `options.zstdDecoder` checked: the default (fzstdDecoder) for undefined or null; an 'option' error if not a function. */
export declare function checkZstdDecoder(decoder: unknown): ZstdDecoder;

/** Checks the frame header, decodes with `decoder`, checks the output; synchronous when the decoder is. */
export declare function inflateZstd(
  stored: Uint8Array,
  byteLength: number,
  decoder: ZstdDecoder,
  alignment: number,
): Uint8Array | Promise<Uint8Array>;

/**
 * Checks the stored length and returns the uncompressed buffer at an aligned byteOffset (a view when possible, else
 * a copy); synchronous unless the decoder of a zstd buffer is asynchronous.
 */
export declare function materialise(
  layout: SidecarLayout,
  stored: Uint8Array,
  decoder?: ZstdDecoder,
): Uint8Array | Promise<Uint8Array>;

/** The lower-case hex sha256 of some bytes, through WebCrypto (`crypto.subtle`); 'platform' error without it. */
export declare function sha256Hex(data: ArrayBuffer | ArrayBufferView): Promise<string>;

/**
 * The sha256 hex of a checked layout's manifest bytes, started once per layout and shared (so that it runs beside
 * the buffer's decode and index checks); null without manifest bytes or WebCrypto.
 */
export declare function manifestSha256Of(layout: SidecarLayout): Promise<string> | null;
/** Verifies buffer.storedSha256, buffer.sha256 and every array's sha256 of the layout ('sha256' errors). */
export declare function verifyHashes(layout: SidecarLayout, stored: Uint8Array, data: Uint8Array): Promise<void>;

/** Whether a value is 64 lower-case hex digits. */
export declare function isSha256Hex(value: unknown): boolean;

/** `options.manifestSha256` checked: null when absent, else 64 lower-case hex digits ('option' error otherwise). */
export declare function checkManifestSha256(value: unknown): string | null;
