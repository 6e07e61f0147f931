/**
 * Entity lighting in the user's own shaders: leafcube's GLSL as `THREE.ShaderChunk` entries, and a helper that
 * binds per-entity values to a user's `ShaderMaterial` or `RawShaderMaterial` shared by many meshes.
 *
 * Importing this module registers {@link LEAFCUBE_CHUNKS} in `THREE.ShaderChunk` (prefixed names
 * `leafcube_pars_fragment`, `leafcube_pars_vertex`, `leafcube_vertex`; see three/glsl.js for what they declare), so
 * a shader writes:
 *
 *     #include <leafcube_pars_fragment>            // fragment, global scope
 *     ...
 *     vec3 light = leafcubeLighting( vWorldPosition, normalize( vWorldNormal ) ); // cube + local lights, linear
 *     fragColor = vec4( albedo * light, 1.0 );
 *
 * and {@link patchLeafcubeShader} makes the material read the drawn entity's values: the
 * {@link module:leafcube-client/three/material.AmbientCubeUniforms} that an `AmbientCubeEntity` (or
 * `bindAmbientCube`) bound to the mesh or its nearest bound ancestor, else the material's fallback cube. Two ways,
 * chosen per material:
 * - `declarations: 'block'` (default): the std140 block `LeafcubeAmbientCube`, one UniformsGroup per entity swapped
 *   into `material.uniformsGroups` in `material.onBeforeRender` (needs three r187: older releases remember the
 *   block binding per program);
 * - `declarations: 'uniforms'`: plain uniforms `vec4 leafcubeCube[6]`, `vec4 leafcubeLightInfo`,
 *   `vec4 leafcubeLights[20]` (define `LEAFCUBE_PLAIN_UNIFORMS`), whose values are pointed at the entity's vectors
 *   per draw with `material.uniformsNeedUpdate = true` (three uploads a ShaderMaterial's uniforms between two draws
 *   of one program only with that flag).
 * - `instanced: true`: for an InstancedMesh (define `LEAFCUBE_INSTANCED`): the six per-instance cube attributes and
 *   the per-instance lights texture of three/material.js (`setupInstanceCubes`, `setInstanceLighting`,
 *   `updateInstanceCubes`); the vertex shader must include `<leafcube_pars_vertex>` and, in main(),
 *   `<leafcube_vertex>`. A RawShaderMaterial's program cache key leaves instancing out, so a material is either
 *   instanced or not: drawing the other kind of object with it throws.
 *
 * A RawShaderMaterial needs `glslVersion: THREE.GLSL3` (the chunks are GLSL ES 3.00) and its own precision
 * statements (the chunks use the shader's default float precision: declare highp). Errors start with
 * "LeafcubeShader: ".
 *
 * @module leafcube-client/three/shader
 */

import { DataTexture, FloatType, GLSL3, RGBAFormat, ShaderChunk } from 'three';

import { INSTANCE_CUBE_ATTRIBUTES, INSTANCE_LIGHTS_UNIFORM, LEAFCUBE_CHUNKS } from './glsl.js';
import { AmbientCubeUniforms, checkThreeRevision, findBoundAmbientCube, getInstanceLights } from './material.js';

export { LEAFCUBE_CHUNKS } from './glsl.js';

const PREFIX = 'LeafcubeShader: ';

/** The define that selects plain uniforms in `<leafcube_pars_fragment>`. */
export const LEAFCUBE_PLAIN_UNIFORMS_DEFINE = 'LEAFCUBE_PLAIN_UNIFORMS';
/** The define that selects the per-instance path in the leafcube chunks. */
export const LEAFCUBE_INSTANCED_DEFINE = 'LEAFCUBE_INSTANCED';

/**
 * Registers (again) {@link LEAFCUBE_CHUNKS} in `THREE.ShaderChunk`; importing this module already did. Idempotent.
 * three caches programs on the unresolved source, so a chunk's text is read when a program is first compiled.
 * @returns {typeof LEAFCUBE_CHUNKS}
 */
export function registerLeafcubeChunks() {
  const chunks = /** @type {Record<string, string>} */ (/** @type {unknown} */ (ShaderChunk));
  for (const [name, text] of Object.entries(LEAFCUBE_CHUNKS)) chunks[name] = text;
  return LEAFCUBE_CHUNKS;
}

