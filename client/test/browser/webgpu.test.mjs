/**
 * leafcube's node materials (leafcube-client/webgpu) under three's WebGPURenderer, in headless Chromium: on the
 * WebGPU backend (`--enable-unsafe-webgpu`: Dawn on SwiftShader Vulkan) and on the WebGL2 backend (`forceWebGL`),
 * rendered into a RenderTarget and read back, every pixel compared with the same CPU reference as the WebGL patch
 * (harness.mjs: the Source cube formula plus the spec's local-light terms): Lambert and Phong within 1/255, Standard
 * and Physical within 8/255 (the cube feeds their diffuse lobe only, as in the WebGL patch).
 *
 * Each row: 12 spheres sharing one material, each an entity with its own cube and (every third) local lights, odd
 * ones Group.clone()s of one model; rows of one InstancedMesh with per-instance cubes and lights (two of them
 * sharing one material, each with its own lights texture). A scene
 * AmbientLight and HemisphereLight must not show. A light-style change (new values, nothing moved) re-lights the
 * static meshes on the next frame, and so does a real one: the sample map's desk lamp switched off and on
 * (`lightStyles.setOn`, `entity.refresh`; the sidecar built with .venv/bin/leafcube). Negative controls, each failing the way the notes describe: no marker lighting
 * node with no scene lights (black), no Node-valued material property (stale values after the change), and a plain
 * subclass of MeshLambertNodeMaterial with a constant indirect term but three's type (its cache key is three's: drawn
 * after a plain Lambert it gets that program, unlit), right with a type of its own. (leafcube's materials have their
 * own type, and their own getter and Node property also make their cache key differ from three's.)
 *
 * Outputs in build/browser/: webgpu-<backend>-<view>.png, webgpu-<backend>-<view>-error.png, webgpu-report.json.
 *
 *     cd client && node --test test/browser/webgpu.test.mjs
 */

import assert from 'node:assert/strict';
import { writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
  OUT,
  WEBGPU_ARGS,
  buildSampleSidecar,
  compareView,
  decodePixels,
  meanRgbSum,
  openTestPage,
  prng,
  specularLocalFor,
  writeBottomUpPng,
} from './harness.mjs';

const SCALE = 1 / 0.0254;
const DIRECTION = [1, 1.1, 0.9];
const COLS = 12;
const LIMIT = { lambert: 1, phong: 1, standard: 8, physical: 8, phongSpecular: 2, standardSpecular: 8, physicalSpecular: 8 };

const LIGHTS = [
  [{ type: 1, at: [0.55, 0.3, 0.55], color: [160, 110, 60], attenuation: [0, 0, 1, 0], cone: [-1, -2, 1] }],
  [{ type: 2, at: [0, 0.3, 1.1], aim: [0.25, -0.3, -1.1], color: [500, 450, 300], attenuation: [0, 0, 1, 0],
    cone: [Math.cos(12 * Math.PI / 180), Math.cos(22 * Math.PI / 180), 2] }],
  [{ type: 3, aim: [-0.3, -0.5, -0.8], color: [0.35, 0.3, 0.2], attenuation: [1, 0, 0, 0], cone: [-1, -2, 1] },
    { type: 0, at: [0.45, 0, 0.75], aim: [-0.45, 0, -0.75], color: [250, 250, 400], attenuation: [0, 0, 1, 0], cone: [1, 0, 1] },
    { type: 1, at: [-0.5, 0.5, 0.6], color: [90, 200, 90], attenuation: [1, 0.1, 0.6, 38], cone: [-1, -2, 1] }],
];

function cells(seed, n = COLS, every = 3) {
  const rand = prng(seed);
  return Array.from({ length: n }, (_, i) => ({
    cube: Array.from({ length: 18 }, () => 0.02 + 0.3 * rand() ** 1.5),
    lights: i % every === 0 ? LIGHTS[(i / every) % LIGHTS.length] : [],
  }));
}

