/**
 * The first-answer bench page: `window.firstAnswer(variant, point)` times one way from the first fetch to the first
 * `computeLighting` answer at `point` (Source units) and returns the time, the answer (every LightingResult field)
 * and what the page saw of the transfer (resource timing). `window.checkPeer(points)` compares the BSP peer with the
 * sidecar at many points. Variants (run.mjs serves the URLs):
 * - `sidecar-fzstd` / `sidecar-dszstd`: the zstd sidecar, decoded by fzstd / by DecompressionStream('zstd');
 * - `sidecar-identity`, `sidecar-gzip`, `sidecar-br`, `sidecar-ce-zstd`: the uncompressed sidecar, served as it is
 *   or with that Content-Encoding (decoded natively by the browser);
 * - `bsp-range` / `bsp-whole`: the BSP peer (./bsp_peer.js) with range requests / the whole file;
 * - `mem-fzstd`, `mem-identity`, `mem-bsp`: from bytes already in memory (fetched before the clock starts) to the
 *   answer: the loader's parse of the zstd / uncompressed sidecar, the peer over the whole file;
 * - any `sidecar-` variant with `@head`: the same with the client of the last commit (run.mjs serves it under
 *   /baseline/), to measure a change of loader.js or buffer.js side by side.
 *
 * @module bench/first_answer/page
 */

import * as loaderNow from '/client/src/loader.js';
import * as coreNow from '/client/src/core.js';
import * as loaderHead from '/baseline/client/src/loader.js';
import * as coreHead from '/baseline/client/src/core.js';
import { firstAnswerFromBsp, rangeReader, wholeFileReader } from './bsp_peer.js';

const FIELDS = ['ambientCube', 'cube', 'index', 'type', 'position', 'direction', 'color', 'attenuation', 'cone', 'score', 'styleMask'];

/** @param {import('/client/src/core.js').LightingResult} r every field, typed arrays as hex of their bytes (bit-exact comparison) */
function answerOf(r) {
  const hex = (/** @type {ArrayBufferView} */ a) => Array.from(new Uint8Array(a.buffer, a.byteOffset, a.byteLength), (b) => b.toString(16).padStart(2, '0')).join('');
  /** @type {Record<string, unknown>} */
  const out = { leaf: r.leaf, lit: r.lit, count: r.count, folded: r.folded, candidates: r.candidates };
  for (const f of FIELDS) out[f] = hex(/** @type {any} */ (r)[f]);
  return out;
}

const SIDECAR_URLS = {
  'sidecar-fzstd': '/data/identity/zst/',
  'sidecar-dszstd': '/data/identity/zst/',
  'sidecar-identity': '/data/identity/raw/',
  'sidecar-gzip': '/data/gzip/raw/',
  'sidecar-br': '/data/br/raw/',
  'sidecar-ce-zstd': '/data/zstd/raw/',
};
// One URL per BSP variant (the server ignores the query), so that no variant's warm runs hit a cache entry another
// variant filled (Chromium answers a range request from a whole cached file).
const BSP_URL = { 'bsp-range': '/data/identity/map.bsp?range', 'bsp-whole': '/data/identity/map.bsp?whole', 'mem-bsp': '/data/identity/map.bsp?mem' };

/**
 * @param {string} variant
 * @param {[number, number, number]} point
 */
async function firstAnswer(variant, point) {
  const head = variant.endsWith('@head');
  const { AmbientSidecarLoader } = head ? loaderHead : loaderNow;
  const { LightingResult, createDecompressionStreamZstdDecoder, isDecompressionStreamZstdSupported } = head ? coreHead : coreNow;
  if (head) variant = variant.slice(0, -'@head'.length);
  const [x, y, z] = point;
  performance.clearResourceTimings();
  let result;
  let t0;
  let t1;
  if (variant in SIDECAR_URLS) {
    const loader = new AmbientSidecarLoader();
    if (variant === 'sidecar-dszstd') {
      if (!isDecompressionStreamZstdSupported()) return { variant, unsupported: "DecompressionStream('zstd') is not supported here" };
      loader.setZstdDecoder(createDecompressionStreamZstdDecoder());
    }
    t0 = performance.now();
    const sidecar = await loader.loadAsync(/** @type {any} */ (SIDECAR_URLS)[variant]);
    result = sidecar.computeLighting(x, y, z, new LightingResult());
    t1 = performance.now();
  } else if (variant === 'bsp-range' || variant === 'bsp-whole') {
    t0 = performance.now();
    ({ result } = await firstAnswerFromBsp(variant === 'bsp-range' ? rangeReader(BSP_URL[variant]) : wholeFileReader(BSP_URL[variant]), x, y, z));
    t1 = performance.now();
  } else if (variant === 'mem-fzstd' || variant === 'mem-identity') {
    const dir = variant === 'mem-fzstd' ? '/data/identity/zst/' : '/data/identity/raw/';
    const [manifest, stored] = await Promise.all([`${dir}manifest.json`, `${dir}arrays.bin${variant === 'mem-fzstd' ? '.zst' : ''}`]
      .map(async (u) => (await fetch(u)).arrayBuffer()));
    t0 = performance.now();
    const sidecar = await new AmbientSidecarLoader().parse(manifest, stored);
    result = sidecar.computeLighting(x, y, z, new LightingResult());
    t1 = performance.now();
  } else if (variant === 'mem-bsp') {
    const bytes = new Uint8Array(await (await fetch(BSP_URL[variant])).arrayBuffer());
    /** @type {import('./bsp_peer.js').ReadRanges} */
    const inMemory = async (ranges) => ranges.map(([offset, length]) => bytes.subarray(offset, offset + length));
    t0 = performance.now();
    ({ result } = await firstAnswerFromBsp(inMemory, x, y, z));
    t1 = performance.now();
  } else {
    throw new Error(`unknown variant ${variant}`);
  }
  const resources = performance.getEntriesByType('resource')
    .map((e) => /** @type {PerformanceResourceTiming} */ (e))
    .filter((e) => e.name.includes('/data/'))
    .map((e) => ({ name: new URL(e.name).pathname, transferSize: e.transferSize, encodedBodySize: e.encodedBodySize, decodedBodySize: e.decodedBodySize }));
  return { variant: head ? `${variant}@head` : variant, ms: t1 - t0, answer: answerOf(result), resources };
}

/**
 * The BSP peer (whole file) against the uncompressed sidecar at every point: how many answers differ in any bit.
 * @param {Array<[number, number, number]>} points
 */
async function checkPeer(points) {
  const { AmbientSidecarLoader } = loaderNow;
  const { LightingResult } = coreNow;
  const sidecar = await new AmbientSidecarLoader().loadAsync(SIDECAR_URLS['sidecar-identity']);
  const { peer } = await firstAnswerFromBsp(wholeFileReader(BSP_URL['mem-bsp']), ...points[0]);
  const a = new LightingResult();
  const b = new LightingResult();
  let mismatches = 0;
  for (const [x, y, z] of points) {
    await peer.computeLighting(x, y, z, a);
    sidecar.computeLighting(x, y, z, b);
    if (JSON.stringify(answerOf(a)) !== JSON.stringify(answerOf(b))) mismatches++;
  }
  return { points: points.length, mismatches };
}

Object.assign(window, {
  firstAnswer,
  checkPeer,
  firstAnswerInfo: { crossOriginIsolated: globalThis.crossOriginIsolated, dsZstd: coreNow.isDecompressionStreamZstdSupported(), userAgent: navigator.userAgent },
  firstAnswerReady: true,
});
