/**
 * The leafcube viewer (`make view MAP=...`): a map's ambient samples as small spheres, each lit by its own cube
 * (one InstancedMesh, a cube per instance), and a test object lit live by the client (an AmbientCubeEntity) with
 * its leaf, lit flag and cube on screen. With a format 1.1 sidecar that has world lights, the test object is lit by
 * the folded cube and up to four local lights: the map's lights are drawn as small grey dots, the chosen local
 * lights as coloured markers joined to the object (the sun as an arrow pointing at it), listed in the HUD (index,
 * type, colour, score); light styles can be animated (L) and the selected one switched (K, [ ]). The scene is in
 * metres: every position goes through `threeToSourcePosition(..., SOURCE_UNITS_PER_METRE)` before a lookup.
 *
 * URL parameters: `sidecar` (the sidecar folder URL, default /sidecar/), `exposure` (default 1: no tone mapping, the
 * exact linear -> sRGB values), `animate=0` to start with the light styles still.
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

const SCALE = SOURCE_UNITS_PER_METRE; // Source units per scene unit (metres)
const FACE_NAMES = ['+X', '-X', '+Y', '-Y', '+Z', '-Z'];
const params = new URLSearchParams(location.search);
const hud = /** @type {HTMLElement} */ (document.getElementById('hud'));

