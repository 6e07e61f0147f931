/**
 * three.js built-in materials lit by a Source leaf ambient cube and up to four local lights, as the engine lights
 * models.
 *
 * {@link patchAmbientCubeMaterial} rewrites a MeshLambertMaterial, MeshPhongMaterial, MeshToonMaterial,
 * MeshStandardMaterial or MeshPhysicalMaterial so that its indirect diffuse irradiance is the Source evaluation of
 * an ambient cube C (Source face order +X, -X, +Y, -Y, +Z, -Z, linear RGB) plus the entity's local lights:
 *
 *     n = world normal in Source space (three (x, y, z) -> Source (x, -z, y)),  w = n * n
 *     ambient = w.x * C[n.x < 0 ? -X : +X] + w.y * C[n.y < 0 ? -Y : +Y] + w.z * C[n.z < 0 ? -Z : +Z]
 *     local   = sum over the entity's local lights of color * dist * cone * max(0, N.D)   (three/lights.js)
 *
 * The local lights come from a leafcube 1.1 LightingResult (`sidecar.computeLighting`): point, spot, sun
 * (directional) and surface lights, each with its distance and cone terms evaluated per pixel at the fragment's
 * world position, distances in Source units. A surface light's cone term is its emitter cosine `-D . direction`
 * where that is > 0.01 and 0 elsewhere (`FORMAT.constants.surfaceEmitterMin`, the engine's cut for a face seen
 * edge-on: a threshold, not its cone parameters' ramp). They are diffuse (Lambert) light added to the cube's
 * irradiance, as the spec ("Lighting at a point", pipeline/leafcube/sidecar/__init__.py) specifies: no specular
 * highlight. With `localLightSpecular: true` they go through three's direct-light BRDF instead (`RE_Direct`, light
 * colour PI x color x dist x cone, view space): Phong, Standard and Physical then show highlights, as the engine's
 * phong-lit models get from their local lights. With no local light (count 0, a 1.0 sidecar) the result is the cube
 * alone, bit for bit as before.
 *
 * The value replaces three's AmbientLight, HemisphereLight, LightProbe and light-probe-grid terms; three's direct
 * lights (point, spot, directional) still add on top. Lightmaps and environment maps (`envMap`,
 * `scene.environment`) still add too. The sum is multiplied by PI before three's Lambert BRDF divides by PI, so a
 * Lambert surface shows `albedo x (ambient + local)`, as in Source. MeshStandardMaterial keeps its energy split:
 * the term feeds only the diffuse lobe, scaled by (1 - specular albedo), a few /255 darker than Lambert at
 * roughness 1, metalness 0 (nothing at metalness 1).
 *
 * Where the lighting comes from, per draw:
 * - a Mesh (or SkinnedMesh): the {@link AmbientCubeUniforms} bound with {@link bindAmbientCube} to the mesh or its
 *   nearest bound ancestor (an {@link AmbientCubeEntity} binds its root), else the material's fallback cube. Each
 *   binding is a std140 uniform block (a three UniformsGroup: cube and lights) swapped into
 *   `material.uniformsGroups` in `material.onBeforeRender`, so meshes sharing one material each get their own.
 *   (A plain uniform set per object on a shared material would not be re-uploaded between draws.)
 * - an InstancedMesh: six per-instance vec3 attributes of its geometry for the cube ({@link setupInstanceCubes},
 *   {@link setInstanceCube}; drawing an InstancedMesh without them throws) and, optionally, an
 *   {@link InstanceLights} data texture for the local lights ({@link setupInstanceLights},
 *   {@link setInstanceLighting}), read with texelFetch at gl_InstanceID. The texture is a material uniform swapped
 *   per draw; when it changes between two draws the patch unbinds the program so that three uploads it.
 *
 * Colours are linear floats copied straight into the uniform block, attributes or texture (never through `Color`,
 * whose setters may convert from sRGB). The renderer then applies its tone mapping (`NoToneMapping` keeps them)
 * and encodes to `renderer.outputColorSpace` (sRGB by default: a linear 0.5 is written as 188/255).
 *
 * The patch is checked against three's shader source when applied and again when the program is compiled: a
 * three.js release without the chunks it relies on makes it throw ("AmbientCubeMaterial: ...") instead of
 * rendering unlit. `material.clone()` of a patched material returns a patched material (three's own clone would
 * drop `onBeforeCompile`). `Object3D.clone()` shares materials, so cloned meshes keep the patch; they get their
 * lighting once they (or an ancestor) are bound, e.g. `new AmbientCubeEntity(group.clone())`.
 *
 * @module leafcube-client/three/material
 */

import {
  DataTexture,
  FloatType,
  InstancedBufferAttribute,
  NearestFilter,
  REVISION,
  RGBAFormat,
  ShaderChunk,
  ShaderLib,
  Uniform,
  UniformsGroup,
  Vector4,
} from 'three';

import {
  AMBIENT_CUBE_BLOCK_NAME,
  INSTANCE_CUBE_ATTRIBUTES,
  INSTANCE_LIGHTS_UNIFORM,
  LEAFCUBE_DECLARATIONS,
  LEAFCUBE_FUNCTIONS,
  LEAFCUBE_VERTEX_COPY,
  LEAFCUBE_VERTEX_DECLARATIONS,
} from './glsl.js';
import { MAX_LOCAL_LIGHTS, PACKED_LIGHTS_FLOATS, PACKED_LIGHTS_VEC4S, packLocalLights, packLocalLightsAt } from './lights.js';

const PREFIX = 'AmbientCubeMaterial: ';

export { AMBIENT_CUBE_BLOCK_NAME, INSTANCE_CUBE_ATTRIBUTES, INSTANCE_LIGHTS_UNIFORM } from './glsl.js';

