/**
 * The static props in a real browser: headless Debian Chromium (software WebGL2) draws a real map's props
 * (itemtest: 140 props, 138 of them baked) with StaticPropInstances, every model a box, and each prop's pixels are
 * compared with a CPU reference of the Source formula at that pixel: the ambient cube of the prop's lighting origin
 * (folded) plus its local lights, Lambert, sRGB output, within 3/255. The reference casts each pixel's ray at the
 * prop's box (its instance matrix) for the face normal and the surface point; the cube and lights are the Node
 * client's StaticPropLighting, which must equal what the browser uploaded bit for bit. Then one baked prop is drawn
 * with createBakedPropMesh (createBakedColorAttribute) on a grid of its vertices, unlit (MeshBasicMaterial with
 * vertex colours): each vertex's pixel is its decoded colour, linear = (2c/255)^2.2, through three's sRGB output;
 * and drawn as the engine lights it (a Lambert material patched with `irradiance: 'vertexColor'`, its
 * `bakedLighting(i)` bound): each vertex's pixel is albedo x (its colour + the cube + the local lights at its world
 * position and normal), within 3/255, with negative controls (the cube instead of the colour, the lights left out).
 *
 * Outputs in build/browser/: props-<prop>.png, props-<prop>-error.png (|error| x 16), props-baked.png,
 * props-report.json.
 *
 *     node --test client/test/browser/props.test.mjs      (or: make test-browser)
 *
 * Needs /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides), .venv/bin/leafcube and ../shared/maps/itemtest.bsp
 * (LEAFCUBE_SHARED_MAPS overrides; CI=true makes its absence a failure, else the tests skip).
 */

import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { after, before, describe, it } from 'node:test';

import { parseSidecar } from '../../src/core.js';
import { StaticPropLighting, staticPropsOf } from '../../src/props.js';
import {
  LEAFCUBE,
  OUT,
  REPO,
  buildSidecar,
  encodePng,
  flipRows,
  linearToSrgb8,
  openTestPage,
  sourceAmbient,
  sourceLocalLights,
} from './harness.mjs';

const SHARED_MAPS = process.env.LEAFCUBE_SHARED_MAPS ?? join(REPO, '..', 'shared', 'maps');
const MAP_NAME = 'itemtest';
const MAP_BSP = join(SHARED_MAPS, `${MAP_NAME}.bsp`);
const IN_CI = (process.env.CI ?? '').toLowerCase() === 'true';

const LAMBERT_MAX_ERROR = 3; // 8-bit levels, as browser.test.mjs
const BAKED_MAX_ERROR = 3;
const BOX = 24; // Source units (the scene is in Source units: scale 1)
const SIZE = 160; // pixels a side of each prop's view
const DIRECTION = [1, 1.1, 0.9]; // three world: the camera sees the box's +X, +Y (Source +Z, the top) and +Z faces
const EDGE_PX = 1.5; // pixels this close to a face's boundary are not compared (the rasterised edge may be either face)
const PROPS_DRAWN = 12;

/** @type {Awaited<ReturnType<typeof openTestPage>> | undefined} */
let opened;
let page;
let consoleProblems;
let sidecar = null;
let skipReason = null;
const report = { map: MAP_NAME, props: [], baked: null };

before(async () => {
  if (!existsSync(MAP_BSP)) {
    if (IN_CI) throw new Error(`props browser test: ${MAP_BSP} not found: CI must run it`);
    skipReason = `${MAP_BSP} not found`;
    return;
  }
  mkdirSync(OUT, { recursive: true });
  const dir = join(OUT, `${MAP_NAME}-props`);
  buildSidecar(LEAFCUBE, MAP_BSP, dir);
  sidecar = parseSidecar(readFileSync(join(dir, 'manifest.json')), readFileSync(join(dir, 'arrays.bin')));
  opened = await openTestPage('test/browser/props.html', { mounts: { '/map/': dir } });
  ({ page, consoleProblems } = opened);
});

after(async () => {
  if (sidecar !== null) writeFileSync(join(OUT, 'props-report.json'), `${JSON.stringify(report, null, 1)}\n`);
  await opened?.close();
});

/** @param {string} b64 */
const decode = (b64) => new Uint8Array(Buffer.from(b64, 'base64'));
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/**
 * The props to draw: lit ones spread over the lump, their cube in a displayable range (a face far above 1 saturates
 * to 255 on both sides and would prove nothing).
 */
