/**
 * three.js built-in materials lit by a Source leaf ambient cube (Source evaluation w = n*n, one face per axis by
 * sign) plus up to four local lights (leafcube 1.1; Lambert diffuse, per pixel), per mesh through a std140 uniform
 * block swapped per draw, or per instance through six vec3 attributes and a lights data texture.
 * Errors start with "AmbientCubeMaterial: ".
 * @module leafcube-client/three/material
 */

import type {
  BufferGeometry,
  InstancedBufferAttribute,
  InstancedMesh,
  Material,
  MeshLambertMaterial,
  MeshPhongMaterial,
  MeshStandardMaterial,
  MeshToonMaterial,
  Object3D,
  DataTexture,
  UniformsGroup,
  Vector4,
} from 'three';
import type { LightingResultLike } from './lights.js';

/** 18 linear values, Source faces +X, -X, +Y, -Y, +Z, -Z, each r, g, b. */
export type CubeValues = ArrayLike<number>;
/** Materials the patch supports (MeshPhysicalMaterial is a MeshStandardMaterial). */
export type AmbientCubeCapableMaterial = MeshLambertMaterial | MeshPhongMaterial | MeshToonMaterial | MeshStandardMaterial;

export { AMBIENT_CUBE_BLOCK_NAME, INSTANCE_CUBE_ATTRIBUTES, INSTANCE_LIGHTS_UNIFORM } from './glsl.js';
/** The oldest three.js release supported: 187 (r160-r186 draw wrong cubes with a block swapped per draw). */
export declare const MIN_THREE_REVISION: 187;
/** Throws "AmbientCubeMaterial: three rN is older than r187, ..." for an older release (default: the imported one). */
export declare function checkThreeRevision(revision?: string | number): void;
/** Instances per row of an InstanceLights texture: 64. */
export declare const INSTANCE_LIGHTS_PER_ROW: 64;

/** One entity's cube and local lights as a uniform block (a three UniformsGroup); setting values allocates nothing. */
export declare class AmbientCubeUniforms {
  constructor(cube?: CubeValues);
  /** The six faces (Source order) as the block's vec4 array; w unused. */
  readonly faces: Vector4[];
  /** count, scale (Source units per scene unit), 0, 0. */
  readonly lightInfo: Vector4;
  /** Five vec4 per local light (three/lights.js layout). */
  readonly lights: Vector4[];
  readonly group: UniformsGroup;
  /** `[group]`, what the material's onBeforeRender puts in `material.uniformsGroups`. */
  readonly groups: readonly UniformsGroup[];
  /** The local light count (0..4). */
  readonly lightCount: number;
  set(cube: CubeValues, offset?: number): this;
  /** face: Source face index 0..5. */
  setFace(face: number, r: number, g: number, b: number): this;
  get<T extends Float32Array | Float64Array | number[]>(out: T, offset?: number): T;
  /** Sets the local lights of a LightingResult (Source space; scale: Source units per scene unit, default the last). */
  setLights(result: LightingResultLike, scale?: number): this;
  /** count 0: the cube alone. */
  clearLights(): this;
  /** The packed lights (84 values). */
  getLights<T extends Float32Array | Float64Array | number[]>(out: T, offset?: number): T;
  dispose(): void;
}

/** Per-instance local lights of an InstancedMesh: an RGBA32F texture of 21 texels per instance, 64 instances a row. */
export declare class InstanceLights {
  constructor(count: number);
  readonly count: number;
  readonly perRow: number;
  readonly data: Float32Array;
  readonly texture: DataTexture;
  /** Two style-mask words per instance. */
  readonly styleMask: Uint32Array;
  /** The LightStyles version each instance's lighting is valid for. */
  readonly stylesVersion: Int32Array;
  offsetOf(index: number): number;
  set(index: number, result: LightingResultLike, scale?: number, stylesVersion?: number): this;
  clear(index: number): this;
  lightCount(index: number): number;
  dispose(): void;
}

/**
 * Patches a MeshLambert/Phong/Toon/Standard/PhysicalMaterial in place: the ambient, hemisphere and light-probe
 * irradiance become the cube plus the entity's local lights (direct lights, lightmaps and environment maps still add). Sets onBeforeCompile,
 * customProgramCacheKey, onBeforeRender and clone (a clone stays patched); the material's own hooks are kept.
 * @throws TypeError for another material; Error when three's shader source lacks the chunks the patch needs
 */
export declare function patchAmbientCubeMaterial<M extends Material>(
  material: M,
  options?: {
    fallbackCube?: CubeValues;
    /** The local lights go through three's direct-light BRDF (Phong, Standard, Physical highlights); default false. */
    localLightSpecular?: boolean;
    /**
     * 'cube' (default): the cube plus the local lights. 'vertexColor': the geometry's `color` attribute (linear RGB
     * irradiance per vertex, e.g. createBakedPropMesh's baked colours) adds to them: a baked prop bound to its
     * `bakedLighting(i)` is lit as the engine lights it. The material's vertexColors must stay false.
     */
    irradiance?: 'cube' | 'vertexColor';
  },
): M;
/** Whether a material was patched (or cloned from a patched one). */
export declare function isAmbientCubeMaterial(material: Material): boolean;
/** The cube of meshes drawn with no binding. */
export declare function getFallbackAmbientCube(material: Material): AmbientCubeUniforms;
/** Binds a cube to an object and the patched meshes below it (WeakMap; clones are not bound). null unbinds. */
export declare function bindAmbientCube(object: Object3D, uniforms: AmbientCubeUniforms | null): void;
/** The cube the object is drawn with: its own binding or its nearest bound ancestor's, if any. */
export declare function findBoundAmbientCube(object: Object3D): AmbientCubeUniforms | undefined;
/** The cube bound to the object itself, if any. */
export declare function getBoundAmbientCube(object: Object3D): AmbientCubeUniforms | undefined;
/** Adds the six per-instance cube attributes (zeros) to an InstancedMesh's geometry. */
export declare function setupInstanceCubes(mesh: InstancedMesh<BufferGeometry, any>): InstancedBufferAttribute[];
/** Sets one instance's cube (after setupInstanceCubes). */
export declare function setInstanceCube(mesh: InstancedMesh<BufferGeometry, any>, index: number, cube: CubeValues, offset?: number): void;
/** Gives an InstancedMesh per-instance local lights (stored with its geometry; adds the cube attributes if missing). */
export declare function setupInstanceLights(mesh: InstancedMesh<BufferGeometry, any>): InstanceLights;
/** The mesh's InstanceLights, if set up. */
export declare function getInstanceLights(mesh: InstancedMesh<BufferGeometry, any>): InstanceLights | undefined;
/** Removes (and frees) the mesh's per-instance lights. */
export declare function disposeInstanceLights(mesh: InstancedMesh<BufferGeometry, any>): void;
/** Sets one instance's folded cube and local lights from a LightingResult. */
export declare function setInstanceLighting(
  mesh: InstancedMesh<BufferGeometry, any>,
  index: number,
  result: LightingResultLike,
  scale?: number,
  stylesVersion?: number,
): void;
/** The shader's formula on the CPU for a three.js world normal (unit length): writes linear r, g, b. */
export declare function evaluateAmbientCube<T extends Float32Array | Float64Array | number[]>(
  cube: CubeValues,
  x: number,
  y: number,
  z: number,
  out: T,
): T;
