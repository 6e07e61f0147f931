/**
 * The page of webgpu.test.mjs: spheres lit by leafcube's node materials (leafcube-client/webgpu) under
 * WebGPURenderer, on its WebGPU backend or its WebGL2 one (forceWebGL), rendered into a RenderTarget (canvas
 * presentation is broken headless) and read back. Expected values are computed on the Node side.
 */

import * as THREE from 'three/webgpu';
import { PI, vec3 } from 'three/tsl';
import {
  AmbientCubeEntity,
  AmbientSidecarLoader,
  createLightingResult,
  setInstanceLighting,
  setupInstanceLights,
} from 'leafcube-client';
import {
  LeafcubeLambertNodeMaterial,
  LeafcubePhongNodeMaterial,
  LeafcubePhysicalNodeMaterial,
  LeafcubeStandardNodeMaterial,
} from 'leafcube-client/webgpu';
import { RADIUS, aimFromLamp, cameraOf, cellCenter, gridCamera, handLighting, placeBesideLamp, resultToJson, toBase64 } from './common.js';

const KINDS = {
  lambert: () => new LeafcubeLambertNodeMaterial({ color: 0xffffff }),
  phong: () => new LeafcubePhongNodeMaterial({ color: 0xffffff, specular: 0x000000, shininess: 0 }),
  standard: () => new LeafcubeStandardNodeMaterial({ color: 0xffffff, roughness: 1, metalness: 0 }),
  physical: () => new LeafcubePhysicalNodeMaterial({ color: 0xffffff, roughness: 1, metalness: 0 }),
  // The local lights through the model's direct term (specular highlights): the parameters webgpu.test.mjs's
  // CPU reference assumes (SPECULAR there).
  phongSpecular: () => new LeafcubePhongNodeMaterial({ color: 0xffffff, specular: new THREE.Color(0.3, 0.3, 0.3),
    shininess: 40, localLightSpecular: true }),
  standardSpecular: () => new LeafcubeStandardNodeMaterial({ color: 0xffffff, roughness: 0.35, metalness: 0, localLightSpecular: true }),
  physicalSpecular: () => new LeafcubePhysicalNodeMaterial({ color: 0xffffff, roughness: 0.35, metalness: 0, localLightSpecular: true }),
  // Negative controls of the notes' pitfalls:
  // no marker lighting node: with no scene light three never builds the lighting model (black);
  noMarker: () => {
    const m = new LeafcubeLambertNodeMaterial({ color: 0xffffff });
    m.setupMaterialLightings = (builder) => THREE.MeshLambertNodeMaterial.prototype.setupMaterialLightings.call(m, builder);
    return m;
  },
  // no Node-valued property: three skips the per-object update of a static mesh (stale values after a change);
  noNodeProperty: () => {
    const m = new LeafcubeLambertNodeMaterial({ color: 0xffffff });
    m.leafcubeValuesNode = null;
    return m;
  },
};

/** A lighting node that adds nothing (so that three builds the lighting model with no scene light). */
class ControlMarkerNode extends THREE.LightingNode {
  static get type() {
    return 'ControlMarkerNode';
  }

  setup() {
    return undefined;
  }
}

/** The constant irradiance of the program-cache control (linear rgb on every face). */
const CONTROL_CUBE = [0.5, 0.25, 0.125];

/**
 * The program cache control: a plain subclass of MeshLambertNodeMaterial whose lighting model's indirect term is a
 * constant, written as the notes' pitfall has it, without a type of its own. Its cache key is three's
 * MeshLambertNodeMaterial's, so when a plain one is drawn first it gets that program (unlit); `ownType` is the fix.
 */
function controlMaterial(ownType) {
  class Naive extends THREE.MeshLambertNodeMaterial {
    setupMaterialLightings(builder) {
      return [...super.setupMaterialLightings(builder), new ControlMarkerNode()];
    }

    setupLightingModel(builder) {
      const model = super.setupLightingModel(builder);
      const indirect = model.indirect;
      model.indirect = (b) => {
        b.context.irradiance.assign(vec3(...CONTROL_CUBE).mul(PI));
        indirect.call(model, b);
      };
      return model;
    }
  }
  class OwnType extends Naive {
    static get type() {
      return 'LeafcubeControlOwnType';
    }
  }
  return ownType ? new OwnType({ color: 0xffffff }) : new Naive({ color: 0xffffff });
}

async function makeRenderer(backend) {
  const renderer = new THREE.WebGPURenderer({ antialias: false, forceWebGL: backend === 'webgl' });
  await renderer.init();
  renderer.toneMapping = THREE.NoToneMapping;
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  renderer.setClearColor(0x000000, 1);
  return renderer;
}

