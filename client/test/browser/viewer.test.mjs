/**
 * The viewer (`make view`) in headless Chromium, on the built-in sample map with walls (its rooms' walls lit by
 * their own cubes: leafcube.testing.faces) and on a real shared map (itemtest, with displacements): each is built
 * (`leafcube build`) and previewed (`leafcube preview`), and the viewer loads the sidecar with the world beside it.
 *
 * Checked per map: the world is loaded and its pixels are drawn (with the world on, most of the canvas is not the
 * background; with it off, most is); the exposure brightens world and probe alike; the probe moved from the darkest
 * to the brightest lit place among the map's ambient samples (chosen with the Node client) gets brighter on screen; a
 * click on a surface puts the probe just above it, in an open leaf; the keys move the probe (one lookup a move); the
 * HUD shows the world, the probe's leaf and cube, and with a 1.1 sidecar its local lights (L animates the styles).
 *
 * Static props (format 1.2), on itemtest (140 props, all at the fallback lighting origin, 138 baked) and on
 * elc_servers (../shared/props, built with --game-dir: 27 props at their MDL's illumposition): a mouse click on a
 * prop's marker (the camera aimed at its origin, world shown) selects that prop, and the prop panel's lines equal
 * what the Node client's StaticProps and StaticPropLighting say of it, written out here independently of the viewer
 * (the SDK's STATIC_PROP_* flag names, the lighting-origin source, baked, the leaf at the lighting origin, each local
 * light's index, type, colour and score); the marker's pixels are drawn and go with the props toggle.
 *
 * Screenshots in build/browser/: viewer-<map>.png, viewer-<map>-dark.png, viewer-<map>-bright.png,
 * viewer-<map>-placed.png (and viewer-<map>-lights.png with world lights), viewer-<map>-prop-<i>.png.
 *
 *     node --test client/test/browser/viewer.test.mjs      (or: make test-browser)
 *
 * Needs /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides), .venv (leafcube and its Python) and the shared maps
 * (../shared/maps, LEAFCUBE_SHARED_MAPS overrides) and props (../shared/props, LEAFCUBE_SHARED_PROPS overrides);
 * CI=true makes their absence a failure, else the real maps skip.
 */

import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, readFileSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { LightingResult, parseSidecar } from '../../src/core.js';
import { StaticPropLighting, staticPropsOf } from '../../src/props.js';
import { startServer } from '../../viewer/server.mjs';
import { buildSidecar, launchChromium, runLeafcube, sourceAmbient, sourceLocalLights } from './harness.mjs';

const HERE = dirname(fileURLToPath(import.meta.url));
const CLIENT = resolve(HERE, '../..');
const REPO = resolve(CLIENT, '..');
const OUT = join(REPO, 'build', 'browser');
const LEAFCUBE = join(REPO, '.venv', 'bin', 'leafcube');
const PYTHON = join(REPO, '.venv', 'bin', 'python');
const SHARED_MAPS = process.env.LEAFCUBE_SHARED_MAPS ?? join(REPO, '..', 'shared', 'maps');
const MAP_NAME = 'itemtest';
const MAP_BSP = join(SHARED_MAPS, `${MAP_NAME}.bsp`);
const SHARED_PROPS = process.env.LEAFCUBE_SHARED_PROPS ?? join(REPO, '..', 'shared', 'props');
const PROPS_MAP = 'elc_servers';
const PROPS_BSP = join(SHARED_PROPS, 'maps', `${PROPS_MAP}.bsp`);
const IN_CI = (process.env.CI ?? '').toLowerCase() === 'true';
const WIDTH = 960;
const HEIGHT = 600;

/** @type {Record<string, { sidecar: any, query: string } | null>} */
const maps = { sample: null, [MAP_NAME]: null };
let mapSkipReason = null;
/** @type {{ sidecar: any, query: string } | null} elc_servers, its props lit at their MDLs' illumposition */
let propsMap = null;
let propsSkipReason = null;
let browser;
let server;

