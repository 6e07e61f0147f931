/**
 * Test fixtures: a small hand-designed sidecar built in memory exactly per the format 1.0 spec
 * (pipeline/leafcube/sidecar/__init__.py), independently of the client code, plus a literal reference lookup; and
 * format 1.1 sidecars with world lights (LIGHT_TREE, withLights) and a literal reference of the spec's
 * "Lighting at a point" (referenceLighting), written from the docstring without sharing code with the client.
 *
 * The tree (Source units):
 *
 *   node 0: plane 0 (x >= 0) ? node 1 : node 2
 *   node 1: plane 1 (y >= 16) ? leaf 1 : leaf 2
 *   node 2: plane 2 (z >= -8) ? leaf 3 : leaf 0
 *
 *   leaf 0  x < 0, z < -8   solid "error" leaf, unlit (-1, 0, 0)
 *   leaf 1  x >= 0, y >= 16 samples 0 and 1 (own)
 *   leaf 2  x >= 0, y < 16  borrows leaf 1's samples (1, 0, 2)
 *   leaf 3  x < 0, z >= -8  sample 2 (own)
 */

import { createHash } from 'node:crypto';
import zstdCodec from 'zstd-codec';

import { FORMAT } from '../src/format.js';

/** @typedef {{ planes: number[][], nodes: number[][], leafBounds: number[][], leafAmbient: number[][],
 *   samplePositions: number[][], sampleColors: number[][][], sampleExponents: number[][] }} Tree */

/** @type {Tree} */
export const TREE = {
  planes: [
    [1, 0, 0, 0],
    [0, 1, 0, 16],
    [0, 0, 1, -8],
  ],
  nodes: [
    [0, 1, 2],
    [1, -2, -3],
    [2, -4, -1],
  ],
  leafBounds: [
    [-64, -64, -64, 0, 64, -8],
    [0, 16, -64, 64, 64, 64],
    [0, -64, -64, 64, 16, 64],
    [-64, -64, -8, 0, 64, 64],
  ],
  leafAmbient: [
    [-1, 0, 0],
    [1, 0, 2],
    [1, 0, 2],
    [3, 2, 1],
  ],
  samplePositions: [
    [0, 0, 0],
    [255, 255, 255],
    [128, 64, 200],
  ],
  sampleColors: [
    [[200, 150, 100], [255, 0, 16], [1, 2, 3], [128, 64, 32], [10, 20, 30], [0, 0, 0]],
    [[50, 100, 200], [50, 100, 200], [50, 100, 200], [50, 100, 200], [50, 100, 200], [50, 100, 200]],
    [[255, 255, 255], [255, 255, 255], [255, 255, 255], [255, 255, 255], [255, 255, 255], [255, 255, 255]],
  ],
  sampleExponents: [
    [-8, -1, 0, -10, 2, -128],
    [-7, -6, -5, -4, -3, -128],
    [-8, -8, -8, -8, -8, -8],
  ],
};

/** Decoded sample cubes (colour * 2 ** exponent) of TREE, by hand, 18 values each in Source face order. */
export const DECODED = [
  [0.78125, 0.5859375, 0.390625, 127.5, 0, 8, 1, 2, 3, 0.125, 0.0625, 0.03125, 40, 80, 120, 0, 0, 0],
  [
    0.390625, 0.78125, 1.5625, 0.78125, 1.5625, 3.125, 1.5625, 3.125, 6.25,
    3.125, 6.25, 12.5, 6.25, 12.5, 25, 50 * 2 ** -128, 100 * 2 ** -128, 200 * 2 ** -128,
  ],
  new Array(18).fill(0.99609375),
];

/** A map without ambient light: the same tree, every leaf unlit, no samples. */
export const NO_AMBIENT_TREE = {
  ...TREE,
  leafAmbient: TREE.leafAmbient.map(() => [-1, 0, 0]),
  samplePositions: [],
  sampleColors: [],
  sampleExponents: [],
};

/** The typed array of each dtype the format declares. */
const TYPED = { float32: Float32Array, int32: Int32Array, int16: Int16Array, uint16: Uint16Array, uint8: Uint8Array, int8: Int8Array };

