/**
 * The page the browser test drives (client/test/browser/browser.test.mjs): builds scenes of spheres lit by
 * ambient cubes with the real client code, renders them and reads every pixel back with one gl.readPixels per
 * frame. It computes no expected values: the Node side does, on the CPU.
 */

import * as THREE from 'three';
import {
  AmbientCubeEntity,
  AmbientSidecarLoader,
  patchAmbientCubeMaterial,
  setInstanceCube,
  setupInstanceCubes,
  sourceToThreePosition,
  updateInstanceCubes,
} from 'leafcube-client';

const CELL_PX = 96;
const CELL = 1;
const RADIUS = 0.42;
/** Columns of a row: which way each sphere gets its cube. */
const COLUMNS = ['sharedA', 'sharedB', 'group', 'groupClone', 'materialClone', 'instance0', 'instance1', 'instance2', 'instance3'];
const GROUP_CHILD_OFFSET = new THREE.Vector3(0.07, -0.05, 0.03);

/**
 * @param {Uint8Array} bytes
 */
function toBase64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

function makeRenderer(width, height) {
  const canvas = document.createElement('canvas');
  document.body.appendChild(canvas);
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true, alpha: false });
  renderer.setPixelRatio(1);
  renderer.setSize(width, height, true);
  renderer.toneMapping = THREE.NoToneMapping;
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  renderer.setClearColor(0x000000, 1);
  return renderer;
}

/**
 * One whole-canvas readback.
 * @param {THREE.WebGLRenderer} renderer
 */
function readPixels(renderer) {
  const gl = renderer.getContext();
  const w = gl.drawingBufferWidth;
  const h = gl.drawingBufferHeight;
  const out = new Uint8Array(4 * w * h);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, out);
  return { width: w, height: h, base64: toBase64(out) };
}

function makeMaterial(kind) {
  if (kind === 'lambert') return new THREE.MeshLambertMaterial({ color: 0xffffff });
  if (kind === 'standard') return new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 1, metalness: 0 });
  throw new Error(`page: unknown kind ${kind}`);
}

/**
 * One row of nine spheres that share one patched material (the material clone aside).
 * @param {'lambert' | 'standard'} kind
 */
function makeRow(kind, geometry, scene) {
  const material = patchAmbientCubeMaterial(makeMaterial(kind));
  const sharedA = new THREE.Mesh(geometry, material);
  const sharedB = new THREE.Mesh(geometry, material);
  const group = new THREE.Group();
  const child = new THREE.Mesh(geometry, material);
  child.position.copy(GROUP_CHILD_OFFSET);
  group.add(child);
  const groupClone = group.clone(); // shares `material`; the clone has no onBeforeRender and no binding of its own
  const materialClone = new THREE.Mesh(geometry, material.clone()); // three's clone would drop onBeforeCompile
  const instanced = new THREE.InstancedMesh(geometry.clone(), material, 4); // the same material, instanced program
  setupInstanceCubes(instanced);
  for (const o of [sharedA, sharedB, group, groupClone, materialClone, instanced]) {
    o.frustumCulled = false;
    o.traverse((c) => { c.frustumCulled = false; });
    scene.add(o);
  }
  const entities = {
    sharedA: new AmbientCubeEntity(sharedA),
    sharedB: new AmbientCubeEntity(sharedB),
    group: new AmbientCubeEntity(group),
    groupClone: new AmbientCubeEntity(groupClone),
    materialClone: new AmbientCubeEntity(materialClone),
  };
  return { kind, material, entities, instanced, objects: { sharedA, sharedB, group, groupClone, materialClone } };
}

const _m = new THREE.Matrix4();

/**
 * Places a row's objects at world positions (the group so that its child's centre lands there).
 */
function placeRow(row, positions, scale = 1) {
  for (let c = 0; c < 5; c++) {
    const name = COLUMNS[c];
    const o = row.objects[name];
    const p = positions[c];
    if (name === 'group' || name === 'groupClone') o.position.copy(p).addScaledVector(GROUP_CHILD_OFFSET, -scale);
    else o.position.copy(p);
    o.scale.setScalar(scale);
    o.updateMatrixWorld(true);
  }
  for (let i = 0; i < 4; i++) {
    _m.makeScale(scale, scale, scale).setPosition(positions[5 + i]);
    row.instanced.setMatrixAt(i, _m);
  }
  row.instanced.instanceMatrix.needsUpdate = true;
  row.instanced.updateMatrixWorld(true);
}

