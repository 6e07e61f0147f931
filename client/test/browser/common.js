/**
 * What the browser test pages share (page.js, shaders.page.js, webgpu.page.js, bench.page.js): the WebGL renderer
 * and its readback, the sphere grid's camera and cells, the hand-made lighting of a sphere, results as plain data
 * for the Node side, the desk-lamp scene's set-up, and the test shaders with the leafcube chunks. The pages compute
 * no expected values: the Node side does (harness.mjs).
 *
 * `three` here is the WebGL build (the import map's "three"), which leafcube-client loads on every page anyway;
 * what a WebGPU page must build with its own three (cameras) is made from the namespace it passes in.
 */

import * as THREE from 'three';
import { createLightingResult, sourceToThreePosition, threeToSourceDirection, threeToSourcePosition } from 'leafcube-client';

/** Pixels of a grid cell (page.js). */
export const CELL_PX = 96;
/** Scene units of a grid cell. */
export const CELL = 1;
/** Scene units: the test spheres' radius. */
export const RADIUS = 0.42;

/**
 * @param {Uint8Array} bytes
 * @returns {string} base64 (in 32 KiB pieces: String.fromCharCode takes a bounded argument list)
 */
export function toBase64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, /** @type {any} */ (bytes.subarray(i, i + 0x8000)));
  return btoa(s);
}

/**
 * A WebGLRenderer on a new canvas in the page: pixel ratio 1, no tone mapping, sRGB output, opaque black clear,
 * the drawing buffer kept for readback and toDataURL.
 * @param {number} width px
 * @param {number} height px
 */
export function makeRenderer(width, height) {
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
 * One whole-canvas readback (RGBA, bottom row first).
 * @param {THREE.WebGLRenderer} renderer
 */
export function readPixels(renderer) {
  const gl = renderer.getContext();
  const w = gl.drawingBufferWidth;
  const h = gl.drawingBufferHeight;
  const out = new Uint8Array(4 * w * h);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, out);
  return { width: w, height: h, base64: toBase64(out) };
}

/** Disposes a WebGL renderer and removes its canvas. @param {THREE.WebGLRenderer} renderer */
export function disposeRenderer(renderer) {
  renderer.dispose();
  renderer.domElement.remove();
}

/**
 * An orthographic camera over `cols` x `rows` cells of CELL scene units, looking at the origin from `direction`
 * (30 units away), and its frame (world right, up, back: the camera's axes).
 * @param {{ OrthographicCamera: any, Vector3: any }} three the namespace of the renderer's build
 * @param {number} cols
 * @param {number} rows
 * @param {number[]} direction from the origin towards the camera
 */
export function gridCamera(three, cols, rows, direction) {
  const camera = new three.OrthographicCamera(-cols / 2 * CELL, cols / 2 * CELL, rows / 2 * CELL, -rows / 2 * CELL, 0.1, 100);
  camera.position.copy(new three.Vector3().fromArray(direction).normalize()).multiplyScalar(30);
  camera.lookAt(0, 0, 0);
  camera.updateMatrixWorld(true);
  const frame = {
    right: new three.Vector3().setFromMatrixColumn(camera.matrixWorld, 0),
    up: new three.Vector3().setFromMatrixColumn(camera.matrixWorld, 1),
    back: new three.Vector3().setFromMatrixColumn(camera.matrixWorld, 2),
  };
  return { camera, frame };
}

/**
 * The centre of cell (col, row) of a `cols` x `rows` grid centred on the origin, row 0 at the top, in a camera frame.
 * @param {{ right: THREE.Vector3, up: THREE.Vector3 }} frame
 * @param {number} col
 * @param {number} row
 * @param {number} cols
 * @param {number} rows
 */
export function cellCenter(frame, col, row, cols, rows) {
  return new THREE.Vector3()
    .addScaledVector(frame.right, (col - (cols - 1) / 2) * CELL)
    .addScaledVector(frame.up, ((rows - 1) / 2 - row) * CELL);
}

/**
 * What the Node side needs of a view's camera to find the spheres' pixels (compareView).
 * @param {any} camera an orthographic camera
 */
