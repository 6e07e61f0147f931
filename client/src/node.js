/**
 * Node only: load a sidecar from a folder on disk (`leafcube-client/node`).
 *
 * {@link loadSidecar} reads manifest.json (at most {@link MAX_MANIFEST_BYTES} bytes), checks it with
 * {@link parseLayout} (format and version first, then the whole layout, `maxByteLength` among it) before it opens
 * the buffer, reads exactly the buffer's `storedByteLength` bytes (a file of any other size is refused before it is
 * read), and parses them with {@link parseSidecarAsync}. It imports `node:fs`: browser code uses
 * `AmbientSidecarLoader` (leafcube-client) or `parseSidecarAsync` (leafcube-client/core) on fetched bytes.
 *
 * @module leafcube-client/node
 */

/// <reference types="node" />

import { open } from 'node:fs/promises';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

import { checkPlatform, checkZstdDecoder } from './buffer.js';
import { parseSidecarAsync } from './core.js';
import { SidecarError, withUrl } from './errors.js';
import { MAX_MANIFEST_BYTES, isPlainFileName, parseLayout } from './manifest.js';

const MANIFEST_NAME = 'manifest.json';

/**
 * The error to report: a {@link SidecarError} with the path of the file it is about (not an option or platform
 * error, which is about no file; an error that has a path already is kept as it is).
 * @param {unknown} error
 * @param {string} file
 * @returns {unknown}
 */
function aboutFile(error, file) {
  if (!(error instanceof SidecarError) || error.code === 'option' || error.code === 'platform') return error;
  return withUrl(error, file);
}

/**
 * A refusal of a file the file system would not give, in a few words ("no such file", ...).
 * @param {import('./errors.js').SidecarErrorCode} code
 * @param {string} file
 * @param {unknown} error what the file system threw (the cause)
 * @param {string} missing said after "no such file"
 * @returns {SidecarError}
 */
function fsError(code, file, error, missing) {
  const reasons = /** @type {Record<string, string>} */ ({
    ENOENT: `no such file${missing}`,
    EISDIR: 'is a folder, not a file',
    EACCES: 'permission denied',
    EPERM: 'permission denied',
    ENOTDIR: 'a part of the path is not a folder',
    ELOOP: 'too many symbolic links',
  });
  const errno = /** @type {{ code?: unknown }} */ (error)?.code;
  const reason = (typeof errno === 'string' ? reasons[errno] : undefined) ??
    (error instanceof Error ? error.message : String(error));
  return new SidecarError(code, reason, { url: file, cause: error });
}

/**
 * Reads a regular file of a known size limit: the exact `size` bytes when `size` is given (a file of another size
 * is refused before anything is read), else the whole file when it is at most `maxBytes`.
 * @param {string} file
 * @param {import('./errors.js').SidecarErrorCode} code the SidecarError code of a refusal
 * @param {{ size?: number, maxBytes?: number, what: string, missing: string }} limits `what` names the file in
 *   messages; `missing` is said after "no such file"
 * @returns {Promise<Uint8Array>} a fresh array (byteOffset 0, so every array of the buffer is aligned)
 */
async function readFileChecked(file, code, limits) {
  /** @type {import('node:fs/promises').FileHandle} */
  let handle;
  try {
    handle = await open(file, 'r');
  } catch (e) {
    throw fsError(code, file, e, limits.missing);
  }
  try {
    const info = await handle.stat();
    if (!info.isFile()) throw new SidecarError(code, 'not a regular file', { url: file });
    if (limits.size !== undefined && info.size !== limits.size) {
      throw new SidecarError(code, `the stored buffer is ${info.size} bytes, the manifest declares storedByteLength ${limits.size}`,
        { url: file });
    }
    if (limits.maxBytes !== undefined && info.size > limits.maxBytes) {
      throw new SidecarError(code, `${limits.what} is over ${limits.maxBytes} bytes (${info.size}): not a leafcube manifest`,
        { url: file });
    }
    const bytes = new Uint8Array(info.size);
    let filled = 0;
    while (filled < bytes.byteLength) {
      const { bytesRead } = await handle.read(bytes, filled, bytes.byteLength - filled, filled);
      if (bytesRead === 0) break;
      filled += bytesRead;
    }
    if (filled !== bytes.byteLength) {
      throw new SidecarError(code, `${limits.what} shrank while it was read (${filled} of ${bytes.byteLength} bytes)`, { url: file });
    }
    return bytes;
  } catch (e) {
    if (e instanceof SidecarError) throw e;
    throw fsError(code, file, e, limits.missing);
  } finally {
    await handle.close();
  }
}

