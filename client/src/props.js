/**
 * Static props (sidecar format 1.2): their placement as zero-copy typed-array views
 * ({@link StaticProps}, `sidecar.staticProps`), and their lighting at their lighting origin
 * ({@link StaticPropLighting}: one {@link LightingResult} per prop, computed once and re-lit only when a light
 * style it touched changes). No three.js dependency.
 *
 * The engine lights a static prop that VRAD did not bake like any model: the leaf ambient cube plus the world lights
 * at the prop's lighting origin, computed once (the sidecar's `propLightingOrigins`: the stored lightingOrigin of a
 * prop with flag 0x2, the MDL's illumposition through the prop's transform, or the pipeline's fallback; `propInfo`
 * column 3 says which). {@link StaticPropLighting} gives exactly what `AmbientSidecar#computeLighting` gives at
 * that point (and `leafcube props` in Python, bit for bit). A baked prop takes its light from VRAD's per-vertex
 * colours ({@link StaticProps#bakedLinearColors}) plus, [inferred], its styled lights alone
 * ({@link StaticPropLighting#bakedLighting}).
 *
 * `AmbientSidecar#staticProps` is a getter of the sidecar class itself (./lookup.js imports this module), so a
 * consumer of `leafcube-client/core` alone has it too. The prop arrays are checked on their first use (the getter,
 * {@link staticPropsOf} or `new StaticProps`), as pipeline/leafcube/sidecar/read.py's `validate_prop_indices`
 * checks them at load: a lying sidecar is refused with a {@link SidecarError} naming the array and row.
 *
 * @module leafcube-client/props
 */

import { SidecarError } from './errors.js';
import { LightingResult, WorldLights, clearLighting } from './lighting.js';
import { AmbientSidecar } from './lookup.js';
import { styleMaskChanged } from './three/lights.js';

const PREFIX = 'StaticProps: ';

/** propInfo column 3: the sprp record's stored lightingOrigin (flag 0x2: an info_lighting). */
export const LIGHTING_ORIGIN_STORED = 0;
/** propInfo column 3: the MDL's illumposition through the prop's angles, origin and scale. */
export const LIGHTING_ORIGIN_ILLUMPOSITION = 1;
/** propInfo column 3: no MDL was found: the pipeline's fallback (README, "Static props"). */
export const LIGHTING_ORIGIN_FALLBACK = 2;

/** The STATIC_PROP_* flags (Source SDK 2013 gamebspfile.h) as propInfo column 2 stores them. */
export const STATIC_PROP_FLAGS = Object.freeze({
  FADES: 0x1,
  USE_LIGHTING_ORIGIN: 0x2,
  NO_DRAW: 0x4,
  IGNORE_NORMALS: 0x8,
  NO_SHADOW: 0x10,
  SCREEN_SPACE_FADE: 0x20,
  NO_PER_VERTEX_LIGHTING: 0x40,
  NO_SELF_SHADOWING: 0x80,
  NO_PER_TEXEL_LIGHTING: 0x100,
});

/**
 * `BAKED_COLOR_LINEAR[c]`: the linear value of a stored .vhv byte, `Math.fround((2 * c / 255) ** 2.2)`
 * (VRAD stores `round(255 * min(1, 0.5 * linear ** (1 / 2.2)))`). The same table as Python's
 * leafcube.reference.props.baked_color_table.
 */
export const BAKED_COLOR_LINEAR = new Float32Array(256);
for (let c = 0; c < 256; c++) BAKED_COLOR_LINEAR[c] = Math.pow((2 * c) / 255, 2.2);

/** The arrays format 1.2 adds for static props. */
const PROP_ARRAYS = Object.freeze(['propOrigins', 'propAngles', 'propScales', 'propFades', 'propInfo',
  'propLightingOrigins', 'propBaked', 'bakedMeshes', 'bakedColors']);

/** @type {WeakMap<AmbientSidecar, StaticProps>} */
const OF_SIDECAR = new WeakMap();