/** "MAJOR.MINOR" as [major, minor]. */
const versionOf = (v) => v.split('.').map(Number);
/** Whether version a <= version b. */
const atMost = (a, b) => {
  const [x, y] = [versionOf(a), versionOf(b)];
  return x[0] < y[0] || (x[0] === y[0] && x[1] <= y[1]);
};
/** A shape term of the declaration ("L", "C+1" or a whole number) as { symbol, add }. */
function shapeTerm(term) {
  if (typeof term === 'number') return { symbol: null, add: term };
  const [symbol, add = '0'] = term.split('+').map((x) => x.trim());
  return { symbol, add: Number(add) };
}

/** @param {Uint8Array} bytes */
export function sha256(bytes) {
  return createHash('sha256').update(bytes).digest('hex');
}

let codecPromise;
/** zstd-compresses bytes (zstd-codec, an Emscripten build of libzstd); the frame records the content size. */
export function zstdCompress(bytes, level = 3) {
  codecPromise ??= new Promise((resolve) => zstdCodec.ZstdCodec.run((zstd) => resolve(new zstd.Simple())));
  return codecPromise.then((simple) => simple.compress(bytes, level));
}

/**
 * A hand-made zstd frame of raw blocks whose header claims `declaredSize` (it may lie).
 * @param {Uint8Array} content
 * @param {number} declaredSize
 * @param {{ checksum?: boolean }} [options]
 */
export function rawZstdFrame(content, declaredSize, { checksum = false } = {}) {
  // magic, descriptor: 4-byte content size, single segment, and the content-checksum flag when asked
  const out = [0x28, 0xb5, 0x2f, 0xfd, checksum ? 0xa4 : 0xa0];
  for (let i = 0; i < 4; i++) out.push((declaredSize >>> (8 * i)) & 0xff);
  const block = 1 << 17;
  for (let start = 0; start < content.length || start === 0; start += block) {
    const piece = content.subarray(start, start + block);
    const last = start + block >= content.length ? 1 : 0;
    const header = (piece.length << 3) | last; // block type 0 = raw
    out.push(header & 0xff, (header >> 8) & 0xff, (header >> 16) & 0xff, ...piece);
    if (last) break;
  }
  if (checksum) out.push(0, 0, 0, 0); // a placeholder: fzstd skips the checksum without checking it
  return new Uint8Array(out);
}

/**
 * Builds a sidecar per the spec: arrays back to back at 16-byte offsets with zero gaps, a manifest with every
 * sha256. Returns the manifest (object, text, bytes), the uncompressed buffer and the stored file.
 * The arrays, their dtypes and shapes and the buffer order come from the format's declaration (src/format.js,
 * generated from pipeline/leafcube/sidecar/format.py), or `options.format`: every array of the version (its
 * `since` at most the version), in order; the counts are the rows of the arrays they size. A tree with `leafVis`
 * (see {@link withLights}) gives a format 1.1 sidecar: the five light arrays first, the counts lights, clusters,
 * visibleLights, and the manifest's worldLights and lightStyles. `options.formatVersion` writes another version
 * (the tree must then hold every array of it).
 * @param {Tree} [tree]
 * @param {{ compression?: 'none' | 'zstd', formatVersion?: string, hasAmbient?: boolean,
 *   format?: import('../src/format.js').FormatDeclaration }} [options]
 */