export function cameraOf(camera) {
  return {
    cameraMatrixWorld: camera.matrixWorld.toArray(),
    ortho: { left: camera.left, right: camera.right, top: camera.top, bottom: camera.bottom },
  };
}

/**
 * A hand-made light of {@link handLighting}: `at` = [right, up, back] offset from the sphere's centre (scene units;
 * not for the sun, type 3), `aim` = [right, up, back] direction (the spot axis, the surface normal, or where the
 * sun's light travels); type, color, attenuation and cone as in a LightingResult.
 * @typedef {{ type: number, at?: number[], aim?: number[], color: number[], attenuation: number[], cone: number[] }} HandLight
 */

/**
 * A LightingResult-shaped object for a sphere at `center` (three world, scene units) from lights given in the
 * camera frame. Positions and directions go to Source space with the client's space helpers.
 * @param {HandLight[]} lights at most four
 * @param {ArrayLike<number>} cube 18 linear values, Source face order
 * @param {THREE.Vector3} center
 * @param {{ right: THREE.Vector3, up: THREE.Vector3, back: THREE.Vector3 }} frame
 * @param {number} scale Source units per scene unit
 */
export function handLighting(lights, cube, center, frame, scale) {
  const r = createLightingResult();
  r.leaf = -1;
  r.lit = true;
  r.count = lights.length;
  r.ambientCube.set(cube);
  r.cube.set(cube);
  const v = new THREE.Vector3();
  const src = { x: 0, y: 0, z: 0 };
  lights.forEach((l, i) => {
    r.index[i] = i;
    r.type[i] = l.type;
    if (l.type !== 3) {
      const at = /** @type {number[]} */ (l.at);
      v.copy(center).addScaledVector(frame.right, at[0]).addScaledVector(frame.up, at[1]).addScaledVector(frame.back, at[2]);
      threeToSourcePosition(v.x, v.y, v.z, src, scale);
      r.position.set([src.x, src.y, src.z], 3 * i);
    } else {
      r.position.set([0, 0, 0], 3 * i);
    }
    if (l.aim) {
      v.set(0, 0, 0).addScaledVector(frame.right, l.aim[0]).addScaledVector(frame.up, l.aim[1]).addScaledVector(frame.back, l.aim[2]).normalize();
      threeToSourceDirection(v.x, v.y, v.z, src);
      r.direction.set([src.x, src.y, src.z], 3 * i);
    } else {
      r.direction.set([0, 0, 0], 3 * i);
    }
    r.color.set(l.color, 3 * i);
    r.attenuation.set(l.attenuation, 4 * i);
    r.cone.set(l.cone, 3 * i);
    r.score[i] = 1 / (1 + i);
  });
  return r;
}

/**
 * The typed arrays of a result as plain arrays (for the Node side).
 * @param {import('leafcube-client').LightingResult} r
 */
export function resultToJson(r) {
  /** @type {Record<string, number | number[]>} */
  const out = { count: r.count };
  for (const k of /** @type {const} */ (['type', 'position', 'direction', 'color', 'attenuation', 'cone', 'cube'])) out[k] = Array.from(r[k]);
  return out;
}

/**
 * The desk-lamp scene of a real 1.1 sidecar: finds the style switched by `targetname` and its light, then moves
 * `mesh` (the object of `entity`) beside it, trying `offsets` (Source units from the light) until the light is one
 * of the entity's local lights.
 * @param {any} sidecar an AmbientSidecar with lights
 * @param {string} targetname
 * @param {any} entity an AmbientCubeEntity of `mesh`
 * @param {any} mesh
 * @param {number[][]} offsets
 * @param {number} scale Source units per scene unit
 * @throws {Error} "page: ..." when there is no such style or no offset reaches the light
 */
