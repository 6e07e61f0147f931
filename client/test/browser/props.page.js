/**
 * The page client/test/browser/props.test.mjs drives: a real map's static props drawn with the client's
 * StaticPropInstances (one InstancedMesh per model, every model a box here) and one baked prop drawn with
 * createBakedPropMesh (its createBakedColorAttribute colours on a grid of its vertices), each read back with one
 * gl.readPixels. It computes no expected values: the Node side does, on the CPU.
 */

import * as THREE from 'three';
import {
  AmbientSidecarLoader,
  StaticPropInstances,
  StaticPropLighting,
  createBakedPropMesh,
  getBoundAmbientCube,
  patchAmbientCubeMaterial,
  staticPropsOf,
} from 'leafcube-client';

import { disposeRenderer, makeRenderer, readPixels, resultToJson } from './common.js';

/**
 * Each prop of `props` alone (the other instances and models hidden, its own lighting as StaticPropInstances
 * uploaded it), a box of `box` Source units (scene units: scale 1) seen orthographically along `direction`.
 * @param {{ url: string, props: number[], box: number, size: number, direction: number[] }} spec
 */
async function renderInstances(spec) {
  const sidecar = await new AmbientSidecarLoader().loadAsync(spec.url);
  const geometry = new THREE.BoxGeometry(spec.box, spec.box, spec.box);
  const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  // One geometry for every model: StaticPropInstances gives each mesh its own (shared buffers, own instance data).
  const instances = new StaticPropInstances(sidecar, { geometry: () => geometry, material, scale: 1 });
  const scene = new THREE.Scene();
  scene.add(instances.group);
  for (const mesh of instances.meshes.values()) mesh.frustumCulled = false;
  const renderer = makeRenderer(spec.size, spec.size);
  const half = spec.box * 1.05;
  const camera = new THREE.OrthographicCamera(-half, half, half, -half, 0.5, 8 * spec.box);
  const direction = new THREE.Vector3(...spec.direction).normalize();
  const matrix = new THREE.Matrix4();
  const centre = new THREE.Vector3();
  const zero = new THREE.Matrix4().makeScale(0, 0, 0);
  const views = [];
  for (const i of spec.props) {
    const model = instances.props.model(i);
    const mesh = instances.meshes.get(model);
    const k = instances.instanceOf[i];
    if (mesh === undefined || k < 0) throw new Error(`page: prop ${i} is not drawn`);
    for (const m of instances.meshes.values()) m.visible = m === mesh;
    const saved = mesh.instanceMatrix.array.slice();
    mesh.getMatrixAt(k, matrix);
    for (let j = 0; j < mesh.count; j++) if (j !== k) mesh.setMatrixAt(j, zero);
    mesh.instanceMatrix.needsUpdate = true;
    centre.setFromMatrixPosition(matrix);
    camera.position.copy(centre).addScaledVector(direction, 4 * spec.box);
    camera.lookAt(centre);
    camera.updateMatrixWorld(true);
    renderer.render(scene, camera);
    views.push({
      prop: i, model, instance: k, pixels: readPixels(renderer), cameraMatrixWorld: camera.matrixWorld.toArray(),
      ortho: { left: camera.left, right: camera.right, top: camera.top, bottom: camera.bottom },
      instanceMatrix: matrix.toArray(), half: spec.box / 2, lighting: resultToJson(instances.lighting.result(i)),
      lit: instances.lighting.result(i).lit,
    });
    mesh.instanceMatrix.array.set(saved);
    mesh.instanceMatrix.needsUpdate = true;
  }
  const gl = renderer.getContext();
  const result = { views, count: instances.props.count, meshes: instances.meshes.size, glError: gl.getError() };
  disposeRenderer(renderer);
  return result;
}

/**
 * Renders `mesh` alone, seen from a camera that rides with it (its matrix is the prop's placement): orthographic,
 * one pixel a unit over the `width` x `rows` grid, looking down the model's +z axis.
 * @param {THREE.WebGLRenderer} renderer
 * @param {THREE.Mesh} mesh
 * @param {number} width
 * @param {number} rows
 */
function renderFromProp(renderer, mesh, width, rows) {
  const scene = new THREE.Scene();
  scene.add(mesh);
  const camera = new THREE.OrthographicCamera(-width / 2, width / 2, rows / 2, -rows / 2, 0.5, 20);
  camera.position.set(0, 0, 10);
  mesh.add(camera);
  mesh.frustumCulled = false;
  scene.updateMatrixWorld(true);
  renderer.render(scene, camera);
}

/**
 * Baked prop `prop` at LOD 0 as createBakedPropMesh makes it: a geometry of its N baked vertices (vertex v at the
 * centre of pixel (v % width, v / width) of a width x rows grid in the model's x, y plane, triangles over every whole
 * cell), MeshBasicMaterial with vertexColors, seen orthographically down the model's +z axis at one pixel a unit.
 * @param {{ url: string, prop: number }} spec
 */