/**
 * Loads a sidecar from a folder on disk: `dir/manifest.json` and the buffer file it names (arrays.bin or
 * arrays.bin.zst) beside it.
 *
 * manifest.json is read when it is at most {@link MAX_MANIFEST_BYTES} bytes and checked ({@link parseLayout}, with
 * `options.maxByteLength`) before the buffer is opened; the buffer file must be exactly the manifest's
 * `buffer.storedByteLength` bytes (checked before it is read), then it is parsed with {@link parseSidecarAsync}
 * (its options: `verifySha256`, `zstdDecoder`, `maxByteLength`, ...). `manifestSha256` is the sha256 of
 * manifest.json's bytes.
 *
 * Every refusal is a {@link SidecarError} naming the file it is about (`error.url` is its path; the message reads
 * "AmbientSidecar: PATH: reason"): a manifest.json missing or unreadable is code `'manifest'`, a buffer file missing,
 * unreadable or of another size `'buffer'`, and the rest as the core refuses them.
 *
 * @param {string | URL} dir the sidecar folder (a path or a file: URL), or its manifest.json (any path ending in
 *   ".json")
 * @param {import('./core.js').ParseOptions} [options] as {@link parseSidecarAsync}'s
 * @returns {Promise<import('./lookup.js').AmbientSidecar>}
 * @throws {SidecarError} (rejects with) "AmbientSidecar: PATH: ..." for anything refused
 * @example
 * import { loadSidecar } from 'leafcube-client/node';
 *
 * const sidecar = await loadSidecar('build/sidecars/itemtest', { verifySha256: true });
 * const cube = new Float32Array(18);
 * sidecar.sampleAmbientCube(0, 0, 64, cube);
 */
export async function loadSidecar(dir, options = {}) {
  checkPlatform();
  if (options === null || typeof options !== 'object') {
    throw new SidecarError('option', `options must be an object, got ${options === null ? 'null' : typeof options}`);
  }
  checkZstdDecoder(options.zstdDecoder);
  let path;
  if (dir instanceof URL || (typeof dir === 'string' && /^file:/i.test(dir))) {
    try {
      path = fileURLToPath(dir);
    } catch (e) {
      throw new SidecarError('option', `${String(dir)} is not a file: URL of a folder (${e instanceof Error ? e.message : e})`, { cause: e });
    }
  } else if (typeof dir === 'string' && /^[a-z][a-z0-9+.-]*:\/\//i.test(dir)) {
    throw new SidecarError('option', `${dir} is a URL: loadSidecar reads a folder on disk (a path or a file: URL); ` +
      'fetch other URLs with AmbientSidecarLoader, or parseSidecarAsync on the fetched bytes');
  } else if (typeof dir === 'string' && dir !== '') {
    path = dir;
  } else {
    throw new SidecarError('option', `the sidecar folder must be a path or a file: URL, got ${dir === '' ? 'an empty string' : typeof dir}`);
  }
  const manifestPath = /\.json$/i.test(path) ? path : join(path, MANIFEST_NAME);

  const manifestBytes = await readFileChecked(manifestPath, 'manifest', {
    maxBytes: MAX_MANIFEST_BYTES,
    what: MANIFEST_NAME,
    missing: ': not a sidecar folder (`leafcube build MAP.bsp -o DIR` makes one)',
  });
  /** @type {import('./manifest.js').SidecarLayout} */
  let layout;
  try {
    layout = parseLayout(manifestBytes, options);
    // parseLayout refused any other uri; the path is made of it here, so say the rule where it is used.
    if (!isPlainFileName(layout.uri)) throw new SidecarError('manifest', `buffer.uri ${JSON.stringify(layout.uri)} is not a plain file name`);
  } catch (e) {
    throw aboutFile(e, manifestPath);
  }

  const bufferPath = join(dirname(manifestPath), layout.uri);
  const stored = await readFileChecked(bufferPath, 'buffer', {
    size: layout.storedByteLength,
    what: layout.uri,
    missing: ` (the buffer file manifest.json names)`,
  });
  try {
    return await parseSidecarAsync(layout, stored, options);
  } catch (e) {
    throw aboutFile(e, bufferPath);
  }
}
