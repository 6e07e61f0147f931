//# allFunctionsCalledOnLoad
// (V8's explicit compile hint, as the client's modules have it: both sides of the bench compile at load.)
/**
 * The bench's BSP-reading peer (issue 16, "first answer in the browser"): a lazy reader of a compiled map's own
 * lumps that answers one `computeLighting` query without a sidecar, so the sidecar's time and bytes to the first
 * answer can be compared with what reading the BSP directly costs.
 *
 * It reads the 1036-byte header, then only the lumps one cube and light lookup needs: planes (1), nodes (5), leafs
 * (10), the world model's record (14, for its head node), visibility (4), the world lights (15 or 54) and the
 * ambient index (51 or 52); the ambient samples (55 or 56) only of the leaf the point is in (or the leaf it
 * borrows from). Either with HTTP range requests (three round trips: header, lumps, samples) or from the whole
 * file fetched once. The answer is the client's: the same float64 arithmetic and order as
 * `AmbientSidecar#sampleAmbientCubeInLeaf` for the cube, and the client's own `WorldLights` (given the one light
 * list of the point's cluster) for the lights, so it must equal the sidecar's bit for bit; the bench checks that.
 *
 * A peer for the bench, not a general reader: little-endian VBSP v19-21 with the standard lump_t order, leaf lump
 * version 1 (indexed or per-leaf ambient lumps), no LZMA lumps, light style 0 only (other styles need the entity
 * lump: refused), and the ambient flavour chosen from the header alone (HDR when lump 53 holds HDR lightmaps and
 * the HDR ambient lumps are present, else LDR; the build also refuses all-zero placeholder sides, which needs every
 * sample). Any map outside that is refused with an Error saying what was found. peer.test.mjs checks it against the
 * sidecar on every shared map it reads.
 *
 * @module bench/first_answer/bsp_peer
 */

import { FORMAT } from '../../client/src/format.js';
import { LightStyles, LightingResult, WorldLights, clearLighting } from '../../client/src/lighting.js';

const HEADER_BYTES = 1036; // ident, version, 64 lump_t of 16 bytes, mapRevision
const L = Object.freeze({
  planes: 1, visibility: 4, nodes: 5, lightingLdr: 8, leafs: 10, models: 14, lightsLdr: 15, ambIndexHdr: 51,
  ambIndexLdr: 52, lightingHdr: 53, lightsHdr: 54, ambSamplesHdr: 55, ambSamplesLdr: 56,
});
const PLANE = 20;
const NODE = 32;
const LEAF = 32;
const SAMPLE = 28; // dleafambientlighting_t: a 24-byte cube, x, y, z, pad
const CUBE = 24;
// emittype_t -> the sidecar's light type; EMIT_QUAKELIGHT (4) and EMIT_SKYAMBIENT (5) are dropped, as the build does.
const TYPES = FORMAT.constants.lightTypes;
const EMIT_TO_TYPE = [TYPES.surface, TYPES.point, TYPES.spot, TYPES.sky];
const EMIT_SKYLIGHT = 3;
const DROPPED = new Set([4, 5]);
const IN_CUBE = FORMAT.constants.lightFlags.inAmbientCube;

/** `QUANT[q] === q / 255` and `POW2[e + 128] === 2 ** e`: the client's tables (lookup.js), same values. */
const QUANT = new Float64Array(256);
for (let q = 0; q < 256; q++) QUANT[q] = q / 255;
const POW2 = new Float64Array(256);
for (let e = -128; e < 128; e++) POW2[e + 128] = 2 ** e;

/**
 * @typedef {(ranges: Array<[number, number]>) => Promise<Uint8Array[]>} ReadRanges reads byte ranges
 *   [offset, length] of the BSP, all at once
 */

/**
 * Range reads with HTTP `Range` headers (206 expected; a 200 with the whole file is sliced).
 * @param {string} url
 * @returns {ReadRanges}
 */
