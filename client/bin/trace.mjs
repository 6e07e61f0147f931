#!/usr/bin/env node
/**
 * trace.mjs: look up many points in a sidecar and write a leafcube.trace msgpack.
 *
 *   node client/bin/trace.mjs SIDECAR_DIR POINTS.f64 -o TRACE.msgpack [--no-verify]
 *
 * POINTS.f64 holds raw little-endian float64 x, y, z triples in Source units. The sidecar is read from disk with
 * the core module only (no three.js); its sha256 sums are verified unless --no-verify. One summary line goes to
 * stderr. Exit codes: 0 done, 2 bad input (usage, missing file, bad points length, bad sidecar), 1 anything else.
 */

import { readFile, stat, writeFile } from 'node:fs/promises';
import path from 'node:path';
import process from 'node:process';

import { parseManifest, parseSidecarAsync } from '../src/core.js';
import { LookupRecorder } from '../src/recorder.js';

const USAGE = `usage: trace.mjs SIDECAR_DIR POINTS.f64 -o TRACE.msgpack [--no-verify]

Looks up every point of POINTS.f64 (raw little-endian float64 x, y, z triples, Source units) in the sidecar
SIDECAR_DIR (manifest.json + arrays.bin or arrays.bin.zst) and writes a leafcube.trace msgpack.

  -o, --output FILE   where to write the trace (required)
  --no-verify         skip the sha256 checks of the sidecar
  -h, --help          show this help

Exit status: 0 done, 2 bad input, 1 unexpected failure.`;

/** An error that exits with status 2 and a one-line message. */
class InputError extends Error {}

/**
 * @param {string[]} argv
 * @returns {{ help: true } | { help: false, sidecarDir: string, pointsPath: string, output: string, verify: boolean }}
 */
function parseArgs(argv) {
  const positional = [];
  let output = null;
  let verify = true;
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === '-h' || arg === '--help') return { help: true };
    if (arg === '-o' || arg === '--output') {
      if (i + 1 >= argv.length) throw new InputError(`${arg} needs a file name`);
      output = argv[++i];
    } else if (arg.startsWith('--output=')) {
      output = arg.slice('--output='.length);
    } else if (arg === '--no-verify') {
      verify = false;
    } else if (arg.startsWith('-') && arg !== '-') {
      throw new InputError(`unknown option ${arg} (see --help)`);
    } else {
      positional.push(arg);
    }
  }
  if (positional.length !== 2) throw new InputError('expected SIDECAR_DIR and POINTS.f64 (see --help)');
  if (!output) throw new InputError('missing -o TRACE.msgpack (see --help)');
  return { help: false, sidecarDir: positional[0], pointsPath: positional[1], output, verify };
}

/**
 * Read a whole input file, after checking it is a regular file of an acceptable size (a FIFO
 * would block, and a buffer of the wrong size is refused before it is read).
 * @param {string} file
 * @param {string} what
 * @param {{ maxBytes?: number, exactBytes?: number }} [limits]
 */
async function readInput(file, what, limits = {}) {
  try {
    const info = await stat(file);
    if (!info.isFile()) throw new InputError(`${what} ${file} is not a regular file`);
    if (limits.maxBytes !== undefined && info.size > limits.maxBytes) {
      throw new InputError(`${what} ${file}: ${info.size} bytes, over the ${limits.maxBytes}-byte limit`);
    }
    if (limits.exactBytes !== undefined && info.size !== limits.exactBytes) {
      throw new InputError(`${what} ${file}: expected ${limits.exactBytes} bytes (manifest), found ${info.size}`);
    }
    return await readFile(file);
  } catch (e) {
    if (e instanceof InputError) throw e;
    const err = /** @type {NodeJS.ErrnoException} */ (e);
    throw new InputError(`cannot read ${what} ${file}: ${err.code === 'ENOENT' ? 'no such file' : err.message}`);
  }
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  if (args.help) {
    process.stdout.write(`${USAGE}\n`);
    return;
  }

  const manifestPath = path.join(args.sidecarDir, 'manifest.json');
  const manifestBytes = await readInput(manifestPath, 'manifest', { maxBytes: 1 << 20 });
  let manifest;
  try {
    manifest = parseManifest(manifestBytes);
  } catch (e) {
    throw new InputError(`${manifestPath}: ${/** @type {Error} */ (e).message}`);
  }
  const uri = manifest.buffer.uri;
  if (path.basename(uri) !== uri || uri.startsWith('.')) {
    throw new InputError(`${manifestPath}: buffer.uri ${JSON.stringify(uri)} is not a plain file name`);
  }
  const bufferBytes = await readInput(path.join(args.sidecarDir, uri), 'buffer', {
    exactBytes: manifest.buffer.storedByteLength,
  });

  let sidecar;
  try {
    sidecar = await parseSidecarAsync(manifestBytes, bufferBytes, { verifySha256: args.verify });
  } catch (e) {
    throw new InputError(`${args.sidecarDir}: ${/** @type {Error} */ (e).message}`);
  }

  const pointBytes = await readInput(args.pointsPath, 'points');
  if (pointBytes.byteLength % 24 !== 0) {
    throw new InputError(`${args.pointsPath}: ${pointBytes.byteLength} bytes is not a multiple of 24 ` +
      '(float64 x, y, z triples)');
  }
  const n = pointBytes.byteLength / 24;
  const view = new DataView(pointBytes.buffer, pointBytes.byteOffset, pointBytes.byteLength);

  const recorder = new LookupRecorder(sidecar, { initialCapacity: Math.max(1, n) });
  let lit = 0;
  for (let i = 0; i < n; i++) {
    const o = 24 * i;
    if (recorder.record(sidecar, view.getFloat64(o, true), view.getFloat64(o + 8, true), view.getFloat64(o + 16, true))) {
      lit++;
    }
  }
  const trace = recorder.toMsgpack();
  await writeFile(args.output, trace);
  const leafs = new Set(recorder.leaf).size;
  process.stderr.write(
    `trace: ${n} points (${lit} lit, ${n - lit} unlit, ${leafs} leafs) in ${args.sidecarDir} ` +
      `[manifest ${sidecar.manifestSha256?.slice(0, 12)}] -> ${args.output} (${trace.byteLength} bytes)\n`,
  );
}

main().catch((e) => {
  if (e instanceof InputError) {
    process.stderr.write(`trace: ${e.message}\n`);
    process.exitCode = 2;
  } else {
    process.stderr.write(`trace: unexpected failure: ${e?.stack ?? e}\n`);
    process.exitCode = 1;
  }
});
