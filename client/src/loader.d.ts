/**
 * The three.js loader for leafcube sidecars.
 * @module leafcube-client/loader
 */

import { Loader, LoadingManager } from 'three';
import type { AmbientSidecar, BufferInput, ManifestInput, SidecarLayout, ZstdDecoder } from './core.js';

/**
 * Loads a sidecar directory (manifest.json + arrays.bin[.zst]) with FileLoader into an AmbientSidecar. The
 * manifest is checked once, before the buffer is fetched. A sidecar refused is reported as its SidecarError
 * ("AmbientSidecar: URL: ...", `code`, `url`); a file that could not be fetched as an Error
 * "AmbientSidecarLoader: ...".
 *
 * @example
 * const sidecar = await new AmbientSidecarLoader().loadAsync('maps/mp_lobby_tf2.sidecar/');
 */
export declare class AmbientSidecarLoader extends Loader<AmbientSidecar> {
  constructor(manager?: LoadingManager);
  /** Verify every sha256 of the manifest (needs WebCrypto). Default false. */
  verifySha256: boolean;
  /** The zstd decoder of .zst buffers; null: the default (fzstd). */
  zstdDecoder: ZstdDecoder | null;
  setVerifySha256(value: boolean): this;
  /**
   * Sets the zstd decoder (as KTX2Loader takes its transcoder), e.g. createDecompressionStreamZstdDecoder() where
   * isDecompressionStreamZstdSupported(); null for the default (fzstd).
   * @throws SidecarError 'option' when `decoder` is neither a function nor null
   */
  setZstdDecoder(decoder: ZstdDecoder | null): this;
  /**
   * @param url the sidecar directory URL (trailing slash optional) or its manifest.json URL
   * @param onProgress progress of the buffer download
   * @param onError a SidecarError for a sidecar refused, an Error "AmbientSidecarLoader: ..." for a failed fetch;
   *   in Node at once for a URL that is not http(s) (a file path, a relative or file: URL: use loadSidecar from
   *   leafcube-client/node)
   */
  load(
    url: string,
    onLoad?: (sidecar: AmbientSidecar) => void,
    onProgress?: (event: ProgressEvent) => void,
    onError?: (error: Error) => void,
  ): void;
  /**
   * Parses an already-fetched sidecar (manifest as text, bytes, object or checked layout; the buffer as stored).
   * Rejects with the SidecarError of a sidecar refused.
   */
  parse(manifest: ManifestInput | SidecarLayout, buffer: BufferInput): Promise<AmbientSidecar>;
}
