#!/usr/bin/env node
/**
 * Issue 16's browser row: time and bytes from the first fetch to the first `computeLighting` answer, in headless
 * Chromium, for the sidecar (zstd, decoded by fzstd or DecompressionStream; uncompressed, served as it is or with
 * Content-Encoding gzip, br or zstd) and for the BSP-reading peer (./bsp_peer.js: range requests or the whole
 * file), side by side: the variants alternate within every repetition, on this one machine.
 *
 * Usage: node bench/first_answer/run.mjs OUT.json [--quick] [--map BSP] [--point x,y,z] [--variants A,B,...]
 *   [--baseline DIR] [--cold N] [--warm N] [--serve]
 * (`--variants`: only these of ALL_VARIANTS, e.g. `mem-identity,mem-identity@head,mem-bsp` for the in-memory row;
 * `--baseline`: the client/src folder the @head variants load, instead of the last commit's (an old-vs-new
 * comparison of one change while others are uncommitted); `--cold` / `--warm`: repetitions; `--serve`: only serve
 * the page and the files, for a look by hand, until interrupted)
 *
 * Builds the map's sidecars with the checkout's `leafcube build` (a temporary folder), serves them, the BSP and the
 * page from 127.0.0.1 (cross-origin isolated, so the page's timer has 5 us steps; Cache-Control max-age so a warm
 * fetch is a cache hit; Range support for the BSP), and launches /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides)
 * through playwright-core. Cold: a new browser context (empty cache) per run, the page's modules loaded before the
 * clock starts. Warm: one page, each variant once to fill the cache, then repeated. Bytes are the response bodies
 * the server sent during a run. Every variant's answer must equal the uncompressed sidecar's bit for bit, and the
 * peer is checked against the sidecar at many points (`checkPeer`). Writes the JSON `bench/run.py` stores under
 * `first_answer`; prints progress to stderr.
 */

import { spawnSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { createServer } from 'node:http';
import { tmpdir } from 'node:os';
import { dirname, extname, join, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';
import { brotliCompressSync, constants as zc, gzipSync } from 'node:zlib';

const HERE = dirname(fileURLToPath(import.meta.url));
const REPO = resolve(HERE, '../..');
const CHROMIUM = process.env.LEAFCUBE_CHROMIUM ?? '/usr/bin/chromium';
const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-background-networking', '--disable-component-update',
  '--disable-sync', '--no-first-run'];
const ALL_VARIANTS = ['sidecar-fzstd', 'sidecar-dszstd', 'sidecar-identity', 'sidecar-gzip', 'sidecar-br', 'sidecar-ce-zstd',
  'bsp-range', 'bsp-whole', 'mem-fzstd', 'mem-identity', 'mem-bsp', 'sidecar-fzstd@head', 'sidecar-identity@head',
  'sidecar-br@head', 'mem-identity@head'];
const TYPES = { '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript', '.json': 'application/json' };

const argv = process.argv.slice(2);
const outPath = argv[0];
if (!outPath || outPath.startsWith('--')) {
  process.stderr.write('usage: node bench/first_answer/run.mjs OUT.json [--quick] [--map BSP] [--point x,y,z]\n');
  process.exit(2);
}
const option = (/** @type {string} */ name) => {
  const i = argv.indexOf(name);
  return i < 0 ? null : argv[i + 1];
};
const quick = argv.includes('--quick');
const mapPath = resolve(option('--map') ?? join(REPO, '..', 'shared', 'maps', 'pcollab_26_iambread_test.bsp'));
// pcollab's info_player_start (-144 24 1), at eye height.
const point = /** @type {[number, number, number]} */ ((option('--point') ?? '-144,24,65').split(',').map(Number));
const coldReps = Number(option('--cold') ?? (quick ? 3 : 9));
const warmReps = Number(option('--warm') ?? (quick ? 5 : 21));
const only = option('--variants');
const variants = only === null ? ALL_VARIANTS : only.split(',');
for (const v of variants) if (!ALL_VARIANTS.includes(v)) throw new Error(`--variants: unknown variant ${v} (one of ${ALL_VARIANTS.join(', ')})`);
const baseline = option('--baseline');
const log = (/** @type {string} */ s) => process.stderr.write(`first_answer: ${s}\n`);

/** @param {number[]} v */
function summary(v) {
  const s = [...v].sort((a, b) => a - b);
  const n = s.length;
  return { median: n % 2 ? s[(n - 1) / 2] : (s[n / 2 - 1] + s[n / 2]) / 2, min: s[0], max: s[n - 1], n };
}

// ---- the sidecars and their encodings ----
const work = mkdtempSync(join(tmpdir(), 'leafcube-first-answer-'));
mkdirSync(join(work, 'baseline'));
const leafcube = join(REPO, '.venv', 'bin', 'leafcube');
for (const [dir, extra] of [['raw', []], ['zst', ['--compress', 'zstd']]]) {
  const r = spawnSync(leafcube, ['build', mapPath, '-o', join(work, dir), '-q', ...extra], { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`leafcube build ${mapPath} failed: ${r.stderr}`);
}
// The client of the last commit (or --baseline), for the @head variants (a change of the client measured side by side).
const archive = baseline === null
  ? spawnSync('sh', ['-c', `git -C "${REPO}" archive HEAD client/src | tar -x -C "${join(work, 'baseline')}"`], { encoding: 'utf8' })
  : spawnSync('sh', ['-c', `mkdir -p "${join(work, 'baseline', 'client')}" && cp -r "${resolve(baseline)}" "${join(work, 'baseline', 'client', 'src')}"`], { encoding: 'utf8' });
if (archive.status !== 0) throw new Error(`the baseline client failed: ${archive.stderr}`);
const file = (/** @type {string} */ p) => readFileSync(join(work, p));
const raw = { manifest: file('raw/manifest.json'), arrays: file('raw/arrays.bin') };
const zst = { manifest: file('zst/manifest.json'), arrays: file('zst/arrays.bin.zst') };
const gz = (/** @type {Buffer} */ b) => gzipSync(b, { level: 9 });
const br = (/** @type {Buffer} */ b) => brotliCompressSync(b, { params: { [zc.BROTLI_PARAM_QUALITY]: 11, [zc.BROTLI_PARAM_SIZE_HINT]: b.length } });
const bsp = readFileSync(mapPath);
/** @type {Record<string, { body: Buffer, encoding: string | null }>} the /data/ files, by path */
const data = {
  '/data/identity/zst/manifest.json': { body: zst.manifest, encoding: null },
  '/data/identity/zst/arrays.bin.zst': { body: zst.arrays, encoding: null },
  '/data/identity/raw/manifest.json': { body: raw.manifest, encoding: null },
  '/data/identity/raw/arrays.bin': { body: raw.arrays, encoding: null },
  '/data/gzip/raw/manifest.json': { body: gz(raw.manifest), encoding: 'gzip' },
  '/data/gzip/raw/arrays.bin': { body: gz(raw.arrays), encoding: 'gzip' },
  '/data/br/raw/manifest.json': { body: br(raw.manifest), encoding: 'br' },
  '/data/br/raw/arrays.bin': { body: br(raw.arrays), encoding: 'br' },
  // The sidecar's own zstd frame is arrays.bin compressed: served as arrays.bin with Content-Encoding zstd.
  '/data/zstd/raw/manifest.json': { body: raw.manifest, encoding: null },
  '/data/zstd/raw/arrays.bin': { body: zst.arrays, encoding: 'zstd' },
  '/data/identity/map.bsp': { body: bsp, encoding: null },
};

// ---- the server ----
let bytesSent = 0;
/** @type {Set<string>} */
const acceptEncodings = new Set();
const server = createServer((req, res) => {
  const path = decodeURIComponent(new URL(req.url ?? '/', 'http://x').pathname);
  const headers = {
    'Cross-Origin-Opener-Policy': 'same-origin',
    'Cross-Origin-Embedder-Policy': 'require-corp',
    'Cross-Origin-Resource-Policy': 'same-origin',
    'Cache-Control': 'public, max-age=3600',
  };
  const send = (/** @type {number} */ status, /** @type {Buffer} */ body, /** @type {Record<string, string>} */ more) => {
    res.writeHead(status, { ...headers, ...more, 'Content-Length': String(body.length) });
    res.end(body);
    bytesSent += body.length;
  };
  const entry = data[path];
  if (entry !== undefined) {
    if (path.startsWith('/data/identity/raw/') || path.startsWith('/data/identity/zst/')) acceptEncodings.add(String(req.headers['accept-encoding']));
    const etag = `"${createHash('sha256').update(entry.body).digest('hex').slice(0, 16)}"`;
    const more = { 'Content-Type': path.endsWith('.json') ? 'application/json' : 'application/octet-stream', ETag: etag };
    if (entry.encoding) Object.assign(more, { 'Content-Encoding': entry.encoding, Vary: 'Accept-Encoding' });
    if (path.endsWith('.bsp')) more['Accept-Ranges'] = 'bytes';
    const range = /^bytes=(\d+)-(\d+)$/.exec(String(req.headers.range ?? ''));
    if (range && path.endsWith('.bsp')) {
      const from = Number(range[1]);
      const to = Math.min(Number(range[2]), entry.body.length - 1);
      send(206, entry.body.subarray(from, to + 1), { ...more, 'Content-Range': `bytes ${from}-${to}/${entry.body.length}` });
    } else {
      send(200, entry.body, more);
    }
    return;
  }
  const full = path.startsWith('/baseline/') ? resolve(work, `.${path}`) : resolve(REPO, `.${path}`);
  const allowed = [join(REPO, 'client', 'src'), join(REPO, 'client', 'node_modules'), HERE, join(work, 'baseline', 'client', 'src')]
    .some((d) => full.startsWith(d + sep));
  try {
    if (!allowed) throw new Error('not served');
    send(200, readFileSync(full), { 'Content-Type': TYPES[/** @type {keyof TYPES} */ (extname(full))] ?? 'application/octet-stream' });
  } catch {
    send(404, Buffer.from('not found'), { 'Content-Type': 'text/plain' });
  }
});
await new Promise((ok) => server.listen(0, '127.0.0.1', () => ok(undefined)));
const address = /** @type {import('node:net').AddressInfo} */ (server.address());
const pageUrl = `http://127.0.0.1:${address.port}/bench/first_answer/index.html`;
if (argv.includes('--serve')) {
  log(`serving ${pageUrl} (and /data/...) until interrupted`);
  await new Promise(() => {});
}

// ---- the browser ----
const { chromium } = await import(join(REPO, 'client', 'node_modules', 'playwright-core', 'index.mjs'));
const browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: CHROMIUM_ARGS });
log(`${browser.version()} on ${pageUrl}, point ${point.join(' ')}`);

