/**
 * The leafcube viewer (`make view MAP=...`): the map's world faces lit by their own lightmaps (the `leafcube preview`
 * GLB beside the sidecar, `?world=`), its ambient samples as small spheres, each lit by its own cube
 * (one InstancedMesh, a cube per instance), and a test object lit live by the client (an AmbientCubeEntity) with
 * its leaf, whether that leaf is solid ("in solid": outside the map or inside a wall, format 1.2), lit flag and cube
 * on screen. With a format 1.1 sidecar that has world lights, the test object is lit by
 * the folded cube and up to four local lights: the map's lights are drawn as small grey dots, the chosen local
 * lights as coloured markers joined to the object (the sun as an arrow pointing at it), listed in the HUD (index,
 * type, colour, score); light styles can be animated (L) and the selected one switched (K, [ ]). The scene is in
 * metres: every position goes through `threeToSourcePosition(..., SOURCE_UNITS_PER_METRE)` before a lookup.
 *
 * The world is drawn unlit with its lightmap colours (the GLB's `_LIGHTMAP` attribute: linear light, not clamped)
 * and the same tone mapping as the entities, so the exposure control (+/-, the slider) changes both alike and their
 * brightness can be compared. With a format 1.2 sidecar that has static props, each prop is a small lit marker at its
 * origin (StaticPropInstances: lit at its lighting origin, StaticPropLighting) with a yellow line to its lighting
 * origin and a dot there; a click on a marker lists the prop in the prop panel (right, under the toggles): its index, model,
 * skin, flags (STATIC_PROP_* names), lighting origin and where it came from (stored, illumposition, fallback),
 * whether it is baked, the leaf at its lighting origin and its local lights (index, type, colour, score).
 *
 * Controls: a fly camera (WASD, Q/E down/up, shift faster, drag to look); the probe moves with the arrow keys and
 * PageUp/PageDown, a click on a surface puts it just above the point (16 units along the surface's normal), a click
 * on a sample jumps to it, a click on a prop's marker shows the prop; toggles (panel or keys 1-4) for the world, the
 * samples, wireframe and the props (off: the prop panel closes).
 *
 * URL parameters: `sidecar` (the sidecar folder URL, default /sidecar/), `world` (the preview GLB's URL; none: no
 * world), `exposure` (default 1: no tone mapping, the exact linear -> sRGB values), `animate=0` to start with the
 * light styles still.
 *
 * `main` puts the parts together in this order: the view (renderer, scene, camera), the world, the samples, the
 * probe, the lights display, the props, the start position (and the fly camera), the probe's moves, the HUD, the
 * panel, the key and pointer bindings, and the frame loop. `window.leafcubeViewer` (`state`) is what the browser
 * test reads and drives.
 */

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import {
  AmbientCubeEntity,
  AmbientSidecarLoader,
  LIGHTING_ORIGIN_FALLBACK,
  LIGHTING_ORIGIN_ILLUMPOSITION,
  LIGHTING_ORIGIN_STORED,
  SOURCE_UNITS_PER_METRE,
  STATIC_PROP_FLAGS,
  StaticPropInstances,
  describeLocalLight,
  patchAmbientCubeMaterial,
  setInstanceCube,
  setupInstanceCubes,
  staticPropMatrix,
  sourceToThreeDirection,
  sourceToThreePosition,
  threeToSourcePosition,
} from 'leafcube-client';
import { INSTANCE_CUBE_ATTRIBUTES } from '../src/three/glsl.js'; // the per-instance cube's attribute names (for the test hook)

/** @typedef {import('leafcube-client').AmbientSidecar} AmbientSidecar */