export async function buildSidecar(tree = TREE, options = {}) {
  const compression = options.compression ?? 'none';
  const format = options.format ?? FORMAT;
  const lit = tree.leafVis !== undefined;
  const formatVersion = options.formatVersion ?? (lit ? '1.1' : '1.0');
  // The arrays of the version, in the declaration's (buffer) order; the counts are the rows of the arrays whose
  // first dimension is a count ("C+1": the rows minus one).
  const specs = format.arrays.filter((a) => atMost(a.since, formatVersion));
  // An array the tree does not hold has zero rows (e.g. 1.2's static props for a tree without props).
  tree = { ...Object.fromEntries(specs.map((s) => [s.name, []])), ...tree };
  const bySymbol = {};
  for (const spec of specs) {
    const { symbol, add } = shapeTerm(spec.shape[0]);
    const rows = tree[spec.name].length - add;
    if (symbol === null) continue;
    if (bySymbol[symbol] !== undefined && bySymbol[symbol] !== rows) {
      throw new Error(`fixture: ${spec.name} has ${rows} rows for ${symbol}, another array ${bySymbol[symbol]}`);
    }
    bySymbol[symbol] = rows;
  }
  const counts = {};
  for (const c of format.counts) {
    if (atMost(c.since, formatVersion)) counts[c.key] = bySymbol[c.symbol] ?? 0;
  }
  const typed = {};
  let offset = 0;
  const arrays = {};
  for (const spec of specs) {
    const flat = tree[spec.name].flat(2);
    const values = new TYPED[spec.dtype](flat);
    typed[spec.name] = values;
    offset = Math.ceil(offset / format.alignment) * format.alignment;
    const shape = spec.shape.map((t) => {
      const { symbol, add } = shapeTerm(t);
      return (symbol === null ? 0 : bySymbol[symbol]) + add;
    });
    arrays[spec.name] = {
      dtype: spec.dtype,
      shape,
      count: flat.length,
      byteOffset: offset,
      byteLength: values.byteLength,
    };
    offset += values.byteLength;
  }
  const byteLength = Math.ceil(offset / format.alignment) * format.alignment;
  const raw = new Uint8Array(byteLength);
  for (const { name } of specs) {
    const a = arrays[name];
    raw.set(new Uint8Array(typed[name].buffer), a.byteOffset);
    a.sha256 = sha256(raw.subarray(a.byteOffset, a.byteOffset + a.byteLength));
  }
  const stored = compression === 'zstd' ? await zstdCompress(raw) : raw.slice();
  const hasAmbient = options.hasAmbient ?? counts.samples > 0;
  const manifest = {
    format: format.name,
    formatVersion,
    byteOrder: 'little',
    generator: 'leafcube-client test fixture',
    source: {
      fileName: 'fixture.bsp',
      byteLength: 0,
      sha256: '0'.repeat(64),
      bspVersion: 20,
      mapRevision: 1,
      lumpOrder: 'standard',
      byteOrder: 'little',
    },
    lighting: {
      flavour: hasAmbient ? 'hdr' : null,
      hasAmbient,
      layout: 'indexed',
      placeholder: false,
      flavoursPresent: hasAmbient ? ['hdr'] : [],
    },
    coordinates: {
      units: 'source',
      upAxis: '+z',
      handedness: 'right',
      cubeFaceOrder: ['+x', '-x', '+y', '-y', '+z', '-z'],
      colour: 'linear',
    },
    counts,
    ...(atMost(format.keys.find((k) => k.name === 'worldLights').since, formatVersion)
      ? {
          worldLights: { flavour: 'hdr', lumpVersion: 0, visibility: counts.clusters > 0, dropped: 0 },
          lightStyles: tree.lightStyles ?? [],
        }
      : {}),
    buffer: {
      uri: compression === 'zstd' ? 'arrays.bin.zst' : 'arrays.bin',
      compression,
      byteLength,
      storedByteLength: stored.byteLength,
      sha256: sha256(raw),
      storedSha256: sha256(stored),
    },
    arrays,
  };
  const manifestText = `${JSON.stringify(manifest, null, 2)}\n`;
  const manifestBytes = new TextEncoder().encode(manifestText);
  return { manifest, manifestText, manifestBytes, raw, stored };
}

/** A deep copy of a JSON value. */
export function clone(value) {
  return JSON.parse(JSON.stringify(value));
}

/**
 * The lookup, written literally from the spec over the nested Tree (float32 planes rounded as stored).
 * @param {Tree} tree
 * @returns {{ leaf: number, lit: boolean, cube: Float32Array }}
 */
