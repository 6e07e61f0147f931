/**
 * Hostile sidecars for the client core: each is rejected at load with a SidecarError ("AmbientSidecar: ...") before any
 * large allocation, and lookups (and, format 1.1, computeLighting) never throw or loop, whatever the position.
 * Ends with a seeded mutation fuzz of manifests and buffers of 1.0 and 1.1 sidecars (a fixed number of cases,
 * counted) and bin/trace.mjs on hostile sidecar folders.
 */

import assert from 'node:assert/strict';
import { execFile } from 'node:child_process';
import { mkdir, mkdtemp, rm, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import {
  LightingResult,
  MAX_BUFFER_BYTES,
  MAX_MANIFEST_BYTES,
  SidecarError,
  isPlainFileName,
  parseManifest,
  parseSidecar,
  parseSidecarAsync,
} from '../src/core.js';
import { FORMAT } from '../src/format.js';
import { TREE, buildSidecar, clone, lightTree, randomLights, randomTree, rawZstdFrame, referenceLookup, withLights } from './fixture.mjs';

const good = await buildSidecar();
const goodZstd = await buildSidecar(TREE, { compression: 'zstd' });
const goodLit = await buildSidecar(lightTree(randomLights(51, 24), {
  lightStyles: [{ style: 32, pattern: 'mza', startsOn: true, targetnames: ['lamp'] }],
}));
/** A SidecarError (of `code`, when given) whose message matches. */
const ERR = (re, code) => (e) => e instanceof SidecarError && e.message.startsWith('AmbientSidecar: ') && re.test(e.message) &&
  (code === undefined || e.code === code);

/** The good fixture's manifest, edited. */
function edited(edit, source = good) {
  const m = clone(source.manifest);
  edit(m);
  return m;
}

/**
 * Sets counts[key] = rows and lays every array out again to agree with it (byteLength included), with the shapes
 * of the format's declaration.
 */
function claimCounts(m, key, rows) {
  m.counts[key] = rows;
  const size = { float32: 4, int32: 4, int16: 2, uint16: 2, uint8: 1, int8: 1 };
  const bySymbol = Object.fromEntries(FORMAT.counts.map((c) => [c.symbol, m.counts[c.key]]));
  const declared = Object.fromEntries(FORMAT.arrays.map((a) => [a.name, a]));
  const term = (t) => (typeof t === 'number' ? t : t.split('+').reduce((sum, x, i) => sum + (i === 0 ? bySymbol[x] : Number(x)), 0));
  let offset = 0;
  for (const [name, a] of Object.entries(m.arrays)) {
    a.shape = declared[name].shape.map(term);
    a.count = a.shape.reduce((x, y) => x * y, 1);
    a.byteLength = a.count * size[a.dtype];
    offset = Math.ceil(offset / 16) * 16;
    a.byteOffset = offset;
    offset += a.byteLength;
  }
  m.buffer.byteLength = offset;
  if (m.buffer.compression === 'none') m.buffer.storedByteLength = offset;
  return m;
}

describe('hostile manifests', () => {
  const uris = ['../arrays.bin', 'sub/arrays.bin', '/etc/passwd', '..', '.', '.arrays.bin', 'a\\b', 'C:arrays.bin',
    '%2e%2e%2farrays.bin', 'arrays.bin?x=1', 'arrays.bin#x', ' arrays.bin', 'arrays\u0000.bin', 'https://evil/x',
    'arrays.bin\n'];
  for (const uri of uris) {
    it(`refuses buffer.uri ${JSON.stringify(uri)}`, () => {
      const m = edited((x) => (x.buffer.uri = uri));
      assert.equal(isPlainFileName(uri), false);
      assert.throws(() => parseManifest(m), ERR(/buffer\.uri .* is not a plain file name|buffer\.uri must be/, 'manifest'));
      assert.throws(() => parseSidecar(m, good.stored), ERR(/buffer\.uri/));
    });
  }

  it('accepts the names leafcube writes', () => {
    for (const name of ['arrays.bin', 'arrays.bin.zst', '_x', 'A-1.b']) assert.equal(isPlainFileName(name), true, name);
    for (const name of [undefined, null, 7, '', '-x', ['arrays.bin']]) assert.equal(isPlainFileName(name), false, String(name));
    assert.ok(parseManifest(good.manifest));
    assert.ok(parseManifest(goodZstd.manifest));
  });

  for (const [key, rows] of [['nodes', 2 ** 31], ['planes', 2 ** 40], ['samples', 10 ** 7], ['leafs', 2 ** 31]]) {
    it(`refuses counts.${key} = ${rows} (laid out consistently) before allocating`, () => {
      const before = process.memoryUsage().arrayBuffers;
      const m = claimCounts(edited(() => {}), key, rows);
      assert.throws(() => parseSidecar(m, good.stored), ERR(/buffer\.byteLength \d+ is over the \d+-byte limit/, 'layout'));
      const z = claimCounts(edited(() => {}, goodZstd), key, rows);
      assert.throws(() => parseSidecar(z, goodZstd.stored), ERR(/over the \d+-byte limit/));
      assert.ok(process.memoryUsage().arrayBuffers - before < 64 << 20);
    });
  }

  for (const [key, rows] of [['visibleLights', 2 ** 31], ['clusters', 2 ** 31], ['leafs', 2 ** 28]]) {
    it(`refuses a 1.1 counts.${key} = ${rows} (laid out consistently) before allocating`, () => {
      const before = process.memoryUsage().arrayBuffers;
      const m = claimCounts(edited(() => {}, goodLit), key, rows);
      assert.throws(() => parseSidecar(m, goodLit.stored), ERR(/buffer\.byteLength \d+ is over the \d+-byte limit/));
      assert.ok(process.memoryUsage().arrayBuffers - before < 64 << 20);
    });
  }

  it('refuses light counts that are not safe integers, and over 65535 lights', () => {
    for (const key of ['lights', 'clusters', 'visibleLights']) {
      for (const v of [2 ** 53, -1, 1.5, '3', null, undefined]) {
        assert.throws(() => parseSidecar(edited((m) => (m.counts[key] = v), goodLit), goodLit.stored), ERR(new RegExp(`counts\\.${key}`)));
      }
    }
    assert.throws(() => parseSidecar(claimCounts(edited(() => {}, goodLit), 'lights', 65536), goodLit.stored), ERR(/over 65535/));
  });

  it('refuses counts that are not safe integers', () => {
    for (const v of [2 ** 53, 1e300, Infinity, NaN, -0.5, '3', null]) {
      assert.throws(() => parseSidecar(edited((m) => (m.counts.nodes = v)), good.stored), ERR(/counts\.nodes/));
    }
  });

  it('refuses absurd counts with a small buffer', () => {
    const m = edited(() => {});
    const length = m.buffer.byteLength;
    claimCounts(m, 'nodes', 2 ** 31);
    m.buffer.byteLength = m.buffer.storedByteLength = length;
    assert.throws(() => parseSidecar(m, good.stored), ERR(/arrays\.nodes .* ends past the buffer's byteLength/));
  });

  it('refuses a zstd frame too small for its declared content, even under a raised limit', () => {
    // 16 stored bytes cannot hold 1 GiB (no zstd frame inflates more than 32768-fold): refused before the
    // 1 GiB output buffer would be allocated.
    const frame = rawZstdFrame(new Uint8Array(0), 2 ** 30);
    const m = claimCounts(edited(() => {}, goodZstd), 'samples', Math.floor(2 ** 30 / 27) - 100);
    m.buffer.storedByteLength = frame.length;
    assert.throws(() => parseSidecar(m, frame, { maxByteLength: 2 ** 40 }), ERR(/zstd frame cannot hold/));
  });

  it('refuses a zstd frame that asks for a huge window', () => {
    const frame = rawZstdFrame(good.raw, good.raw.length);
    // Not single-segment: a window descriptor of 2^41 bytes and a 4-byte content size.
    const windowed = new Uint8Array([...frame.subarray(0, 4), 0x80, 0xf8, ...frame.subarray(5)]);
    const m = edited((x) => Object.assign(x.buffer, { compression: 'zstd', uri: 'arrays.bin.zst', storedByteLength: windowed.length }));
    assert.throws(() => parseSidecar(m, windowed), ERR(/window/));
  });

  it('refuses bytes after the last array', () => {
    const longer = new Uint8Array(good.stored.length + 32);
    longer.set(good.stored);
    const m = edited((x) => (x.buffer.byteLength = x.buffer.storedByteLength = longer.length));
    assert.throws(() => parseSidecar(m, longer), ERR(/runs past the arrays, which end at byte/));
  });

  it('honours options.maxByteLength, and checks it', () => {
    assert.throws(() => parseSidecar(good.manifest, good.stored, { maxByteLength: 100 }), ERR(/over the 100-byte limit/));
    assert.throws(() => parseManifest(good.manifest, { maxByteLength: 100 }), ERR(/over the 100-byte limit/));
    assert.ok(parseSidecar(good.manifest, good.stored, { maxByteLength: MAX_BUFFER_BYTES * 4 }));
    for (const bad of [-1, 1.5, '100', Infinity]) {
      assert.throws(() => parseSidecar(good.manifest, good.stored, { maxByteLength: bad }), ERR(/maxByteLength/));
    }
  });

  it('refuses a manifest over MAX_MANIFEST_BYTES, as text or bytes', () => {
    const text = good.manifestText.replace('"generator": "', `"generator": "${'x'.repeat(MAX_MANIFEST_BYTES)}`);
    assert.throws(() => parseSidecar(text, good.stored), ERR(/over \d+ bytes/));
    assert.throws(() => parseSidecar(new TextEncoder().encode(text), good.stored), ERR(/over \d+ bytes/));
  });

  it('refuses a wrong format version before looking at the rest', () => {
    for (const v of ['2.0', '0.1', '1', '1.0.0', 1]) {
      assert.throws(() => parseManifest({ ...clone(good.manifest), formatVersion: v, counts: 'junk' }), ERR(/formatVersion|version/));
    }
  });
});

describe('hostile arrays', () => {
  async function withTree(edit) {
    const tree = clone(TREE);
    edit(tree);
    const s = await buildSidecar(tree);
    return () => parseSidecar(s.manifest, s.stored);
  }

  for (const [name, value] of [['NaN', NaN], ['Infinity', Infinity], ['-Infinity', -Infinity]]) {
    it(`refuses a plane holding ${name}`, async () => {
      assert.throws(await withTree((t) => (t.planes[1][3] = value)), ERR(/plane 1 holds .*: planes must be finite/));
    });
  }

  it('refuses out-of-range indices at every kind of index', async () => {
    const cases = [
      (t) => (t.nodes[0][0] = 2 ** 31 - 1),
      (t) => (t.nodes[0][1] = 2 ** 31 - 1),
      (t) => (t.nodes[2][2] = -(2 ** 31)),
      (t) => (t.leafAmbient[1][0] = 2 ** 31 - 1),
      (t) => (t.leafAmbient[1][1] = 2 ** 31 - 2),
      (t) => (t.leafAmbient[1][2] = 2 ** 31 - 1),
      (t) => (t.leafAmbient[1][2] = -1),
    ];
    for (const edit of cases) assert.throws(await withTree(edit), ERR(/outside|not after|unlit/));
  });
});

/** A random tree with 30 random lights and random clusters and leaf flags. */
function randomLitTree(seed) {
  const base = randomTree(seed);
  return withLights(base, {
    lights: randomLights(seed, 30, { clusters: 5, extent: 4000 }),
    leafVis: base.leafBounds.map((_, i) => [((i * 7) % 7) - 1, i % 8]),
    pvs: [[0, 1], [1], [2, 3], [3, 4], [0, 4]],
  });
}

const randomSidecars = await Promise.all([1, 2, 3, 4, 5].map((seed) => buildSidecar(randomTree(seed))));
const randomLitSidecars = await Promise.all([1, 2].map((seed) => buildSidecar(randomLitTree(seed))));

describe('lookups at hostile positions', () => {
  const sidecars = [good, goodLit, ...randomSidecars, ...randomLitSidecars].map((s) => parseSidecar(s.manifest, s.stored));
  const odd = [NaN, Infinity, -Infinity, 0, -0, Number.MAX_VALUE, -Number.MAX_VALUE, Number.MIN_VALUE, 1e308, -1e-308];

  it('never throws or loops; NaN and infinite positions are unlit with zeros and no lights', () => {
    const out = new Float32Array(18);
    const lighting = new LightingResult();
    let lookups = 0;
    for (const s of sidecars) {
      for (const x of odd) {
        for (const y of odd) {
          for (const z of odd) {
            const leaf = s.findLeaf(x, y, z);
            assert.ok(Number.isInteger(leaf) && leaf >= 0 && leaf < s.counts.leafs);
            out.fill(7);
            const lit = s.sampleAmbientCube(x, y, z, out);
            s.computeLighting(x, y, z, lighting);
            assert.equal(lighting.leaf, leaf);
            assert.ok(lighting.count >= 0 && lighting.count <= 4 && lighting.folded >= 0);
            if (![x, y, z].every(Number.isFinite)) {
              assert.equal(lit, false);
              assert.ok(out.every((v) => v === 0));
              assert.equal(lighting.count + lighting.candidates, 0);
              assert.ok(lighting.cube.every((v) => v === 0));
            } else {
              // Huge finite positions: the lights add no NaN of their own. (The 1.0 cube itself is NaN where every
              // sample weight 1 / (d^2 + 1) underflows to 0, |coordinate| > ~1e154: the spec's 0 / 0.)
              assert.ok(lighting.cube.every((v, i) => !Number.isNaN(v) || Number.isNaN(lighting.ambientCube[i])), `cube at ${[x, y, z]}`);
            }
            lookups++;
          }
        }
      }
    }
    assert.equal(lookups, sidecars.length * odd.length ** 3);
  });
});

describe('seeded mutation fuzz', () => {
  /** A deterministic PRNG (LCG), so every run is the same cases. */
  function rng(seed) {
    let state = seed >>> 0;
    const next = () => (state = (Math.imul(state, 1664525) + 1013904223) >>> 0) / 2 ** 32;
    return { next, int: (lo, hi) => lo + Math.floor(next() * (hi - lo + 1)), pick: (xs) => xs[Math.floor(next() * xs.length)] };
  }
  const VALUES = [0, 1, -1, 3, 15, 16, 17, 2 ** 31 - 1, -(2 ** 31), 2 ** 32, 2 ** 53, 1.5, NaN, null, '', '1', [], {}, true];
  const CASES = 10000;

  /** Every [object, key] leaf path of a manifest. */
  function paths(value, prefix = []) {
    if (value === null || typeof value !== 'object') return [prefix];
    return Object.keys(value).flatMap((k) => paths(value[k], [...prefix, k]));
  }

  it(`runs ${CASES} mutated sidecars: each parses (and looks up) or throws an AmbientSidecar error`, async () => {
    const r = rng(20240611);
    const seeds = [
      good, goodZstd, await buildSidecar(randomTree(7)), await buildSidecar(randomTree(8), { compression: 'zstd' }),
      goodLit, await buildSidecar(randomLitTree(9)), await buildSidecar(randomLitTree(10), { compression: 'zstd' }),
    ];
    const counts = { parsed: 0, refused: 0, lit: 0 };
    const codes = {};
    const out = new Float32Array(18);
    const lighting = new LightingResult();
    for (let n = 0; n < CASES; n++) {
      const seed = r.pick(seeds);
      const m = clone(seed.manifest);
      let stored = seed.stored.slice();
      for (let k = r.int(1, 3); k > 0; k--) {
        const what = r.int(0, 9);
        if (what < 4) {
          const p = r.pick(paths(m));
          let o = m;
          for (const key of p.slice(0, -1)) o = o[key];
          const last = p[p.length - 1];
          o[last] = r.next() < 0.5 && typeof o[last] === 'number' ? o[last] + r.int(-32, 32) : r.pick(VALUES);
        } else if (what < 8 && stored.length) {
          for (let j = r.int(1, 8); j > 0; j--) stored[r.int(0, stored.length - 1)] = r.int(0, 255);
        } else if (what === 8) {
          stored = stored.subarray(0, r.int(0, stored.length));
          if (r.next() < 0.5) m.buffer.storedByteLength = stored.length;
        } else {
          const i = r.int(0, Math.max(0, (stored.length >> 2) - 1)) * 4;
          if (i + 4 <= stored.length) new DataView(stored.buffer, stored.byteOffset).setInt32(i, r.pick([-1, 2 ** 31 - 1, -(2 ** 31), 0x7fc00000]), true);
        }
      }
      let s;
      try {
        s = r.next() < 0.5 ? parseSidecar(m, stored) : await parseSidecarAsync(JSON.stringify(m), stored);
      } catch (e) {
        assert.ok(e instanceof SidecarError && e.message.startsWith('AmbientSidecar: '), `case ${n}: ${e?.stack ?? e}`);
        codes[e.code] = (codes[e.code] ?? 0) + 1;
        counts.refused++;
        continue;
      }
      counts.parsed++;
      if (s.hasLights) counts.lit++;
      for (let j = 0; j < 20; j++) {
        const p = j < 3 ? [NaN, Infinity, -Infinity][j] : (r.next() - 0.5) * 20000;
        const leaf = s.findLeaf(p, (r.next() - 0.5) * 200, (r.next() - 0.5) * 200);
        assert.ok(leaf >= 0 && leaf < s.counts.leafs);
        s.sampleAmbientCube(p, 0, 0, out);
        s.computeLighting(p, (r.next() - 0.5) * 200, 0, lighting);
        assert.ok(lighting.count >= 0 && lighting.count <= 4);
      }
    }
    assert.equal(counts.parsed + counts.refused, CASES);
    assert.ok(counts.parsed > 100 && counts.refused > 1000 && counts.lit > 50, JSON.stringify(counts));
    for (const code of ['version', 'manifest', 'layout', 'buffer', 'zstd', 'index']) assert.ok(codes[code] > 0, `${code}: ${JSON.stringify(codes)}`);
    console.log(`# hostile fuzz: ${CASES} cases, ${counts.parsed} parsed and looked up (${counts.lit} with lights), ` +
      `${counts.refused} refused (${Object.entries(codes).sort().map(([k, v]) => `${k} ${v}`).join(', ')})`);
  });
});

describe('bin/trace.mjs on hostile sidecar folders', () => {
  const TRACE = fileURLToPath(new URL('../bin/trace.mjs', import.meta.url));
  let tmp;
  const run = (...args) =>
    new Promise((resolve) => {
      execFile(process.execPath, [TRACE, ...args], (error, stdout, stderr) => resolve({ code: error ? error.code : 0, stderr }));
    });

  before(async () => {
    tmp = await mkdtemp(path.join(tmpdir(), 'leafcube-hostile-'));
    await writeFile(path.join(tmp, 'points.f64'), new Uint8Array(Float64Array.from([1, 2, 3, NaN, 0, 0]).buffer));
    await writeFile(path.join(tmp, 'arrays.bin'), good.stored); // a buffer outside the sidecar folders
    const folders = {
      escape: edited((m) => (m.buffer.uri = '../arrays.bin')),
      absolute: edited((m) => (m.buffer.uri = path.join(tmp, 'arrays.bin'))),
      huge: claimCounts(edited(() => {}), 'nodes', 2 ** 31),
    };
    for (const [name, manifest] of Object.entries(folders)) {
      await mkdir(path.join(tmp, name));
      await writeFile(path.join(tmp, name, 'manifest.json'), JSON.stringify(manifest));
    }
  });
  after(() => rm(tmp, { recursive: true, force: true }));

  for (const [name, re] of [['escape', /buffer\.uri/], ['absolute', /buffer\.uri/], ['huge', /over the \d+-byte limit/]]) {
    it(`refuses the ${name} sidecar with exit code 2 and one line`, async () => {
      const { code, stderr } = await run(path.join(tmp, name), path.join(tmp, 'points.f64'), '-o', path.join(tmp, `${name}.msgpack`));
      assert.equal(code, 2, stderr);
      assert.equal(stderr.trim().split('\n').length, 1, stderr);
      assert.match(stderr, re);
    });
  }
});

// ----------------------------------------------------------------------------------------------------------------
// Lying prop arrays (format 1.2), the Python suite's own: tests/hostile/test_hostile_sidecar.py's LYING_PROPS
// written by its _write_props (consistent lengths and hashes, indices that point elsewhere), each refused by the
// Node reader with the same words as the Python reader's, on the first use of the props (sidecar.staticProps).

describe('lying prop arrays, as the Python reader refuses them', () => {
  const REPO = fileURLToPath(new URL('../..', import.meta.url));
  const PYTHON = path.join(REPO, '.venv', 'bin', 'python');
  const IN_CI = (process.env.CI ?? '').toLowerCase() === 'true';
  // The generator: the Python suite's cases, imported, not copied (a case added there is read here too).
  const GENERATE = `
import json, sys
from pathlib import Path
sys.path[:0] = ["tests", "tests/hostile"]
import test_hostile_sidecar as h
from leafcube.build import build_in_memory
from props_maps import designed_map, standard_props
out = Path(sys.argv[1])
bsp = designed_map(out)
arrays = standard_props(build_in_memory(bsp).arrays)
index = {"lying": [], "fine": []}
for case_id, edit, words in h.LYING_PROPS:
    for compression in ("none", "zstd"):
        h._write_props(bsp, edit(arrays), out / f"{case_id}-{compression}", compression)
    index["lying"].append({"id": case_id, "words": list(words)})
fine = {"fixture": arrays, "empty-mesh": h._rows("bakedMeshes", {2: (7, 0), 3: (7, 4)})(arrays),
        "gaps": h._rows("propBaked", {1: (0, 2), 4: (3, 1)})(arrays)}
for name, changed in fine.items():
    h._write_props(bsp, changed, out / name)
    index["fine"].append(name)
(out / "index.json").write_text(json.dumps(index))
`;
  let tmp;
  let skipReason = null;
  let index = { lying: [], fine: [] };
  let load;

  before(async () => {
    const { existsSync } = await import('node:fs');
    if (!existsSync(PYTHON)) {
      if (IN_CI) throw new Error(`${PYTHON} not found: CI must run the lying-props cases`);
      skipReason = `${PYTHON} not found (make the .venv to run the Python suite's lying sidecars)`;
      return;
    }
    ({ loadSidecar: load } = await import('../src/node.js'));
    tmp = await mkdtemp(path.join(tmpdir(), 'leafcube-lying-props-'));
    await new Promise((resolve, reject) => {
      execFile(PYTHON, ['-c', GENERATE, tmp], { cwd: REPO }, (error, _stdout, stderr) =>
        (error ? reject(new Error(`the lying-props generator failed: ${stderr}`)) : resolve(undefined)));
    });
    const { readFile } = await import('node:fs/promises');
    index = JSON.parse(await readFile(path.join(tmp, 'index.json'), 'utf8'));
  });
  after(() => (tmp === undefined ? undefined : rm(tmp, { recursive: true, force: true })));

  it('refuses every LYING_PROPS case (plain and zstd) naming the array and row, with the Python words', async (t) => {
    if (skipReason !== null) return t.skip(skipReason);
    assert.ok(index.lying.length >= 15, `${index.lying.length} cases`);
    for (const { id, words } of index.lying) {
      for (const compression of ['none', 'zstd']) {
        const sidecar = await load(path.join(tmp, `${id}-${compression}`), { verifySha256: true });
        sidecar.findLeaf(0, 0, 0); // the lookups never follow a prop index: the sidecar loads
        const ok = (e) => e instanceof SidecarError && e.code === 'index' && e.message.startsWith('AmbientSidecar: ') &&
          words.every((w) => e.message.includes(w));
        assert.throws(() => sidecar.staticProps, ok, `${id} (${compression}): ${words.join(' | ')}`);
      }
    }
  });

  // test_a_manifest_that_disagrees_with_the_prop_arrays: its four manifest edits (inline parameters there, so
  // repeated here) on the fixture's manifest, and its words.
  const DISAGREE = [
    ['no-models', (p) => Object.assign(p, { models: [], modelFiles: [] }), 'index', ['arrays.propInfo[0, 0]', '0-entry', 'found 0']],
    ['one-model-short', (p) => { p.models.pop(); p.modelFiles.pop(); }, 'index',
      ['arrays.propInfo[1, 0]', '1-entry staticProps.models (0..0)', 'found 1']],
    ['source-counts', (p) => Object.assign(p.lightingOriginSources, { stored: 3, illumposition: 1 }), 'manifest',
      ['staticProps.lightingOriginSources', 'propInfo[:, 3] holds']],
    ['baked-count', (p) => { p.baked.props = 5; }, 'manifest', ['staticProps.baked.props', '2 baked props', 'says 5']],
  ];
  it('refuses a manifest whose staticProps disagree with the prop arrays, and reads what Python reads', async (t) => {
    if (skipReason !== null) return t.skip(skipReason);
    const { readFile } = await import('node:fs/promises');
    const fixture = path.join(tmp, 'fixture');
    const manifest = JSON.parse(await readFile(path.join(fixture, 'manifest.json'), 'utf8'));
    const stored = await readFile(path.join(fixture, 'arrays.bin'));
    for (const [id, edit, code, words] of DISAGREE) {
      const m = clone(manifest);
      edit(m.staticProps);
      const sidecar = parseSidecar(m, stored);
      assert.throws(() => sidecar.staticProps, (e) => e instanceof SidecarError && e.code === code &&
        words.every((w) => e.message.includes(w)), id);
    }
    assert.deepEqual(index.fine, ['fixture', 'empty-mesh', 'gaps']);
    for (const name of index.fine) {
      const props = (await load(path.join(tmp, name), { verifySha256: true })).staticProps;
      assert.equal(props.count, 6, name);
      assert.equal(props.baked.length, 12, name);
    }
  });
});

describe('lazily decoded sample colours (decoded on a leaf\'s first lookup, not at load)', () => {
  // Every uint8 colour and int8 exponent is valid, so no check waits for the decode: the only index the decode
  // reads by, each row's sample range, is still refused at load, before any lookup.
  it('refuses a sample range one past the end at load; a range ending at the last sample reads exactly it', async () => {
    const past = clone(TREE);
    past.leafAmbient[3] = [3, 2, 2];
    const p = await buildSidecar(past);
    assert.throws(() => parseSidecar(p.manifest, p.stored), ERR(/leafAmbient row 3 names samples 2\.\.4, outside \[0, 3\)/, 'index'));
    const whole = clone(TREE);
    whole.leafAmbient[1] = [1, 0, 3];
    const w = await buildSidecar(whole);
    const s = parseSidecar(w.manifest, w.stored);
    const out = new Float32Array(18);
    for (const [x, y, z] of [[10, 30, 0], [-10, 0, 40], [60, 60, 60]]) {
      const ref = referenceLookup(whole, x, y, z);
      assert.equal(s.sampleAmbientCube(x, y, z, out), ref.lit);
      assert.deepEqual(Array.from(out), Array.from(ref.cube), `at ${[x, y, z]}`);
    }
  });

  it('rows naming overlapping sample ranges keep the decoded colours under 2 * S samples, with the spec\'s bits', async () => {
    // 600 rows, each a different prefix of S = 300 samples: decoded one array per range, that would be 600 * 150
    // samples (13 MB); the decode switches to one [S, 18] array once the ranges pass S samples.
    const S = 300;
    let seed = 77;
    const byte = () => (seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) >>> 24;
    const tree = clone(TREE);
    tree.samplePositions = Array.from({ length: S }, () => [byte(), byte(), byte()]);
    tree.sampleColors = Array.from({ length: S }, () => Array.from({ length: 6 }, () => [byte(), byte(), byte()]));
    tree.sampleExponents = Array.from({ length: S }, () => Array.from({ length: 6 }, () => (byte() % 32) - 16));
    for (let r = 0; r < 600; r++) {
      tree.leafBounds.push(tree.leafBounds[1]);
      tree.leafAmbient.push([1, 0, 1 + (r % S)]);
    }
    const { manifest, stored } = await buildSidecar(tree);
    const s = parseSidecar(manifest, stored);
    const out = new Float32Array(18);
    const [x, y, z] = [10, 30, 0]; // in leaf 1, whose bounds every added row borrows
    const before = process.memoryUsage().arrayBuffers;
    for (let leaf = 4; leaf < tree.leafAmbient.length; leaf++) {
      assert.equal(s.sampleAmbientCubeInLeaf(leaf, x, y, z, out), true);
      // The literal spec for this row: referenceLookup with leaf 1 given the row's samples.
      const ref = referenceLookup({ ...tree, leafAmbient: [tree.leafAmbient[0], tree.leafAmbient[leaf], ...tree.leafAmbient.slice(2)] }, x, y, z);
      assert.ok(Array.from(out).every((v, j) => Object.is(v, ref.cube[j])), `row ${leaf}`);
    }
    const grown = process.memoryUsage().arrayBuffers - before;
    assert.ok(grown < 4 * S * 144, `decoded colours grew the array buffers by ${grown} bytes`);
  });

  it('any colour and exponent bytes give the literal spec\'s cube (random bytes, every int8 exponent)', async () => {
    let seed = 4242;
    const byte = () => (seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) >>> 24;
    const out = new Float32Array(18);
    for (let round = 0; round < 8; round++) {
      const tree = clone(TREE);
      tree.sampleColors = tree.sampleColors.map((faces) => faces.map((rgb) => rgb.map(() => byte())));
      tree.sampleExponents = tree.sampleExponents.map((faces) => faces.map(() => byte() - 128));
      const { manifest, stored } = await buildSidecar(tree);
      const s = parseSidecar(manifest, stored);
      for (const [x, y, z] of [[-10, 0, 0], [10, 30, 0], [10, 0, 0], [-10, 0, 40], [0, 16, -64], [63, -63, 63]]) {
        const ref = referenceLookup(tree, x, y, z);
        assert.equal(s.sampleAmbientCube(x, y, z, out), ref.lit);
        // Object.is per value: an overflow to Infinity or a 0 / 0 NaN must match the spec's too.
        assert.ok(Array.from(out).every((v, j) => Object.is(v, ref.cube[j])), `round ${round} at ${[x, y, z]}: ${out} vs ${ref.cube}`);
      }
    }
  });
});
