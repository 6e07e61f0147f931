/**
 * leafcube-client/webgpu: entity lighting for three's node materials under `WebGPURenderer` (its WebGPU backend and
 * its WebGL2 fallback, `forceWebGL`). The node-material counterpart of the WebGL patch
 * (leafcube-client/three `patchAmbientCubeMaterial`): a lit surface shows `albedo x (ambient cube + local lights)`,
 * with the same inputs (the AmbientCubeUniforms an `AmbientCubeEntity` binds; per-instance attributes and lights
 * texture of an InstancedMesh) and the same formula (three/glsl.js, written here in TSL).
 *
 * {@link LeafcubeLambertNodeMaterial}, {@link LeafcubePhongNodeMaterial}, {@link LeafcubeStandardNodeMaterial} and
 * {@link LeafcubePhysicalNodeMaterial} subclass three's MeshLambert/Phong/Standard/PhysicalNodeMaterial. Their
 * lighting model is three's, with its indirect irradiance replaced: `irradiance = PI * (cube(N) + local(P, N))`
 * (world normal N, world position P), before the model's own indirect term (PI cancels three's Lambert 1/PI). This
 * replaces the ambient, hemisphere and light-probe irradiance and the lightMap (which three's node lighting adds to
 * the same irradiance; the WebGL patch keeps lightMaps adding); three's direct lights still add, and
 * environment IBL and ambient occlusion still apply.
 *
 * Per draw: a Mesh reads the values bound to it or its nearest bound ancestor (else the material's fallback cube)
 * through a 27-vec4 uniform array in three's object group, filled in `onObjectUpdate` (cube 0-5, light header 6,
 * lights 7-26: three/lights.js layout); an InstancedMesh reads its six `leafcubeCube0..5` instanced attributes
 * (`setupInstanceCubes`) and its InstanceLights texture (`setupInstanceLights`) at `instanceIndex`.
 *
 * Three pitfalls of node materials (threejs-and-browser-notes.md) are handled here: (1) with no scene light three
 * never builds the lighting model, so the material adds a marker lighting node; (2) each subclass has its own
 * `static get type()` (else it shares three's program cache entry); (3) three skips per-object updates of an
 * unchanged object unless the material holds a Node-valued property, so the material keeps its values node in
 * {@link LeafcubeNodeMaterialMixin `leafcubeValuesNode`} and a light-style change re-lights a static mesh.
 *
 * Loading this module loads three's node system (`three/webgpu`, `three/tsl`); the WebGL entry points never do.
 *
 * @module leafcube-client/webgpu
 */

import {
  LightingNode,
  MeshLambertNodeMaterial,
  MeshPhongNodeMaterial,
  MeshPhysicalNodeMaterial,
  MeshStandardNodeMaterial,
  DataTexture,
  FloatType,
  RGBAFormat,
  Vector4,
} from 'three/webgpu';
import {
  Fn,
  If,
  PI,
  attribute,
  cameraViewMatrix,
  dot,
  float,
  int,
  instanceIndex,
  ivec2,
  max,
  normalWorld,
  positionWorld,
  pow,
  select,
  sqrt,
  texture,
  uniformArray,
  vec3,
  vec4,
} from 'three/tsl';

import { FORMAT } from '../format.js';
import { MAX_LOCAL_LIGHTS, PACKED_LIGHTS_VEC4S } from '../three/lights.js';
import { INSTANCE_CUBE_ATTRIBUTES } from '../three/glsl.js';
import { AmbientCubeUniforms, checkThreeRevision, findBoundAmbientCube, getInstanceLights } from '../three/material.js';

/** vec4s of a Mesh's per-object values: the cube (6), the light header (1), the lights (20). */
export const NODE_VALUES_VEC4S = 6 + PACKED_LIGHTS_VEC4S;

/** The lights texture of InstancedMeshes without per-instance lights: 1 texel wide, so no instance has lights. */
const NO_INSTANCE_LIGHTS = new DataTexture(new Float32Array(4), 1, 1, RGBAFormat, FloatType);
NO_INSTANCE_LIGHTS.needsUpdate = true;

/**
 * A lighting node that adds nothing: listed among the material's lightings so that three builds the lighting model
 * (and with it the cube) when the scene has no light at all.
 */
class LeafcubeLightingMarkerNode extends LightingNode {
  static get type() {
    return 'LeafcubeLightingMarkerNode';
  }

  setup() {
    return undefined;
  }
}

