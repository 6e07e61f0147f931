/**
 * The leafcube viewer (`make view MAP=...`): a map's ambient samples as small spheres, each lit by its own cube
 * (one InstancedMesh, a cube per instance), and a test object lit live by the client (an AmbientCubeEntity) with
 * its leaf, whether that leaf is solid ("in solid": outside the map or inside a wall, format 1.2), lit flag and cube
 * on screen. With a format 1.1 sidecar that has world lights, the test object is lit by
 * the folded cube and up to four local lights: the map's lights are drawn as small grey dots, the chosen local
 * lights as coloured markers joined to the object (the sun as an arrow pointing at it), listed in the HUD (index,
 * type, colour, score); light styles can be animated (L) and the selected one switched (K, [ ]). The scene is in
 * metres: every position goes through `threeToSourcePosition(..., SOURCE_UNITS_PER_METRE)` before a lookup.
 *
 * URL parameters: `sidecar` (the sidecar folder URL, default /sidecar/), `exposure` (default 1: no tone mapping, the
 * exact linear -> sRGB values), `animate=0` to start with the light styles still.
 *
 * `main` puts the parts together in this order: the view (renderer, scene, camera), the samples, the probe, the
 * lights display, the start position (and the orbit controls), the probe's moves, the HUD, the key and pointer
 * bindings, and the frame loop. `window.leafcubeViewer` (`state`) is what the browser test reads.
 */

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import {
  AmbientCubeEntity,
  AmbientSidecarLoader,
  SOURCE_UNITS_PER_METRE,
  describeLocalLight,
  patchAmbientCubeMaterial,
  setInstanceCube,
  setupInstanceCubes,
  sourceToThreeDirection,
  sourceToThreePosition,
} from 'leafcube-client';

/** @typedef {import('leafcube-client').AmbientSidecar} AmbientSidecar */

const SCALE = SOURCE_UNITS_PER_METRE; // Source units per scene unit (metres)
const FACE_NAMES = ['+X', '-X', '+Y', '-Y', '+Z', '-Z'];
const params = new URLSearchParams(location.search);
const hud = /** @type {HTMLElement} */ (document.getElementById('hud'));

const state = {
  ready: false,
  /** @type {string | null} */
  error: null,
  /** @type {AmbientSidecar | null} */
  sidecar: null,
  /** @type {AmbientCubeEntity | null} */
  entity: null,
  sampleCount: 0,
  moves: 0,
  /** Re-lightings caused by light styles (entity.refresh). */
  styleRelights: 0,
  /** Local lights of the test object's last lighting. */
  localLights: 0,
  /** Whether the test object's leaf is solid (sidecar.isSolidLeaf; never before format 1.2). */
  solid: false,
  animateStyles: params.get('animate') !== '0',
  /** @type {(x: number, y: number, z: number) => void} */
  moveToSource: () => {},
};
/** @type {any} */ (window).leafcubeViewer = state;

try {
  await main();
} catch (e) {
  state.error = e instanceof Error ? e.message : String(e);
  hud.textContent = `leafcube viewer: ${state.error}`;
  throw e;
}

async function main() {
  const url = params.get('sidecar') ?? '/sidecar/';
  const sidecar = await new AmbientSidecarLoader().loadAsync(url);
  state.sidecar = sidecar;

  const view = setUpView();
  const samples = addSamples(view.scene, sidecar);
  state.sampleCount = samples.count;
  const probe = addProbe(view.scene);
  state.entity = probe.entity;
  const lights = addLightsDisplay(view.scene, sidecar);
  const controls = placeAtStart(sidecar, view, probe, samples);
  /** The UI's state: the style K switches. */
  const ui = { selectedStyle: 0 };
  const showHud = () => renderHud(sidecar, url, view, samples, probe, lights, ui);
  const showLights = () => lights.show(probe.entity);
  const moves = setUpMoves(sidecar, view, controls, probe, () => {
    showLights();
    showHud();
  });
  /** Re-lights the test object when a style its lighting touched changed (cheap otherwise). */
  const relightForStyles = () => {
    if (probe.entity.refresh(sidecar)) {
      state.styleRelights++;
      showLights();
      showHud();
    }
  };
  const keys = bindKeys(sidecar, view, probe, lights, ui, showHud, relightForStyles);
  bindPointer(view, samples);
  bindResize(view);
  startFrameLoop(sidecar, view, controls, lights, keys, moves, relightForStyles);

  moves.moved();
  state.ready = true;
}

