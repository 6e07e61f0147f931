/**
 * The page the browser test drives (client/test/browser/browser.test.mjs): builds scenes of spheres lit by
 * ambient cubes with the real client code, renders them and reads every pixel back with one gl.readPixels per
 * frame. It computes no expected values: the Node side does, on the CPU.
 */

import * as THREE from 'three';
import {
  AmbientCubeEntity,
  AmbientSidecarLoader,
  copyLightingResult,
  createLightingResult,
  getInstanceLights,
  patchAmbientCubeMaterial,
  setInstanceCube,
  setInstanceLighting,
  setupInstanceCubes,
  setupInstanceLights,
  sourceToThreePosition,
  threeToSourcePosition,
  updateInstanceCubes,
} from 'leafcube-client';
import {
  CELL,
  CELL_PX,
  RADIUS,
  aimFromLamp,
  cameraOf,
  cellCenter,
  disposeRenderer,
  gridCamera,
  handLighting,
  makeRenderer,
  placeBesideLamp,
  readPixels,
  resultToJson,
} from './common.js';

/** Columns of a row: which way each sphere gets its cube. */
const COLUMNS = ['sharedA', 'sharedB', 'group', 'groupClone', 'materialClone', 'instance0', 'instance1', 'instance2', 'instance3'];
const GROUP_CHILD_OFFSET = new THREE.Vector3(0.07, -0.05, 0.03);

function makeMaterial(kind) {
  if (kind === 'lambert') return new THREE.MeshLambertMaterial({ color: 0xffffff });
  if (kind === 'standard') return new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 1, metalness: 0 });
  if (kind === 'physical') return new THREE.MeshPhysicalMaterial({ color: 0xffffff, roughness: 1, metalness: 0 });
  if (kind === 'phong') return new THREE.MeshPhongMaterial({ color: 0xffffff, specular: 0x000000, shininess: 0 });
  if (kind === 'toon') return new THREE.MeshToonMaterial({ color: 0xffffff });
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
 * A map row's spheres are drawn on the grid, away from their map points: their local lights move with them (the
 * same offsets from the sphere, in Source units), so each sphere shows the lighting of its map point. Returns the
 * lighting each sphere now has (Source space).
 */
