// The timed loops of the client benchmark, shared by Node (client_bench.mjs) and headless Chromium
// (browser_bench.html) so both measure exactly the same thing. Plain ES module, no Node APIs.

export function stats(values) {
  const s = [...values].sort((a, b) => a - b);
  const mid = s.length >> 1;
  const median = s.length % 2 ? s[mid] : (s[mid - 1] + s[mid]) / 2;
  return { median, min: s[0], max: s[s.length - 1], n: s.length };
}

/**
 * parseSidecar time in ms per call: each repetition times a batch of calls long enough (>= 5 ms) for a
 * coarse clock (browsers round performance.now()), and reports the batch time / calls.
 */
export function measureLoad(core, manifestText, bytes, reps) {
  let sidecar;
  for (let i = 0; i < 3; i++) sidecar = core.parseSidecar(manifestText, bytes); // warm-up (JIT tiers)
  let inner = 1;
  for (;;) {
    const t0 = performance.now();
    for (let i = 0; i < inner; i++) sidecar = core.parseSidecar(manifestText, bytes);
    if (performance.now() - t0 >= 5 || inner >= 1 << 16) break;
    inner *= 2;
  }
  const times = [];
  for (let r = 0; r < reps; r++) {
    const t0 = performance.now();
    for (let i = 0; i < inner; i++) sidecar = core.parseSidecar(manifestText, bytes);
    times.push((performance.now() - t0) / inner);
  }
  return { sidecar, ms: stats(times), callsPerRep: inner };
}

/** Checks every leaf and the first checkCount cubes against the expected answers (also the warm-up). */
export function check(sc, pts, expectedLeaf, expectedCube, expectedLit, checkCount) {
  const n = pts.length / 3;
  let leafMismatches = 0;
  for (let i = 0; i < n; i++) {
    if (sc.findLeaf(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]) !== expectedLeaf[i]) leafMismatches++;
  }
  const out = new Float32Array(18);
  let cubeMismatches = 0;
  for (let i = 0; i < checkCount; i++) {
    const lit = sc.sampleAmbientCube(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], out);
    let bad = (lit ? 1 : 0) !== expectedLit[i];
    for (let j = 0; j < 18; j++) if (out[j] !== expectedCube[18 * i + j]) bad = true;
    if (bad) cubeMismatches++;
  }
  for (let i = 0; i < n; i++) sc.sampleAmbientCube(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], out);
  return { leafMismatches, cubeMismatches, cubeChecked: checkCount };
}

/** Lookups per second: findLeaf alone and the full cube, the two loops alternated, reps passes each. */
export function measureLookups(sc, pts, reps) {
  const n = pts.length / 3;
  const out = new Float32Array(18);
  const leafRates = [];
  const cubeRates = [];
  let sink = 0;
  for (let r = 0; r < reps; r++) {
    let t0 = performance.now();
    for (let i = 0; i < n; i++) sink += sc.findLeaf(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    leafRates.push(n / ((performance.now() - t0) / 1000));
    t0 = performance.now();
    for (let i = 0; i < n; i++) {
      sc.sampleAmbientCube(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], out);
      sink += out[0];
    }
    cubeRates.push(n / ((performance.now() - t0) / 1000));
  }
  return { findLeafPerS: stats(leafRates), cubePerS: stats(cubeRates), points: n, sink };
}

/** One map: load both sidecars (bytes given), check, time lookups. */
export function benchMap(core, job, files, reps) {
  const loadRaw = measureLoad(core, files.manifestRaw, files.raw, reps.load);
  const loadZst = measureLoad(core, files.manifestZst, files.zst, reps.load);
  const sc = loadRaw.sidecar;
  if (typeof sc.findLeaf !== 'function' || typeof sc.sampleAmbientCube !== 'function') {
    throw new Error('the parsed sidecar has no findLeaf / sampleAmbientCube');
  }
  const result = {
    name: job.name,
    loadRawMs: loadRaw.ms,
    loadZstdMs: loadZst.ms,
    rawBytes: files.raw.byteLength,
    zstdBytes: files.zst.byteLength,
    ...check(sc, files.pts, files.expectedLeaf, files.expectedCube, files.expectedLit, job.checkCount),
    ...measureLookups(sc, files.pts, reps.lookup),
  };
  if (files.entity) { // the second point set: the map's entity origins (the real workload), cycled
    const e = files.entity;
    result.entity = {
      ...check(sc, e.pts, e.expectedLeaf, e.expectedCube, e.expectedLit, Math.min(job.checkCount, e.pts.length / 3)),
      ...measureLookups(sc, e.pts, reps.lookup),
    };
  }
  return result;
}
