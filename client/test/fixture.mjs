/**
 * Test fixtures: a small hand-designed sidecar built in memory exactly per the format 1.0 spec
 * (pipeline/sidecar/__init__.py), independently of the client code, plus a literal reference lookup.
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

const SPECS = [
  ['planes', 'float32', Float32Array, 4],
  ['nodes', 'int32', Int32Array, 3],
  ['leafBounds', 'int16', Int16Array, 6],
  ['leafAmbient', 'int32', Int32Array, 3],
  ['samplePositions', 'uint8', Uint8Array, 3],
  ['sampleColors', 'uint8', Uint8Array, 18],
  ['sampleExponents', 'int8', Int8Array, 6],
];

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
 * @param {Tree} [tree]
 * @param {{ compression?: 'none' | 'zstd', formatVersion?: string, hasAmbient?: boolean }} [options]
 */
export async function buildSidecar(tree = TREE, options = {}) {
  const compression = options.compression ?? 'none';
  const counts = {
    planes: tree.planes.length,
    nodes: tree.nodes.length,
    leafs: tree.leafBounds.length,
    samples: tree.samplePositions.length,
  };
  const shapes = {
    planes: [counts.planes, 4],
    nodes: [counts.nodes, 3],
    leafBounds: [counts.leafs, 6],
    leafAmbient: [counts.leafs, 3],
    samplePositions: [counts.samples, 3],
    sampleColors: [counts.samples, 6, 3],
    sampleExponents: [counts.samples, 6],
  };
  const typed = {};
  let offset = 0;
  const arrays = {};
  for (const [name, dtype, Type] of SPECS) {
    const flat = tree[name].flat(2);
    const values = new Type(flat);
    typed[name] = values;
    offset = Math.ceil(offset / 16) * 16;
    arrays[name] = {
      dtype,
      shape: shapes[name],
      count: flat.length,
      byteOffset: offset,
      byteLength: values.byteLength,
    };
    offset += values.byteLength;
  }
  const byteLength = Math.ceil(offset / 16) * 16;
  const raw = new Uint8Array(byteLength);
  for (const [name] of SPECS) {
    const a = arrays[name];
    raw.set(new Uint8Array(typed[name].buffer), a.byteOffset);
    a.sha256 = sha256(raw.subarray(a.byteOffset, a.byteOffset + a.byteLength));
  }
  const stored = compression === 'zstd' ? await zstdCompress(raw) : raw.slice();
  const hasAmbient = options.hasAmbient ?? counts.samples > 0;
  const manifest = {
    format: 'leafcube.sidecar',
    formatVersion: options.formatVersion ?? '1.0',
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