const GRID_ROWS = [
  { kind: 'lambert', cells: cells(1) },
  { kind: 'phong', cells: cells(2) },
  { kind: 'standard', cells: cells(3) },
  { kind: 'physical', cells: cells(4) },
  { kind: 'lambert', instanced: true, share: 'crowds', cells: cells(5) },
  { kind: 'lambert', instanced: true, share: 'crowds', cells: cells(7) }, // a second InstancedMesh, the same material
  { kind: 'standard', instanced: true, cells: cells(6) },
];
const RESTYLE_ROWS = GRID_ROWS.map((r, i) => ({ ...r, cells: cells(50 + i) }));

/** @type {Awaited<ReturnType<typeof openTestPage>>} */
let opened;
let page;
let consoleProblems;
const report = { backends: {} };
let webgpuAvailable = false;

before(async () => {
  // The built-in sample map (its desk lamp is a switchable light), built with the project's CLI.
  const sidecar = buildSampleSidecar(join(OUT, 'webgpu-sample'));
  opened = await openTestPage('test/browser/webgpu.html', { mounts: { '/sidecar/': sidecar }, chromiumArgs: WEBGPU_ARGS });
  ({ page, consoleProblems } = opened);
  webgpuAvailable = await page.evaluate(() => window.leafcubeWebGPU.hasWebGPU());
});

after(async () => {
  writeFileSync(join(OUT, 'webgpu-report.json'), `${JSON.stringify(report, null, 1)}\n`);
  await opened?.close();
});

/** Renders a spec on a backend; compares each view; saves images. */
async function render(backend, name, spec) {
  const r = await page.evaluate((s) => window.leafcubeWebGPU.renderGrid(s), { backend, direction: DIRECTION, scale: SCALE, ...spec });
  assert.equal(r.backend, backend, `asked for ${backend}, got ${r.backend}`);
  const out = {};
  for (const view of r.views) {
    decodePixels(view);
    const { width, height } = view.pixels;
    writeBottomUpPng(join(OUT, `webgpu-${backend}-${name}-${view.name}.png`), view.rgba, width, height);
    const { spheres, error } = compareView(view, { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting, scale: SCALE, disc: 0.85 });
    writeBottomUpPng(join(OUT, `webgpu-${backend}-${name}-${view.name}-error.png`), error, width, height);
    out[view.name] = spheres;
    const byKind = {};
    for (const s of spheres) {
      const k = (byKind[`${s.kind}${s.label.includes('instanced') ? ' instanced' : ''}`] ??= { spheres: 0, maxError: 0, minPixels: Infinity });
      k.spheres++;
      k.maxError = Math.max(k.maxError, s.maxError);
      k.minPixels = Math.min(k.minPixels, s.pixels);
    }
    ((report.backends[backend] ??= {})[`${name} ${view.name}`] = byKind);
    for (const [k, v] of Object.entries(byKind)) {
      console.log(`  ${backend.padEnd(6)} ${name} ${view.name}: ${k.padEnd(20)} max ${v.maxError}/255 over ${v.spheres} spheres`);
    }
  }
  if (r.adapter) report.adapter = r.adapter;
  return { r, views: out };
}

function failures(spheres) {
  const bad = [];
  for (const s of spheres) {
    assert.ok(s.pixels > 1000, `${s.label}: ${s.pixels} pixels compared`);
    if (s.maxError > LIMIT[s.kind]) bad.push(`${s.label}: ${s.maxError} > ${LIMIT[s.kind]}`);
  }
  return bad;
}