const SCALE = SOURCE_UNITS_PER_METRE; // Source units per scene unit (metres)
const FACE_NAMES = ['+X', '-X', '+Y', '-Y', '+Z', '-Z'];
const PROP_MARKER = 8; // Source units: a prop marker's half size (times the prop's scale)
const BACKGROUND = 0x161616;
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
  /** The world preview: its URL, triangles drawn, and why it is missing (null when drawn or not asked for). */
  world: { url: /** @type {string | null} */ (params.get('world')), triangles: 0, error: /** @type {string | null} */ (null) },
  /** Static props drawn as markers (0 without format 1.2 prop arrays). */
  props: 0,
  /** Why the props are not drawn (null when they are, or the sidecar has none). */
  propsError: /** @type {string | null} */ (null),
  /** The prop shown in the prop panel (a click on its marker), -1: none. */
  selectedProp: -1,
  /** The prop panel's lines (empty when no prop is selected). */
  propPanel: /** @type {string[]} */ ([]),
  /** Shows prop i in the prop panel (-1 hides it). @throws RangeError for a prop the map does not have */
  selectProp: /** @type {(i: number) => void} */ (() => {}),
  /** What the last click (or placeAt) hit: a prop, the world, a sample, or nothing. */
  lastPick: /** @type {{ kind: 'prop', prop: number } | { kind: 'world' | 'sample' | 'none' } | null} */ (null),
  /** Points the camera at prop i's origin from `distance` metres along the Source direction (dx, dy, dz). */
  lookAtProp: /** @type {(i: number, dx: number, dy: number, dz: number, distance: number) => void} */ (() => {}),
  /** Points the camera at the Source position p from `distance` metres along the Source direction (dx, dy, dz). */
  lookAtSource: /** @type {(p: number[], dx: number, dy: number, dz: number, distance: number) => void} */ (() => {}),
  /** Prop i's origin on the canvas (CSS pixels). */
  propOnScreen: /** @type {(i: number) => { x: number, y: number }} */ (() => ({ x: 0, y: 0 })),
  /** The cube (18 floats, Source faces) uploaded for prop i's marker instance, or null when it is not drawn. */
  propInstanceCube: /** @type {(i: number) => number[] | null} */ (() => null),
  /** A Source position on the canvas (CSS pixels). */
  sourceOnScreen: /** @type {(x: number, y: number, z: number) => { x: number, y: number }} */ (() => ({ x: 0, y: 0 })),
  /** What the toggles show. */
  show: { world: true, samples: true, wireframe: false, props: true },
  exposure: 1,
  /** @type {(x: number, y: number, z: number) => void} */
  moveToSource: () => {},
  /** Puts the probe above the surface under the canvas pixel (x, y) (CSS pixels); whether a surface was hit. */
  placeAt: /** @type {(x: number, y: number) => boolean} */ (() => false),
  /** The last click on the world: the surface point and its normal (Source). */
  lastPlacement: /** @type {{ hit: number[], normal: number[] } | null} */ (null),
  /** Points the camera at the probe from `distance` metres along the Source direction (dx, dy, dz). */
  lookAtProbe: /** @type {(dx: number, dy: number, dz: number, distance: number) => void} */ (() => {}),
  /** Sets a toggle (world, samples, wireframe, props) or the exposure. */
  set: /** @type {(name: string, value: boolean | number) => void} */ (() => {}),
  /** Renders a frame now and returns the canvas pixels' mean sRGB (0..255) in a box, and its non-background share. */
  readPixels: /** @type {(x: number, y: number, w: number, h: number) => { mean: number[], drawn: number }} */ (() => ({ mean: [0, 0, 0], drawn: 0 })),
  /** The probe's centre on the canvas (CSS pixels). */
  probeOnScreen: /** @type {() => { x: number, y: number }} */ (() => ({ x: 0, y: 0 })),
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
  const world = await addWorld(view.scene, state.world.url);
  const samples = addSamples(view.scene, sidecar);
  state.sampleCount = samples.count;
  const probe = addProbe(view.scene);
  state.entity = probe.entity;
  const lights = addLightsDisplay(view.scene, sidecar);
  const props = addProps(view.scene, sidecar);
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
    // The props re-lit by the styles they touched; the panel shows the selected one's new lights.
    if (props.instances !== null && props.instances.refresh() > 0 && state.selectedProp >= 0) showProp(sidecar, props, state.selectedProp);
  };
  state.selectProp = (i) => showProp(sidecar, props, i);
  const toggles = setUpToggles(view, world, samples, props, () => {
    if (!state.show.props) showProp(sidecar, props, -1);
    showHud();
  });
  const keys = bindKeys(sidecar, view, probe, lights, ui, showHud, relightForStyles, toggles);
  bindPointer(view, controls, world, samples, props, probe);
  bindResize(view);
  exposeForTests(view, controls, probe, props, toggles);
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
    /**
     * Applies `exposure`: linear tone mapping times it, or none at 1 (exact). The renderer's tone mapping applies to
     * every material that is tone mapped, the world's unlit one and the entities' alike.
     */
    applyExposure() {
      renderer.toneMapping = view.exposure === 1 ? THREE.NoToneMapping : THREE.LinearToneMapping;
      renderer.toneMappingExposure = view.exposure;
      state.exposure = view.exposure;
    },
  };
  view.applyExposure();
  document.body.appendChild(renderer.domElement);
  view.scene.background = new THREE.Color(BACKGROUND);
  return view;
}

/** @typedef {ReturnType<typeof setUpView>} View */

// --- the world: the preview GLB's faces, unlit, coloured by their lightmaps -----------------------------------------

/**
 * Loads the world preview (`leafcube preview`, in metres) and draws it with its lightmap colours: the `_lightmap`
 * attribute (linear light as VRAD stored it, not clamped) as the vertex colour of an unlit material, tone mapped like
 * the entities. A missing or broken file leaves the world out, saying why in the HUD.
 * @param {THREE.Scene} scene
 * @param {string | null} url
 */