// --- set-up: renderer, scene, camera --------------------------------------------------------------------------------

/**
 * The renderer (its canvas added to the page), the scene, the camera, and the exposure (`?exposure=`; 1: no tone
 * mapping).
 */
function setUpView() {
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  renderer.setSize(window.innerWidth, window.innerHeight);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  const view = {
    renderer,
    scene: new THREE.Scene(),
    camera: new THREE.PerspectiveCamera(60, window.innerWidth / window.innerHeight, 0.01, 2000),
    exposure: Number(params.get('exposure') ?? 1) || 1,
    /** Applies `exposure`: linear tone mapping times it, or none at 1 (exact). */
    applyExposure() {
      renderer.toneMapping = view.exposure === 1 ? THREE.NoToneMapping : THREE.LinearToneMapping;
      renderer.toneMappingExposure = view.exposure;
    },
  };
  view.applyExposure();
  document.body.appendChild(renderer.domElement);
  view.scene.background = new THREE.Color(0x161616);
  return view;
}

/** @typedef {ReturnType<typeof setUpView>} View */

// --- the samples: one sphere per ambient sample, its own decoded cube -------------------------------------------------

/**
 * One InstancedMesh sphere per ambient sample, at its Source position, lit by its own cube.
 * @param {THREE.Scene} scene
 * @param {AmbientSidecar} sidecar
 */
function addSamples(scene, sidecar) {
  const { leafAmbient, leafBounds, samplePositions, sampleColors, sampleExponents } = sidecar.arrays;
  const S = sidecar.counts.samples;
  const source = new Float64Array(3 * S); // Source positions
  const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(3 / SCALE, 16, 10), material, Math.max(S, 1));
  mesh.count = S;
  setupInstanceCubes(mesh);
  const cube = new Float32Array(18);
  const m = new THREE.Matrix4();
  const v = new THREE.Vector3();
  for (let leaf = 0; leaf < sidecar.counts.leafs; leaf++) {
    const src = leafAmbient[3 * leaf];
    if (src !== leaf) continue; // each sample once: with the leaf that owns it
    const first = leafAmbient[3 * leaf + 1];
    const count = leafAmbient[3 * leaf + 2];
    const b = 6 * leaf;
    for (let s = first; s < first + count; s++) {
      for (let a = 0; a < 3; a++) {
        const lo = leafBounds[b + a];
        source[3 * s + a] = lo + (samplePositions[3 * s + a] / 255) * (leafBounds[b + 3 + a] - lo);
      }
      for (let j = 0; j < 18; j++) cube[j] = sampleColors[18 * s + j] * 2 ** sampleExponents[6 * s + ((j / 3) | 0)];
      setInstanceCube(mesh, s, cube);
      sourceToThreePosition(source[3 * s], source[3 * s + 1], source[3 * s + 2], v, SCALE);
      mesh.setMatrixAt(s, m.makeTranslation(v.x, v.y, v.z));
    }
  }
  mesh.instanceMatrix.needsUpdate = true;
  mesh.computeBoundingSphere();
  scene.add(mesh);
  return { mesh, source, count: S };
}

/** @typedef {ReturnType<typeof addSamples>} Samples */

// --- the probe: a sphere and a box beside it, one entity, lit at the sphere's centre ----------------------------------

/**
 * The test object (its two materials, Lambert and Standard, switched by M), its entity, and the box showing its leaf.
 * @param {THREE.Scene} scene
 */
