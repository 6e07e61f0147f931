/**
 * three.js helper for a sidecar's static props (format 1.2): the props of each model as one InstancedMesh, each
 * instance placed by the prop's origin, angles and scale and lit at the prop's lighting origin with the per-instance
 * cube attributes and light texture of ./material.js ({@link setInstanceLighting}), from a
 * {@link StaticPropLighting} (computed once, re-lit only when a style it touched changes); and, for props VRAD
 * baked, a vertex colour attribute of their linear baked colours for a mesh whose vertices follow the model's
 * `.dx80.vtx` strip-group order ({@link createBakedColorAttribute}, {@link createBakedPropMesh}; the order is in
 * client/README.md, "Static props").
 *
 * Geometry: the caller loads each model (MDL/VTX/VVD or any other source) and gives its geometry in model space
 * converted to three.js axes and scene units: Source model (x, y, z) -> three (x, z, -y), divided by `scale`
 * (Source units per scene unit), as ../space.js converts positions.
 *
 * @module leafcube-client/three/props
 */

import { BufferAttribute, BufferGeometry, Group, InstancedMesh, Matrix4, Mesh } from 'three';

import { StaticPropLighting, staticPropsOf } from '../props.js';
import { styleMaskChanged } from './lights.js';
import {
  AmbientCubeUniforms,
  INSTANCE_CUBE_ATTRIBUTES,
  bindAmbientCube,
  disposeInstanceLights,
  getBoundAmbientCube,
  setInstanceLighting,
  setupInstanceLights,
} from './material.js';

const PREFIX = 'StaticPropInstances: ';
const DEG = Math.PI / 180;

/**
 * Prop i's model-to-scene matrix in three.js space: Source's AngleMatrix of its (pitch, yaw, roll) times its uniform
 * scale, conjugated into three's axes ((x, y, z) -> (x, z, -y)), then its origin (divided by `scale`). A geometry in
 * model space (three axes, scene units) drawn with it lands where the engine draws the prop.
 * @param {import('../props.js').StaticProps} props
 * @param {number} i prop index
 * @param {number} scale Source units per scene unit
 * @param {Matrix4} out
 * @returns {Matrix4} out
 */
export function staticPropMatrix(props, i, scale, out) {
  props.model(i); // checks i
  const a = props.angles;
  const p = a[3 * i] * DEG;
  const y = a[3 * i + 1] * DEG;
  const r = a[3 * i + 2] * DEG;
  const sp = Math.sin(p), cp = Math.cos(p), sy = Math.sin(y), cy = Math.cos(y), sr = Math.sin(r), cr = Math.cos(r);
  // Source mathlib AngleMatrix, m[row][col]; column 0 is the prop's forward axis.
  const m00 = cp * cy, m10 = cp * sy, m20 = -sp;
  const m01 = sr * sp * cy - cr * sy, m11 = sr * sp * sy + cr * cy, m21 = sr * cp;
  const m02 = cr * sp * cy + sr * sy, m12 = cr * sp * sy - sr * cy, m22 = cr * cp;
  const s = props.scales[i];
  const o = props.origins;
  // C R C^T with C: Source (x, y, z) -> three (x, z, -y).
  return out.set(
    s * m00, s * m02, -s * m01, o[3 * i] / scale,
    s * m20, s * m22, -s * m21, o[3 * i + 2] / scale,
    -s * m10, -s * m12, s * m11, -o[3 * i + 1] / scale,
    0, 0, 0, 1,
  );
}

/**
 * A geometry of one InstancedMesh's own over `geometry`: the same attribute, morph, index and group objects (no
 * copy, so the GPU buffers are shared too), without leafcube's per-instance cube attributes. The per-instance
 * lighting of ./material.js lives on the geometry (its attributes and the light texture keyed by it), so two
 * meshes must never share one: a callback that gives one geometry to several models, or a geometry another
 * InstancedMesh was lit with, would otherwise hold the first mesh's instance count.
 * @param {BufferGeometry} geometry
 * @returns {BufferGeometry}
 */
function ownGeometry(geometry) {
  const own = new BufferGeometry();
  own.name = geometry.name;
  for (const [name, attribute] of Object.entries(geometry.attributes)) {
    if (!INSTANCE_CUBE_ATTRIBUTES.includes(name)) own.setAttribute(name, attribute);
  }
  Object.assign(own.morphAttributes, geometry.morphAttributes);
  own.morphTargetsRelative = geometry.morphTargetsRelative;
  own.setIndex(geometry.index);
  for (const g of geometry.groups) own.addGroup(g.start, g.count, g.materialIndex);
  own.setDrawRange(geometry.drawRange.start, geometry.drawRange.count);
  return own;
}

