/**
 * The real-browser test: headless Debian Chromium (software WebGL2) driven by playwright-core renders spheres
 * whose patched Lambert and Standard materials are lit by ambient cubes, known ones and ones looked up in a real
 * shared map, reads every frame back with one gl.readPixels, and compares each pixel with a CPU reference of the
 * Source formula in the same colour space (NoToneMapping, sRGB output).
 *
 * Each row of nine spheres: two meshes sharing one material (different cubes), a group and its Group.clone()
 * (sharing the material), a mesh with material.clone(), and an InstancedMesh of four instances with a cube each
 * (the same material). Rows: Lambert / Standard (roughness 1, metalness 0) x known cubes / cubes of the map.
 * Views: from above (+X, +Y, +Z three poles visible), from below (-X, -Y, -Z) and from above with a directional
 * light added (Lambert checked: ambient + N.L).
 *
 * Outputs in build/browser/: grid-<view>.png (the canvas), grid-<view>-error.png (|error| x 16), report.json.
 *
 *     node --test client/test/browser/browser.test.mjs      (or: make test-browser)
 *
 * Needs /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides), .venv/bin/leafcube and the shared maps
 * (../shared/maps, LEAFCUBE_SHARED_MAPS overrides; CI=true makes their absence a failure, else the map rows skip).
 */

import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { parseSidecar } from '../../src/core.js';
import { startServer } from '../../viewer/server.mjs';
import { buildSidecar, compareView, encodePng, flipRows, launchChromium, prng, runLeafcube } from './harness.mjs';

const HERE = dirname(fileURLToPath(import.meta.url));
const CLIENT = resolve(HERE, '../..');
const REPO = resolve(CLIENT, '..');
const OUT = join(REPO, 'build', 'browser');
const LEAFCUBE = join(REPO, '.venv', 'bin', 'leafcube');
const SHARED_MAPS = process.env.LEAFCUBE_SHARED_MAPS ?? join(REPO, '..', 'shared', 'maps');
const MAP_NAME = 'itemtest';
const MAP_BSP = join(SHARED_MAPS, `${MAP_NAME}.bsp`);
const IN_CI = (process.env.CI ?? '').toLowerCase() === 'true';
const SCALE = 1 / 0.0254; // the map rows' scene is in metres

/** Tolerances in 8-bit levels. Lambert is exact up to rounding; Standard's diffuse lobe is (1 - specular albedo). */
const LAMBERT_MAX_ERROR = 3;
const STANDARD_MAX_ERROR = 8;
const POLE_MAX_ERROR = 3;

const VIEWS = [
  { name: 'above', direction: [1, 1.1, 0.9] },
  { name: 'below', direction: [-1, -1.1, -0.9] },
  { name: 'above-sun', direction: [1, 1.1, 0.9], directional: true },
];
const DIRECTIONAL = { position: [0.4, 1, 0.6], strength: 0.25 };

/** Nine known cubes per row, each face a different colour (a face or axis mix-up shows). */
function knownCubes(seed) {
  const rand = prng(seed);
  return Array.from({ length: 9 }, () => Array.from({ length: 18 }, () => 0.02 + 0.7 * rand() ** 1.5));
}

/**
 * Nine lit points of the map (leaf centres inside their own leaf, cubes in a displayable range), spread over the
 * leaf list, and their cubes by the Node client.
 */
function pickMapPoints(sidecar) {
  const { leafAmbient, leafBounds } = sidecar.arrays;
  const cube = new Float32Array(18);
  const candidates = [];
  for (let leaf = 0; leaf < sidecar.counts.leafs; leaf++) {
    if (leafAmbient[3 * leaf] !== leaf || leafAmbient[3 * leaf + 2] === 0) continue;
    const b = leafBounds.subarray(6 * leaf, 6 * leaf + 6);
    const p = [(b[0] + b[3]) / 2, (b[1] + b[4]) / 2, (b[2] + b[5]) / 2];
    if (sidecar.findLeaf(p[0], p[1], p[2]) !== leaf) continue;
    if (!sidecar.sampleAmbientCube(p[0], p[1], p[2], cube)) continue;
    const max = Math.max(...cube);
    const min = Math.min(...cube);
    if (max < 0.05 || max > 0.95 || min < 0.003) continue;
    candidates.push(p);
  }
  assert.ok(candidates.length >= 9, `only ${candidates.length} usable lit leaves in ${MAP_NAME}`);
  return Array.from({ length: 9 }, (_, i) => candidates[Math.round((i * (candidates.length - 1)) / 8)]);
}