/**
 * A sidecar's static props: zero-copy views of its format 1.2 prop arrays (empty for an older sidecar or a map
 * whose props were not decoded: see `info.reason`), with per-prop accessors. Everything is read-only by
 * convention: the views look into the sidecar's buffer.
 */
export class StaticProps {
  /**
   * Checks the rows once, as the Python reader does ({@link checkStaticPropArrays}), so the accessors cannot index
   * out of bounds. Prefer {@link staticPropsOf} / `sidecar.staticProps` (one per sidecar).
   * @param {AmbientSidecar} sidecar
   * @throws {TypeError} "StaticProps: ..." when `sidecar` is not an AmbientSidecar
   * @throws {SidecarError} code 'index' for a prop row that names something outside (or out of order), 'manifest'
   *   for a manifest staticProps count the arrays do not hold
   */
  constructor(sidecar) {
    if (!(sidecar instanceof AmbientSidecar)) throw new TypeError(`${PREFIX}needs an AmbientSidecar`);
    const a = /** @type {Record<string, any>} */ (sidecar.arrays);
    const has = PROP_ARRAYS.every((name) => a[name] !== undefined);
    /** The sidecar. */
    this.sidecar = sidecar;
    /** R, the number of props (0 before format 1.2). */
    this.count = has ? sidecar.counts.staticProps : 0;
    /** [R, 3] origin x, y, z (Source units). @type {Float32Array} */
    this.origins = has ? a.propOrigins : new Float32Array(0);
    /** [R, 3] pitch, yaw, roll (degrees). @type {Float32Array} */
    this.angles = has ? a.propAngles : new Float32Array(0);
    /** [R] uniform scale (1 where the layout has none). @type {Float32Array} */
    this.scales = has ? a.propScales : new Float32Array(0);
    /** [R, 2] fadeMinDist, fadeMaxDist. @type {Float32Array} */
    this.fades = has ? a.propFades : new Float32Array(0);
    /** [R, 4] model, skin, flags, lighting-origin source. @type {Int32Array} */
    this.info = has ? a.propInfo : new Int32Array(0);
    /** [R, 3] the point each prop is lit at (Source units). @type {Float32Array} */
    this.lightingOrigins = has ? a.propLightingOrigins : new Float32Array(0);
    /** [R, 2] first row in bakedMeshes, row count (0, 0: not baked). @type {Int32Array} */
    this.baked = has ? a.propBaked : new Int32Array(0);
    /** [Q, 3] lod, first row in bakedColors, vertex count of each .vhv mesh (file order). @type {Int32Array} */
    this.bakedMeshes = has ? a.bakedMeshes : new Int32Array(0);
    /** [V, 4] r, g, b, a as stored (linear = (2c / 255) ** 2.2). @type {Uint8Array} */
    this.bakedColors = has ? a.bakedColors : new Uint8Array(0);
    const layout = /** @type {any} */ (sidecar.layout);
    /** The manifest's staticProps (frozen), or null before format 1.2. */
    this.manifestInfo = layout.staticProps ?? null;
    /** The model dictionary, paths as the map stores them (`model(i)` indexes it). @type {readonly string[]} */
    this.models = this.manifestInfo?.models ?? Object.freeze([]);
    this.#check();
  }