function moveMapLighting(row, positions) {
  const { scale } = row.map;
  const moved = [];
  for (let c = 0; c < COLUMNS.length; c++) {
    const r = copyLightingResult(row.map.lighting[c], createLightingResult());
    const from = row.map.positions[c];
    const to = positions[c];
    const d = threeToSourcePosition(to.x - from.x, to.y - from.y, to.z - from.z, { x: 0, y: 0, z: 0 }, scale);
    for (let i = 0; i < r.count; i++) {
      if (r.type[i] === 3) continue; // the sun has no position
      r.position[3 * i] += d.x;
      r.position[3 * i + 1] += d.y;
      r.position[3 * i + 2] += d.z;
    }
    if (c < 5) row.entities[COLUMNS[c]].setLighting(r);
    else setInstanceLighting(row.instanced, c - 5, r, scale);
    moved.push(resultToJson(r));
  }
  return moved;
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
    row.map = { positions, lighting: [], scale, hasLights: sidecar.hasLights === true };
    for (let c = 0; c < 5; c++) {
      const e = row.entities[COLUMNS[c]];
      e.scale = scale;
      e.update(sidecar);
      row.map.lighting.push(copyLightingResult(e.lighting, createLightingResult()));
      mapReport.push({ row: ri, col: c, label: COLUMNS[c], sourceOrigin: { ...e.sourceOrigin }, leaf: e.leaf, lit: e.lit,
        lighting: resultToJson(e.lighting) });
    }
    const lit = new Uint8Array(4);
    updateInstanceCubes(row.instanced, sidecar, { scale, lit });
    const instanceLights = getInstanceLights(row.instanced);
    for (let i = 0; i < 4; i++) {
      // What updateInstanceCubes wrote (the packed texels), and the same lighting again for the moved spheres below.
      // The instance's origin as updateInstanceCubes takes it: the (float32) instance matrix's translation.
      const r = createLightingResult();
      row.instanced.getMatrixAt(i, _m);
      const t = new THREE.Vector3().setFromMatrixPosition(_m);
      const p = threeToSourcePosition(t.x, t.y, t.z, { x: 0, y: 0, z: 0 }, scale);
      if (sidecar.hasLights) sidecar.computeLighting(p.x, p.y, p.z, r);
      row.map.lighting.push(r);
      mapReport.push({ row: ri, col: 5 + i, label: COLUMNS[5 + i], lit: lit[i] === 1, origin: [p.x, p.y, p.z],
        packed: instanceLights ? Array.from(instanceLights.data.subarray(84 * i, 84 * i + 84)) : null });
    }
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
      const positions = COLUMNS.map((_, ci) => cellCenter({ right, up }, ci, ri, cols, rows.length));
      placeRow(row, positions, 1); // moving does not look the cube up again: update() is called on purpose only
      const lightings = row.map?.hasLights ? moveMapLighting(row, positions) : null;
      const cubes = rowCubes(row);
      COLUMNS.forEach((label, ci) => spheres.push({
        row: ri, col: ci, label, kind: row.kind, source: rowsSpec[ri].source,
        center: positions[ci].toArray(), radius: RADIUS, cube: cubes[ci],
        ...(lightings ? { lighting: lightings[ci], scale: row.map.scale } : {}),
      }));
    });
    sun.visible = view.directional === true;
    renderer.render(scene, camera);
    const pixels = readPixels(renderer);
    const screenshot = renderer.domElement.toDataURL('image/png');
    views.push({
      name: view.name, directional: sun.visible, pixels, screenshot, ...cameraOf(camera), spheres,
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
  disposeRenderer(renderer);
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
  disposeRenderer(renderer);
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
  disposeRenderer(renderer);
  return message;
}

/**
 * The local-light scenes (browser.test.mjs `lightSpec`): rows of spheres, each cell lit by a cube and hand-made
 * local lights, as entities on shared materials, a material clone, and two InstancedMeshes with per-instance lights
 * sharing one material (drawn one after the other). One view; the spheres are in a scene in metres (`scale`).
 */
function renderLights(spec) {
  const cols = Math.max(...spec.rows.map((r) => r.cells.length));
  const width = cols * CELL_PX;
  const height = spec.rows.length * CELL_PX;
  const renderer = makeRenderer(width, height);
  const scene = new THREE.Scene();
  scene.add(new THREE.AmbientLight(0xffffff, 3)); // replaced by the cube: must not show
  const geometry = new THREE.SphereGeometry(RADIUS, 160, 120);
  const { camera, frame } = gridCamera(THREE, cols, spec.rows.length, spec.view.direction);
  const scale = spec.scale;
  const materials = new Map(); // one shared material per kind (a row's cells share it)
  const materialOf = (kind) => {
    if (!materials.has(kind)) materials.set(kind, patchAmbientCubeMaterial(makeMaterial(kind)));
    return materials.get(kind);
  };
  const spheres = [];
  const instanced = new Map(); // mode -> { mesh, cells }
  const m4 = new THREE.Matrix4();
  spec.rows.forEach((row, ri) => {
    row.cells.forEach((cell, ci) => {
      const center = cellCenter(frame, ci, ri, cols, spec.rows.length);
      const lighting = handLighting(cell.lights, cell.cube, center, frame, scale);
      const material = materialOf(cell.kind);
      if (cell.mode === 'mesh' || cell.mode === 'materialClone') {
        const mesh = new THREE.Mesh(geometry, cell.mode === 'mesh' ? material : material.clone());
        mesh.position.copy(center);
        scene.add(mesh);
        const entity = new AmbientCubeEntity(mesh, { scale });
        entity.setLighting(lighting);
        spheres.push({ row: ri, col: ci, label: cell.label, kind: cell.kind, mode: cell.mode, center: center.toArray(),
          radius: RADIUS, cube: Array.from(entity.cube), lighting: resultToJson(entity.lighting), count: entity.uniforms.lightCount });
      } else {
        let group = instanced.get(cell.mode);
        if (group === undefined) {
          group = { cells: [] };
          instanced.set(cell.mode, group);
        }
        group.cells.push({ cell, center, lighting, ri, ci, material });
      }
    });
  });
  for (const [mode, group] of instanced) {
    const mesh = new THREE.InstancedMesh(geometry.clone(), group.cells[0].material, group.cells.length);
    mesh.frustumCulled = false;
    mesh.renderOrder = 1; // after the other meshes of the material, one InstancedMesh right after the other
    mesh.name = mode;
    setupInstanceLights(mesh);
    group.cells.forEach((g, i) => {
      mesh.setMatrixAt(i, m4.makeTranslation(g.center.x, g.center.y, g.center.z));
      setInstanceLighting(mesh, i, g.lighting, scale);
      spheres.push({ row: g.ri, col: g.ci, label: g.cell.label, kind: g.cell.kind, mode, center: g.center.toArray(),
        radius: RADIUS, cube: Array.from(g.lighting.cube), lighting: resultToJson(g.lighting),
        count: getInstanceLights(mesh).lightCount(i) });
    });
    mesh.instanceMatrix.needsUpdate = true;
    scene.add(mesh);
  }
  renderer.render(scene, camera);
  const pixels = readPixels(renderer);
  const screenshot = renderer.domElement.toDataURL('image/png');
  const gl = renderer.getContext();
  const result = {
    view: { name: spec.view.name, pixels, screenshot, ...cameraOf(camera), spheres },
    scale,
    programs: renderer.info.programs.length,
    maxVertexAttribs: gl.getParameter(gl.MAX_VERTEX_ATTRIBS),
    maxTextureSize: gl.getParameter(gl.MAX_TEXTURE_SIZE),
    maxUniformBlockSize: gl.getParameter(gl.MAX_UNIFORM_BLOCK_SIZE),
    glError: gl.getError(),
  };
  disposeRenderer(renderer);
  return result;
}

/**
 * Times drawing `count` lit spheres with 0 and with 4 local lights each (for the report; the software renderer's
 * numbers are only relative): one InstancedMesh with per-instance lights (`path: 'instanced'`: the texture read at
 * gl_InstanceID) or `count` meshes sharing one material, each an entity with its uniform block (`path: 'meshes'`).
 * Frames are waited for with a 1-pixel readPixels (gl.finish() returns early through Chromium's GPU process).
 */
function timeLocalLights({ count, frames, size, segments = [24, 16], path = 'instanced' }) {
  const renderer = makeRenderer(size, size);
  const scene = new THREE.Scene();
  const material = patchAmbientCubeMaterial(makeMaterial('lambert'));
  const side = Math.ceil(Math.sqrt(count));
  const geometry = new THREE.SphereGeometry(0.48, segments[0], segments[1]);
  const cube = new Float32Array(18).fill(0.2);
  const r = createLightingResult();
  r.cube.set(cube);
  r.ambientCube.set(cube);
  for (let i = 0; i < 4; i++) {
    r.type[i] = [1, 2, 3, 0][i];
    r.position.set([i * 10, -200, 50 + i], 3 * i);
    r.direction.set([0, 1, 0], 3 * i);
    r.color.set([100, 80, 60], 3 * i);
    r.attenuation.set([1, 0, 0.001, 0], 4 * i);
    r.cone.set(i === 1 ? [0.5, 0.2, 1] : i === 3 ? [1, 0, 1] : [-1, -2, 1], 3 * i);
  }
  const none = createLightingResult();
  none.cube.set(cube);
  const place = (i, v) => v.set((i % side) - (side - 1) / 2, Math.floor(i / side) - (side - 1) / 2, 0);
  const v = new THREE.Vector3();
  let setAll;
  let texture = null;
  if (path === 'instanced') {
    const mesh = new THREE.InstancedMesh(geometry, material, count);
    mesh.frustumCulled = false;
    const m4 = new THREE.Matrix4();
    for (let i = 0; i < count; i++) mesh.setMatrixAt(i, m4.makeTranslation(place(i, v)));
    setupInstanceCubes(mesh);
    for (let i = 0; i < count; i++) setInstanceCube(mesh, i, cube);
    scene.add(mesh);
    setAll = (result) => {
      for (let i = 0; i < count; i++) setInstanceLighting(mesh, i, result, 1);
      texture = getInstanceLights(mesh);
    };
  } else {
    const entities = [];
    for (let i = 0; i < count; i++) {
      const mesh = new THREE.Mesh(geometry, material);
      mesh.position.copy(place(i, v));
      scene.add(mesh);
      entities.push(new AmbientCubeEntity(mesh).setCube(cube));
    }
    setAll = (result) => entities.forEach((e) => e.setLighting(result));
  }
  const camera = new THREE.OrthographicCamera(-side / 2, side / 2, side / 2, -side / 2, 0.1, 100);
  camera.position.set(0, 0, 10);
  const gl = renderer.getContext();
  const pixel = new Uint8Array(4);
  const at = Math.floor(size / side / 2); // the centre of the first sphere
  const sync = () => gl.readPixels(at, at, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  const time = () => {
    renderer.render(scene, camera);
    sync();
    const t0 = performance.now();
    for (let f = 0; f < frames; f++) {
      renderer.render(scene, camera);
      sync();
    }
    return (performance.now() - t0) / frames;
  };
  const noLightsMs = time(); // the cube alone (instanced: no texture yet, the 1x1 default)
  setAll(none);
  const zeroLightsMs = time(); // count 0 in the block / texture
  const t0 = performance.now();
  setAll(r);
  const fillMs = performance.now() - t0;
  const fourLightsMs = time();
  const centre = Array.from(pixel);
  disposeRenderer(renderer);
  return { path, count, frames, size, triangles: count * geometry.index.count / 3, noLightsMs, zeroLightsMs, fourLightsMs,
    fillMs, textureBytes: texture ? texture.data.byteLength : 0, centre };
}

/**
 * A real 1.1 sidecar with a switchable light: a sphere entity beside the light of `targetname` (a few offsets tried
 * until the lamp is one of its local lights), rendered with the lamp on, then switched off with
 * `lightStyles.setOn(targetname, false)` and `entity.refresh(sidecar)`, then on again.
 */
async function renderStyleSwitch({ url, targetname, scale, offsets }) {
  const sidecar = await new AmbientSidecarLoader().loadAsync(url);
  const size = 2 * CELL_PX;
  const renderer = makeRenderer(size, size);
  const scene = new THREE.Scene();
  const mesh = new THREE.Mesh(new THREE.SphereGeometry(RADIUS, 160, 120), patchAmbientCubeMaterial(makeMaterial('lambert')));
  scene.add(mesh);
  const entity = new AmbientCubeEntity(mesh, { scale });
  const { styles, style, lamp, origin, offset } = placeBesideLamp(sidecar, targetname, entity, mesh, offsets, scale);
  const camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 100);
  aimFromLamp(camera, mesh, origin, scale);
  const views = [];
  const shot = (name, relit) => {
    renderer.render(scene, camera);
    views.push({
      name, relit, pixels: readPixels(renderer), ...cameraOf(camera),
      spheres: [{ row: 0, col: 0, label: `${name}`, kind: 'lambert', center: mesh.position.toArray(), radius: RADIUS,
        cube: Array.from(entity.cube), lighting: resultToJson(entity.lighting), scale, index: Array.from(entity.lighting.index),
        styleValue: styles.values[style] }],
    });
  };
  shot('on', false);
  styles.setOn(targetname, false);
  shot('off', entity.refresh(sidecar));
  const version = styles.version;
  styles.setValue(style === 10 ? 11 : 10, 0.5); // a style the entity may not touch
  const unrelated = entity.refresh(sidecar);
  styles.setOn(targetname, true);
  shot('on again', entity.refresh(sidecar));
  const gl = renderer.getContext();
  const result = { lamp, style, origin, offset, views, unrelatedRelit: unrelated, versionAfterOff: version, glError: gl.getError(),
    touched: Array.from(entity.lighting.styleMask) };
  disposeRenderer(renderer);
  return result;
}

window.leafcubeTest = {
  renderGrid, renderLights, renderStyleSwitch, timeLocalLights, naiveSharedUniform, instancedWithoutAttributesThrows, REVISION: THREE.REVISION,
};
window.leafcubeTestReady = true;