/**
 * The props of a sidecar drawn as one InstancedMesh per model (in `group`), lit per instance at each prop's lighting
 * origin. Props whose geometry the callback does not give (null) are not drawn; nor, with `skipBaked`, baked props
 * (draw those with {@link createBakedPropMesh}). With `baked`, baked props are drawn as the engine lights them
 * [inferred]: each its own Mesh ({@link createBakedPropMesh}, in `group` too, listed in `bakedMeshes`) of the
 * geometry `baked.geometry` gives (its vertices in the strip-group order of `baked.lod`, default 0) with `baked.material`
 * (patched with `irradiance: 'vertexColor'`), lit by its baked colours plus `bakedLighting(i)`, which `refresh()`
 * re-uploads when a style it touched changes; a baked prop whose geometry is null is not drawn. The callback may
 * give one geometry to several models (a box for
 * every prop): each mesh draws it through a geometry of its own that shares its attributes and index, so the
 * per-instance lighting of one model never lands on another's, and the caller's geometry is never changed.
 *
 * @example
 * const instances = new StaticPropInstances(sidecar, {
 *   geometry: (model, name) => loadedGeometry.get(name) ?? null,  // three axes, scene units
 *   material: patchAmbientCubeMaterial(new THREE.MeshLambertMaterial()),
 *   scale: SOURCE_UNITS_PER_METRE,
 * });
 * scene.add(instances.group);
 * // every frame, after sidecar.lightStyles.advance(t):
 * instances.refresh();
 */
export class StaticPropInstances {
  /**
   * @param {import('../lookup.js').AmbientSidecar} sidecar
   * @param {{ geometry: (model: number, name: string) => BufferGeometry | null,
   *   material: import('three').Material, scale?: number, lighting?: StaticPropLighting, skipBaked?: boolean,
   *   baked?: { geometry: (prop: number, model: number, name: string) => BufferGeometry | null,
   *     material: import('three').Material, lod?: number } }} options
   *   `material`: a patched material ({@link patchAmbientCubeMaterial}), shared by every model; `scale`: Source
   *   units per scene unit (default 1); `lighting`: the props' lighting (default a new StaticPropLighting)
   * @throws {TypeError} "StaticPropInstances: ..." for a missing geometry callback or material (or baked's)
   */
  constructor(sidecar, options) {
    if (typeof options?.geometry !== 'function') throw new TypeError(`${PREFIX}options.geometry must be a function (model, name) => BufferGeometry | null`);
    if (options.material === undefined || options.material === null) throw new TypeError(`${PREFIX}options.material is required`);
    const baked = options.baked;
    if (baked !== undefined && (typeof baked?.geometry !== 'function' || baked.material === undefined || baked.material === null)) {
      throw new TypeError(`${PREFIX}options.baked needs geometry (prop, model, name) => BufferGeometry | null and a material`);
    }
    const scale = options.scale ?? 1;
    if (!(Number.isFinite(scale) && scale > 0)) throw new RangeError(`${PREFIX}scale must be a positive number, got ${scale}`);
    const props = staticPropsOf(sidecar);
    /** The sidecar. */
    this.sidecar = sidecar;
    /** Its props. */
    this.props = props;
    /** Source units per scene unit. */
    this.scale = scale;
    /** The props' lighting at their lighting origins. @type {StaticPropLighting} */
    this.lighting = options.lighting ?? new StaticPropLighting(sidecar, props);
    if (this.lighting.props !== props) throw new TypeError(`${PREFIX}options.lighting is another sidecar's`);
    /** Every model's InstancedMesh. */
    this.group = new Group();
    this.group.name = 'leafcube static props';
    /** @type {Map<number, InstancedMesh>} the InstancedMesh of each model drawn */
    this.meshes = new Map();
    /** Per prop: its instance index in its model's mesh, -1 when not drawn. */
    this.instanceOf = new Int32Array(props.count).fill(-1);
    /** @type {Map<number, Int32Array>} per model drawn: the prop of each instance */
    this.propsOf = new Map();
    /** @type {Map<number, Mesh>} with `options.baked`: the Mesh of each baked prop drawn, by prop */
    this.bakedMeshes = new Map();
    /** Per prop: the LightStyles version its baked mesh's lighting is current for. */
    this.bakedVersion = new Int32Array(props.count);
    /** Per prop: two style-mask words of the baked lighting last uploaded (the styles it touched then). */
    this.bakedStyleMask = new Uint32Array(2 * props.count);

    /** @type {Map<number, number[]>} */
    const byModel = new Map();
    for (let i = 0; i < props.count; i++) {
      if ((options.skipBaked || baked !== undefined) && props.isBaked(i)) continue;
      const model = props.model(i);
      const list = byModel.get(model) ?? [];
      list.push(i);
      byModel.set(model, list);
    }
    const matrix = new Matrix4();
    for (const [model, list] of [...byModel].sort((x, y) => x[0] - y[0])) {
      const geometry = options.geometry(model, props.models[model] ?? '');
      if (geometry === null || geometry === undefined) continue;
      const mesh = new InstancedMesh(ownGeometry(geometry), options.material, list.length);
      mesh.name = props.models[model] ?? `model ${model}`;
      const which = Int32Array.from(list);
      for (let k = 0; k < which.length; k++) {
        mesh.setMatrixAt(k, staticPropMatrix(props, which[k], scale, matrix));
        this.instanceOf[which[k]] = k;
      }
      mesh.instanceMatrix.needsUpdate = true;
      setupInstanceLights(mesh);
      this.meshes.set(model, mesh);
      this.propsOf.set(model, which);
      this.group.add(mesh);
    }
    if (baked !== undefined) {
      const version = sidecar.lightStyles.version;
      for (let i = 0; i < props.count; i++) {
        if (!props.isBaked(i)) continue;
        const model = props.model(i);
        const geometry = baked.geometry(i, model, props.models[model] ?? '');
        if (geometry === null || geometry === undefined) continue;
        const mesh = createBakedPropMesh(props, i, geometry, baked.material,
          { scale, lod: baked.lod ?? 0, lighting: this.lighting.bakedLighting(i) });
        this.bakedMeshes.set(i, mesh);
        this.bakedVersion[i] = version;
        this.group.add(mesh);
      }
    }
    this.update();
  }