/** Builds the map's sidecar and preview into OUT/viewer/<name>/ and returns the parsed sidecar. */
function prepare(name, bsp, buildArgs = []) {
  const dir = join(OUT, 'viewer', name);
  mkdirSync(dir, { recursive: true });
  if (buildArgs.length === 0) buildSidecar(LEAFCUBE, bsp, join(dir, 'sidecar'));
  else runLeafcube(LEAFCUBE, ['build', bsp, '-o', join(dir, 'sidecar'), '-q', ...buildArgs]);
  runLeafcube(LEAFCUBE, ['preview', bsp, '-o', join(dir, `${name}.glb`), '-q']);
  return parseSidecar(readFileSync(join(dir, 'sidecar', 'manifest.json')), readFileSync(join(dir, 'sidecar', 'arrays.bin')));
}

/**
 * A shared map's sidecar and world prepared and served under /<key>/ and /world/<key>/ (added to `mounts`), or,
 * when its BSP is absent, why its tests skip (in CI an error: CI must run it).
 * @returns {{ map: { sidecar: unknown, query: string } | null, skipReason: string | null }}
 */
function mountMap(mounts, key, name, bsp, what, buildArgs = []) {
  if (!existsSync(bsp)) {
    if (IN_CI) throw new Error(`viewer test: ${bsp} not found: CI must run ${what}`);
    return { map: null, skipReason: `${bsp} not found` };
  }
  const map = { sidecar: prepare(name, bsp, buildArgs), query: `?sidecar=/${key}/&world=/world/${key}/${name}.glb&animate=0` };
  mounts[`/${key}/`] = join(OUT, 'viewer', name, 'sidecar');
  mounts[`/world/${key}/`] = join(OUT, 'viewer', name);
  return { map, skipReason: null };
}

before(async () => {
  const sampleBsp = join(OUT, 'viewer', 'leafcube_sample_walls.bsp');
  mkdirSync(dirname(sampleBsp), { recursive: true });
  execFileSync(PYTHON, ['-m', 'leafcube.testing.faces', sampleBsp], { stdio: ['ignore', 'ignore', 'inherit'] });
  const mounts = { '/sample/': join(OUT, 'viewer', 'sample', 'sidecar'), '/world/sample/': join(OUT, 'viewer', 'sample') };
  maps.sample = { sidecar: prepare('sample', sampleBsp), query: '?sidecar=/sample/&world=/world/sample/sample.glb&animate=0' };
  const real = mountMap(mounts, 'map', MAP_NAME, MAP_BSP, 'the real map');
  maps[MAP_NAME] = real.map;
  mapSkipReason = real.skipReason;
  const props = mountMap(mounts, 'props', PROPS_MAP, PROPS_BSP, 'the props map', ['--game-dir', SHARED_PROPS]);
  propsMap = props.map;
  propsSkipReason = props.skipReason;
  server = await startServer({ root: CLIENT, mounts });
  browser = await launchChromium();
});

after(async () => {
  await browser?.close();
  await server?.close();
});

/** The direction (Source) the probe is looked at from: the pixel at the sphere's centre on screen has this normal. */
const VIEW_FROM = [0.3, 0.2, 0.25];
const PROBE_RADIUS = 12; // Source units (viewer.js)

/**
 * The linear colour of the probe's pixel facing VIEW_FROM at `p`, by the harness's CPU reference of the Source
 * formula (written independently of the client): the cube with the folded lights along the normal, plus each local
 * light's term at the sphere's surface point. The lookup (which lights, their colours) is the Node client's.
 */
function predictedProbe(sidecar, p, cube, result) {
  const len = Math.hypot(...VIEW_FROM);
  const n = VIEW_FROM.map((x) => x / len);
  if (!sidecar.hasLights) return sourceAmbient(cube, [n[0], n[2], -n[1]]);
  sidecar.computeLighting(p[0], p[1], p[2], result);
  const ambient = sourceAmbient(result.cube, [n[0], n[2], -n[1]]);
  const surface = p.map((x, k) => x + PROBE_RADIUS * n[k]);
  const local = sourceLocalLights(result, surface, n);
  return local === null ? null : ambient.map((x, k) => x + local[k]);
}