function addProbe(scene) {
  const lambert = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  const standard = patchAmbientCubeMaterial(new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 1, metalness: 0 }));
  const group = new THREE.Group();
  /** @type {THREE.Mesh<THREE.BufferGeometry, THREE.Material>} */
  const ball = new THREE.Mesh(new THREE.SphereGeometry(12 / SCALE, 64, 32), lambert);
  /** @type {THREE.Mesh<THREE.BufferGeometry, THREE.Material>} */
  const box = new THREE.Mesh(new THREE.BoxGeometry(10 / SCALE, 10 / SCALE, 10 / SCALE), lambert);
  box.position.set(20 / SCALE, 0, 0);
  group.add(ball, box);
  scene.add(group);
  const entity = new AmbientCubeEntity(group, { scale: SCALE });
  entity.setLightingOrigin({ x: 0, y: 0, z: 0 }, 'local'); // the sphere's centre, like an MDL illumposition

  const leafBox = new THREE.Box3();
  const leafHelper = new THREE.Box3Helper(leafBox, 0x44aaff);
  scene.add(leafHelper);
  return {
    group,
    ball,
    box,
    lambert,
    standard,
    entity,
    leafBox,
    leafHelper,
    /** Whether the probe shows the Lambert material (else Standard). */
    isLambert: () => ball.material === lambert,
    /** Switches both meshes between Lambert and Standard. */
    switchMaterial() {
      const next = ball.material === lambert ? standard : lambert;
      ball.material = next;
      box.material = next;
    },
  };
}

/** @typedef {ReturnType<typeof addProbe>} Probe */

// --- world lights (format 1.1): every light a grey dot; the test object's local lights as markers ---------------------

/**
 * The map's lights as grey dots (when it has any) and four markers for the probe's local lights.
 * @param {THREE.Scene} scene
 * @param {AmbientSidecar} sidecar
 */
function addLightsDisplay(scene, sidecar) {
  const hasLights = sidecar.hasLights === true;
  const lightCount = hasLights ? sidecar.lightCount : 0;
  const v = new THREE.Vector3();
  if (lightCount > 0) {
    const lightParams = /** @type {Float32Array} */ (sidecar.arrays.lightParams); // a 1.1 sidecar's
    const lightInfo = /** @type {Int32Array} */ (sidecar.arrays.lightInfo);
    const dots = new Float32Array(3 * lightCount);
    for (let j = 0; j < lightCount; j++) {
      if (lightInfo[3 * j] === 3) continue; // the sun has no position (left at the origin, hidden below)
      sourceToThreePosition(lightParams[16 * j], lightParams[16 * j + 1], lightParams[16 * j + 2], v, SCALE);
      dots.set([v.x, v.y, v.z], 3 * j);
    }
    const dotGeometry = new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(dots, 3));
    scene.add(new THREE.Points(dotGeometry, new THREE.PointsMaterial({ color: 0x888888, size: 4, sizeAttenuation: false })));
  }
  const markers = [0, 1, 2, 3].map(() => {
    const marker = new THREE.Mesh(new THREE.OctahedronGeometry(4 / SCALE), new THREE.MeshBasicMaterial({ color: 0xffffff }));
    const line = new THREE.Line(new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3)),
      new THREE.LineBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.6 }));
    const arrow = new THREE.ArrowHelper(new THREE.Vector3(0, -1, 0), new THREE.Vector3(), 60 / SCALE, 0xffffff, 15 / SCALE, 8 / SCALE);
    marker.visible = line.visible = arrow.visible = false;
    scene.add(marker, line, arrow);
    return { marker, line, arrow };
  });
  const lightColour = new THREE.Color();
  const sunDirection = new THREE.Vector3();

  /**
   * Shows the entity's local lights (markers, lines to its lighting origin, the sun's arrow).
   * @param {AmbientCubeEntity} entity
   */
  function show(entity) {
    const r = entity.lighting;
    state.localLights = r.count;
    const o = entity.worldOrigin;
    for (let i = 0; i < 4; i++) {
      const { marker, line, arrow } = markers[i];
      marker.visible = line.visible = arrow.visible = false;
      if (i >= r.count) continue;
      const c = r.color;
      const peak = Math.max(c[3 * i], c[3 * i + 1], c[3 * i + 2], 1e-9);
      lightColour.setRGB(c[3 * i] / peak, c[3 * i + 1] / peak, c[3 * i + 2] / peak, THREE.LinearSRGBColorSpace);
      if (r.type[i] === 3) {
        // The sun: an arrow ending at the object along the light's travel direction.
        sourceToThreeDirection(r.direction[3 * i], r.direction[3 * i + 1], r.direction[3 * i + 2], sunDirection);
        arrow.setDirection(sunDirection);
        arrow.position.copy(o).addScaledVector(sunDirection, -60 / SCALE);
        arrow.setColor(lightColour);
        arrow.visible = true;
        continue;
      }
      sourceToThreePosition(r.position[3 * i], r.position[3 * i + 1], r.position[3 * i + 2], marker.position, SCALE);
      marker.material.color.copy(lightColour);
      marker.visible = true;
      const a = line.geometry.attributes.position;
      a.setXYZ(0, o.x, o.y, o.z);
      a.setXYZ(1, marker.position.x, marker.position.y, marker.position.z);
      a.needsUpdate = true;
      line.geometry.computeBoundingSphere();
      line.material.color.copy(lightColour);
      line.visible = true;
    }
  }

  return { hasLights, lightCount, styleEntries: sidecar.lightStyles?.styles ?? [], show };
}