  /** Uploads every drawn prop's current lighting (cube attributes and local lights). */
  update() {
    const version = this.sidecar.lightStyles.version;
    for (const [model, mesh] of this.meshes) {
      const which = /** @type {Int32Array} */ (this.propsOf.get(model));
      for (let k = 0; k < which.length; k++) setInstanceLighting(mesh, k, this.lighting.result(which[k]), this.scale, version);
    }
    for (const [i, mesh] of this.bakedMeshes) this.#uploadBaked(i, mesh);
  }

  /** @param {number} i @param {Mesh} mesh */
  #uploadBaked(i, mesh) {
    const r = this.lighting.bakedLighting(i);
    /** @type {AmbientCubeUniforms} */ (getBoundAmbientCube(mesh)).set(r.cube).setLights(r, this.scale);
    this.bakedVersion[i] = this.sidecar.lightStyles.version;
    // The mask of what was uploaded: a style switched off leaves the new result's mask, not the old one's.
    this.bakedStyleMask[2 * i] = r.styleMask[0];
    this.bakedStyleMask[2 * i + 1] = r.styleMask[1];
  }

  /**
   * Re-lights the props whose touched styles changed ({@link StaticPropLighting#refresh}) and uploads those alone.
   * Call every frame after advancing or switching styles. Allocates nothing. With `options.baked`, the baked meshes'
   * lighting too (`bakedLighting(i)`, when a style it touched changed; counted in the result).
   * @returns {number} how many props were re-lit
   */
  refresh() {
    let relitBaked = 0;
    if (this.bakedMeshes.size > 0) {
      const styles = this.sidecar.lightStyles;
      for (const [i, mesh] of this.bakedMeshes) {
        if (styleMaskChanged(this.bakedStyleMask, 2 * i, styles, this.bakedVersion[i])) {
          this.#uploadBaked(i, mesh);
          relitBaked++;
        } else {
          this.bakedVersion[i] = styles.version;
        }
      }
    }
    const n = this.lighting.refresh();
    if (n === 0) return relitBaked;
    const relit = this.lighting.relit();
    const version = this.sidecar.lightStyles.version;
    const props = this.props;
    for (let j = 0; j < relit.length; j++) {
      const i = relit[j];
      const k = this.instanceOf[i];
      if (k < 0) continue;
      const mesh = /** @type {InstancedMesh} */ (this.meshes.get(props.model(i)));
      setInstanceLighting(mesh, k, this.lighting.result(i), this.scale, version);
    }
    return n + relitBaked;
  }

  /**
   * Removes the meshes from the group and frees what this made: each mesh's own geometry (its per-instance
   * attributes; the shared buffers of the caller's geometry upload again on its next use) and light texture. The
   * caller's geometries and the material are the caller's.
   */
  dispose() {
    for (const mesh of this.meshes.values()) {
      this.group.remove(mesh);
      disposeInstanceLights(mesh);
      mesh.geometry.dispose();
      mesh.dispose();
    }
    this.meshes.clear();
    for (const mesh of this.bakedMeshes.values()) {
      this.group.remove(mesh);
      /** @type {AmbientCubeUniforms | undefined} */ (getBoundAmbientCube(mesh))?.dispose();
      bindAmbientCube(mesh, null);
      mesh.geometry.dispose();
    }
    this.bakedMeshes.clear();
  }
}