async function addWorld(scene, url) {
  const material = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.FrontSide });
  const group = new THREE.Group();
  group.name = 'world';
  scene.add(group);
  /** @type {THREE.Mesh[]} */
  const meshes = [];
  if (url) {
    try {
      const gltf = await new GLTFLoader().loadAsync(url);
      if (gltf.asset?.extras?.units !== 'metres') throw new Error(`${url}: not in metres (leafcube preview --scale metres)`);
      gltf.scene.traverse((o) => {
        if (!(o instanceof THREE.Mesh)) return;
        const g = /** @type {THREE.BufferGeometry} */ (o.geometry);
        const light = g.getAttribute('_lightmap');
        if (light) g.setAttribute('color', light); // COLOR_0 is clamped to 0..1 for other viewers
        o.material = material;
        meshes.push(o);
        state.world.triangles += (g.index ? g.index.count : g.getAttribute('position').count) / 3;
      });
      group.add(gltf.scene);
    } catch (e) {
      state.world.error = e instanceof Error ? e.message : String(e);
    }
  }
  return { group, meshes, material };
}

/** @typedef {Awaited<ReturnType<typeof addWorld>>} World */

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

// --- static props (format 1.2): a lit marker per prop, its lighting origin, the clicked prop's panel ---------------

/** propInfo column 3's codes (LIGHTING_ORIGIN_*) in words, for the prop panel. */
const LIGHTING_ORIGIN_NAMES = Object.freeze({
  [LIGHTING_ORIGIN_STORED]: 'stored (info_lighting)',
  [LIGHTING_ORIGIN_ILLUMPOSITION]: 'illumposition (MDL)',
  [LIGHTING_ORIGIN_FALLBACK]: 'fallback (no MDL)',
});

/**
 * The SDK's name of each STATIC_PROP_FLAGS key (gamebspfile.h): `STATIC_PROP_<key>`, except that 0x1 is spelled
 * STATIC_PROP_FLAG_FADES there.
 * @param {string} key
 */
const flagName = (key) => (key === 'FADES' ? 'STATIC_PROP_FLAG_FADES' : `STATIC_PROP_${key}`);

/**
 * A prop's flags as the panel lists them: the hex value and each set bit's SDK name (an unknown bit as its hex).
 * @param {number} flags unsigned
 * @returns {string} e.g. "0x00000041 STATIC_PROP_FLAG_FADES STATIC_PROP_NO_PER_VERTEX_LIGHTING"
 */
function describePropFlags(flags) {
  const names = [];
  let rest = flags >>> 0;
  for (const [key, bit] of Object.entries(STATIC_PROP_FLAGS)) {
    if (rest & bit) names.push(flagName(key));
    rest &= ~bit;
  }
  for (let bit = 0; bit < 32; bit++) if ((rest >>> bit) & 1) names.push(`0x${(2 ** bit).toString(16)}`);
  return `0x${(flags >>> 0).toString(16).padStart(8, '0')} ${names.join(' ') || '(none)'}`;
}

/**
 * The prop panel's lines for prop i, one fact a line, as the browser test checks them against the Node client:
 * index, model path (and where its MDL was found), skin and scale, flags, origin and angles, the lighting origin and
 * its source, baked or not, the leaf at the lighting origin and its local lights (index, type, colour, score:
 * describeLocalLight, as the probe's HUD lists them).
 * @param {AmbientSidecar} sidecar
 * @param {import('leafcube-client').StaticProps} props
 * @param {import('leafcube-client').StaticPropLighting} lighting
 * @param {number} i
 * @returns {string[]}
 */
function propPanelLines(sidecar, props, lighting, i) {
  const v3 = (/** @type {Float32Array} */ a) => `(${[0, 1, 2].map((k) => a[3 * i + k].toFixed(1)).join(', ')})`;
  const model = props.model(i);
  const file = props.manifestInfo?.modelFiles?.[model];
  const mdl = !file ? 'unknown' : file.foundIn === 'pakfile' ? 'in the pakfile' : file.foundIn === 'gameDir' ? 'in the game folder'
    : `none${file.problem ? `: ${file.problem}` : ''}`;
  const source = props.lightingOriginSource(i);
  const r = lighting.result(i);
  const lines = [
    `prop     ${i} of ${props.count}`,
    `model    ${model} ${props.modelName(i)}`,
    `mdl      ${mdl}`,
    `skin     ${props.skin(i)}   scale ${props.scales[i].toFixed(3)}`,
    `flags    ${describePropFlags(props.flags(i))}`,
    `origin   Source ${v3(props.origins)}   angles ${v3(props.angles)}`,
    `lit at   Source ${v3(props.lightingOrigins)}   ${/** @type {Record<number, string>} */ (LIGHTING_ORIGIN_NAMES)[source] ?? `source ${source}`}`,
    props.isBaked(i)
      ? `baked    yes: ${props.bakedMeshesOf(i).length} meshes, ${props.bakedVertexCount(i)} vertices at LOD 0 ` +
        '(the engine: these colours plus styled lights; the marker shows the lighting below)'
      : 'baked    no: lit at its lighting origin',
    `leaf     ${r.leaf}   ${sidecar.isSolidLeaf(r.leaf) ? 'in solid   ' : ''}lit ${r.lit}`,
  ];
  if (sidecar.hasLights) {
    lines.push(`local    ${r.count} of ${r.candidates} candidates (folded ${r.folded})`);
    for (let k = 0; k < r.count; k++) lines.push(`  ${describeLocalLight(r, k)}`);
  }
  return lines;
}