/** @typedef {ReturnType<typeof addLightsDisplay>} LightsDisplay */

// --- the start position and the probe's moves -----------------------------------------------------------------------

/**
 * The probe's start (Source units): 24 units above the sample in the middle of the list, unless that point is in a
 * solid leaf (format 1.2: above the map, inside a wall; the old one-cube-per-leaf layouts put a sample at every
 * leaf's corner, solid ones too). Then the centre of the open, lit leaf nearest the middle of all of them whose
 * centre is in an open leaf; the map's origin without samples.
 * @param {AmbientSidecar} sidecar
 * @param {Samples} samples
 * @returns {[number, number, number]}
 */
function startPosition(sidecar, samples) {
  const { count, source: src } = samples;
  if (count === 0) return [0, 0, 0];
  const s = count >> 1;
  /** @type {[number, number, number]} */
  const above = [src[3 * s], src[3 * s + 1], src[3 * s + 2] + 24];
  if (!sidecar.isSolidLeaf(sidecar.findLeaf(...above))) return above;
  const { leafBounds, leafAmbient } = sidecar.arrays;
  const centre = (/** @type {number} */ leaf, /** @type {number} */ a) => (leafBounds[6 * leaf + a] + leafBounds[6 * leaf + 3 + a]) / 2;
  /** @type {number[]} */
  const open = [];
  for (let leaf = 0; leaf < sidecar.counts.leafs; leaf++) {
    if (!sidecar.isSolidLeaf(leaf) && leafAmbient[3 * leaf + 2] > 0) open.push(leaf);
  }
  const median = [0, 1, 2].map((a) => {
    const values = open.map((leaf) => centre(leaf, a)).sort((x, y) => x - y);
    return values.length > 0 ? values[values.length >> 1] : 0;
  });
  const distance = (/** @type {number} */ leaf) => [0, 1, 2].reduce((d, a) => d + (centre(leaf, a) - median[a]) ** 2, 0);
  open.sort((x, y) => distance(x) - distance(y) || x - y);
  for (const leaf of open) {
    /** @type {[number, number, number]} */
    const at = [centre(leaf, 0), centre(leaf, 1), centre(leaf, 2)];
    if (!sidecar.isSolidLeaf(sidecar.findLeaf(...at))) return at;
  }
  return above;
}

/**
 * Puts the probe at {@link startPosition} and the camera near it, and creates the orbit controls around it.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {Probe} probe
 * @param {Samples} samples
 */