const MARKER = new LeafcubeLightingMarkerNode();

/**
 * The Source evaluation of the cube for a unit world normal (three axes): w = n * n, one face per axis by sign.
 * @param {any} N three world normal (vec3 node)
 * @param {(face: number) => any} face the face's linear rgb (vec3 node), Source order +X, -X, +Y, -Y, +Z, -Z
 */
function cubeIrradiance(N, face) {
  const n = vec3(N.x, N.z.negate(), N.y); // three -> Source axes
  const w = n.mul(n);
  return select(n.x.lessThan(0), face(1), face(0)).mul(w.x)
    .add(select(n.y.lessThan(0), face(3), face(2)).mul(w.y))
    .add(select(n.z.lessThan(0), face(5), face(4)).mul(w.z));
}

/**
 * The local lights (the spec's per-pixel terms, as three/glsl.js leafcubeLocalLights): for each light set, `emit(D,
 * weighted)` with D the unit world direction towards the light and `weighted` = color * dist * cone (the N.D factor
 * is the caller's: the diffuse path multiplies by max(0, N.D), the specular path hands the light to three's BRDF).
 * @param {any} P world position (vec3 node, scene units)
 * @param {any} info the header vec4 (count, scale, 0, 0)
 * @param {(i: number, k: number) => any} light vec4 k of light i
 * @param {(D: any, weighted: any) => void} emit
 */
function forEachLocalLight(P, info, light, emit) {
  const count = int(info.x);
  const scale = info.y;
  for (let i = 0; i < MAX_LOCAL_LIGHTS; i++) {
    If(count.greaterThan(i), () => {
      const lp = light(i, 0).toVar();
      const ld = light(i, 1).toVar();
      const la = light(i, 3);
      const lc = light(i, 4).toVar();
      const isSun = lp.w.greaterThan(2.5);
      const isSurface = lp.w.lessThan(0.5);
      const toLight = lp.xyz.sub(P).mul(scale).toVar(); // Source units
      const d2 = dot(toLight, toLight).toVar();
      const d = sqrt(d2).toVar();
      const towards = select(d.greaterThan(0), toLight.div(d), vec3(0));
      const D = select(isSun, ld.xyz.negate(), towards).toVar();
      const den = la.x.add(la.y.mul(d)).add(la.z.mul(d2));
      const attenuated = select(den.greaterThan(0), float(1).div(den), float(0));
      const inRange = select(isSurface, float(1).div(max(float(1), d2)), attenuated);
      const beyond = ld.w.greaterThan(0).and(d.greaterThan(ld.w));
      const dist = select(isSun, float(1), select(beyond, float(0), inRange));
      const cosine = dot(D, ld.xyz).negate().toVar();
      const ramp = pow(cosine.sub(lc.y).div(lc.x.sub(lc.y)), lc.z);
      const spot = select(cosine.lessThanEqual(lc.y), float(0), select(cosine.greaterThanEqual(lc.x), float(1), ramp));
      const emitter = select(cosine.greaterThan(FORMAT.constants.surfaceEmitterMin), cosine, float(0));
      const cone = select(isSurface, emitter, spot);
      emit(D, light(i, 2).xyz.mul(dist.mul(cone)));
    });
  }
}

/**
 * @typedef {object} LeafcubeNodeState
 * @property {AmbientCubeUniforms} fallback the cube of meshes with no binding
 * @property {boolean} specular the local lights go through the lighting model's direct term (with its specular)
 * @property {Vector4[]} values the per-object values (27 vec4) the uniform array uploads
 * @property {any} valuesNode the uniform array (object group)
 * @property {any} lightsTexture the per-instance lights texture node (object group)
 */

/**
 * Copies the bound values of `object` into the uniform array's vectors. Allocates nothing.
 * @param {LeafcubeNodeState} state
 * @param {any} object
 */
function fillValues(state, object) {
  const bound = (object && findBoundAmbientCube(object)) ?? state.fallback;
  const values = state.values;
  for (let f = 0; f < 6; f++) values[f].copy(bound.faces[f]);
  values[6].copy(bound.lightInfo);
  const lights = bound.lights;
  for (let v = 0; v < lights.length; v++) values[7 + v].copy(lights[v]);
}

/**
 * The per-material state: fallback cube, values and the nodes that read them.
 * @param {ArrayLike<number> | undefined} fallbackCube
 * @param {boolean} specular the local lights go through the model's direct term (diffuse + specular)
 * @returns {LeafcubeNodeState}
 */