/**
 * One readback of a render target in readPixels order (bottom row first), whatever the backend.
 * @param {any} renderer
 * @param {any} target
 */
async function readTarget(renderer, target) {
  const { width, height } = target;
  const data = new Uint8Array(await renderer.readRenderTargetPixelsAsync(target, 0, 0, width, height));
  let rows = data;
  if (renderer.backend.isWebGPUBackend === true) {
    // WebGPU rows come top-down: flip them to GL's order (the comparison expects readPixels order).
    rows = new Uint8Array(data.length);
    const row = 4 * width;
    for (let y = 0; y < height; y++) rows.set(data.subarray(y * row, (y + 1) * row), (height - 1 - y) * row);
  }
  return { width, height, base64: toBase64(rows) };
}

/**
 * Renders a grid of spheres: `spec.rows`, each `{ kind, instanced?, share?, cells: [{ cube, lights }] }`, all of a row
 * sharing one material (odd cells Group.clone()s of one model), or one InstancedMesh per row; rows with the same
 * `share` key share one material (two InstancedMeshes, each with its own lights texture). With `spec.restyle` the grid is
 * drawn twice, the second time after every entity got the lighting of `spec.restyle` (same cell layout), nothing moved.
 * @param {any} spec
 */
async function renderGrid(spec) {
  const renderer = await makeRenderer(spec.backend);
  const cols = Math.max(...spec.rows.map((r) => r.cells.length));
  const rows = spec.rows.length;
  const cellPx = 64; // WebGPU readback rows are 256-byte aligned: 64 px
  const target = new THREE.RenderTarget(cols * cellPx, rows * cellPx, { type: THREE.UnsignedByteType });
  target.texture.colorSpace = THREE.SRGBColorSpace;
  const scene = new THREE.Scene();
  if (spec.sceneLights) {
    scene.add(new THREE.AmbientLight(0xffffff, 3)); // replaced by the cube: must not show
    scene.add(new THREE.HemisphereLight(0xff0000, 0x0000ff, 3));
  }
  const { camera, frame } = gridCamera(THREE, cols, rows, spec.direction);
  const geometry = new THREE.SphereGeometry(RADIUS, 96, 64);
  const scale = spec.scale;
  const spheres = [];
  const setters = []; // (cellsOfRow) => lighting per sphere, to re-light in place
  const shared = new Map(); // rows with the same `share` key draw with one material
  spec.rows.forEach((row, ri) => {
    const material = row.share !== undefined && shared.has(row.share) ? shared.get(row.share) : row.kind === 'naiveSameType' ? controlMaterial(false) : row.kind === 'naiveOwnType' ? controlMaterial(true)
      : row.kind === 'plainLambert' ? new THREE.MeshLambertNodeMaterial({ color: 0xffffff }) : KINDS[row.kind]();
    if (row.share !== undefined) shared.set(row.share, material);
    const centers = row.cells.map((_, ci) => cellCenter(frame, ci, ri, cols, rows));
    const record = (cells) => cells.map((cell, ci) => {
      const r = handLighting(cell.lights, cell.cube, centers[ci], frame, scale);
      return r;
    });
    if (row.instanced) {
      const mesh = new THREE.InstancedMesh(geometry.clone(), material, row.cells.length);
      mesh.frustumCulled = false;
      setupInstanceLights(mesh);
      const m4 = new THREE.Matrix4();
      centers.forEach((c, i) => mesh.setMatrixAt(i, m4.makeTranslation(c.x, c.y, c.z)));
      mesh.instanceMatrix.needsUpdate = true;
      scene.add(mesh);
      setters.push((cells) => record(cells).map((r, i) => {
        setInstanceLighting(mesh, i, r, scale);
        return r;
      }));
    } else {
      const model = new THREE.Group().add(new THREE.Mesh(geometry, material));
      const entities = centers.map((c, ci) => {
        const object = ci % 2 === 0 ? new THREE.Mesh(geometry, material) : model.clone();
        object.position.copy(c);
        object.traverse((o) => { o.frustumCulled = false; });
        scene.add(object);
        return new AmbientCubeEntity(object, { scale });
      });
      setters.push((cells) => record(cells).map((r, i) => {
        entities[i].setLighting(r);
        return r;
      }));
    }
    spheres.push(...centers.map((c, ci) => ({ row: ri, col: ci, label: `${row.kind}${row.instanced ? ' instanced' : ''} ${ci}`,
      kind: row.kind, center: c.toArray(), radius: RADIUS, scale })));
  });
  const lightAll = (rowsCells) => {
    let k = 0;
    rowsCells.forEach((cells, ri) => setters[ri](cells).forEach((r) => {
      const kind = spec.rows[ri].kind;
      if (kind === 'plainLambert') r = createLightingResult(); // three's own material, no light: black
      if (kind === 'naiveSameType' || kind === 'naiveOwnType') {
        r = createLightingResult();
        for (let j = 0; j < 18; j++) r.cube[j] = CONTROL_CUBE[j % 3];
      }
      spheres[k].cube = Array.from(r.cube);
      spheres[k].lighting = resultToJson(r);
      k++;
    }));
  };
  const views = [];
  const draw = async (name) => {
    renderer.setRenderTarget(target);
    renderer.render(scene, camera);
    renderer.setRenderTarget(null);
    views.push({ name, pixels: await readTarget(renderer, target), ...cameraOf(camera), spheres: spheres.map((s) => ({ ...s })) });
  };
  lightAll(spec.rows.map((r) => r.cells));
  await draw('first');
  if (spec.restyle) {
    lightAll(spec.restyle.map((r) => r.cells)); // a style change: new values, nothing moved
    await draw('restyled');
  }
  const result = {
    backend: renderer.backend.isWebGPUBackend === true ? 'webgpu' : 'webgl',
    revision: THREE.REVISION,
    adapter: renderer.backend.isWebGPUBackend === true ? await adapterInfo() : null,
    views,
    programs: renderer.info.programs?.length ?? null,
  };
  target.dispose();
  renderer.dispose();
  return result;
}