/**
 * A `color` attribute (itemSize 3, linear RGB floats) of prop i's baked colours at one LOD: vertex k is the k-th
 * vertex of the model's `.dx80.vtx` strip groups at that LOD (client/README.md, "Static props").
 * @param {import('../props.js').StaticProps} props
 * @param {number} i a baked prop
 * @param {number} [lod=0]
 * @returns {BufferAttribute}
 * @throws {RangeError} "StaticPropInstances: ..." when prop i has no baked colours at that LOD
 */
export function createBakedColorAttribute(props, i, lod = 0) {
  const n = props.bakedVertexCount(i, lod);
  if (n === 0) throw new RangeError(`${PREFIX}prop ${i} has no baked colours at LOD ${lod}`);
  return new BufferAttribute(props.bakedLinearColors(i, lod), 3);
}

/**
 * A Mesh of a baked prop: `geometry`'s attributes and index shared (not copied) with its own `color` attribute of
 * the prop's baked colours, placed by {@link staticPropMatrix}. The vertex colour is the light VRAD baked (every
 * style-0 light, bounced). Two ways to draw it:
 * - as the engine does: a material patched with `patchAmbientCubeMaterial(m, { irradiance: 'vertexColor' })`
 *   (`vertexColors` false) and `options.lighting` = `StaticPropLighting#bakedLighting(i)`: albedo x (vertex colour +
 *   the prop's styled lights [inferred]), the lighting bound to the mesh as an AmbientCubeUniforms (after a style
 *   change: `getBoundAmbientCube(mesh).set(r.cube).setLights(r)` with the new `bakedLighting(i)`);
 * - the baked light alone: an unlit material with `vertexColors: true` (e.g. MeshBasicMaterial), albedo x colour.
 * @param {import('../props.js').StaticProps} props
 * @param {number} i a baked prop
 * @param {BufferGeometry} geometry the model at `lod`, its vertices in the strip-group order (three axes, scene units)
 * @param {import('three').Material} material
 * @param {{ scale?: number, lod?: number, lighting?: import('./lights.js').LightingResultLike }} [options] `scale`:
 *   Source units per scene unit (default 1); `lighting`: bound to the mesh (its cube and local lights) for a patched
 *   material
 * @returns {Mesh}
 * @throws {RangeError} "StaticPropInstances: ..." when the geometry's vertex count is not the baked count
 */
export function createBakedPropMesh(props, i, geometry, material, options = {}) {
  const lod = options.lod ?? 0;
  const colors = createBakedColorAttribute(props, i, lod);
  const position = geometry.getAttribute('position');
  if (position === undefined || position.count !== colors.count) {
    throw new RangeError(`${PREFIX}prop ${i} (${props.modelName(i)}) has ${colors.count} baked vertices at LOD ${lod}; ` +
      `the geometry has ${position === undefined ? 'no position attribute' : `${position.count} vertices`}: build it ` +
      "in the model's .dx80.vtx strip-group order");
  }
  const shared = new BufferGeometry();
  for (const [name, attribute] of Object.entries(geometry.attributes)) shared.setAttribute(name, attribute);
  shared.setIndex(geometry.index);
  for (const g of geometry.groups) shared.addGroup(g.start, g.count, g.materialIndex);
  shared.setAttribute('color', colors);
  const mesh = new Mesh(shared, material);
  mesh.name = props.modelName(i);
  const scale = options.scale ?? 1;
  staticPropMatrix(props, i, scale, mesh.matrix);
  mesh.matrix.decompose(mesh.position, mesh.quaternion, mesh.scale);
  if (options.lighting !== undefined) {
    bindAmbientCube(mesh, new AmbientCubeUniforms(options.lighting.cube).setLights(options.lighting, scale));
  }
  return mesh;
}
