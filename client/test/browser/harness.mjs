/**
 * Browser test helpers: launching Debian's Chromium through playwright-core, a tiny PNG writer, the CPU
 * reference of the shader's formula and the pixel comparison.
 */

import { spawnSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { deflateSync } from 'node:zlib';

import { startServer } from '../../viewer/server.mjs';

/** The client folder (the test pages' server root). */
export const CLIENT = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
/** The repository's checkout. */
export const REPO = resolve(CLIENT, '..');
/** Where the browser tests write screenshots, error images and reports. */
export const OUT = join(REPO, 'build', 'browser');
/** The project's CLI in the checkout's virtualenv. */
export const LEAFCUBE = join(REPO, '.venv', 'bin', 'leafcube');

/** The Chromium binary: Debian's package (LEAFCUBE_CHROMIUM overrides). */
export const CHROMIUM = process.env.LEAFCUBE_CHROMIUM ?? '/usr/bin/chromium';
/** Flags for a quiet headless run: no sandbox (root), no background networking or updates. */
export const CHROMIUM_ARGS = [
  '--headless',
  '--no-sandbox',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
];

/**
 * Flags that give WebGPU headless: a Dawn adapter on SwiftShader Vulkan (`isFallbackAdapter`). Canvas presentation
 * stays broken headless: render into a RenderTarget and read it back.
 */
export const WEBGPU_ARGS = ['--enable-unsafe-webgpu'];

/**
 * Launches headless Chromium with a fresh profile folder (removed by `close`).
 * @param {string[]} [extraArgs] more flags, e.g. {@link WEBGPU_ARGS}
 * @returns {Promise<{ context: import('playwright-core').BrowserContext, close: () => Promise<void> }>}
 */
export async function launchChromium(extraArgs = []) {
  if (!existsSync(CHROMIUM)) {
    throw new Error(`browser test: ${CHROMIUM} is missing: run \`make test-browser\` (it installs Debian's chromium) ` +
      'or `apt-get update && apt-get install -y chromium`');
  }
  const { chromium } = await import('playwright-core');
  const profile = mkdtempSync(join(tmpdir(), 'leafcube-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: [...CHROMIUM_ARGS, ...extraArgs],
    viewport: { width: 1024, height: 768 },
  });
  return {
    context,
    close: async () => {
      await context.close();
      rmSync(profile, { recursive: true, force: true });
    },
  };
}

/**
 * Serves the client folder (plus `mounts`), launches Chromium and opens a test page on it, collecting the page's
 * problems in `consoleProblems`: console errors and warnings (but Chromium's own "GL Driver Message (OpenGL,
 * Performance" notes: readPixels stalls are not problems), uncaught page errors and HTTP responses >= 400. Resolves
 * once the page sets `window[readyFlag] === true` (30 s at most).
 * @param {string} path the page, relative to the client folder, e.g. 'test/browser/shaders.html'
 * @param {{ mounts?: Record<string, string>, chromiumArgs?: string[], readyFlag?: string }} [options]
 * @returns {Promise<{ page: import('playwright-core').Page, consoleProblems: string[], close: () => Promise<void> }>}
 */
export async function openTestPage(path, { mounts = {}, chromiumArgs = [], readyFlag = 'leafcubeTestReady' } = {}) {
  mkdirSync(OUT, { recursive: true });
  const server = await startServer({ root: CLIENT, mounts });
  let browser = null;
  try {
    browser = await launchChromium(chromiumArgs);
    const page = await browser.context.newPage();
    /** @type {string[]} */
    const consoleProblems = [];
    page.on('console', (m) => {
      if (/GL Driver Message \(OpenGL, Performance/.test(m.text())) return;
      if (m.type() === 'error' || m.type() === 'warning') consoleProblems.push(`${m.type()}: ${m.text()}`);
    });
    page.on('pageerror', (e) => consoleProblems.push(`pageerror: ${e.message}`));
    page.on('response', (r) => {
      if (r.status() >= 400) consoleProblems.push(`http ${r.status()}: ${r.url()}`);
    });
    await page.goto(new URL(path, server.url).href);
    await page.waitForFunction((flag) => /** @type {any} */ (window)[flag] === true, readyFlag, { timeout: 30_000 });
    const opened = browser;
    return {
      page,
      consoleProblems,
      close: async () => {
        await opened.close();
        await server.close();
      },
    };
  } catch (e) {
    await browser?.close();
    await server.close();
    throw e;
  }
}

/**
 * Decodes a page view's readback (`view.pixels.base64`) into `view.rgba` (readPixels order: bottom row first).
 * @param {any} view
 * @returns {Uint8Array} view.rgba
 */
export function decodePixels(view) {
  const bytes = Buffer.from(view.pixels.base64, 'base64');
  view.rgba = new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.length);
  return view.rgba;
}

/**
 * Writes a canvas screenshot (`canvas.toDataURL('image/png')`) as a PNG file.
 * @param {string} file
 * @param {string} dataUrl
 */
export function writeDataUrlPng(file, dataUrl) {
  writeFileSync(file, Buffer.from(dataUrl.split(',')[1], 'base64'));
}

/**
 * Writes RGBA pixels in readPixels order (bottom row first) as a PNG file (top row first), e.g. compareView's error.
 * @param {string} file
 * @param {Uint8Array} rgba
 * @param {number} width
 * @param {number} height
 */
export function writeBottomUpPng(file, rgba, width, height) {
  writeFileSync(file, encodePng(flipRows(rgba, width, height), width, height));
}

/**
 * The mean over a view's pixels of r + g + b (8-bit levels): how bright the whole picture is.
 * @param {{ rgba: Uint8Array }} view
 */
export function meanRgbSum(view) {
  let sum = 0;
  for (let i = 0; i < view.rgba.length; i += 4) sum += view.rgba[i] + view.rgba[i + 1] + view.rgba[i + 2];
  return sum / (view.rgba.length / 4);
}

/**
 * Writes the CLI's built-in sample map (its desk lamp is a switchable light) into `dir` and builds its sidecar.
 * @param {string} dir
 * @returns {string} the sidecar's folder (dir/sidecar)
 */
export function buildSampleSidecar(dir) {
  mkdirSync(dir, { recursive: true });
  runLeafcube(LEAFCUBE, ['sample', '-o', join(dir, 'leafcube_sample.bsp')]);
  buildSidecar(LEAFCUBE, join(dir, 'leafcube_sample.bsp'), join(dir, 'sidecar'));
  return join(dir, 'sidecar');
}

/**
 * Runs the project's CLI.
 * @param {string} leafcube path of .venv/bin/leafcube
 * @param {string[]} args
 */
export function runLeafcube(leafcube, args) {
  if (!existsSync(leafcube)) {
    throw new Error(`browser test: ${leafcube} is missing: run \`make test-browser\` (it installs the Python side)`);
  }
  const r = spawnSync(leafcube, args, { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`browser test: leafcube ${args.join(' ')} failed:\n${r.stderr}${r.stdout}`);
}

/**
 * Builds a sidecar with the project's CLI.
 * @param {string} leafcube path of .venv/bin/leafcube
 * @param {string} bsp
 * @param {string} out
 */
export function buildSidecar(leafcube, bsp, out) {
  runLeafcube(leafcube, ['build', bsp, '-o', out, '-q']);
}

// --- PNG ---------------------------------------------------------------------------------------------

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

/** @param {Uint8Array} bytes */
function crc32(bytes) {
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/**
 * @param {string} type
 * @param {Uint8Array} data
 */
function chunk(type, data) {
  const out = Buffer.alloc(12 + data.length);
  out.writeUInt32BE(data.length, 0);
  out.write(type, 4, 'latin1');
  Buffer.from(data).copy(out, 8);
  out.writeUInt32BE(crc32(out.subarray(4, 8 + data.length)), 8 + data.length);
  return out;
}

/**
 * Encodes RGBA pixels as a PNG.
 * @param {Uint8Array} rgba rows top to bottom
 * @param {number} width
 * @param {number} height
 * @returns {Buffer}
 */
export function encodePng(rgba, width, height) {
  const raw = Buffer.alloc((4 * width + 1) * height);
  for (let y = 0; y < height; y++) {
    raw[y * (4 * width + 1)] = 0;
    Buffer.from(rgba.buffer, rgba.byteOffset + 4 * width * y, 4 * width).copy(raw, y * (4 * width + 1) + 1);
  }
  const header = Buffer.alloc(13);
  header.writeUInt32BE(width, 0);
  header.writeUInt32BE(height, 4);
  header[8] = 8;
  header[9] = 6;
  return Buffer.concat([
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
    chunk('IHDR', header),
    chunk('IDAT', deflateSync(raw)),
    chunk('IEND', new Uint8Array(0)),
  ]);
}

/**
 * Flips readPixels rows (bottom first) to top first.
 * @param {Uint8Array} rgba
 * @param {number} width
 * @param {number} height
 */
export function flipRows(rgba, width, height) {
  const out = new Uint8Array(rgba.length);
  const row = 4 * width;
  for (let y = 0; y < height; y++) out.set(rgba.subarray(y * row, (y + 1) * row), (height - 1 - y) * row);
  return out;
}

// --- the CPU reference -----------------------------------------------------------------------------

/**
 * three.js's linear -> sRGB transfer (colorspace_pars_fragment sRGBTransferOETF), then 8-bit.
 * @param {number} v linear
 */
export function linearToSrgb8(v) {
  const c = Math.min(Math.max(v, 0), 1);
  const s = c <= 0.0031308 ? c * 12.92 : 1.055 * c ** 0.41666 - 0.055;
  return Math.round(Math.min(Math.max(s, 0), 1) * 255);
}

/**
 * The Source evaluation for a three.js world normal, written independently of the client (Source axes:
 * (x, -z, y); faces +X, -X, +Y, -Y, +Z, -Z).
 * @param {ArrayLike<number>} cube
 * @param {number[]} n three world normal
 * @returns {number[]} linear rgb
 */
export function sourceAmbient(cube, n) {
  const s = [n[0], -n[2], n[1]];
  const out = [0, 0, 0];
  for (let axis = 0; axis < 3; axis++) {
    const face = 2 * axis + (s[axis] < 0 ? 1 : 0);
    const w = s[axis] * s[axis];
    for (let c = 0; c < 3; c++) out[c] += w * cube[3 * face + c];
  }
  return out;
}

/** For each three.js world axis +X, -X, +Y, -Y, +Z, -Z: its vector and the Source face it shows. */
export const THREE_AXES = [
  { name: 'three +X = Source +X', v: [1, 0, 0], face: 0 },
  { name: 'three -X = Source -X', v: [-1, 0, 0], face: 1 },
  { name: 'three +Y = Source +Z (top)', v: [0, 1, 0], face: 4 },
  { name: 'three -Y = Source -Z (bottom)', v: [0, -1, 0], face: 5 },
  { name: 'three +Z = Source -Y', v: [0, 0, 1], face: 3 },
  { name: 'three -Z = Source +Y', v: [0, 0, -1], face: 2 },
];

/**
 * Pixels whose surface-light emitter cosine is this close to the 0.01 cut are not compared: the rasterised position
 * lies on the sphere's polygons (a few thousandths of a Source unit off the sphere), which moves the cosine by far
 * less than this.
 */
export const EMITTER_BAND = 0.001;

/**
 * The local-light term of the spec ("Lighting at a point"), written independently of the client, all in Source space:
 * color * dist * cone * max(0, N.D) per light, where a surface light's cone is its emitter cosine where that is > 0.01
 * and 0 elsewhere (the spec's surface cut; not the spot formula on its cone parameters). Returns null when P lies
 * within `band` Source units of a light's radius cut-off, or when a surface light's emitter cosine there is within
 * {@link EMITTER_BAND} of its 0.01 cut (the discontinuities: a rasterised pixel, whose position lies on the
 * sphere's polygons, may fall on either side).
 * @param {{ count: number, type: number[], position: number[], direction: number[], color: number[],
 *   attenuation: number[], cone: number[] }} L
 * @param {number[]} P Source units
 * @param {number[]} N unit, Source axes
 * @param {number} [band=0.5]
 * @returns {number[] | null} linear rgb
 */
export function sourceLocalLights(L, P, N, band = 0.5) {
  const terms = sourceLocalLightTerms(L, P, band);
  if (terms === null) return null;
  const out = [0, 0, 0];
  for (const { D, weighted } of terms) {
    const lambert = Math.max(0, N[0] * D[0] + N[1] * D[1] + N[2] * D[2]);
    for (let k = 0; k < 3; k++) out[k] += weighted[k] * lambert;
  }
  return out;
}

/**
 * The per-light terms of {@link sourceLocalLights} before the N.D factor: for each light, D (unit, Source space,
 * towards the light) and `weighted` = color * dist * cone. Null at a discontinuity (as sourceLocalLights).
 * @param {{ count: number, type: number[], position: number[], direction: number[], color: number[],
 *   attenuation: number[], cone: number[] }} L
 * @param {number[]} P Source units
 * @param {number} [band=0.5]
 * @returns {{ D: number[], weighted: number[] }[] | null}
 */
export function sourceLocalLightTerms(L, P, band = 0.5) {
  const out = [];
  for (let i = 0; i < L.count; i++) {
    const pos = L.position.slice(3 * i, 3 * i + 3);
    const axis = L.direction.slice(3 * i, 3 * i + 3);
    const [c, l, q, radius] = L.attenuation.slice(4 * i, 4 * i + 4);
    const [stopdot, stopdot2, exponent] = L.cone.slice(3 * i, 3 * i + 3);
    let D;
    let dist;
    if (L.type[i] === 3) {
      D = axis.map((x) => -x);
      dist = 1;
    } else {
      const v = [pos[0] - P[0], pos[1] - P[1], pos[2] - P[2]];
      const d = Math.hypot(...v);
      D = v.map((x) => x / d);
      if (radius > 0 && Math.abs(d - radius) < band) return null;
      if (radius > 0 && d > radius) dist = 0;
      else if (L.type[i] === 0) dist = 1 / Math.max(1, d * d);
      else dist = 1 / (c + l * d + q * d * d);
    }
    const cosine = -(D[0] * axis[0] + D[1] * axis[1] + D[2] * axis[2]);
    let cone;
    if (L.type[i] === 0) {
      if (Math.abs(cosine - 0.01) < EMITTER_BAND) return null;
      cone = cosine > 0.01 ? cosine : 0;
    } else if (cosine <= stopdot2) cone = 0;
    else if (cosine >= stopdot) cone = 1;
    else cone = Math.pow((cosine - stopdot2) / (stopdot - stopdot2), exponent);
    out.push({ D, weighted: [0, 1, 2].map((k) => L.color[3 * i + k] * dist * cone) });
  }
  return out;
}

/**
 * The specular materials' parameters (localLightSpecular) the pages use and {@link specularLocalFor} assumes, by
 * sphere kind: linear specular colour, shininess (Phong); roughness (Standard, Physical; metalness 0).
 */
export const SPECULAR = { phongSpecular: { specular: 0.3, shininess: 40 }, standardSpecular: { roughness: 0.35 },
  physicalSpecular: { roughness: 0.35 } };

const dot3 = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const unit = (v) => {
  const l = Math.hypot(...v);
  return v.map((x) => x / l);
};
/** three's F_Schlick (the Epic exp2 form). */
const schlick = (f0, f90, dotVH) => {
  const fresnel = 2 ** ((-5.55473 * dotVH - 6.98316) * dotVH);
  return f0 * (1 - fresnel) + f90 * fresnel;
};

/**
 * The CPU reference of the local lights given to three's direct term (written from three's BRDFs, not from the
 * client): per light, irradiance = max(0, N.L) x PI x color x dist x cone; Phong: diffuse irradiance / PI plus
 * Blinn-Phong irradiance x F x 1/4 x (s/2 + 1)/PI x (N.H)^s; Standard/Physical (dielectric, f0 0.04, f90 1): diffuse
 * irradiance / PI x (1 - F), GGX irradiance x F x V_SmithCorrelated x D (alpha = (roughness + three's geometry
 * roughness)^2, the latter from the sphere's screen-space normal derivatives); the multi-scattering factor
 * (1 + 0.04 (1/Ess - 1), under 1%) is left out.
 */
/**
 * A `localOf` for {@link compareView}: the local lights through three's direct-light BRDFs, for a view of spheres
 * (orthographic camera) whose kinds are keys of {@link SPECULAR}.
 * @param {any} image a view (cameraMatrixWorld, ortho, pixels)
 */
export function specularLocalFor(image) {
  const m = image.cameraMatrixWorld;
  const right = [m[0], m[1], m[2]];
  const up = [m[4], m[5], m[6]];
  const pixel = (image.ortho.right - image.ortho.left) / image.pixels.width; // scene units per pixel
  return (s, lights, P, normal, view) => specularLocal(s, lights, P, normal, view, (() => {
    // three's geometry roughness (getGeometryRoughness: the largest |dFdx|, |dFdy| component of the view normal):
    // on a sphere seen orthographically, d n / d pixel = pixel / R x (1, 0, -x / z) and (0, 1, -y / z).
    const x = Math.abs(dot3(normal, right));
    const y = Math.abs(dot3(normal, up));
    const z = Math.max(1e-3, dot3(normal, view));
    return (pixel / s.radius) * Math.max(1, x / z, y / z);
  })());
}

/**
 * @param {any} s
 * @param {any} lights
 * @param {number[]} P Source units
 * @param {number[]} normal three world
 * @param {number[]} view towards the camera, three world
 * @param {number} geometryRoughness
 * @returns {number[] | null}
 */
function specularLocal(s, lights, P, normal, view, geometryRoughness) {
  const terms = sourceLocalLightTerms(lights, P);
  if (terms === null) return null;
  const p = SPECULAR[s.kind];
  const N = normal;
  const V = view;
  const out = [0, 0, 0];
  for (const { D, weighted } of terms) {
    const L = [D[0], D[2], -D[1]]; // Source -> three
    const dotNL = Math.max(0, Math.min(1, dot3(N, L)));
    if (dotNL === 0) continue;
    const H = unit([L[0] + V[0], L[1] + V[1], L[2] + V[2]]);
    const dotNH = Math.max(0, Math.min(1, dot3(N, H)));
    const dotVH = Math.max(0, Math.min(1, dot3(V, H)));
    let diffuse;
    let specular;
    if (s.kind === 'phongSpecular') {
      diffuse = 1 / Math.PI;
      specular = schlick(p.specular, 1, dotVH) * 0.25 * ((p.shininess * 0.5 + 1) / Math.PI) * dotNH ** p.shininess;
    } else {
      const F = schlick(0.04, 1, dotVH);
      const alpha = Math.min(1, Math.max(p.roughness, 0.045) + geometryRoughness) ** 2;
      const a2 = alpha * alpha;
      const dotNV = Math.max(0, Math.min(1, dot3(N, V)));
      const gv = dotNL * Math.sqrt(a2 + (1 - a2) * dotNV * dotNV);
      const gl = dotNV * Math.sqrt(a2 + (1 - a2) * dotNL * dotNL);
      const vis = 0.5 / Math.max(gv + gl, 1e-6);
      const denom = 1 - dotNH * dotNH * (1 - a2);
      const d = a2 / (denom * denom) / Math.PI;
      diffuse = (1 - F) / Math.PI;
      specular = F * vis * d;
    }
    for (let k = 0; k < 3; k++) out[k] += dotNL * Math.PI * weighted[k] * (diffuse + specular);
  }
  return out;
}

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];

/**
 * Compares one rendered view with the CPU reference, sphere by sphere, over the pixels within `disc` radii of each
 * sphere's centre (its silhouette edge is a polygon: left out).
 * @param {any} view a view of the page's renderGrid result, with `rgba` (readPixels order) decoded
 * @param {{ sun: { direction: number[], strength: number } | null, disc?: number, cubeOf: (s: any) => ArrayLike<number>,
 *   lightsOf?: (s: any) => any, scale?: number, localOf?: (s: any, lights: any, P: number[], normal: number[],
 *   view: number[]) => number[] | null }} o `lightsOf`: the sphere's local lights (Source space) for
 *   {@link sourceLocalLights}, or null; `scale`: Source units per scene unit of the view (a sphere's own `scale`
 *   wins); `localOf`: another reference of the local lights' term (P in Source units; the normal and the direction
 *   towards the (orthographic) camera in three world space), e.g. with specular
 */
export function compareView(view, o) {
  const { width: W, height: H } = view.pixels;
  const m = view.cameraMatrixWorld;
  const right = [m[0], m[1], m[2]];
  const up = [m[4], m[5], m[6]];
  const back = [m[8], m[9], m[10]];
  const eye = [m[12], m[13], m[14]];
  const { left, right: r, top, bottom } = view.ortho;
  const disc = o.disc ?? 0.9;
  const rgba = view.rgba;
  /** @type {Uint8Array} */
  const error = new Uint8Array(4 * W * H); // |pixel - reference| x 16, bottom row first
  for (let i = 3; i < error.length; i += 4) error[i] = 255;
  const spheres = view.spheres.map((s) => {
    const cube = o.cubeOf(s);
    const rel = sub(s.center, eye);
    const cx = dot(rel, right);
    const cy = dot(rel, up);
    const R = s.radius;
    const pxOf = (xv) => (xv - left) / (r - left) * W - 0.5;
    const pyOf = (yv) => (yv - bottom) / (top - bottom) * H - 0.5;
    const x0 = Math.max(0, Math.floor(pxOf(cx - R)));
    const x1 = Math.min(W - 1, Math.ceil(pxOf(cx + R)));
    const y0 = Math.max(0, Math.floor(pyOf(cy - R)));
    const y1 = Math.min(H - 1, Math.ceil(pyOf(cy + R)));
    let n = 0;
    let max = 0;
    let sumAbs = 0;
    let sumSigned = 0;
    let skipped = 0;
    let brightest = { excess: -Infinity, normal: null }; // where the pixel exceeds the reference most
    const lights = o.lightsOf ? o.lightsOf(s) : null;
    const scale = s.scale ?? o.scale ?? 1;
    /** @param {number[]} normal @returns {number[] | null} */
    const expected = (normal) => {
      const lin = sourceAmbient(cube, normal);
      if (o.sun) {
        const d = Math.max(0, dot(normal, o.sun.direction)) * o.sun.strength;
        for (let c = 0; c < 3; c++) lin[c] += d;
      }
      if (lights) {
        // The surface point of the sphere with this normal, in Source units; the normal in Source axes.
        const P = [0, 1, 2].map((k) => s.center[k] + R * normal[k]);
        const Ps = [P[0] * scale, -P[2] * scale, P[1] * scale];
        const local = o.localOf ? o.localOf(s, lights, Ps, normal, back)
          : sourceLocalLights(lights, Ps, [normal[0], -normal[2], normal[1]]);
        if (local === null) return null;
        for (let c = 0; c < 3; c++) lin[c] += local[c];
      }
      return lin.map(linearToSrgb8);
    };
    for (let py = y0; py <= y1; py++) {
      const yv = bottom + (py + 0.5) * (top - bottom) / H;
      const dy = yv - cy;
      for (let px = x0; px <= x1; px++) {
        const xv = left + (px + 0.5) * (r - left) / W;
        const dx = xv - cx;
        const d2 = dx * dx + dy * dy;
        if (d2 > (disc * R) ** 2) continue;
        const nz = Math.sqrt(R * R - d2);
        const normal = [0, 1, 2].map((k) => (right[k] * dx + up[k] * dy + back[k] * nz) / R);
        const want = expected(normal);
        if (want === null) {
          skipped++;
          continue;
        }
        const at = 4 * (py * W + px);
        const excess = rgba[at] + rgba[at + 1] + rgba[at + 2] - want[0] - want[1] - want[2];
        if (excess > brightest.excess) brightest = { excess, normal };
        for (let c = 0; c < 3; c++) {
          const diff = rgba[at + c] - want[c];
          const a = Math.abs(diff);
          if (a > max) max = a;
          sumAbs += a;
          sumSigned += diff;
          error[at + c] = Math.min(255, 16 * a);
        }
        n++;
      }
    }
    // The poles facing the camera: the pixel where the normal is a world axis shows that axis's Source face.
    const poles = [];
    for (const axis of THREE_AXES) {
      const facing = dot(axis.v, back);
      if (facing < 0.35) continue;
      const px = Math.round(pxOf(cx + R * dot(axis.v, right)));
      const py = Math.round(pyOf(cy + R * dot(axis.v, up)));
      const at = 4 * (py * W + px);
      const got = [rgba[at], rgba[at + 1], rgba[at + 2]];
      const want = expected(axis.v) ?? [NaN, NaN, NaN];
      const faceOnly = [0, 1, 2].map((c) => linearToSrgb8(cube[3 * axis.face + c]));
      poles.push({ axis: axis.name, got, want, faceOnly, error: Math.max(...got.map((g, c) => Math.abs(g - want[c]))) });
    }
    return {
      row: s.row, col: s.col, label: s.label, kind: s.kind, source: s.source,
      pixels: n, skipped, brightest, maxError: max, meanAbsError: sumAbs / (3 * n), meanSignedError: sumSigned / (3 * n), poles,
    };
  });
  return { spheres, error };
}

/**
 * The largest per-channel difference between two spheres of one view over the first one's disc (`disc` radii):
 * the second is read at the same place relative to its own centre (the pixel offset between the centres, which a
 * grid of whole cells makes a whole number of pixels).
 * @param {any} view
 * @param {any} a a sphere of view.spheres
 * @param {any} b
 * @param {number} [disc=0.9]
 * @returns {{ max: number, pixels: number }}
 */
export function sphereDifference(view, a, b, disc = 0.9) {
  const { width: W, height: H } = view.pixels;
  const m = view.cameraMatrixWorld;
  const right = [m[0], m[1], m[2]];
  const up = [m[4], m[5], m[6]];
  const eye = [m[12], m[13], m[14]];
  const { left, right: r, top, bottom } = view.ortho;
  const toPixel = (c) => {
    const rel = sub(c, eye);
    return [(dot(rel, right) - left) / (r - left) * W - 0.5, (dot(rel, up) - bottom) / (top - bottom) * H - 0.5];
  };
  const [ax, ay] = toPixel(a.center);
  const [bx, by] = toPixel(b.center);
  const dx = Math.round(bx - ax);
  const dy = Math.round(by - ay);
  const R = a.radius / (r - left) * W;
  let max = 0;
  let pixels = 0;
  for (let py = Math.floor(ay - R); py <= Math.ceil(ay + R); py++) {
    for (let px = Math.floor(ax - R); px <= Math.ceil(ax + R); px++) {
      if ((px - ax) ** 2 + (py - ay) ** 2 > (disc * R) ** 2) continue;
      const i = 4 * (py * W + px);
      const j = 4 * ((py + dy) * W + px + dx);
      for (let c = 0; c < 3; c++) max = Math.max(max, Math.abs(view.rgba[i + c] - view.rgba[j + c]));
      pixels++;
    }
  }
  return { max, pixels };
}

/**
 * A small deterministic PRNG (mulberry32).
 * @param {number} seed
 */
export function prng(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}