/** @param {import('playwright-core').Page} page */
async function openPage(page) {
  await page.goto(pageUrl);
  await page.waitForFunction(() => /** @type {any} */ (window).firstAnswerReady === true, null, { timeout: 30000 });
}

/**
 * One timed run in `page`, with the bytes the server sent meanwhile.
 * @param {import('playwright-core').Page} page
 * @param {string} variant
 */
async function run(page, variant) {
  bytesSent = 0;
  const r = await page.evaluate(([v, p]) => /** @type {any} */ (window).firstAnswer(v, p), [variant, point]);
  return { ...r, bytes: bytesSent };
}

/** @type {Record<string, { cold: number[], warm: number[], coldBytes: number[], warmBytes: number[], resources?: any, unsupported?: string }>} */
const times = Object.fromEntries(variants.map((v) => [v, { cold: [], warm: [], coldBytes: [], warmBytes: [] }]));
/** @type {Record<string, any>} */
const answers = {};
const rotate = (/** @type {number} */ k) => variants.map((_, i) => variants[(i + k) % variants.length]);
let info = null;
/** @type {{ points: number, mismatches: number }} */
let check = { points: 0, mismatches: -1 };
try {
  for (let rep = 0; rep < coldReps; rep++) {
    for (const variant of rotate(rep)) {
      const context = await browser.newContext();
      try {
        const page = await context.newPage();
        await openPage(page);
        info ??= await page.evaluate(() => /** @type {any} */ (window).firstAnswerInfo);
        const r = await run(page, variant);
        if (r.unsupported) {
          times[variant].unsupported = r.unsupported;
          continue;
        }
        times[variant].cold.push(r.ms);
        times[variant].coldBytes.push(r.bytes);
        times[variant].resources = r.resources;
        answers[variant] = r.answer;
      } finally {
        await context.close();
      }
    }
    log(`cold repetition ${rep + 1} of ${coldReps}`);
  }
  const context = await browser.newContext();
  const page = await context.newPage();
  await openPage(page);
  for (const variant of variants) await run(page, variant); // fills the cache, warms the code
  for (let rep = 0; rep < warmReps; rep++) {
    for (const variant of rotate(rep)) {
      if (times[variant].unsupported) continue;
      const r = await run(page, variant);
      times[variant].warm.push(r.ms);
      times[variant].warmBytes.push(r.bytes);
      if (JSON.stringify(r.answer) !== JSON.stringify(answers[variant])) answers[`${variant} (warm)`] = r.answer;
    }
  }
  log(`warm: ${warmReps} repetitions`);
  // The peer against the sidecar: the point, then a seeded spread over the world model's bounds.
  let seed = 7;
  const rnd = () => (seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32;
  const points = [point];
  for (let i = 0; i < (quick ? 2000 : 20000); i++) points.push([-4096 + 8192 * rnd(), -4096 + 8192 * rnd(), -2048 + 4096 * rnd()]);
  check = await page.evaluate((p) => /** @type {any} */ (window).checkPeer(p), points);
  await context.close();
} finally {
  await browser.close();
  server.close();
  rmSync(work, { recursive: true, force: true });
}

// The uncompressed sidecar's answer (the in-memory one's when only in-memory variants ran).
const referenceVariant = 'sidecar-identity' in answers ? 'sidecar-identity' : 'mem-identity';
const reference = JSON.stringify(answers[referenceVariant]);
const mismatched = Object.keys(answers).filter((k) => JSON.stringify(answers[k]) !== reference);
const out = {
  map: mapPath.split(sep).pop(),
  point,
  browser: browser.version(),
  userAgent: info?.userAgent ?? null,
  crossOriginIsolated: info?.crossOriginIsolated ?? null,
  decompressionStreamZstd: info?.dsZstd ?? null,
  acceptEncoding: [...acceptEncodings],
  reps: { cold: coldReps, warm: warmReps },
  sizes: {
    bsp: bsp.length,
    manifest: raw.manifest.length,
    manifestZst: zst.manifest.length,
    arrays: raw.arrays.length,
    arraysZst: zst.arrays.length,
    gzip: { manifest: data['/data/gzip/raw/manifest.json'].body.length, arrays: data['/data/gzip/raw/arrays.bin'].body.length },
    br: { manifest: data['/data/br/raw/manifest.json'].body.length, arrays: data['/data/br/raw/arrays.bin'].body.length },
  },
  answer: answers[referenceVariant] ?? null,
  mismatched,
  peerCheck: check,
  variants: Object.fromEntries(variants.map((v) => {
    const t = times[v];
    if (t.unsupported) return [v, { unsupported: t.unsupported }];
    return [v, { coldMs: summary(t.cold), warmMs: summary(t.warm), coldBytes: summary(t.coldBytes), warmBytes: summary(t.warmBytes), resources: t.resources }];
  })),
};
writeFileSync(outPath, `${JSON.stringify(out, null, 1)}\n`);
log(`wrote ${outPath}; answers that differ from the uncompressed sidecar's: ${mismatched.length ? mismatched.join(', ') : 'none'}; ` +
  `peer check ${check.mismatches} of ${check.points}`);