  #check() {
    checkStaticPropArrays(this);
  }

  /** @param {number} i */
  #row(i) {
    if (!(Number.isInteger(i) && i >= 0 && i < this.count)) throw new RangeError(`${PREFIX}prop ${i} is not in [0, ${this.count})`);
    return i;
  }

  /** The model index of prop i (into {@link StaticProps#models}). @param {number} i */
  model(i) {
    return this.info[4 * this.#row(i)];
  }

  /** The model path of prop i, as the map stores it ('' when the dictionary is empty). @param {number} i */
  modelName(i) {
    return this.models[this.model(i)] ?? '';
  }

  /** The skin of prop i. @param {number} i */
  skin(i) {
    return this.info[4 * this.#row(i) + 1];
  }

  /** The STATIC_PROP_* flags of prop i (unsigned). @param {number} i */
  flags(i) {
    return this.info[4 * this.#row(i) + 2] >>> 0;
  }

  /**
   * Where prop i's lighting origin came from: {@link LIGHTING_ORIGIN_STORED}, {@link LIGHTING_ORIGIN_ILLUMPOSITION}
   * or {@link LIGHTING_ORIGIN_FALLBACK}.
   * @param {number} i
   */
  lightingOriginSource(i) {
    return this.info[4 * this.#row(i) + 3];
  }

  /** Whether VRAD's per-vertex colours of prop i are in the sidecar. @param {number} i */
  isBaked(i) {
    return this.baked[2 * this.#row(i) + 1] > 0;
  }

  /**
   * The baked meshes of prop i in the .vhv's order (body part, model, LOD, mesh): `{ lod, first, count }` each
   * (`first`: row in bakedColors); empty when not baked.
   * @param {number} i
   * @returns {{ lod: number, first: number, count: number }[]}
   */
  bakedMeshesOf(i) {
    const first = this.baked[2 * this.#row(i)];
    const rows = this.baked[2 * i + 1];
    const out = [];
    for (let m = first; m < first + rows; m++) {
      out.push({ lod: this.bakedMeshes[3 * m], first: this.bakedMeshes[3 * m + 1], count: this.bakedMeshes[3 * m + 2] });
    }
    return out;
  }

  /**
   * The number of baked vertices of prop i at one LOD: the vertex count of a mesh built in the model's `.dx80.vtx`
   * strip-group order for that LOD (see client/README.md, "Static props"). 0 when not baked.
   * @param {number} i
   * @param {number} [lod=0]
   */
  bakedVertexCount(i, lod = 0) {
    let n = 0;
    for (const mesh of this.bakedMeshesOf(i)) if (mesh.lod === lod) n += mesh.count;
    return n;
  }

  /**
   * Prop i's baked colours at one LOD, decoded to linear RGB ({@link BAKED_COLOR_LINEAR}), 3 floats per vertex:
   * the meshes of that LOD in the .vhv's order, back to back, so vertex k is the k-th vertex of the model's
   * `.dx80.vtx` strip groups at that LOD (body part, model, mesh, strip group order; within a mesh, the
   * strip-group vertex's `origMeshVertID` plus the mesh's vertex offset).
   * @param {number} i
   * @param {number} [lod=0]
   * @param {Float32Array} [out] receives 3 * bakedVertexCount(i, lod) values (default: a new array)
   * @returns {Float32Array}
   * @throws {RangeError} "StaticProps: ..." when `out` is too short
   */
  bakedLinearColors(i, lod = 0, out) {
    const n = this.bakedVertexCount(i, lod);
    const target = out ?? new Float32Array(3 * n);
    if (target.length < 3 * n) throw new RangeError(`${PREFIX}out holds ${target.length} values, prop ${i} needs ${3 * n}`);
    const colors = this.bakedColors;
    let k = 0;
    for (const mesh of this.bakedMeshesOf(i)) {
      if (mesh.lod !== lod) continue;
      for (let v = mesh.first, end = mesh.first + mesh.count; v < end; v++) {
        target[k++] = BAKED_COLOR_LINEAR[colors[4 * v]];
        target[k++] = BAKED_COLOR_LINEAR[colors[4 * v + 1]];
        target[k++] = BAKED_COLOR_LINEAR[colors[4 * v + 2]];
      }
    }
    return target;
  }
}

/** The lighting-origin sources in propInfo column 3's order, as the manifest's lightingOriginSources names them. */
const SOURCE_NAMES = Object.freeze(['stored', 'illumposition', 'fallback']);

/**
 * Refuses prop arrays a consumer could not follow, with the rules and messages of Python's
 * `leafcube.sidecar.read.validate_prop_indices` (checked in the same order, so both name the same first bad row):
 * propInfo model indices inside `staticProps.models` (none with an empty dictionary) and lighting-origin sources
 * 0..2; propBaked (0, 0) for a prop that is not baked, else a range inside bakedMeshes, the baked ranges disjoint
 * and ascending in prop order; bakedMeshes colour ranges inside bakedColors (an empty one anywhere in
 * [0, V]), the non-empty ones disjoint and ascending; and the manifest's per-source and baked counts those of the
 * arrays. Origins, angles, skins, flags and LODs are not indices and are not checked. O(R + Q), no allocation.
 * @param {StaticProps} p
 * @throws {SidecarError} 'index' naming the array and row, or 'manifest' naming the staticProps count
 */
function checkStaticPropArrays(p) {
  const r = p.count;
  const n = p.models.length;
  for (let i = 0; i < r; i++) {
    const model = p.info[4 * i];
    if (!(model >= 0 && model < n)) {
      throw new SidecarError('index', `arrays.propInfo[${i}, 0]: expected a model index into the ${n}-entry ` +
        `staticProps.models${n > 0 ? ` (0..${n - 1})` : ''}, found ${model}`);
    }
  }
  const found = [0, 0, 0];
  for (let i = 0; i < r; i++) {
    const source = p.info[4 * i + 3];
    if (!(source >= LIGHTING_ORIGIN_STORED && source <= LIGHTING_ORIGIN_FALLBACK)) {
      throw new SidecarError('index', `arrays.propInfo[${i}, 3]: expected a lighting origin source 0 (stored), ` +
        `1 (illumposition) or 2 (fallback), found ${source}`);
    }
    found[source]++;
  }
  checkRanges(p.baked, 2, 0, r, p.bakedMeshes.length / 3, 'propBaked', 'bakedMeshes', false);
  checkRanges(p.bakedMeshes, 3, 1, p.bakedMeshes.length / 3, p.bakedColors.length / 4, 'bakedMeshes', 'bakedColors', true);
  const info = p.manifestInfo;
  if (info === null) return; // no manifest counts to compare (and, with R > 0, the empty dictionary refused above)
  const stated = SOURCE_NAMES.map((name) => /** @type {Record<string, number>} */ (info.lightingOriginSources)[name]);
  if (stated.some((count, s) => count !== found[s])) {
    const show = (/** @type {number[]} */ c) => `{ ${SOURCE_NAMES.map((name, s) => `${name}: ${c[s]}`).join(', ')} }`;
    throw new SidecarError('manifest', `staticProps.lightingOriginSources: propInfo[:, 3] holds ${show(found)}, ` +
      `the manifest says ${show(stated)}`);
  }
  let baked = 0;
  for (let i = 0; i < r; i++) if (p.baked[2 * i + 1] !== 0) baked++;
  if (baked !== info.baked.props) {
    throw new SidecarError('manifest', `staticProps.baked.props: propBaked has ${baked} baked props, the manifest ` +
      `says ${info.baked.props}`);
  }
}

/**
 * Rows of (first, count) ranges at column `column` of an int32 array of `width` columns, into `total` rows of
 * `target`: each inside, and the non-empty ones disjoint and ascending. An empty range must be (0, 0) unless
 * `emptyOk` (then its first lies in [0, total]: a baked mesh may hold no vertices where it lies).
 * @param {Int32Array} a
 * @param {number} width
 * @param {number} column
 * @param {number} rows
 * @param {number} total
 * @param {string} name
 * @param {string} target
 * @param {boolean} emptyOk
 */
function checkRanges(a, width, column, rows, total, name, target, emptyOk) {
  const where = (/** @type {number} */ i) => `arrays.${name}[${i}, ${column}:${column + 2}]`;
  // Python checks every row's bounds before any order: so does this, so both name the same first row.
  for (let i = 0; i < rows; i++) {
    const first = a[width * i + column];
    const count = a[width * i + column + 1];
    const ok = count === 0 ? (emptyOk ? first >= 0 && first <= total : first === 0) : count > 0 && first >= 0 && first + count <= total;
    if (!ok) {
      throw new SidecarError('index', `${where(i)}: expected (0, 0) or a (first, count) range within the ${total} ` +
        `rows of ${target}, found (${first}, ${count})`);
    }
  }
  let before = -1;
  for (let i = 0; i < rows; i++) {
    const first = a[width * i + column];
    const count = a[width * i + column + 1];
    if (count === 0) continue;
    if (before >= 0) {
      const bf = a[width * before + column];
      const bc = a[width * before + column + 1];
      if (first < bf + bc) {
        throw new SidecarError('index', `${where(i)}: (${first}, ${count}) overlaps or comes before row ${before}'s ` +
          `(${bf}, ${bc}) in ${target}: expected disjoint, ascending ranges`);
      }
    }
    before = i;
  }
}

/**
 * The sidecar's {@link StaticProps}, made once per sidecar (also `sidecar.staticProps`).
 * @param {AmbientSidecar} sidecar
 * @returns {StaticProps}
 */
export function staticPropsOf(sidecar) {
  let props = OF_SIDECAR.get(sidecar);
  if (props === undefined) {
    props = new StaticProps(sidecar);
    OF_SIDECAR.set(sidecar, props);
  }
  return props;
}

/**
 * Every prop of a sidecar lit at its lighting origin: one {@link LightingResult} per prop, computed at
 * construction with the sidecar's current `lightStyles` exactly as `sidecar.computeLighting` gives it there, and
 * re-lit by {@link StaticPropLighting#refresh} only when a style in its `styleMask` changed since.
 *
 * @example
 * const lighting = new StaticPropLighting(sidecar);
 * for (let i = 0; i < lighting.count; i++) upload(i, lighting.result(i)); // cube + up to four local lights
 * // every frame:
 * sidecar.lightStyles.advance(clock.elapsedTime);
 * if (lighting.refresh() > 0) for (const i of lighting.relit()) upload(i, lighting.result(i));
 */
export class StaticPropLighting {
  /** @type {LightingResult[]} */
  #results = [];
  /** @type {LightingResult[]} */
  #baked = [];
  /** @type {Int32Array} */
  #version;
  /** @type {Int32Array} */
  #bakedVersion;
  /** @type {Int32Array} the props re-lit by the last refresh */
  #relit;
  #relitCount = 0;
  /** @type {WorldLights | null} */
  #lights = null;
  /** @type {Float64Array} */
  #bakedValues = new Float64Array(64);

  /**
   * @param {AmbientSidecar} sidecar
   * @param {StaticProps} [props] default `staticPropsOf(sidecar)`
   */
  constructor(sidecar, props = staticPropsOf(sidecar)) {
    if (!(props instanceof StaticProps) || props.sidecar !== sidecar) {
      throw new TypeError(`${PREFIX}StaticPropLighting needs the sidecar's own StaticProps`);
    }
    /** The sidecar. */
    this.sidecar = sidecar;
    /** Its props. */
    this.props = props;
    /** R. */
    this.count = props.count;
    this.#version = new Int32Array(this.count);
    this.#bakedVersion = new Int32Array(this.count).fill(-1);
    this.#relit = new Int32Array(this.count);
    for (let i = 0; i < this.count; i++) {
      const r = new LightingResult();
      this.#results.push(r);
      this.#light(i);
    }
  }

  /** @param {number} i */
  #light(i) {
    const o = this.props.lightingOrigins;
    this.sidecar.computeLighting(o[3 * i], o[3 * i + 1], o[3 * i + 2], this.#results[i]);
    this.#version[i] = this.sidecar.lightStyles.version;
  }

  /**
   * Prop i's lighting at its lighting origin (the same object every time; updated by {@link StaticPropLighting#refresh}).
   * @param {number} i
   * @returns {LightingResult}
   */
  result(i) {
    if (!(Number.isInteger(i) && i >= 0 && i < this.count)) throw new RangeError(`${PREFIX}prop ${i} is not in [0, ${this.count})`);
    return this.#results[i];
  }

  /** The LightStyles version prop i's result is valid for. @param {number} i */
  versionOf(i) {
    this.result(i);
    return this.#version[i];
  }

  /**
   * Re-lights the props whose result touched a light style that changed since it was computed (its `styleMask`);
   * the others are marked current. Call after `sidecar.lightStyles.advance` or a switch. Allocates nothing.
   * @returns {number} how many props were re-lit (their indices: {@link StaticPropLighting#relit})
   */
  refresh() {
    const styles = this.sidecar.lightStyles;
    let n = 0;
    for (let i = 0; i < this.count; i++) {
      if (styleMaskChanged(this.#results[i].styleMask, 0, styles, this.#version[i])) {
        this.#light(i);
        this.#relit[n++] = i;
      } else {
        this.#version[i] = styles.version;
      }
    }
    this.#relitCount = n;
    return n;
  }

  /** The props the last {@link StaticPropLighting#refresh} re-lit (a view, valid until the next refresh). */
  relit() {
    return this.#relit.subarray(0, this.#relitCount);
  }

  /**
   * [inferred] Prop i's run-time lighting as a baked prop: no ambient cube (`cube` starts from zeros) and only the
   * styled lights (the current style values with style 0 at 0: VRAD bakes every style-0 light into the vertex
   * colours and no styled one), ranked and folded as for any point; `ambientCube` is zeros. Recomputed only when a
   * style it touched changed. Python: leafcube.reference.props.baked_prop_lighting. For a prop that is not baked
   * it is computed the same way (use {@link StaticProps#isBaked}).
   * @param {number} i
   * @returns {LightingResult}
   */
  bakedLighting(i) {
    this.result(i);
    const styles = this.sidecar.lightStyles;
    let r = this.#baked[i];
    if (r !== undefined && (this.#bakedVersion[i] === styles.version || !styleMaskChanged(r.styleMask, 0, styles, this.#bakedVersion[i]))) {
      this.#bakedVersion[i] = styles.version;
      return r;
    }
    if (r === undefined) {
      r = new LightingResult();
      this.#baked[i] = r;
    }
    const o = this.props.lightingOrigins;
    const x = o[3 * i];
    const y = o[3 * i + 1];
    const z = o[3 * i + 2];
    const sidecar = this.sidecar;
    const leaf = sidecar.findLeaf(x, y, z);
    r.leaf = leaf;
    r.lit = sidecar.sampleAmbientCubeInLeaf(leaf, x, y, z, r.ambientCube, 0);
    r.ambientCube.fill(0);
    const values = this.#bakedValues;
    values.set(styles.values);
    values[0] = 0;
    const lights = this.#worldLights();
    if (lights === null || !(Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z))) {
      clearLighting(r); // as computeLighting: no lights, cube = ambientCube (zeros)
    } else {
      const a = /** @type {Int32Array} */ (sidecar.arrays.leafAmbient);
      lights.evaluate(leaf, a[3 * leaf + 2] > 0, x, y, z, values, r);
    }
    this.#bakedVersion[i] = styles.version;
    return r;
  }

  /** @returns {WorldLights | null} */
  #worldLights() {
    const a = /** @type {Record<string, any>} */ (this.sidecar.arrays);
    if (this.#lights === null && this.sidecar.hasLights && a.lightParams !== undefined) {
      const { leafVis, lightParams, lightInfo, clusterLights, visibleLights } = a;
      this.#lights = new WorldLights({ leafVis, lightParams, lightInfo, clusterLights, visibleLights }, this.sidecar.counts);
    }
    return this.#lights;
  }
}