/** Instances per texture row of an {@link InstanceLights} texture (each takes 21 RGBA32F texels). */
export const INSTANCE_LIGHTS_PER_ROW = 64;

/** The program cache key part of the patch; bump when the injected GLSL changes. */
const CACHE_KEY = 'leafcube-ambient-cube/4';

/** What the patch looks for in three's shaders, and where. */
const FRAGMENT_COMMON = '#include <common>';
const FRAGMENT_ANCHOR = '#include <lights_fragment_maps>';
/** The local lights need the fragment's position: lights_fragment_begin's view-space geometryPosition. */
const FRAGMENT_LIGHTS_BEGIN = '#include <lights_fragment_begin>';
const POSITION_DECLARATION = 'vec3 geometryPosition = - vViewPosition;';
const VERTEX_COMMON = '#include <common>';
const VERTEX_ANCHOR = '#include <begin_vertex>';
/** lights_fragment_begin must declare the irradiance the patch overwrites. */
const IRRADIANCE_DECLARATION = 'vec3 irradiance = getAmbientLightIrradiance( ambientLightColor );';

const SHADER_LIB_OF = /** @type {const} */ ([
  ['isMeshPhysicalMaterial', 'physical'],
  ['isMeshStandardMaterial', 'standard'],
  ['isMeshLambertMaterial', 'lambert'],
  ['isMeshPhongMaterial', 'phong'],
  ['isMeshToonMaterial', 'toon'],
]);

/** The fragment declarations and functions, as users' shaders include them (three/glsl.js). */
const FRAGMENT_DECLARATIONS = `${LEAFCUBE_DECLARATIONS}${LEAFCUBE_FUNCTIONS}`;

const FRAGMENT_IRRADIANCE = /* glsl */ `
#if defined( RE_IndirectDiffuse )
	// leafcube: the cube and the local lights replace the ambient, hemisphere and light-probe irradiance
	// (x PI: three's BRDF divides by PI). World space: v * viewMatrix is the inverse (rigid) view transform.
	vec3 leafcubeNormal = normalize( ( vec4( geometryNormal, 0.0 ) * viewMatrix ).xyz );
	vec3 leafcubePosition = ( vec4( geometryPosition - viewMatrix[ 3 ].xyz, 0.0 ) * viewMatrix ).xyz;
#ifdef LEAFCUBE_LOCAL_SPECULAR
	// localLightSpecular: the cube alone here; the local lights go through three's direct-light BRDF (RE_Direct:
	// its diffuse and specular; light colour x PI as for the irradiance), in view space.
	irradiance = PI * leafcubeAmbientCube( leafcubeNormal );
#if defined( STANDARD ) && ! ( NUM_SUN_LIGHTS > 0 || NUM_DIR_LIGHTS > 0 || NUM_POINT_LIGHTS > 0 || NUM_SPOT_LIGHTS > 0 )
	// three sets the direct lights' multi-scattering compensation (lights_fragment_begin) only when the scene has
	// direct lights: without it the local lights' specular would be 0. The same formula.
	material.multiScatteringCompensation = 1.0 + material.specularColorBlended * ( 1.0 / ( material.dfg.x + material.dfg.y ) - 1.0 );
#endif
#if defined( RE_Direct )
	for ( int leafcubeI = 0; leafcubeI < ${MAX_LOCAL_LIGHTS}; leafcubeI ++ ) {
		vec3 leafcubeD;
		vec3 leafcubeColor;
		float leafcubeWeight;
		if ( ! leafcubeLocalLight( leafcubeI, leafcubePosition, leafcubeD, leafcubeColor, leafcubeWeight ) ) break;
		IncidentLight leafcubeLight;
		leafcubeLight.direction = normalize( ( viewMatrix * vec4( leafcubeD, 0.0 ) ).xyz );
		leafcubeLight.color = PI * leafcubeColor * leafcubeWeight;
		leafcubeLight.visible = true;
		RE_Direct( leafcubeLight, geometryPosition, geometryNormal, geometryViewDir, geometryClearcoatNormal, material, reflectedLight );
	}
#endif
#else
	irradiance = PI * leafcubeLighting( leafcubePosition, leafcubeNormal );
#endif
#endif
`;

/**
 * irradiance: 'vertexColor', inserted before FRAGMENT_IRRADIANCE's last #endif (inside RE_IndirectDiffuse): the baked
 * light of the vertex colours (linear, interpolated per vertex as the engine's per-vertex lighting) adds to the bound
 * lighting (a baked prop's: its styled lights alone). Only then: the default program's text stays as it was.
 */