function createState(fallbackCube, specular) {
  const values = Array.from({ length: NODE_VALUES_VEC4S }, () => new Vector4());
  /** @type {LeafcubeNodeState} */
  const state = { fallback: new AmbientCubeUniforms(fallbackCube), specular, values, valuesNode: null, lightsTexture: null };
  state.valuesNode = uniformArray(values, 'vec4').onObjectUpdate(({ object }) => fillValues(state, object));
  state.lightsTexture = texture(NO_INSTANCE_LIGHTS)
    .onObjectUpdate(({ object }) => getInstanceLights(/** @type {any} */ (object))?.texture ?? NO_INSTANCE_LIGHTS);
  return state;
}

/**
 * Where a draw reads its values: per object (the uniform array) or per instance (attributes and texture). Calls
 * `body(face, info, light)` in the TSL stack where they are valid (the instanced header fetch is guarded).
 * @param {LeafcubeNodeState} state
 * @param {boolean} instanced
 * @param {(face: (f: number) => any, info: any, light: ((i: number, k: number) => any) | null) => void} body
 *   `light` null: no lights texture for this instance (the cube alone)
 */
function withValues(state, instanced, body) {
  if (instanced) {
    const faces = INSTANCE_CUBE_ATTRIBUTES.map((name) => attribute(name, 'vec3'));
    const tex = state.lightsTexture;
    const size = ivec2(tex.size(int(0))).toVar();
    const perRow = size.x.div(PACKED_LIGHTS_VEC4S).toVar();
    /** @type {any} at least 1 (the 1x1 default has none: `has` below) */
    const rowLength = /** @type {any} */ (max)(perRow, int(1));
    const index = int(instanceIndex).toVar();
    const base = ivec2(index.mod(rowLength).mul(PACKED_LIGHTS_VEC4S), index.div(rowLength)).toVar();
    const fetch = (/** @type {number} */ k) => tex.load(base.add(ivec2(k, 0)));
    // No texture (1 texel wide) or an instance past its rows: count 0.
    const has = perRow.greaterThan(0).and(base.y.lessThan(size.y));
    const info = select(has, fetch(0), vec4(0, 1, 0, 0)).toVar();
    body((f) => faces[f], info, (i, k) => fetch(1 + 5 * i + k));
  } else {
    const values = state.valuesNode;
    body((f) => values.element(f).xyz, values.element(6), (i, k) => values.element(7 + 5 * i + k));
  }
}

/**
 * The irradiance node (x PI) of a draw: the cube, plus the local lights as diffuse light unless `specular` (then
 * they are handed to the model's direct term by {@link directLocalLights}).
 * @param {LeafcubeNodeState} state
 * @param {boolean} instanced
 * @param {boolean} withLocal
 */
function irradianceNode(state, instanced, withLocal) {
  return Fn(() => {
    const N = normalWorld.normalize().toVar();
    const P = positionWorld.toVar();
    const sum = vec3(0).toVar();
    withValues(state, instanced, (face, info, light) => {
      sum.assign(cubeIrradiance(N, face));
      if (withLocal && light !== null) {
        forEachLocalLight(P, info, light, (D, weighted) => sum.addAssign(weighted.mul(max(float(0), dot(N, D)))));
      }
    });
    return sum.mul(PI);
  })();
}

/**
 * The local lights as three direct lights of the material's lighting model (diffuse and its specular BRDF:
 * Blinn-Phong for Phong, GGX for Standard and Physical): light colour PI x color x dist x cone (three's BRDFs carry
 * 1/PI), direction in view space.
 * @param {any} builder
 * @param {any} model
 * @param {LeafcubeNodeState} state
 * @param {boolean} instanced
 */
function directLocalLights(builder, model, state, instanced) {
  const P = positionWorld.toVar();
  const reflectedLight = builder.context.reflectedLight;
  // Touch the direct terms here first: TSL declares (zeroes) a variable where it is first used, and a first use
  // inside the per-light If blocks below would zero it again outside them.
  reflectedLight.directDiffuse.addAssign(vec3(0));
  reflectedLight.directSpecular.addAssign(vec3(0));
  withValues(state, instanced, (_face, info, light) => {
    if (light === null) return;
    forEachLocalLight(P, info, light, (D, weighted) => {
      const lightDirection = cameraViewMatrix.mul(vec4(D, 0)).xyz.toVar();
      model.direct({ lightDirection, lightColor: weighted.mul(PI), reflectedLight }, builder);
    });
  });
}

