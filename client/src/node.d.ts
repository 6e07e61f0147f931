/**
 * Node only: load a sidecar from a folder on disk. (No @types/node is needed to use these declarations.)
 * @module leafcube-client/node
 */

import type { ParseOptions } from './core.js';
import type { AmbientSidecar } from './lookup.js';

/**
 * Loads a sidecar from a folder on disk: reads manifest.json (at most MAX_MANIFEST_BYTES), checks it (parseLayout,
 * with `options.maxByteLength`) before opening the buffer file it names, reads exactly the manifest's
 * storedByteLength bytes of it (another size is refused before it is read) and parses them with parseSidecarAsync
 * and `options`. Rejects with a SidecarError "AmbientSidecar: PATH: ..." whose `url` is the file's path: code
 * 'manifest' for a manifest.json missing or unreadable, 'buffer' for a buffer file missing, unreadable or of another
 * size, and the core's codes for the rest.
 *
 * @param dir the sidecar folder (a path or a file: URL), or its manifest.json (a path ending in ".json")
 * @example
 * const sidecar = await loadSidecar('build/sidecars/itemtest', { verifySha256: true });
 */
export declare function loadSidecar(dir: string | URL, options?: ParseOptions): Promise<AmbientSidecar>;
