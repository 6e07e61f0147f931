/**
 * An entity (any Object3D: a model, a group, a mesh) lit by the leaf ambient cube at its lighting origin.
 *
 * @module leafcube-client/three/entity
 */

import { Matrix4, Vector3 } from 'three';

import { threeToSourcePosition } from '../space.js';
import { AmbientCubeUniforms, bindAmbientCube, setInstanceCube, setupInstanceCubes } from './material.js';

const PREFIX = 'AmbientCubeEntity: ';

/** @typedef {'bounds' | 'local' | 'world' | 'source'} LightingOriginMode */

/**
 * @param {number} scale
 */
function checkScale(scale) {
  if (!(Number.isFinite(scale) && scale > 0)) {
    throw new RangeError(`${PREFIX}scale must be a positive finite number of Source units per scene unit, got ${scale}`);
  }
}

/** Scratch world bounds min x, y, z, max x, y, z (a typed array: no boxed numbers). */
const _bounds = new Float64Array(6);

/**
 * Grows `b` by the world box of `object` and its descendants, as Box3.setFromObject(object, false) does (each
 * geometry's (or InstancedMesh's) bounding box through the world matrix, computed once when missing), updating
 * the descendants' world matrices on the way. Written out so that it allocates nothing.
 * @param {import('three').Object3D} object
 * @param {Float64Array} b
 */
function expandWorldBounds(object, b) {
  object.updateWorldMatrix(false, false);
  const o = /** @type {any} */ (object);
  const geometry = o.geometry;
  if (geometry !== undefined) {
    let box = null;
    if (o.boundingBox !== undefined) {
      if (o.boundingBox === null) o.computeBoundingBox();
      box = o.boundingBox;
    } else {
      if (geometry.boundingBox === null) geometry.computeBoundingBox();
      box = geometry.boundingBox;
    }
    if (box !== null && box.max.x >= box.min.x && box.max.y >= box.min.y && box.max.z >= box.min.z) {
      const e = object.matrixWorld.elements;
      for (let corner = 0; corner < 8; corner++) {
        const x = corner & 1 ? box.max.x : box.min.x;
        const y = corner & 2 ? box.max.y : box.min.y;
        const z = corner & 4 ? box.max.z : box.min.z;
        const w = 1 / (e[3] * x + e[7] * y + e[11] * z + e[15]);
        const wx = (e[0] * x + e[4] * y + e[8] * z + e[12]) * w;
        const wy = (e[1] * x + e[5] * y + e[9] * z + e[13]) * w;
        const wz = (e[2] * x + e[6] * y + e[10] * z + e[14]) * w;
        if (wx < b[0]) b[0] = wx;
        if (wy < b[1]) b[1] = wy;
        if (wz < b[2]) b[2] = wz;
        if (wx > b[3]) b[3] = wx;
        if (wy > b[4]) b[4] = wy;
        if (wz > b[5]) b[5] = wz;
      }
    }
  }
  const children = object.children;
  for (let i = 0, n = children.length; i < n; i++) expandWorldBounds(children[i], b);
}

/**
 * Lights an Object3D (and every patched mesh below it) with its own ambient cube.
 *
 * The lighting origin, where the cube is looked up, is by default the centre of the object's world bounding box
 * (as `Box3.setFromObject(object)` computes it, from the geometries' bounding boxes; the object's world position
 * when nothing below it has a geometry). Like the engine, an explicit origin can be given
 * ({@link AmbientCubeEntity#setLightingOrigin}): in the object's local space (an MDL illumposition, moved with
 * the object), in scene world space, or as a fixed Source position (an info_lighting entity).
 *
 * Scene units: `scale` is Source units per scene unit (1 when the scene is in Source units,
 * `SOURCE_UNITS_PER_METRE` for metres). The origin in scene space is converted with
 * `threeToSourcePosition(x, y, z, target, scale)`, i.e. Source = (x, -z, y) * scale, so the lookup always runs in
 * Source units (the +1 in its weight is in units).
 *
 * Call {@link AmbientCubeEntity#update} when the entity moves (or its origin does), not every frame. It allocates
 * nothing: the box, vectors and cube are preallocated.
 *
 * @example
 * const entity = new AmbientCubeEntity(model, { scale: SOURCE_UNITS_PER_METRE });
 * model.position.set(2, 0, -3);
 * entity.update(sidecar); // looks up, uploads; entity.leaf, entity.lit, entity.cube tell what was found
 */