/** @type {WeakMap<object, LeafcubeNodeState>} */
const STATES = new WeakMap();

/**
 * The leafcube behaviour on top of one of three's lit node materials.
 * @template {new (...args: any[]) => any} B
 * @param {B} Base
 * @param {string} type the subclass's own type (program cache)
 */
function LeafcubeNodeMaterialMixin(Base, type) {
  return class extends Base {
    static get type() {
      return type;
    }

    /**
     * @param {any[]} args `[parameters]`: the base material's parameters, plus `fallbackCube`: 18 linear values
     *   (Source face order) for meshes with no binding (default zeros), and `localLightSpecular` (default false):
     *   the four local lights go through the model's direct term, with its specular highlight (Phong: Blinn-Phong;
     *   Standard, Physical: GGX, and their diffuse then takes (1 - F) as for three's own lights) instead of being
     *   added to the irradiance as the spec's diffuse-only light
     */
    constructor(...args) {
      const { fallbackCube, localLightSpecular, ...rest } = args[0] ?? {};
      super(rest);
      checkThreeRevision();
      const state = createState(fallbackCube, localLightSpecular === true);
      STATES.set(this, state);
      this.isLeafcubeNodeMaterial = true;
      /**
       * The per-object values node. A Node-valued property on purpose: three then refreshes every object each
       * frame, so a light style change re-lights a static mesh (without one it would keep its last values).
       */
      this.leafcubeValuesNode = state.valuesNode;
    }

    /** Whether the local lights give specular highlights (`localLightSpecular`). @returns {boolean} */
    get leafcubeLocalLightSpecular() {
      return /** @type {LeafcubeNodeState} */ (STATES.get(this)).specular;
    }

    /** The cube that meshes with no binding get. @returns {AmbientCubeUniforms} */
    get leafcubeFallback() {
      return /** @type {LeafcubeNodeState} */ (STATES.get(this)).fallback;
    }

    /** @param {any} builder */
    setupMaterialLightings(builder) {
      const lightings = super.setupMaterialLightings(builder);
      lightings.push(MARKER);
      return lightings;
    }

    /** @param {any} builder */
    setupLightingModel(builder) {
      const model = super.setupLightingModel(builder);
      const state = /** @type {LeafcubeNodeState} */ (STATES.get(this));
      const instanced = builder.object?.isInstancedMesh === true;
      const specular = state.specular;
      const irradiance = irradianceNode(state, instanced, !specular);
      const indirect = model.indirect;
      model.indirect = (/** @type {any} */ b) => {
        // Replaces what three's lights added (ambient, hemisphere, light probes, lightMap) with the cube + lights.
        b.context.irradiance.assign(irradiance);
        if (specular) directLocalLights(b, model, state, instanced);
        indirect.call(model, b);
      };
      return model;
    }

    /** @param {any} source */
    copy(source) {
      super.copy(source);
      const from = STATES.get(source);
      const to = STATES.get(this);
      if (from !== undefined && to !== undefined) {
        to.fallback.set(from.fallback.get(new Float32Array(18)));
        to.specular = from.specular;
      }
      return this;
    }
  };
}

/** MeshLambertNodeMaterial lit by the leaf ambient cube and the entity's local lights. */
export const LeafcubeLambertNodeMaterial = LeafcubeNodeMaterialMixin(MeshLambertNodeMaterial, 'LeafcubeLambertNodeMaterial');
/** MeshPhongNodeMaterial lit by the leaf ambient cube and the entity's local lights. */
export const LeafcubePhongNodeMaterial = LeafcubeNodeMaterialMixin(MeshPhongNodeMaterial, 'LeafcubePhongNodeMaterial');
/** MeshStandardNodeMaterial lit by the leaf ambient cube and the entity's local lights (diffuse lobe). */
export const LeafcubeStandardNodeMaterial = LeafcubeNodeMaterialMixin(MeshStandardNodeMaterial, 'LeafcubeStandardNodeMaterial');
/** MeshPhysicalNodeMaterial lit by the leaf ambient cube and the entity's local lights (diffuse lobe). */
export const LeafcubePhysicalNodeMaterial = LeafcubeNodeMaterialMixin(MeshPhysicalNodeMaterial, 'LeafcubePhysicalNodeMaterial');

/**
 * Whether a material is one of this module's node materials.
 * @param {any} material
 * @returns {boolean}
 */
export function isLeafcubeNodeMaterial(material) {
  return STATES.has(material);
}