export function placeBesideLamp(sidecar, targetname, entity, mesh, offsets, scale) {
  const styles = sidecar.lightStyles;
  const style = styles.styles.find((/** @type {any} */ e) => e.targetnames.includes(targetname))?.style;
  if (style === undefined) throw new Error(`page: no style with targetname ${targetname}`);
  const { lightParams, lightInfo } = sidecar.arrays;
  let lamp = -1;
  for (let j = 0; j < sidecar.lightCount; j++) if (lightInfo[3 * j + 1] === style) lamp = j;
  const origin = [lightParams[16 * lamp], lightParams[16 * lamp + 1], lightParams[16 * lamp + 2]];
  let offset = null;
  for (const o of offsets) {
    sourceToThreePosition(origin[0] + o[0], origin[1] + o[1], origin[2] + o[2], mesh.position, scale);
    entity.update(sidecar);
    if (entity.lit && Array.from(entity.lighting.index.subarray(0, entity.lighting.count)).includes(lamp)) {
      offset = o;
      break;
    }
  }
  if (offset === null) throw new Error(`page: the lamp (light ${lamp}) is no local light at any offset`);
  return { styles, style, lamp, origin, offset };
}

/**
 * Points an orthographic camera at `mesh` from the side of the light at `origin` (Source units; a little from
 * above), 20 scene units away, so that the lit half faces it.
 * @param {any} camera
 * @param {any} mesh
 * @param {number[]} origin
 * @param {number} scale Source units per scene unit
 */
export function aimFromLamp(camera, mesh, origin, scale) {
  const toLamp = new THREE.Vector3();
  sourceToThreePosition(origin[0], origin[1], origin[2], toLamp, scale).sub(mesh.position).normalize();
  camera.position.copy(mesh.position).addScaledVector(toLamp.add(new THREE.Vector3(0, 0.3, 0)).normalize(), 20);
  camera.lookAt(mesh.position);
  camera.updateMatrixWorld(true);
}

// --- the test shaders (a user's ShaderMaterial and RawShaderMaterial including the leafcube chunks) -------------

/** main() of the vertex stages from the model matrix on: world position and normal, `instanced` the define. */
const worldVertexMain = (/** @type {string} */ instanced) => `#include <leafcube_pars_vertex>
out vec3 vWorldNormal;
out vec3 vWorldPosition;
void main() {
	mat4 model = modelMatrix;
#ifdef ${instanced}
	model = modelMatrix * instanceMatrix;
#endif
	vec4 world = model * vec4( position, 1.0 );
	vWorldPosition = world.xyz;
	vWorldNormal = mat3( model ) * normal;
	gl_Position = projectionMatrix * viewMatrix * world;
	#include <leafcube_vertex>
}
`;

/** A ShaderMaterial's vertex stage (three declares position, normal, the matrices and, instanced, instanceMatrix). */
export const SHADER_VERTEX = `\n${worldVertexMain('USE_INSTANCING')}`;
export const SHADER_FRAGMENT = /* glsl */ `
#include <leafcube_pars_fragment>
in vec3 vWorldNormal;
in vec3 vWorldPosition;
void main() {
	vec3 n = normalize( vWorldNormal );
	gl_FragColor = vec4( leafcubeLighting( vWorldPosition, n ), 1.0 );
	#include <colorspace_fragment>
}
`;
/** A RawShaderMaterial (GLSL3): everything declared here, the sRGB encoding written out (three's formula). */
export const RAW_VERTEX = /* glsl */ `
precision highp float;
precision highp int;
uniform mat4 modelMatrix;
uniform mat4 viewMatrix;
uniform mat4 projectionMatrix;
in vec3 position;
in vec3 normal;
#ifdef LEAFCUBE_INSTANCED
in mat4 instanceMatrix;
#endif
${worldVertexMain('LEAFCUBE_INSTANCED')}`;
export const RAW_FRAGMENT = /* glsl */ `
precision highp float;
precision highp int;
#include <leafcube_pars_fragment>
in vec3 vWorldNormal;
in vec3 vWorldPosition;
out vec4 fragColor;
vec3 toSrgb( vec3 c ) {
	return mix( pow( c, vec3( 0.41666 ) ) * 1.055 - vec3( 0.055 ), c * 12.92, vec3( lessThanEqual( c, vec3( 0.0031308 ) ) ) );
}
void main() {
	vec3 n = normalize( vWorldNormal );
	fragColor = vec4( toSrgb( leafcubeLighting( vWorldPosition, n ) ), 1.0 );
}
`;