/**
 * Every ambient sample's position lifted 8 units (Source) in an open leaf and lit: the darkest and brightest by the
 * predicted colour of the probe's centre pixel there (mean of r, g, b), its largest channel, and the point with the
 * most local lights (1.1).
 */
function pickPoints(sidecar) {
  const { leafAmbient, leafBounds, samplePositions } = sidecar.arrays;
  const cube = new Float32Array(18);
  const result = new LightingResult();
  const points = [];
  for (let leaf = 0; leaf < sidecar.counts.leafs; leaf++) {
    if (leafAmbient[3 * leaf] !== leaf) continue;
    for (let s = leafAmbient[3 * leaf + 1]; s < leafAmbient[3 * leaf + 1] + leafAmbient[3 * leaf + 2]; s++) {
      const p = [0, 1, 2].map((a) => {
        const lo = leafBounds[6 * leaf + a];
        return lo + (samplePositions[3 * s + a] / 255) * (leafBounds[6 * leaf + 3 + a] - lo) + (a === 2 ? 8 : 0);
      });
      const at = sidecar.findLeaf(p[0], p[1], p[2]);
      if (sidecar.isSolidLeaf(at) || !sidecar.sampleAmbientCube(p[0], p[1], p[2], cube)) continue;
      let local = 0;
      const rgb = predictedProbe(sidecar, p, cube, result);
      if (rgb === null) continue; // on a light's radius cut-off: either side may be drawn
      if (sidecar.hasLights) local = result.count;
      const mean = (rgb[0] + rgb[1] + rgb[2]) / 3;
      if (mean > 0) points.push({ p, mean, peak: Math.max(...rgb), local });
    }
  }
  assert.ok(points.length >= 2, `${points.length} lit open sample points`);
  let lights = points[0];
  for (const q of points) if (q.local > lights.local) lights = q;
  points.sort((a, b) => a.mean - b.mean);
  return { dark: points[0], bright: points[points.length - 1], lights };
}

const viewerState = () => {
  const s = window.leafcubeViewer;
  return {
    ready: s.ready, error: s.error, world: s.world, samples: s.sampleCount, moves: s.moves, solid: s.solid,
    lit: s.entity?.lit, cube: Array.from(s.entity?.cube ?? []), exposure: s.exposure, props: s.props, propsError: s.propsError,
    origin: s.entity ? { ...s.entity.sourceOrigin } : null,
  };
};

/** The probe's on-screen brightness: the mean sRGB of an 8 x 8 px box at its centre (world and samples hidden). */
async function probePixels(viewer) {
  return viewer.evaluate(() => {
    const s = window.leafcubeViewer;
    const c = s.probeOnScreen();
    return s.readPixels(c.x - 4, c.y - 4, 8, 8).mean;
  });
}

const mean3 = (v) => (v[0] + v[1] + v[2]) / 3;

/**
 * A new page on the viewer for `map`, collecting page errors, console errors and warnings (not SwiftShader's
 * performance notes) and HTTP errors in `problems`; `opened` settles once the viewer is ready or has failed
 * (the caller awaits it inside its try, so the page is closed either way).
 */