/**
 * The sidecar's static props: each a small octahedron at its origin (placed by its angles and scale), one
 * InstancedMesh lit per instance at the prop's lighting origin (StaticPropInstances, StaticPropLighting), a line
 * from its origin to its lighting origin and a dot there. Nothing before format 1.2 or when the map's props were not
 * decoded. A baked prop's marker shows the lighting at its lighting origin too (the viewer has no model geometry for
 * its vertex colours); the panel says it is baked.
 * @param {THREE.Scene} scene
 * @param {AmbientSidecar} sidecar
 */
function addProps(scene, sidecar) {
  const group = new THREE.Group();
  group.name = 'props';
  scene.add(group);
  /** The selected prop's outline: a wireframe octahedron around its marker (hidden while none is selected). */
  const outline = new THREE.Mesh(new THREE.OctahedronGeometry((1.6 * PROP_MARKER) / SCALE),
    new THREE.MeshBasicMaterial({ color: 0xffffff, wireframe: true }));
  outline.matrixAutoUpdate = false;
  outline.visible = false;
  group.add(outline);
  const empty = { group, outline, instances: /** @type {StaticPropInstances | null} */ (null), meshes: /** @type {THREE.InstancedMesh[]} */ ([]) };
  let props;
  try {
    props = sidecar.staticProps;
    if (props.count === 0) return empty;
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
    const marker = new THREE.OctahedronGeometry(PROP_MARKER / SCALE);
    const instances = new StaticPropInstances(sidecar, { geometry: () => marker, material, scale: SCALE });
    group.add(instances.group);
    // Origin -> lighting origin: one segment and one dot per prop (scene metres).
    const segments = new Float32Array(6 * props.count);
    const v = new THREE.Vector3();
    for (let i = 0; i < props.count; i++) {
      const o = props.origins;
      const l = props.lightingOrigins;
      sourceToThreePosition(o[3 * i], o[3 * i + 1], o[3 * i + 2], v, SCALE);
      segments.set([v.x, v.y, v.z], 6 * i);
      sourceToThreePosition(l[3 * i], l[3 * i + 1], l[3 * i + 2], v, SCALE);
      segments.set([v.x, v.y, v.z], 6 * i + 3);
    }
    const lineGeometry = new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(segments, 3));
    group.add(new THREE.LineSegments(lineGeometry, new THREE.LineBasicMaterial({ color: 0xffd24d, transparent: true, opacity: 0.7 })));
    const dots = new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(segments.filter((_, j) => j % 6 >= 3), 3));
    group.add(new THREE.Points(dots, new THREE.PointsMaterial({ color: 0xffd24d, size: 3, sizeAttenuation: false })));
    state.props = props.count;
    return { group, outline, instances, meshes: [...instances.meshes.values()] };
  } catch (e) {
    // The props are an extra: a failure to draw them leaves the rest of the viewer working, and says why.
    state.propsError = e instanceof Error ? e.message : String(e);
    return empty;
  }
}

/** @typedef {ReturnType<typeof addProps>} Props */

/**
 * Shows prop i in the prop panel (and `state.propPanel`) and outlines its marker, or hides both for -1.
 * @param {AmbientSidecar} sidecar
 * @param {Props} props
 * @param {number} i
 */
function showProp(sidecar, props, i) {
  const panel = /** @type {HTMLElement} */ (document.getElementById('prop'));
  const instances = props.instances;
  if (instances === null || i < 0) {
    state.selectedProp = -1;
    state.propPanel = [];
    panel.hidden = true;
    props.outline.visible = false;
    return;
  }
  if (!(Number.isInteger(i) && i < instances.props.count)) throw new RangeError(`no prop ${i}: the map has ${instances.props.count}`);
  state.selectedProp = i;
  staticPropMatrix(instances.props, i, SCALE, props.outline.matrix);
  props.outline.matrixWorldNeedsUpdate = true;
  props.outline.visible = true;
  state.propPanel = propPanelLines(sidecar, instances.props, instances.lighting, i);
  panel.textContent = state.propPanel.join('\n');
  panel.hidden = false;
}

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
 * A fly camera: yaw and pitch (radians, three.js axes; yaw 0 looks down -Z), applied to the camera's rotation.
 * @param {THREE.PerspectiveCamera} camera
 */
