/**
 * Entity lighting in the user's own shaders, in headless Chromium (software WebGL2): a hundred spheres (more than
 * the 72 uniform-buffer binding points) share ONE material, each an entity with its own cube and, every third, its
 * own local lights (half of them Group.clone()s of one model); rendered once, every pixel compared with the CPU
 * reference of the Source formula (cube + local lights; harness.mjs), as browser.test.mjs does for the built-in patch.
 *
 * Cases: the built-in patch (MeshLambertMaterial); a ShaderMaterial and a RawShaderMaterial (GLSL3) including the
 * leafcube chunks, with the std140 block and with plain uniforms; both as an InstancedMesh with per-instance values;
 * the uber-shader example (client/examples/uber-shader.js) on its flat sun path and switched to the cube; and the
 * negative control: plain uniforms set per object without uniformsNeedUpdate draw most spheres wrong.
 *
 * three: the peer range is ^0.187.0, whose oldest and newest published release is 0.187.0 (the only one tested;
 * r186 and older draw wrong cubes with a UniformsGroup swapped per draw, see threejs-and-browser-notes.md), checked
 * against package.json below.
 *
 * Outputs in build/browser/: shaders-<case>.png, shaders-<case>-error.png (|error| x 16), shaders-report.json.
 *
 *     cd client && node --test test/browser/shaders.test.mjs
 */

import assert from 'node:assert/strict';
import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { after, before, describe, it } from 'node:test';

import {
  CLIENT,
  OUT,
  compareView,
  decodePixels,
  openTestPage,
  prng,
  specularLocalFor,
  writeBottomUpPng,
  writeDataUrlPng,
} from './harness.mjs';

const SCALE = 1 / 0.0254; // the scene is in metres
const PKG = JSON.parse(readFileSync(join(CLIENT, 'package.json'), 'utf8'));

/** Tolerance in 8-bit levels: Lambert-like shading is exact up to rounding and vertex-normal interpolation. */
const MAX_ERROR = 3;
const COUNT = 100;
const COLS = 10;
const DIRECTION = [1, 1.1, 0.9];

/** Lights in each sphere's camera frame (as browser.test.mjs's; metres). */
const LIGHTS = [
  [{ type: 1, at: [0.55, 0.3, 0.55], color: [160, 110, 60], attenuation: [0, 0, 1, 0], cone: [-1, -2, 1] }],
  [{ type: 2, at: [0, 0.3, 1.1], aim: [0.25, -0.3, -1.1], color: [500, 450, 300], attenuation: [0, 0, 1, 0],
    cone: [Math.cos(12 * Math.PI / 180), Math.cos(22 * Math.PI / 180), 2] }],
  [{ type: 3, aim: [-0.3, -0.5, -0.8], color: [0.35, 0.3, 0.2], attenuation: [1, 0, 0, 0], cone: [-1, -2, 1] },
    { type: 1, at: [-0.6, -0.2, 0.5], color: [40, 90, 140], attenuation: [0.5, 0.02, 0.8, 0], cone: [-1, -2, 1] }],
];

/** COUNT cells: a different cube each (each face its own colour), lights on every third. */
function cells(seed) {
  const rand = prng(seed);
  return Array.from({ length: COUNT }, (_, i) => ({
    cube: Array.from({ length: 18 }, () => 0.02 + 0.6 * rand() ** 1.5),
    lights: i % 3 === 0 ? LIGHTS[(i / 3) % LIGHTS.length] : [],
  }));
}

const SUN = { direction: [0.4, 1, 0.6].map((v) => v / Math.hypot(0.4, 1, 0.6)), strength: 0.3, ambient: [0.15, 0.15, 0.15] };

const CASES = [
  { name: 'builtin-lambert', material: 'lambert' },
  { name: 'shader-block', material: 'shader', declarations: 'block' },
  { name: 'shader-uniforms', material: 'shader', declarations: 'uniforms' },
  { name: 'raw-block', material: 'raw', declarations: 'block' },
  { name: 'raw-uniforms', material: 'raw', declarations: 'uniforms' },
  { name: 'shader-instanced', material: 'shader', instanced: true },
  { name: 'raw-instanced', material: 'raw', instanced: true },
  { name: 'uber-cube', material: 'uber-cube' },
].map((c, i) => ({ ...c, cells: cells(10 + i), cols: COLS, direction: DIRECTION, scale: SCALE }));

/** @type {Awaited<ReturnType<typeof openTestPage>>} */
let opened;
let page;
let consoleProblems;
const report = { cases: {} };

before(async () => {
  opened = await openTestPage('test/browser/shaders.html');
  ({ page, consoleProblems } = opened);
});

after(async () => {
  writeFileSync(join(OUT, 'shaders-report.json'), `${JSON.stringify(report, null, 1)}\n`);
  await opened?.close();
});

/** A case's rendered view: its pixels decoded and its screenshot saved as shaders-<name>.png. */
function received(name, view) {
  decodePixels(view);
  writeDataUrlPng(join(OUT, `shaders-${name}.png`), view.screenshot);
  return view;
}

/** Renders a case, saves its screenshot and error image, returns the per-sphere comparison. */
async function run(spec, reference = {}) {
  const r = await page.evaluate((s) => window.leafcubeShaders.renderCase(s), spec);
  received(spec.name, r.view);
  const { spheres, error } = compareView(r.view, { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting,
    scale: SCALE, disc: 0.85, ...reference });
  const { width, height } = r.view.pixels;
  writeBottomUpPng(join(OUT, `shaders-${spec.name}-error.png`), error, width, height);
  const wrong = spheres.filter((s) => s.maxError > MAX_ERROR);
  const summary = { revision: r.revision, programs: r.programs, calls: r.calls, spheres: spheres.length,
    maxError: Math.max(...spheres.map((s) => s.maxError)), wrong: wrong.length,
    minPixels: Math.min(...spheres.map((s) => s.pixels)), maxUniformBufferBindings: r.maxUniformBufferBindings };
  report.cases[spec.name] = summary;
  console.log(`  ${spec.name.padEnd(18)} three r${r.revision}: ${summary.spheres} spheres, ${summary.wrong} wrong, ` +
    `max error ${summary.maxError}/255, ${r.programs} programs, ${r.calls} draw calls`);
  return { r, spheres, summary };
}

