/**
 * The page of bench/browser_entities.mjs: N entities (small spheres), each with its own cube, drawn with ONE shared
 * leafcube material (each entity's values swapped per draw) against one cloned material per entity (the obvious
 * way to give each entity its own uniforms), for the built-in patch (MeshLambertMaterial) and for a user's
 * ShaderMaterial with the chunks (plain uniforms). Reports frame times (CPU in renderer.render, and the whole frame
 * waited for with a 1-pixel readPixels), programs, draw calls, uniform buffers and the JS heap. Software WebGL:
 * numbers are relative.
 */

import * as THREE from 'three';
import {
  AmbientCubeEntity,
  getFallbackAmbientCube,
  getLeafcubeShaderFallback,
  patchAmbientCubeMaterial,
  patchLeafcubeShader,
} from 'leafcube-client';
import { SHADER_FRAGMENT, SHADER_VERTEX, disposeRenderer, makeRenderer } from './common.js';

/** Scenes set up and not yet disposed, by key. @type {Map<string, any>} */
const SCENES = new Map();

/**
 * Builds one scene (its own renderer and canvas) and draws its first frame (program compile, uploads).
 * @param {{ key: string, count: number, mode: 'shared' | 'clone', material: 'lambert' | 'shader', size: number }} spec
 */
function setup(spec) {
  const { count, mode, size } = spec;
  const renderer = makeRenderer(size, size);
  const scene = new THREE.Scene();
  const side = Math.ceil(Math.sqrt(count));
  const geometry = new THREE.SphereGeometry(0.45, 8, 6);
  const base = spec.material === 'lambert'
    ? patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }))
    // shaders.test.mjs's user shader (drawn on Meshes: its instancing parts are compiled out).
    : patchLeafcubeShader(new THREE.ShaderMaterial({ vertexShader: SHADER_VERTEX, fragmentShader: SHADER_FRAGMENT }), { declarations: 'uniforms' });
  const fallbackOf = spec.material === 'lambert' ? getFallbackAmbientCube : getLeafcubeShaderFallback;
  const cube = new Float32Array(18);
  let seed = 1;
  const rand = () => {
    seed = (seed * 16807) % 2147483647;
    return seed / 2147483647;
  };
  const heap0 = /** @type {any} */ (performance).memory?.usedJSHeapSize ?? null;
  const t0 = performance.now();
  const materials = new Set([base]);
  for (let i = 0; i < count; i++) {
    for (let j = 0; j < 18; j++) cube[j] = 0.05 + 0.5 * rand();
    let mesh;
    if (mode === 'shared') {
      mesh = new THREE.Mesh(geometry, base);
      new AmbientCubeEntity(mesh).setCube(cube);
    } else {
      // The obvious way: a material per entity holding the entity's values (its fallback cube), no binding.
      const material = base.clone();
      fallbackOf(material).set(cube);
      materials.add(material);
      mesh = new THREE.Mesh(geometry, material);
    }
    mesh.position.set((i % side) - (side - 1) / 2, Math.floor(i / side) - (side - 1) / 2, 0);
    mesh.matrixAutoUpdate = false;
    mesh.updateMatrix();
    scene.add(mesh);
  }
  const setupMs = performance.now() - t0;
  const camera = new THREE.OrthographicCamera(-side / 2, side / 2, side / 2, -side / 2, 0.1, 100);
  camera.position.set(0, 0, 10);
  const gl = renderer.getContext();
  const pixel = new Uint8Array(4);
  const sync = () => gl.readPixels(size >> 1, size >> 1, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  const c0 = performance.now();
  renderer.render(scene, camera);
  sync();
  const firstFrameMs = performance.now() - c0;
  const heap1 = /** @type {any} */ (performance).memory?.usedJSHeapSize ?? null;
  SCENES.set(spec.key, { spec, renderer, scene, camera, sync, materials, pixel, gl });
  // Uniform buffers: one std140 block (432 bytes) per AmbientCubeUniforms drawn: shared Lambert, each entity's (and
  // the material's fallback); clone, each clone's fallback block. The plain-uniform ShaderMaterial draws none.
  const blocks = spec.material === 'lambert' ? count + 1 : 0;
  return {
    setupMs, firstFrameMs, programs: renderer.info.programs.length, calls: renderer.info.render.calls,
    materials: materials.size, uniformBlocks: blocks, uniformBlockBytes: blocks * 432,
    geometries: renderer.info.memory.geometries, textures: renderer.info.memory.textures,
    heapBytes: heap0 !== null && heap1 !== null ? heap1 - heap0 : null, centre: Array.from(pixel),
  };
}

/**
 * Draws `frames` frames of a scene: each frame's CPU time in renderer.render (submission) and its whole time
 * (waited for with a 1-pixel readPixels).
 * @param {string} key
 * @param {number} frames
 */
function measure(key, frames) {
  const { renderer, scene, camera, sync } = SCENES.get(key);
  const cpu = [];
  const total = [];
  for (let f = 0; f < frames; f++) {
    const f0 = performance.now();
    renderer.render(scene, camera);
    const f1 = performance.now();
    sync();
    cpu.push(f1 - f0);
    total.push(performance.now() - f0);
  }
  return { cpu, total };
}

/** @param {string} key */
function dispose(key) {
  const { renderer, materials, gl } = SCENES.get(key);
  const glError = gl.getError();
  disposeRenderer(renderer);
  for (const m of materials) m.dispose();
  SCENES.delete(key);
  return glError;
}

window.leafcubeBench = { setup, measure, dispose, REVISION: THREE.REVISION };
window.leafcubeTestReady = true;