export function referenceLookup(tree, x, y, z) {
  let i = 0;
  let leaf = -1;
  for (let step = 0; step < tree.nodes.length; step++) {
    const [p, c0, c1] = tree.nodes[i];
    const [nx, ny, nz, dist] = tree.planes[p].map(Math.fround);
    const d = nx * x + ny * y + nz * z - dist;
    const next = d >= 0 ? c0 : c1;
    if (next < 0) {
      leaf = -1 - next;
      break;
    }
    i = next;
  }
  const cube = new Float32Array(18);
  const [src, first, count] = tree.leafAmbient[leaf];
  if (src < 0 || count === 0 || ![x, y, z].every(Number.isFinite)) return { leaf, lit: false, cube };
  const mins = tree.leafBounds[src].slice(0, 3);
  const maxs = tree.leafBounds[src].slice(3, 6);
  const acc = new Array(18).fill(0);
  let sumW = 0;
  for (let k = 0; k < count; k++) {
    const s = first + k;
    const q = tree.samplePositions[s];
    const pos = [0, 1, 2].map((a) => mins[a] + (q[a] / 255) * (maxs[a] - mins[a]));
    const dx = x - pos[0];
    const dy = y - pos[1];
    const dz = z - pos[2];
    const d2 = dx * dx + dy * dy + dz * dz;
    const w = 1 / (d2 + 1);
    sumW += w;
    for (let f = 0; f < 6; f++) {
      for (let ch = 0; ch < 3; ch++) {
        acc[3 * f + ch] += w * (tree.sampleColors[s][f][ch] * 2 ** tree.sampleExponents[s][f]);
      }
    }
  }
  for (let j = 0; j < 18; j++) cube[j] = acc[j] / sumW;
  return { leaf, lit: true, cube };
}

/**
 * A pseudo-random tree for bit-exactness tests: oblique float32 planes, leaves with 1..16 samples, borrowers and
 * unlit leaves, exponents over the whole int8 range that keeps values finite in float32.
 * @param {number} seed
 * @returns {Tree}
 */
export function randomTree(seed) {
  let state = seed >>> 0;
  const random = () => ((state = (Math.imul(state, 1664525) + 1013904223) >>> 0) / 2 ** 32);
  const int = (lo, hi) => lo + Math.floor(random() * (hi - lo + 1));
  const tree = {
    planes: [], nodes: [], leafBounds: [], leafAmbient: [], samplePositions: [], sampleColors: [], sampleExponents: [],
  };
  const newLeaf = () => {
    const mins = [int(-4096, 4000), int(-4096, 4000), int(-4096, 4000)];
    tree.leafBounds.push([...mins, ...mins.map((m) => m + int(0, 96))]);
    tree.leafAmbient.push(null);
    return tree.leafBounds.length - 1;
  };
  newLeaf(); // leaf 0, the solid leaf
  const build = (depth) => {
    const index = tree.nodes.length;
    const normal = [random() - 0.5, random() - 0.5, random() - 0.5];
    const length = Math.hypot(...normal);
    tree.planes.push([...normal.map((n) => n / length), (random() - 0.5) * 2000]);
    tree.nodes.push([index, 0, 0]);
    for (const k of [1, 2]) {
      tree.nodes[index][k] = depth > 0 && random() < 0.8 ? build(depth - 1) : -1 - (random() < 0.05 ? 0 : newLeaf());
    }
    return index;
  };
  build(6);
  const own = [];
  for (let leaf = 0; leaf < tree.leafBounds.length; leaf++) {
    if (leaf === 0 || random() < 0.1) continue;
    if (own.length && random() < 0.2) continue; // borrower, resolved below
    const first = tree.samplePositions.length;
    const count = int(1, 16);
    for (let k = 0; k < count; k++) {
      tree.samplePositions.push([int(0, 255), int(0, 255), int(0, 255)]);
      tree.sampleColors.push(Array.from({ length: 6 }, () => [int(0, 255), int(0, 255), int(0, 255)]));
      tree.sampleExponents.push(Array.from({ length: 6 }, () => int(-128, 100)));
    }
    tree.leafAmbient[leaf] = [leaf, first, count];
    own.push(leaf);
  }
  for (let leaf = 0; leaf < tree.leafAmbient.length; leaf++) {
    if (tree.leafAmbient[leaf] !== null) continue;
    tree.leafAmbient[leaf] = leaf !== 0 && own.length && random() < 0.7
      ? [...tree.leafAmbient[own[int(0, own.length - 1)]]]
      : [-1, 0, 0];
  }
  return tree;
}