const FRAGMENT_VERTEX_IRRADIANCE = /* glsl */ `
	irradiance += PI * vLeafcubeVertexIrradiance;
`;
const FRAGMENT_IRRADIANCE_VERTEX_COLOR = FRAGMENT_IRRADIANCE.replace(/#endif\n$/, `${FRAGMENT_VERTEX_IRRADIANCE}#endif\n`);

/** irradiance: 'vertexColor': the vertex stage reads the geometry's `color` attribute as irradiance. */
const VERTEX_IRRADIANCE_DECLARATIONS = /* glsl */ `
#define LEAFCUBE_VERTEX_IRRADIANCE
#if ! defined( USE_COLOR ) && ! defined( USE_COLOR_ALPHA )
in vec3 color; // three declares it itself when it uses vertex or instance colours
#endif
out vec3 vLeafcubeVertexIrradiance;
`;
const VERTEX_IRRADIANCE_COPY = /* glsl */ `
	vLeafcubeVertexIrradiance = color.rgb;
`;
const FRAGMENT_IRRADIANCE_DECLARATIONS = /* glsl */ `
#define LEAFCUBE_VERTEX_IRRADIANCE
in vec3 vLeafcubeVertexIrradiance;
`;

/** The values of the patch's `irradiance` option. */
const IRRADIANCE_MODES = Object.freeze(['cube', 'vertexColor']);

/**
 * @param {string} source
 * @param {string} anchor
 * @param {string} where
 */
function requireAnchor(source, anchor, where) {
  if (typeof source !== 'string' || !source.includes(anchor)) {
    throw new Error(`${PREFIX}${where} has no "${anchor}": this three.js release is not supported by the patch`);
  }
}

/**
 * The oldest three.js release the per-entity path is right on: r160-r186 remember a uniform block's binding per
 * program (a block swapped per draw on a shared material draws another entity's cube) and cannot build a Uniform
 * of a Vector4 array. The package's peer range (^0.187.0) starts here.
 */
export const MIN_THREE_REVISION = 187;

/**
 * Refuses a three.js release older than {@link MIN_THREE_REVISION} (it would draw wrong cubes, not fail).
 * @param {string | number} [revision] three's REVISION (default: the three.js this module imported)
 * @throws {Error} "AmbientCubeMaterial: three r186 is older than r187, ..."
 */
export function checkThreeRevision(revision = REVISION) {
  const r = Number.parseInt(String(revision), 10);
  if (!(r >= MIN_THREE_REVISION)) {
    throw new Error(`${PREFIX}three r${revision} is older than r${MIN_THREE_REVISION}, the oldest release whose ` +
      'uniform blocks can be swapped per draw on a shared material (peer range ^0.187.0)');
  }
}

/**
 * Checks that three's shader chunks still hold what the patch relies on (a few string searches, at every patch).
 * @param {string} lib a ShaderLib key
 */
function checkShaderLib(lib) {
  checkThreeRevision();
  const shader = ShaderLib[lib];
  if (shader === undefined) throw new Error(`${PREFIX}three.js has no ShaderLib.${lib}`);
  requireAnchor(shader.fragmentShader, FRAGMENT_COMMON, `ShaderLib.${lib} fragment shader`);
  requireAnchor(shader.fragmentShader, FRAGMENT_ANCHOR, `ShaderLib.${lib} fragment shader`);
  requireAnchor(shader.fragmentShader, FRAGMENT_LIGHTS_BEGIN, `ShaderLib.${lib} fragment shader`);
  requireAnchor(shader.vertexShader, VERTEX_COMMON, `ShaderLib.${lib} vertex shader`);
  requireAnchor(shader.vertexShader, VERTEX_ANCHOR, `ShaderLib.${lib} vertex shader`);
  requireAnchor(ShaderChunk.lights_fragment_begin, IRRADIANCE_DECLARATION, 'ShaderChunk.lights_fragment_begin');
  requireAnchor(ShaderChunk.lights_fragment_begin, POSITION_DECLARATION, 'ShaderChunk.lights_fragment_begin');
}

/** Scratch for packing lights into Vector4s (module level: no allocation per call). */
const _packed = new Float32Array(PACKED_LIGHTS_FLOATS);

/**
 * One entity's lighting as a std140 uniform block (a three UniformsGroup named {@link AMBIENT_CUBE_BLOCK_NAME})
 * that a patched material binds per draw: the ambient cube (linear floats, Source face order) and up to four local
 * lights. Changing them allocates nothing; three uploads a group at most once per frame, and only the values that
 * changed.
 *
 * Block layout (std140, 432 bytes): `vec4 leafcubeCube[6]` (bytes 0-95), `vec4 leafcubeLightInfo` (96-111: count,
 * scale, 0, 0), `vec4 leafcubeLights[20]` (112-431: five per light, see three/lights.js).
 *
 * @example
 * const u = new AmbientCubeUniforms(cube);
 * u.setLights(sidecar.computeLighting(x, y, z, result), SOURCE_UNITS_PER_METRE);
 * bindAmbientCube(mesh, u);
 */
export class AmbientCubeUniforms {
  /**
   * @param {ArrayLike<number>} [cube] 18 values, Source faces +X, -X, +Y, -Y, +Z, -Z, each r, g, b (default zeros)
   */
  constructor(cube) {
    /** @type {Vector4[]} the six faces as the block's vec4 array (w unused) */
    this.faces = [new Vector4(), new Vector4(), new Vector4(), new Vector4(), new Vector4(), new Vector4()];
    /** `leafcubeLightInfo`: local light count, scale (Source units per scene unit), 0, 0. */
    this.lightInfo = new Vector4(0, 1, 0, 0);
    /** @type {Vector4[]} `leafcubeLights`: five vec4 per local light (zeros when unused) */
    this.lights = Array.from({ length: 5 * MAX_LOCAL_LIGHTS }, () => new Vector4());
    /** The three UniformsGroup (one GPU buffer per renderer). */
    this.group = new UniformsGroup();
    this.group.setName(AMBIENT_CUBE_BLOCK_NAME);
    this.group.add(new Uniform(this.faces));
    this.group.add(new Uniform(this.lightInfo));
    this.group.add(new Uniform(this.lights));
    /** `[this.group]`, swapped into `material.uniformsGroups` per draw. @type {readonly UniformsGroup[]} */
    this.groups = Object.freeze([this.group]);
    if (cube !== undefined) this.set(cube);
  }

  /** The number of local lights set (0..4). */
  get lightCount() {
    return this.lightInfo.x;
  }

  /**
   * Sets the local lights from a LightingResult (its `count` lights; Source space, converted here to three.js world
   * space in scene units). The cube is not touched: set it from `result.cube` with {@link AmbientCubeUniforms#set}.
   * No allocation.
   * @param {import('./lights.js').LightingResultLike} result
   * @param {number} [scale] Source units per scene unit (default: the scale of the last call, initially 1)
   * @returns {this}
   */
  setLights(result, scale = this.lightInfo.y) {
    _packed[1] = scale;
    const p = packLocalLightsAt(result, _packed, 0);
    this.lightInfo.set(p[0], scale, 0, 0);
    const lights = this.lights;
    for (let v = 0; v < lights.length; v++) {
      const o = 4 + 4 * v;
      lights[v].set(p[o], p[o + 1], p[o + 2], p[o + 3]);
    }
    return this;
  }

  /**
   * Removes the local lights (count 0: the cube alone, exactly as without lights).
   * @returns {this}
   */
  clearLights() {
    this.lightInfo.x = 0;
    return this;
  }

  /**
   * Copies the packed lights (header and 20 vec4, as the block holds them) into `out`.
   * @template {Float32Array | Float64Array | number[]} T
   * @param {T} out receives 84 values
   * @param {number} [offset=0]
   * @returns {T} out
   */
  getLights(out, offset = 0) {
    this.lightInfo.toArray(out, offset);
    for (let v = 0; v < this.lights.length; v++) this.lights[v].toArray(out, offset + 4 + 4 * v);
    return out;
  }

  /**
   * Sets the cube (copies; no allocation).
   * @param {ArrayLike<number>} cube 18 linear values in Source face order (as `sampleAmbientCube` writes them)
   * @param {number} [offset=0] index of the first value
   * @returns {this}
   */
  set(cube, offset = 0) {
    if (!(Number.isInteger(offset) && offset >= 0 && offset + 18 <= cube.length)) {
      throw new RangeError(`AmbientCubeUniforms: the cube needs 18 values from offset ${offset}, it holds ${cube.length}`);
    }
    const faces = this.faces;
    for (let f = 0; f < 6; f++) {
      const i = offset + 3 * f;
      faces[f].set(cube[i], cube[i + 1], cube[i + 2], 0);
    }
    return this;
  }

  /**
   * Sets one face (Source face index 0..5: +X, -X, +Y, -Y, +Z, -Z).
   * @param {number} face
   * @param {number} r linear
   * @param {number} g linear
   * @param {number} b linear
   * @returns {this}
   */
  setFace(face, r, g, b) {
    if (!(Number.isInteger(face) && face >= 0 && face < 6)) {
      throw new RangeError(`AmbientCubeUniforms: face ${face} is not in [0, 6)`);
    }
    this.faces[face].set(r, g, b, 0);
    return this;
  }

  /**
   * Copies the cube into `out` (18 values, Source face order).
   * @template {Float32Array | Float64Array | number[]} T
   * @param {T} out
   * @param {number} [offset=0]
   * @returns {T} out
   */
  get(out, offset = 0) {
    const faces = this.faces;
    for (let f = 0; f < 6; f++) {
      const i = offset + 3 * f;
      out[i] = faces[f].x;
      out[i + 1] = faces[f].y;
      out[i + 2] = faces[f].z;
    }
    return out;
  }

  /** Frees the GPU buffer of every renderer that drew with it. */
  dispose() {
    this.group.dispose();
  }
}

/**
 * @typedef {object} PatchState
 * @property {AmbientCubeUniforms} fallback the cube of meshes with no binding
 * @property {((shader: any, renderer: any) => void) | null} previousCompile the material's own onBeforeCompile
 * @property {string} previousKey the material's own program cache key part
 * @property {((...args: any[]) => void) | null} previousRender the material's own onBeforeRender
 * @property {boolean} specular localLightSpecular: the local lights go through three's direct-light BRDF
 * @property {'cube' | 'vertexColor'} irradiance 'vertexColor': the `color` attribute adds to the irradiance
 * @property {{ value: import('three').Texture }} instanceLights the sampler uniform of instanced draws: the drawn
 *   InstancedMesh's lights texture (set per draw), else a 1x1 texture that means no lights
 */

/** @type {WeakMap<import('three').Material, PatchState>} */
const PATCHED = new WeakMap();
/** @type {WeakMap<import('three').Object3D, AmbientCubeUniforms>} */
const BINDINGS = new WeakMap();
/** @type {readonly UniformsGroup[]} */
const NO_GROUPS = Object.freeze([]);
/** @type {WeakMap<import('three').BufferGeometry, InstanceLights>} */
const INSTANCE_LIGHTS = new WeakMap();
/** The lights texture of InstancedMeshes without per-instance lights: 1 texel wide, so no instance has lights. */
const NO_INSTANCE_LIGHTS = new DataTexture(new Float32Array(4), 1, 1, RGBAFormat, FloatType);
NO_INSTANCE_LIGHTS.needsUpdate = true;

/**
 * The patched materials' onBeforeCompile.
 * @this {import('three').Material}
 * @param {{ vertexShader: string, fragmentShader: string }} shader
 * @param {import('three').WebGLRenderer} renderer
 */
function onBeforeCompileAmbientCube(shader, renderer) {
  const state = PATCHED.get(this);
  if (state?.previousCompile) state.previousCompile.call(this, shader, renderer);
  requireAnchor(shader.fragmentShader, FRAGMENT_COMMON, 'the fragment shader');
  requireAnchor(shader.fragmentShader, FRAGMENT_ANCHOR, 'the fragment shader');
  requireAnchor(shader.fragmentShader, FRAGMENT_LIGHTS_BEGIN, 'the fragment shader');
  requireAnchor(shader.vertexShader, VERTEX_COMMON, 'the vertex shader');
  requireAnchor(shader.vertexShader, VERTEX_ANCHOR, 'the vertex shader');
  // three defines USE_INSTANCING in the vertex shader only; the program parameters say it for both stages.
  const instanced = /** @type {any} */ (shader).instancing === true ? '#define LEAFCUBE_INSTANCED\n' : '';
  const specular = state?.specular === true ? '#define LEAFCUBE_LOCAL_SPECULAR\n' : '';
  const vertexIrradiance = state?.irradiance === 'vertexColor';
  if (vertexIrradiance && /** @type {any} */ (this).vertexColors === true) {
    // three would also multiply the albedo by the colour (its USE_COLOR), and declare the attribute a second time.
    throw new Error(`${PREFIX}irradiance 'vertexColor' reads the color attribute as light: set the material's ` +
      'vertexColors to false (found true)');
  }
  if (instanced !== '' && state !== undefined) {
    /** @type {any} */ (shader).uniforms ??= {};
    /** @type {any} */ (shader).uniforms[INSTANCE_LIGHTS_UNIFORM] = state.instanceLights;
  }
  shader.fragmentShader = shader.fragmentShader
    .replace(FRAGMENT_COMMON, `${FRAGMENT_COMMON}\n${instanced}${specular}${FRAGMENT_DECLARATIONS}` +
      (vertexIrradiance ? FRAGMENT_IRRADIANCE_DECLARATIONS : ''))
    .replace(FRAGMENT_ANCHOR, `${vertexIrradiance ? FRAGMENT_IRRADIANCE_VERTEX_COLOR : FRAGMENT_IRRADIANCE}\n${FRAGMENT_ANCHOR}`);
  shader.vertexShader = shader.vertexShader
    .replace(VERTEX_COMMON, `${VERTEX_COMMON}\n${instanced}${LEAFCUBE_VERTEX_DECLARATIONS}` +
      (vertexIrradiance ? VERTEX_IRRADIANCE_DECLARATIONS : ''))
    .replace(VERTEX_ANCHOR, `${VERTEX_ANCHOR}\n${LEAFCUBE_VERTEX_COPY}${vertexIrradiance ? VERTEX_IRRADIANCE_COPY : ''}`);
}

/**
 * The patched materials' onBeforeRender: binds the drawn object's cube. Allocates nothing.
 * @this {import('three').Material}
 * @param {import('three').WebGLRenderer} renderer
 * @param {import('three').Scene} scene
 * @param {import('three').Camera} camera
 * @param {import('three').BufferGeometry} geometry
 * @param {import('three').Object3D} object
 * @param {any} group
 */
function onBeforeRenderAmbientCube(renderer, scene, camera, geometry, object, group) {
  const state = /** @type {PatchState} */ (PATCHED.get(this));
  if (/** @type {any} */ (object).isInstancedMesh === true) {
    if (geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]) === undefined) {
      throw new Error(`${PREFIX}InstancedMesh "${object.name}" has no per-instance cube attributes: ` +
        'call setupInstanceCubes(mesh) before drawing it');
    }
    /** @type {any} */ (this).uniformsGroups = NO_GROUPS;
    const texture = INSTANCE_LIGHTS.get(geometry)?.texture ?? NO_INSTANCE_LIGHTS;
    if (state.instanceLights.value !== texture) {
      state.instanceLights.value = texture;
      // A sampler is a plain material uniform: three uploads those only when the program or the material changes
      // between draws, so two InstancedMeshes drawn one after the other with this material would share the first
      // one's texture. Unbinding the program makes three see a program change and upload the material's uniforms.
      /** @type {any} */ (renderer)?.state?.useProgram(null);
    }
  } else {
    /** @type {any} */ (this).uniformsGroups = (findBoundAmbientCube(object) ?? state.fallback).groups;
  }
  if (state.previousRender !== null) state.previousRender.call(this, renderer, scene, camera, geometry, object, group);
}