export function rangeReader(url) {
  return (ranges) => Promise.all(ranges.map(async ([offset, length]) => {
    if (length === 0) return new Uint8Array(0);
    const r = await fetch(url, { headers: { Range: `bytes=${offset}-${offset + length - 1}` } });
    if (r.status !== 206 && r.status !== 200) throw new Error(`${url}: HTTP ${r.status} for a range request`);
    const bytes = new Uint8Array(await r.arrayBuffer());
    if (r.status === 200) return bytes.slice(offset, offset + length);
    if (bytes.length !== length) throw new Error(`${url}: expected ${length} bytes from ${offset}, got ${bytes.length}`);
    return bytes;
  }));
}

/**
 * Reads of the whole file, fetched once on the first read.
 * @param {string} url
 * @returns {ReadRanges}
 */
export function wholeFileReader(url) {
  /** @type {Promise<Uint8Array> | null} */
  let file = null;
  return async (ranges) => {
    file ??= fetch(url).then(async (r) => {
      if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
      return new Uint8Array(await r.arrayBuffer());
    });
    const bytes = await file;
    return ranges.map(([offset, length]) => {
      if (offset + length > bytes.length) throw new Error(`${url}: lump at ${offset} (+${length}) runs past ${bytes.length} bytes`);
      return bytes.subarray(offset, offset + length);
    });
  };
}

/** @param {Uint8Array} b */
const view = (b) => new DataView(b.buffer, b.byteOffset, b.byteLength);

/** One map opened by the peer: the lumps of round two, parsed lazily per query. */
export class BspPeer {
  /**
   * Reads the header and the lumps every query needs.
   * @param {ReadRanges} read
   * @returns {Promise<BspPeer>}
   */
  static async open(read) {
    const [header] = await read([[0, HEADER_BYTES]]);
    const h = view(header);
    const ident = String.fromCharCode(header[0], header[1], header[2], header[3]);
    const version = h.getInt32(4, true);
    if (ident !== 'VBSP' || version < 19 || version > 21) {
      throw new Error(`BspPeer: expected a little-endian VBSP v19-21, found ident ${JSON.stringify(ident)} version ${version}`);
    }
    /** @type {Array<{ offset: number, length: number, version: number, fourCC: number }>} */
    const lumps = [];
    for (let i = 0; i < 64; i++) {
      const o = 8 + 16 * i;
      lumps.push({ offset: h.getInt32(o, true), length: h.getInt32(o + 4, true), version: h.getInt32(o + 8, true), fourCC: h.getInt32(o + 12, true) });
    }
    for (const [i, lump] of lumps.entries()) {
      if (lump.length > 0 && (lump.offset < HEADER_BYTES - 4 || lump.length < 0)) {
        throw new Error(`BspPeer: lump ${i} at ${lump.offset} (+${lump.length}): not the standard lump_t order this peer reads`);
      }
    }
    if (lumps[L.leafs].version !== 1) throw new Error(`BspPeer: expected leaf lump version 1, found ${lumps[L.leafs].version}`);
    const present = (/** @type {number} */ i) => lumps[i].length > 0;
    // The build's auto choice, from the header alone (see the module comment).
    const side = (/** @type {'hdr' | 'ldr'} */ f) => present(f === 'hdr' ? L.ambIndexHdr : L.ambIndexLdr) ||
      present(f === 'hdr' ? L.ambSamplesHdr : L.ambSamplesLdr);
    const flavour = present(L.lightingHdr) && side('hdr') ? 'hdr' : side('ldr') ? 'ldr' : side('hdr') ? 'hdr' : null;
    const lightsLump = flavour === 'hdr' || (flavour === null && present(L.lightingHdr))
      ? (present(L.lightsHdr) ? L.lightsHdr : L.lightsLdr)
      : (present(L.lightsLdr) ? L.lightsLdr : L.lightsHdr);
    const wanted = [L.planes, L.nodes, L.leafs, L.visibility, lightsLump, flavour === 'hdr' ? L.ambIndexHdr : L.ambIndexLdr];
    for (const i of [...wanted, L.models]) {
      if (lumps[i].fourCC !== 0) throw new Error(`BspPeer: lump ${i} is LZMA-compressed (fourCC ${lumps[i].fourCC}), which this peer does not read`);
    }
    const ranges = /** @type {Array<[number, number]>} */ (wanted.map((i) => [lumps[i].offset, lumps[i].length]));
    ranges.push([lumps[L.models].offset, 48]);
    const parts = await read(ranges);
    return new BspPeer(read, lumps, flavour, lightsLump, parts);
  }