function createFlyCamera(camera) {
  const fly = {
    yaw: 0,
    pitch: 0,
    /** Turns the camera to look at `target`. @param {THREE.Vector3} target */
    lookAt(target) {
      const d = target.clone().sub(camera.position);
      fly.yaw = Math.atan2(-d.x, -d.z);
      fly.pitch = Math.atan2(d.y, Math.hypot(d.x, d.z));
      fly.apply();
    },
    /** Turns by a mouse drag of (dx, dy) CSS pixels. */
    turn(/** @type {number} */ dx, /** @type {number} */ dy) {
      fly.yaw -= dx * 0.004;
      fly.pitch = Math.min(Math.max(fly.pitch - dy * 0.004, -1.55), 1.55);
      fly.apply();
    },
    apply() {
      camera.rotation.set(fly.pitch, fly.yaw, 0, 'YXZ');
      camera.updateMatrixWorld();
    },
  };
  return fly;
}

/** @typedef {ReturnType<typeof createFlyCamera>} FlyCamera */

/**
 * Puts the probe at {@link startPosition} and the camera 1.5 m behind and above it, looking at it.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {Probe} probe
 * @param {Samples} samples
 */
function placeAtStart(sidecar, view, probe, samples) {
  const start = new THREE.Vector3();
  sourceToThreePosition(...startPosition(sidecar, samples), start, SCALE);
  probe.group.position.copy(start);
  view.camera.position.copy(start).add(new THREE.Vector3(0.9, 0.5, 1.2));
  const fly = createFlyCamera(view.camera);
  fly.lookAt(start);
  return fly;
}

/**
 * The probe's moves: `moved` looks it up again (and shows its leaf's box, then calls `onMoved`), `moveBy` moves it
 * (scene metres; the camera stays), and `state.moveToSource` moves it to a Source position.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {FlyCamera} controls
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
    moved();
  };
  const delta = new THREE.Vector3();
  state.moveToSource = (x, y, z) => {
    sourceToThreePosition(x, y, z, delta, SCALE).sub(probe.group.position);
    moveBy(delta);
  };
  void view;
  void controls;
  return { moved, moveBy };
}

/** @typedef {ReturnType<typeof setUpMoves>} Moves */

// --- the UI panel (HUD) ---------------------------------------------------------------------------------------------

/**
 * Writes the HUD: the map, the world preview, the probe's position, leaf ("IN SOLID" when the leaf is solid), lit
 * flag, material and cube, and with lights its local lights, the styles it touched and the style K switches.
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
  const w = state.world;
  const worldLine = w.url === null ? 'none (make view builds one: leafcube preview)'
    : w.error !== null ? `not drawn: ${w.error}` : `${w.triangles} triangles, lit by its lightmaps`;
  const solid = sidecar.isSolidLeaf(entity.leaf);
  const lines = [
    `map      ${sidecar.manifest?.source?.fileName ?? url}`,
    `world    ${worldLine}`,
    `samples  ${samples.count}   leafs ${sidecar.counts.leafs}   flavour ${sidecar.manifest?.lighting?.flavour ?? '-'}` +
      (state.props > 0 ? `   props ${state.props}` : '') + (state.propsError ? `   props not drawn: ${state.propsError}` : ''),
    `origin   Source (${p.x.toFixed(1)}, ${p.y.toFixed(1)}, ${p.z.toFixed(1)})`,
    `leaf     ${entity.leaf}   ${solid ? 'in solid   ' : ''}lit ${entity.lit}`,
    `material ${probe.isLambert() ? 'MeshLambertMaterial' : 'MeshStandardMaterial (roughness 1)'}` +
      `   tone mapping ${exposure === 1 ? 'none (exact)' : `linear x${exposure}`} (world and entities)`,
    `cube (linear, Source faces${lights.hasLights ? ', ambient + folded lights' : ''}):`,
  ];
  let html = lines.map(escapeHtml).join('\n');
  if (solid) html += '\n<b class="solid">PROBE IN SOLID: inside a wall or outside the map (the engine lights it with this leaf)</b>';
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

// --- the toggles panel ----------------------------------------------------------------------------------------------

/**
 * The panel's toggles (world, samples, wireframe, props: checkboxes and keys 1-4) and the exposure slider.
 * @param {View} view
 * @param {World} world
 * @param {Samples} samples
 * @param {Props} props
 * @param {() => void} showHud
 */