function placeAtStart(sidecar, view, probe, samples) {
  const start = new THREE.Vector3();
  sourceToThreePosition(...startPosition(sidecar, samples), start, SCALE);
  probe.group.position.copy(start);
  view.camera.position.copy(start).add(new THREE.Vector3(1.2, 0.8, 1.6));
  const controls = new OrbitControls(view.camera, view.renderer.domElement);
  controls.target.copy(start);
  controls.update();
  return controls;
}

/**
 * The probe's moves: `moved` looks it up again (and shows its leaf's box, then calls `onMoved`), `moveBy` moves it
 * (scene metres) with the camera, and `state.moveToSource` moves it to a Source position.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {OrbitControls} controls
 * @param {Probe} probe
 * @param {() => void} onMoved
 */
function setUpMoves(sidecar, view, controls, probe, onMoved) {
  const { leafBounds } = sidecar.arrays;
  const { entity } = probe;
  const moved = () => {
    entity.update(sidecar);
    state.moves++;
    const leaf = entity.leaf;
    state.solid = sidecar.isSolidLeaf(leaf);
    const b = 6 * leaf;
    const lo = sourceToThreePosition(leafBounds[b], leafBounds[b + 1], leafBounds[b + 2], new THREE.Vector3(), SCALE);
    const hi = sourceToThreePosition(leafBounds[b + 3], leafBounds[b + 4], leafBounds[b + 5], new THREE.Vector3(), SCALE);
    probe.leafBox.makeEmpty().expandByPoint(lo).expandByPoint(hi);
    onMoved();
  };
  /** @param {THREE.Vector3} d */
  const moveBy = (d) => {
    probe.group.position.add(d);
    view.camera.position.add(d);
    controls.target.add(d);
    moved();
  };
  const delta = new THREE.Vector3();
  state.moveToSource = (x, y, z) => {
    sourceToThreePosition(x, y, z, delta, SCALE).sub(probe.group.position);
    moveBy(delta);
  };
  return { moved, moveBy };
}

/** @typedef {ReturnType<typeof setUpMoves>} Moves */

// --- the UI panel (HUD) ---------------------------------------------------------------------------------------------

/**
 * Writes the HUD: the map, the probe's position, leaf ("in solid" when the leaf is solid), lit flag, material and
 * cube, and with lights its local lights, the styles it touched and the style K switches.
 * @param {AmbientSidecar} sidecar
 * @param {string} url
 * @param {View} view
 * @param {Samples} samples
 * @param {Probe} probe
 * @param {LightsDisplay} lights
 * @param {{ selectedStyle: number }} ui
 */
function renderHud(sidecar, url, view, samples, probe, lights, ui) {
  const { entity } = probe;
  const { exposure } = view;
  /** @param {number} x linear */
  const srgb = (x) => {
    const c = Math.min(Math.max(x * exposure, 0), 1);
    return Math.round(255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * c ** (1 / 2.4) - 0.055));
  };
  const p = entity.sourceOrigin;
  const lines = [
    `map      ${sidecar.manifest?.source?.fileName ?? url}`,
    `samples  ${samples.count}   leafs ${sidecar.counts.leafs}   flavour ${sidecar.manifest?.lighting?.flavour ?? '-'}`,
    `origin   Source (${p.x.toFixed(1)}, ${p.y.toFixed(1)}, ${p.z.toFixed(1)})`,
    `leaf     ${entity.leaf}   ${sidecar.isSolidLeaf(entity.leaf) ? 'in solid   ' : ''}lit ${entity.lit}`,
    `material ${probe.isLambert() ? 'MeshLambertMaterial' : 'MeshStandardMaterial (roughness 1)'}` +
      `   tone mapping ${exposure === 1 ? 'none (exact)' : `linear x${exposure}`}`,
    `cube (linear, Source faces${lights.hasLights ? ', ambient + folded lights' : ''}):`,
  ];
  let html = lines.map(escapeHtml).join('\n');
  for (let f = 0; f < 6; f++) {
    const r = entity.cube[3 * f];
    const g = entity.cube[3 * f + 1];
    const bl = entity.cube[3 * f + 2];
    html += `\n  <span class="sw" style="background: rgb(${srgb(r)}, ${srgb(g)}, ${srgb(bl)})"></span>${FACE_NAMES[f]}  ` +
      `${r.toFixed(4)} ${g.toFixed(4)} ${bl.toFixed(4)}`;
  }
  if (lights.hasLights) html += lightsHud(sidecar, entity, lights, ui);
  hud.innerHTML = html;
}