let browser;
let server;
let page;
const consoleProblems = [];
let mapSidecar = null;
let mapPoints = null;
let mapSkipReason = null;

before(async () => {
  mkdirSync(OUT, { recursive: true });
  // The built-in sample map for the viewer (make view's default).
  const sampleDir = join(OUT, 'sample');
  mkdirSync(sampleDir, { recursive: true });
  runLeafcube(LEAFCUBE, ['sample', '-o', join(sampleDir, 'leafcube_sample.bsp')]);
  buildSidecar(LEAFCUBE, join(sampleDir, 'leafcube_sample.bsp'), join(sampleDir, 'sidecar'));
  const mounts = { '/sidecar/': join(sampleDir, 'sidecar') };
  if (existsSync(MAP_BSP)) {
    const dir = join(OUT, MAP_NAME);
    buildSidecar(LEAFCUBE, MAP_BSP, dir);
    mapSidecar = parseSidecar(readFileSync(join(dir, 'manifest.json')), readFileSync(join(dir, 'arrays.bin')));
    mapPoints = pickMapPoints(mapSidecar);
    mounts['/map/'] = dir;
  } else if (IN_CI) {
    throw new Error(`browser test: ${MAP_BSP} not found: CI must run the real-map rows`);
  } else {
    mapSkipReason = `${MAP_BSP} not found`;
  }
  server = await startServer({ root: CLIENT, mounts });
  browser = await launchChromium();
  page = await browser.context.newPage();
  page.on('console', (m) => {
    // Chromium reports readPixels itself as a performance note ("GPU stall due to ReadPixels"): not a problem.
    if (/GL Driver Message \(OpenGL, Performance/.test(m.text())) return;
    if (m.type() === 'error' || m.type() === 'warning') consoleProblems.push(`${m.type()}: ${m.text()}`);
  });
  page.on('pageerror', (e) => consoleProblems.push(`pageerror: ${e.message}`));
  page.on('response', (r) => {
    if (r.status() >= 400) consoleProblems.push(`http ${r.status()}: ${r.url()}`);
  });
  await page.goto(new URL('test/browser/index.html', server.url).href);
  await page.waitForFunction(() => window.leafcubeTestReady === true, null, { timeout: 30_000 });
});

after(async () => {
  await browser?.close();
  await server?.close();
});

describe('ambient cube materials in a real browser', () => {
  /** @type {any} */
  let result;
  const report = { views: {}, summary: {} };

  before(async () => {
    const rows = [
      { kind: 'lambert', source: 'known', cubes: knownCubes(1) },
      { kind: 'standard', source: 'known', cubes: knownCubes(2) },
    ];
    if (mapPoints) rows.push({ kind: 'lambert', source: 'map' }, { kind: 'standard', source: 'map' });
    const spec = {
      rows,
      views: VIEWS,
      directional: DIRECTIONAL,
      map: mapPoints ? { url: '/map/', points: mapPoints, scale: SCALE } : null,
    };
    const t0 = performance.now();
    result = await page.evaluate((s) => window.leafcubeTest.renderGrid(s), spec);
    report.renderMs = Math.round(performance.now() - t0);
    report.renderer = result.rendererString;
    report.programs = result.programs;
    for (const view of result.views) {
      const bytes = Buffer.from(view.pixels.base64, 'base64');
      view.rgba = new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.length);
      writeFileSync(join(OUT, `grid-${view.name}.png`), Buffer.from(view.screenshot.split(',')[1], 'base64'));
    }
  });

  after(() => writeFileSync(join(OUT, 'report.json'), `${JSON.stringify(report, null, 1)}\n`));

  it('renders with WebGL2, no GL error and no console warnings', () => {
    assert.ok(result.webgl2);
    assert.equal(result.glError, 0, 'gl.getError() after the frames');
    assert.deepEqual(consoleProblems, []);
  });

  it('uses the cubes it was given (known rows) and the ones the client looks up (map rows)', (t) => {
    const cube = new Float32Array(18);
    for (const view of result.views) {
      for (const s of view.spheres) {
        if (s.source === 'known') {
          const want = (s.kind === 'lambert' ? knownCubes(1) : knownCubes(2))[s.col].map(Math.fround);
          assert.deepEqual(s.cube, want, `${s.kind} ${s.label}`);
        }
      }
    }
    if (!mapPoints) {
      t.skip(mapSkipReason);
      return;
    }
    for (const r of result.mapReport) {
      const p = mapPoints[r.col];
      assert.equal(r.lit, true, `${r.label} at ${p} is lit`);
      if (r.sourceOrigin) {
        // The default lighting origin: the world bounding box centre, taken from metres back to Source units.
        const o = r.sourceOrigin;
        assert.ok(Math.hypot(o.x - p[0], o.y - p[1], o.z - p[2]) < 1e-6, `${r.label} origin ${JSON.stringify(o)} vs ${p}`);
        assert.equal(r.leaf, mapSidecar.findLeaf(p[0], p[1], p[2]));
        mapSidecar.sampleAmbientCube(o.x, o.y, o.z, cube);
        const got = result.views[0].spheres.find((s) => s.row === r.row && s.col === r.col).cube;
        assert.deepEqual(got, Array.from(cube), `${r.label}: the browser's lookup is the Node client's, bit for bit`);
      }
    }
    for (const s of result.views[0].spheres.filter((x) => x.source === 'map')) {
      const p = mapPoints[s.col];
      mapSidecar.sampleAmbientCube(p[0], p[1], p[2], cube);
      for (let j = 0; j < 18; j++) assert.ok(Math.abs(s.cube[j] - cube[j]) <= 1e-6 * (1 + cube[j]), `${s.label} value ${j}`);
    }
  });

  it('matches the CPU reference pixel by pixel (Lambert within 3/255, Standard within 8/255)', () => {
    const failures = [];
    for (const view of result.views) {
      const sun = view.directional ? result.sun : null;
      const { spheres, error } = compareView(view, { sun, cubeOf: (s) => s.cube });
      const { width, height } = view.pixels;
      writeFileSync(join(OUT, `grid-${view.name}-error.png`), encodePng(flipRows(error, width, height), width, height));
      report.views[view.name] = spheres;
      for (const s of spheres) {
        const key = `${view.name} ${s.kind} ${s.source}`;
        const agg = (report.summary[key] ??= { spheres: 0, pixels: 0, maxError: 0, meanAbsError: 0, meanSignedError: 0 });
        agg.spheres++;
        agg.pixels += s.pixels;
        agg.maxError = Math.max(agg.maxError, s.maxError);
        agg.meanAbsError += s.meanAbsError * s.pixels;
        agg.meanSignedError += s.meanSignedError * s.pixels;
        assert.ok(s.pixels > 3000, `${key} ${s.label}: ${s.pixels} pixels compared`);
        // With the directional light Standard also adds GGX specular and takes (1 - F) off its diffuse: the same
        // Standard tolerance holds at roughness 1.
        const limit = s.kind === 'lambert' ? LAMBERT_MAX_ERROR : STANDARD_MAX_ERROR;
        if (s.maxError > limit) failures.push(`${key} ${s.label}: max error ${s.maxError} > ${limit}`);
        if (!sun && s.kind === 'lambert') {
          for (const pole of s.poles) {
            if (pole.error > POLE_MAX_ERROR) failures.push(`${key} ${s.label} pole ${pole.axis}: ${pole.got} vs ${pole.want}`);
          }
        }
      }
    }
    for (const agg of Object.values(report.summary)) {
      agg.meanAbsError = +(agg.meanAbsError / agg.pixels).toFixed(3);
      agg.meanSignedError = +(agg.meanSignedError / agg.pixels).toFixed(3);
    }
    console.log(`browser test: ${report.renderer}, ${report.programs} programs, render ${report.renderMs} ms`);
    for (const [k, v] of Object.entries(report.summary)) {
      console.log(`  ${k.padEnd(28)} max ${v.maxError}/255, mean |e| ${v.meanAbsError}, mean e ${v.meanSignedError} ` +
        `(${v.spheres} spheres, ${v.pixels} px)`);
    }
    assert.deepEqual(failures, []);
  });

  it('shows each Source face at its pole: the top of a sphere is +Z, three +Z is Source -Y', () => {
    const view = result.views.find((v) => v.name === 'above');
    const below = result.views.find((v) => v.name === 'below');
    for (const v of [view, below]) {
      const { spheres } = compareView(v, { sun: null, cubeOf: (s) => s.cube });
      const s = spheres.find((x) => x.kind === 'lambert' && x.label === 'sharedA' && x.source === 'known');
      assert.equal(s.poles.length, 3, `${v.name}: three poles face the camera`);
      for (const pole of s.poles) {
        // At a pole the formula reduces to that one face's colour.
        for (let c = 0; c < 3; c++) assert.ok(Math.abs(pole.got[c] - pole.faceOnly[c]) <= POLE_MAX_ERROR, `${v.name} ${pole.axis}`);
      }
    }
  });

  it('gives meshes sharing one material their own cube (the naive per-object uniform would not)', async () => {
    // Proven above pixel by pixel (sharedA/sharedB/group/groupClone/instances share one material, each matches its
    // own cube). This control shows the trap is real in this browser: a plain uniform set per object in
    // onBeforeRender on a shared material draws both meshes with the same value.
    const naive = await page.evaluate(() => window.leafcubeTest.naiveSharedUniform());
    report.naiveControl = naive;
    assert.deepEqual(naive.a, naive.b, `naive shared uniform: ${naive.a} vs ${naive.b} (expected the same colour)`);
    const view = report.views.above;
    const a = view.find((s) => s.kind === 'lambert' && s.source === 'known' && s.label === 'sharedA');
    const b = view.find((s) => s.kind === 'lambert' && s.source === 'known' && s.label === 'sharedB');
    assert.ok(a.maxError <= LAMBERT_MAX_ERROR && b.maxError <= LAMBERT_MAX_ERROR);
  });

  it('throws when an InstancedMesh has no per-instance cubes', async () => {
    const message = await page.evaluate(() => window.leafcubeTest.instancedWithoutAttributesThrows());
    assert.match(String(message), /^AmbientCubeMaterial: InstancedMesh .* no per-instance cube attributes/);
  });
});