function rowCubes(row) {
  const cubes = [];
  for (let c = 0; c < 5; c++) cubes.push(Array.from(row.entities[COLUMNS[c]].cube));
  const attrs = [0, 1, 2, 3, 4, 5].map((f) => row.instanced.geometry.getAttribute(`leafcubeCube${f}`).array);
  for (let i = 0; i < 4; i++) {
    const cube = [];
    for (let f = 0; f < 6; f++) cube.push(attrs[f][3 * i], attrs[f][3 * i + 1], attrs[f][3 * i + 2]);
    cubes.push(cube);
  }
  return cubes;
}

/**
 * Renders the grid test. See browser.test.mjs for `spec`.
 */
async function renderGrid(spec) {
  const rowsSpec = spec.rows; // [{ kind, source: 'known' | 'map', cubes?: number[][] }]
  const cols = COLUMNS.length;
  const width = cols * CELL_PX;
  const height = rowsSpec.length * CELL_PX;
  const renderer = makeRenderer(width, height);
  const scene = new THREE.Scene();
  // Lights the patch must ignore (ambient and hemisphere are replaced by the cube).
  scene.add(new THREE.AmbientLight(0xffffff, 3));
  scene.add(new THREE.HemisphereLight(0xff0000, 0x0000ff, 3));
  const sun = new THREE.DirectionalLight(0xffffff, Math.PI * spec.directional.strength);
  sun.position.fromArray(spec.directional.position);
  sun.target.position.set(0, 0, 0);
  scene.add(sun, sun.target);
  const sunDirection = new THREE.Vector3().subVectors(sun.position, sun.target.position).normalize();

  const geometry = new THREE.SphereGeometry(RADIUS, 160, 120);
  const rows = rowsSpec.map((r) => makeRow(r.kind, geometry, scene));

  // Cubes: known ones set directly; map ones looked up with each object standing at its map point.
  let sidecar = null;
  const mapReport = [];
  const scale = spec.map ? spec.map.scale : 1;
  if (rowsSpec.some((r) => r.source === 'map')) {
    sidecar = await new AmbientSidecarLoader().loadAsync(spec.map.url);
  }
  rowsSpec.forEach((r, ri) => {
    const row = rows[ri];
    if (r.source === 'known') {
      for (let c = 0; c < 5; c++) row.entities[COLUMNS[c]].setCube(r.cubes[c]);
      for (let i = 0; i < 4; i++) setInstanceCube(row.instanced, i, r.cubes[5 + i]);
      return;
    }
    // The scene is in metres here: `scale` Source units per scene unit, the spheres scaled to stay RADIUS*scale units.
    const positions = spec.map.points.map((p) => sourceToThreePosition(p[0], p[1], p[2], new THREE.Vector3(), scale));
    placeRow(row, positions, 1);
    for (let c = 0; c < 5; c++) {
      const e = row.entities[COLUMNS[c]];
      e.scale = scale;
      e.update(sidecar);
      mapReport.push({ row: ri, col: c, label: COLUMNS[c], sourceOrigin: { ...e.sourceOrigin }, leaf: e.leaf, lit: e.lit });
    }
    const lit = new Uint8Array(4);
    updateInstanceCubes(row.instanced, sidecar, { scale, lit });
    for (let i = 0; i < 4; i++) mapReport.push({ row: ri, col: 5 + i, label: COLUMNS[5 + i], lit: lit[i] === 1 });
  });

  const camera = new THREE.OrthographicCamera(-width / CELL_PX / 2 * CELL, width / CELL_PX / 2 * CELL,
    height / CELL_PX / 2 * CELL, -height / CELL_PX / 2 * CELL, 0.1, 100);
  const views = [];
  for (const view of spec.views) {
    const d = new THREE.Vector3().fromArray(view.direction).normalize();
    camera.position.copy(d).multiplyScalar(30);
    camera.up.set(0, 1, 0);
    camera.lookAt(0, 0, 0);
    camera.updateMatrixWorld(true);
    const right = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 0);
    const up = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 1);
    const spheres = [];
    rows.forEach((row, ri) => {
      const positions = COLUMNS.map((_, ci) => new THREE.Vector3()
        .addScaledVector(right, (ci - (cols - 1) / 2) * CELL)
        .addScaledVector(up, ((rows.length - 1) / 2 - ri) * CELL));
      placeRow(row, positions, 1); // moving does not look the cube up again: update() is called on purpose only
      const cubes = rowCubes(row);
      COLUMNS.forEach((label, ci) => spheres.push({
        row: ri, col: ci, label, kind: row.kind, source: rowsSpec[ri].source,
        center: positions[ci].toArray(), radius: RADIUS, cube: cubes[ci],
      }));
    });
    sun.visible = view.directional === true;
    renderer.render(scene, camera);
    const pixels = readPixels(renderer);
    const screenshot = renderer.domElement.toDataURL('image/png');
    views.push({
      name: view.name, directional: sun.visible, pixels, screenshot,
      cameraMatrixWorld: camera.matrixWorld.toArray(),
      ortho: { left: camera.left, right: camera.right, top: camera.top, bottom: camera.bottom },
      spheres,
    });
  }
  const gl = renderer.getContext();
  const debug = gl.getExtension('WEBGL_debug_renderer_info');
  const result = {
    rendererString: debug ? gl.getParameter(debug.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER),
    webgl2: renderer.capabilities.isWebGL2 !== false,
    programs: renderer.info.programs.length,
    sun: { direction: sunDirection.toArray(), strength: spec.directional.strength },
    views,
    mapReport,
    glError: gl.getError(),
  };
  renderer.dispose();
  renderer.domElement.remove();
  return result;
}

