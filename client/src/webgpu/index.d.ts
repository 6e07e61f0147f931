/**
 * leafcube-client/webgpu: three's lit node materials (WebGPURenderer: WebGPU and WebGL2 backends) lit by the leaf
 * ambient cube and the entity's four local lights, per object on shared materials (AmbientCubeEntity /
 * bindAmbientCube) and per instance (setupInstanceCubes / setupInstanceLights). Loads three's node system.
 * @module leafcube-client/webgpu
 */

import type {
  MeshLambertNodeMaterial,
  MeshLambertNodeMaterialParameters,
  MeshPhongNodeMaterial,
  MeshPhongNodeMaterialParameters,
  MeshPhysicalNodeMaterial,
  MeshPhysicalNodeMaterialParameters,
  MeshStandardNodeMaterial,
  MeshStandardNodeMaterialParameters,
  Node,
} from 'three/webgpu';
import type { AmbientCubeUniforms, CubeValues } from '../three/material.js';

/** vec4s of a Mesh's per-object values: cube 6 + light header 1 + lights 20 = 27. */
export declare const NODE_VALUES_VEC4S: 27;

/** What every leafcube node material adds to three's. */
export interface LeafcubeNodeMaterialFields {
  readonly isLeafcubeNodeMaterial: true;
  /** The per-object values node; a Node-valued property so that static meshes are refreshed every frame. */
  leafcubeValuesNode: Node | null;
  /** The cube of meshes drawn with no binding. */
  readonly leafcubeFallback: AmbientCubeUniforms;
}

/** Extra constructor parameter: the fallback cube (18 linear values, Source face order). */
export interface LeafcubeNodeMaterialParameters {
  fallbackCube?: CubeValues;
}

export declare class LeafcubeLambertNodeMaterial extends MeshLambertNodeMaterial implements LeafcubeNodeMaterialFields {
  constructor(parameters?: MeshLambertNodeMaterialParameters & LeafcubeNodeMaterialParameters);
  readonly isLeafcubeNodeMaterial: true;
  leafcubeValuesNode: Node | null;
  readonly leafcubeFallback: AmbientCubeUniforms;
}
export declare class LeafcubePhongNodeMaterial extends MeshPhongNodeMaterial implements LeafcubeNodeMaterialFields {
  constructor(parameters?: MeshPhongNodeMaterialParameters & LeafcubeNodeMaterialParameters);
  readonly isLeafcubeNodeMaterial: true;
  leafcubeValuesNode: Node | null;
  readonly leafcubeFallback: AmbientCubeUniforms;
}
export declare class LeafcubeStandardNodeMaterial extends MeshStandardNodeMaterial implements LeafcubeNodeMaterialFields {
  constructor(parameters?: MeshStandardNodeMaterialParameters & LeafcubeNodeMaterialParameters);
  readonly isLeafcubeNodeMaterial: true;
  leafcubeValuesNode: Node | null;
  readonly leafcubeFallback: AmbientCubeUniforms;
}
export declare class LeafcubePhysicalNodeMaterial extends MeshPhysicalNodeMaterial implements LeafcubeNodeMaterialFields {
  constructor(parameters?: MeshPhysicalNodeMaterialParameters & LeafcubeNodeMaterialParameters);
  readonly isLeafcubeNodeMaterial: true;
  leafcubeValuesNode: Node | null;
  readonly leafcubeFallback: AmbientCubeUniforms;
}
/** Whether a material is one of this module's node materials. */
export declare function isLeafcubeNodeMaterial(material: unknown): boolean;