  /**
   * @param {ReadRanges} read
   * @param {Array<{ offset: number, length: number, version: number, fourCC: number }>} lumps
   * @param {'hdr' | 'ldr' | null} flavour
   * @param {number} lightsLump
   * @param {Uint8Array[]} parts planes, nodes, leafs, visibility, lights, ambient index, world model
   */
  constructor(read, lumps, flavour, lightsLump, parts) {
    const [planes, nodes, leafs, visibility, lights, index, model] = parts;
    this.read = read;
    this.lumps = lumps;
    this.flavour = flavour;
    this.planes = view(planes);
    this.nodes = view(nodes);
    this.nodeCount = nodes.length / NODE;
    this.leafs = view(leafs);
    this.leafCount = leafs.length / LEAF;
    this.index = view(index);
    // No index lump but a sample lump: the per-leaf layout, one 24-byte cube per leaf at the leaf's mins corner.
    this.perLeaf = index.length === 0 && flavour !== null;
    this.headNode = view(model).getInt32(36, true);
    this.sampleLump = lumps[flavour === 'hdr' ? L.ambSamplesHdr : L.ambSamplesLdr];
    this.visibility = visibility.length > 0 ? view(visibility) : null;
    this.clusters = this.visibility === null ? 0 : this.visibility.getInt32(0, true);
    const l = readLights(lights, lumps[lightsLump].version);
    /** lightParams and lightInfo as the sidecar stores them; each light's cluster, and whether it is the sun. */
    this.lightParams = l.params;
    this.lightInfo = l.info;
    this.lightCluster = l.cluster;
    this.lightIsSky = l.sky;
    this.lightCount = l.count;
    this.styles = new LightStyles([]);
    /** @type {Map<number, Uint8Array>} samples of a lender leaf, as read */
    this.samples = new Map();
    /** @type {Map<number, WorldLights>} the lights of a leaf, made on its first query */
    this.leafLights = new Map();
  }

  /**
   * The BSP leaf holding a point: the client's walk (planes widened from float32, `d >= 0` to children[0]).
   * @param {number} x
   * @param {number} y
   * @param {number} z
   */
  findLeaf(x, y, z) {
    const nodes = this.nodes;
    const planes = this.planes;
    let i = this.headNode;
    for (let steps = this.nodeCount; steps > 0; steps--) {
      const n = NODE * i;
      const p = PLANE * nodes.getInt32(n, true);
      const d = planes.getFloat32(p, true) * x + planes.getFloat32(p + 4, true) * y + planes.getFloat32(p + 8, true) * z -
        planes.getFloat32(p + 12, true);
      const next = nodes.getInt32(d >= 0 ? n + 4 : n + 8, true);
      if (next < 0) return -1 - next;
      i = next;
    }
    throw new Error(`BspPeer: the walk did not reach a leaf in ${this.nodeCount} steps`);
  }

  /**
   * The leaf whose samples light `leaf` and their range: (lender, first, count), (-1, 0, 0) when unlit.
   * @param {number} leaf
   * @returns {[number, number, number]}
   */
  ambientRow(leaf) {
    if (this.flavour === null) return [-1, 0, 0];
    if (this.perLeaf) return [leaf, leaf, 1];
    const count = this.index.getUint16(4 * leaf, true);
    const first = this.index.getUint16(4 * leaf + 2, true);
    if (count > 0) return [leaf, first, count];
    if (first === leaf || first >= this.leafCount) return [-1, 0, 0];
    const lenderCount = this.index.getUint16(4 * first, true);
    return lenderCount > 0 ? [first, this.index.getUint16(4 * first + 2, true), lenderCount] : [-1, 0, 0];
  }