async function openViewer(map) {
  const viewer = await browser.context.newPage();
  const problems = [];
  viewer.on('pageerror', (e) => problems.push(`pageerror: ${e.message}`));
  viewer.on('console', (m) => {
    if (/GL Driver Message \(OpenGL, Performance/.test(m.text())) return;
    if (m.type() === 'error' || m.type() === 'warning') problems.push(`${m.type()}: ${m.text()}`);
  });
  viewer.on('response', (r) => {
    if (r.status() >= 400) problems.push(`http ${r.status()}: ${r.url()}`);
  });
  const opened = (async () => {
    await viewer.setViewportSize({ width: WIDTH, height: HEIGHT });
    await viewer.goto(new URL(`viewer/${map.query}`, server.url).href);
    await viewer.waitForFunction(() => window.leafcubeViewer?.ready === true || window.leafcubeViewer?.error,
      null, { timeout: 60_000 });
  })();
  opened.catch(() => {}); // awaited by the caller; this keeps an early rejection from being reported unhandled
  return { viewer, problems, opened };
}

describe('the viewer (make view) with the world preview', () => {
  for (const which of ['sample', MAP_NAME]) {
    it(`${which}: draws the lit world, the probe gets brighter where the map is brighter, clicks place it`, async (t) => {
      const map = maps[which];
      if (!map) {
        t.skip(mapSkipReason);
        return;
      }
      const { viewer, problems, opened } = await openViewer(map);
      try {
        await opened;
        const first = await viewer.evaluate(viewerState);
        assert.equal(first.error, null);
        assert.equal(first.world.error, null);
        assert.ok(first.world.triangles > 100, `world triangles ${first.world.triangles}`);
        assert.ok(first.samples > 0);
        let hud = await viewer.locator('#hud').innerText();
        assert.match(hud, new RegExp(`world +${first.world.triangles} triangles, lit by its lightmaps`));
        assert.match(hud, /leaf +\d+ +(in solid +)?lit (true|false)/);
        assert.match(hud, /\+Z +\d+\.\d{4} \d+\.\d{4} \d+\.\d{4}/);
        await viewer.screenshot({ path: join(OUT, `viewer-${which}.png`) });
        // Static props (format 1.2) as lit markers, when the sidecar has any.
        const propCount = map.sidecar.counts.staticProps ?? 0;
        assert.equal(first.propsError, null);
        assert.equal(first.props, propCount);
        if (propCount > 0) assert.match(hud, new RegExp(`props ${propCount}`));
        // Wireframe: the world's triangles as lines (fewer pixels drawn), and back.
        const solidWorld = await viewer.evaluate(() => window.leafcubeViewer.readPixels(0, 0, 960, 600));
        await viewer.evaluate(() => window.leafcubeViewer.set('wireframe', true));
        const wire = await viewer.evaluate(() => window.leafcubeViewer.readPixels(0, 0, 960, 600));
        await viewer.screenshot({ path: join(OUT, `viewer-${which}-wireframe.png`) });
        await viewer.evaluate(() => window.leafcubeViewer.set('wireframe', false));
        assert.ok(wire.drawn < solidWorld.drawn - 0.1, `wireframe drew ${wire.drawn}, solid ${solidWorld.drawn}`);

        // The world's pixels: seen from inside the map, most of the canvas is world; without it, most is background.
        const { dark, bright, lights } = pickPoints(map.sidecar);
        await viewer.evaluate((p) => window.leafcubeViewer.moveToSource(p[0], p[1], p[2]), bright.p);
        await viewer.evaluate(() => {
          window.leafcubeViewer.set('samples', false);
          window.leafcubeViewer.lookAtProbe(0.3, 0.2, 0.25, 2.5);
        });
        const withWorld = await viewer.evaluate(() => window.leafcubeViewer.readPixels(0, 0, 960, 600));
        await viewer.evaluate(() => window.leafcubeViewer.set('exposure', 2));
        const brighter = await viewer.evaluate(() => window.leafcubeViewer.readPixels(0, 0, 960, 600));
        await viewer.evaluate(() => window.leafcubeViewer.set('exposure', 1));
        await viewer.evaluate(() => window.leafcubeViewer.set('world', false));
        const withoutWorld = await viewer.evaluate(() => window.leafcubeViewer.readPixels(0, 0, 960, 600));
        assert.ok(withWorld.drawn > 0.5, `world drawn on ${withWorld.drawn} of the canvas`);
        assert.ok(withoutWorld.drawn < withWorld.drawn - 0.3, `without the world ${withoutWorld.drawn}, with ${withWorld.drawn}`);
        assert.ok(mean3(brighter.mean) > mean3(withWorld.mean) + 5, `exposure 2: ${brighter.mean} vs ${withWorld.mean}`);

        // Dark -> bright: the probe's pixels (world hidden, so no wall stands between camera and probe), at an
        // exposure low enough that the bright place does not saturate.
        const exposure = 2 ** Math.floor(Math.log2(0.8 / bright.peak));
        await viewer.evaluate((e) => window.leafcubeViewer.set('exposure', e), Math.min(1, exposure));
        const shots = {};
        for (const [name, point] of [['dark', dark], ['bright', bright]]) {
          await viewer.evaluate(([p, view]) => {
            window.leafcubeViewer.moveToSource(p[0], p[1], p[2]);
            window.leafcubeViewer.lookAtProbe(...view, 0.9);
          }, [point.p, VIEW_FROM]);
          shots[name] = { pixels: await probePixels(viewer), state: await viewer.evaluate(viewerState) };
          await viewer.screenshot({ path: join(OUT, `viewer-${which}-${name}.png`) });
        }
        assert.ok(bright.mean > dark.mean * 1.5, `cube means ${dark.mean} -> ${bright.mean}: not a dark and a bright place`);
        assert.ok(mean3(shots.bright.pixels) > mean3(shots.dark.pixels) + 10,
          `probe pixels ${shots.dark.pixels} (dark, cube mean ${dark.mean}) -> ${shots.bright.pixels} (bright, ${bright.mean})`);
        assert.equal(shots.bright.state.solid, false);
        await viewer.evaluate(() => window.leafcubeViewer.set('exposure', 1));

        // A click on the floor (the world seen from straight above the probe) puts the probe 16 units above it.
        await viewer.evaluate(() => {
          window.leafcubeViewer.set('world', true);
          window.leafcubeViewer.lookAtProbe(0, 0, 1, 1.2);
        });
        const beforeClick = await viewer.evaluate(viewerState);
        const centre = await viewer.evaluate(() => window.leafcubeViewer.probeOnScreen());
        await viewer.mouse.click(centre.x, centre.y);
        const placed = await viewer.evaluate(viewerState);
        assert.equal(placed.moves, beforeClick.moves + 1, 'one click, one move');
        // Straight down from the probe: an upward-facing surface below it, the probe 16 units above, in the open.
        const o = placed.origin;
        const { hit, normal } = await viewer.evaluate(() => window.leafcubeViewer.lastPlacement);
        const where = `placed at ${JSON.stringify(o)} from ${JSON.stringify(beforeClick.origin)}, hit ${hit} normal ${normal}`;
        assert.ok(Math.hypot(hit[0] - beforeClick.origin.x, hit[1] - beforeClick.origin.y) < 0.5, where);
        assert.ok(hit[2] < beforeClick.origin.z && normal[2] > 0.7, where);
        for (let k = 0; k < 3; k++) assert.ok(Math.abs([o.x, o.y, o.z][k] - (hit[k] + 16 * normal[k])) < 0.01, where);
        assert.equal(placed.solid, false, `the probe is placed in the open: ${where}`);
        await viewer.screenshot({ path: join(OUT, `viewer-${which}-placed.png`) });

        // Keys move the probe (arrows), one lookup a move; the fly camera moves without a lookup.
        await viewer.keyboard.down('ArrowUp');
        await viewer.waitForTimeout(300);
        await viewer.keyboard.up('ArrowUp');
        const moved = await viewer.evaluate(() => window.leafcubeViewer.moves);
        assert.ok(moved > placed.moves, `moves ${placed.moves} -> ${moved}`);
        await viewer.keyboard.down('KeyW');
        await viewer.waitForTimeout(200);
        await viewer.keyboard.up('KeyW');
        assert.equal(await viewer.evaluate(() => window.leafcubeViewer.moves), moved);

        if (map.sidecar.hasLights) {
          // A 1.1 sidecar: the HUD lists the probe's local lights where it has some; L animates the styles.
          await viewer.evaluate((p) => window.leafcubeViewer.moveToSource(p[0], p[1], p[2]), lights.p);
          hud = await viewer.locator('#hud').innerText();
          const local = await viewer.evaluate(() => window.leafcubeViewer.localLights);
          assert.match(hud, /local +\d of \d+ candidates \(folded \d+\), \d+ lights in the map/);
          const listed = hud.split('\n').filter((l) => /^\s*#\d+ (surface|point|spot|sun) rgb /.test(l)).length;
          assert.equal(listed, local, hud);
          assert.match(hud, /styles +still \(L\)/);
          await viewer.keyboard.press('KeyL');
          await viewer.waitForTimeout(600);
          assert.equal(await viewer.evaluate(() => window.leafcubeViewer.animateStyles), true);
          await viewer.keyboard.press('KeyL');
          await viewer.evaluate(() => window.leafcubeViewer.set('world', true));
          await viewer.screenshot({ path: join(OUT, `viewer-${which}-lights.png`) });
        }
        // The solid-leaf warning: the probe put far below the map (in solid) says so.
        await viewer.evaluate((p) => window.leafcubeViewer.moveToSource(p[0], p[1], p[2] - 100000), dark.p);
        const inSolid = await viewer.evaluate(viewerState);
        assert.equal(inSolid.solid, map.sidecar.isSolidLeaf(map.sidecar.findLeaf(dark.p[0], dark.p[1], dark.p[2] - 100000)));
        assert.equal(inSolid.solid, true, 'far below the map is solid');
        assert.match(await viewer.locator('#hud').innerText(), /PROBE IN SOLID/);
        assert.doesNotMatch(hud, /PROBE IN SOLID/); // the HUD read in the open said nothing of the kind
        assert.deepEqual(problems, []);
      } finally {
        await viewer.close();
      }
    });
  }
});

// --- static props: a click on a marker lists the prop ---------------------------------------------------------------

/** gamebspfile.h (Source SDK 2013): each STATIC_PROP_* flag's bit, in bit order (the reference's table). */
const SDK_PROP_FLAGS = [
  [0x1, 'STATIC_PROP_FLAG_FADES'], [0x2, 'STATIC_PROP_USE_LIGHTING_ORIGIN'], [0x4, 'STATIC_PROP_NO_DRAW'],
  [0x8, 'STATIC_PROP_IGNORE_NORMALS'], [0x10, 'STATIC_PROP_NO_SHADOW'], [0x20, 'STATIC_PROP_SCREEN_SPACE_FADE'],
  [0x40, 'STATIC_PROP_NO_PER_VERTEX_LIGHTING'], [0x80, 'STATIC_PROP_NO_SELF_SHADOWING'],
  [0x100, 'STATIC_PROP_NO_PER_TEXEL_LIGHTING'],
];
/** propInfo column 3 (README, "Static props"): 0 stored, 1 illumposition, 2 fallback. */
const SOURCE_WORDS = ['stored', 'illumposition', 'fallback'];
const LIGHT_TYPES = ['surface', 'point', 'spot', 'sun'];

/**
 * The prop panel's lines for prop i as the Node client gives its facts, each a string the line must equal or a
 * RegExp it must match.
 */
function expectedPanel(sidecar, props, lighting, i) {
  const v3 = (a) => `(${[0, 1, 2].map((k) => a[3 * i + k].toFixed(1)).join(', ')})`;
  const esc = (t) => t.replace(/[.*+?^${}()|[\]\\]/g, '\\$&');
  const flags = props.flags(i) >>> 0;
  const names = SDK_PROP_FLAGS.filter(([bit]) => flags & bit).map(([, name]) => name);
  assert.equal(flags & ~0x1ff, 0, `prop ${i}: flags 0x${flags.toString(16)} beyond the SDK's`);
  const r = lighting.result(i);
  const file = props.manifestInfo.modelFiles[props.model(i)];
  const lines = [
    `prop     ${i} of ${props.count}`,
    `model    ${props.model(i)} ${props.modelName(i)}`,
    new RegExp(`^mdl      ${{ pakfile: 'in the pakfile', gameDir: 'in the game folder' }[file.foundIn] ?? 'none'}`),
    new RegExp(`^skin     ${props.skin(i)}   scale ${props.scales[i].toFixed(3)}$`),
    `flags    0x${flags.toString(16).padStart(8, '0')} ${names.join(' ') || '(none)'}`,
    `origin   Source ${v3(props.origins)}   angles ${v3(props.angles)}`,
    new RegExp(`^lit at   Source ${esc(v3(props.lightingOrigins))}   ${SOURCE_WORDS[props.lightingOriginSource(i)]} `),
    props.isBaked(i)
      ? new RegExp(`^baked    yes: ${props.bakedMeshesOf(i).length} meshes, ${props.bakedVertexCount(i)} vertices at LOD 0 `)
      : /^baked    no/,
    `leaf     ${r.leaf}   ${sidecar.isSolidLeaf(r.leaf) ? 'in solid   ' : ''}lit ${r.lit}`,
  ];
  if (sidecar.hasLights) {
    lines.push(`local    ${r.count} of ${r.candidates} candidates (folded ${r.folded})`);
    for (let k = 0; k < r.count; k++) {
      const c = [0, 1, 2].map((j) => r.color[3 * k + j].toFixed(3)).join(' ');
      lines.push(`  #${r.index[k]} ${LIGHT_TYPES[r.type[k]]} rgb ${c} score ${Number(r.score[k]).toPrecision(4)}`);
    }
  }
  return lines;
}

/** The lit cube (ambient + folded lights) the Node client gives at prop i's origin itself (not its lighting origin). */
function cubeAt(sidecar, origins, i) {
  const r = new LightingResult();
  sidecar.computeLighting(origins[3 * i], origins[3 * i + 1], origins[3 * i + 2], r);
  return Array.from(r.cube);
}

/** The props a map's test clicks: the unbaked one with the most local lights, and the first baked one. */
function propsToClick(props, lighting) {
  let unbaked = -1;
  let baked = -1;
  for (let i = 0; i < props.count; i++) {
    if (props.isBaked(i)) {
      if (baked < 0) baked = i;
    } else if (unbaked < 0 || lighting.result(i).count > lighting.result(unbaked).count) {
      unbaked = i;
    }
  }
  return [unbaked, baked].filter((i) => i >= 0);
}

describe('the viewer\'s static props', () => {
  for (const which of [MAP_NAME, PROPS_MAP]) {
    it(`${which}: a click on a prop's marker lists it as the Node client lights it`, async (t) => {
      const map = which === PROPS_MAP ? propsMap : maps[which];
      if (!map) {
        t.skip(which === PROPS_MAP ? propsSkipReason : mapSkipReason);
        return;
      }
      const props = staticPropsOf(map.sidecar);
      const lighting = new StaticPropLighting(map.sidecar, props);
      assert.ok(props.count > 0, `${which} has props`);
      if (which === PROPS_MAP) assert.equal(props.manifestInfo.lightingOriginSources.illumposition, props.count, 'built with --game-dir');
      const { viewer, problems, opened } = await openViewer(map);
      try {
        await opened;
        const state = await viewer.evaluate(viewerState);
        assert.equal(state.error, null);
        assert.equal(state.propsError, null);
        assert.equal(state.props, props.count);
        assert.equal(await viewer.locator('#prop').isVisible(), false, 'no prop selected yet');
        await viewer.evaluate(() => window.leafcubeViewer.set('samples', false));
        await viewer.keyboard.press('KeyB'); // the probe's leaf box off: its edges may cross a prop's pixels
        const chosen = propsToClick(props, lighting);
        let litElsewhere = 0; // chosen props whose cube at the lighting origin is not the one at their origin
        for (const i of chosen) {
          // From above and a little aside, 0.8 m (31 units) away: the marker's top stands out of the floor it is on.
          await viewer.evaluate((p) => window.leafcubeViewer.lookAtProp(p, 0.3, 0.2, 1, 0.8), i);
          const at = await viewer.evaluate((p) => window.leafcubeViewer.propOnScreen(p), i);
          const moves = await viewer.evaluate(() => window.leafcubeViewer.moves);
          await viewer.mouse.click(at.x, at.y);
          const pick = await viewer.evaluate(() => window.leafcubeViewer.lastPick);
          assert.deepEqual(pick, { kind: 'prop', prop: i }, `${which}: the click at prop ${i}'s origin`);
          assert.equal(await viewer.evaluate(() => window.leafcubeViewer.moves), moves, 'a prop click does not move the probe');
          const lines = (await viewer.locator('#prop').innerText()).split('\n');
          assert.deepEqual(lines, await viewer.evaluate(() => window.leafcubeViewer.propPanel));
          const expected = expectedPanel(map.sidecar, props, lighting, i);
          assert.equal(lines.length, expected.length, lines.join('\n'));
          for (let k = 0; k < expected.length; k++) {
            if (expected[k] instanceof RegExp) assert.match(lines[k], expected[k], `prop ${i} line ${k}`);
            else assert.equal(lines[k], expected[k], `prop ${i} line ${k}`);
          }
          await viewer.screenshot({ path: join(OUT, `viewer-${which}-prop-${i}.png`) });
          // The marker is lit at the lighting origin: its instance holds the Node client's cube there, bit for bit.
          const uploaded = await viewer.evaluate((p) => window.leafcubeViewer.propInstanceCube(p), i);
          assert.deepEqual(uploaded, Array.from(lighting.result(i).cube), `prop ${i}: the marker's cube`);
          litElsewhere += uploaded.some((x, k) => x !== cubeAt(map.sidecar, props.origins, i)[k]) ? 1 : 0;
          // The marker's pixels and the dot at the lighting origin (the Node client's; world hidden): drawn with the
          // props, gone without them.
          // The dot is seen from aside (from above it may lie behind the camera), the camera aimed at it.
          const lo = Array.from(props.lightingOrigins.subarray(3 * i, 3 * i + 3));
          const read = (c, half) => viewer.evaluate(([q, h]) => window.leafcubeViewer.readPixels(q.x - h, q.y - h, 2 * h, 2 * h), [c, half]);
          const dotView = () => viewer.evaluate((p) => {
            window.leafcubeViewer.lookAtSource(p, 1, -0.7, 0.3, 1.5);
            return window.leafcubeViewer.sourceOnScreen(p[0], p[1], p[2]);
          }, lo);
          const propView = () => viewer.evaluate((p) => window.leafcubeViewer.lookAtProp(p, 0.3, 0.2, 1, 0.8), i);
          await viewer.evaluate(() => window.leafcubeViewer.set('world', false));
          const dot = await dotView();
          assert.ok(Math.abs(dot.x - WIDTH / 2) < 1 && Math.abs(dot.y - HEIGHT / 2) < 1, `the dot at the centre: ${JSON.stringify(dot)}`);
          const shown = [await read(at, 2), await read(dot, 1)];
          await propView();
          shown[0] = await read(at, 2);
          await viewer.evaluate(() => window.leafcubeViewer.set('props', false));
          const hidden = [await read(at, 2)];
          await dotView();
          hidden.push(await read(dot, 1));
          assert.ok(shown[0].drawn > 0.9 && hidden[0].drawn < 0.1, `prop ${i}: marker drawn ${shown[0].drawn}, without props ${hidden[0].drawn}`);
          assert.ok(shown[1].drawn > 0.7 && hidden[1].drawn < 0.3,
            `prop ${i}: lighting origin ${lo} drawn ${shown[1].drawn}, without props ${hidden[1].drawn}`);
          assert.equal(await viewer.locator('#prop').isVisible(), false, 'the props toggle closes the panel');
          await viewer.evaluate(() => {
            window.leafcubeViewer.set('props', true);
            window.leafcubeViewer.set('world', true);
          });
        }
        assert.ok(litElsewhere > 0, `${which}: every chosen prop's cube at its lighting origin equals the one at its origin`);
        assert.deepEqual(problems, []);
      } finally {
        await viewer.close();
      }
    });
  }
});
