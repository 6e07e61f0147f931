/**
 * The three.js loader for leafcube sidecars.
 * @module leafcube-client/loader
 */

import { Loader, LoadingManager } from 'three';
import type { AmbientSidecar, BufferInput, ManifestInput } from './core.js';

/**
 * Loads a sidecar directory (manifest.json + arrays.bin[.zst]) with FileLoader into an AmbientSidecar.
 * Errors start with "AmbientSidecarLoader: ".
 *
 * @example
 * const sidecar = await new AmbientSidecarLoader().loadAsync('maps/mp_lobby_tf2.sidecar/');
 */
export declare class AmbientSidecarLoader extends Loader<AmbientSidecar> {
  constructor(manager?: LoadingManager);
  /** Verify every sha256 of the manifest (needs WebCrypto). Default false. */
  verifySha256: boolean;
  setVerifySha256(value: boolean): this;
  /**
   * @param url the sidecar directory URL (trailing slash optional) or its manifest.json URL
   * @param onProgress progress of the buffer download
   */
  load(
    url: string,
    onLoad?: (sidecar: AmbientSidecar) => void,
    onProgress?: (event: ProgressEvent) => void,
    onError?: (error: Error) => void,
  ): void;
  /** Parses an already-fetched sidecar (manifest as text, bytes or object; the buffer as stored). */
  parse(manifest: ManifestInput, buffer: BufferInput): Promise<AmbientSidecar>;
}