/**
 * The patched materials' customProgramCacheKey.
 * @this {import('three').Material}
 * @returns {string}
 */
function programCacheKeyAmbientCube() {
  const state = PATCHED.get(this);
  let key = state?.specular === true ? `${CACHE_KEY}+specular` : CACHE_KEY;
  if (state?.irradiance === 'vertexColor') key += '+vertexColor';
  return state && state.previousKey ? `${key}|${state.previousKey}` : key;
}

/**
 * The patched materials' clone(): three's clone, patched again with the same fallback cube.
 * @this {import('three').Material}
 * @returns {import('three').Material}
 */
function cloneAmbientCube() {
  const state = /** @type {PatchState} */ (PATCHED.get(this));
  const Ctor = /** @type {any} */ (this.constructor);
  const copy = new Ctor().copy(this);
  const cube = new Float32Array(18);
  state.fallback.get(cube);
  return patchAmbientCubeMaterialWith(copy, cube, state.previousCompile, state.previousKey, state.previousRender, state.specular,
    state.irradiance);
}

/**
 * @param {import('three').Material} material
 * @param {ArrayLike<number> | undefined} fallbackCube
 * @param {PatchState['previousCompile']} previousCompile
 * @param {string} previousKey
 * @param {PatchState['previousRender']} previousRender
 * @param {boolean} specular
 * @param {'cube' | 'vertexColor'} irradiance
 */
