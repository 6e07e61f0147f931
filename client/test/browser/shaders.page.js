/**
 * The page of shaders.test.mjs: many spheres sharing ONE material (a built-in patched one, a user's ShaderMaterial
 * or RawShaderMaterial including the leafcube chunks, the uber-shader example), each an entity with its own cube and
 * local lights (half of them Group.clone()s of one model), or one InstancedMesh with per-instance values; rendered
 * once and read back with one gl.readPixels. Expected values are computed on the Node side.
 */

import * as THREE from 'three';
import {
  AmbientCubeEntity,
  patchAmbientCubeMaterial,
  patchLeafcubeShader,
  setInstanceLighting,
  setupInstanceLights,
} from 'leafcube-client';
import { createUberMaterial } from '/examples/uber-shader.js';
import {
  RADIUS,
  RAW_FRAGMENT,
  RAW_VERTEX,
  SHADER_FRAGMENT,
  SHADER_VERTEX,
  cameraOf,
  cellCenter,
  disposeRenderer,
  gridCamera,
  handLighting,
  makeRenderer,
  readPixels,
  resultToJson,
} from './common.js';

/**
 * The material of a case (one, shared by every sphere).
 * @param {any} spec
 */
function makeMaterial(spec) {
  const options = { declarations: spec.declarations, instanced: spec.instanced === true };
  switch (spec.material) {
    case 'lambert':
      return patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
    // localLightSpecular: the parameters harness.mjs SPECULAR assumes.
    case 'phongSpecular':
      return patchAmbientCubeMaterial(new THREE.MeshPhongMaterial({ color: 0xffffff, specular: new THREE.Color(0.3, 0.3, 0.3),
        shininess: 40 }), { localLightSpecular: true });
    case 'standardSpecular':
      return patchAmbientCubeMaterial(new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 0.35, metalness: 0 }),
        { localLightSpecular: true });
    case 'physicalSpecular':
      return patchAmbientCubeMaterial(new THREE.MeshPhysicalMaterial({ color: 0xffffff, roughness: 0.35, metalness: 0 }),
        { localLightSpecular: true });
    case 'shader':
      return patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader: SHADER_VERTEX, fragmentShader: SHADER_FRAGMENT }), options);
    case 'raw':
      return patchLeafcubeShader(new THREE.RawShaderMaterial({ vertexShader: RAW_VERTEX, fragmentShader: RAW_FRAGMENT,
        glslVersion: THREE.GLSL3 }), options);
    case 'uber-sun':
      return createUberMaterial({ useSunLighting: true, ambient: spec.sun.ambient, sun: [spec.sun.strength, spec.sun.strength,
        spec.sun.strength], sunDirection: spec.sun.direction });
    case 'uber-cube':
      return createUberMaterial({ useSunLighting: false });
    case 'naive': {
      // The trap: plain uniforms on one shared ShaderMaterial set per object in mesh.onBeforeRender, without
      // uniformsNeedUpdate. three uploads them once per program switch, so most meshes draw another's values.
      const material = new THREE.ShaderMaterial({ vertexShader: SHADER_VERTEX, fragmentShader: SHADER_FRAGMENT,
        defines: { LEAFCUBE_PLAIN_UNIFORMS: '' } });
      material.uniforms = { leafcubeCube: { value: null }, leafcubeLightInfo: { value: null }, leafcubeLights: { value: null } };
      return material;
    }
    default:
      throw new Error(`page: unknown material ${spec.material}`);
  }
}

/**
 * Renders one case: `spec.cells` (cube and hand-made lights per sphere), `spec.cols` a row.
 * @param {any} spec
 */
