/**
 * The shared maps (../shared/maps, or LEAFCUBE_SHARED_MAPS) built into sidecars by the Python pipeline
 * (.venv/bin/leafcube), once per describe block, for the tests that compare the client with a reference on real
 * maps. Without the pipeline or the maps the tests skip with the reason; in CI (CI=true) that is a failure.
 */

import { execFile } from 'node:child_process';
import { existsSync, readdirSync } from 'node:fs';
import { mkdtemp, rm } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { after, before } from 'node:test';
import { fileURLToPath } from 'node:url';

const REPO = fileURLToPath(new URL('../..', import.meta.url));
const LEAFCUBE = path.join(REPO, '.venv', 'bin', 'leafcube');
const SHARED_MAPS = process.env.LEAFCUBE_SHARED_MAPS ?? path.join(REPO, '..', 'shared', 'maps');
const IN_CI = (process.env.CI ?? '').toLowerCase() === 'true';

/**
 * Registers a `before` that builds every shared map into `<temporary folder>/<map name>/` and an `after` that
 * removes that folder. Call it inside a describe block; read the result in its tests.
 * @param {string} prefix the temporary folder's name prefix
 * @returns {{ dir: string, maps: string[], skipReason: string | null }} filled in by the `before`: the folder,
 *   the maps' file names (sorted), and why the tests must skip (null when the maps were built)
 */
export function useSharedSidecars(prefix) {
  const shared = { dir: '', maps: /** @type {string[]} */ ([]), skipReason: /** @type {string | null} */ (null) };
  before(async () => {
    if (!existsSync(LEAFCUBE) || !existsSync(SHARED_MAPS)) {
      shared.skipReason = `${LEAFCUBE} or ${SHARED_MAPS} not found (make the .venv; the shared maps sit beside the repo)`;
      if (IN_CI) throw new Error(shared.skipReason);
      return;
    }
    shared.maps = readdirSync(SHARED_MAPS).filter((f) => f.endsWith('.bsp')).sort();
    shared.dir = await mkdtemp(path.join(tmpdir(), prefix));
    await new Promise((resolve, reject) => {
      execFile(LEAFCUBE, ['build', ...shared.maps.map((m) => path.join(SHARED_MAPS, m)), '--out-root', shared.dir, '-q'],
        { cwd: REPO },
        (error, _stdout, stderr) => (error ? reject(new Error(`leafcube build failed: ${stderr}`)) : resolve(undefined)));
    });
  });
  after(() => (shared.dir === '' ? undefined : rm(shared.dir, { recursive: true, force: true })));
  return shared;
}