function patchAmbientCubeMaterialWith(material, fallbackCube, previousCompile, previousKey, previousRender, specular, irradiance) {
  /** @type {any} */
  const m = material;
  const lib = SHADER_LIB_OF.find(([flag]) => m[flag] === true);
  if (lib === undefined) {
    throw new TypeError(`${PREFIX}${m?.type ?? typeof m} is not a lit built-in material ` +
      '(MeshLambertMaterial, MeshPhongMaterial, MeshToonMaterial, MeshStandardMaterial, MeshPhysicalMaterial)');
  }
  checkShaderLib(lib[1]);
  /** @type {PatchState} */
  const state = {
    fallback: new AmbientCubeUniforms(fallbackCube),
    previousCompile,
    previousKey,
    previousRender,
    specular,
    irradiance,
    instanceLights: { value: NO_INSTANCE_LIGHTS },
  };
  PATCHED.set(m, state);
  m.onBeforeCompile = onBeforeCompileAmbientCube;
  m.customProgramCacheKey = programCacheKeyAmbientCube;
  m.onBeforeRender = onBeforeRenderAmbientCube;
  m.clone = cloneAmbientCube;
  m.uniformsGroups = state.fallback.groups;
  m.needsUpdate = true;
  return m;
}

/**
 * Patches a built-in lit material in place so that its ambient term is a Source leaf ambient cube (see the module
 * description). A material's own onBeforeCompile / customProgramCacheKey / onBeforeRender set before patching are
 * kept and run first (onBeforeRender after). Patching a patched material only changes its fallback cube and, when
 * given, localLightSpecular.
 * @template {import('three').Material} M
 * @param {M} material MeshLambertMaterial, MeshPhongMaterial, MeshToonMaterial, MeshStandardMaterial or
 *   MeshPhysicalMaterial
 * @param {{ fallbackCube?: ArrayLike<number>, localLightSpecular?: boolean, irradiance?: 'cube' | 'vertexColor' }} [options]
 *   `fallbackCube`: 18 linear values (Source face order) for meshes drawn with no binding (default zeros: black ambient);
 *   `localLightSpecular` (default false): the four local lights go through three's direct-light BRDF instead of the
 *   irradiance, so Phong, Standard and Physical show their highlights (diffuse then as three's own lights: Standard
 *   times 1 - F); Lambert and Toon look the same either way; `irradiance` (default 'cube'): 'vertexColor' adds the
 *   geometry's `color` attribute (linear RGB irradiance, interpolated per vertex) to the irradiance, as the engine
 *   lights a prop VRAD baked: its baked vertex light plus the bound lighting, which for such a prop is
 *   `StaticPropLighting#bakedLighting(i)` (its styled lights: the cube zero but for folded styled lights); the
 *   material's `vertexColors` must stay false (the colour is light, not albedo; compiling throws otherwise)
 * @returns {M} material
 * @throws {TypeError} "AmbientCubeMaterial: ..." for another kind of material or an unknown `irradiance`
 * @throws {Error} "AmbientCubeMaterial: ..." when three's shader source lacks what the patch needs
 * @example
 * const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
 * const entity = new AmbientCubeEntity(mesh, { scale: SOURCE_UNITS_PER_METRE });
 * entity.update(sidecar); // when the mesh moves
 */
