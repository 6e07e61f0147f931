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
 * With a format 1.1 map sidecar (world lights) the map rows are lit by computeLighting: the browser's results are
 * checked against the Node client's bit for bit (entities) and texel for texel (instances), and the spheres, drawn
 * on the grid with their local lights moved along, are compared with the CPU reference of cube + local lights.
 *
 * Local lights (format 1.1): rows of spheres lit by a cube and hand-made LightingResults in a scene in metres
 * (point, spot in and out of its cone, sun, surface, four mixed with a radius cut-off), on one shared material, a
 * material clone, two InstancedMeshes with per-instance lights sharing one material (drawn one after the other),
 * and Phong, Toon, Standard and Physical; each sphere against the CPU reference of the spec's per-pixel terms
 * ("Lighting at a point") (Lambert, Phong, Toon within 3/255, Standard, Physical within 8/255), lit sides brighter than the cube alone,
 * each of two entities on one material with its own lights, and 0 lights / a spot that misses drawing exactly the
 * cube-only pixels. A switchable light of the sample map (its desk lamp) is switched off and on (refresh). Timings
 * of drawing with 0 and 4 lights are reported, not checked.
 *
 * Outputs in build/browser/: grid-<view>.png (the canvas), grid-<view>-error.png (|error| x 16), report.json,
 * lights.png, lights-error.png, lights-report.json.
 *
 *     node --test client/test/browser/browser.test.mjs      (or: make test-browser)
 *
 * Needs /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides), .venv/bin/leafcube and the shared maps
 * (../shared/maps, LEAFCUBE_SHARED_MAPS overrides; CI=true makes their absence a failure, else the map rows skip).
 */

import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { after, before, describe, it } from 'node:test';

import { LightingResult, parseSidecar } from '../../src/core.js';
import { PACKED_LIGHTS_FLOATS, packLocalLights } from '../../src/three/lights.js';
import {
  LEAFCUBE,
  OUT,
  REPO,
  buildSampleSidecar,
  buildSidecar,
  compareView,
  decodePixels,
  meanRgbSum,
  openTestPage,
  prng,
  sphereDifference,
  writeBottomUpPng,
  writeDataUrlPng,
} from './harness.mjs';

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

/** @type {Awaited<ReturnType<typeof openTestPage>>} */
let opened;
let page;
let consoleProblems;
let mapSidecar = null;
let mapPoints = null;
let mapSkipReason = null;

before(async () => {
  mkdirSync(OUT, { recursive: true });
  // The built-in sample map for the viewer (make view's default).
  const mounts = { '/sidecar/': buildSampleSidecar(join(OUT, 'sample')) };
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
  opened = await openTestPage('test/browser/index.html', { mounts });
  ({ page, consoleProblems } = opened);
});