registerLeafcubeChunks();

/** The lights texture of instanced draws without per-instance lights: 1 texel wide, so no instance has lights. */
const NO_INSTANCE_LIGHTS = new DataTexture(new Float32Array(4), 1, 1, RGBAFormat, FloatType);
NO_INSTANCE_LIGHTS.needsUpdate = true;

/**
 * @typedef {object} ShaderState
 * @property {'block' | 'uniforms'} declarations
 * @property {boolean} instanced
 * @property {AmbientCubeUniforms} fallback
 * @property {((...args: any[]) => void) | null} previousRender the material's own onBeforeRender
 */

/** @type {WeakMap<import('three').Material, ShaderState>} */
const SHADERS = new WeakMap();
/** @type {readonly any[]} */
const NO_GROUPS = Object.freeze([]);

/**
 * onBeforeRender of a patched user material: points it at the drawn object's values. Allocates nothing.
 * @this {import('three').ShaderMaterial}
 * @param {import('three').WebGLRenderer} renderer
 * @param {import('three').Scene} scene
 * @param {import('three').Camera} camera
 * @param {import('three').BufferGeometry} geometry
 * @param {import('three').Object3D} object
 * @param {any} group
 */
function onBeforeRenderLeafcubeShader(renderer, scene, camera, geometry, object, group) {
  const state = /** @type {ShaderState} */ (SHADERS.get(this));
  const instancedMesh = /** @type {any} */ (object).isInstancedMesh === true;
  if (instancedMesh !== state.instanced) {
    throw new Error(`${PREFIX}${instancedMesh ? 'InstancedMesh' : 'object'} "${object.name}" drawn with a material ` +
      `patched with instanced: ${state.instanced}: use one material patched with instanced: ${instancedMesh} for it`);
  }
  const uniforms = this.uniforms;
  if (state.instanced) {
    if (geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]) === undefined) {
      throw new Error(`${PREFIX}InstancedMesh "${object.name}" has no per-instance cube attributes: ` +
        'call setupInstanceCubes(mesh) before drawing it');
    }
    const texture = getInstanceLights(/** @type {any} */ (object))?.texture ?? NO_INSTANCE_LIGHTS;
    const sampler = uniforms[INSTANCE_LIGHTS_UNIFORM];
    if (sampler.value !== texture) {
      sampler.value = texture;
      this.uniformsNeedUpdate = true;
    }
  } else {
    const bound = findBoundAmbientCube(object) ?? state.fallback;
    if (state.declarations === 'block') {
      this.uniformsGroups = /** @type {any} */ (bound.groups);
    } else {
      // The entity's own vectors (no copy); three uploads them with the flag even when the program is unchanged.
      uniforms.leafcubeCube.value = bound.faces;
      uniforms.leafcubeLightInfo.value = bound.lightInfo;
      uniforms.leafcubeLights.value = bound.lights;
      this.uniformsNeedUpdate = true;
    }
  }
  if (state.previousRender !== null) state.previousRender.call(this, renderer, scene, camera, geometry, object, group);
}

/**
 * clone() of a patched user material: three's clone (which copies uniforms and defines), patched again alike.
 * @this {import('three').ShaderMaterial}
 * @returns {import('three').ShaderMaterial}
 */
function cloneLeafcubeShader() {
  const state = /** @type {ShaderState} */ (SHADERS.get(this));
  const Ctor = /** @type {any} */ (this.constructor);
  const copy = new Ctor().copy(this);
  copy.onBeforeRender = state.previousRender ?? Object.getPrototypeOf(copy).onBeforeRender;
  const fallbackCube = state.fallback.get(new Float32Array(18));
  return patchLeafcubeShader(copy, { declarations: state.declarations, instanced: state.instanced, fallbackCube });
}