export function patchAmbientCubeMaterial(material, options = {}) {
  const irradiance = options.irradiance;
  if (irradiance !== undefined && !IRRADIANCE_MODES.includes(irradiance)) {
    throw new TypeError(`${PREFIX}irradiance must be one of ${IRRADIANCE_MODES.map((m) => `'${m}'`).join(', ')}, ` +
      `got ${JSON.stringify(irradiance)}`);
  }
  const existing = PATCHED.get(material);
  if (existing !== undefined) {
    if (irradiance !== undefined && irradiance !== existing.irradiance) {
      existing.irradiance = irradiance;
      material.needsUpdate = true;
    }
    if (options.fallbackCube !== undefined) existing.fallback.set(options.fallbackCube);
    if (options.localLightSpecular !== undefined && (options.localLightSpecular === true) !== existing.specular) {
      existing.specular = options.localLightSpecular === true;
      material.needsUpdate = true;
    }
    return material;
  }
  /** @type {any} */
  const m = material;
  const proto = Object.getPrototypeOf(m ?? {});
  const ownCompile = m && m.onBeforeCompile !== proto?.onBeforeCompile ? m.onBeforeCompile : null;
  const ownKey = ownCompile !== null || (m && m.customProgramCacheKey !== proto?.customProgramCacheKey)
    ? String(m.customProgramCacheKey())
    : '';
  const ownRender = m && m.onBeforeRender !== proto?.onBeforeRender ? m.onBeforeRender : null;
  return /** @type {M} */ (patchAmbientCubeMaterialWith(m, options.fallbackCube, ownCompile, ownKey, ownRender,
    options.localLightSpecular === true, irradiance ?? 'cube'));
}

/**
 * Whether a material was patched by {@link patchAmbientCubeMaterial} (or cloned from one).
 * @param {import('three').Material} material
 * @returns {boolean}
 */
export function isAmbientCubeMaterial(material) {
  return PATCHED.has(material);
}

/**
 * The cube that meshes with no binding get from a patched material.
 * @param {import('three').Material} material a patched material
 * @returns {AmbientCubeUniforms}
 */
export function getFallbackAmbientCube(material) {
  const state = PATCHED.get(material);
  if (state === undefined) throw new Error(`${PREFIX}the material is not patched (patchAmbientCubeMaterial)`);
  return state.fallback;
}

/**
 * Binds a cube to an Object3D: every patched mesh at or below it (down to the next bound descendant) is drawn with
 * it. Stored in a WeakMap (not userData, which three clones through JSON); clones of the object are not bound.
 * @param {import('three').Object3D} object
 * @param {AmbientCubeUniforms | null} uniforms null unbinds
 */
export function bindAmbientCube(object, uniforms) {
  if (object === null || typeof object !== 'object' || /** @type {any} */ (object).isObject3D !== true) {
    throw new TypeError(`${PREFIX}bindAmbientCube needs an Object3D`);
  }
  if (uniforms === null) {
    BINDINGS.delete(object);
  } else if (uniforms instanceof AmbientCubeUniforms) {
    BINDINGS.set(object, uniforms);
  } else {
    throw new TypeError(`${PREFIX}bindAmbientCube needs AmbientCubeUniforms or null`);
  }
}

