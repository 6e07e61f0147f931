#!/usr/bin/env node
// World-lighting benchmark in Node (sidecar format 1.1): computeLighting calls per second against the 1.0
// cube lookup (sampleAmbientCube) and findLeaf, the three loops alternated in one process on the same points,
// with client/src/core.js as it is. run.py writes the jobs file and reads the answer:
//
//   node bench/lighting_bench.mjs jobs.json results.json
//
// jobs.json: {"reps": R, "maps": [{"name", "rawDir", "sets": [{"label", "points", "checkCount",
// "expectedLights", "expectedCube", "expectedCandidates"}]}]}. The binary files are little-endian: float64
// [N, 3] points; and for the first checkCount points, from Python's compute_lighting (pipeline/leafcube/reference/lighting.py)
// at the default style values (time 0): int32 [K, 4] local-light indices, float32 [K, 18] folded cubes and
// int32 [K] candidate counts. Each set reports how many of those answers differ (lights and candidates
// exactly, the folded cube to float32 precision as `leafcube replay` compares it), and the mean candidates,
// local and folded lights per call over all N points.

import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { stats } from './lookup_loops.mjs';

const CUBE_RTOL = 2.5e-7; // pipeline/leafcube/verify/replay.py: two float32 ulps (a spot's t ** exponent)

function typed(path, Type) {
  const b = readFileSync(path);
  const bytes = new Uint8Array(new ArrayBuffer(b.byteLength));
  bytes.set(b);
  return new Type(bytes.buffer, 0, bytes.byteLength / Type.BYTES_PER_ELEMENT);
}

/** Checks the first checkCount answers against Python's; one pass over every point (also the warm-up). */
function check(core, sc, set, pts) {
  const expLights = typed(set.expectedLights, Int32Array);
  const expCube = typed(set.expectedCube, Float32Array);
  const expCand = typed(set.expectedCandidates, Int32Array);
  const out = new core.LightingResult();
  let lightMismatches = 0;
  let cubeMismatches = 0;
  let candidateMismatches = 0;
  for (let i = 0; i < set.checkCount; i++) {
    sc.computeLighting(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], out);
    let bad = false;
    for (let k = 0; k < 4; k++) if (out.index[k] !== expLights[4 * i + k]) bad = true;
    if (bad) lightMismatches++;
    bad = false;
    for (let j = 0; j < 18; j++) {
      const a = out.cube[j];
      const b = expCube[18 * i + j];
      if (!(Math.abs(a - b) <= CUBE_RTOL * Math.abs(b))) bad = true;
    }
    if (bad) cubeMismatches++;
    if (out.candidates !== expCand[i]) candidateMismatches++;
  }
  const n = pts.length / 3;
  let candidates = 0;
  let local = 0;
  let folded = 0;
  let lit = 0;
  for (let i = 0; i < n; i++) {
    sc.computeLighting(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], out);
    candidates += out.candidates;
    local += out.count;
    folded += out.folded;
    if (out.lit) lit++;
  }
  return {
    checked: set.checkCount,
    lightMismatches,
    cubeMismatches,
    candidateMismatches,
    candidatesPerCall: candidates / n,
    localPerCall: local / n,
    foldedPerCall: folded / n,
    litFraction: lit / n,
  };
}

/** Calls per second of the three loops on the same points, alternated (the order rotates per repetition). */
function measure(core, sc, pts, reps) {
  const n = pts.length / 3;
  const cube = new Float32Array(18);
  const lighting = new core.LightingResult();
  let sink = 0;
  const loops = {
    findLeaf() {
      for (let i = 0; i < n; i++) sink += sc.findLeaf(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    },
    cube() {
      for (let i = 0; i < n; i++) {
        sc.sampleAmbientCube(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], cube);
        sink += cube[0];
      }
    },
    lighting() {
      for (let i = 0; i < n; i++) {
        sc.computeLighting(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], lighting);
        sink += lighting.cube[0];
      }
    },
  };
  const names = Object.keys(loops);
  const rates = Object.fromEntries(names.map((k) => [k, []]));
  for (let r = 0; r < reps; r++) {
    for (let j = 0; j < names.length; j++) {
      const name = names[(r + j) % names.length];
      const t0 = performance.now();
      loops[name]();
      rates[name].push(n / ((performance.now() - t0) / 1000));
    }
  }
  // The ratio within each repetition (the two loops ran back to back), then its median.
  const ratios = rates.lighting.map((v, i) => v / rates.cube[i]);
  return {
    findLeafPerS: stats(rates.findLeaf),
    cubePerS: stats(rates.cube),
    lightingPerS: stats(rates.lighting),
    lightingOverCube: stats(ratios),
    points: n,
    sink,
  };
}

const [jobsPath, outPath] = process.argv.slice(2);
const jobs = JSON.parse(readFileSync(jobsPath, 'utf8'));
const result = { node: process.version, maps: [], error: null };
let core;
try {
  core = await import('../client/src/core.js');
  if (typeof core.LightingResult !== 'function') throw new Error('client/src/core.js exports no LightingResult');
} catch (e) {
  result.error = `client not usable: ${e.message}`;
  writeFileSync(outPath, JSON.stringify(result, null, 2));
  process.exit(0);
}

for (const job of jobs.maps) {
  try {
    const manifest = readFileSync(join(job.rawDir, 'manifest.json'), 'utf8');
    const b = readFileSync(join(job.rawDir, 'arrays.bin'));
    const bytes = new Uint8Array(new ArrayBuffer(b.byteLength));
    bytes.set(b);
    const sc = core.parseSidecar(manifest, bytes);
    if (typeof sc.computeLighting !== 'function') throw new Error('the parsed sidecar has no computeLighting');
    const entry = { name: job.name, formatVersion: sc.formatVersion, counts: { ...sc.counts }, sets: {} };
    for (const set of job.sets) {
      const pts = typed(set.points, Float64Array);
      entry.sets[set.label] = { ...check(core, sc, set, pts), ...measure(core, sc, pts, jobs.reps) };
    }
    result.maps.push(entry);
  } catch (e) {
    result.maps.push({ name: job.name, error: `${e.name}: ${e.message}` });
  }
}
writeFileSync(outPath, JSON.stringify(result, null, 2));