/**
 * The failure this design avoids: a plain uniform injected into one shared material and set per object in
 * mesh.onBeforeRender. Returns the centre colour of the two meshes (red and green cubes wanted).
 */
function naiveSharedUniform() {
  const renderer = makeRenderer(2 * CELL_PX, CELL_PX);
  const scene = new THREE.Scene();
  const material = new THREE.MeshLambertMaterial({ color: 0xffffff });
  const uniform = { value: new THREE.Vector3() };
  material.onBeforeCompile = (shader) => {
    shader.uniforms.naiveAmbient = uniform;
    shader.fragmentShader = shader.fragmentShader
      .replace('#include <common>', '#include <common>\nuniform vec3 naiveAmbient;')
      .replace('#include <lights_fragment_maps>', 'irradiance = PI * naiveAmbient;\n#include <lights_fragment_maps>');
  };
  material.customProgramCacheKey = () => 'naive-shared-uniform';
  const geometry = new THREE.SphereGeometry(RADIUS, 32, 16);
  const colours = [[0.5, 0, 0], [0, 0.5, 0]];
  colours.forEach((rgb, i) => {
    const mesh = new THREE.Mesh(geometry, material);
    mesh.position.set(i - 0.5, 0, 0);
    mesh.onBeforeRender = () => { uniform.value.fromArray(rgb); };
    scene.add(mesh);
  });
  const camera = new THREE.OrthographicCamera(-1, 1, 0.5, -0.5, 0.1, 10);
  camera.position.set(0, 0, 5);
  renderer.render(scene, camera);
  const gl = renderer.getContext();
  const px = new Uint8Array(4 * 2 * CELL_PX * CELL_PX);
  gl.readPixels(0, 0, 2 * CELL_PX, CELL_PX, gl.RGBA, gl.UNSIGNED_BYTE, px);
  const at = (x, y) => Array.from(px.subarray(4 * (y * 2 * CELL_PX + x), 4 * (y * 2 * CELL_PX + x) + 3));
  const out = { a: at(CELL_PX / 2, CELL_PX / 2), b: at(CELL_PX + CELL_PX / 2, CELL_PX / 2) };
  renderer.dispose();
  renderer.domElement.remove();
  return out;
}

/** An InstancedMesh drawn without its cube attributes must throw, not render black. */
function instancedWithoutAttributesThrows() {
  const renderer = makeRenderer(16, 16);
  const scene = new THREE.Scene();
  const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
  scene.add(new THREE.InstancedMesh(new THREE.SphereGeometry(0.5), material, 2));
  const camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 10);
  camera.position.set(0, 0, 5);
  let message = null;
  try {
    renderer.render(scene, camera);
  } catch (e) {
    message = e.message;
  }
  renderer.dispose();
  renderer.domElement.remove();
  return message;
}

window.leafcubeTest = { renderGrid, naiveSharedUniform, instancedWithoutAttributesThrows, REVISION: THREE.REVISION };
window.leafcubeTestReady = true;