function pickProps(props, lighting) {
  const ok = [];
  for (let i = 0; i < props.count; i++) {
    const r = lighting.result(i);
    const max = Math.max(...r.cube);
    if (r.lit && max > 0.02 && max < 0.8) ok.push(i);
  }
  assert.ok(ok.length >= PROPS_DRAWN, `only ${ok.length} usable props in ${MAP_NAME}`);
  return Array.from({ length: PROPS_DRAWN }, (_, k) => ok[Math.round((k * (ok.length - 1)) / (PROPS_DRAWN - 1))]);
}

/** Whether the ray o + t d (t real) meets the box [-h, h]^3. */
function hitsBox(o, d, h) {
  let tNear = -Infinity;
  let tFar = Infinity;
  for (let k = 0; k < 3; k++) {
    if (d[k] === 0) {
      if (Math.abs(o[k]) > h) return false;
      continue;
    }
    const t1 = (-h - o[k]) / d[k];
    const t2 = (h - o[k]) / d[k];
    tNear = Math.max(tNear, Math.min(t1, t2));
    tFar = Math.min(tFar, Math.max(t1, t2));
  }
  return tNear <= tFar;
}

/**
 * One prop's view against the CPU reference: each pixel's ray (orthographic: along the camera's -Z) against the
 * prop's box through its instance matrix M (column-major): the face it hits first gives the normal (M's rotation of
 * the face axis) and the surface point, and the expected colour is the cube's Source evaluation for that normal plus
 * the local lights at that point (Source units: the scene is in them), sRGB.
 */
function compareProp(view, lighting) {
  const { width: W, height: H } = view.pixels;
  const rgba = decode(view.pixels.base64);
  const c = view.cameraMatrixWorld;
  const right = [c[0], c[1], c[2]];
  const up = [c[4], c[5], c[6]];
  const back = [c[8], c[9], c[10]];
  const eye = [c[12], c[13], c[14]];
  const m = view.instanceMatrix;
  const axes = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]]; // model x, y, z in the world (x scale)
  const origin = [m[12], m[13], m[14]];
  const s2 = axes.map((a) => dot(a, a)); // squared scale per axis
  const h = view.half;
  const { left, right: r, top, bottom } = view.ortho;
  const unitsPerPixel = (r - left) / W;
  const error = new Uint8Array(4 * W * H);
  for (let i = 3; i < error.length; i += 4) error[i] = 255;
  let n = 0;
  let max = 0;
  let sumAbs = 0;
  let uncovered = 0;
  let skipped = 0;
  const faces = new Set();
  for (let py = 0; py < H; py++) {
    const yv = bottom + ((py + 0.5) * (top - bottom)) / H;
    for (let px = 0; px < W; px++) {
      const xv = left + ((px + 0.5) * (r - left)) / W;
      const o = [0, 1, 2].map((k) => eye[k] + right[k] * xv + up[k] * yv);
      const d = back.map((x) => -x);
      // In the box's frame (M is a rotation times a uniform scale): coordinate k = (p - origin) . axis_k / |axis_k|^2.
      const ol = [0, 1, 2].map((k) => dot([o[0] - origin[0], o[1] - origin[1], o[2] - origin[2]], axes[k]) / s2[k]);
      const dl = [0, 1, 2].map((k) => dot(d, axes[k]) / s2[k]);
      let tNear = -Infinity;
      let tFar = Infinity;
      let face = -1;
      for (let k = 0; k < 3; k++) {
        if (dl[k] === 0) {
          if (Math.abs(ol[k]) > h) tNear = Infinity;
          continue;
        }
        const t1 = (-h - ol[k]) / dl[k];
        const t2 = (h - ol[k]) / dl[k];
        const lo = Math.min(t1, t2);
        if (lo > tNear) {
          tNear = lo;
          face = k;
        }
        tFar = Math.min(tFar, Math.max(t1, t2));
      }
      const at = 4 * (py * W + px);
      if (!(tNear <= tFar) || face < 0) {
        // Drawn where the box is not (beyond the edge band: a silhouette pixel may go either way).
        const band = (EDGE_PX * unitsPerPixel) / Math.sqrt(Math.min(...s2));
        if (rgba[at] + rgba[at + 1] + rgba[at + 2] !== 0 && !hitsBox(ol, dl, h + band)) uncovered++;
        continue;
      }
      const hit = ol.map((x, k) => x + tNear * dl[k]);
      // Distance to the face's boundary, in pixels (the model frame is scaled by sqrt(s2)).
      const edge = Math.min(...[0, 1, 2].filter((k) => k !== face).map((k) => (h - Math.abs(hit[k])) * Math.sqrt(s2[k])));
      if (edge < EDGE_PX * unitsPerPixel) {
        skipped++;
        continue;
      }
      const sign = Math.sign(hit[face]);
      const scale = Math.sqrt(s2[face]);
      const normal = axes[face].map((x) => (sign * x) / scale); // three world
      const P = [0, 1, 2].map((k) => o[k] + tNear * d[k]); // three world = Source units (scale 1), three axes
      const lin = sourceAmbient(lighting.cube, normal);
      const local = sourceLocalLights(lighting, [P[0], -P[2], P[1]], [normal[0], -normal[2], normal[1]]);
      if (local === null) {
        skipped++;
        continue;
      }
      faces.add(`${face}${sign}`);
      for (let k = 0; k < 3; k++) {
        const want = linearToSrgb8(lin[k] + local[k]);
        const a = Math.abs(rgba[at + k] - want);
        max = Math.max(max, a);
        sumAbs += a;
        error[at + k] = Math.min(255, 16 * a);
      }
      n++;
    }
  }
  return { pixels: n, skipped, uncovered, maxError: max, meanAbsError: sumAbs / Math.max(1, 3 * n), faces: faces.size, error, rgba };
}

