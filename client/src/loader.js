//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, Chrome 136+: every function here is compiled when the module loads, not on its
// first call; a first answer calls most of them once, cold, and compiling them lazily was a large part of it.)
/**
 * A three.js loader for leafcube sidecars.
 *
 * @module leafcube-client/loader
 */

import { FileLoader, Loader, LoaderUtils } from 'three';
import { checkZstdDecoder, manifestSha256Of } from './buffer.js';
import { parseSidecarAsync } from './core.js';
import { SidecarError, withUrl } from './errors.js';
import { isPlainFileName, parseLayout } from './manifest.js';

const PREFIX = 'AmbientSidecarLoader: ';
const MANIFEST_NAME = 'manifest.json';

/**
 * The error to report: a {@link SidecarError} as it is, with the URL of the file it is about (not for an option
 * or platform error, which is about no file); anything else (a network error, a bug) wrapped once in an Error
 * "AmbientSidecarLoader: [context: ]message" whose cause is the original.
 * @param {unknown} error
 * @param {string | null} url
 * @param {string} [context]
 * @returns {Error}
 */
function loaderError(error, url, context) {
  if (error instanceof SidecarError) {
    return url === null || error.code === 'option' || error.code === 'platform' ? error : withUrl(error, url);
  }
  if (error instanceof Error && error.message.startsWith(PREFIX)) return error;
  const message = error instanceof Error ? error.message : String(error);
  const full = PREFIX + (context ? `${context}: ` : '') + message;
  return error instanceof Error ? new Error(full, { cause: error }) : new Error(full);
}

/**
 * Loads a leafcube sidecar (a directory holding manifest.json and arrays.bin or arrays.bin.zst) into an
 * {@link AmbientSidecar}.
 *
 * Both files are fetched with {@link FileLoader} as ArrayBuffers (the manifest too, so that
 * `sidecar.manifestSha256` hashes its exact bytes). The manifest is checked (format and version first) before
 * the buffer is fetched, once: the buffer is then parsed from the checked layout (parseLayout) without checking
 * the manifest again; `onProgress` reports the buffer's download. The loading manager sees one item (the
 * manifest URL) for the whole sidecar, plus FileLoader's own items for the two files, as three's loaders do.
 * The manager's URL modifier applies to both files; the buffer is looked for beside the manifest, or in
 * `resourcePath` when set.
 *
 * A sidecar refused is reported as the {@link SidecarError} the core threw, with the URL of the file it is about
 * (`error.url`; the message reads "AmbientSidecar: URL: reason", one prefix); a file that could not be fetched
 * (or any other failure) as an Error "AmbientSidecarLoader: ..." whose cause is the original error.
 *
 * @example
 * import { AmbientSidecarLoader } from 'leafcube-client';
 *
 * const sidecar = await new AmbientSidecarLoader().loadAsync('maps/mp_lobby_tf2.sidecar/');
 * const cube = new Float32Array(18);
 * const p = threeToSourcePosition(obj.position.x, obj.position.y, obj.position.z, { x: 0, y: 0, z: 0 }, scale);
 * if (sidecar.sampleAmbientCube(p.x, p.y, p.z, cube)) cubeToThreeFaceOrder(cube, threeCube);
 */
export class AmbientSidecarLoader extends Loader {
  /**
   * @param {import('three').LoadingManager} [manager]
   */
  constructor(manager) {
    super(manager);
    /** Verify every sha256 in the manifest (needs WebCrypto: https or localhost in browsers). */
    this.verifySha256 = false;
    /**
     * The zstd decoder of `.zst` buffers, or null for the default (fzstd, shared by every loader).
     * @type {import('./buffer.js').ZstdDecoder | null}
     */
    this.zstdDecoder = null;
  }

  /**
   * @param {boolean} value
   * @returns {this}
   */
  setVerifySha256(value) {
    this.verifySha256 = Boolean(value);
    return this;
  }

  /**
   * Sets the zstd decoder, as three's KTX2Loader takes its transcoder: a function `(stored, byteLength) =>
   * Uint8Array | Promise<Uint8Array>`, e.g. {@link createDecompressionStreamZstdDecoder}() where
   * {@link isDecompressionStreamZstdSupported}() says the browser decodes zstd natively; null for the default
   * (fzstd). The frame header is checked before the decoder runs, and its output must be exactly the declared
   * byteLength.
   * @param {import('./buffer.js').ZstdDecoder | null} decoder
   * @returns {this}
   * @throws {SidecarError} 'option' when `decoder` is neither a function nor null
   */
  setZstdDecoder(decoder) {
    checkZstdDecoder(decoder);
    this.zstdDecoder = decoder ?? null;
    return this;
  }

