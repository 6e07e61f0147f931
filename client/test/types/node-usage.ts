/**
 * Type-checked (never run) use of leafcube-client/node, by the package's own name, as test/types/usage.ts does for
 * the other entry points: `npm run typecheck`. Each `// @ts-expect-error` line is a use the declarations must refuse.
 */

import type { AmbientSidecar, ParseOptions } from 'leafcube-client/core';
import { loadSidecar } from 'leafcube-client/node';

const options: ParseOptions = { verifySha256: true, maxByteLength: 1 << 20, zstdDecoder: null };
const fromPath: Promise<AmbientSidecar> = loadSidecar('build/sidecars/itemtest', options);
const fromUrl: Promise<AmbientSidecar> = loadSidecar(new URL('file:///srv/sidecars/itemtest/'));
void fromPath.then((s) => s.findLeaf(0, 0, 0));
void fromUrl;

// @ts-expect-error a number is not a folder
void loadSidecar(42);
// @ts-expect-error an option parseSidecarAsync does not take
void loadSidecar('dir', { verify: true });
// @ts-expect-error it returns a Promise, not the sidecar
const notAwaited: AmbientSidecar = loadSidecar('dir');
void notAwaited;
