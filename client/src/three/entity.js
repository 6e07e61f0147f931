/**
 * An entity (any Object3D: a model, a group, a mesh) lit as the engine lights a model at its lighting origin: by
 * the leaf ambient cube, and with a 1.1 sidecar that has world lights, by the folded cube plus up to four local
 * lights (`sidecar.computeLighting`), re-lit when it moves or when a light style it depends on changes.
 *
 * @module leafcube-client/three/entity
 */

import { Matrix4, Vector3 } from 'three';

import { threeToSourcePosition } from '../space.js';
import { createLightingResult, copyLightingResult, setCubeOnlyResult, styleMaskChanged, touchedStyleChanged } from './lights.js';
import {
  AmbientCubeUniforms,
  bindAmbientCube,
  getInstanceLights,
  setInstanceCube,
  setInstanceLighting,
  setupInstanceCubes,
} from './material.js';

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

/**
 * Whether a sidecar has world lights to compute (format 1.1 with at least one light): else the cube alone.
 * @param {any} sidecar
 * @returns {boolean}
 */
function usesLights(sidecar) {
  return sidecar.hasLights === true && typeof sidecar.computeLighting === 'function';
}

/**
 * The sidecar's LightStyles version (0 without styles).
 * @param {any} sidecar
 * @returns {number}
 */
