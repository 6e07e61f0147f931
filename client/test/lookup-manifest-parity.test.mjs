/**
 * The first answer's parse path (manifest.js checkLayout, lookup.js validateIndices, the manifest's sha256 started
 * beside the parse) against the reader as it was before it was made cheaper: the frozen format 1.1 reader
 * (test/compat/core-1.1/, whose layout check and index checks are the old per-row loops), on every shared map built
 * by the Python pipeline (../shared/maps, or LEAFCUBE_SHARED_MAPS):
 * - the same layout (every array the 1.1 reader knows: dtype, shape, count, byteOffset, byteLength, sha256; counts);
 * - the same leaves and cubes, bit for bit, at points uniform over the map, inside leaf boxes and at box corners;
 * - every edit of a table of boundary values into the map's own planes, nodes and leafAmbient rows accepted by both
 *   or refused by both with the same code and reason;
 * - manifestSha256 the sha256 of manifest.json's bytes, by parseSidecarAsync, the loader's parse and its load.
 */

import assert from 'node:assert/strict';
import { createHash } from 'node:crypto';
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { describe, it } from 'node:test';

import * as current from '../src/core.js';
import * as frozen11 from './compat/core-1.1/core.js';
import { useSharedSidecars } from './shared-maps.mjs';

const POINTS = 2000;

/** The outcome of a parse: 'ok', or the refusal's code and reason (the message without its prefix). */
function outcome(parse) {
  try {
    parse();
    return 'ok';
  } catch (e) {
    if (!(e instanceof current.SidecarError || e instanceof frozen11.SidecarError)) throw e;
    return `${e.code}: ${e.reason}`;
  }
}

/**
 * Boundary edits of one map's index arrays: [name, array, element index, value]. Rows: the first, a middle and the
 * last node and leafAmbient row; values: each side of every bound the checks draw.
 * @param {{ planes: number, nodes: number, leafs: number, samples: number }} c
 * @param {Int32Array} ambient the map's leafAmbient
 */
function edits(c, ambient) {
  const { planes: P, nodes: N, leafs: L, samples: S } = c;
  const rows = (n) => [...new Set([0, n >> 1, n - 1])].filter((r) => r >= 0 && r < n);
  const out = [];
  for (const v of [NaN, Infinity, -Infinity]) out.push(['planes', 'planes', 4 * (P >> 1) + 3, v]);
  for (const i of rows(N)) {
    for (const v of [-1, 0, P - 1, P, 2 ** 31 - 1]) out.push([`node ${i} plane`, 'nodes', 3 * i, v]);
    for (const k of [1, 2]) {
      for (const v of [i, i + 1, N - 1, N, -1, -L, -1 - L, -(2 ** 31), 2 ** 31 - 1]) out.push([`node ${i} child ${k - 1}`, 'nodes', 3 * i + k, v]);
    }
  }
  for (const r of rows(L)) {
    const first = ambient[3 * r + 1];
    for (const v of [-2, -1, 0, L - 1, L, 2 ** 31 - 1]) out.push([`leafAmbient ${r} source`, 'leafAmbient', 3 * r, v]);
    for (const v of [-1, 0, 1, S - 1, S, 2 ** 31 - 2]) out.push([`leafAmbient ${r} first`, 'leafAmbient', 3 * r + 1, v]);
    for (const v of [-1, 0, 1, S - first, S - first + 1, 2 ** 31 - 1]) out.push([`leafAmbient ${r} count`, 'leafAmbient', 3 * r + 2, v]);
  }
  return out;
}