function setUpToggles(view, world, samples, props, showHud) {
  const panel = /** @type {HTMLElement} */ (document.getElementById('panel'));
  /** @type {Record<string, (on: boolean) => void>} */
  const apply = {
    world: (on) => { world.group.visible = on; },
    samples: (on) => { samples.mesh.visible = on; },
    wireframe: (on) => { world.material.wireframe = on; },
    props: (on) => { props.group.visible = on; },
  };
  /** @type {Record<string, HTMLInputElement>} */
  const boxes = {};
  for (const name of Object.keys(apply)) {
    const label = document.createElement('label');
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.checked = /** @type {any} */ (state.show)[name];
    box.addEventListener('change', () => set(name, box.checked));
    label.append(box, ` ${name}`);
    panel.append(label);
    boxes[name] = box;
  }
  const slider = document.createElement('input');
  slider.type = 'range';
  slider.min = '-4';
  slider.max = '6';
  slider.step = '0.5';
  slider.value = String(Math.log2(view.exposure));
  slider.title = 'exposure (world and entities alike)';
  slider.addEventListener('input', () => set('exposure', 2 ** Number(slider.value)));
  const label = document.createElement('label');
  label.append('exposure ', slider);
  panel.append(label);
  /**
   * @param {string} name a toggle or "exposure"
   * @param {boolean | number} value
   */
  function set(name, value) {
    if (name === 'exposure') {
      view.exposure = Number(value);
      view.applyExposure();
      slider.value = String(Math.log2(view.exposure));
    } else if (name in apply) {
      /** @type {any} */ (state.show)[name] = Boolean(value);
      boxes[name].checked = Boolean(value);
      apply[name](Boolean(value));
    } else {
      throw new Error(`no toggle ${name}`);
    }
    showHud();
  }
  for (const name of Object.keys(apply)) apply[name](/** @type {any} */ (state.show)[name]);
  return { set, names: Object.keys(apply) };
}

/** @typedef {ReturnType<typeof setUpToggles>} Toggles */

// --- input: keys, the pointer, the window size ----------------------------------------------------------------------

/**
 * The key bindings (M, +/-, B, L, [ ], K, 1-4 toggles); returns the set of keys held down (WASD / Q / E, the arrows,
 * PageUp / PageDown and shift, read by the frame loop).
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {Probe} probe
 * @param {LightsDisplay} lights
 * @param {{ selectedStyle: number }} ui
 * @param {() => void} showHud
 * @param {() => void} relightForStyles
 * @param {Toggles} toggles
 * @returns {Set<string>}
 */
function bindKeys(sidecar, view, probe, lights, ui, showHud, relightForStyles, toggles) {
  const keys = new Set();
  const { styleEntries } = lights;
  window.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLInputElement && e.target.type === 'range') return;
    keys.add(e.code);
    const digit = /^Digit([1-4])$/.exec(e.code);
    if (digit) {
      const name = toggles.names[Number(digit[1]) - 1];
      toggles.set(name, !(/** @type {any} */ (state.show)[name]));
    } else if (e.code === 'KeyM') {
      probe.switchMaterial();
      showHud();
    } else if (e.code === 'Equal' || e.code === 'NumpadAdd') {
      toggles.set('exposure', Math.min(view.exposure * 2, 64));
    } else if (e.code === 'Minus' || e.code === 'NumpadSubtract') {
      toggles.set('exposure', Math.max(view.exposure / 2, 1 / 16));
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
 * A click at the canvas pixel (x, y): on a prop's marker (props shown) it shows the prop in the prop panel; on a
 * sample it puts the probe 16 units above it; on the world it puts the probe 16 Source units above the surface along
 * its normal. The nearest hit wins. `state.lastPick` says what was hit.
 * @param {View} view
 * @param {World} world
 * @param {Samples} samples
 * @param {Props} props
 * @param {number} x CSS pixels
 * @param {number} y
 * @returns {boolean} whether something was hit
 */
function pickAt(view, world, samples, props, x, y) {
  const rect = view.renderer.domElement.getBoundingClientRect();
  const pointer = new THREE.Vector2(((x - rect.left) / rect.width) * 2 - 1, -((y - rect.top) / rect.height) * 2 + 1);
  const raycaster = new THREE.Raycaster();
  raycaster.setFromCamera(pointer, view.camera);
  /** @type {THREE.Object3D[]} */
  const targets = [];
  if (state.show.samples) targets.push(samples.mesh);
  if (state.show.world) targets.push(...world.meshes);
  if (state.show.props) targets.push(...props.meshes);
  const hit = raycaster.intersectObjects(targets, false)[0];
  if (!hit) {
    state.lastPick = { kind: 'none' };
    return false;
  }
  const instances = props.instances;
  if (instances !== null && hit.object instanceof THREE.InstancedMesh && hit.instanceId !== undefined && hit.object !== samples.mesh) {
    for (const [model, mesh] of instances.meshes) {
      if (mesh !== hit.object) continue;
      const prop = /** @type {Int32Array} */ (instances.propsOf.get(model))[hit.instanceId];
      state.lastPick = { kind: 'prop', prop };
      state.selectProp(prop);
      return true;
    }
  }
  if (hit.object === samples.mesh && hit.instanceId !== undefined) {
    const s = hit.instanceId;
    state.lastPick = { kind: 'sample' };
    state.moveToSource(samples.source[3 * s], samples.source[3 * s + 1], samples.source[3 * s + 2] + 16);
    return true;
  }
  const normal = hit.face ? hit.face.normal.clone().transformDirection(hit.object.matrixWorld) : new THREE.Vector3(0, 1, 0);
  const at = hit.point.clone().addScaledVector(normal, 16 / SCALE); // just above the surface: 16 Source units
  const src = threeToSourcePosition(at.x, at.y, at.z, { x: 0, y: 0, z: 0 }, SCALE);
  const point = threeToSourcePosition(hit.point.x, hit.point.y, hit.point.z, { x: 0, y: 0, z: 0 }, SCALE);
  state.lastPlacement = { hit: [point.x, point.y, point.z], normal: [normal.x, -normal.z, normal.y] };
  state.lastPick = { kind: 'world' };
  state.moveToSource(src.x, src.y, src.z);
  return true;
}

/**
 * A click (not a drag) picks a prop or places the probe ({@link pickAt}); a drag turns the fly camera.
 * @param {View} view
 * @param {FlyCamera} fly
 * @param {World} world
 * @param {Samples} samples
 * @param {Props} props
 * @param {Probe} probe
 */
function bindPointer(view, fly, world, samples, props, probe) {
  const canvas = view.renderer.domElement;
  /** @type {number[] | null} */
  let downAt = null;
  /** @type {number[] | null} */
  let last = null;
  canvas.addEventListener('pointerdown', (e) => {
    downAt = [e.clientX, e.clientY];
    last = [e.clientX, e.clientY];
  });
  canvas.addEventListener('pointermove', (e) => {
    if (!last) return;
    fly.turn(e.clientX - last[0], e.clientY - last[1]);
    last = [e.clientX, e.clientY];
  });
  canvas.addEventListener('pointerup', (e) => {
    const click = downAt && Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) <= 4;
    downAt = last = null;
    if (click) pickAt(view, world, samples, props, e.clientX, e.clientY);
  });
  state.placeAt = (x, y) => pickAt(view, world, samples, props, x, y);
  void probe;
}