  /**
   * The point's lighting, as `AmbientSidecar#computeLighting` writes it. Reads the lender leaf's samples the first
   * time it is needed.
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {LightingResult} out
   * @returns {Promise<LightingResult>}
   */
  async computeLighting(x, y, z, out) {
    const leaf = this.findLeaf(x, y, z);
    const [src, first, count] = this.ambientRow(leaf);
    let samples = this.samples.get(src);
    if (src >= 0 && samples === undefined) {
      if (this.perLeaf) {
        const [cube] = await this.read([[this.sampleLump.offset + CUBE * first, CUBE]]);
        samples = new Uint8Array(SAMPLE); // position 0, 0, 0: the leaf's mins corner
        samples.set(cube);
      } else {
        [samples] = await this.read([[this.sampleLump.offset + SAMPLE * first, SAMPLE * count]]);
      }
      this.samples.set(src, samples);
    }
    out.leaf = leaf;
    out.lit = this.#cube(src, count, samples ?? new Uint8Array(0), x, y, z, out.ambientCube);
    if (this.lightCount === 0 || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      clearLighting(out);
    } else {
      let lights = this.leafLights.get(leaf);
      if (lights === undefined) this.leafLights.set(leaf, (lights = this.#lightsFor(leaf)));
      lights.evaluate(0, count > 0, x, y, z, this.styles.values, out);
    }
    return out;
  }

  /**
   * The ambient cube of `count` samples lighting a point, in the client's arithmetic and order.
   * @param {number} src
   * @param {number} count
   * @param {Uint8Array} samples
   * @param {number} x
   * @param {number} y
   * @param {number} z
   * @param {Float32Array} out
   */
  #cube(src, count, samples, x, y, z, out) {
    if (src < 0 || count === 0 || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      out.fill(0);
      return false;
    }
    const lf = this.leafs;
    const b = LEAF * src + 8;
    const minX = lf.getInt16(b, true);
    const minY = lf.getInt16(b + 2, true);
    const minZ = lf.getInt16(b + 4, true);
    const extX = lf.getInt16(b + 6, true) - minX;
    const extY = lf.getInt16(b + 8, true) - minY;
    const extZ = lf.getInt16(b + 10, true) - minZ;
    const acc = new Float64Array(18);
    let sumW = 0;
    for (let s = 0; s < count; s++) {
      const o = SAMPLE * s;
      const dx = x - (minX + QUANT[samples[o + 24]] * extX);
      const dy = y - (minY + QUANT[samples[o + 25]] * extY);
      const dz = z - (minZ + QUANT[samples[o + 26]] * extZ);
      const w = 1 / (dx * dx + dy * dy + dz * dz + 1);
      sumW += w;
      for (let f = 0; f < 6; f++) {
        const scale = POW2[((samples[o + 4 * f + 3] << 24) >> 24) + 128]; // the int8 exponent
        for (let c = 0; c < 3; c++) acc[3 * f + c] += w * (samples[o + 4 * f + c] * scale);
      }
    }
    for (let k = 0; k < 18; k++) out[k] = Math.fround(acc[k] / sumW);
    return true;
  }

  /**
   * The client's WorldLights over one leaf: the light list of its cluster (the build's rule: a light outside the
   * PVS's clusters, or the sun, is listed everywhere), its sky flags and bounds.
   * @param {number} leaf
   * @returns {WorldLights}
   */
  #lightsFor(leaf) {
    const lf = this.leafs;
    const cluster = lf.getInt16(LEAF * leaf + 4, true);
    const flags = (lf.getUint16(LEAF * leaf + 6, true) >> 9) & 0x7f;
    const K = this.lightCount;
    const C = this.clusters;
    /** @type {number[]} */
    const list = [];
    if (this.visibility !== null && cluster >= 0 && cluster < C) {
      const pvs = this.#pvsRow(cluster);
      for (let j = 0; j < K; j++) {
        const lc = this.lightCluster[j];
        if (this.lightIsSky[j] || !(lc >= 0 && lc < C) || (pvs[lc >> 3] >> (lc & 7)) & 1) list.push(j);
      }
    } else {
      for (let j = 0; j < K; j++) list.push(j);
    }
    const bounds = new Int16Array(6);
    for (let k = 0; k < 6; k++) bounds[k] = lf.getInt16(LEAF * leaf + 8 + 2 * k, true);
    return new WorldLights(
      {
        leafVis: new Int16Array([-1, flags]),
        lightParams: this.lightParams,
        lightInfo: this.lightInfo,
        clusterLights: new Int32Array([0, list.length]),
        visibleLights: new Uint16Array(list),
        leafBounds: bounds,
      },
      { leafs: 1, lights: K, clusters: 0, visibleLights: list.length },
    );
  }