function renderCase(spec) {
  const n = spec.cells.length;
  const cols = spec.cols;
  const rows = Math.ceil(n / cols);
  const cellPx = spec.cellPx ?? 64;
  const width = cols * cellPx;
  const height = rows * cellPx;
  const renderer = makeRenderer(width, height);
  const scene = new THREE.Scene();
  scene.add(new THREE.AmbientLight(0xffffff, 3)); // must not show: the cube replaces it (user shaders ignore it)
  const { camera, frame } = gridCamera(THREE, cols, rows, spec.direction);
  const geometry = new THREE.SphereGeometry(RADIUS, 96, 64);
  const material = makeMaterial(spec);
  const scale = spec.scale;
  const model = new THREE.Group().add(new THREE.Mesh(geometry, material)); // Group.clone() shares the material
  const centers = spec.cells.map((_, i) => cellCenter(frame, i % cols, Math.floor(i / cols), cols, rows));
  const spheres = [];
  const lightings = spec.cells.map((cell, i) => handLighting(cell.lights, cell.cube, centers[i], frame, scale));
  let instanced = null;
  if (spec.instanced) {
    instanced = new THREE.InstancedMesh(geometry, material, n);
    instanced.frustumCulled = false;
    setupInstanceLights(instanced);
    const m4 = new THREE.Matrix4();
    lightings.forEach((r, i) => {
      instanced.setMatrixAt(i, m4.makeTranslation(centers[i].x, centers[i].y, centers[i].z));
      setInstanceLighting(instanced, i, r, scale);
    });
    scene.add(instanced);
  } else {
    lightings.forEach((r, i) => {
      // Even spheres: a bare mesh; odd: a clone of the model group (the entity is bound to the group).
      const object = i % 2 === 0 ? new THREE.Mesh(geometry, material) : model.clone();
      object.position.copy(centers[i]);
      object.traverse((o) => { o.frustumCulled = false; });
      scene.add(object);
      const entity = new AmbientCubeEntity(object, { scale });
      entity.setLighting(r);
      if (spec.material === 'naive') {
        const mesh = /** @type {THREE.Mesh} */ (i % 2 === 0 ? object : object.children[0]);
        mesh.onBeforeRender = () => {
          material.uniforms.leafcubeCube.value = entity.uniforms.faces;
          material.uniforms.leafcubeLightInfo.value = entity.uniforms.lightInfo;
          material.uniforms.leafcubeLights.value = entity.uniforms.lights;
        };
      }
    });
  }
  lightings.forEach((r, i) => spheres.push({ row: Math.floor(i / cols), col: i % cols, label: `${spec.name} ${i}`,
    kind: spec.material, center: centers[i].toArray(), radius: RADIUS, cube: Array.from(r.cube), lighting: resultToJson(r), scale }));
  const problems = [];
  renderer.debug.onShaderError = (gl, program, vs, fs) => {
    problems.push(`${gl.getShaderInfoLog(vs)} ${gl.getShaderInfoLog(fs)} ${gl.getProgramInfoLog(program)}`);
  };
  renderer.render(scene, camera);
  const pixels = readPixels(renderer);
  const screenshot = renderer.domElement.toDataURL('image/png');
  const gl = renderer.getContext();
  const result = {
    name: spec.name,
    revision: THREE.REVISION,
    view: { name: spec.name, pixels, screenshot, ...cameraOf(camera), spheres },
    programs: renderer.info.programs.length,
    calls: renderer.info.render.calls,
    maxUniformBufferBindings: gl.getParameter(gl.MAX_UNIFORM_BUFFER_BINDINGS),
    problems,
    glError: gl.getError(),
  };
  disposeRenderer(renderer);
  return result;
}

/**
 * What patchLeafcubeShader refuses, and what drawing the wrong kind of object with a patched material throws.
 */
function refusals() {
  const out = {};
  const attempt = (name, f) => {
    try {
      f();
      out[name] = null;
    } catch (e) {
      out[name] = String(e.message);
    }
  };
  attempt('raw GLSL1', () => patchLeafcubeShader(new THREE.RawShaderMaterial({ vertexShader: RAW_VERTEX, fragmentShader: RAW_FRAGMENT })));
  attempt('built-in', () => patchLeafcubeShader(/** @type {any} */ (new THREE.MeshLambertMaterial())));
  const renderer = makeRenderer(16, 16);
  const camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 10);
  camera.position.set(0, 0, 5);
  const geometry = new THREE.SphereGeometry(0.5);
  attempt('instanced material on a Mesh', () => {
    const m = patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader: SHADER_VERTEX, fragmentShader: SHADER_FRAGMENT }), { instanced: true });
    const scene = new THREE.Scene().add(new THREE.Mesh(geometry, m));
    renderer.render(scene, camera);
  });
  attempt('InstancedMesh without cube attributes', () => {
    const m = patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader: SHADER_VERTEX, fragmentShader: SHADER_FRAGMENT }), { instanced: true });
    const scene = new THREE.Scene().add(new THREE.InstancedMesh(geometry, m, 2));
    renderer.render(scene, camera);
  });
  disposeRenderer(renderer);
  return out;
}

window.leafcubeShaders = { renderCase, refusals, REVISION: THREE.REVISION };
window.leafcubeTestReady = true;