/**
 * What the browser test drives: the camera aimed at the probe or a prop, toggles, and the canvas' pixels after a
 * render.
 * @param {View} view
 * @param {FlyCamera} fly
 * @param {Probe} probe
 * @param {Props} props
 * @param {Toggles} toggles
 */
function exposeForTests(view, fly, probe, props, toggles) {
  const { renderer, scene, camera } = view;
  state.set = (name, value) => toggles.set(name, value);
  state.lookAtProbe = (dx, dy, dz, distance) => {
    const d = sourceToThreeDirection(dx, dy, dz, new THREE.Vector3()).normalize();
    camera.position.copy(probe.group.position).addScaledVector(d, distance);
    fly.lookAt(probe.group.position);
  };
  /** @param {THREE.Vector3} at scene position @returns {{ x: number, y: number }} CSS pixels */
  const onScreen = (at) => {
    const v = at.clone().project(camera);
    const rect = renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((v.x + 1) / 2) * rect.width, y: rect.top + ((1 - v.y) / 2) * rect.height };
  };
  state.probeOnScreen = () => onScreen(probe.group.position);
  state.sourceOnScreen = (x, y, z) => onScreen(sourceToThreePosition(x, y, z, new THREE.Vector3(), SCALE));
  /** @param {number} i */
  const propOrigin = (i) => {
    const instances = props.instances;
    if (instances === null || !(Number.isInteger(i) && i >= 0 && i < instances.props.count)) throw new RangeError(`no prop ${i}`);
    const o = instances.props.origins;
    return sourceToThreePosition(o[3 * i], o[3 * i + 1], o[3 * i + 2], new THREE.Vector3(), SCALE);
  };
  state.propOnScreen = (i) => onScreen(propOrigin(i));
  state.propInstanceCube = (i) => {
    const instances = props.instances;
    const k = instances === null ? -1 : instances.instanceOf[i] ?? -1;
    const mesh = instances?.meshes.get(instances.props.model(i));
    if (k < 0 || !mesh) return null;
    const cube = [];
    for (const name of INSTANCE_CUBE_ATTRIBUTES) {
      const a = mesh.geometry.getAttribute(name);
      cube.push(a.getX(k), a.getY(k), a.getZ(k));
    }
    return cube;
  };
  /** @param {THREE.Vector3} at @param {number} dx @param {number} dy @param {number} dz @param {number} distance */
  const lookAt = (at, dx, dy, dz, distance) => {
    const d = sourceToThreeDirection(dx, dy, dz, new THREE.Vector3()).normalize();
    camera.position.copy(at).addScaledVector(d, distance);
    fly.lookAt(at);
  };
  state.lookAtProp = (i, dx, dy, dz, distance) => lookAt(propOrigin(i), dx, dy, dz, distance);
  state.lookAtSource = (p, dx, dy, dz, distance) => lookAt(sourceToThreePosition(p[0], p[1], p[2], new THREE.Vector3(), SCALE), dx, dy, dz, distance);
  const bg = [(BACKGROUND >> 16) & 255, (BACKGROUND >> 8) & 255, BACKGROUND & 255]; // sRGB bytes as drawn
  state.readPixels = (x, y, w, h) => {
    renderer.render(scene, camera);
    const gl = renderer.getContext();
    const ratio = renderer.getPixelRatio();
    const px = Math.round(x * ratio);
    const py = Math.round(renderer.domElement.height - (y + h) * ratio);
    const pw = Math.max(1, Math.round(w * ratio));
    const ph = Math.max(1, Math.round(h * ratio));
    const out = new Uint8Array(4 * pw * ph);
    gl.readPixels(px, py, pw, ph, gl.RGBA, gl.UNSIGNED_BYTE, out);
    const mean = [0, 0, 0];
    let drawn = 0;
    for (let i = 0; i < pw * ph; i++) {
      for (let k = 0; k < 3; k++) mean[k] += out[4 * i + k] / (pw * ph);
      if (Math.abs(out[4 * i] - bg[0]) + Math.abs(out[4 * i + 1] - bg[1]) + Math.abs(out[4 * i + 2] - bg[2]) > 6) drawn++;
    }
    return { mean, drawn: drawn / (pw * ph) };
  };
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
 * flies the camera with the keys held (WASD along the view, Q / E down and up, shift faster), moves the probe with
 * the arrows (in the camera's horizontal plane) and PageUp / PageDown (a lookup only when it moves), and renders.
 * @param {AmbientSidecar} sidecar
 * @param {View} view
 * @param {FlyCamera} fly
 * @param {LightsDisplay} lights
 * @param {Set<string>} keys
 * @param {Moves} moves
 * @param {() => void} relightForStyles
 */
function startFrameLoop(sidecar, view, fly, lights, keys, moves, relightForStyles) {
  const { renderer, scene, camera } = view;
  const forward = new THREE.Vector3();
  const flat = new THREE.Vector3();
  const right = new THREE.Vector3();
  const delta = new THREE.Vector3();
  const up = new THREE.Vector3(0, 1, 0);
  let last = performance.now();
  const start0 = last;
  renderer.setAnimationLoop((now) => {
    if (lights.hasLights && state.animateStyles && sidecar.lightStyles.advance((now - start0) / 1000)) relightForStyles();
    const dt = Math.min(Math.max((now - last) / 1000, 0), 0.1);
    last = now;
    const speed = (keys.has('ShiftLeft') || keys.has('ShiftRight') ? 8 : 2) * dt; // metres per second
    camera.getWorldDirection(forward);
    flat.copy(forward).setY(0);
    if (flat.lengthSq() < 1e-8) flat.set(0, 0, -1);
    flat.normalize();
    right.crossVectors(flat, up).normalize();
    delta.set(0, 0, 0);
    if (keys.has('KeyW')) delta.addScaledVector(forward, speed);
    if (keys.has('KeyS')) delta.addScaledVector(forward, -speed);
    if (keys.has('KeyD')) delta.addScaledVector(right, speed);
    if (keys.has('KeyA')) delta.addScaledVector(right, -speed);
    if (keys.has('KeyE')) delta.y += speed;
    if (keys.has('KeyQ')) delta.y -= speed;
    if (delta.lengthSq() > 0) camera.position.add(delta);
    delta.set(0, 0, 0);
    if (keys.has('ArrowUp')) delta.addScaledVector(flat, speed);
    if (keys.has('ArrowDown')) delta.addScaledVector(flat, -speed);
    if (keys.has('ArrowRight')) delta.addScaledVector(right, speed);
    if (keys.has('ArrowLeft')) delta.addScaledVector(right, -speed);
    if (keys.has('PageUp')) delta.y += speed;
    if (keys.has('PageDown')) delta.y -= speed;
    if (delta.lengthSq() > 0) moves.moveBy(delta); // the lookup runs only when the probe moves
    fly.apply();
    renderer.render(scene, camera);
  });
}

/** @param {string} s */
function escapeHtml(s) {
  return s.replace(/[&<>]/g, (c) => /** @type {Record<string, string>} */ ({ '&': '&amp;', '<': '&lt;', '>': '&gt;' })[c]);
}