/**
 * The cube an object is drawn with: the binding of the object itself or of its nearest bound ancestor, if any (what
 * a patched material, or a user's shader bound with patchLeafcubeShader, reads per draw). Allocates nothing.
 * @param {import('three').Object3D} object
 * @returns {AmbientCubeUniforms | undefined}
 */
export function findBoundAmbientCube(object) {
  for (let o = /** @type {import('three').Object3D | null} */ (object); o !== null; o = o.parent) {
    const bound = BINDINGS.get(o);
    if (bound !== undefined) return bound;
  }
  return undefined;
}

/**
 * The cube bound to an object itself (not its ancestors), if any.
 * @param {import('three').Object3D} object
 * @returns {AmbientCubeUniforms | undefined}
 */
export function getBoundAmbientCube(object) {
  return BINDINGS.get(object);
}

/**
 * Adds the six per-instance cube attributes ({@link INSTANCE_CUBE_ATTRIBUTES}, zeros) to an InstancedMesh's
 * geometry, sized for `mesh.count` instances (once; an existing set is kept when large enough). The geometry must
 * not be shared with another InstancedMesh that needs other cubes.
 * @param {import('three').InstancedMesh} mesh
 * @returns {InstancedBufferAttribute[]} the six attributes, Source face order
 */
export function setupInstanceCubes(mesh) {
  if (/** @type {any} */ (mesh)?.isInstancedMesh !== true) {
    throw new TypeError(`${PREFIX}setupInstanceCubes needs an InstancedMesh`);
  }
  const geometry = mesh.geometry;
  const count = /** @type {any} */ (mesh).instanceMatrix.count;
  return INSTANCE_CUBE_ATTRIBUTES.map((name) => {
    const existing = /** @type {any} */ (geometry.getAttribute(name));
    if (existing !== undefined && existing.isInstancedBufferAttribute && existing.count >= count) return existing;
    const attribute = new InstancedBufferAttribute(new Float32Array(3 * count), 3);
    geometry.setAttribute(name, attribute);
    return attribute;
  });
}

/**
 * Sets the cube of one instance of an InstancedMesh (after {@link setupInstanceCubes}); no allocation. Marks the
 * attributes for upload.
 * @param {import('three').InstancedMesh} mesh
 * @param {number} index instance index
 * @param {ArrayLike<number>} cube 18 linear values, Source face order
 * @param {number} [offset=0] index of the cube's first value
 */
export function setInstanceCube(mesh, index, cube, offset = 0) {
  const geometry = mesh.geometry;
  if (!(Number.isInteger(offset) && offset >= 0 && offset + 18 <= cube.length)) {
    throw new RangeError(`${PREFIX}the cube needs 18 values from offset ${offset}, it holds ${cube.length}`);
  }
  for (let f = 0; f < 6; f++) {
    const attribute = /** @type {InstancedBufferAttribute | undefined} */ (
      /** @type {any} */ (geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[f])));
    if (attribute === undefined) throw new Error(`${PREFIX}call setupInstanceCubes(mesh) before setInstanceCube`);
    if (!(Number.isInteger(index) && index >= 0 && index < attribute.count)) {
      throw new RangeError(`${PREFIX}instance ${index} is not in [0, ${attribute.count})`);
    }
    const array = /** @type {Float32Array} */ (attribute.array);
    const i = offset + 3 * f;
    array[3 * index] = cube[i];
    array[3 * index + 1] = cube[i + 1];
    array[3 * index + 2] = cube[i + 2];
    attribute.needsUpdate = true;
  }
}

/**
 * The per-instance local lights of an InstancedMesh: one RGBA32F DataTexture holding, for each instance, the 21
 * texels of {@link module:leafcube-client/three/lights} (header, then five per light), {@link INSTANCE_LIGHTS_PER_ROW}
 * instances a row, read in the fragment shader with `texelFetch` at the instance's `gl_InstanceID`. (Four lights
 * are 20 vec4 per instance: as vertex attributes they would not fit WebGL2's 16, which the mesh's position, normal,
 * uv, instance matrix and six cube faces already use 13 of.) It lives on the mesh's geometry, like the cube
 * attributes. Also records, per instance, the styles its lighting touched and the LightStyles version it was lit
 * at (for {@link module:leafcube-client/three/entity.refreshInstanceCubes}).
 *
 * @example
 * const lights = setupInstanceLights(crowd);
 * setInstanceLighting(crowd, 3, result, SOURCE_UNITS_PER_METRE); // cube attributes + lights of instance 3
 */
export class InstanceLights {
  /**
   * @param {number} count instances
   */
  constructor(count) {
    if (!(Number.isInteger(count) && count >= 1)) throw new RangeError(`InstanceLights: count must be a positive integer, got ${count}`);
    /** Instances. */
    this.count = count;
    /** Instances per texture row. */
    this.perRow = Math.min(count, INSTANCE_LIGHTS_PER_ROW);
    const rows = Math.ceil(count / this.perRow);
    const width = this.perRow * PACKED_LIGHTS_VEC4S;
    /** The texels as floats (4 per texel), rows of `perRow` instances. */
    this.data = new Float32Array(4 * width * rows);
    /** The texture (NearestFilter, no mipmaps). */
    this.texture = new DataTexture(this.data, width, rows, RGBAFormat, FloatType);
    this.texture.magFilter = NearestFilter;
    this.texture.minFilter = NearestFilter;
    this.texture.generateMipmaps = false;
    this.texture.needsUpdate = true;
    /** Per instance: the styles its lighting touched (two words each, as LightingResult.styleMask). */
    this.styleMask = new Uint32Array(2 * count);
    /** Per instance: the LightStyles version its lighting is valid for. */
    this.stylesVersion = new Int32Array(count);
  }