  /**
   * One cluster's PVS row, run-length decoded as the engine does (a zero byte, then how many zero bytes).
   * @param {number} cluster
   * @returns {Uint8Array}
   */
  #pvsRow(cluster) {
    const vis = /** @type {DataView} */ (this.visibility);
    const rowBytes = (this.clusters + 7) >> 3;
    const row = new Uint8Array(rowBytes);
    let at = vis.getInt32(4 + 8 * cluster, true);
    let out = 0;
    while (out < rowBytes) {
      if (at >= vis.byteLength) throw new Error(`BspPeer: the PVS row of cluster ${cluster} runs past the visibility lump`);
      const b = vis.getUint8(at++);
      if (b !== 0) {
        row[out++] = b;
      } else {
        out += vis.getUint8(at++); // zeros, already in the row
      }
    }
    return row;
  }
}

/**
 * The runtime lights as the sidecar stores them (lightParams, lightInfo) and their clusters.
 * @param {Uint8Array} bytes
 * @param {number} lumpVersion
 * @returns {{ params: Float32Array, info: Int32Array, cluster: Int32Array, sky: Uint8Array, count: number }}
 */
function readLights(bytes, lumpVersion) {
  const size = lumpVersion === 1 ? 100 : 88;
  const tail = lumpVersion === 1 ? 48 : 36; // cluster, after origin, intensity, normal (and shadow_cast_offset)
  const v = view(bytes);
  const kept = [];
  for (let r = 0; r < bytes.length / size; r++) {
    const type = v.getInt32(r * size + tail + 4, true);
    if (DROPPED.has(type)) continue;
    if (!(type >= 0 && type < EMIT_TO_TYPE.length)) throw new Error(`BspPeer: world light ${r} has type ${type}, expected 0..5`);
    if (v.getInt32(r * size + tail + 8, true) !== 0) {
      throw new Error(`BspPeer: world light ${r} has a light style: its pattern is in the entity lump, which this peer does not read`);
    }
    kept.push(r);
  }
  const K = kept.length;
  const params = new Float32Array(16 * K);
  const info = new Int32Array(3 * K);
  const cluster = new Int32Array(K);
  const sky = new Uint8Array(K);
  kept.forEach((r, j) => {
    const o = r * size;
    for (let k = 0; k < 9; k++) params[16 * j + k] = v.getFloat32(o + 4 * k, true);
    const t = o + tail;
    cluster[j] = v.getInt32(t, true);
    const type = v.getInt32(t + 4, true);
    const exponent = v.getFloat32(t + 20, true);
    params[16 * j + 9] = v.getFloat32(t + 12, true); // stopdot
    params[16 * j + 10] = v.getFloat32(t + 16, true); // stopdot2
    params[16 * j + 11] = exponent === 0 ? 1 : exponent; // 0 and 1 both mean linear
    for (let k = 0; k < 4; k++) params[16 * j + 12 + k] = v.getFloat32(t + 24 + 4 * k, true); // radius, c, l, q
    info[3 * j] = EMIT_TO_TYPE[type];
    info[3 * j + 1] = 0;
    info[3 * j + 2] = v.getInt32(t + 40, true) & 1 ? IN_CUBE : 0;
    sky[j] = type === EMIT_SKYLIGHT ? 1 : 0;
  });
  return { params, info, cluster, sky, count: K };
}

/**
 * The first answer from a BSP: open it with `read` and light one point.
 * @param {ReadRanges} read
 * @param {number} x
 * @param {number} y
 * @param {number} z
 * @returns {Promise<{ peer: BspPeer, result: LightingResult }>}
 */
export async function firstAnswerFromBsp(read, x, y, z) {
  const peer = await BspPeer.open(read);
  const result = await peer.computeLighting(x, y, z, new LightingResult());
  return { peer, result };
}