/**
 * Makes a user's ShaderMaterial or RawShaderMaterial (shared by any number of meshes) draw each mesh with the
 * lighting of its entity: the values bound with `AmbientCubeEntity` / `bindAmbientCube` to the mesh or its nearest
 * bound ancestor, else the fallback cube (see the module description). Its shaders include the leafcube chunks.
 * Sets `defines` (LEAFCUBE_PLAIN_UNIFORMS or LEAFCUBE_INSTANCED as chosen), the uniforms it needs, `onBeforeRender`
 * (the material's own runs after) and `clone` (a clone stays patched). Patching again only changes the fallback cube.
 * @template {import('three').ShaderMaterial} M
 * @param {M} material a ShaderMaterial, or a RawShaderMaterial with glslVersion THREE.GLSL3
 * @param {{ declarations?: 'block' | 'uniforms', instanced?: boolean, fallbackCube?: ArrayLike<number> }} [options]
 *   `declarations`: 'block' (default, std140) or 'uniforms' (plain); `instanced`: the material draws InstancedMeshes
 *   (per-instance attributes and lights texture; `declarations` unused); `fallbackCube`: 18 linear values (Source
 *   face order) for meshes with no binding (default zeros)
 * @returns {M} material
 * @throws {TypeError} "LeafcubeShader: ..." for another kind of material or option
 * @example
 * const material = patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader, fragmentShader }));
 * for (const model of crowd) new AmbientCubeEntity(model.clone()).update(sidecar); // clones share `material`
 */
export function patchLeafcubeShader(material, options = {}) {
  /** @type {any} */
  const m = material;
  if (m === null || typeof m !== 'object' || m.isShaderMaterial !== true) {
    throw new TypeError(`${PREFIX}patchLeafcubeShader needs a ShaderMaterial or RawShaderMaterial, got ${m?.type ?? typeof m}`);
  }
  checkThreeRevision();
  const existing = SHADERS.get(m);
  if (existing !== undefined) {
    if (options.fallbackCube !== undefined) existing.fallback.set(options.fallbackCube);
    return material;
  }
  const declarations = options.declarations ?? 'block';
  if (declarations !== 'block' && declarations !== 'uniforms') {
    throw new TypeError(`${PREFIX}declarations must be 'block' or 'uniforms', got ${JSON.stringify(declarations)}`);
  }
  if (m.isRawShaderMaterial === true && m.glslVersion !== GLSL3) {
    throw new TypeError(`${PREFIX}a RawShaderMaterial needs glslVersion: THREE.GLSL3 for the leafcube chunks ` +
      `(GLSL ES 3.00), it has ${JSON.stringify(m.glslVersion)}`);
  }
  const instanced = options.instanced === true;
  const proto = Object.getPrototypeOf(m);
  /** @type {ShaderState} */
  const state = {
    declarations,
    instanced,
    fallback: new AmbientCubeUniforms(options.fallbackCube),
    previousRender: m.onBeforeRender !== proto.onBeforeRender ? m.onBeforeRender : null,
  };
  SHADERS.set(m, state);
  m.defines = { ...m.defines };
  delete m.defines[LEAFCUBE_PLAIN_UNIFORMS_DEFINE];
  delete m.defines[LEAFCUBE_INSTANCED_DEFINE];
  if (instanced) {
    m.defines[LEAFCUBE_INSTANCED_DEFINE] = '';
    m.uniforms[INSTANCE_LIGHTS_UNIFORM] = { value: NO_INSTANCE_LIGHTS };
  } else if (declarations === 'uniforms') {
    m.defines[LEAFCUBE_PLAIN_UNIFORMS_DEFINE] = '';
    m.uniforms.leafcubeCube = { value: state.fallback.faces };
    m.uniforms.leafcubeLightInfo = { value: state.fallback.lightInfo };
    m.uniforms.leafcubeLights = { value: state.fallback.lights };
  } else {
    m.uniformsGroups = state.fallback.groups;
  }
  m.onBeforeRender = onBeforeRenderLeafcubeShader;
  m.clone = cloneLeafcubeShader;
  m.needsUpdate = true;
  return material;
}

/**
 * Whether a material was patched with {@link patchLeafcubeShader} (or cloned from one).
 * @param {import('three').Material} material
 * @returns {boolean}
 */
export function isLeafcubeShader(material) {
  return SHADERS.has(material);
}

/**
 * The cube that meshes with no binding get from a patched user material.
 * @param {import('three').Material} material
 * @returns {AmbientCubeUniforms}
 */
export function getLeafcubeShaderFallback(material) {
  const state = SHADERS.get(material);
  if (state === undefined) throw new Error(`${PREFIX}the material is not patched (patchLeafcubeShader)`);
  return state.fallback;
}