  /**
   * The index in {@link InstanceLights#data} of an instance's first float.
   * @param {number} index
   * @returns {number}
   */
  offsetOf(index) {
    if (!(Number.isInteger(index) && index >= 0 && index < this.count)) {
      throw new RangeError(`InstanceLights: instance ${index} is not in [0, ${this.count})`);
    }
    return PACKED_LIGHTS_FLOATS * index; // rows of perRow instances: instance i starts at texel 21 i
  }

  /**
   * Sets one instance's local lights (and its style mask) from a LightingResult; marks the texture for upload.
   * No allocation.
   * @param {number} index
   * @param {import('./lights.js').LightingResultLike} result
   * @param {number} [scale=1] Source units per scene unit
   * @param {number} [stylesVersion=0] the LightStyles version the result was computed at
   * @returns {this}
   */
  set(index, result, scale = 1, stylesVersion = 0) {
    packLocalLights(result, scale, this.data, this.offsetOf(index));
    this.styleMask[2 * index] = result.styleMask[0];
    this.styleMask[2 * index + 1] = result.styleMask[1];
    this.stylesVersion[index] = stylesVersion;
    this.texture.needsUpdate = true;
    return this;
  }

  /**
   * Removes one instance's local lights (count 0).
   * @param {number} index
   * @returns {this}
   */
  clear(index) {
    this.data[this.offsetOf(index)] = 0;
    this.styleMask[2 * index] = 0;
    this.styleMask[2 * index + 1] = 0;
    this.texture.needsUpdate = true;
    return this;
  }

  /** The local light count of one instance. @param {number} index */
  lightCount(index) {
    return this.data[this.offsetOf(index)];
  }

  /** Frees the texture. */
  dispose() {
    this.texture.dispose();
  }
}

/**
 * Gives an InstancedMesh per-instance local lights: an {@link InstanceLights} sized for its instances (all count 0),
 * stored with its geometry (once; an existing one is kept when large enough). Also adds the cube attributes when
 * missing ({@link setupInstanceCubes}). The patched material then reads each instance's lights in its shader.
 * @param {import('three').InstancedMesh} mesh
 * @returns {InstanceLights}
 */
export function setupInstanceLights(mesh) {
  if (/** @type {any} */ (mesh)?.isInstancedMesh !== true) {
    throw new TypeError(`${PREFIX}setupInstanceLights needs an InstancedMesh`);
  }
  if (mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]) === undefined) setupInstanceCubes(mesh);
  const count = /** @type {any} */ (mesh).instanceMatrix.count;
  const existing = INSTANCE_LIGHTS.get(mesh.geometry);
  if (existing !== undefined && existing.count >= count) return existing;
  existing?.dispose();
  const lights = new InstanceLights(Math.max(1, count));
  INSTANCE_LIGHTS.set(mesh.geometry, lights);
  return lights;
}

/**
 * The per-instance lights of an InstancedMesh (of its geometry), if {@link setupInstanceLights} was called.
 * @param {import('three').InstancedMesh} mesh
 * @returns {InstanceLights | undefined}
 */
export function getInstanceLights(mesh) {
  return INSTANCE_LIGHTS.get(mesh.geometry);
}

/**
 * Removes an InstancedMesh's per-instance lights (frees the texture); its instances draw with their cubes alone.
 * @param {import('three').InstancedMesh} mesh
 */
export function disposeInstanceLights(mesh) {
  const lights = INSTANCE_LIGHTS.get(mesh.geometry);
  if (lights !== undefined) {
    lights.dispose();
    INSTANCE_LIGHTS.delete(mesh.geometry);
  }
}

/**
 * Sets one instance's whole lighting from a LightingResult: its cube attributes from `result.cube` (the folded
 * cube) and its local lights ({@link setupInstanceLights} is called when missing). No allocation once set up.
 * @param {import('three').InstancedMesh} mesh
 * @param {number} index
 * @param {import('./lights.js').LightingResultLike} result
 * @param {number} [scale=1] Source units per scene unit
 * @param {number} [stylesVersion=0] the LightStyles version the result was computed at
 * @example
 * sidecar.computeLighting(p.x, p.y, p.z, result);
 * setInstanceLighting(crowd, i, result, SOURCE_UNITS_PER_METRE, sidecar.lightStyles.version);
 */
export function setInstanceLighting(mesh, index, result, scale = 1, stylesVersion = 0) {
  const lights = INSTANCE_LIGHTS.get(mesh.geometry) ?? setupInstanceLights(mesh);
  setInstanceCube(mesh, index, result.cube);
  lights.set(index, result, scale, stylesVersion);
}

/**
 * The Source evaluation on the CPU (the shader's formula): ambient light for a three.js world-space normal.
 * For tests and tools; allocates nothing.
 * @template {Float32Array | Float64Array | number[]} T
 * @param {ArrayLike<number>} cube 18 linear values, Source face order
 * @param {number} x three.js world normal x (unit length)
 * @param {number} y
 * @param {number} z
 * @param {T} out receives r, g, b
 * @returns {T} out
 */
export function evaluateAmbientCube(cube, x, y, z, out) {
  const sx = x;
  const sy = 0 - z;
  const sz = y;
  const ix = sx < 0 ? 3 : 0;
  const iy = sy < 0 ? 9 : 6;
  const iz = sz < 0 ? 15 : 12;
  const wx = sx * sx;
  const wy = sy * sy;
  const wz = sz * sz;
  for (let c = 0; c < 3; c++) out[c] = wx * cube[ix + c] + wy * cube[iy + c] + wz * cube[iz + c];
  return out;
}