/**
 * The HUD's lines about world lights (each starting with a newline).
 * @param {AmbientSidecar} sidecar
 * @param {AmbientCubeEntity} entity
 * @param {LightsDisplay} lights
 * @param {{ selectedStyle: number }} ui
 */
function lightsHud(sidecar, entity, lights, ui) {
  const r = entity.lighting;
  let html = `\n${escapeHtml(`local    ${r.count} of ${r.candidates} candidates (folded ${r.folded}), ${lights.lightCount} lights in the map`)}`;
  for (let i = 0; i < r.count; i++) {
    const c = r.color;
    const peak = Math.max(c[3 * i], c[3 * i + 1], c[3 * i + 2], 1e-9);
    html += `\n  <span class="sw" style="background: rgb(${[0, 1, 2].map((k) => Math.round(255 * c[3 * i + k] / peak)).join(', ')})"></span>` +
      escapeHtml(describeLocalLight(r, i));
  }
  const styles = sidecar.lightStyles;
  const touched = [];
  for (let st = 1; st < 64; st++) if ((r.styleMask[st >> 5] >>> (st & 31)) & 1) touched.push(`${st}=${styles.values[st].toFixed(2)}`);
  html += `\n${escapeHtml(`styles   ${state.animateStyles ? 'animated' : 'still'} (L)   touched ${touched.join(' ') || 'none'}   re-lit ${state.styleRelights}x`)}`;
  if (lights.styleEntries.length > 0) {
    const e = lights.styleEntries[ui.selectedStyle];
    html += `\n${escapeHtml(`switch   [ ] style ${e.style} "${e.pattern.slice(0, 16)}" ${e.targetnames.join(', ') || '(unnamed)'}: ` +
      `${styles.values[e.style] > 0 ? 'on' : 'off'} (K)`)}`;
  }
  return html;
}

// --- input: keys, the pointer, the window size ----------------------------------------------------------------------

/**
 * The key bindings (M, +/-, B, L, [ ], K); returns the set of keys held down (for WASD / R / F and shift, read by
 * the frame loop).
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {Probe} probe
 * @param {LightsDisplay} lights
 * @param {{ selectedStyle: number }} ui
 * @param {() => void} showHud
 * @param {() => void} relightForStyles
 * @returns {Set<string>}
 */
function bindKeys(sidecar, view, probe, lights, ui, showHud, relightForStyles) {
  const keys = new Set();
  const { styleEntries } = lights;
  window.addEventListener('keydown', (e) => {
    keys.add(e.code);
    if (e.code === 'KeyM') {
      probe.switchMaterial();
      showHud();
    } else if (e.code === 'Equal' || e.code === 'NumpadAdd') {
      view.exposure *= 2;
      view.applyExposure();
      showHud();
    } else if (e.code === 'Minus' || e.code === 'NumpadSubtract') {
      view.exposure = Math.max(1, view.exposure / 2);
      view.applyExposure();
      showHud();
    } else if (e.code === 'KeyB') {
      probe.leafHelper.visible = !probe.leafHelper.visible;
    } else if (e.code === 'KeyL' && lights.hasLights) {
      state.animateStyles = !state.animateStyles;
      showHud();
    } else if ((e.code === 'BracketLeft' || e.code === 'BracketRight') && styleEntries.length > 0) {
      ui.selectedStyle = (ui.selectedStyle + (e.code === 'BracketRight' ? 1 : styleEntries.length - 1)) % styleEntries.length;
      showHud();
    } else if (e.code === 'KeyK' && styleEntries.length > 0) {
      const st = styleEntries[ui.selectedStyle].style;
      sidecar.lightStyles.setOn(st, !(sidecar.lightStyles.values[st] > 0));
      relightForStyles();
    }
  });
  window.addEventListener('keyup', (e) => keys.delete(e.code));
  window.addEventListener('blur', () => keys.clear());
  return keys;
}