// ---------------------------------------------------------------------------------------------------------------
// Format 1.1: world lights.

/**
 * A tree for the lighting tests (Source units), TREE's with leaf 2 split at x = 32:
 *
 *   node 0: plane 0 (x >= 0) ? node 1 : node 3
 *   node 1: plane 1 (y >= 16) ? leaf 1 : node 2
 *   node 2: plane 3 (x >= 32) ? leaf 4 : leaf 2
 *   node 3: plane 2 (z >= -8) ? leaf 3 : leaf 0
 *
 *   leaf 0  x < 0, z < -8          solid, unlit          cluster -1  flags 0
 *   leaf 1  x >= 0, y >= 16        samples 0, 1          cluster 0   SKY (0x1)
 *   leaf 2  0 <= x < 32, y < 16    borrows leaf 1        cluster 1   0 (indoors)
 *   leaf 3  x < 0, z >= -8         sample 2              cluster 2   SKY2D (0x4)
 *   leaf 4  x >= 32, y < 16        unlit (open)          cluster 7   RADIAL (0x2) (cluster >= C: every light)
 *
 * LIGHT_PVS: cluster 0 sees 0, 1; cluster 1 sees 0, 1; cluster 2 sees 2 (C = 3).
 */
export const LIGHT_TREE = {
  planes: [
    [1, 0, 0, 0],
    [0, 1, 0, 16],
    [0, 0, 1, -8],
    [1, 0, 0, 32],
  ],
  nodes: [
    [0, 1, 3],
    [1, -2, 2],
    [3, -5, -3],
    [2, -4, -1],
  ],
  leafBounds: [
    [-64, -64, -64, 0, 64, -8],
    [0, 16, -64, 64, 64, 64],
    [0, -64, -64, 32, 16, 64],
    [-64, -64, -8, 0, 64, 64],
    [32, -64, -64, 64, 16, 64],
  ],
  leafAmbient: [
    [-1, 0, 0],
    [1, 0, 2],
    [1, 0, 2],
    [3, 2, 1],
    [-1, 0, 0],
  ],
  samplePositions: TREE.samplePositions,
  sampleColors: TREE.sampleColors,
  sampleExponents: TREE.sampleExponents,
};
/** leafVis of LIGHT_TREE: cluster, flags per leaf. */
export const LIGHT_LEAF_VIS = [[-1, 0], [0, 1], [1, 0], [2, 4], [7, 2]];
/** The PVS of LIGHT_TREE's clusters: LIGHT_PVS[c] lists the clusters c sees. */
export const LIGHT_PVS = [[0, 1], [0, 1], [2]];

const TYPE_NUMBER = { surface: 0, point: 1, spot: 2, sky: 3 };

/**
 * A world light as the fixture describes it; every field has a default (a point light at the origin with
 * 1 / d^2 falloff, style 0, cluster -1).
 * @param {object} fields
 */
export function light(fields) {
  return {
    type: 'point',
    origin: [0, 0, 0],
    intensity: [1, 1, 1],
    normal: [0, 0, -1],
    stopdot: 0,
    stopdot2: 0,
    exponent: 1,
    radius: 0,
    constant: 0,
    linear: 0,
    quadratic: 1,
    style: 0,
    flags: 0,
    cluster: -1,
    ...fields,
  };
}

/**
 * A copy of `tree` with the format 1.1 arrays for `lights`, built by the spec's rules: row 0 of clusterLights
 * lists every light; row c + 1 the skylights, the lights whose cluster is -1 or >= C, and those whose cluster
 * is in pvs[c]; identical lists share one range of visibleLights.
 * @param {Tree} tree
 * @param {{ lights: object[], leafVis: number[][], pvs?: number[][], lightStyles?: object[] }} spec
 */