  /**
   * Loads a sidecar.
   * @param {string} url the sidecar directory's URL (with or without a trailing slash) or its manifest.json URL
   *   (anything whose path ends in ".json"); prefixed with `this.path`
   * @param {(sidecar: import('./core.js').AmbientSidecar) => void} [onLoad]
   * @param {(event: ProgressEvent) => void} [onProgress] progress of the buffer download
   * @param {(error: Error) => void} [onError] receives a {@link SidecarError} ("AmbientSidecar: URL: ...", with
   *   `code` and `url`) for a sidecar refused, or an Error "AmbientSidecarLoader: ..." when a file could not be
   *   fetched; in Node (no page to resolve a URL against) at once, before anything is fetched, for a URL that is not
   *   http(s) (a file path, a relative or a file: URL): read those with `loadSidecar` from leafcube-client/node
   */
  load(url, onLoad, onProgress, onError) {
    const full = (this.path ?? '') + (url ?? '');
    const [path, suffix] = splitQuery(full);
    let manifestUrl;
    let base;
    if (/\.json$/i.test(path)) {
      manifestUrl = full;
      base = LoaderUtils.extractUrlBase(path);
    } else {
      base = path === '' || path.endsWith('/') ? path : `${path}/`;
      manifestUrl = base + MANIFEST_NAME + suffix;
    }
    if (this.resourcePath) base = this.resourcePath;

    const manager = this.manager;
    const reason = unfetchable(manager.resolveURL(manifestUrl));
    let settled = false;
    /** @param {Error} error */
    const fail = (error) => {
      if (settled) return;
      settled = true;
      if (onError) onError(error);
      else console.error(error);
      manager.itemError(manifestUrl);
      manager.itemEnd(manifestUrl);
    };

    manager.itemStart(manifestUrl);
    if (reason !== null) {
      // Before FileLoader sees the URL: a Request it cannot construct throws from FileLoader.load and leaves the URL
      // marked as loading, so that every later load of it waits forever.
      queueMicrotask(() => fail(new Error(`${PREFIX}${reason}`)));
      return;
    }
    const files = new FileLoader(manager);
    files.setPath('');
    files.setResponseType('arraybuffer');
    files.setRequestHeader(this.requestHeader);
    files.setWithCredentials(this.withCredentials);

    files.load(
      manifestUrl,
      (manifestData) => {
        const manifestBytes = /** @type {ArrayBuffer} */ (manifestData);
        /** @type {import('./manifest.js').SidecarLayout} */
        let layout;
        let bufferUrl;
        try {
          // Checked once, here: parse() takes the layout and checks nothing of it again.
          layout = parseLayout(manifestBytes);
          // parseLayout refused any other uri; the URL is made of it here, so say the rule where it is used.
          if (!isPlainFileName(layout.uri)) throw new SidecarError('manifest', `buffer.uri ${JSON.stringify(layout.uri)} is not a plain file name`);
          bufferUrl = base + layout.uri;
        } catch (e) {
          fail(loaderError(e, manifestUrl));
          return;
        }
        // The manifest's sha256 starts now and runs while the buffer downloads: parse() of this layout takes it
        // (manifestSha256Of keeps it by layout; a failure is reported by parse, if the buffer arrives).
        manifestSha256Of(layout);
        files.load(
          bufferUrl,
          (bufferData) => {
            this.parse(layout, /** @type {ArrayBuffer} */ (bufferData)).then(
              (sidecar) => {
                if (settled) return;
                settled = true;
                try {
                  if (onLoad) onLoad(sidecar);
                } finally {
                  manager.itemEnd(manifestUrl);
                }
              },
              (e) => fail(loaderError(e, bufferUrl)),
            );
          },
          onProgress,
          (e) => fail(loaderError(e, null, 'could not load the buffer')),
        );
      },
      undefined,
      (e) => fail(loaderError(e, null, 'could not load the manifest')),
    );
  }

  /**
   * Parses an already-fetched sidecar, with this loader's verifySha256 and zstdDecoder.
   * @param {string | ArrayBuffer | ArrayBufferView | object} manifest manifest.json as text, bytes (best: gives
   *   an exact manifestSha256) or a parsed object, or the SidecarLayout parseLayout made of it
   * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file as stored (arrays.bin or arrays.bin.zst)
   * @returns {Promise<import('./core.js').AmbientSidecar>} rejects with the {@link SidecarError} of a sidecar
   *   refused (anything else in an "AmbientSidecarLoader: ..." Error)
   */
  async parse(manifest, buffer) {
    try {
      // A layout load() checked has its manifest hash under way already (manifestSha256Of): parseSidecarAsync takes it.
      return await parseSidecarAsync(manifest, buffer, { verifySha256: this.verifySha256, zstdDecoder: this.zstdDecoder });
    } catch (e) {
      throw loaderError(e, null);
    }
  }
}

/** The URL schemes fetch reads where there is no page to resolve a relative URL against (Node). */
const FETCH_SCHEMES = ['http:', 'https:', 'data:', 'blob:'];

/**
 * Why `url` cannot be fetched here, or null when it can (or may: in a page or a worker, relative URLs resolve
 * against its location and fetch reports what fails). Without a location (Node, Deno without --location) the URL
 * must be absolute, with a scheme fetch reads: a file path, a relative URL or a file: URL is refused at once, with
 * the way to read a sidecar from disk.
 * @param {string} url the manifest's URL, after the loading manager's URL modifier
 * @returns {string | null}
 */
function unfetchable(url) {
  if (globalThis.location !== undefined) return null;
  let scheme = null;
  try {
    scheme = new URL(url).protocol;
  } catch {
    // not an absolute URL
  }
  if (scheme !== null && FETCH_SCHEMES.includes(scheme)) return null;
  return `${url} is not an http(s) URL, and in Node fetch reads nothing else (no page to resolve a relative URL ` +
    "against, no file: URLs): load a sidecar from disk with loadSidecar(dir) from 'leafcube-client/node'";
}

/**
 * @param {string} url
 * @returns {[string, string]} the part before any "?" or "#", and the rest
 */
function splitQuery(url) {
  const i = url.search(/[?#]/);
  return i < 0 ? [url, ''] : [url.slice(0, i), url.slice(i)];
}