async function renderBaked(spec) {
  const sidecar = await new AmbientSidecarLoader().loadAsync(spec.url);
  const props = staticPropsOf(sidecar);
  const n = props.bakedVertexCount(spec.prop, 0);
  const { geometry, width, rows } = vertexGrid(n, false);
  const material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
  const mesh = createBakedPropMesh(props, spec.prop, geometry, material);
  const renderer = makeRenderer(width, rows);
  renderFromProp(renderer, mesh, width, rows);
  const color = mesh.geometry.getAttribute('color');
  const result = {
    prop: spec.prop, vertices: n, width, rows, pixels: readPixels(renderer),
    colors: Array.from(/** @type {Float32Array} */ (color.array)), sharedPosition: mesh.geometry.getAttribute('position') === geometry.getAttribute('position'),
    modelName: props.modelName(spec.prop), glError: renderer.getContext().getError(),
  };
  disposeRenderer(renderer);
  return result;
}

/**
 * A grid of `n` vertices, one per pixel of a `width` x `rows` view centred on the origin in the z = 0 plane, joined
 * by triangles; with `normals`, a normal per vertex (varied, all towards +z).
 * @param {number} n
 * @param {boolean} normals
 */
function vertexGrid(n, normals) {
  const width = Math.ceil(Math.sqrt(n));
  const rows = Math.ceil(n / width);
  const position = new Float32Array(3 * n);
  const normal = new Float32Array(3 * n);
  for (let v = 0; v < n; v++) {
    position[3 * v] = (v % width) + 0.5 - width / 2;
    position[3 * v + 1] = rows / 2 - Math.floor(v / width) - 0.5;
    const nx = 0.6 * Math.sin(0.7 * v);
    const ny = 0.6 * Math.cos(1.3 * v);
    const len = Math.hypot(nx, ny, 1);
    normal.set([nx / len, ny / len, 1 / len], 3 * v);
  }
  const index = [];
  for (let v = 0; v + width + 1 < n; v++) {
    if (v % width === width - 1) continue;
    index.push(v, v + width, v + 1, v + 1, v + width, v + width + 1);
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(position, 3));
  if (normals) geometry.setAttribute('normal', new THREE.BufferAttribute(normal, 3));
  geometry.setIndex(index);
  return { geometry, width, rows };
}

/**
 * Baked prop `prop` at LOD 0 drawn as the engine lights it, on the grid of {@link renderBaked} with a normal per
 * vertex (varied, all towards the camera), MeshLambertMaterial (white) patched with `irradiance: 'vertexColor'`,
 * `vertexColors` false, through createBakedPropMesh with `lighting`. Variants (one readPixels each):
 * - `baked`: `bakedLighting(prop)`, the prop's run-time lighting (its styled lights; none on itemtest);
 * - `lights`: the prop's world lights at its lighting origin (`result(prop)`'s local lights, cube zeroed), standing
 *   in for styled lights so that the local-light term is drawn on top of the vertex colours;
 * - `cube`: the negative control: the patch's default (`irradiance: 'cube'`, a plain patched material) with
 *   `result(prop)` bound: the cube and lights instead of the vertex colours.
 * @param {{ url: string, prop: number }} spec
 */
async function renderBakedLit(spec) {
  const sidecar = await new AmbientSidecarLoader().loadAsync(spec.url);
  const props = staticPropsOf(sidecar);
  const lighting = new StaticPropLighting(sidecar, props);
  const n = props.bakedVertexCount(spec.prop, 0);
  const { geometry, width, rows } = vertexGrid(n, true);
  const r = lighting.result(spec.prop);
  const variants = {
    baked: { irradiance: 'vertexColor', lighting: lighting.bakedLighting(spec.prop) },
    lights: { irradiance: 'vertexColor', lighting: { ...r, cube: new Float32Array(18) } },
    cube: { irradiance: undefined, lighting: r },
  };
  const renderer = makeRenderer(width, rows);
  const out = {};
  let matrixWorld = null;
  for (const [name, v] of Object.entries(variants)) {
    const options = v.irradiance === undefined ? {} : { irradiance: v.irradiance };
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff, side: THREE.DoubleSide }), options);
    const mesh = createBakedPropMesh(props, spec.prop, geometry, material, { lighting: v.lighting });
    renderFromProp(renderer, mesh, width, rows);
    matrixWorld = mesh.matrixWorld.toArray();
    out[name] = { pixels: readPixels(renderer), lighting: resultToJson(v.lighting), bound: getBoundAmbientCube(mesh) !== undefined };
    material.dispose();
  }
  const result = {
    prop: spec.prop, vertices: n, width, rows, matrixWorld, variants: out,
    position: Array.from(geometry.getAttribute('position').array), normal: Array.from(geometry.getAttribute('normal').array),
    glError: renderer.getContext().getError(),
  };
  disposeRenderer(renderer);
  return result;
}

window.leafcubeProps = { renderInstances, renderBaked, renderBakedLit, REVISION: THREE.REVISION };
window.leafcubeTestReady = true;