function stylesVersionOf(sidecar) {
  const styles = sidecar.lightStyles;
  return styles === undefined || styles === null ? 0 : styles.version;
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
 * Lighting: with a sidecar that has world lights (format 1.1, `sidecar.hasLights`), `update` runs
 * `sidecar.computeLighting` into the entity's own {@link AmbientCubeEntity#lighting} (a LightingResult) and
 * uploads the folded cube and the local lights; otherwise (1.0 sidecars, maps without lights) it looks up the cube
 * alone, as before, and `lighting` holds that cube with no local light.
 *
 * Call {@link AmbientCubeEntity#update} when the entity moves (or its origin does), not every frame, and
 * {@link AmbientCubeEntity#refresh} every frame after `sidecar.lightStyles.advance(t)` (or after switching a
 * style): it re-lights only when a style the last lighting touched (`lighting.styleMask`) changed after the
 * LightStyles version it was computed at. Both allocate nothing: the box, vectors, cube and result are
 * preallocated.
 *
 * @example
 * const entity = new AmbientCubeEntity(model, { scale: SOURCE_UNITS_PER_METRE });
 * model.position.set(2, 0, -3);
 * entity.update(sidecar); // looks up, uploads; entity.leaf, entity.lit, entity.cube, entity.lighting tell what was found
 * // each frame:
 * sidecar.lightStyles.advance(clock.elapsedTime);
 * entity.refresh(sidecar); // re-lights only when a flickering or switched light it uses changed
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
    /** The last cube set or looked up (the folded cube with lights): 18 linear values, Source face order. */
    this.cube = new Float32Array(18);
    if (options.cube !== undefined) this.uniforms.get(this.cube);
    /**
     * The entity's LightingResult: the last lighting computed or set (with a 1.0 sidecar: the cube, no local
     * light). Reused by every update. @type {import('../core.js').LightingResult}
     */
    this.lighting = createLightingResult();
    setCubeOnlyResult(this.lighting, -1, false, this.cube);
    /** The sidecar's LightStyles version {@link AmbientCubeEntity#lighting} is valid for. */
    this.stylesVersion = 0;
    /** How many times the entity was lit ({@link AmbientCubeEntity#update} and re-lightings). */
    this.lightings = 0;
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
   * Lights the entity at its lighting origin (computed now) and uploads the result. Call when the entity moves.
   * No allocation.
   * @param {import('../core.js').AmbientSidecar} sidecar
   * @returns {boolean} lit: the leaf's cube is lit (false: the cube part is zeros; local lights may still shine)
   */
  update(sidecar) {
    this.computeLightingOrigin();
    return this.relight(sidecar);
  }

  /**
   * Lights the entity again at the origin of the last {@link AmbientCubeEntity#update} (not recomputed) and
   * uploads the result. No allocation.
   * @param {import('../core.js').AmbientSidecar} sidecar
   * @returns {boolean} lit
   */
  relight(sidecar) {
    const p = this.sourceOrigin;
    const result = this.lighting;
    if (usesLights(sidecar)) {
      /** @type {any} */ (sidecar).computeLighting(p.x, p.y, p.z, result);
      this.leaf = result.leaf;
      this.lit = result.lit;
      this.cube.set(result.cube);
      // The scale goes through a field (not an argument): V8 would box a double argument of a call it does not inline.
      this.uniforms.lightInfo.y = this.scale;
      this.uniforms.set(result.cube).setLights(result);
    } else {
      const leaf = sidecar.findLeaf(p.x, p.y, p.z);
      this.leaf = leaf;
      this.lit = sidecar.sampleAmbientCubeInLeaf(leaf, p.x, p.y, p.z, this.cube);
      setCubeOnlyResult(result, leaf, this.lit, this.cube);
      this.uniforms.set(this.cube).clearLights();
    }
    this.stylesVersion = stylesVersionOf(sidecar);
    this.lightings++;
    return this.lit;
  }

  /**
   * Whether a light style the current lighting touched changed since it was computed (its `styleMask` against
   * `sidecar.lightStyles.changedAt`). No allocation.
   * @param {import('../core.js').AmbientSidecar} sidecar
   * @returns {boolean}
   */
  needsRelight(sidecar) {
    return touchedStyleChanged(this.lighting, /** @type {any} */ (sidecar).lightStyles, this.stylesVersion);
  }

  /**
   * Re-lights the entity (at the origin of the last update) when a light style it touched changed; call every
   * frame after advancing or switching styles. Cheap when nothing it uses changed (two mask words). No allocation.
   * @param {import('../core.js').AmbientSidecar} sidecar
   * @returns {boolean} whether it was re-lit
   * @example
   * if (sidecar.lightStyles.advance(t)) for (const e of entities) e.refresh(sidecar);
   */
  refresh(sidecar) {
    if (this.needsRelight(sidecar)) {
      this.relight(sidecar);
      return true;
    }
    // Nothing it uses changed up to now: the lighting stays valid for the current version (a faster next check).
    this.stylesVersion = stylesVersionOf(sidecar);
    return false;
  }

  /**
   * Sets a known cube (no lookup) and no local light: `leaf` becomes -1 and `lit` true.
   * @param {ArrayLike<number>} cube 18 linear values, Source face order
   * @param {number} [offset=0]
   * @returns {this}
   */
  setCube(cube, offset = 0) {
    this.uniforms.set(cube, offset).clearLights();
    this.uniforms.get(this.cube);
    setCubeOnlyResult(this.lighting, -1, true, this.cube);
    this.leaf = -1;
    this.lit = true;
    return this;
  }

  /**
   * Sets a known lighting (no lookup): a LightingResult, or a plain object with its fields (copied into
   * {@link AmbientCubeEntity#lighting}; its cube, leaf and lit are taken as they are). No allocation.
   * @param {import('./lights.js').LightingResultLike} result
   * @param {number} [stylesVersion=0] the LightStyles version it is valid for
   * @returns {this}
   * @example
   * entity.setLighting(handMadeResult); // e.g. a point light beside the entity, in Source units
   */
  setLighting(result, stylesVersion = 0) {
    copyLightingResult(result, this.lighting);
    this.cube.set(this.lighting.cube);
    this.uniforms.set(this.lighting.cube).setLights(this.lighting, this.scale);
    this.leaf = this.lighting.leaf;
    this.lit = this.lighting.lit;
    this.stylesVersion = stylesVersion;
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
/** @type {import('../core.js').LightingResult | null} created on first use */
let _instanceResult = null;

/**
 * @param {string} name
 * @param {any} mesh
 * @param {{ scale?: number, first?: number, count?: number }} options
 * @returns {[number, number, number]} scale, first, count
 */
function instanceRange(name, mesh, options) {
  if (mesh?.isInstancedMesh !== true) {
    throw new TypeError(`${PREFIX}${name} needs an InstancedMesh`);
  }
  const scale = options.scale ?? 1;
  checkScale(scale);
  const first = options.first ?? 0;
  const count = options.count ?? mesh.count - first;
  if (!(Number.isInteger(first) && Number.isInteger(count) && first >= 0 && count >= 0 && first + count <= mesh.count)) {
    throw new RangeError(`${PREFIX}instances [${first}, ${first + count}) are not in [0, ${mesh.count})`);
  }
  return [scale, first, count];
}

/**
 * Lights instance i at its origin; returns lit.
 * @param {import('three').InstancedMesh} mesh
 * @param {number} i
 * @param {import('../core.js').AmbientSidecar} sidecar
 * @param {number} scale
 * @param {{ x: number, y: number, z: number } | undefined} local
 * @returns {boolean}
 */
function lightInstance(mesh, i, sidecar, scale, local) {
  mesh.getMatrixAt(i, _instanceMatrix);
  if (local) _instanceWorld.set(local.x, local.y, local.z);
  else _instanceWorld.set(0, 0, 0);
  _instanceWorld.applyMatrix4(_instanceMatrix).applyMatrix4(mesh.matrixWorld);
  threeToSourcePosition(_instanceWorld.x, _instanceWorld.y, _instanceWorld.z, _instanceSource, scale);
  if (usesLights(sidecar)) {
    const r = (_instanceResult ??= createLightingResult());
    /** @type {any} */ (sidecar).computeLighting(_instanceSource.x, _instanceSource.y, _instanceSource.z, r);
    setInstanceLighting(mesh, i, r, scale, stylesVersionOf(sidecar));
    return r.lit;
  }
  const lit = sidecar.sampleAmbientCube(_instanceSource.x, _instanceSource.y, _instanceSource.z, _instanceCube);
  setInstanceCube(mesh, i, _instanceCube);
  getInstanceLights(mesh)?.clear(i);
  return lit;
}

/**
 * Lights every instance of an InstancedMesh (a crowd of one model) at the instance's origin (the instance
 * matrix's translation, plus an optional local offset, through the mesh's world matrix): with a sidecar that has
 * world lights, `computeLighting` per instance into the per-instance cube attributes and local lights
 * ({@link setupInstanceLights} is called when missing); otherwise the cube alone into the cube attributes
 * ({@link setupInstanceCubes} is called when they are missing). Call when instances move. No allocation once the
 * attributes and texture exist.
 * @param {import('three').InstancedMesh} mesh
 * @param {import('../core.js').AmbientSidecar} sidecar
 * @param {{ scale?: number, localOrigin?: { x: number, y: number, z: number }, first?: number, count?: number,
 *   lit?: Uint8Array }} [options] `scale`: Source units per scene unit (default 1); `localOrigin`: the lighting
 *   origin in the model's space (default its origin); `first`, `count`: the instances to do (default all);
 *   `lit`: receives 1/0 per instance (indexed by instance)
 * @returns {number} how many of the instances done were lit
 * @example
 * updateInstanceCubes(crowd, sidecar, { scale: SOURCE_UNITS_PER_METRE });
 * // each frame, after sidecar.lightStyles.advance(t):
 * refreshInstanceCubes(crowd, sidecar, { scale: SOURCE_UNITS_PER_METRE });
 */
export function updateInstanceCubes(mesh, sidecar, options = {}) {
  const [scale, first, count] = instanceRange('updateInstanceCubes', mesh, options);
  if (mesh.geometry.getAttribute('leafcubeCube0') === undefined) setupInstanceCubes(mesh);
  mesh.updateWorldMatrix(true, false);
  const local = options.localOrigin;
  const litOut = options.lit;
  let litCount = 0;
  for (let i = first; i < first + count; i++) {
    const lit = lightInstance(mesh, i, sidecar, scale, local);
    if (lit) litCount++;
    if (litOut) litOut[i] = lit ? 1 : 0;
  }
  return litCount;
}

/**
 * Re-lights the instances whose last lighting touched a light style that changed since (see
 * {@link AmbientCubeEntity#refresh}), at their current origins. Call every frame after advancing or switching
 * styles. No allocation.
 * @param {import('three').InstancedMesh} mesh
 * @param {import('../core.js').AmbientSidecar} sidecar
 * @param {{ scale?: number, localOrigin?: { x: number, y: number, z: number }, first?: number, count?: number }}
 *   [options] as for {@link updateInstanceCubes}
 * @returns {number} how many instances were re-lit
 */
export function refreshInstanceCubes(mesh, sidecar, options = {}) {
  const [scale, first, count] = instanceRange('refreshInstanceCubes', mesh, options);
  const lights = getInstanceLights(mesh);
  const styles = /** @type {any} */ (sidecar).lightStyles;
  if (lights === undefined || styles === undefined || styles === null) return 0;
  const version = styles.version;
  let relit = 0;
  let moved = false;
  for (let i = first; i < first + count && i < lights.count; i++) {
    if (styleMaskChanged(lights.styleMask, 2 * i, styles, lights.stylesVersion[i])) {
      if (!moved) {
        mesh.updateWorldMatrix(true, false);
        moved = true;
      }
      lightInstance(mesh, i, sidecar, scale, options.localOrigin);
      relit++;
    } else {
      lights.stylesVersion[i] = version;
    }
  }
  return relit;
}
