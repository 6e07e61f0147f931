//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, Chrome 136+: every function here is compiled when the module loads, not on its
// first call; a first answer calls most of them once, cold, and compiling them lazily was a large part of it.)
/**
 * The lookups of a parsed sidecar: {@link AmbientSidecar} views the uncompressed buffer of a checked layout,
 * validates every index once, and walks the BSP tree, tells a solid leaf (format 1.2), reconstructs leaf ambient
 * cubes and (format 1.1, through ./lighting.js's WorldLights) lights a point, allocation-free and in the format's
 * exact arithmetic.
 *
 * @module leafcube-client/lookup
 */

import { FORMAT } from './format.js';
import { checkPlatform, checkManifestSha256 } from './buffer.js';
import { fail, SidecarError } from './errors.js';
import { LightStyles, LightingResult, WorldLights, clearLighting } from './lighting.js';
import { parseLayout, typedArrayOf } from './manifest.js';
// A cycle (props.js imports AmbientSidecar), safe: neither module uses the other's bindings at its top level.
import { staticPropsOf } from './props.js';

const PREFIX = 'AmbientSidecar: ';

/** `QUANT[q] === q / 255`, the same float64 operation the format prescribes, done once. */
const QUANT = new Float64Array(256);
for (let q = 0; q < 256; q++) QUANT[q] = q / 255;

/**
 * bspflags.h CONTENTS_SOLID: a leaf whose `leafContents` has this bit is solid (outside the map or inside a wall;
 * the spec's "Leaf contents", pipeline/leafcube/sidecar/__init__.py). From the declaration
 * (`FORMAT.constants.leafContents.solid`), as Python's.
 */
export const CONTENTS_SOLID = FORMAT.constants.leafContents.solid;

/** `POW2[e + 128] === 2 ** e` for every int8 exponent e (-128..127; all exact float64 values). */
const POW2 = new Float64Array(256);
for (let e = -128; e < 128; e++) POW2[e + 128] = 2 ** e;

/** The arrays the lookups read (format 1.0), and those of the world lights (format 1.1). */
const LOOKUP_ARRAYS = Object.freeze(['planes', 'nodes', 'leafBounds', 'leafAmbient', 'samplePositions', 'sampleColors', 'sampleExponents']);
const LIGHT_ARRAYS = Object.freeze(['leafVis', 'lightParams', 'lightInfo', 'clusterLights', 'visibleLights']);

/**
 * @typedef {import('./manifest.js').SidecarCounts} SidecarCounts
 * @typedef {import('./manifest.js').SidecarLayout} SidecarLayout
 */

/**
 * @typedef {object} SidecarArrays Zero-copy views into the uncompressed buffer (one for every array of the
 *   declaration the sidecar's version has).
 * @property {Float32Array} planes [P, 4] normal x, y, z, dist
 * @property {Int32Array} nodes [N, 3] plane, children[0] (front), children[1] (back); child < 0 is leaf -1 - child
 * @property {Int16Array} leafBounds [L, 6] mins x, y, z, maxs x, y, z
 * @property {Int32Array} leafAmbient [L, 3] source leaf (-1: unlit), first sample, sample count
 * @property {Uint8Array} samplePositions [S, 3] quantised in the source leaf's bounds
 * @property {Uint8Array} sampleColors [S, 6, 3] r, g, b per face (+X, -X, +Y, -Y, +Z, -Z)
 * @property {Int8Array} sampleExponents [S, 6] signed exponent per face
 * @property {Int16Array} [leafVis] [L, 2] cluster (-1: none), flags (0x1 SKY, 0x2 RADIAL, 0x4 SKY2D) (1.1)
 * @property {Float32Array} [lightParams] [K, 16] origin, intensity, normal, stopdot, stopdot2, exponent, radius,
 *   constant, linear, quadratic attenuation (1.1)
 * @property {Int32Array} [lightInfo] [K, 3] type, style, flags (1.1)
 * @property {Int32Array} [clusterLights] [C + 1, 2] first, count into visibleLights; row 0: every light (1.1)
 * @property {Uint16Array} [visibleLights] [M] light indices, ascending within each list (1.1)
 * @property {Int32Array} [leafContents] [L] dleaf_t contents of every leaf; solid where & CONTENTS_SOLID (1.2)
 */

