// Two versions of the client side by side (bench/side_by_side.py writes the job on stdin, reads the answer on
// stdout): per map, each client parses the sidecar its own pipeline built, then findLeaf, sampleAmbientCube and
// computeLighting run over the same uniform points, the clients alternated within every repetition (medians,
// calls per second). Job: {"reps", "points", "clients": {name: core.js path}, "maps": {map: {name: sidecar dir}}}.

import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { pathToFileURL } from 'node:url';

const job = JSON.parse(readFileSync(0, 'utf8'));
const names = Object.keys(job.clients);
const clients = Object.fromEntries(
  await Promise.all(names.map(async (name) => [name, await import(pathToFileURL(job.clients[name]).href)])),
);

/** A file's bytes in an ArrayBuffer of their own (byteOffset 0). */
function readBytes(path) {
  const b = readFileSync(path);
  const out = new Uint8Array(new ArrayBuffer(b.byteLength));
  out.set(b);
  return out;
}

const median = (v) => [...v].sort((a, b) => a - b)[v.length >> 1];
let sink = 0;

const out = {};
for (const [map, dirs] of Object.entries(job.maps)) {
  const sidecars = {};
  for (const name of names) {
    const manifest = JSON.parse(readFileSync(join(dirs[name], 'manifest.json'), 'utf8'));
    sidecars[name] = clients[name].parseSidecar(manifest, readBytes(join(dirs[name], 'arrays.bin')));
  }
  // Uniform points over the leafs' bounds (the same for both clients), from a fixed seed.
  const bounds = sidecars[names[0]].arrays.leafBounds;
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < bounds.length; i += 6) {
    for (let a = 0; a < 3; a++) {
      lo[a] = Math.min(lo[a], bounds[i + a]);
      hi[a] = Math.max(hi[a], bounds[i + 3 + a]);
    }
  }
  const n = job.points;
  const p = new Float64Array(3 * n);
  let seed = 12345;
  for (let i = 0; i < 3 * n; i++) {
    seed = (seed * 16807) % 2147483647;
    p[i] = lo[i % 3] + (seed / 2147483647) * (hi[i % 3] - lo[i % 3]);
  }
  const cube = new Float32Array(18);
  const calls = {
    findLeaf: (s) => { for (let i = 0; i < n; i++) sink += s.findLeaf(p[3 * i], p[3 * i + 1], p[3 * i + 2]); },
    sampleAmbientCube: (s) => { for (let i = 0; i < n; i++) sink += +s.sampleAmbientCube(p[3 * i], p[3 * i + 1], p[3 * i + 2], cube); },
  };
  if (names.every((name) => sidecars[name].hasLights)) {
    const results = Object.fromEntries(names.map((name) => [name, new clients[name].LightingResult()]));
    calls.computeLighting = (s, name) => {
      for (let i = 0; i < n; i++) sink += s.computeLighting(p[3 * i], p[3 * i + 1], p[3 * i + 2], results[name]).cube[0];
    };
  }
  out[map] = {};
  for (const [call, run] of Object.entries(calls)) {
    const rates = Object.fromEntries(names.map((name) => [name, []]));
    for (let rep = 0; rep < job.reps + 1; rep++) {
      for (const name of rep % 2 ? [...names].reverse() : names) {
        const t0 = performance.now();
        run(sidecars[name], name);
        if (rep > 0) rates[name].push(n / ((performance.now() - t0) / 1000)); // the first is a warm-up
      }
    }
    out[map][call] = Object.fromEntries(names.map((name) => [name, median(rates[name])]));
  }
}
if (sink === 0.5) process.stderr.write(String(sink)); // keeps the loops observable
process.stdout.write(JSON.stringify(out));