/**
 * A real 1.1 sidecar with a switchable light (the sample map's desk lamp): a static sphere entity beside it drawn
 * with a LeafcubeLambertNodeMaterial, with the lamp on, switched off (`lightStyles.setOn(name, false)`,
 * `entity.refresh(sidecar)`, nothing moved), and on again.
 */
async function renderStyleSwitch({ backend, url, targetname, scale, offsets }) {
  const renderer = await makeRenderer(backend);
  const sidecar = await new AmbientSidecarLoader().loadAsync(url);
  const target = new THREE.RenderTarget(128, 128, { type: THREE.UnsignedByteType });
  target.texture.colorSpace = THREE.SRGBColorSpace;
  const scene = new THREE.Scene();
  const mesh = new THREE.Mesh(new THREE.SphereGeometry(RADIUS, 96, 64), new LeafcubeLambertNodeMaterial({ color: 0xffffff }));
  scene.add(mesh);
  const entity = new AmbientCubeEntity(mesh, { scale });
  const { styles, lamp, style, origin, offset } = placeBesideLamp(sidecar, targetname, entity, mesh, offsets, scale);
  const camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.1, 100);
  aimFromLamp(camera, mesh, origin, scale);
  const views = [];
  const shot = async (name, relit) => {
    renderer.setRenderTarget(target);
    renderer.render(scene, camera);
    renderer.setRenderTarget(null);
    views.push({ name, relit, pixels: await readTarget(renderer, target), ...cameraOf(camera),
      spheres: [{ row: 0, col: 0, label: name, kind: 'lambert', center: mesh.position.toArray(), radius: RADIUS, scale,
        cube: Array.from(entity.cube), lighting: resultToJson(entity.lighting), index: Array.from(entity.lighting.index) }] });
  };
  await shot('on', false);
  styles.setOn(targetname, false);
  await shot('off', entity.refresh(sidecar));
  styles.setOn(targetname, true);
  await shot('on again', entity.refresh(sidecar));
  target.dispose();
  renderer.dispose();
  return { backend: renderer.backend.isWebGPUBackend === true ? 'webgpu' : 'webgl', lamp, style, offset, views };
}

async function adapterInfo() {
  const adapter = await navigator.gpu?.requestAdapter();
  if (!adapter) return null;
  const info = adapter.info ?? {};
  return { vendor: info.vendor, architecture: info.architecture, description: info.description, isFallbackAdapter: info.isFallbackAdapter ?? adapter.isFallbackAdapter };
}

/** Whether WebGPU gives an adapter here (without the flag it does not, and WebGPURenderer falls back to WebGL2). */
async function hasWebGPU() {
  return Boolean(navigator.gpu && (await navigator.gpu.requestAdapter()));
}

window.leafcubeWebGPU = { renderGrid, renderStyleSwitch, hasWebGPU, REVISION: THREE.REVISION };
window.leafcubeTestReady = true;