describe('the parse path on the shared maps, against the frozen 1.1 reader', () => {
  const shared = useSharedSidecars('leafcube-parse-parity-');

  /** manifest.json's bytes and arrays.bin of one built map. */
  async function files(map) {
    const dir = path.join(shared.dir, map.replace(/\.bsp$/, ''));
    return { manifest: await readFile(path.join(dir, 'manifest.json')), stored: await readFile(path.join(dir, 'arrays.bin')) };
  }

  it('gives the same layout, leaves and cubes bit for bit on every shared map', async (t) => {
    if (shared.skipReason !== null) return t.skip(shared.skipReason);
    assert.ok(shared.maps.length >= 10, `${shared.maps.length} maps`);
    let seed = 5;
    const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32);
    const a = new Float32Array(18);
    const b = new Float32Array(18);
    let lit = 0;
    for (const map of shared.maps) {
      const { manifest, stored } = await files(map);
      const now = current.parseSidecar(manifest, stored);
      const old = frozen11.parseSidecar(manifest, stored);
      const known = new Map(old.layout.arrays.map((x) => [x.name, x]));
      for (const x of now.layout.arrays.filter((y) => known.has(y.name))) assert.deepEqual(x, known.get(x.name), `${map} ${x.name}`);
      assert.equal(known.size, now.layout.arrays.filter((y) => known.has(y.name)).length, `${map}: every 1.1 array`);
      for (const [key, value] of Object.entries(old.counts)) assert.equal(now.counts[key], value, `${map} counts.${key}`);
      const bounds = now.arrays.leafBounds;
      const L = now.counts.leafs;
      const lo = [0, 1, 2].map((k) => Math.min(...Array.from({ length: L }, (_, i) => bounds[6 * i + k])));
      const hi = [0, 1, 2].map((k) => Math.max(...Array.from({ length: L }, (_, i) => bounds[6 * i + 3 + k])));
      for (let i = 0; i < POINTS; i++) {
        const box = 6 * Math.floor(random() * L);
        const p = i % 3 === 0
          ? [0, 1, 2].map((k) => lo[k] + random() * (hi[k] - lo[k]))
          : i % 3 === 1
            ? [0, 1, 2].map((k) => bounds[box + k] + random() * (bounds[box + 3 + k] - bounds[box + k]))
            : [0, 1, 2].map((k) => bounds[box + (random() < 0.5 ? k : k + 3)]);
        const [x, y, z] = p;
        assert.equal(now.findLeaf(x, y, z), old.findLeaf(x, y, z), `${map} leaf at ${p}`);
        const litNow = now.sampleAmbientCube(x, y, z, a);
        assert.equal(litNow, old.sampleAmbientCube(x, y, z, b), `${map} lit at ${p}`);
        assert.deepEqual(new Uint32Array(a.buffer), new Uint32Array(b.buffer), `${map} cube at ${p}`);
        if (litNow) lit++;
      }
    }
    assert.ok(lit > shared.maps.length * POINTS * 0.3, `${lit} lit points`);
  });

  it('accepts and refuses every boundary edit of the index arrays as the old checks did, with their reasons', async (t) => {
    if (shared.skipReason !== null) return t.skip(shared.skipReason);
    const tally = { ok: 0, refused: 0 };
    for (const map of shared.maps) {
      const { manifest, stored } = await files(map);
      const layoutNow = current.parseLayout(manifest);
      const layoutOld = frozen11.parseLayout(manifest);
      const byName = new Map(layoutNow.arrays.map((x) => [x.name, x]));
      const ambient = new Int32Array(stored.buffer, stored.byteOffset + byName.get('leafAmbient').byteOffset, byName.get('leafAmbient').count);
      for (const [what, name, index, value] of edits(layoutNow.counts, ambient)) {
        const bytes = new Uint8Array(stored); // a copy, 16-aligned
        const x = byName.get(name);
        const view = name === 'planes' ? new Float32Array(bytes.buffer, x.byteOffset, x.count) : new Int32Array(bytes.buffer, x.byteOffset, x.count);
        view[index] = value;
        const now = outcome(() => current.parseSidecar(layoutNow, bytes));
        assert.equal(now, outcome(() => frozen11.parseSidecar(layoutOld, bytes)), `${map}: ${what} = ${value}`);
        tally[now === 'ok' ? 'ok' : 'refused']++;
      }
    }
    assert.ok(tally.ok > 100 && tally.refused > 500, JSON.stringify(tally));
  });

  it('sets manifestSha256 to the sha256 of the manifest bytes on every path', async (t) => {
    if (shared.skipReason !== null) return t.skip(shared.skipReason);
    const { AmbientSidecarLoader } = await import('../src/loader.js');
    for (const map of shared.maps.slice(0, 4)) {
      const { manifest, stored } = await files(map);
      const expected = createHash('sha256').update(manifest).digest('hex');
      const layout = current.parseLayout(manifest);
      const paths = {
        'parseSidecarAsync(bytes)': () => current.parseSidecarAsync(manifest, stored),
        'parseSidecarAsync(layout)': () => current.parseSidecarAsync(layout, stored),
        'the same layout again': () => current.parseSidecarAsync(layout, stored),
        'loader.parse(bytes)': () => new AmbientSidecarLoader().parse(manifest, stored),
        'loader.parse(layout)': () => new AmbientSidecarLoader().parse(layout, stored),
      };
      for (const [name, parse] of Object.entries(paths)) assert.equal((await parse()).manifestSha256, expected, `${map} ${name}`);
      assert.equal(current.parseSidecar(manifest, stored).manifestSha256, null, 'parseSidecar never hashes');
      const given = 'ab'.repeat(32);
      assert.equal((await current.parseSidecarAsync(manifest, stored, { manifestSha256: given })).manifestSha256, given);
      // A refusal after the hash started rejects with the refusal (and leaves no unhandled rejection behind).
      await assert.rejects(current.parseSidecarAsync(manifest, stored.subarray(1)), (e) => e instanceof current.SidecarError && e.code === 'buffer');
    }
  });
});