/**
 * A click (not a drag, which orbits) on a sample moves the probe just above it.
 * @param {View} view
 * @param {Samples} samples
 */
function bindPointer(view, samples) {
  const { renderer, camera } = view;
  const raycaster = new THREE.Raycaster();
  const pointer = new THREE.Vector2();
  /** @type {number[] | null} */
  let downAt = null;
  renderer.domElement.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
  renderer.domElement.addEventListener('pointerup', (e) => {
    if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4) return; // a drag orbits
    pointer.set((e.clientX / window.innerWidth) * 2 - 1, -(e.clientY / window.innerHeight) * 2 + 1);
    raycaster.setFromCamera(pointer, camera);
    const hit = raycaster.intersectObject(samples.mesh, false)[0];
    if (hit && hit.instanceId !== undefined) {
      const s = hit.instanceId;
      state.moveToSource(samples.source[3 * s], samples.source[3 * s + 1], samples.source[3 * s + 2] + 16);
    }
  });
}

/** @param {View} view */
function bindResize(view) {
  window.addEventListener('resize', () => {
    view.camera.aspect = window.innerWidth / window.innerHeight;
    view.camera.updateProjectionMatrix();
    view.renderer.setSize(window.innerWidth, window.innerHeight);
  });
}

// --- the frame loop -------------------------------------------------------------------------------------------------

/**
 * Every frame: advances the light styles when animated (re-lighting the probe when a style it touched changed),
 * moves the probe with the keys held (WASD in the camera's horizontal plane, R / F up and down, shift faster; a
 * lookup only when it moves), and renders.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {OrbitControls} controls
 * @param {LightsDisplay} lights
 * @param {Set<string>} keys
 * @param {Moves} moves
 * @param {() => void} relightForStyles
 */
function startFrameLoop(sidecar, view, controls, lights, keys, moves, relightForStyles) {
  const { renderer, scene, camera } = view;
  const forward = new THREE.Vector3();
  const right = new THREE.Vector3();
  const delta = new THREE.Vector3();
  let last = performance.now();
  const start0 = last;
  renderer.setAnimationLoop((now) => {
    if (lights.hasLights && state.animateStyles && sidecar.lightStyles.advance((now - start0) / 1000)) relightForStyles();
    const dt = Math.min(Math.max((now - last) / 1000, 0), 0.1);
    last = now;
    const speed = (keys.has('ShiftLeft') || keys.has('ShiftRight') ? 8 : 2) * dt; // metres per second
    camera.getWorldDirection(forward);
    forward.y = 0;
    if (forward.lengthSq() < 1e-8) forward.set(0, 0, -1);
    forward.normalize();
    right.crossVectors(forward, camera.up).normalize();
    delta.set(0, 0, 0);
    if (keys.has('KeyW')) delta.addScaledVector(forward, speed);
    if (keys.has('KeyS')) delta.addScaledVector(forward, -speed);
    if (keys.has('KeyD')) delta.addScaledVector(right, speed);
    if (keys.has('KeyA')) delta.addScaledVector(right, -speed);
    if (keys.has('KeyR')) delta.y += speed;
    if (keys.has('KeyF')) delta.y -= speed;
    if (delta.lengthSq() > 0) moves.moveBy(delta); // the lookup runs only when the probe moves
    controls.update();
    renderer.render(scene, camera);
  });
}

/** @param {string} s */
function escapeHtml(s) {
  return s.replace(/[&<>]/g, (c) => /** @type {Record<string, string>} */ ({ '&': '&amp;', '<': '&lt;', '>': '&gt;' })[c]);
}