const state = {
  ready: false,
  error: null,
  sidecar: null,
  entity: null,
  sampleCount: 0,
  moves: 0,
  /** Re-lightings caused by light styles (entity.refresh). */
  styleRelights: 0,
  /** Local lights of the test object's last lighting. */
  localLights: 0,
  animateStyles: params.get('animate') !== '0',
  /** @type {(x: number, y: number, z: number) => void} */
  moveToSource: () => {},
};
window.leafcubeViewer = state;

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

  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  renderer.setSize(window.innerWidth, window.innerHeight);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  let exposure = Number(params.get('exposure') ?? 1) || 1;
  const applyExposure = () => {
    renderer.toneMapping = exposure === 1 ? THREE.NoToneMapping : THREE.LinearToneMapping;
    renderer.toneMappingExposure = exposure;
  };
  applyExposure();
  document.body.appendChild(renderer.domElement);

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x161616);
  const camera = new THREE.PerspectiveCamera(60, window.innerWidth / window.innerHeight, 0.01, 2000);

  // --- the samples: one sphere per ambient sample, its own decoded cube -----------------------------------------
  const { leafAmbient, leafBounds, samplePositions, sampleColors, sampleExponents } = sidecar.arrays;
  const S = sidecar.counts.samples;
  state.sampleCount = S;
  const sampleSource = new Float64Array(3 * S); // Source positions
  const sampleMaterial = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  const samples = new THREE.InstancedMesh(new THREE.SphereGeometry(3 / SCALE, 16, 10), sampleMaterial, Math.max(S, 1));
  samples.count = S;
  setupInstanceCubes(samples);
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
        sampleSource[3 * s + a] = lo + (samplePositions[3 * s + a] / 255) * (leafBounds[b + 3 + a] - lo);
      }
      for (let j = 0; j < 18; j++) cube[j] = sampleColors[18 * s + j] * 2 ** sampleExponents[6 * s + ((j / 3) | 0)];
      setInstanceCube(samples, s, cube);
      sourceToThreePosition(sampleSource[3 * s], sampleSource[3 * s + 1], sampleSource[3 * s + 2], v, SCALE);
      samples.setMatrixAt(s, m.makeTranslation(v.x, v.y, v.z));
    }
  }
  samples.instanceMatrix.needsUpdate = true;
  samples.computeBoundingSphere();
  scene.add(samples);

  // --- the test object: a sphere and a box beside it, one entity, lit at the sphere's centre ---------------------
  const lambert = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  const standard = patchAmbientCubeMaterial(new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 1, metalness: 0 }));
  const probe = new THREE.Group();
  const ball = new THREE.Mesh(new THREE.SphereGeometry(12 / SCALE, 64, 32), lambert);
  const box = new THREE.Mesh(new THREE.BoxGeometry(10 / SCALE, 10 / SCALE, 10 / SCALE), lambert);
  box.position.set(20 / SCALE, 0, 0);
  probe.add(ball, box);
  scene.add(probe);
  const entity = new AmbientCubeEntity(probe, { scale: SCALE });
  entity.setLightingOrigin({ x: 0, y: 0, z: 0 }, 'local'); // the sphere's centre, like an MDL illumposition
  state.entity = entity;

  const leafBox = new THREE.Box3();
  const leafHelper = new THREE.Box3Helper(leafBox, 0x44aaff);
  scene.add(leafHelper);

  // --- world lights (format 1.1): every light a grey dot; the test object's local lights as markers ---------------
  const hasLights = sidecar.hasLights === true;
  const lightCount = hasLights ? sidecar.lightCount : 0;
  if (lightCount > 0) {
    const { lightParams, lightInfo } = sidecar.arrays;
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
  const styleEntries = sidecar.lightStyles?.styles ?? [];
  let selectedStyle = 0;
  const lightColour = new THREE.Color();
  const sunDirection = new THREE.Vector3();
  /** Shows the test object's local lights (markers, lines to its lighting origin, the sun's arrow). */
  function showLights() {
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

  // Start at the sample in the middle of the list (or the map's centre).
  const start = new THREE.Vector3();
  if (S > 0) {
    const s = S >> 1;
    sourceToThreePosition(sampleSource[3 * s], sampleSource[3 * s + 1], sampleSource[3 * s + 2] + 24, start, SCALE);
  }
  probe.position.copy(start);
  camera.position.copy(start).add(new THREE.Vector3(1.2, 0.8, 1.6));
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.copy(start);
  controls.update();

  const moved = () => {
    entity.update(sidecar);
    state.moves++;
    showLights();
    const leaf = entity.leaf;
    const b = 6 * leaf;
    const lo = sourceToThreePosition(leafBounds[b], leafBounds[b + 1], leafBounds[b + 2], new THREE.Vector3(), SCALE);
    const hi = sourceToThreePosition(leafBounds[b + 3], leafBounds[b + 4], leafBounds[b + 5], new THREE.Vector3(), SCALE);
    leafBox.makeEmpty().expandByPoint(lo).expandByPoint(hi);
    showHud();
  };

  const delta = new THREE.Vector3();
  /** Moves the probe (scene metres) and the camera with it. */
  const moveBy = (d) => {
    probe.position.add(d);
    camera.position.add(d);
    controls.target.add(d);
    moved();
  };
  state.moveToSource = (x, y, z) => {
    sourceToThreePosition(x, y, z, delta, SCALE).sub(probe.position);
    moveBy(delta);
  };

  // --- HUD ------------------------------------------------------------------------------------------------------
  const srgb = (x) => {
    const c = Math.min(Math.max(x * exposure, 0), 1);
    return Math.round(255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * c ** (1 / 2.4) - 0.055));
  };
  function showHud() {
    const p = entity.sourceOrigin;
    const lines = [
      `map      ${sidecar.manifest?.source?.fileName ?? url}`,
      `samples  ${S}   leafs ${sidecar.counts.leafs}   flavour ${sidecar.manifest?.lighting?.flavour ?? '-'}`,
      `origin   Source (${p.x.toFixed(1)}, ${p.y.toFixed(1)}, ${p.z.toFixed(1)})`,
      `leaf     ${entity.leaf}   lit ${entity.lit}`,
      `material ${ball.material === lambert ? 'MeshLambertMaterial' : 'MeshStandardMaterial (roughness 1)'}` +
        `   tone mapping ${exposure === 1 ? 'none (exact)' : `linear x${exposure}`}`,
      `cube (linear, Source faces${hasLights ? ', ambient + folded lights' : ''}):`,
    ];
    let html = lines.map(escapeHtml).join('\n');
    for (let f = 0; f < 6; f++) {
      const r = entity.cube[3 * f];
      const g = entity.cube[3 * f + 1];
      const bl = entity.cube[3 * f + 2];
      html += `\n  <span class="sw" style="background: rgb(${srgb(r)}, ${srgb(g)}, ${srgb(bl)})"></span>${FACE_NAMES[f]}  ` +
        `${r.toFixed(4)} ${g.toFixed(4)} ${bl.toFixed(4)}`;
    }
    if (hasLights) {
      const r = entity.lighting;
      html += `\n${escapeHtml(`local    ${r.count} of ${r.candidates} candidates (folded ${r.folded}), ${lightCount} lights in the map`)}`;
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
      if (styleEntries.length > 0) {
        const e = styleEntries[selectedStyle];
        html += `\n${escapeHtml(`switch   [ ] style ${e.style} "${e.pattern.slice(0, 16)}" ${e.targetnames.join(', ') || '(unnamed)'}: ` +
          `${styles.values[e.style] > 0 ? 'on' : 'off'} (K)`)}`;
      }
    }
    hud.innerHTML = html;
  }

  // --- input ----------------------------------------------------------------------------------------------------
  const keys = new Set();
  window.addEventListener('keydown', (e) => {
    keys.add(e.code);
    if (e.code === 'KeyM') {
      const next = ball.material === lambert ? standard : lambert;
      ball.material = next;
      box.material = next;
      showHud();
    } else if (e.code === 'Equal' || e.code === 'NumpadAdd') {
      exposure *= 2;
      applyExposure();
      showHud();
    } else if (e.code === 'Minus' || e.code === 'NumpadSubtract') {
      exposure = Math.max(1, exposure / 2);
      applyExposure();
      showHud();
    } else if (e.code === 'KeyB') {
      leafHelper.visible = !leafHelper.visible;
    } else if (e.code === 'KeyL' && hasLights) {
      state.animateStyles = !state.animateStyles;
      showHud();
    } else if ((e.code === 'BracketLeft' || e.code === 'BracketRight') && styleEntries.length > 0) {
      selectedStyle = (selectedStyle + (e.code === 'BracketRight' ? 1 : styleEntries.length - 1)) % styleEntries.length;
      showHud();
    } else if (e.code === 'KeyK' && styleEntries.length > 0) {
      const st = styleEntries[selectedStyle].style;
      sidecar.lightStyles.setOn(st, !(sidecar.lightStyles.values[st] > 0));
      relightForStyles();
    }
  });
  window.addEventListener('keyup', (e) => keys.delete(e.code));
  window.addEventListener('blur', () => keys.clear());

  const raycaster = new THREE.Raycaster();
  const pointer = new THREE.Vector2();
  let downAt = null;
  renderer.domElement.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
  renderer.domElement.addEventListener('pointerup', (e) => {
    if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4) return; // a drag orbits
    pointer.set((e.clientX / window.innerWidth) * 2 - 1, -(e.clientY / window.innerHeight) * 2 + 1);
    raycaster.setFromCamera(pointer, camera);
    const hit = raycaster.intersectObject(samples, false)[0];
    if (hit && hit.instanceId !== undefined) {
      const s = hit.instanceId;
      state.moveToSource(sampleSource[3 * s], sampleSource[3 * s + 1], sampleSource[3 * s + 2] + 16);
    }
  });

  window.addEventListener('resize', () => {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight);
  });

  /** Re-lights the test object when a style its lighting touched changed (cheap otherwise). */
  function relightForStyles() {
    if (entity.refresh(sidecar)) {
      state.styleRelights++;
      showLights();
      showHud();
    }
  }

  const forward = new THREE.Vector3();
  const right = new THREE.Vector3();
  let last = performance.now();
  const start0 = last;
  renderer.setAnimationLoop((now) => {
    if (hasLights && state.animateStyles && sidecar.lightStyles.advance((now - start0) / 1000)) relightForStyles();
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
    if (delta.lengthSq() > 0) moveBy(delta); // the lookup runs only when the probe moves
    controls.update();
    renderer.render(scene, camera);
  });

  moved();
  state.ready = true;
}

/** @param {string} s */
function escapeHtml(s) {
  return s.replace(/[&<>]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;' })[c]);
}
