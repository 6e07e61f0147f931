/**
 * The bench's BSP peer (./bsp_peer.js) gives the sidecar's answer, bit for bit: on every shared map it reads (it
 * refuses the others with a reason), at a seeded spread of points over the map, every LightingResult field equals
 * the uncompressed sidecar's. The sidecars are built with the checkout's `leafcube build`.
 *
 * Run: `node --test bench/first_answer/peer.test.mjs` (skips with the reason when ../shared/maps is absent; with
 * CI=true that is a failure, as tests/conftest.py does).
 */

import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, readdirSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { after, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { LightingResult, parseSidecar } from '../../client/src/core.js';
import { BspPeer } from './bsp_peer.js';

const REPO = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
const MAPS = join(REPO, '..', 'shared', 'maps');
const LEAFCUBE = join(REPO, '.venv', 'bin', 'leafcube');
const FIELDS = ['ambientCube', 'cube', 'index', 'type', 'position', 'direction', 'color', 'attenuation', 'cone', 'score', 'styleMask'];
const POINTS = 4000;

const missing = !existsSync(MAPS) ? `${MAPS} is absent (the shared test maps)` : !existsSync(LEAFCUBE) ? `${LEAFCUBE} is absent` : null;
if (missing && process.env.CI === 'true') throw new Error(`CI=true and ${missing}`);

/** @param {ArrayBufferView} v */
const bytesOf = (v) => Buffer.from(v.buffer, v.byteOffset, v.byteLength);

/**
 * Why two results differ (the first field that does), or null when every field is identical.
 * @param {LightingResult} a
 * @param {LightingResult} b
 */
function difference(a, b) {
  for (const k of ['leaf', 'lit', 'count', 'folded', 'candidates']) {
    if (/** @type {any} */ (a)[k] !== /** @type {any} */ (b)[k]) return k;
  }
  return FIELDS.find((k) => !bytesOf(/** @type {any} */ (a)[k]).equals(bytesOf(/** @type {any} */ (b)[k]))) ?? null;
}

describe('the BSP peer answers as the sidecar does', { skip: missing ?? false }, () => {
  const work = missing ? '' : mkdtempSync(join(tmpdir(), 'leafcube-peer-test-'));
  after(() => work && rmSync(work, { recursive: true, force: true }));
  const maps = missing ? [] : readdirSync(MAPS).filter((f) => f.endsWith('.bsp')).sort();
  /** @type {Record<string, string>} */
  const refused = {};

  for (const name of maps) {
    it(name, async (t) => {
      const bsp = new Uint8Array(readFileSync(join(MAPS, name)));
      /** @type {BspPeer} */
      let peer;
      try {
        peer = await BspPeer.open(async (ranges) => ranges.map(([o, n]) => bsp.subarray(o, o + n)));
      } catch (e) {
        assert.match(String(/** @type {Error} */ (e).message), /^BspPeer: /, 'a refusal says what it found');
        refused[name] = /** @type {Error} */ (e).message;
        t.diagnostic(`refused (outside what the peer reads): ${refused[name]}`);
        return;
      }
      const out = join(work, name);
      const r = spawnSync(LEAFCUBE, ['build', join(MAPS, name), '-o', out, '-q'], { encoding: 'utf8' });
      assert.equal(r.status, 0, r.stderr);
      const sidecar = parseSidecar(readFileSync(join(out, 'manifest.json'), 'utf8'), readFileSync(join(out, 'arrays.bin')));
      const { mins, maxs } = worldBounds(bsp);
      let seed = 1;
      const rnd = () => (seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32;
      const a = new LightingResult();
      const b = new LightingResult();
      let lit = 0;
      let lights = 0;
      for (let i = 0; i < POINTS; i++) {
        const p = [0, 1, 2].map((k) => mins[k] + (maxs[k] - mins[k]) * rnd());
        await peer.computeLighting(p[0], p[1], p[2], a);
        sidecar.computeLighting(p[0], p[1], p[2], b);
        const diff = difference(a, b);
        assert.equal(diff, null, `${name} at ${p.join(' ')}: ${diff} differs`);
        if (b.lit) lit++;
        lights += b.candidates;
      }
      // The comparison means something only where points are lit and meet lights.
      if (sidecar.hasAmbient) assert.ok(lit > 0, `${name}: no point of ${POINTS} is lit`);
      if (sidecar.hasLights) assert.ok(lights > 0, `${name}: no point of ${POINTS} has a light candidate`);
    });
  }

  it('reads the map the bench measures', () => {
    assert.ok(maps.includes('pcollab_26_iambread_test.bsp'));
    assert.equal(refused['pcollab_26_iambread_test.bsp'], undefined);
  });
});

/**
 * The world model's bounds (dmodel_t 0 of lump 14), slightly widened.
 * @param {Uint8Array} bsp
 */
function worldBounds(bsp) {
  const v = new DataView(bsp.buffer, bsp.byteOffset, bsp.byteLength);
  const offset = v.getInt32(8 + 16 * 14, true);
  const mins = [0, 1, 2].map((k) => v.getFloat32(offset + 4 * k, true) - 16);
  const maxs = [0, 1, 2].map((k) => v.getFloat32(offset + 12 + 4 * k, true) + 16);
  return { mins, maxs };
}