describe('static props in Chromium (StaticPropInstances, createBakedPropMesh)', { timeout: 300_000 }, () => {
  it('draws each prop lit at its lighting origin: the CPU reference within 3/255', async (t) => {
    if (sidecar === null) {
      t.skip(skipReason);
      return;
    }
    const props = staticPropsOf(sidecar);
    const lighting = new StaticPropLighting(sidecar, props);
    const chosen = pickProps(props, lighting);
    const result = await page.evaluate((spec) => window.leafcubeProps.renderInstances(spec),
      { url: '/map/', props: chosen, box: BOX, size: SIZE, direction: DIRECTION });
    assert.equal(result.glError, 0);
    assert.equal(result.count, props.count);
    assert.ok(result.meshes > 1, `${result.meshes} InstancedMeshes (one per model)`);
    const failures = [];
    for (const view of result.views) {
      const node = lighting.result(view.prop);
      // What the browser uploaded is the Node client's lighting of that prop, bit for bit.
      assert.deepEqual(view.lighting.cube, Array.from(node.cube), `prop ${view.prop}: cube`);
      assert.equal(view.lighting.count, node.count, `prop ${view.prop}: local lights`);
      for (const k of ['type', 'position', 'direction', 'color', 'attenuation', 'cone']) {
        assert.deepEqual(view.lighting[k], Array.from(node[k]), `prop ${view.prop}: ${k}`);
      }
      const got = compareProp(view, node);
      const { width, height } = view.pixels;
      writeFileSync(join(OUT, `props-${view.prop}.png`), encodePng(flipRows(got.rgba, width, height), width, height));
      writeFileSync(join(OUT, `props-${view.prop}-error.png`), encodePng(flipRows(got.error, width, height), width, height));
      const entry = { prop: view.prop, model: props.modelName(view.prop), baked: props.isBaked(view.prop),
        source: props.lightingOriginSource(view.prop), localLights: node.count, pixels: got.pixels, skipped: got.skipped,
        uncovered: got.uncovered, faces: got.faces, maxError: got.maxError, meanAbsError: got.meanAbsError };
      report.props.push(entry);
      if (got.pixels < 2000 || got.faces !== 3 || got.uncovered > 0 || got.maxError > LAMBERT_MAX_ERROR) failures.push(entry);
    }
    const worst = Math.max(...report.props.map((p) => p.maxError));
    const lights = report.props.map((p) => p.localLights).join(' ');
    console.log(`  ${result.views.length} props of ${MAP_NAME}: max error ${worst}/255; local lights per prop ${lights}`);
    assert.deepEqual(failures, [], 'every prop: > 2000 pixels on its three visible faces, nothing drawn off its box, within 3/255');
    assert.ok(report.props.some((p) => p.localLights > 0), 'some prop has local lights (the per-pixel term is exercised)');
  });

  it('shows a baked prop\'s decoded colours through createBakedColorAttribute', async (t) => {
    if (sidecar === null) {
      t.skip(skipReason);
      return;
    }
    const props = staticPropsOf(sidecar);
    // The baked prop with the most LOD-0 vertices that fits a 64 x 64 grid.
    let prop = -1;
    for (let i = 0; i < props.count; i++) {
      const n = props.bakedVertexCount(i, 0);
      if (n > 0 && n <= 4096 && (prop < 0 || n > props.bakedVertexCount(prop, 0))) prop = i;
    }
    assert.ok(prop >= 0, 'a baked prop');
    const result = await page.evaluate((spec) => window.leafcubeProps.renderBaked(spec), { url: '/map/', prop });
    assert.equal(result.glError, 0);
    assert.equal(result.sharedPosition, true, 'the geometry\'s attributes are shared, not copied');
    // The attribute: every LOD-0 vertex's stored r, g, b decoded with linear = (2c/255)^2.2, in strip-group order.
    const want = [];
    for (const mesh of props.bakedMeshesOf(prop)) {
      if (mesh.lod !== 0) continue;
      for (let v = mesh.first; v < mesh.first + mesh.count; v++) {
        for (let k = 0; k < 3; k++) want.push(Math.fround((2 * props.bakedColors[4 * v + k] / 255) ** 2.2));
      }
    }
    assert.equal(result.vertices, want.length / 3);
    for (let j = 0; j < want.length; j++) assert.ok(Math.abs(result.colors[j] - want[j]) <= 1e-6 * (1 + want[j]), `colour ${j}`);
    // The pixels: each vertex inside the grid (not on its outer rows and columns, which lie on the triangles' outer
    // edges: the fill rule may give them to no triangle) shows its colour, sRGB encoded, clamped at 1.
    const { width, rows } = result;
    const rgba = decode(result.pixels.base64);
    let compared = 0;
    let maxError = 0;
    for (let v = 0; v < result.vertices; v++) {
      const col = v % width;
      const row = Math.floor(v / width);
      if (col === 0 || col === width - 1 || row === 0 || v + width + 1 >= result.vertices) continue;
      const at = 4 * ((rows - 1 - row) * width + col); // readPixels rows are bottom first
      for (let k = 0; k < 3; k++) maxError = Math.max(maxError, Math.abs(rgba[at + k] - linearToSrgb8(want[3 * v + k])));
      compared++;
    }
    writeFileSync(join(OUT, 'props-baked.png'), encodePng(flipRows(rgba, width, rows), width, rows));
    report.baked = { prop, model: result.modelName, vertices: result.vertices, compared, maxError };
    console.log(`  baked prop ${prop} (${result.modelName}): ${compared} of ${result.vertices} vertices compared, max error ${maxError}/255`);
    assert.ok(compared > result.vertices / 2, `${compared} vertices compared`);
    assert.ok(maxError <= BAKED_MAX_ERROR, `baked colours within ${BAKED_MAX_ERROR}/255, found ${maxError}`);
  });

  it('lights a baked prop as the engine does (irradiance: \'vertexColor\'): vertex colour plus its styled lights', async (t) => {
    if (sidecar === null) {
      t.skip(skipReason);
      return;
    }
    const props = staticPropsOf(sidecar);
    const lighting = new StaticPropLighting(sidecar, props);
    // The baked prop with world lights at its lighting origin (for the `lights` variant) and the most LOD-0 vertices
    // that fit a 64 x 64 grid.
    let prop = -1;
    for (let i = 0; i < props.count; i++) {
      const n = props.bakedVertexCount(i, 0);
      if (n > 0 && n <= 4096 && lighting.result(i).count > 0 && (prop < 0 || n > props.bakedVertexCount(prop, 0))) prop = i;
    }
    assert.ok(prop >= 0, 'a baked prop with local lights at its lighting origin');
    const result = await page.evaluate((spec) => window.leafcubeProps.renderBakedLit(spec), { url: '/map/', prop });
    assert.equal(result.glError, 0);
    // What the page bound is the Node client's lighting, bit for bit.
    const baked = lighting.bakedLighting(prop);
    const world = lighting.result(prop);
    assert.deepEqual(result.variants.baked.lighting.cube, Array.from(baked.cube), 'bakedLighting cube');
    assert.equal(result.variants.baked.lighting.count, baked.count, 'bakedLighting lights');
    assert.deepEqual(result.variants.lights.lighting.position, Array.from(world.position), 'the lights variant: result(i) lights');
    for (const v of Object.values(result.variants)) assert.equal(v.bound, true, 'createBakedPropMesh binds options.lighting');
    const colors = props.bakedLinearColors(prop, 0);
    const m = result.matrixWorld; // column-major: model -> three world (Source units: scale 1)
    const { width, rows } = result;
    /**
     * Each inner vertex's pixel against albedo (white) x (vertex colour if `withColor` + the cube's Source
     * evaluation + the local lights) at the vertex's world position and normal, sRGB.
     */
    const compare = (variant, L, withColor) => {
      const rgba = decode(result.variants[variant].pixels.base64);
      let compared = 0;
      let maxError = 0;
      let lit = 0;
      for (let v = 0; v < result.vertices; v++) {
        const col = v % width;
        const row = Math.floor(v / width);
        if (col === 0 || col === width - 1 || row === 0 || v + width + 1 >= result.vertices) continue;
        const p = result.position.slice(3 * v, 3 * v + 3);
        const q = result.normal.slice(3 * v, 3 * v + 3);
        const P = [0, 1, 2].map((k) => m[k] * p[0] + m[4 + k] * p[1] + m[8 + k] * p[2] + m[12 + k]);
        const Nw = [0, 1, 2].map((k) => m[k] * q[0] + m[4 + k] * q[1] + m[8 + k] * q[2]);
        const len = Math.hypot(...Nw);
        const N = Nw.map((x) => x / len);
        const local = sourceLocalLights(L, [P[0], -P[2], P[1]], [N[0], -N[2], N[1]]);
        if (local === null) continue;
        const cube = sourceAmbient(L.cube, N);
        const at = 4 * ((rows - 1 - row) * width + col);
        for (let k = 0; k < 3; k++) {
          const want = linearToSrgb8((withColor ? colors[3 * v + k] : 0) + cube[k] + local[k]);
          maxError = Math.max(maxError, Math.abs(rgba[at + k] - want));
        }
        if (local.some((x) => x > 2 / 255)) lit++;
        compared++;
      }
      return { compared, maxError, lit };
    };
    const bakedGot = compare('baked', result.variants.baked.lighting, true);
    const lightsGot = compare('lights', result.variants.lights.lighting, true);
    // The negative control: the cube (and lights) instead of the vertex colour, against the vertex-colour reference
    // (must fail) and against its own (must pass: the comparison itself is sound).
    const cubeAsBaked = compare('cube', result.variants.lights.lighting, true);
    const cubeOwn = compare('cube', result.variants.cube.lighting, false);
    // And the local lights are drawn: the `lights` pixels against the vertex colour alone must fail.
    const lightsLeftOut = compare('lights', { ...result.variants.lights.lighting, count: 0 }, true);
    report.bakedLit = { prop, model: props.modelName(prop), vertices: result.vertices, styledLights: baked.count,
      baked: bakedGot, lights: lightsGot, negativeControl: { cubeAsBaked, cubeOwn, lightsLeftOut } };
    console.log(`  baked prop ${prop} lit with irradiance 'vertexColor': ${bakedGot.compared} vertices, max error ` +
      `${bakedGot.maxError}/255 (its ${baked.count} styled lights); with ${world.count} local lights ` +
      `${lightsGot.maxError}/255 (${lightsGot.lit} pixels lit by them); the cube instead: ${cubeAsBaked.maxError}/255`);
    for (const [name, got] of [['baked', bakedGot], ['lights', lightsGot], ['cube (own reference)', cubeOwn]]) {
      assert.ok(got.compared > result.vertices / 2, `${name}: ${got.compared} vertices compared`);
      assert.ok(got.maxError <= LAMBERT_MAX_ERROR, `${name}: within ${LAMBERT_MAX_ERROR}/255, found ${got.maxError}`);
    }
    assert.ok(lightsGot.lit > result.vertices / 10, `the local lights light ${lightsGot.lit} pixels`);
    assert.ok(cubeAsBaked.maxError > 4 * LAMBERT_MAX_ERROR, `the cube instead of the vertex colour fails (${cubeAsBaked.maxError}/255)`);
    assert.ok(lightsLeftOut.maxError > 4 * LAMBERT_MAX_ERROR, `the vertex colour without the lights fails (${lightsLeftOut.maxError}/255)`);
  });

  it('logs no console errors', (t) => {
    if (sidecar === null) {
      t.skip(skipReason);
      return;
    }
    assert.deepEqual(consoleProblems, []);
  });
});
