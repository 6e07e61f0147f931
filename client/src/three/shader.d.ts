/**
 * Entity lighting in the user's own ShaderMaterial / RawShaderMaterial (GLSL3): the leafcube chunks registered in
 * THREE.ShaderChunk on import, and a helper binding each drawn mesh's entity values to a material shared by many
 * meshes (std140 block swapped per draw, or plain uniforms with uniformsNeedUpdate; or the InstancedMesh path).
 * Errors start with "LeafcubeShader: ".
 * @module leafcube-client/three/shader
 */

import type { Material, ShaderMaterial } from 'three';
import type { AmbientCubeUniforms, CubeValues } from './material.js';

export { LEAFCUBE_CHUNKS } from './glsl.js';

/** "LEAFCUBE_PLAIN_UNIFORMS": selects plain uniforms in <leafcube_pars_fragment>. */
export declare const LEAFCUBE_PLAIN_UNIFORMS_DEFINE: 'LEAFCUBE_PLAIN_UNIFORMS';
/** "LEAFCUBE_INSTANCED": selects the per-instance path in the leafcube chunks. */
export declare const LEAFCUBE_INSTANCED_DEFINE: 'LEAFCUBE_INSTANCED';

export interface LeafcubeShaderOptions {
  /** 'block' (default: std140 block, one per entity, swapped per draw) or 'uniforms' (plain uniforms). */
  declarations?: 'block' | 'uniforms';
  /** The material draws InstancedMeshes (per-instance cube attributes and lights texture). */
  instanced?: boolean;
  /** 18 linear values, Source face order, for meshes with no binding (default zeros). */
  fallbackCube?: CubeValues;
}

/** Registers the leafcube chunks in THREE.ShaderChunk (done on import; idempotent). */
export declare function registerLeafcubeChunks(): Readonly<{ leafcube_pars_fragment: string; leafcube_pars_vertex: string; leafcube_vertex: string }>;
/** Binds per-entity leafcube values to a user's ShaderMaterial / RawShaderMaterial (GLSL3) per draw. */
export declare function patchLeafcubeShader<M extends ShaderMaterial>(material: M, options?: LeafcubeShaderOptions): M;
/** Whether a material was patched with patchLeafcubeShader (or cloned from one). */
export declare function isLeafcubeShader(material: Material): boolean;
/** The cube of meshes drawn with no binding. */
export declare function getLeafcubeShaderFallback(material: Material): AmbientCubeUniforms;
