/**
 * Type-checked (never run) use of the users'-shader APIs of leafcube-client/three (patchLeafcubeShader, the chunk
 * names, findBoundAmbientCube, the localLightSpecular option) and of leafcube-client/webgpu, by the package's own
 * name: `npm run typecheck`. Each `// @ts-expect-error` line is a use the declarations must refuse.
 */

import * as THREE from 'three';
import { MeshLambertNodeMaterial, MeshStandardNodeMaterial } from 'three/webgpu';

import * as root from 'leafcube-client';
import {
  AMBIENT_CUBE_BLOCK_NAME,
  AmbientCubeEntity,
  AmbientCubeUniforms,
  INSTANCE_CUBE_ATTRIBUTES,
  INSTANCE_LIGHTS_UNIFORM,
  LEAFCUBE_CHUNKS,
  LEAFCUBE_FUNCTIONS,
  LEAFCUBE_INSTANCED_DEFINE,
  LEAFCUBE_PLAIN_UNIFORMS_DEFINE,
  MIN_THREE_REVISION,
  checkThreeRevision,
  findBoundAmbientCube,
  getLeafcubeShaderFallback,
  isLeafcubeShader,
  patchAmbientCubeMaterial,
  patchLeafcubeShader,
  registerLeafcubeChunks,
} from 'leafcube-client/three';
import type { LeafcubeShaderOptions } from 'leafcube-client/three';
import {
  LeafcubeLambertNodeMaterial,
  LeafcubePhongNodeMaterial,
  LeafcubePhysicalNodeMaterial,
  LeafcubeStandardNodeMaterial,
  NODE_VALUES_VEC4S,
  isLeafcubeNodeMaterial,
} from 'leafcube-client/webgpu';
import type { LeafcubeNodeMaterialFields, LeafcubeNodeMaterialParameters } from 'leafcube-client/webgpu';

/** Compile-time equality of two types. */
type Equal<A, B> = (<T>() => T extends A ? 1 : 2) extends <T>() => T extends B ? 1 : 2 ? true : false;
function expectType<T extends true>(): void {}

// --- the root re-exports the users'-shader API; the node materials stay in their own entry point -----------------
expectType<Equal<typeof root.patchLeafcubeShader, typeof patchLeafcubeShader>>();
expectType<Equal<typeof root.findBoundAmbientCube, typeof findBoundAmbientCube>>();
expectType<Equal<typeof root.LEAFCUBE_CHUNKS, typeof LEAFCUBE_CHUNKS>>();
// @ts-expect-error: WebGL users never load node code: the root has no node materials
root.LeafcubeLambertNodeMaterial;

// --- chunks and names ---------------------------------------------------------------------------------------------
export function chunks(): string {
  const registered = registerLeafcubeChunks();
  const names: Array<keyof typeof LEAFCUBE_CHUNKS> = ['leafcube_pars_fragment', 'leafcube_pars_vertex', 'leafcube_vertex'];
  const fragment: string = registered.leafcube_pars_fragment + LEAFCUBE_CHUNKS[names[0]] + LEAFCUBE_FUNCTIONS;
  const block: 'LeafcubeAmbientCube' = AMBIENT_CUBE_BLOCK_NAME;
  const sampler: 'leafcubeInstanceLights' = INSTANCE_LIGHTS_UNIFORM;
  const defines: Record<string, string> = { [LEAFCUBE_PLAIN_UNIFORMS_DEFINE]: '', [LEAFCUBE_INSTANCED_DEFINE]: '' };
  const attribute: string = INSTANCE_CUBE_ATTRIBUTES[0];
  // @ts-expect-error: only the three leafcube_* chunks are declared
  LEAFCUBE_CHUNKS.leafcube_lights_fragment;
  // @ts-expect-error: the chunks are frozen (read-only properties)
  LEAFCUBE_CHUNKS.leafcube_vertex = '';
  // @ts-expect-error: the attribute names are a read-only list
  INSTANCE_CUBE_ATTRIBUTES.push('leafcubeCube6');
  // @ts-expect-error: the block name is the literal "LeafcubeAmbientCube"
  const otherBlock: 'AmbientCube' = AMBIENT_CUBE_BLOCK_NAME;
  return fragment + block + sampler + Object.keys(defines).join() + attribute + otherBlock;
}

