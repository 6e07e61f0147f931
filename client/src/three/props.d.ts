/**
 * three.js helper for static props (format 1.2): one InstancedMesh per model, each instance placed by its prop's
 * origin, angles and scale and lit at its lighting origin (per-instance cube attributes and light texture, from a
 * StaticPropLighting); baked props as meshes with a vertex colour attribute of their linear baked colours, for
 * geometry in the model's .dx80.vtx strip-group order (client/README.md, "Static props"). Geometry is in model
 * space, three axes ((x, y, z) -> (x, z, -y)), scene units (Source units / scale).
 * @module leafcube-client/three/props
 */

import type { BufferAttribute, BufferGeometry, Group, InstancedMesh, Material, Matrix4, Mesh } from 'three';
import type { AmbientSidecar } from '../lookup.js';
import type { StaticPropLighting, StaticProps } from '../props.js';
import type { LightingResultLike } from './lights.js';

/** Prop i's model-to-scene matrix (AngleMatrix x scale in three's axes, then origin / scale). @returns out */
export declare function staticPropMatrix(props: StaticProps, i: number, scale: number, out: Matrix4): Matrix4;

/**
 * The props of a sidecar as one InstancedMesh per model (in `group`), lit per instance at their lighting origins.
 * Each mesh draws the callback's geometry through one of its own sharing its attributes and index (one geometry may
 * serve several models; the caller's is never changed).
 */
export declare class StaticPropInstances {
  /** @throws TypeError "StaticPropInstances: ..." without a geometry callback or material; RangeError for a bad scale */
  constructor(
    sidecar: AmbientSidecar,
    options: {
      /** The model's geometry (three axes, scene units), or null to leave its props out. */
      geometry: (model: number, name: string) => BufferGeometry | null;
      /** A patched material (patchAmbientCubeMaterial), shared by every model. */
      material: Material;
      /** Source units per scene unit (default 1). */
      scale?: number;
      /** The props' lighting (default a new StaticPropLighting). */
      lighting?: StaticPropLighting;
      /** Leave baked props out (draw them with createBakedPropMesh). */
      skipBaked?: boolean;
      /**
       * Draw baked props as the engine does [inferred]: each a Mesh (createBakedPropMesh) of this geometry (strip-group
       * order at `lod`, default 0; null: not drawn) with this material (patched with `irradiance: 'vertexColor'`),
       * lit by its baked colours plus `bakedLighting(i)`; refresh() re-uploads that when a style it touched changes.
       */
      baked?: {
        geometry: (prop: number, model: number, name: string) => BufferGeometry | null;
        material: Material;
        lod?: number;
      };
    },
  );
  readonly sidecar: AmbientSidecar;
  readonly props: StaticProps;
  readonly scale: number;
  readonly lighting: StaticPropLighting;
  readonly group: Group;
  /** The InstancedMesh of each model drawn. */
  readonly meshes: Map<number, InstancedMesh>;
  /** Per prop: its instance in its model's mesh, -1 when not drawn. */
  readonly instanceOf: Int32Array;
  /** With `baked`: the Mesh of each baked prop drawn, by prop. */
  readonly bakedMeshes: Map<number, Mesh>;
  /** Per prop: the LightStyles version its baked mesh's lighting is current for. */
  readonly bakedVersion: Int32Array;
  /** Per prop: the two style-mask words of the baked lighting last uploaded. */
  readonly bakedStyleMask: Uint32Array;
  /** Per model drawn: the prop of each instance. */
  readonly propsOf: Map<number, Int32Array>;
  /** Uploads every drawn prop's current lighting. */
  update(): void;
  /** Re-lights and uploads the props whose touched styles changed; returns how many. No allocation. */
  refresh(): number;
  /** Removes the meshes from the group; frees each mesh's own geometry and light texture (not the caller's). */
  dispose(): void;
}

/** A `color` attribute (3 linear floats a vertex) of prop i's baked colours at one LOD. @throws RangeError when none */
export declare function createBakedColorAttribute(props: StaticProps, i: number, lod?: number): BufferAttribute;

/**
 * A Mesh of baked prop i: the geometry's attributes shared, its own `color` attribute, placed by staticPropMatrix.
 * With `lighting` (e.g. `bakedLighting(i)`) an AmbientCubeUniforms of it is bound to the mesh, for a material patched
 * with `{ irradiance: 'vertexColor' }` (albedo x (baked colour + the styled lights), as the engine).
 * @throws RangeError when the geometry's vertex count is not the baked vertex count at that LOD
 */
export declare function createBakedPropMesh(
  props: StaticProps,
  i: number,
  geometry: BufferGeometry,
  material: Material,
  options?: { scale?: number; lod?: number; lighting?: LightingResultLike },
): Mesh;