/**
 * @typedef {object} SidecarOptions Options of the AmbientSidecar constructor.
 * @property {string | null} [manifestSha256] the sha256 hex of the manifest's bytes, when known
 * @property {number | null} [maxByteLength] with a raw manifest: the largest uncompressed buffer to accept (as in
 *   parseLayout's options)
 * @property {import('./format.js').FormatDeclaration | null} [format] with a raw manifest: the declaration to read
 *   with (as in parseLayout's options; for tests)
 */

/**
 * A parsed sidecar: the BSP tree and the leaf ambient samples of one map, with allocation-free lookups.
 *
 * Create one with {@link parseSidecar} or {@link parseSidecarAsync}. The constructor itself takes a layout from
 * parseLayout (not checked again) or a raw manifest (checked in full, as parseLayout does), and an
 * already-uncompressed buffer, and validates its indices fully, so no instance can hold indices that make a lookup
 * run away: plane indices are in [0, P), node children are node indices in [0, N) greater than their parent
 * (pre-order, hence no cycles), leaf children are in [0, L), and each leafAmbient row is unlit
 * (source -1, count 0) or names a leaf in [0, L) and a sample range inside [0, S).
 *
 * Lookups follow the format's arithmetic exactly (float64, the prescribed operation order, a final float32
 * rounding), so every client gets the same bits.
 */
export class AmbientSidecar {
  /** bspflags.h CONTENTS_SOLID (0x1): {@link AmbientSidecar#isSolidLeaf} is `leafContents(leaf) & CONTENTS_SOLID`. */
  static CONTENTS_SOLID = CONTENTS_SOLID;

  /** @type {Float64Array} planes as float64 (the same values), for the walk */
  #planes;
  /** @type {Int32Array} */
  #nodes;
  /** @type {number} */
  #nodeCount;
  /** @type {Int16Array} */
  #bounds;
  /** @type {Int32Array} */
  #ambient;
  /** @type {number} */
  #leafCount;
  /** @type {Uint8Array} */
  #positions;
  /**
   * @type {(Float64Array | undefined)[]} per leafAmbient row, its samples' decoded `colour * 2 ** exponent`,
   * [count, 18], made on the row's first lookup (see #decodeRow); rows naming the same samples share one
   */
  #rowColors;
  /** @type {Map<number, Float64Array>} the decoded sample ranges by `first * (S + 1) + count` */
  #rangeColors = new Map();
  /** @type {number} samples decoded into #rangeColors so far (at most S: see #decodeRow) */
  #rangeSamples = 0;
  /** @type {Float64Array | null} decoded [S, 18], made once the ranges would pass S samples */
  #allColors = null;
  /** @type {Uint8Array} */
  #sampleColors;
  /** @type {Int8Array} */
  #sampleExponents;
  /** @type {WorldLights | null} the 1.1 lights (null for a 1.0 sidecar) */
  #lights = null;
  /** @type {Int32Array | null} the 1.2 leaf contents (null before 1.2: every leaf's contents are 0) */
  #contents = null;