after(async () => {
  await opened?.close();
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
      decodePixels(view);
      writeDataUrlPng(join(OUT, `grid-${view.name}.png`), view.screenshot);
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
    // A 1.1 sidecar with world lights: entities and instances are lit by computeLighting (folded cube + local lights).
    const withLights = mapSidecar.hasLights === true;
    const lighting = new LightingResult();
    /** The Node client's lighting (or cube alone) at a Source point. */
    const nodeLighting = (x, y, z) => {
      if (withLights) return mapSidecar.computeLighting(x, y, z, lighting);
      mapSidecar.sampleAmbientCube(x, y, z, cube);
      return { cube, count: 0 };
    };
    const localCounts = [];
    for (const r of result.mapReport) {
      const p = mapPoints[r.col];
      assert.equal(r.lit, true, `${r.label} at ${p} is lit`);
      if (r.sourceOrigin) {
        // The default lighting origin: the world bounding box centre, taken from metres back to Source units.
        const o = r.sourceOrigin;
        assert.ok(Math.hypot(o.x - p[0], o.y - p[1], o.z - p[2]) < 1e-6, `${r.label} origin ${JSON.stringify(o)} vs ${p}`);
        assert.equal(r.leaf, mapSidecar.findLeaf(p[0], p[1], p[2]));
        const want = nodeLighting(o.x, o.y, o.z);
        assert.deepEqual(r.lighting.cube, Array.from(want.cube), `${r.label}: the browser's lookup is the Node client's, bit for bit`);
        assert.equal(r.lighting.count, want.count, `${r.label}: local lights`);
        for (const k of ['type', 'position', 'direction', 'color', 'attenuation', 'cone']) {
          if (withLights) assert.deepEqual(r.lighting[k], Array.from(want[k]), `${r.label}: ${k} bit for bit`);
        }
        localCounts.push(want.count);
      } else if (withLights) {
        // An instance: the texels updateInstanceCubes wrote are the packed Node lighting at the same point.
        const q = r.origin;
        assert.ok(Math.hypot(q[0] - p[0], q[1] - p[1], q[2] - p[2]) < 1e-3, `${r.label} origin ${q} vs ${p}`);
        const want = nodeLighting(q[0], q[1], q[2]);
        const packed = packLocalLights(want, SCALE, new Float32Array(PACKED_LIGHTS_FLOATS));
        assert.deepEqual(r.packed, Array.from(packed), `${r.label}: its lights texels`);
        localCounts.push(want.count);
      }
    }
    for (const s of result.views[0].spheres.filter((x) => x.source === 'map')) {
      const p = mapPoints[s.col];
      const want = nodeLighting(p[0], p[1], p[2]);
      for (let j = 0; j < 18; j++) assert.ok(Math.abs(s.cube[j] - want.cube[j]) <= 1e-6 * (1 + want.cube[j]), `${s.label} value ${j}`);
    }
    report.mapLocalLights = localCounts;
    if (withLights) console.log(`  map rows (format 1.1): local lights per sphere ${localCounts.join(' ')}`);
  });

  it('matches the CPU reference pixel by pixel (Lambert within 3/255, Standard within 8/255)', () => {
    const failures = [];
    for (const view of result.views) {
      const sun = view.directional ? result.sun : null;
      // Map rows of a 1.1 sidecar carry their local lights (moved with the spheres to the grid).
      const { spheres, error } = compareView(view, { sun, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting ?? null });
      const { width, height } = view.pixels;
      writeBottomUpPng(join(OUT, `grid-${view.name}-error.png`), error, width, height);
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
        // The pole check reads one pixel at the exact pole normal: with local lights, whose term varies across a
        // pixel, only the disc comparison above applies.
        const withLocal = (view.spheres.find((x) => x.row === s.row && x.col === s.col).lighting?.count ?? 0) > 0;
        if (!sun && s.kind === 'lambert' && !withLocal) {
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

// --- local lights (format 1.1) ----------------------------------------------------------------------------------

/** Tolerances of the local-light scenes, in 8-bit levels (as for the cube alone). */
const LIGHT_MAX_ERROR = { lambert: 3, phong: 3, toon: 3, standard: 8, physical: 8 };

/**
 * Lights in the camera frame of each sphere (`at`: [right, up, back] offset from its centre in metres, `aim`: the
 * spot axis / surface normal / the sun's travel direction). The scene is in metres: 1 m = 39.37 Source units,
 * the spheres' radius 0.42 m = 16.5 units.
 */
const L = {
  pointWarm: { type: 1, at: [0.55, 0.3, 0.55], color: [160, 110, 60], attenuation: [0, 0, 1, 0], cone: [-1, -2, 1] },
  pointCool: { type: 1, at: [-0.6, -0.2, 0.5], color: [40, 90, 140], attenuation: [0.5, 0.02, 0.8, 0], cone: [-1, -2, 1] },
  spotOutside: { type: 2, at: [0, 0, 1.2], aim: [0, 0, 1], color: [2000, 2000, 2000], attenuation: [0, 0, 1, 0],
    cone: [0.9, 0.8, 1] },
  spot: { type: 2, at: [0, 0.3, 1.1], aim: [0.25, -0.3, -1.1], color: [500, 450, 300], attenuation: [0, 0, 1, 0],
    cone: [Math.cos(12 * Math.PI / 180), Math.cos(22 * Math.PI / 180), 2] },
  sun: { type: 3, aim: [-0.3, -0.5, -0.8], color: [0.35, 0.3, 0.2], attenuation: [1, 0, 0, 0], cone: [-1, -2, 1] },
  surface: { type: 0, at: [0.45, 0, 0.75], aim: [-0.45, 0, -0.75], color: [250, 250, 400], attenuation: [0, 0, 1, 0],
    cone: [1, 0, 1] },
  // A surface light far off to the side whose face the sphere sees edge-on: its emitter cosine is about 0.005
  // (0.0015 to 0.0085 over the sphere), under the engine's 0.01 cut, so it adds nothing; the grazing one, at
  // about 0.02, is over it and lights the sphere.
  surfaceEdgeOn: { type: 0, at: [120, 0, 0], aim: [-0.005, 0, 1], color: [5e8, 5e8, 5e8], attenuation: [0, 0, 1, 0],
    cone: [1, 0, 1] },
  surfaceGrazing: { type: 0, at: [120, 0, 0], aim: [-0.02, 0, 1], color: [5e8, 5e8, 5e8], attenuation: [0, 0, 1, 0],
    cone: [1, 0, 1] },
  // A point whose radius (38 units from a light 0.95 m = 37.4 units from the centre) cuts the sphere.
  pointRadius: { type: 1, at: [-0.5, 0.5, 0.6], color: [90, 200, 90], attenuation: [1, 0.1, 0.6, 38], cone: [-1, -2, 1] },
};
const FOUR = [L.pointWarm, L.spot, L.sun, L.pointRadius];
const LIGHT_CUBE = [0.06, 0.05, 0.04, 0.03, 0.04, 0.05, 0.05, 0.05, 0.06, 0.02, 0.03, 0.02, 0.12, 0.11, 0.1, 0.01, 0.01, 0.02];
const cell = (label, kind, mode, lights, cube = LIGHT_CUBE) => ({ label, kind, mode, lights, cube });
const LIGHT_SPEC = {
  scale: SCALE,
  view: { name: 'lights', direction: [1, 1.1, 0.9] },
  rows: [
    [
      cell('zero', 'lambert', 'mesh', []),
      cell('spotOutside', 'lambert', 'mesh', [L.spotOutside]),
      cell('sharedWarm', 'lambert', 'mesh', [L.pointWarm]),
      cell('sharedCool', 'lambert', 'mesh', [L.pointCool]),
      cell('spot', 'lambert', 'mesh', [L.spot]),
      cell('sun', 'lambert', 'mesh', [L.sun]),
      cell('surface', 'lambert', 'mesh', [L.surface]),
      cell('four', 'lambert', 'mesh', FOUR),
      cell('materialClone', 'lambert', 'materialClone', [L.pointCool, L.sun]),
    ],
    [
      cell('instA0 point', 'lambert', 'instancedA', [L.pointWarm]),
      cell('instA1 spot', 'lambert', 'instancedA', [L.spot]),
      cell('instA2 four', 'lambert', 'instancedA', FOUR),
      cell('instA3 zero', 'lambert', 'instancedA', []),
      cell('instA4 spotOutside', 'lambert', 'instancedA', [L.spotOutside]),
      cell('instB0 cool', 'lambert', 'instancedB', [L.pointCool]),
      cell('instB1 surface', 'lambert', 'instancedB', [L.surface]),
      cell('instB2 sun', 'lambert', 'instancedB', [L.sun]),
      cell('instB3 zero', 'lambert', 'instancedB', []),
    ],
    [
      cell('phong point', 'phong', 'mesh', [L.pointWarm]),
      cell('toon point', 'toon', 'mesh', [L.pointWarm]),
      cell('standard point', 'standard', 'mesh', [L.pointWarm]),
      cell('physical point', 'physical', 'mesh', [L.pointWarm]),
      cell('standard four', 'standard', 'mesh', FOUR),
      cell('phong zero', 'phong', 'mesh', []),
      cell('toon four', 'toon', 'mesh', FOUR),
      cell('physical zero', 'physical', 'mesh', []),
      cell('standard spotOutside', 'standard', 'mesh', [L.spotOutside]),
      cell('surfaceEdgeOn', 'lambert', 'mesh', [L.surfaceEdgeOn]),
      cell('surfaceGrazing', 'lambert', 'mesh', [L.surfaceGrazing]),
    ],
  ].map((cells) => ({ cells })),
};

describe('local lights in a real browser (format 1.1)', () => {
  /** @type {any} */
  let result;
  /** @type {any} */
  let view;
  const report = {};
  const lightsOf = (s) => s.lighting;

  before(async () => {
    const t0 = performance.now();
    result = await page.evaluate((s) => window.leafcubeTest.renderLights(s), LIGHT_SPEC);
    report.renderMs = Math.round(performance.now() - t0);
    view = result.view;
    decodePixels(view);
    writeDataUrlPng(join(OUT, 'lights.png'), view.screenshot);
    report.limits = { maxVertexAttribs: result.maxVertexAttribs, maxTextureSize: result.maxTextureSize,
      maxUniformBlockSize: result.maxUniformBlockSize };
  });

  after(() => writeFileSync(join(OUT, 'lights-report.json'), `${JSON.stringify(report, null, 1)}\n`));

  it('renders with no GL error and every sphere carries the lights it was given', () => {
    assert.equal(result.glError, 0);
    assert.deepEqual(consoleProblems, []);
    for (const s of view.spheres) {
      const want = LIGHT_SPEC.rows[s.row].cells[s.col];
      assert.equal(s.label, want.label);
      assert.equal(s.count, want.lights.length, `${s.label}: lights in its block / texture`);
      assert.equal(s.lighting.count, want.lights.length);
    }
  });

  it('matches the CPU reference of cube + local lights pixel by pixel (Lambert/Phong/Toon 3/255, Standard/Physical 8/255)', () => {
    const { spheres, error } = compareView(view, { sun: null, cubeOf: (s) => s.cube, lightsOf, scale: result.scale });
    const { width, height } = view.pixels;
    writeBottomUpPng(join(OUT, 'lights-error.png'), error, width, height);
    report.spheres = spheres.map(({ poles, brightest, ...rest }) => rest);
    const failures = [];
    const byKind = {};
    for (const s of spheres) {
      assert.ok(s.pixels > 3000, `${s.label}: ${s.pixels} pixels compared`);
      const limit = LIGHT_MAX_ERROR[s.kind];
      if (s.maxError > limit) failures.push(`${s.label} (${s.kind}): max error ${s.maxError} > ${limit}`);
      const k = (byKind[s.kind] ??= { spheres: 0, maxError: 0, pixels: 0, skipped: 0 });
      k.spheres++;
      k.maxError = Math.max(k.maxError, s.maxError);
      k.pixels += s.pixels;
      k.skipped += s.skipped;
    }
    report.summary = byKind;
    console.log(`local lights: render ${report.renderMs} ms, ${result.programs} programs`);
    for (const [k, v] of Object.entries(byKind)) {
      console.log(`  ${k.padEnd(9)} max ${v.maxError}/255 over ${v.spheres} spheres, ${v.pixels} px (${v.skipped} px at a radius cut skipped)`);
    }
    assert.deepEqual(failures, []);
  });

  it('makes a sphere beside a point light brighter on the lit side than the cube alone would', () => {
    const cubeOnly = compareView(view, { sun: null, cubeOf: (s) => s.cube }).spheres; // the reference without lights
    for (const label of ['sharedWarm', 'sharedCool', 'instA0 point', 'phong point', 'standard point']) {
      const s = cubeOnly.find((x) => x.label === label);
      const sphere = view.spheres.find((x) => x.label === label);
      // The most over-the-cube pixel faces the light: its normal points at it (three world space).
      const light = LIGHT_SPEC.rows[sphere.row].cells[sphere.col].lights[0];
      const m = view.cameraMatrixWorld;
      const toLight = [0, 1, 2].map((k) => m[k] * light.at[0] + m[4 + k] * light.at[1] + m[8 + k] * light.at[2]);
      const len = Math.hypot(...toLight);
      const facing = toLight.reduce((a, v, k) => a + (v / len) * s.brightest.normal[k], 0);
      report[`brighter ${label}`] = { meanOverCube: +s.meanSignedError.toFixed(2), brightestExcess: s.brightest.excess,
        brightestFacing: +facing.toFixed(3) };
      assert.ok(s.meanSignedError > 10, `${label}: mean ${s.meanSignedError} levels over the cube alone`);
      assert.ok(s.brightest.excess > 150, `${label}: brightest pixel ${s.brightest.excess} levels (rgb sum) over the cube`);
      assert.ok(facing > 0.8, `${label}: the brightest pixel faces the light (cos ${facing})`);
    }
  });

  it('gives entities sharing one material their own lights (and the instances of two InstancedMeshes theirs)', () => {
    // Each matches its own lights (above); here: the other one's lights would not match, so the test tells them apart.
    const pairs = [['sharedWarm', 'sharedCool'], ['instA0 point', 'instB0 cool']];
    for (const [a, b] of pairs) {
      const sa = view.spheres.find((x) => x.label === a);
      const sb = view.spheres.find((x) => x.label === b);
      const swapped = compareView(view, { sun: null, cubeOf: (s) => s.cube, scale: result.scale,
        lightsOf: (s) => (s === sa ? { ...sb.lighting, position: shiftLights(sb, sa) } : s === sb ? { ...sa.lighting, position: shiftLights(sa, sb) } : s.lighting) }).spheres;
      for (const label of [a, b]) {
        const s = swapped.find((x) => x.label === label);
        assert.ok(s.maxError > 40, `${label} with the other one's lights would be off by ${s.maxError}`);
      }
    }
  });

  it('adds nothing for a spot light that does not reach the sphere, and 0 lights draws the cube alone, pixel for pixel', () => {
    const pairs = [['zero', 'spotOutside'], ['zero', 'instA3 zero'], ['zero', 'instA4 spotOutside'], ['zero', 'instB3 zero'],
      ['phong zero', 'zero'], ['physical zero', 'standard spotOutside'], ['zero', 'surfaceEdgeOn']];
    report.identical = {};
    for (const [a, b] of pairs) {
      const d = sphereDifference(view, view.spheres.find((x) => x.label === a), view.spheres.find((x) => x.label === b));
      report.identical[`${a} vs ${b}`] = d;
      assert.ok(d.pixels > 3000);
      assert.equal(d.max, 0, `${a} vs ${b}: max difference ${d.max}`);
    }
    // A surface light just over the 0.01 emitter cut does light the sphere (the edge-on one is cut, not dim).
    const grazing = sphereDifference(view, view.spheres.find((x) => x.label === 'zero'),
      view.spheres.find((x) => x.label === 'surfaceGrazing'));
    report.identical['zero vs surfaceGrazing'] = grazing;
    assert.ok(grazing.max > 10, `surfaceGrazing should differ from the cube alone, max ${grazing.max}`);
    // And they equal the CPU cube-only reference within the cube test's tolerance.
    const cubeOnly = compareView(view, { sun: null, cubeOf: (s) => s.cube }).spheres;
    for (const label of ['zero', 'spotOutside', 'instA3 zero', 'instA4 spotOutside']) {
      const s = cubeOnly.find((x) => x.label === label);
      assert.ok(s.maxError <= LAMBERT_MAX_ERROR, `${label}: ${s.maxError}`);
    }
  });

  it('measures drawing with 0 and 4 local lights, instanced and as entities (report only: software rendering)', async () => {
    // Fragment-bound: 16 large spheres at 768 x 768 (about 0.4 Mpx shaded). Vertex-bound: 1024 small ones.
    const runs = [
      { path: 'instanced', count: 16, frames: 3, size: 768, segments: [64, 32] },
      { path: 'meshes', count: 16, frames: 3, size: 768, segments: [64, 32] },
      { path: 'instanced', count: 1024, frames: 2, size: 256 },
    ];
    report.timing = [];
    for (const run of runs) {
      const t = await page.evaluate((r) => window.leafcubeTest.timeLocalLights(r), run);
      report.timing.push(t);
      console.log(`  ${t.path.padEnd(9)} ${String(t.count).padStart(4)} spheres (${t.triangles} triangles) at ${t.size}px: ` +
        `cube alone ${t.noLightsMs.toFixed(0)} ms/frame, 0 lights ${t.zeroLightsMs.toFixed(0)}, 4 lights ${t.fourLightsMs.toFixed(0)}; ` +
        `setting ${t.fillMs.toFixed(1)} ms${t.textureBytes ? `, texture ${t.textureBytes} bytes` : ''}`);
      assert.ok(t.centre[0] > 0, `${t.path}: something was drawn`);
    }
  });
});

describe('a switchable light on a real built 1.1 sidecar (the sample map\'s desk lamp)', () => {
  it('lights a sphere beside it, darker once switched off (refresh), the same again once back on', async () => {
    const offsets = [[0, 0, -28], [28, 0, 0], [-28, 0, 0], [0, 28, 0], [0, -28, 0], [20, 20, -10], [-20, -20, -10], [0, 0, 28]];
    const r = await page.evaluate((spec) => window.leafcubeTest.renderStyleSwitch(spec),
      { url: '/sidecar/', targetname: 'desk_lamp', scale: SCALE, offsets });
    assert.equal(r.glError, 0);
    const [on, off, again] = r.views;
    assert.equal(off.relit, true, 'switching the lamp off re-lights the entity');
    assert.equal(again.relit, true);
    const [sOn, sOff, sAgain] = [on, off, again].map((v) => v.spheres[0]);
    assert.ok(sOn.index.includes(r.lamp), 'the lamp is a local light while on');
    assert.ok(!sOff.index.slice(0, sOff.lighting.count).includes(r.lamp), 'and not once off');
    assert.deepEqual(sAgain.lighting, sOn.lighting, 'back on: the same lighting');
    const results = [on, off, again].map((v) => {
      decodePixels(v);
      return compareView(v, { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting }).spheres[0];
    });
    const mean = meanRgbSum;
    console.log(`  desk lamp (light ${r.lamp}, style ${r.style}) at offset ${r.offset}: max error on ${results[0].maxError}, ` +
      `off ${results[1].maxError}, on again ${results[2].maxError} /255; mean rgb sum on ${mean(on).toFixed(1)}, off ${mean(off).toFixed(1)}`);
    for (const s of results) assert.ok(s.maxError <= LIGHT_MAX_ERROR.lambert, `${s.label}: ${s.maxError}`);
    assert.ok(mean(off) < mean(on) - 2, `off ${mean(off)} vs on ${mean(on)}`);
    assert.equal(mean(again), mean(on));
  });
});

/** The light positions of sphere `from` moved to sphere `to` (same offsets from the centre), in Source units. */
function shiftLights(from, to) {
  const d = [0, 1, 2].map((k) => to.center[k] - from.center[k]);
  const ds = [d[0] * SCALE, -d[2] * SCALE, d[1] * SCALE];
  return from.lighting.position.map((v, i) => (from.lighting.type[Math.floor(i / 3)] === 3 ? v : v + ds[i % 3]));
}
