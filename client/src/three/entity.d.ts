/**
 * An Object3D lit by the leaf ambient cube at its lighting origin. Errors start with "AmbientCubeEntity: ".
 * @module leafcube-client/three/entity
 */

import type { BufferGeometry, InstancedMesh, Object3D, Vector3 } from 'three';
import type { AmbientSidecar } from '../core.js';
import type { XYZ } from '../space.js';
import type { AmbientCubeUniforms, CubeValues } from './material.js';

/** Where the cube is looked up: world bounding box centre, or an explicit origin in one of three spaces. */
export type LightingOriginMode = 'bounds' | 'local' | 'world' | 'source';

/**
 * Binds its own cube to `object`; `update(sidecar)` (call when it moves) looks the cube up at the lighting origin
 * converted to Source units (`scale` = Source units per scene unit) and uploads it. No allocation per update.
 */
export declare class AmbientCubeEntity {
  constructor(object: Object3D, options?: { scale?: number; cube?: CubeValues });
  readonly object: Object3D;
  /** Source units per scene unit (1; SOURCE_UNITS_PER_METRE for metres). */
  scale: number;
  readonly uniforms: AmbientCubeUniforms;
  /** The last cube: 18 linear values, Source face order. */
  readonly cube: Float32Array;
  /** The leaf of the last lookup; -1 before one or after setCube. */
  leaf: number;
  lit: boolean;
  /** The last lighting origin in Source units. */
  readonly sourceOrigin: XYZ;
  /** The last lighting origin in scene world space. */
  readonly worldOrigin: Vector3;
  originMode: LightingOriginMode;
  readonly origin: Vector3;
  /**
   * null: the world bounding box centre (default). 'local': in the object's space, moved with it (illumposition);
   * 'world': a scene position; 'source': Source units (info_lighting).
   */
  setLightingOrigin(point: XYZ | null, space?: 'local' | 'world' | 'source'): this;
  computeLightingOrigin(): XYZ;
  /** Looks up and uploads; returns lit. */
  update(sidecar: AmbientSidecar): boolean;
  /** Sets a known cube (no lookup). */
  setCube(cube: CubeValues, offset?: number): this;
  dispose(): void;
}

/**
 * Looks up each instance's cube at its instance-matrix translation (plus `localOrigin`) and writes the per-instance
 * attributes. Returns how many were lit.
 */
export declare function updateInstanceCubes(
  mesh: InstancedMesh<BufferGeometry, any>,
  sidecar: AmbientSidecar,
  options?: { scale?: number; localOrigin?: XYZ; first?: number; count?: number; lit?: Uint8Array },
): number;