  /**
   * @param {SidecarLayout | Record<string, any>} manifest a layout from parseLayout (taken as checked), or the
   *   parsed manifest.json (checked in full, as parseLayout does)
   * @param {Uint8Array} data the uncompressed buffer; its byteOffset must be a multiple of the alignment (16)
   * @param {SidecarOptions} [options]
   * @throws {SidecarError} for an invalid manifest, buffer or index
   */
  constructor(manifest, data, options = {}) {
    checkPlatform();
    const layout = parseLayout(manifest, options);
    if (!(data instanceof Uint8Array)) fail('buffer', 'the uncompressed buffer must be a Uint8Array');
    if (data.byteLength !== layout.byteLength) {
      fail('buffer', `the uncompressed buffer is ${data.byteLength} bytes, the manifest declares byteLength ` +
        `${layout.byteLength}`);
    }
    if (data.byteOffset % layout.alignment !== 0) {
      fail('buffer', `the uncompressed buffer's byteOffset ${data.byteOffset} is not a multiple of ${layout.alignment}`);
    }

    /** The parsed manifest.json. */
    this.manifest = layout.manifest;
    /** The checked layout the sidecar was made from (frozen). @type {SidecarLayout} */
    this.layout = layout;
    /** The manifest's formatVersion, e.g. "1.1". */
    this.formatVersion = layout.version;
    /** P, N, L, S and (1.1) K, C, M. @type {Readonly<SidecarCounts>} */
    this.counts = layout.counts;
    /** `lighting.hasAmbient`: false for a map without ambient light (every leaf unlit). */
    this.hasAmbient = layout.hasAmbient;
    /** The sha256 hex of the manifest.json bytes as loaded, or null when they were not available. */
    this.manifestSha256 = checkManifestSha256(options.manifestSha256);
    /** The uncompressed buffer's bytes (the views below look into it). */
    this.bytes = data;

    /** @type {Record<string, ArrayBufferView>} */
    const views = {};
    for (const a of layout.arrays) {
      views[a.name] = new (typedArrayOf(a.dtype))(/** @type {ArrayBuffer} */ (data.buffer), data.byteOffset + a.byteOffset, a.count);
    }
    for (let i = 0; i < LOOKUP_ARRAYS.length; i++) {
      const name = LOOKUP_ARRAYS[i];
      if (!(name in views)) fail('option', `the format declaration gives a ${layout.version} sidecar no ${name} array, which lookups need`);
    }
    /** Zero-copy typed-array views of every array. @type {Readonly<SidecarArrays>} */
    this.arrays = /** @type {Readonly<SidecarArrays>} */ (Object.freeze(views));

    validateIndices(this.arrays, this.counts);
    if (LIGHT_ARRAYS.every((name) => name in views)) {
      const { leafVis, lightParams, lightInfo, clusterLights, visibleLights, leafBounds } = /** @type {Required<SidecarArrays>} */ (this.arrays);
      this.#lights = new WorldLights({ leafVis, lightParams, lightInfo, clusterLights, visibleLights, leafBounds }, this.counts, indexError);
    }
    /** K, the number of world lights (0 for a 1.0 sidecar). */
    this.lightCount = this.counts.lights ?? 0;
    /** Whether the sidecar has world lights (K > 0). */
    this.hasLights = this.lightCount > 0;
    /**
     * The 64 light style values {@link AmbientSidecar#computeLighting} uses, from `manifest.lightStyles` (none
     * in 1.0: the built-in defaults). Animate or switch them here.
     * @type {LightStyles}
     */
    this.lightStyles = new LightStyles(layout.lightStyles === null ? [] : /** @type {any} */ (layout.lightStyles));

    this.#contents = this.arrays.leafContents ?? null;
    const { planes, nodes, leafBounds, leafAmbient, samplePositions, sampleColors, sampleExponents } = this.arrays;
    this.#planes = new Float64Array(planes);
    this.#nodes = nodes;
    this.#nodeCount = this.counts.nodes;
    this.#bounds = leafBounds;
    this.#ambient = leafAmbient;
    this.#leafCount = this.counts.leafs;
    this.#positions = samplePositions;
    // Colours are decoded per leaf on its first lookup, not here: decoding all S samples was most of this
    // constructor's time (pcollab: 6,392 samples, 115k colours), and a first answer reads one leaf. Every colour and exponent byte
    // is valid (uint8, int8), so no check waits for the decode; the sample ranges are checked above.
    this.#sampleColors = sampleColors;
    this.#sampleExponents = sampleExponents;
    this.#rowColors = new Array(this.#leafCount);
  }

