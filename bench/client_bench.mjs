#!/usr/bin/env node
// Client benchmark in Node: sidecar load (parseSidecar: manifest JSON, checks, index validation,
// views; zstd decode when compressed) and lookups per second (findLeaf alone, and the full ambient
// cube), with client/src/core.js as it is. run.py writes the jobs file and reads the answer:
//
//   node bench/client_bench.mjs jobs.json results.json
//
// jobs.json: {"reps": {"load": R, "lookup": R}, "maps": [{"name", "rawDir", "zstDir", "points",
// "expectedLeaf", "expectedCube", "expectedLit", "checkCount"}]}; the binary files are
// little-endian float64 [N, 3] points, int32 [N] leaves, float32 [K, 18] cubes and uint8 [K] lit
// flags from leafcube's Python lookup, so each map also reports how many answers differ (0
// expected). A job may also carry "entity": {"points", "expectedLeaf", "expectedCube", "expectedLit"}
// (the map's entity origins), timed the same way. The timed loops are in lookup_loops.mjs (shared
// with the browser page).

import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { benchMap } from './lookup_loops.mjs';

const [jobsPath, outPath] = process.argv.slice(2);
const jobs = JSON.parse(readFileSync(jobsPath, 'utf8'));

/** A copy of a file's bytes in an ArrayBuffer of its own (byteOffset 0, so views need no copy). */
function readBytes(path) {
  const b = readFileSync(path);
  const out = new Uint8Array(new ArrayBuffer(b.byteLength));
  out.set(b);
  return out;
}

function typed(path, Type) {
  const bytes = readBytes(path);
  return new Type(bytes.buffer, 0, bytes.byteLength / Type.BYTES_PER_ELEMENT);
}

const result = { node: process.version, maps: [], error: null };
let core;
try {
  core = await import('../client/src/core.js');
  if (typeof core.parseSidecar !== 'function') throw new Error('client/src/core.js exports no parseSidecar');
} catch (e) {
  result.error = `client not usable: ${e.message}`;
  writeFileSync(outPath, JSON.stringify(result, null, 2));
  process.exit(0);
}

for (const job of jobs.maps) {
  try {
    const files = {
      manifestRaw: readFileSync(join(job.rawDir, 'manifest.json'), 'utf8'),
      manifestZst: readFileSync(join(job.zstDir, 'manifest.json'), 'utf8'),
      raw: readBytes(join(job.rawDir, 'arrays.bin')),
      zst: readBytes(join(job.zstDir, 'arrays.bin.zst')),
      pts: typed(job.points, Float64Array),
      expectedLeaf: typed(job.expectedLeaf, Int32Array),
      expectedCube: typed(job.expectedCube, Float32Array),
      expectedLit: typed(job.expectedLit, Uint8Array),
    };
    if (job.entity) {
      files.entity = {
        pts: typed(job.entity.points, Float64Array),
        expectedLeaf: typed(job.entity.expectedLeaf, Int32Array),
        expectedCube: typed(job.entity.expectedCube, Float32Array),
        expectedLit: typed(job.entity.expectedLit, Uint8Array),
      };
    }
    result.maps.push(benchMap(core, job, files, jobs.reps));
  } catch (e) {
    result.maps.push({ name: job.name, error: `${e.name}: ${e.message}` });
  }
}
writeFileSync(outPath, JSON.stringify(result, null, 2));