export class AmbientCubeEntity {
  /**
   * @param {import('three').Object3D} object the entity's root; bound so that its patched meshes draw with the cube
   * @param {{ scale?: number, cube?: ArrayLike<number> }} [options] `scale`: Source units per scene unit (default 1);
   *   `cube`: an initial cube (18 linear values, Source face order; default zeros)
   */
  constructor(object, options = {}) {
    if (object === null || typeof object !== 'object' || /** @type {any} */ (object).isObject3D !== true) {
      throw new TypeError(`${PREFIX}needs an Object3D`);
    }
    const scale = options.scale ?? 1;
    checkScale(scale);
    /** The entity's root. */
    this.object = object;
    /** Source units per scene unit. */
    this.scale = scale;
    /** The uniform block bound to {@link AmbientCubeEntity#object}. */
    this.uniforms = new AmbientCubeUniforms(options.cube);
    /** The last cube set or looked up: 18 linear values, Source face order. */
    this.cube = new Float32Array(18);
    if (options.cube !== undefined) this.uniforms.get(this.cube);
    /** The leaf of the last lookup (-1 before any, or after {@link AmbientCubeEntity#setCube}). */
    this.leaf = -1;
    /** Whether the last lookup found ambient light (false: the cube is zeros). */
    this.lit = false;
    /** The lighting origin of the last lookup, in Source units. */
    this.sourceOrigin = { x: 0, y: 0, z: 0 };
    /** The lighting origin of the last lookup, in scene world space. */
    this.worldOrigin = new Vector3();
    /** @type {LightingOriginMode} */
    this.originMode = 'bounds';
    /** The explicit origin (unused in 'bounds' mode): local or world scene coordinates, or Source units. */
    this.origin = new Vector3();
    bindAmbientCube(object, this.uniforms);
  }

  /**
   * Sets where the cube is looked up.
   * @param {{ x: number, y: number, z: number } | null} point null: back to the world bounding box centre
   * @param {'local' | 'world' | 'source'} [space='local'] 'local': in the object's space, moved with it (an
   *   illumposition); 'world': a scene position; 'source': a Source position in units (an info_lighting origin)
   * @returns {this}
   */
  setLightingOrigin(point, space = 'local') {
    if (point === null) {
      this.originMode = 'bounds';
      return this;
    }
    if (space !== 'local' && space !== 'world' && space !== 'source') {
      throw new RangeError(`${PREFIX}space must be 'local', 'world' or 'source', got ${JSON.stringify(space)}`);
    }
    if (!(Number.isFinite(point.x) && Number.isFinite(point.y) && Number.isFinite(point.z))) {
      throw new RangeError(`${PREFIX}the lighting origin must be finite`);
    }
    this.origin.set(point.x, point.y, point.z);
    this.originMode = space;
    return this;
  }

  /**
   * Computes the lighting origin (world matrices updated first) into {@link AmbientCubeEntity#worldOrigin} and
   * {@link AmbientCubeEntity#sourceOrigin}. No allocation.
   * @returns {{ x: number, y: number, z: number }} sourceOrigin
   */
  computeLightingOrigin() {
    const object = this.object;
    const world = this.worldOrigin;
    const source = this.sourceOrigin;
    const mode = this.originMode;
    if (mode === 'source') {
      source.x = this.origin.x;
      source.y = this.origin.y;
      source.z = this.origin.z;
      world.set(source.x / this.scale, source.z / this.scale, (0 - source.y) / this.scale);
      return source;
    }
    if (mode === 'world') {
      world.copy(this.origin);
    } else {
      object.updateWorldMatrix(true, false);
      if (mode === 'local') {
        world.copy(this.origin).applyMatrix4(object.matrixWorld);
      } else {
        const b = _bounds;
        b[0] = b[1] = b[2] = Infinity;
        b[3] = b[4] = b[5] = -Infinity;
        expandWorldBounds(object, b);
        if (b[0] > b[3]) world.setFromMatrixPosition(object.matrixWorld); // nothing with a geometry
        else {
          world.x = (b[0] + b[3]) / 2;
          world.y = (b[1] + b[4]) / 2;
          world.z = (b[2] + b[5]) / 2;
        }
      }
    }
    // threeToSourcePosition, written out (no call with float arguments to box): Source = (x, -z, y) * scale.
    const scale = this.scale;
    source.x = world.x * scale;
    source.y = (0 - world.z) * scale;
    source.z = world.y * scale;
    return source;
  }