  /**
   * The decoded samples of leafAmbient row `leaf` (a lit row, checked by validateIndices), made on its first
   * lookup: one small array per sample range (rows naming the same range share it), so a first answer allocates and
   * decodes one leaf's samples. Ranges that overlap without being equal would each be decoded again, so once they
   * would hold more than S samples in all (a hostile sidecar could make that L * S), the rest are views into one
   * [S, 18] array instead: memory stays under 2 * S * 144 bytes plus a view per row.
   * By table: POW2[e + 128] is the same 2 ** e (exact for every int8 e), 5x faster than 2 ** e per colour.
   * @param {number} leaf
   * @returns {Float64Array} [count, 18]
   */
  #decodeRow(leaf) {
    const first = this.#ambient[3 * leaf + 1];
    const count = this.#ambient[3 * leaf + 2];
    const samples = this.counts.samples;
    const key = first * (samples + 1) + count;
    let colors = this.#rangeColors.get(key);
    if (colors === undefined) {
      if (this.#rangeSamples + count <= samples) {
        colors = decodeColors(this.#sampleColors, this.#sampleExponents, first, count, new Float64Array(18 * count), 0);
        this.#rangeColors.set(key, colors);
        this.#rangeSamples += count;
      } else {
        if (this.#allColors === null) this.#allColors = new Float64Array(18 * samples);
        // Decoded again per row (same values): a row's first lookup costs O(count) anyway.
        decodeColors(this.#sampleColors, this.#sampleExponents, first, count, this.#allColors, 18 * first);
        colors = this.#allColors.subarray(18 * first, 18 * (first + count));
      }
    }
    this.#rowColors[leaf] = colors;
    return colors;
  }

  /** Alias of {@link AmbientSidecar#hasAmbient}. */
  get lit() {
    return this.hasAmbient;
  }

  /**
   * The static props (format 1.2; none before): zero-copy views and accessors (./props.js), made once per sidecar.
   * The prop arrays are checked on this first use, as the Python reader checks them at load.
   * @returns {import('./props.js').StaticProps}
   * @throws {SidecarError} 'index' or 'manifest' for prop arrays that lie (the array and row named)
   */
  get staticProps() {
    return staticPropsOf(this);
  }

  /**
   * The lighting at a point (Source units): the 1.0 ambient cube, and the map's world lights the engine adds on
   * top of it, with the current {@link AmbientSidecar#lightStyles} values, exactly as the format's "Lighting at a
   * point" prescribes (float64, its operation order, float32 results): the candidates are the lights of the
   * leaf's cluster list (the sun only in a leaf that sees the sky, lights already in a lit leaf's cube skipped)
   * whose colour at the point has a luminance > 0; the four brightest (ties: lower index) are the local lights,
   * for the shader, and every other candidate is folded into `out.cube`. Allocates nothing but the first time a leaf
   * is lit (its light lists, kept: see `WorldLights#evaluate`).
   *
   * The selection is the public-evidence reading of the engine, marked [inferred] in the spec
   * (pipeline/leafcube/sidecar/__init__.py, "World lights" and "Lighting at a point"): Valve's own code is not public.
   * A 1.0 sidecar (or one without lights) gives `out.cube` = `out.ambientCube` and no local lights; so does a NaN
   * or infinite position (reported unlit, with zero cubes).
   *
   * @param {number} x Source units
   * @param {number} y
   * @param {number} z
   * @param {LightingResult} out receives everything (its arrays are reused; keep one per entity)
   * @returns {LightingResult} `out`
   * @throws {TypeError} "AmbientSidecar: ..." when `out` is not a LightingResult
   * @example
   * import { parseSidecarAsync, LightingResult } from 'leafcube-client/core';
   * const sidecar = await parseSidecarAsync(manifestBytes, arrays);
   * const lighting = new LightingResult();             // one per entity, reused
   * sidecar.lightStyles.advance(clock.elapsedTime);    // animated / switched styles
   * sidecar.computeLighting(x, y, z, lighting);        // Source units (threeToSourcePosition)
   * uploadCube(lighting.cube);                         // ambient + folded lights, faces +X, -X, +Y, -Y, +Z, -Z
   * for (let i = 0; i < lighting.count; i++) {         // up to four local lights, brightest first
   *   const type = lighting.type[i];                   // 0 surface, 1 point, 2 spot, 3 sun
   *   const color = lighting.color.subarray(3 * i, 3 * i + 3);
   *   // position, direction, attenuation (c, l, q, radius), cone (stopdot, stopdot2, exponent) likewise
   * }
   */
  computeLighting(x, y, z, out) {
    if (!(out instanceof LightingResult)) throw new TypeError(`${PREFIX}computeLighting needs a LightingResult to write into`);
    const leaf = this.findLeaf(x, y, z);
    out.leaf = leaf;
    out.lit = this.sampleAmbientCubeInLeaf(leaf, x, y, z, out.ambientCube, 0);
    const lights = this.#lights;
    if (lights === null || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      // No lights, and none at a NaN or infinite position, which is reported unlit (as pipeline/leafcube/reference/lighting.py).
      clearLighting(out);
    } else {
      // The spec's `lit`: the leaf's sample count (not the position's finiteness, which only zeroes the cube).
      lights.evaluate(leaf, this.#ambient[3 * leaf + 2] > 0, x, y, z, this.lightStyles.values, out);
    }
    return out;
  }

  /**
   * Walks the BSP tree from the root to the leaf holding a point (Source units). A point exactly on a plane
   * goes to children[0]; a NaN coordinate goes to children[1]. Always terminates (at most N steps).
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @returns {number} the leaf index, in [0, L)
   */
  findLeaf(x, y, z) {
    const nodes = this.#nodes;
    const planes = this.#planes;
    let i = 0;
    for (let steps = this.#nodeCount; steps > 0; steps--) {
      const n = 3 * i;
      const p = 4 * nodes[n];
      const d = planes[p] * x + planes[p + 1] * y + planes[p + 2] * z - planes[p + 3];
      const next = d >= 0 ? nodes[n + 1] : nodes[n + 2];
      if (next < 0) return -1 - next;
      i = next;
    }
    // Unreachable: validation proved every child index is greater than its parent's.
    throw new SidecarError('index', `the walk did not reach a leaf in ${this.#nodeCount} steps`);
  }

  /**
   * The contents of a leaf: dleaf_t's `contents` bits (bspflags.h CONTENTS_*) as the BSP stores them, from the
   * format 1.2 array `leafContents`; 0 (CONTENTS_EMPTY) for every leaf of an older sidecar. Allocates nothing.
   * @param {number} leaf a leaf index in [0, L), normally from {@link AmbientSidecar#findLeaf}
   * @returns {number} the contents (an int32)
   * @throws {RangeError} "AmbientSidecar: ..." when `leaf` is not an integer in [0, L)
   */
  leafContents(leaf) {
    if (!(Number.isInteger(leaf) && leaf >= 0 && leaf < this.#leafCount)) {
      throw new RangeError(`${PREFIX}leaf ${leaf} is not in [0, ${this.#leafCount})`);
    }
    const contents = this.#contents;
    return contents === null ? 0 : contents[leaf];
  }

  /**
   * Whether a leaf is solid: `leafContents(leaf) & CONTENTS_SOLID` (0x1), as the format's "Leaf contents"
   * prescribes. A point whose {@link AmbientSidecar#findLeaf} leaf is solid is outside the map or inside a wall
   * (its cube is still the leaf's: VRAD gives a solid leaf its nearest open neighbour's samples). Never true for a
   * sidecar before format 1.2. Allocates nothing.
   * @param {number} leaf a leaf index in [0, L), normally from {@link AmbientSidecar#findLeaf}
   * @returns {boolean}
   * @throws {RangeError} "AmbientSidecar: ..." when `leaf` is not an integer in [0, L)
   * @example
   * const leaf = sidecar.findLeaf(x, y, z);
   * if (sidecar.isSolidLeaf(leaf)) hud.textContent = 'in solid';
   */
  isSolidLeaf(leaf) {
    return (this.leafContents(leaf) & CONTENTS_SOLID) !== 0;
  }

  /**
   * The ambient cube at a point (Source units): finds the leaf, then {@link AmbientSidecar#sampleAmbientCubeInLeaf}.
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float32Array | Float64Array | number[]} out receives 18 values: faces +X, -X, +Y, -Y, +Z, -Z, each
   *   r, g, b, linear
   * @param {number} [offset=0] index in `out` of the first value
   * @returns {boolean} whether the point is lit (false: the 18 values are zeros)
   */
  sampleAmbientCube(x, y, z, out, offset = 0) {
    return this.sampleAmbientCubeInLeaf(this.findLeaf(x, y, z), x, y, z, out, offset);
  }

  /**
   * The ambient cube at a point known to be in `leaf`: the inverse-squared-distance weighted average of the
   * leaf's samples (or those of the leaf it borrows from), in the format's exact arithmetic, rounded to float32.
   * Unlit (zeros, false) when the leaf has no ambient light or a coordinate is NaN or infinite.
   * Allocates nothing but on a leaf's first lit lookup (its samples' decoded colours, kept).
   * @param {number} leaf a leaf index in [0, L), normally from {@link AmbientSidecar#findLeaf}
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float32Array | Float64Array | number[]} out receives 18 values (see sampleAmbientCube)
   * @param {number} [offset=0] index in `out` of the first value
   * @returns {boolean} lit
   */
  sampleAmbientCubeInLeaf(leaf, x, y, z, out, offset = 0) {
    if (!(Number.isInteger(leaf) && leaf >= 0 && leaf < this.#leafCount)) {
      throw new RangeError(`${PREFIX}leaf ${leaf} is not in [0, ${this.#leafCount})`);
    }
    if (!(Number.isInteger(offset) && offset >= 0 && offset + 18 <= out.length)) {
      throw new RangeError(`${PREFIX}out needs 18 values from offset ${offset}, it holds ${out.length}`);
    }
    const ambient = this.#ambient;
    const row = 3 * leaf;
    const src = ambient[row];
    const first = ambient[row + 1];
    const count = ambient[row + 2];
    if (src < 0 || count === 0 || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      for (let j = 0; j < 18; j++) out[offset + j] = 0;
      return false;
    }
    const bounds = this.#bounds;
    const b = 6 * src;
    const minX = bounds[b];
    const minY = bounds[b + 1];
    const minZ = bounds[b + 2];
    const extX = bounds[b + 3] - minX;
    const extY = bounds[b + 4] - minY;
    const extZ = bounds[b + 5] - minZ;
    const positions = this.#positions;
    const colors = this.#rowColors[leaf] ?? this.#decodeRow(leaf);
    // Eighteen scalar accumulators rather than an array: V8 keeps them in registers (about 1.5x
    // faster than a Float64Array accumulator); the sums and their order are the spec's.
    let a0 = 0, a1 = 0, a2 = 0, a3 = 0, a4 = 0, a5 = 0, a6 = 0, a7 = 0, a8 = 0;
    let a9 = 0, a10 = 0, a11 = 0, a12 = 0, a13 = 0, a14 = 0, a15 = 0, a16 = 0, a17 = 0;
    let sumW = 0;
    for (let s = first, c = 0, end = first + count; s < end; s++, c += 18) {
      const q = 3 * s;
      const dx = x - (minX + QUANT[positions[q]] * extX);
      const dy = y - (minY + QUANT[positions[q + 1]] * extY);
      const dz = z - (minZ + QUANT[positions[q + 2]] * extZ);
      const w = 1 / (dx * dx + dy * dy + dz * dz + 1);
      sumW += w;
      a0 += w * colors[c]; a1 += w * colors[c + 1]; a2 += w * colors[c + 2];
      a3 += w * colors[c + 3]; a4 += w * colors[c + 4]; a5 += w * colors[c + 5];
      a6 += w * colors[c + 6]; a7 += w * colors[c + 7]; a8 += w * colors[c + 8];
      a9 += w * colors[c + 9]; a10 += w * colors[c + 10]; a11 += w * colors[c + 11];
      a12 += w * colors[c + 12]; a13 += w * colors[c + 13]; a14 += w * colors[c + 14];
      a15 += w * colors[c + 15]; a16 += w * colors[c + 16]; a17 += w * colors[c + 17];
    }
    const o = offset;
    out[o] = Math.fround(a0 / sumW); out[o + 1] = Math.fround(a1 / sumW); out[o + 2] = Math.fround(a2 / sumW);
    out[o + 3] = Math.fround(a3 / sumW); out[o + 4] = Math.fround(a4 / sumW); out[o + 5] = Math.fround(a5 / sumW);
    out[o + 6] = Math.fround(a6 / sumW); out[o + 7] = Math.fround(a7 / sumW); out[o + 8] = Math.fround(a8 / sumW);
    out[o + 9] = Math.fround(a9 / sumW); out[o + 10] = Math.fround(a10 / sumW); out[o + 11] = Math.fround(a11 / sumW);
    out[o + 12] = Math.fround(a12 / sumW); out[o + 13] = Math.fround(a13 / sumW);
    out[o + 14] = Math.fround(a14 / sumW); out[o + 15] = Math.fround(a15 / sumW);
    out[o + 16] = Math.fround(a16 / sumW); out[o + 17] = Math.fround(a17 / sumW);
    return true;
  }
}

/**
 * Writes `colour * 2 ** exponent` of samples [first, first + count) into `out` from index `at`, [count, 18].
 * @param {Uint8Array} sampleColors
 * @param {Int8Array} sampleExponents
 * @param {number} first
 * @param {number} count
 * @param {Float64Array} out
 * @param {number} at
 * @returns {Float64Array} `out`
 */
function decodeColors(sampleColors, sampleExponents, first, count, out, at) {
  for (let i = at, j = 18 * first, end = at + 18 * count; i < end; i++, j++) out[i] = sampleColors[j] * POW2[sampleExponents[(j / 3) | 0] + 128];
  return out;
}

/**
 * Proves that no lookup can index out of bounds or loop: every plane finite, every node's plane in [0, P), its
 * children node indices in (parent, N) (pre-order, hence no cycles) or leaves in [0, L), and every leafAmbient row
 * unlit (exactly -1, 0, 0) or a source leaf in [0, L) with a sample range of at least one sample inside [0, S).
 *
 * Each check is one call per row from a typed-array builtin (`every`, `findIndex`) rather than a loop of our own:
 * a first answer runs this once, cold, and in Chromium a JS loop over pcollab's 1,894 rows is compiled on the
 * stack (OSR) part-way through, which costs more than the whole check (1-3 ms against 0.2-0.4); a builtin's loop
 * is native and a callback has no loop to replace. The bad row found, if any, is checked again for the message.
 * @param {SidecarArrays} arrays
 * @param {SidecarCounts} counts
 */
function validateIndices(arrays, counts) {
  const { planes: P, nodes: N, leafs: L, samples: S } = counts;
  const planes = arrays.planes;
  if (!planes.every(Number.isFinite)) {
    const i = planes.findIndex(isNotFinite);
    fail('index', `plane ${(i / 4) | 0} holds ${planes[i]}: planes must be finite`);
  }
  const nodes = arrays.nodes;
  const node = new Uint8Array(N).findIndex((_, i) => {
    const n = 3 * i;
    const plane = nodes[n];
    const front = nodes[n + 1];
    const back = nodes[n + 2];
    // A child after its parent must be a node below N; any other child must be a leaf (< 0) below L (~c is -1 - c).
    return plane < 0 || plane >= P || (front > i ? front >= N : front >= 0 || ~front >= L) ||
      (back > i ? back >= N : back >= 0 || ~back >= L);
  });
  if (node >= 0) nodeError(nodes, node, N, P, L);
  const ambient = arrays.leafAmbient;
  const row = new Uint8Array(L).findIndex((_, leaf) => {
    const r = 3 * leaf;
    const src = ambient[r];
    const first = ambient[r + 1];
    const count = ambient[r + 2];
    return src === -1 ? (first | count) !== 0 : src < 0 || src >= L || first < 0 || count < 1 || first + count > S;
  });
  if (row >= 0) ambientRowError(ambient, row, L, S);
}

/** @param {number} v */
const isNotFinite = (v) => !Number.isFinite(v);

/**
 * Throws the 'index' error of node `i`, which validateIndices found bad.
 * @param {Int32Array} nodes
 * @param {number} i
 * @param {number} N
 * @param {number} P
 * @param {number} L
 * @returns {never}
 */
function nodeError(nodes, i, N, P, L) {
  const plane = nodes[3 * i];
  if (!(plane >= 0 && plane < P)) fail('index', `node ${i} uses plane ${plane}, outside [0, ${P})`);
  for (let k = 1; k <= 2; k++) {
    const child = nodes[3 * i + k];
    if (child >= 0) {
      if (child >= N) fail('index', `node ${i} child ${k - 1} is node ${child}, outside [0, ${N})`);
      if (child <= i) {
        fail('index', `node ${i} child ${k - 1} is node ${child}, not after it in pre-order (a cycle or a bad tree)`);
      }
    } else if (-1 - child >= L) {
      fail('index', `node ${i} child ${k - 1} is leaf ${-1 - child}, outside [0, ${L})`);
    }
  }
  throw new Error(`${PREFIX}node ${i} was reported bad but is not`); // unreachable: the two checks agree
}

/**
 * Throws the 'index' error of leafAmbient row `leaf`, which validateIndices found bad.
 * @param {Int32Array} ambient
 * @param {number} leaf
 * @param {number} L
 * @param {number} S
 * @returns {never}
 */
function ambientRowError(ambient, leaf, L, S) {
  const src = ambient[3 * leaf];
  const first = ambient[3 * leaf + 1];
  const count = ambient[3 * leaf + 2];
  // The same rule as pipeline/leafcube/sidecar/read.py: unlit is exactly (-1, 0, 0), lit has samples.
  if (src === -1) {
    if (count !== 0 || first !== 0) fail('index', `leafAmbient row ${leaf} is unlit (source -1) but not (-1, 0, 0)`);
  } else if (!(src >= 0 && src < L)) {
    fail('index', `leafAmbient row ${leaf} names source leaf ${src}, outside [-1, ${L})`);
  } else if (!(first >= 0 && count >= 1 && first + count <= S)) {
    fail('index', `leafAmbient row ${leaf} names samples ${first}..${first + count}, outside [0, ${S})`);
  }
  throw new Error(`${PREFIX}leafAmbient row ${leaf} was reported bad but is not`); // unreachable
}

/**
 * Throws the 'index' {@link SidecarError} of a light array WorldLights refuses.
 * @param {string} message
 * @returns {never}
 */
function indexError(message) {
  return fail('index', message);
}
