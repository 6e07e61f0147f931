/**
 * A three.js loader for leafcube sidecars.
 *
 * @module leafcube-client/loader
 */

import { FileLoader, Loader, LoaderUtils } from 'three';
import { parseManifest, parseSidecarAsync } from './core.js';

const PREFIX = 'AmbientSidecarLoader: ';
const MANIFEST_NAME = 'manifest.json';
/** A buffer uri must be a plain file name beside the manifest (no directories, no scheme, no ".."). */
const PLAIN_FILE_NAME = /^[A-Za-z0-9_][A-Za-z0-9._-]*$/;

/**
 * @param {unknown} error
 * @param {string} [context]
 * @returns {Error}
 */
function loaderError(error, context) {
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
 * the buffer is fetched; `onProgress` reports the buffer's download. The loading manager sees one item (the
 * manifest URL) for the whole sidecar, plus FileLoader's own items for the two files, as three's loaders do.
 * The manager's URL modifier applies to both files; the buffer is looked for beside the manifest, or in
 * `resourcePath` when set.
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
   * Loads a sidecar.
   * @param {string} url the sidecar directory's URL (with or without a trailing slash) or its manifest.json URL
   *   (anything whose path ends in ".json"); prefixed with `this.path`
   * @param {(sidecar: import('./core.js').AmbientSidecar) => void} [onLoad]
   * @param {(event: ProgressEvent) => void} [onProgress] progress of the buffer download
   * @param {(error: Error) => void} [onError] receives an Error whose message starts with "AmbientSidecarLoader: "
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
    const files = new FileLoader(manager);
    files.setPath('');
    files.setResponseType('arraybuffer');
    files.setRequestHeader(this.requestHeader);
    files.setWithCredentials(this.withCredentials);

    files.load(
      manifestUrl,
      (manifestData) => {
        const manifestBytes = /** @type {ArrayBuffer} */ (manifestData);
        let bufferUrl;
        try {
          const manifest = parseManifest(manifestBytes);
          const uri = manifest.buffer.uri;
          if (!PLAIN_FILE_NAME.test(uri)) {
            throw new Error(`buffer.uri ${JSON.stringify(uri)} is not a plain file name beside the manifest`);
          }
          bufferUrl = base + uri;
        } catch (e) {
          fail(loaderError(e, manifestUrl));
          return;
        }
        files.load(
          bufferUrl,
          (bufferData) => {
            this.parse(manifestBytes, /** @type {ArrayBuffer} */ (bufferData)).then(
              (sidecar) => {
                if (settled) return;
                settled = true;
                try {
                  if (onLoad) onLoad(sidecar);
                } finally {
                  manager.itemEnd(manifestUrl);
                }
              },
              (e) => fail(/** @type {Error} */ (e)),
            );
          },
          onProgress,
          (e) => fail(loaderError(e, 'could not load the buffer')),
        );
      },
      undefined,
      (e) => fail(loaderError(e, 'could not load the manifest')),
    );
  }

  /**
   * Parses an already-fetched sidecar.
   * @param {string | ArrayBuffer | ArrayBufferView | object} manifest manifest.json as text, bytes (best: gives
   *   an exact manifestSha256) or a parsed object
   * @param {ArrayBuffer | ArrayBufferView} buffer the arrays file as stored (arrays.bin or arrays.bin.zst)
   * @returns {Promise<import('./core.js').AmbientSidecar>} rejects with an "AmbientSidecarLoader: ..." Error
   */
  async parse(manifest, buffer) {
    try {
      return await parseSidecarAsync(manifest, buffer, { verifySha256: this.verifySha256 });
    } catch (e) {
      throw loaderError(e);
    }
  }
}

/**
 * @param {string} url
 * @returns {[string, string]} the part before any "?" or "#", and the rest
 */
function splitQuery(url) {
  const i = url.search(/[?#]/);
  return i < 0 ? [url, ''] : [url.slice(0, i), url.slice(i)];
}