  /**
   * Looks the cube up at the lighting origin and uploads it. Call when the entity moves. No allocation.
   * @param {import('../core.js').AmbientSidecar} sidecar
   * @returns {boolean} lit (false: the cube is zeros)
   */
  update(sidecar) {
    const p = this.computeLightingOrigin();
    const leaf = sidecar.findLeaf(p.x, p.y, p.z);
    this.leaf = leaf;
    this.lit = sidecar.sampleAmbientCubeInLeaf(leaf, p.x, p.y, p.z, this.cube);
    this.uniforms.set(this.cube);
    return this.lit;
  }

  /**
   * Sets a known cube (no lookup); `leaf` becomes -1 and `lit` true.
   * @param {ArrayLike<number>} cube 18 linear values, Source face order
   * @param {number} [offset=0]
   * @returns {this}
   */
  setCube(cube, offset = 0) {
    this.uniforms.set(cube, offset);
    this.uniforms.get(this.cube);
    this.leaf = -1;
    this.lit = true;
    return this;
  }

  /** Unbinds the object and frees the uniform block's GPU buffers. */
  dispose() {
    bindAmbientCube(this.object, null);
    this.uniforms.dispose();
  }
}

const _instanceMatrix = new Matrix4();
const _instanceWorld = new Vector3();
const _instanceSource = { x: 0, y: 0, z: 0 };
const _instanceCube = new Float32Array(18);

/**
 * Looks up the cube of every instance of an InstancedMesh (a crowd of one model) at the instance's origin (the
 * instance matrix's translation, plus an optional local offset, through the mesh's world matrix) and writes the
 * per-instance cube attributes ({@link setupInstanceCubes} is called when they are missing). Call when instances
 * move. No allocation once the attributes exist.
 * @param {import('three').InstancedMesh} mesh
 * @param {import('../core.js').AmbientSidecar} sidecar
 * @param {{ scale?: number, localOrigin?: { x: number, y: number, z: number }, first?: number, count?: number,
 *   lit?: Uint8Array }} [options] `scale`: Source units per scene unit (default 1); `localOrigin`: the lighting
 *   origin in the model's space (default its origin); `first`, `count`: the instances to do (default all);
 *   `lit`: receives 1/0 per instance (indexed by instance)
 * @returns {number} how many of the instances done were lit
 */
export function updateInstanceCubes(mesh, sidecar, options = {}) {
  if (/** @type {any} */ (mesh)?.isInstancedMesh !== true) {
    throw new TypeError(`${PREFIX}updateInstanceCubes needs an InstancedMesh`);
  }
  const scale = options.scale ?? 1;
  checkScale(scale);
  const first = options.first ?? 0;
  const count = options.count ?? mesh.count - first;
  if (!(Number.isInteger(first) && Number.isInteger(count) && first >= 0 && count >= 0 && first + count <= mesh.count)) {
    throw new RangeError(`${PREFIX}instances [${first}, ${first + count}) are not in [0, ${mesh.count})`);
  }
  if (mesh.geometry.getAttribute('leafcubeCube0') === undefined) setupInstanceCubes(mesh);
  mesh.updateWorldMatrix(true, false);
  const local = options.localOrigin;
  const litOut = options.lit;
  let litCount = 0;
  for (let i = first; i < first + count; i++) {
    mesh.getMatrixAt(i, _instanceMatrix);
    if (local) _instanceWorld.set(local.x, local.y, local.z);
    else _instanceWorld.set(0, 0, 0);
    _instanceWorld.applyMatrix4(_instanceMatrix).applyMatrix4(mesh.matrixWorld);
    threeToSourcePosition(_instanceWorld.x, _instanceWorld.y, _instanceWorld.z, _instanceSource, scale);
    const lit = sidecar.sampleAmbientCube(_instanceSource.x, _instanceSource.y, _instanceSource.z, _instanceCube);
    if (lit) litCount++;
    if (litOut) litOut[i] = lit ? 1 : 0;
    setInstanceCube(mesh, i, _instanceCube);
  }
  return litCount;
}