describe('three versions of the peer range', () => {
  it('names only the version the browser tests run (oldest = newest published in ^0.187.0)', async () => {
    const revision = await page.evaluate(() => window.leafcubeShaders.REVISION);
    assert.equal(PKG.peerDependencies.three, '^0.187.0');
    assert.equal(PKG.devDependencies.three, '^0.187.0');
    assert.equal(revision, '187', 'the page runs three r187');
  });
});

describe('entity lighting in users\' shaders, 100 entities sharing one material', () => {
  for (const spec of CASES) {
    it(`${spec.name}: every sphere matches its own cube and lights within ${MAX_ERROR}/255`, async () => {
      const { r, spheres, summary } = await run(spec);
      assert.deepEqual(r.problems, [], 'shader compile problems');
      assert.equal(r.glError, 0);
      assert.ok(summary.maxUniformBufferBindings < COUNT, `more entities (${COUNT}) than binding points (${summary.maxUniformBufferBindings})`);
      assert.ok(summary.minPixels > 1000, `${summary.minPixels} pixels compared on the smallest`);
      const wrong = spheres.filter((s) => s.maxError > MAX_ERROR).map((s) => `${s.label}: ${s.maxError}`);
      assert.deepEqual(wrong, []);
      assert.equal(r.programs, 1, 'one program for all (no clone per entity)');
      assert.deepEqual(consoleProblems, []);
    });
  }

  it('uber-sun: the example\'s flat path (ambient + sun N.L) before the switch', async () => {
    const spec = { name: 'uber-sun', material: 'uber-sun', cells: cells(99).map((c) => ({ ...c, lights: [] })), cols: COLS,
      direction: DIRECTION, scale: SCALE, sun: SUN };
    const flat = Array.from({ length: 18 }, (_, i) => SUN.ambient[i % 3]);
    const { spheres, summary } = await run(spec, { cubeOf: () => flat, lightsOf: () => null, sun: SUN });
    assert.equal(summary.wrong, 0, spheres.filter((s) => s.maxError > MAX_ERROR).map((s) => s.label).join(' '));
  });

  it('negative control: plain uniforms set per object without uniformsNeedUpdate draw other entities\' values', async () => {
    const spec = { name: 'naive', material: 'naive', cells: cells(7), cols: COLS, direction: DIRECTION, scale: SCALE };
    const { summary } = await run(spec);
    assert.ok(summary.wrong > COUNT / 2, `${summary.wrong} of ${COUNT} wrong (the control must fail)`);
  });

  it('specular from the local lights on patched built-ins (localLightSpecular): Phong 2/255, Standard, Physical 8/255', async () => {
    // Every sphere has local lights; the CPU reference is three's BRDFs (harness.mjs specularLocalFor).
    const limits = { phongSpecular: 2, standardSpecular: 8, physicalSpecular: 8 };
    for (const material of Object.keys(limits)) {
      const spec = { name: `builtin-${material}`, material, cells: cells(40).map((c, i) => ({ ...c, lights: LIGHTS[i % LIGHTS.length] })),
        cols: COLS, direction: DIRECTION, scale: SCALE };
      const r = await page.evaluate((x) => window.leafcubeShaders.renderCase(x), spec);
      assert.deepEqual(r.problems, []);
      received(spec.name, r.view);
      const base = { sun: null, cubeOf: (s) => s.cube, lightsOf: (s) => s.lighting, scale: SCALE, disc: 0.85 };
      const withSpecular = compareView(r.view, { ...base, localOf: specularLocalFor(r.view) });
      const diffuseOnly = compareView(r.view, base).spheres;
      const { width, height } = r.view.pixels;
      writeBottomUpPng(join(OUT, `shaders-${spec.name}-error.png`), withSpecular.error, width, height);
      const maxError = Math.max(...withSpecular.spheres.map((s) => s.maxError));
      const maxVsDiffuseOnly = Math.max(...diffuseOnly.map((s) => s.maxError));
      report.cases[spec.name] = { maxError, maxVsDiffuseOnly, spheres: withSpecular.spheres.length, programs: r.programs };
      console.log(`  ${spec.name.padEnd(26)} max error ${maxError}/255 (diffuse-only reference: ${maxVsDiffuseOnly}), ${r.programs} programs`);
      assert.ok(maxError <= limits[material], `${material}: ${maxError}`);
      assert.ok(maxVsDiffuseOnly > 20, `${material}: the highlights show (${maxVsDiffuseOnly})`);
    }
  });

  it('refuses a GLSL1 RawShaderMaterial and built-in materials, and the wrong kind of object', async () => {
    const out = await page.evaluate(() => window.leafcubeShaders.refusals());
    assert.match(out['raw GLSL1'], /^LeafcubeShader: a RawShaderMaterial needs glslVersion: THREE.GLSL3/);
    assert.match(out['built-in'], /^LeafcubeShader: patchLeafcubeShader needs a ShaderMaterial/);
    assert.match(out['instanced material on a Mesh'], /^LeafcubeShader: object "" drawn with a material patched with instanced: true/);
    assert.match(out['InstancedMesh without cube attributes'], /^LeafcubeShader: InstancedMesh "" has no per-instance cube attributes/);
  });
});