describe('the viewer (make view)', () => {
  for (const which of ['sample', MAP_NAME]) {
    it(`loads ${which === 'sample' ? 'the built-in sample map' : which}, draws its samples, and looks up as the probe moves`, async (t) => {
      if (which !== 'sample' && !mapPoints) {
        t.skip(mapSkipReason);
        return;
      }
      const viewer = await browser.context.newPage();
      const problems = [];
      viewer.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
      viewer.on('console', (m) => {
        if (/GL Driver Message \(OpenGL, Performance/.test(m.text())) return;
        if (m.type() === 'error' || m.type() === 'warning') problems.push(`${m.type()}: ${m.text()}`);
      });
      try {
        await viewer.setViewportSize({ width: 960, height: 600 });
        const query = which === 'sample' ? '' : '?sidecar=/map/&exposure=4';
        await viewer.goto(new URL(`viewer/${query}`, server.url).href);
        await viewer.waitForFunction(() => window.leafcubeViewer?.ready === true || window.leafcubeViewer?.error,
          null, { timeout: 30_000 });
        const first = await viewer.evaluate(() => ({ ...window.leafcubeViewer, sidecar: null, entity: null,
          error: window.leafcubeViewer.error, samples: window.leafcubeViewer.sampleCount,
          lit: window.leafcubeViewer.entity?.lit, moves: window.leafcubeViewer.moves }));
        assert.equal(first.error, null);
        assert.ok(first.samples > 0);
        assert.equal(first.lit, true, 'the probe starts in a lit leaf');
        // Keys move the probe; each move is one lookup.
        await viewer.keyboard.down('KeyW');
        await viewer.waitForTimeout(300);
        await viewer.keyboard.up('KeyW');
        const moves = await viewer.evaluate(() => window.leafcubeViewer.moves);
        assert.ok(moves > first.moves, `moves ${first.moves} -> ${moves}`);
        const hud = await viewer.locator('#hud').innerText();
        assert.match(hud, /leaf +\d+ +lit (true|false)/);
        assert.match(hud, /\+Z +\d\.\d{4} \d\.\d{4} \d\.\d{4}/);
        await viewer.screenshot({ path: join(OUT, `viewer-${which}.png`) });
        assert.deepEqual(problems, []);
      } finally {
        await viewer.close();
      }
    });
  }
});