// --- a user's ShaderMaterial / RawShaderMaterial shared by many entities --------------------------------------------
export function userShaders(model: THREE.Group): number {
  const options: LeafcubeShaderOptions = { declarations: 'uniforms', instanced: false, fallbackCube: new Float32Array(18) };
  const shader: THREE.ShaderMaterial = patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader: '', fragmentShader: '' }), options);
  const raw: THREE.RawShaderMaterial = patchLeafcubeShader(new THREE.RawShaderMaterial({ glslVersion: THREE.GLSL3 }), {
    instanced: true,
  });
  const patched: boolean = isLeafcubeShader(shader) && isLeafcubeShader(raw);
  const fallback: AmbientCubeUniforms = getLeafcubeShaderFallback(shader);
  const entity = new AmbientCubeEntity(model.add(new THREE.Mesh(new THREE.SphereGeometry(), shader)));
  const bound: AmbientCubeUniforms | undefined = findBoundAmbientCube(model.children[0]);
  const same: boolean = bound === entity.uniforms;
  // @ts-expect-error: patchLeafcubeShader takes a ShaderMaterial, not a built-in material (patchAmbientCubeMaterial)
  patchLeafcubeShader(new THREE.MeshLambertMaterial());
  // @ts-expect-error: declarations are 'block' or 'uniforms'
  patchLeafcubeShader(shader, { declarations: 'std140' });
  // @ts-expect-error: instanced is a boolean
  patchLeafcubeShader(shader, { instanced: 'yes' });
  // @ts-expect-error: findBoundAmbientCube takes an Object3D
  findBoundAmbientCube(shader);
  // @ts-expect-error: it may find no binding (undefined)
  const always: AmbientCubeUniforms = findBoundAmbientCube(model);
  return Number(patched) + fallback.faces.length + Number(same) + Number(always !== undefined);
}

// --- built-in materials: local-light specular and the supported three -----------------------------------------------
export function specular(): THREE.MeshPhongMaterial {
  const phong: THREE.MeshPhongMaterial = patchAmbientCubeMaterial(new THREE.MeshPhongMaterial({ shininess: 40 }), {
    localLightSpecular: true,
  });
  patchAmbientCubeMaterial(new THREE.MeshPhysicalMaterial(), { localLightSpecular: false, fallbackCube: [0, 0, 0] });
  const oldest: 187 = MIN_THREE_REVISION;
  checkThreeRevision();
  checkThreeRevision(THREE.REVISION);
  checkThreeRevision(oldest);
  // @ts-expect-error: localLightSpecular is a boolean
  patchAmbientCubeMaterial(new THREE.MeshStandardMaterial(), { localLightSpecular: 1 });
  // @ts-expect-error: not an option of the patch
  patchAmbientCubeMaterial(new THREE.MeshStandardMaterial(), { specular: true });
  // @ts-expect-error: a revision is a string or a number
  checkThreeRevision([187]);
  return phong;
}

// --- leafcube-client/webgpu: node materials ------------------------------------------------------------------------
export function nodeMaterials(): number {
  const params: LeafcubeNodeMaterialParameters = { fallbackCube: new Float32Array(18) };
  const lambert = new LeafcubeLambertNodeMaterial({ color: 0xffffff, ...params });
  const lambertBase: MeshLambertNodeMaterial = lambert;
  const phong = new LeafcubePhongNodeMaterial({ specular: 0x000000, shininess: 0 });
  const standard = new LeafcubeStandardNodeMaterial({ roughness: 1, metalness: 0 });
  const standardBase: MeshStandardNodeMaterial = standard;
  const physical = new LeafcubePhysicalNodeMaterial({ roughness: 0.35, clearcoat: 0 });
  const fields: LeafcubeNodeMaterialFields = physical;
  const marker: true = fields.isLeafcubeNodeMaterial;
  const fallback: AmbientCubeUniforms = lambert.leafcubeFallback;
  lambert.leafcubeValuesNode = null;
  const vec4s: 27 = NODE_VALUES_VEC4S;
  const all: boolean = [lambert, phong, standard, physical].every((m) => isLeafcubeNodeMaterial(m));
  new AmbientCubeEntity(new THREE.Mesh(new THREE.SphereGeometry(), lambert)); // three/webgpu materials are Materials
  // @ts-expect-error: the fallback cube is numbers
  new LeafcubeLambertNodeMaterial({ fallbackCube: 'grey' });
  // @ts-expect-error: a Lambert node material has no roughness
  new LeafcubeLambertNodeMaterial({ roughness: 1 });
  // @ts-expect-error: the fallback cube is read-only
  lambert.leafcubeFallback = fallback;
  // @ts-expect-error: isLeafcubeNodeMaterial is the literal true
  const notMarked: false = standard.isLeafcubeNodeMaterial;
  return Number(marker) + fallback.faces.length + vec4s + Number(all) + Number(lambertBase.isMeshLambertNodeMaterial && standardBase.isMeshStandardNodeMaterial) + Number(notMarked);
}
