/**
 * An Object3D lit at its lighting origin by the leaf ambient cube, and with a 1.1 sidecar with lights by the folded
 * cube plus up to four local lights, re-lit when it moves (update) or a style it touched changes (refresh).
 * Errors start with "AmbientCubeEntity: ".
 * @module leafcube-client/three/entity
 */

import type { BufferGeometry, InstancedMesh, Object3D, Vector3 } from 'three';
import type { AmbientSidecar, LightingResult } from '../core.js';
import type { XYZ } from '../space.js';
import type { AmbientCubeUniforms, CubeValues } from './material.js';
import type { LightingResultLike } from './lights.js';

/** Where the cube is looked up: world bounding box centre, or an explicit origin in one of three spaces. */
export type LightingOriginMode = 'bounds' | 'local' | 'world' | 'source';

/**
 * Binds its own uniform block to `object`; `update(sidecar)` (call when it moves) lights it at the lighting origin
 * converted to Source units (`scale` = Source units per scene unit): `computeLighting` when the sidecar has lights,
 * the cube alone otherwise; `refresh(sidecar)` (call every frame after advancing styles) re-lights only when a
 * style it touched changed. No allocation per update or refresh.
 */
export declare class AmbientCubeEntity {
  constructor(object: Object3D, options?: { scale?: number; cube?: CubeValues });
  readonly object: Object3D;
  /** Source units per scene unit (1; SOURCE_UNITS_PER_METRE for metres). */
  scale: number;
  readonly uniforms: AmbientCubeUniforms;
  /** The last cube (folded with lights): 18 linear values, Source face order. */
  readonly cube: Float32Array;
  /** The entity's LightingResult (reused). */
  readonly lighting: LightingResult;
  /** The LightStyles version the lighting is valid for. */
  stylesVersion: number;
  /** How many times it was lit. */
  lightings: number;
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
  /** Computes the origin, lights and uploads; returns lit (the leaf's cube). */
  update(sidecar: AmbientSidecar): boolean;
  /** Lights again at the last origin (not recomputed). */
  relight(sidecar: AmbientSidecar): boolean;
  /** Whether a style the lighting touched changed since it was computed. */
  needsRelight(sidecar: AmbientSidecar): boolean;
  /** Re-lights when needsRelight; returns whether it did. */
  refresh(sidecar: AmbientSidecar): boolean;
  /** Sets a known cube (no lookup, no local light). */
  setCube(cube: CubeValues, offset?: number): this;
  /** Sets a known lighting (copied; a LightingResult or a plain object of its shape). */
  setLighting(result: LightingResultLike, stylesVersion?: number): this;
  dispose(): void;
}

/**
 * Lights each instance at its instance-matrix translation (plus `localOrigin`): computeLighting into the cube
 * attributes and the per-instance lights when the sidecar has lights, else the cube alone. Returns how many were lit.
 */
export declare function updateInstanceCubes(
  mesh: InstancedMesh<BufferGeometry, any>,
  sidecar: AmbientSidecar,
  options?: { scale?: number; localOrigin?: XYZ; first?: number; count?: number; lit?: Uint8Array },
): number;
/** Re-lights the instances whose touched styles changed since they were lit; returns how many. */
export declare function refreshInstanceCubes(
  mesh: InstancedMesh<BufferGeometry, any>,
  sidecar: AmbientSidecar,
  options?: { scale?: number; localOrigin?: XYZ; first?: number; count?: number },
): number;