for (const backend of ['webgpu', 'webgl']) {
  describe(`node materials on WebGPURenderer's ${backend === 'webgpu' ? 'WebGPU' : 'WebGL2 (forceWebGL)'} backend`, () => {
    /** @type {any} */
    let grid;

    before(async (t) => {
      if (backend === 'webgpu' && !webgpuAvailable) return;
      grid = await render(backend, 'grid', { rows: GRID_ROWS, restyle: RESTYLE_ROWS, sceneLights: true });
    });

    it('runs on that backend (WebGPU: a real adapter with --enable-unsafe-webgpu)', (t) => {
      if (backend === 'webgpu' && !webgpuAvailable) {
        assert.fail('navigator.gpu.requestAdapter() gave no adapter with --enable-unsafe-webgpu');
      }
      assert.equal(grid.r.revision, '187');
      assert.deepEqual(consoleProblems, []);
    });

    it('Lambert, Phong (1/255), Standard, Physical (8/255), meshes sharing a material and InstancedMeshes, match the CPU reference', () => {
      assert.deepEqual(failures(grid.views.first), []);
    });

    it('re-lights static meshes and instances after a style change (new values, nothing moved)', () => {
      assert.deepEqual(failures(grid.views.restyled), []);
    });

    it('specular from the local lights (localLightSpecular): Phong 2/255, Standard, Physical 8/255 of three\'s BRDFs', async () => {
      const rows = ['phongSpecular', 'standardSpecular', 'physicalSpecular'].map((kind, i) => ({ kind, cells: cells(90 + i, 6, 1) }));
      rows.push({ kind: 'standardSpecular', instanced: true, cells: cells(95, 6, 1) });
      const { r } = await render(backend, 'specular', { rows, sceneLights: true });
      const view = r.views[0]; // decoded by render()
      const base = { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting, scale: SCALE, disc: 0.85 };
      const withSpecular = compareView(view, { ...base, localOf: specularLocalFor(view) }).spheres;
      const diffuseOnly = compareView(view, base).spheres;
      const bad = failures(withSpecular);
      const summary = {};
      for (const [i, s] of withSpecular.entries()) {
        const k = (summary[s.label.replace(/ \d+$/, '')] ??= { maxError: 0, maxVsDiffuseOnly: 0 });
        k.maxError = Math.max(k.maxError, s.maxError);
        k.maxVsDiffuseOnly = Math.max(k.maxVsDiffuseOnly, diffuseOnly[i].maxError);
      }
      report.backends[backend].specular = summary;
      console.log(`  ${backend} specular: ${JSON.stringify(summary)}`);
      assert.deepEqual(bad, []);
      for (const [label, k] of Object.entries(summary)) {
        assert.ok(k.maxVsDiffuseOnly > 20, `${label}: the highlights show (diffuse-only reference off by ${k.maxVsDiffuseOnly})`);
      }
    });

    it('switching a real light style off and on re-lights a static mesh (the sample map\'s desk lamp, refresh)', async () => {
      const offsets = [[0, 0, -28], [28, 0, 0], [-28, 0, 0], [0, 28, 0], [0, -28, 0], [20, 20, -10], [-20, -20, -10], [0, 0, 28]];
      const r = await page.evaluate((spec) => window.leafcubeWebGPU.renderStyleSwitch(spec),
        { backend, url: '/sidecar/', targetname: 'desk_lamp', scale: SCALE, offsets });
      assert.equal(r.backend, backend);
      const [on, off, again] = r.views;
      assert.equal(off.relit, true, 'switching the lamp off re-lights the entity');
      assert.equal(again.relit, true);
      assert.ok(on.spheres[0].index.includes(r.lamp) && !off.spheres[0].index.slice(0, off.spheres[0].lighting.count).includes(r.lamp));
      const mean = meanRgbSum;
      const errors = r.views.map((v) => {
        decodePixels(v);
        writeBottomUpPng(join(OUT, `webgpu-${backend}-style-${v.name.replace(' ', '-')}.png`), v.rgba, 128, 128);
        const c = compareView(v, { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting, scale: SCALE });
        let over = 0;
        for (let i = 0; i < c.error.length; i += 4) if (Math.max(c.error[i], c.error[i + 1], c.error[i + 2]) > 16) over++;
        v.over = over;
        v.pixelsCompared = c.spheres[0].pixels;
        return c.spheres[0].maxError;
      });
      console.log(`  ${backend} pixels over 1/255: ${r.views.map((v) => `${v.over} of ${v.pixelsCompared}`).join(', ')}`);
      (report.backends[backend] ??= {}).styleSwitch = { lamp: r.lamp, style: r.style, maxErrors: errors, meanOn: mean(on), meanOff: mean(off) };
      console.log(`  ${backend} desk lamp (light ${r.lamp}, style ${r.style}): max error on/off/on ${errors.join('/')} /255, ` +
        `mean rgb sum on ${mean(on).toFixed(1)}, off ${mean(off).toFixed(1)}`);
      // Within 1/255 but for a few pixels (2 of 1838 at 2/255 here, on both backends, where the lamp's term is
      // steepest); the WebGL patch's own test of this scene is within 1/255.
      for (const e of errors) assert.ok(e <= LIMIT.lambert + 1, `max error ${e}`);
      for (const v of r.views) assert.ok(v.over <= 0.005 * v.pixelsCompared, `${v.name}: ${v.over} of ${v.pixelsCompared} pixels over 1/255`);
      assert.ok(mean(off) < mean(on) - 2, `off ${mean(off)} vs on ${mean(on)}: the static mesh was re-lit`);
      assert.equal(mean(again), mean(on));
    });

    it('negative controls: no marker (black without scene lights), no Node property (stale), three\'s type and key (three\'s program)', async () => {
      const row = (kind, seed) => ({ kind, cells: cells(seed, 4) });
      // No scene light: the marker alone makes three build the lighting model.
      const dark = await render(backend, 'controls', {
        // plainLambert first: it compiles the program that naiveSameType's cache key then finds.
        rows: [row('lambert', 70), row('noMarker', 71), row('noNodeProperty', 72), row('plainLambert', 73), row('naiveSameType', 74),
          row('naiveOwnType', 75)],
        restyle: [row('lambert', 80), row('noMarker', 81), row('noNodeProperty', 82), row('plainLambert', 83), row('naiveSameType', 84),
          row('naiveOwnType', 85)],
        sceneLights: false,
      });
      const first = dark.views.first;
      const restyled = dark.views.restyled;
      const worst = (spheres, kind) => Math.max(...spheres.filter((s) => s.kind === kind).map((s) => s.maxError));
      const controls = {
        lambertFirst: worst(first, 'lambert'), lambertRestyled: worst(restyled, 'lambert'),
        noMarker: worst(first, 'noMarker'),
        noNodePropertyFirst: worst(first, 'noNodeProperty'), noNodePropertyRestyled: worst(restyled, 'noNodeProperty'),
        plainLambert: worst(first, 'plainLambert'), naiveSameType: worst(first, 'naiveSameType'), naiveOwnType: worst(first, 'naiveOwnType'),
      };
      report.backends[backend].controls = controls;
      console.log(`  ${backend} controls: ${JSON.stringify(controls)}`);
      assert.ok(controls.lambertFirst <= LIMIT.lambert && controls.lambertRestyled <= LIMIT.lambert, 'the real material, no scene light');
      assert.ok(controls.noMarker > 20, `without the marker the spheres are not lit (${controls.noMarker})`);
      assert.ok(controls.noNodePropertyFirst <= LIMIT.lambert, 'without the Node property the first frame is right');
      assert.ok(controls.noNodePropertyRestyled > 20, `but the restyled frame is stale (${controls.noNodePropertyRestyled})`);
      assert.ok(controls.plainLambert <= LIMIT.lambert, 'three\'s own MeshLambertNodeMaterial with no light: black');
      assert.ok(controls.naiveSameType > 20, `three's type and cache key: it gets three's program, unlit (${controls.naiveSameType})`);
      assert.ok(controls.naiveOwnType <= LIMIT.lambert, `its own type: its own program (${controls.naiveOwnType})`);
    });
  });
}