export function withLights(tree, { lights, leafVis, pvs = [], lightStyles = [] }) {
  const C = pvs.length;
  const lists = [lights.map((_, j) => j)];
  for (let c = 0; c < C; c++) {
    lists.push(lights.flatMap((l, j) =>
      l.type === 'sky' || l.cluster < 0 || l.cluster >= C || pvs[c].includes(l.cluster) ? [j] : []));
  }
  const visibleLights = [];
  const ranges = new Map();
  const clusterLights = lists.map((list) => {
    const key = list.join(',');
    if (!ranges.has(key)) {
      ranges.set(key, [visibleLights.length, list.length]);
      visibleLights.push(...list);
    }
    return [...ranges.get(key)];
  });
  return {
    ...tree,
    leafVis,
    lightParams: lights.map((l) => [
      ...l.origin, ...l.intensity, ...l.normal, l.stopdot, l.stopdot2, l.exponent, l.radius,
      l.constant, l.linear, l.quadratic,
    ]),
    lightInfo: lights.map((l) => [TYPE_NUMBER[l.type], l.style, l.flags]),
    clusterLights,
    visibleLights,
    lightStyles,
  };
}

/** LIGHT_TREE with these lights, LIGHT_LEAF_VIS and LIGHT_PVS. */
export function lightTree(lights, options = {}) {
  return withLights(LIGHT_TREE, { lights, leafVis: LIGHT_LEAF_VIS, pvs: LIGHT_PVS, ...options });
}

/** The 64 default style values of the spec with no manifest styles: 'm' = 1 but 1..12 first characters, 63 'a'. */
export function defaultStyleValues() {
  const first = 'mmammjnmmamam'; // styles 0..12: the first character of each built-in pattern (world.cpp)
  const sv = new Float64Array(64).fill(1);
  for (let s = 0; s < first.length; s++) sv[s] = ((first.charCodeAt(s) - 97) * 22) / 264;
  sv[63] = 0;
  return sv;
}

/**
 * "Lighting at a point", read literally from the spec over the nested 1.1 tree (float32 values as stored).
 * @param {object} tree a tree made by withLights
 * @param {number} x
 * @param {number} y
 * @param {number} z
 * @param {ArrayLike<number>} sv the 64 style values
 */
export function referenceLighting(tree, x, y, z, sv) {
  // 1. The 1.0 lookup; lit = count > 0; the list of the leaf's cluster.
  const { leaf, lit: lit10, cube: cube0 } = referenceLookup(tree, x, y, z);
  const none = { leaf, lit: lit10, ambientCube: cube0, cube: cube0, candidates: 0, folded: 0, styleMask: [0, 0], local: [] };
  // "clients report NaN/inf positions unlit": no lights there either (as pipeline/leafcube/reference/lighting.py reads it).
  if (![x, y, z].every(Number.isFinite)) return none;
  const lit = tree.leafAmbient[leaf][2] > 0;
  const [cluster, flags] = tree.leafVis[leaf];
  const C = tree.clusterLights.length - 1;
  const [first, count] = tree.clusterLights[0 <= cluster && cluster < C ? cluster + 1 : 0];
  const list = tree.visibleLights.slice(first, first + count);

  // 2. The candidates.
  const styleMask = [0, 0];
  const candidates = [];
  for (const j of list) {
    const [type, style, lflags] = tree.lightInfo[j];
    if (type === 3 && (flags & 0x5) === 0) continue;
    if (lflags & 1 && lit) continue;
    if (style !== 0) styleMask[style >> 5] = (styleMask[style >> 5] | (1 << (style & 31))) >>> 0;
    const s = sv[style];
    const [ox, oy, oz, r, g, b, nx, ny, nz, stopdot, stopdot2, exponent, radius, constant, linear, quadratic] =
      tree.lightParams[j].map(Math.fround);
    let ux, uy, uz, k;
    if (type === 3) {
      [ux, uy, uz] = [-nx, -ny, -nz];
      k = s;
    } else {
      const dx = ox - x;
      const dy = oy - y;
      const dz = oz - z;
      const d2 = dx * dx + dy * dy + dz * dz;
      if (d2 === 0) continue;
      const d = Math.sqrt(d2);
      [ux, uy, uz] = [dx / d, dy / d, dz / d];
      if (radius > 0 && d > radius) continue;
      if (type === 1 || type === 2) {
        const den = constant + linear * d + quadratic * d2;
        if (!(den > 0)) continue;
        const att = 1 / den;
        if (type === 1) {
          k = s * att;
        } else {
          const dot = -(ux * nx + uy * ny + uz * nz);
          if (dot <= stopdot2) continue;
          let cone;
          if (dot >= stopdot) {
            cone = 1;
          } else {
            const t = (dot - stopdot2) / (stopdot - stopdot2);
            cone = exponent === 1 ? t : t ** exponent;
          }
          k = s * att * cone;
        }
      } else {
        const att = 1 / Math.max(1, d2);
        const e = -(ux * nx + uy * ny + uz * nz);
        if (e <= 0.01) continue; // "skip when e <= 0.01"
        k = s * att * e;
      }
    }
    const [cr, cg, cb] = [r * k, g * k, b * k];
    const score = 0.299 * cr + 0.587 * cg + 0.114 * cb;
    if (!(score > 0)) continue;
    candidates.push({ j, type, s, u: [ux, uy, uz], c: [cr, cg, cb], score });
  }

  // 3. Rank: score descending, ties by lower index; four local lights.
  const ranked = [...candidates].sort((a, b) => (b.score - a.score) || (a.j - b.j));
  const local = ranked.slice(0, 4);

  // 4. Fold every other candidate, in list order.
  const acc = Array.from(cube0);
  for (const cand of candidates) {
    if (local.includes(cand)) continue;
    const [ux, uy, uz] = cand.u;
    const ts = [ux, -ux, uy, -uy, uz, -uz];
    for (let f = 0; f < 6; f++) {
      if (ts[f] > 0) for (let ch = 0; ch < 3; ch++) acc[3 * f + ch] += cand.c[ch] * ts[f];
    }
  }
  return {
    leaf,
    lit: lit10,
    ambientCube: cube0,
    cube: Float32Array.from(acc),
    candidates: candidates.length,
    folded: candidates.length - local.length,
    styleMask,
    local: local.map(({ j, type, s, score }) => {
      const p = tree.lightParams[j].map(Math.fround);
      return {
        index: j,
        type,
        score,
        position: type === 3 ? [0, 0, 0] : p.slice(0, 3),
        direction: p.slice(6, 9),
        color: p.slice(3, 6).map((v) => Math.fround(v * s)),
        attenuation: type === 3 ? [1, 0, 0, 0] : type === 0 ? [0, 0, 1, p[12]] : [p[13], p[14], p[15], p[12]],
        cone: type === 2 ? p.slice(9, 12) : type === 0 ? [1, 0, 1] : [-1, -2, 1],
      };
    }),
  };
}

/**
 * Pseudo-random lights of every type around a box, with styles, flags, radii, clusters in [-1, clusters].
 * @param {number} seed
 * @param {number} n
 * @param {{ clusters?: number, extent?: number }} [options]
 */
export function randomLights(seed, n, { clusters = 3, extent = 128 } = {}) {
  let state = seed >>> 0;
  const random = () => ((state = (Math.imul(state, 1664525) + 1013904223) >>> 0) / 2 ** 32);
  const pick = (xs) => xs[Math.floor(random() * xs.length)];
  const unit = () => {
    const v = [random() - 0.5, random() - 0.5, random() - 0.5];
    const len = Math.hypot(...v);
    return v.map((c) => c / len);
  };
  return Array.from({ length: n }, () => {
    const type = pick(['point', 'point', 'spot', 'spot', 'surface', 'sky']);
    const outer = random() * 0.9;
    return light({
      type,
      origin: [0, 1, 2].map(() => (random() - 0.5) * 2 * extent),
      intensity: [random() * 40, random() * 40, random() * 40],
      normal: unit(),
      stopdot: outer + (1 - outer) * random(),
      stopdot2: outer,
      exponent: pick([1, 1, 2, 0.5, 3.7]),
      radius: pick([0, 0, 0, 50 + random() * 200]),
      constant: pick([0, 1, 0.5]),
      linear: pick([0, 0.01, 0.1]),
      quadratic: pick([1, 0.01, 0.0001]),
      style: pick([0, 0, 0, 1, 5, 32, 33, 40]),
      flags: random() < 0.2 ? 1 : 0,
      cluster: Math.floor(random() * (clusters + 2)) - 1,
    });
  });
}
