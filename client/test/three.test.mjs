import assert from 'node:assert/strict';
import { describe, it } from 'node:test';
import v8 from 'node:v8';

import * as THREE from 'three';

import { LightingResult, parseSidecar } from '../src/core.js';
import { SOURCE_UNITS_PER_METRE, sourceToThreePosition } from '../src/space.js';
import { WebGLUniformsGroups } from 'three/src/renderers/webgl/WebGLUniformsGroups.js';
import {
  AMBIENT_CUBE_BLOCK_NAME,
  AmbientCubeEntity,
  AmbientCubeUniforms,
  INSTANCE_CUBE_ATTRIBUTES,
  INSTANCE_LIGHTS_PER_ROW,
  INSTANCE_LIGHTS_UNIFORM,
  PACKED_LIGHTS_FLOATS,
  bindAmbientCube,
  copyLightingResult,
  createLightingResult,
  describeLocalLight,
  disposeInstanceLights,
  evaluateAmbientCube,
  evaluateLocalLights,
  getBoundAmbientCube,
  LEAFCUBE_CHUNKS,
  LEAFCUBE_FUNCTIONS,
  MIN_THREE_REVISION,
  checkThreeRevision,
  findBoundAmbientCube,
  getFallbackAmbientCube,
  getInstanceLights,
  getLeafcubeShaderFallback,
  isLeafcubeShader,
  patchLeafcubeShader,
  isAmbientCubeMaterial,
  packLocalLights,
  patchAmbientCubeMaterial,
  refreshInstanceCubes,
  setInstanceCube,
  setInstanceLighting,
  setupInstanceCubes,
  setupInstanceLights,
  styleMaskChanged,
  touchedStyleChanged,
  updateInstanceCubes,
} from '../src/three/index.js';
import * as all from '../index.js';
import * as webgpu from '../src/webgpu/index.js';
import { buildSidecar, light, lightTree } from './fixture.mjs';

const plain = await buildSidecar();
const sidecar = parseSidecar(plain.manifestBytes, plain.stored);
const CUBE = Float32Array.from({ length: 18 }, (_, i) => (i + 1) / 20);

const MATERIALS = [[THREE.MeshLambertMaterial, 'lambert'], [THREE.MeshStandardMaterial, 'standard'],
  [THREE.MeshPhysicalMaterial, 'physical'], [THREE.MeshPhongMaterial, 'phong'], [THREE.MeshToonMaterial, 'toon']];

/** Runs a patched material's onBeforeCompile on its ShaderLib source. */
function compile(material, lib, parameters = {}) {
  const shader = {
    ...parameters,
    uniforms: {},
    vertexShader: THREE.ShaderLib[lib].vertexShader,
    fragmentShader: THREE.ShaderLib[lib].fragmentShader,
  };
  material.onBeforeCompile(shader, null);
  return shader;
}

describe('patchAmbientCubeMaterial', () => {
  it('is exported from the package entry', () => {
    assert.equal(all.patchAmbientCubeMaterial, patchAmbientCubeMaterial);
    assert.equal(all.AmbientCubeEntity, AmbientCubeEntity);
  });

  it('throws when the chunk it relies on is missing (a three.js upgrade cannot silently break it)', () => {
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    assert.throws(() => m.onBeforeCompile({ vertexShader: THREE.ShaderLib.lambert.vertexShader,
      fragmentShader: 'void main() {}' }, null), /^Error: AmbientCubeMaterial: the fragment shader has no "#include <common>"/);
    const original = THREE.ShaderLib.toon.fragmentShader;
    THREE.ShaderLib.toon.fragmentShader = original.replace('#include <lights_fragment_maps>', '');
    try {
      assert.throws(() => patchAmbientCubeMaterial(new THREE.MeshToonMaterial()),
        /AmbientCubeMaterial: ShaderLib.toon fragment shader has no "#include <lights_fragment_maps>"/);
    } finally {
      THREE.ShaderLib.toon.fragmentShader = original;
    }
  });

  it('injects the uniform block and the irradiance (cube + local lights) between lights_fragment_begin and _maps', () => {
    for (const [Ctor, lib] of MATERIALS) {
      const m = patchAmbientCubeMaterial(new Ctor());
      const s = compile(m, lib);
      assert.match(s.fragmentShader, new RegExp(`uniform ${AMBIENT_CUBE_BLOCK_NAME} \\{`));
      const inject = s.fragmentShader.indexOf('irradiance = PI * leafcubeLighting( leafcubePosition, leafcubeNormal );');
      assert.ok(inject > s.fragmentShader.indexOf('#include <lights_fragment_begin>'), lib);
      assert.ok(inject > 0 && inject < s.fragmentShader.indexOf('#include <lights_fragment_maps>'), lib);
      assert.ok(!s.fragmentShader.includes('#define LEAFCUBE_INSTANCED'));
      const inst = compile(m, lib, { instancing: true });
      assert.ok(inst.fragmentShader.includes('#define LEAFCUBE_INSTANCED'));
      assert.ok(inst.vertexShader.includes('vLeafcubeCube5 = leafcubeCube5;'));
    }
  });

  it('refuses a three.js older than r187 (a block swapped per draw draws wrong cubes there), and runs on this one', () => {
    assert.equal(MIN_THREE_REVISION, 187);
    assert.equal(THREE.REVISION, '187');
    checkThreeRevision();
    checkThreeRevision('188');
    for (const old of ['186', 160, 'dev']) {
      assert.throws(() => checkThreeRevision(old), new RegExp(`^Error: AmbientCubeMaterial: three r${old} is older than r187`));
    }
  });

  it('refuses unlit materials', () => {
    assert.throws(() => patchAmbientCubeMaterial(new THREE.MeshBasicMaterial()), /^TypeError: AmbientCubeMaterial: MeshBasicMaterial/);
  });

  it('sets a program cache key, keeps the material\'s own hooks, and survives material.clone()', () => {
    const m = new THREE.MeshStandardMaterial({ roughness: 1 });
    const seen = [];
    m.onBeforeCompile = (shader) => { seen.push('compile'); shader.fragmentShader = `// own\n${shader.fragmentShader}`; };
    m.customProgramCacheKey = () => 'own-key';
    m.onBeforeRender = () => seen.push('render');
    patchAmbientCubeMaterial(m, { fallbackCube: CUBE });
    assert.equal(m.customProgramCacheKey(), 'leafcube-ambient-cube/4|own-key');
    const spec = patchAmbientCubeMaterial(new THREE.MeshPhongMaterial(), { localLightSpecular: true });
    assert.equal(spec.customProgramCacheKey(), 'leafcube-ambient-cube/4+specular', 'its own program');
    const sf = compile(spec, 'phong').fragmentShader;
    assert.ok(sf.includes('#define LEAFCUBE_LOCAL_SPECULAR') && sf.includes('RE_Direct( leafcubeLight,'));
    assert.ok(!compile(patchAmbientCubeMaterial(new THREE.MeshPhongMaterial()), 'phong').fragmentShader.includes('#define LEAFCUBE_LOCAL_SPECULAR'));
    assert.equal(spec.clone().customProgramCacheKey(), 'leafcube-ambient-cube/4+specular', 'a clone keeps it');
    const s = compile(m, 'standard');
    assert.ok(s.fragmentShader.startsWith('// own') && s.fragmentShader.includes('leafcubeAmbientCube('));
    m.onBeforeRender(null, null, null, new THREE.BufferGeometry(), new THREE.Mesh());
    assert.deepEqual(seen, ['compile', 'render']);

    const c = m.clone();
    assert.ok(c instanceof THREE.MeshStandardMaterial && c !== m);
    assert.ok(isAmbientCubeMaterial(c));
    assert.equal(c.roughness, 1);
    assert.equal(c.customProgramCacheKey(), m.customProgramCacheKey());
    assert.deepEqual(getFallbackAmbientCube(c).get(new Float32Array(18)), CUBE);
    assert.notEqual(getFallbackAmbientCube(c), getFallbackAmbientCube(m), 'the clone has its own fallback block');
    assert.ok(isAmbientCubeMaterial(c.clone()), 'a clone of a clone');
    assert.ok(compile(c, 'standard').fragmentShader.includes('leafcubeAmbientCube('));
  });

  it('swaps the drawn object\'s uniform block in material.onBeforeRender (nearest bound ancestor, else fallback)', () => {
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const geometry = new THREE.SphereGeometry(1);
    const a = new THREE.Mesh(geometry, m);
    const b = new THREE.Mesh(geometry, m);
    const group = new THREE.Group().add(b);
    const loose = new THREE.Mesh(geometry, m);
    const ua = new AmbientCubeUniforms(CUBE);
    const ug = new AmbientCubeUniforms();
    bindAmbientCube(a, ua);
    bindAmbientCube(group, ug);
    m.onBeforeRender(null, null, null, geometry, a);
    assert.equal(m.uniformsGroups[0], ua.group);
    m.onBeforeRender(null, null, null, geometry, b);
    assert.equal(m.uniformsGroups[0], ug.group);
    m.onBeforeRender(null, null, null, geometry, loose);
    assert.equal(m.uniformsGroups[0], getFallbackAmbientCube(m).group);
    const clone = group.clone();
    assert.equal(getBoundAmbientCube(clone), undefined, 'a clone is not bound (userData is not used)');
    m.onBeforeRender(null, null, null, geometry, clone.children[0]);
    assert.equal(m.uniformsGroups[0], getFallbackAmbientCube(m).group);
    assert.equal(ua.group.name, AMBIENT_CUBE_BLOCK_NAME);
    assert.deepEqual(ua.faces[4].toArray(), [CUBE[12], CUBE[13], CUBE[14], 0]);
  });

  it('gives an InstancedMesh no block, and throws without its cube attributes', () => {
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 3);
    mesh.name = 'crowd';
    assert.throws(() => m.onBeforeRender(null, null, null, mesh.geometry, mesh),
      /^Error: AmbientCubeMaterial: InstancedMesh "crowd" has no per-instance cube attributes/);
    const attrs = setupInstanceCubes(mesh);
    assert.deepEqual(attrs.map((x) => x.count), [3, 3, 3, 3, 3, 3]);
    assert.equal(mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[5]), attrs[5]);
    setInstanceCube(mesh, 2, CUBE);
    assert.deepEqual(Array.from(attrs[4].array.subarray(6, 9)), Array.from(CUBE.subarray(12, 15)));
    m.onBeforeRender(null, null, null, mesh.geometry, mesh);
    assert.equal(m.uniformsGroups.length, 0);
    assert.throws(() => setInstanceCube(mesh, 3, CUBE), /RangeError: AmbientCubeMaterial: instance 3/);
  });
});

describe('evaluateAmbientCube', () => {
  it('is the Source formula in three axes: up is Source +Z, three +Z is Source -Y', () => {
    const out = [0, 0, 0];
    assert.deepEqual(evaluateAmbientCube(CUBE, 0, 1, 0, out), Array.from(CUBE.subarray(12, 15)));
    assert.deepEqual(evaluateAmbientCube(CUBE, 0, 0, 1, out), Array.from(CUBE.subarray(9, 12)));
    assert.deepEqual(evaluateAmbientCube(CUBE, 0, 0, -1, out), Array.from(CUBE.subarray(6, 9)));
    assert.deepEqual(evaluateAmbientCube(CUBE, -1, 0, 0, out), Array.from(CUBE.subarray(3, 6)));
    const s = Math.SQRT1_2;
    evaluateAmbientCube(CUBE, s, s, 0, out); // half +X, half +Z (Source)
    for (let c = 0; c < 3; c++) assert.ok(Math.abs(out[c] - (CUBE[c] + CUBE[12 + c]) / 2) < 1e-7);
  });
});

describe('AmbientCubeEntity', () => {
  it('looks up at its world bounding box centre, in Source units, with a scale for scenes in metres', () => {
    const mesh = new THREE.Mesh(new THREE.BoxGeometry(0.2, 0.2, 0.2).translate(0.1, 0, 0));
    const root = new THREE.Group().add(mesh);
    const world = new THREE.Group().add(root);
    world.position.set(0, 1, 0);
    root.position.copy(sourceToThreePosition(40, 30, 0, new THREE.Vector3(), SOURCE_UNITS_PER_METRE));
    const e = new AmbientCubeEntity(root, { scale: SOURCE_UNITS_PER_METRE });
    const lit = e.update(sidecar);
    const p = e.sourceOrigin;
    const want = [40 + 0.1 * SOURCE_UNITS_PER_METRE, 30, SOURCE_UNITS_PER_METRE];
    assert.ok(Math.hypot(p.x - want[0], p.y - want[1], p.z - want[2]) < 1e-5, JSON.stringify(p)); // float32 geometry
    assert.equal(e.leaf, sidecar.findLeaf(p.x, p.y, p.z));
    const cube = new Float32Array(18);
    assert.equal(lit, sidecar.sampleAmbientCube(p.x, p.y, p.z, cube));
    assert.ok(lit);
    assert.deepEqual(e.cube, cube);
    assert.deepEqual(e.uniforms.get(new Float32Array(18)), cube);
    assert.equal(getBoundAmbientCube(root), e.uniforms);
  });

  it('takes an explicit origin: local (illumposition), world, or Source (info_lighting)', () => {
    const mesh = new THREE.Mesh(new THREE.BoxGeometry(1, 1, 1));
    mesh.position.set(10, 0, 0);
    const e = new AmbientCubeEntity(mesh);
    e.setLightingOrigin({ x: 0, y: 2, z: 0 }, 'local');
    assert.deepEqual(e.computeLightingOrigin(), { x: 10, y: 0, z: 2 });
    e.setLightingOrigin(new THREE.Vector3(1, 2, 3), 'world');
    assert.deepEqual(e.computeLightingOrigin(), { x: 1, y: -3, z: 2 });
    e.setLightingOrigin({ x: -20, y: 5, z: 0 }, 'source');
    e.update(sidecar);
    assert.deepEqual(e.sourceOrigin, { x: -20, y: 5, z: 0 });
    assert.equal(e.leaf, 3);
    e.setLightingOrigin(null);
    assert.equal(e.computeLightingOrigin().x, 10);
    assert.throws(() => e.setLightingOrigin({ x: 0, y: 0, z: 0 }, 'model'), /^RangeError: AmbientCubeEntity: space/);
    assert.throws(() => new AmbientCubeEntity({}), /^TypeError: AmbientCubeEntity: needs an Object3D/);
    assert.throws(() => new AmbientCubeEntity(mesh, { scale: 0 }), /^RangeError: AmbientCubeEntity: scale/);
    e.dispose();
    assert.equal(getBoundAmbientCube(mesh), undefined);
  });

  it('reports unlit points with a zero cube', () => {
    const e = new AmbientCubeEntity(new THREE.Object3D());
    e.setLightingOrigin({ x: -20, y: 0, z: -100 }, 'source'); // leaf 0, solid
    assert.equal(e.update(sidecar), false);
    assert.equal(e.leaf, 0);
    assert.ok(e.cube.every((v) => v === 0));
  });

  it('allocates nothing per update beyond what the bare lookup costs', async (t) => {
    // V8 boxes float arguments passed to a function it does not inline, so even a bare sampleAmbientCubeInLeaf call
    // with computed coordinates makes a little garbage. Measured as garbage collections: an update (bounding box,
    // conversion, lookup, upload) may not cause more of them than the bare lookup with the same coordinates.
    const root = new THREE.Group().add(new THREE.Mesh(new THREE.SphereGeometry(1)), new THREE.Mesh(new THREE.BoxGeometry()));
    root.children[1].position.set(0.25, 0.5, 0);
    const e = new AmbientCubeEntity(root, { scale: SOURCE_UNITS_PER_METRE });
    const cube = new Float32Array(18);
    const p = new Float64Array(3);
    const updates = (n) => {
      let lit = 0;
      for (let i = 0; i < n; i++) {
        root.position.x = (i % 50) / 10;
        root.position.z = -(i % 13) / 10;
        lit += e.update(sidecar) ? 1 : 0;
      }
      return lit;
    };
    const lookups = (n) => {
      let lit = 0;
      for (let i = 0; i < n; i++) {
        root.position.x = (i % 50) / 10; // the same stores as the update loop
        root.position.z = -(i % 13) / 10;
        p[0] = ((i % 50) / 10 + 0.125) * SOURCE_UNITS_PER_METRE;
        p[1] = ((i % 13) / 10) * SOURCE_UNITS_PER_METRE;
        p[2] = 0.25 * SOURCE_UNITS_PER_METRE;
        lit += sidecar.sampleAmbientCubeInLeaf(sidecar.findLeaf(p[0], p[1], p[2]), p[0], p[1], p[2], cube) ? 1 : 0;
      }
      return lit;
    };
    updates(50_000);
    lookups(50_000);
    const n = 1_000_000;
    // The fewest collections over three runs of each: when a collection lands is noisy, the garbage is not.
    let gcUpdates = Infinity;
    let gcLookups = Infinity;
    for (let run = 0; run < 3; run++) {
      gcUpdates = Math.min(gcUpdates, await countGarbageCollections(() => updates(n)));
      gcLookups = Math.min(gcLookups, await countGarbageCollections(() => lookups(n)));
    }
    t.diagnostic(`garbage collections over ${n}: updates ${gcUpdates}, bare lookups ${gcLookups}`);
    // In about one process in eight V8 leaves the update loop less optimised and boxes a few more doubles
    // per call for the whole run (seen: 14 collections against 7 in the other runs, with the same code),
    // so the bound is twice the bare lookup's collections. It still fails for any per-call Vector3/Box3 or
    // typed array, which more than doubles the garbage.
    assert.ok(gcUpdates <= 2 * gcLookups + 2, `${gcUpdates} collections over ${n} updates, ${gcLookups} over bare lookups`);
  });
});

/** How many garbage collections happen while `f` runs (synchronously). */
async function countGarbageCollections(f) {
  const { PerformanceObserver } = await import('node:perf_hooks');
  let count = 0;
  let counting = false;
  const observer = new PerformanceObserver((list) => {
    if (counting) count += list.getEntries().length;
  });
  observer.observe({ entryTypes: ['gc'] });
  globalThis.gc?.();
  await new Promise((r) => setTimeout(r, 20));
  counting = true;
  f();
  await new Promise((r) => setTimeout(r, 20));
  counting = false;
  observer.disconnect();
  return count;
}

describe('updateInstanceCubes', () => {
  it('looks up every instance at its own origin', () => {
    const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(0.1), new THREE.MeshLambertMaterial(), 3);
    const points = [[40, 30, 0], [-20, 5, 0], [-20, 0, -100]];
    const m = new THREE.Matrix4();
    points.forEach((p, i) => mesh.setMatrixAt(i, m.makeTranslation(sourceToThreePosition(p[0], p[1], p[2], new THREE.Vector3()))));
    const lit = new Uint8Array(3);
    assert.equal(updateInstanceCubes(mesh, sidecar, { lit }), 2);
    assert.deepEqual(Array.from(lit), [1, 1, 0]);
    const cube = new Float32Array(18);
    sidecar.sampleAmbientCube(40, 30, 0, cube);
    const a0 = mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]).array;
    assert.deepEqual(Array.from(a0.subarray(0, 3)), Array.from(cube.subarray(0, 3)));
  });
});

// --- local lights (format 1.1) ---------------------------------------------------------------------------------

/**
 * A hand-made LightingResult-shaped object (plain typed arrays, as LightingResult holds them).
 * @param {Array<{ type: number, position?: number[], direction?: number[], color: number[],
 *   attenuation?: number[], cone?: number[], index?: number, score?: number }>} lights
 */
function handResult(lights, { cube = CUBE, styleMask = [0, 0], leaf = 7, lit = true } = {}) {
  const r = {
    leaf, lit, count: lights.length, folded: 0, candidates: lights.length,
    ambientCube: Float32Array.from(cube), cube: Float32Array.from(cube),
    index: new Int32Array(4).fill(-1), type: new Int32Array(4).fill(-1),
    position: new Float32Array(12), direction: new Float32Array(12), color: new Float32Array(12),
    attenuation: new Float32Array(16), cone: new Float32Array(12), score: new Float64Array(4),
    styleMask: Uint32Array.from(styleMask),
  };
  lights.forEach((l, i) => {
    r.index[i] = l.index ?? i;
    r.type[i] = l.type;
    r.position.set(l.position ?? [0, 0, 0], 3 * i);
    r.direction.set(l.direction ?? [0, 0, 0], 3 * i);
    r.color.set(l.color, 3 * i);
    r.attenuation.set(l.attenuation ?? (l.type === 3 ? [1, 0, 0, 0] : l.type === 0 ? [0, 0, 1, 0] : [0, 0, 1, 0]), 4 * i);
    r.cone.set(l.cone ?? (l.type === 0 ? [1, 0, 1] : [-1, -2, 1]), 3 * i);
    r.score[i] = l.score ?? 1 / (i + 1);
  });
  return r;
}

const s45 = Math.SQRT1_2;
/** One of each type, Source space, around the origin. */
const MIXED = [
  { type: 1, position: [40, 10, 20], color: [900, 600, 300], attenuation: [0, 0, 1, 0] },
  { type: 2, position: [-30, 0, 50], direction: [s45, 0, -s45], color: [400, 800, 200],
    attenuation: [1, 0.02, 0.5, 200], cone: [0.95, 0.8, 2] },
  { type: 3, direction: [0.48, -0.6, -0.64], color: [0.3, 0.25, 0.2], attenuation: [1, 0, 0, 0] },
  { type: 0, position: [0, -50, 10], direction: [0, 1, 0], color: [300, 300, 600], attenuation: [0, 0, 1, 120] },
];

/**
 * The patched GLSL's leafcubeLocalLights() written out from the packed floats (three world space, scene units): an
 * emulation of the shader, to check the packing against the Source-space CPU reference.
 */
function shaderLocalLights(packed, P, N) {
  const count = packed[0];
  const scale = packed[1];
  const sum = [0, 0, 0];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  for (let i = 0; i < 4 && i < count; i++) {
    const L = (k) => Array.from(packed.subarray(4 + 20 * i + 4 * k, 8 + 20 * i + 4 * k));
    const [lp, ld, lc, la, lk] = [L(0), L(1), L(2), L(3), L(4)];
    let D;
    let dist;
    if (lp[3] > 2.5) {
      D = [-ld[0], -ld[1], -ld[2]];
      dist = 1;
    } else {
      const t = [0, 1, 2].map((k) => (lp[k] - P[k]) * scale);
      const d2 = dot(t, t);
      const d = Math.sqrt(d2);
      D = d > 0 ? t.map((x) => x / d) : [0, 0, 0];
      if (ld[3] > 0 && d > ld[3]) dist = 0;
      else if (lp[3] < 0.5) dist = 1 / Math.max(1, d2);
      else {
        const den = la[0] + la[1] * d + la[2] * d2;
        dist = den > 0 ? 1 / den : 0;
      }
    }
    const c = -dot(D, ld);
    // surface (type 0): the emitter cosine where it is > 0.01, else 0 (a threshold); the others: the cone.
    const cone = lp[3] < 0.5 ? (c > Math.fround(0.01) ? c : 0)
      : c <= lk[1] ? 0 : c >= lk[0] ? 1 : ((c - lk[1]) / (lk[0] - lk[1])) ** lk[2];
    const w = dist * cone * Math.max(0, dot(N, D));
    for (let k = 0; k < 3; k++) sum[k] += lc[k] * w;
  }
  return sum;
}

describe('local lights: the shader program', () => {
  it('declares the lights in the block (std140: cube 0-95, info 96-111, lights 112-431) for every material', () => {
    for (const [Ctor, lib] of MATERIALS) {
      const m = patchAmbientCubeMaterial(new Ctor());
      const f = compile(m, lib).fragmentShader;
      assert.match(f, /vec4 leafcubeCube\[ 6 \];\s*vec4 leafcubeLightInfo;[^\n]*\n\s*vec4 leafcubeLights\[ 20 \];/, lib);
      assert.ok(f.includes('vec3 leafcubeLocalLights( const in vec3 P, const in vec3 N )'), lib);
      assert.ok(f.includes('#define LEAFCUBE_LIGHT( i, k ) leafcubeLights[ 5 * ( i ) + ( k ) ]'), lib);
      assert.ok(f.includes('vec3 leafcubePosition = ( vec4( geometryPosition - viewMatrix[ 3 ].xyz, 0.0 ) * viewMatrix ).xyz;'));
      // Everything is declared after <common> (PI, the block) and used after <lights_fragment_begin> (geometry*).
      assert.ok(f.indexOf('leafcubeLocalLights(') > f.indexOf('#include <common>'));
    }
    // The std140 offsets three computes for the group match the GLSL declaration.
    const u = new AmbientCubeUniforms(CUBE);
    const gl = { createBuffer: () => ({}), bindBuffer() {}, bufferData() {}, bufferSubData() {}, UNIFORM_BUFFER: 0x8a11 };
    const groups = new WebGLUniformsGroups(gl, { render: { frame: 0 } }, {}, { updateUBOMapping() {}, uniformBlockBinding() {} });
    groups.update(u.group, { program: {} });
    assert.deepEqual(u.group.uniforms.map((x) => x.__offset), [0, 96, 112]);
    assert.equal(u.group.__size, 432);
  });

  it('gives a surface light its emitter cosine where it is > 0.01 and 0 elsewhere (a threshold, not a ramp)', () => {
    for (const [Ctor, lib] of MATERIALS) {
      const f = compile(patchAmbientCubeMaterial(new Ctor()), lib).fragmentShader;
      assert.ok(f.includes('const float leafcubeSurfaceEmitterMin = 0.01;'), lib); // FORMAT.constants.surfaceEmitterMin
      assert.match(f, /if \( lp\.w < 0\.5 \) \{[^\n]*\n\s*cone = cosine > leafcubeSurfaceEmitterMin \? cosine : 0\.0;/, lib);
    }
    // The emulation of that GLSL: a face at the origin facing +Y, points 100 units away at emitter cosines 0.009 and
    // 0.011, the normal towards the light: nothing, then color * 1/d^2 * e * 1.
    const surf = handResult([{ type: 0, position: [0, 0, 0], direction: [0, 1, 0], color: [1e4, 1e4, 1e4] }]);
    const packed = packLocalLights(surf, 1, new Float64Array(PACKED_LIGHTS_FLOATS));
    for (const e of [0.009, 0.011]) {
      const P = [100 * Math.sqrt(1 - e * e), 100 * e, 0]; // Source
      const N = [-P[0] / 100, -P[1] / 100, 0];
      const got = shaderLocalLights(packed, [P[0], P[2], -P[1]], [N[0], N[2], -N[1]]);
      const want = e > 0.01 ? e : 0; // 1e4 * (1 / 100^2) * e * 1
      for (const c of got) assert.ok(Math.abs(c - want) < 1e-9, `e = ${e}: ${got} vs ${want}`);
    }
  });

  it('reads per-instance lights from a texture at gl_InstanceID in the instanced program', () => {
    for (const [Ctor, lib] of MATERIALS) {
      const m = patchAmbientCubeMaterial(new Ctor());
      const inst = compile(m, lib, { instancing: true });
      assert.ok(inst.vertexShader.includes('flat out int vLeafcubeInstance;'));
      assert.ok(inst.vertexShader.includes('vLeafcubeInstance = gl_InstanceID;'));
      assert.ok(inst.fragmentShader.includes(`uniform highp sampler2D ${INSTANCE_LIGHTS_UNIFORM};`));
      assert.ok(inst.fragmentShader.includes('flat in int vLeafcubeInstance;'));
      assert.ok(inst.uniforms[INSTANCE_LIGHTS_UNIFORM]?.value?.isDataTexture, `${lib}: the sampler uniform`);
      assert.equal(compile(m, lib).uniforms[INSTANCE_LIGHTS_UNIFORM], undefined, 'not in the plain program');
    }
  });

  it('throws clearly when lights_fragment_begin lacks the position it needs', () => {
    const original = THREE.ShaderChunk.lights_fragment_begin;
    THREE.ShaderChunk.lights_fragment_begin = original.replace('vec3 geometryPosition = - vViewPosition;', '');
    try {
      assert.throws(() => patchAmbientCubeMaterial(new THREE.MeshToonMaterial()),
        /^Error: AmbientCubeMaterial: ShaderChunk.lights_fragment_begin has no "vec3 geometryPosition = - vViewPosition;"/);
    } finally {
      THREE.ShaderChunk.lights_fragment_begin = original;
    }
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const fragmentShader = THREE.ShaderLib.lambert.fragmentShader.replace('#include <lights_fragment_begin>', '');
    assert.throws(() => m.onBeforeCompile({ vertexShader: THREE.ShaderLib.lambert.vertexShader, fragmentShader }, null),
      /^Error: AmbientCubeMaterial: the fragment shader has no "#include <lights_fragment_begin>"/);
  });
});

describe('local lights: packing and the CPU reference', () => {
  it('packs Source lights into three world space, positions in scene units, zeros after count', () => {
    const r = handResult(MIXED.slice(0, 2));
    const scale = SOURCE_UNITS_PER_METRE;
    const p = packLocalLights(r, scale, new Float32Array(PACKED_LIGHTS_FLOATS));
    assert.deepEqual(Array.from(p.subarray(0, 4)), [2, Math.fround(scale), 0, 0]);
    const f = Math.fround;
    const s32 = f(scale); // a Float32Array holds the float32 scale, and positions are divided by it (as the shader multiplies)
    assert.deepEqual(Array.from(p.subarray(4, 8)), [f(40 / s32), f(20 / s32), f(-10 / s32), 1]);
    assert.deepEqual(Array.from(p.subarray(24, 28)), [f(-30 / s32), f(50 / s32), f(0 / s32), 2]);
    assert.deepEqual(Array.from(p.subarray(28, 32)), [f(s45), f(-s45), 0, 200]); // direction (x, z, -y), radius
    assert.deepEqual(Array.from(p.subarray(32, 36)), [400, 800, 200, 0]);
    assert.deepEqual(Array.from(p.subarray(36, 40)), [1, f(0.02), 0.5, 0]);
    assert.deepEqual(Array.from(p.subarray(40, 44)), [f(0.95), f(0.8), 2, 0]);
    assert.ok(p.subarray(44).every((v) => v === 0));
    assert.throws(() => packLocalLights({ ...r, count: 5 }, 1, p), /^RangeError: packLocalLights: count must be an integer in \[0, 4\], got 5/);
    assert.throws(() => packLocalLights(r, 0, p), /^RangeError: packLocalLights: scale/);
  });

  it('the shader formula on packed three-space data equals the Source-space reference (any scale)', () => {
    const r = handResult(MIXED);
    const rand = (() => { let a = 7; return () => ((a = (a * 16807) % 2147483647) / 2147483647); })();
    const out = [0, 0, 0];
    for (const scale of [1, SOURCE_UNITS_PER_METRE]) {
      const packed = packLocalLights(r, scale, new Float64Array(PACKED_LIGHTS_FLOATS));
      let nonZero = 0;
      for (let k = 0; k < 400; k++) {
        const P = [rand() * 80 - 40, rand() * 80 - 40, rand() * 80 - 20]; // Source
        let n = [rand() - 0.5, rand() - 0.5, rand() - 0.5];
        const len = Math.hypot(...n);
        n = n.map((x) => x / len);
        evaluateLocalLights(r, P[0], P[1], P[2], n[0], n[1], n[2], out);
        const got = shaderLocalLights(packed, [P[0] / scale, P[2] / scale, -P[1] / scale], [n[0], n[2], -n[1]]);
        for (let c = 0; c < 3; c++) assert.ok(Math.abs(got[c] - out[c]) <= 1e-6 * (1 + Math.abs(out[c])), `${k} ${c}: ${got} vs ${out}`);
        if (out[0] > 0) nonZero++;
      }
      assert.ok(nonZero > 200, `${nonZero} lit samples`);
    }
  });

  it('follows the spec term by term: N.D, inverse square, cone, radius, sun, surface emitter cosine', () => {
    const out = [0, 0, 0];
    // point 10 units up, quadratic: 1/100; facing it fully, sideways nothing.
    const point = handResult([{ type: 1, position: [0, 0, 10], color: [100, 50, 0] }]);
    assert.deepEqual(evaluateLocalLights(point, 0, 0, 0, 0, 0, 1, out), [1, 0.5, 0]);
    assert.deepEqual(evaluateLocalLights(point, 0, 0, 0, 1, 0, 0, out), [0, 0, 0]);
    // spot pointing down with a 0.9 / 0.8 cone: inside, in the penumbra (linear), outside.
    const spot = handResult([{ type: 2, position: [0, 0, 10], direction: [0, 0, -1], color: [100, 100, 100],
      attenuation: [0, 0, 1, 0], cone: [0.9, 0.8, 1] }]);
    assert.deepEqual(evaluateLocalLights(spot, 0, 0, 0, 0, 0, 1, out), [1, 1, 1]);
    const x = 10 * Math.tan(Math.acos(0.85)); // dot 0.85: half way
    evaluateLocalLights(spot, x, 0, 0, 0, 0, 1, out);
    const d2 = x * x + 100;
    assert.ok(Math.abs(out[0] - 100 / d2 * 0.5 * 0.85) < 1e-6, String(out)); // float32 cone values
    assert.deepEqual(evaluateLocalLights(spot, 20, 0, 0, 0, 0, 1, out), [0, 0, 0]);
    // radius: beyond it nothing.
    const short = handResult([{ type: 1, position: [0, 0, 10], color: [100, 100, 100], attenuation: [0, 0, 1, 9.5] }]);
    assert.deepEqual(evaluateLocalLights(short, 0, 0, 0, 0, 0, 1, out), [0, 0, 0]);
    // sun travelling down: N.D with D up, no distance term.
    const sun = handResult([{ type: 3, direction: [0, 0, -1], color: [0.5, 0.25, 0.125] }]);
    assert.deepEqual(evaluateLocalLights(sun, 1e4, -3e3, 7, 0, 0, 1, out), [0.5, 0.25, 0.125]);
    // surface facing +Y at y = 0.5 (d < 1: the denominator is 1), emitter cosine 1; behind it nothing.
    const surf = handResult([{ type: 0, position: [0, 0.5, 0], direction: [0, 1, 0], color: [2, 2, 2] }]);
    assert.deepEqual(evaluateLocalLights(surf, 0, 1, 0, 0, -1, 0, out), [2, 2, 2]);
    assert.deepEqual(evaluateLocalLights(surf, 0, 0, 0, 0, 1, 0, out), [0, 0, 0]);
  });

  it('copies results, describes lights, and checks touched styles with the version rule', () => {
    const r = handResult(MIXED, { styleMask: [1 << 5, 1 << 1] }); // styles 5 and 33
    const copy = copyLightingResult(r, createLightingResult());
    assert.equal(copy.count, 4);
    assert.deepEqual(copy.position, r.position);
    assert.match(describeLocalLight(r, 1), /^#1 spot rgb 400\.000 800\.000 200\.000 score 0\.5000$/);
    const styles = { version: 3, changedAt: new Int32Array(64) };
    styles.changedAt[6] = 3; // not touched
    assert.equal(touchedStyleChanged(r, styles, 2), false);
    styles.changedAt[33] = 3;
    assert.equal(touchedStyleChanged(r, styles, 2), true);
    assert.equal(touchedStyleChanged(r, styles, 3), false, 'already lit at version 3');
    assert.equal(touchedStyleChanged(r, null, 0), false);
    const high = Uint32Array.of(0, 0x80000000); // style 63
    styles.changedAt[63] = 3;
    assert.equal(styleMaskChanged(high, 0, styles, 2), true);
  });
});

/** A stand-in 1.1 sidecar: computeLighting writes a fixed result per call (no allocation), styles by hand. */
function fakeLitSidecar(result) {
  const lightStyles = { version: 0, changedAt: new Int32Array(64), values: new Float64Array(64).fill(1) };
  return {
    hasLights: true,
    lightStyles,
    calls: 0,
    computeLighting(x, y, z, out) {
      this.calls++;
      copyLightingResult(result, out);
      out.position[0] = x; // so a re-lighting at another origin shows
      return out;
    },
    change(style) {
      lightStyles.version++;
      lightStyles.changedAt[style] = lightStyles.version;
    },
  };
}

describe('AmbientCubeEntity with local lights', () => {
  it('keeps the cube-only path for a 1.0 sidecar (lighting: the cube, no light, no style)', () => {
    const e = new AmbientCubeEntity(new THREE.Object3D());
    e.setLightingOrigin({ x: 40, y: 30, z: 0 }, 'source');
    assert.ok(e.update(sidecar));
    assert.equal(e.lighting.count, 0);
    assert.equal(e.uniforms.lightCount, 0);
    assert.deepEqual(e.lighting.cube, e.cube);
    assert.deepEqual(e.lighting.ambientCube, e.cube);
    assert.equal(e.lighting.leaf, e.leaf);
    assert.equal(e.needsRelight(sidecar), false);
    assert.equal(e.refresh(sidecar), false);
  });

  it('uses computeLighting with a 1.1 sidecar: folded cube and lights into its own block, converted with its scale', () => {
    const folded = Float32Array.from(CUBE, (v) => v + 0.5);
    const fake = fakeLitSidecar(handResult(MIXED, { cube: folded, styleMask: [1 << 2, 0] }));
    const e = new AmbientCubeEntity(new THREE.Object3D(), { scale: SOURCE_UNITS_PER_METRE });
    e.setLightingOrigin({ x: 12, y: 0, z: 0 }, 'source');
    assert.equal(e.update(fake), true);
    assert.equal(fake.calls, 1);
    assert.deepEqual(e.cube, folded);
    assert.deepEqual(e.uniforms.get(new Float32Array(18)), folded);
    assert.equal(e.uniforms.lightCount, 4);
    const want = packLocalLights(e.lighting, SOURCE_UNITS_PER_METRE, new Float32Array(PACKED_LIGHTS_FLOATS));
    assert.deepEqual(e.uniforms.getLights(new Float32Array(PACKED_LIGHTS_FLOATS)), want);
    assert.equal(e.uniforms.lights[0].x, Math.fround(12 / Math.fround(SOURCE_UNITS_PER_METRE)), 'three x = Source x / scale');
    // Another entity sharing nothing: its own block.
    const other = new AmbientCubeEntity(new THREE.Object3D());
    other.setCube(CUBE);
    assert.equal(other.uniforms.lightCount, 0);
    assert.notEqual(other.uniforms.group, e.uniforms.group);
    // setCube removes the lights; setLighting takes a hand-made result as it is.
    e.setCube(CUBE);
    assert.equal(e.uniforms.lightCount, 0);
    assert.equal(e.lighting.count, 0);
    e.setLighting(handResult(MIXED.slice(0, 1), { leaf: 3, lit: false }));
    assert.equal(e.uniforms.lightCount, 1);
    assert.equal(e.leaf, 3);
    assert.equal(e.lit, false);
  });

  it('re-lights on refresh only when a style it touched changed after it was lit', () => {
    const fake = fakeLitSidecar(handResult(MIXED, { styleMask: [(1 << 5) | (1 << 12), 1 << (40 - 32)] }));
    const e = new AmbientCubeEntity(new THREE.Object3D());
    e.update(fake);
    assert.equal(fake.calls, 1);
    assert.equal(e.refresh(fake), false, 'nothing changed');
    fake.change(6); // a style it does not use
    assert.equal(e.needsRelight(fake), false);
    assert.equal(e.refresh(fake), false);
    assert.equal(e.stylesVersion, 1, 'still valid at the new version');
    fake.change(12);
    assert.equal(e.needsRelight(fake), true);
    assert.equal(e.refresh(fake), true);
    assert.equal(fake.calls, 2);
    assert.equal(e.stylesVersion, 2);
    assert.equal(e.refresh(fake), false, 'once per change');
    fake.change(40);
    fake.change(7);
    assert.equal(e.refresh(fake), true, 'style 40 (second mask word), changed before an unrelated one');
    assert.equal(fake.calls, 3);
    // The re-lighting happens at the origin of the last update (not recomputed).
    e.object.position.set(100, 0, 0);
    fake.change(5);
    e.refresh(fake);
    assert.equal(e.lighting.position[0], 0);
    e.update(fake);
    assert.equal(e.lighting.position[0], 100);
  });
  // Allocation per update and refresh: measured with the real client below (a stand-in computeLighting is inlined
  // or not at V8's whim, which moves the boxing of its three float arguments between the loops compared).
});

/** Bytes the young generation grows per call of `loop(k)` (the least over 20 runs without a collection). */
function bytesPerCall(loop, k = 20_000) {
  const used = () => v8.getHeapSpaceStatistics().find((s) => s.space_name === 'new_space').space_used_size;
  let best = Infinity;
  for (let run = 0; run < 20; run++) {
    const before = used();
    loop(k);
    const after = used();
    if (after >= before) best = Math.min(best, (after - before) / k);
  }
  assert.ok(best < Infinity, 'every run had a collection in it');
  return best;
}

describe('InstancedMesh local lights', () => {
  it('keeps 21 texels per instance in a float texture, 64 instances a row, on the geometry', () => {
    const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(1), patchAmbientCubeMaterial(new THREE.MeshLambertMaterial()), 130);
    const lights = setupInstanceLights(mesh);
    assert.equal(getInstanceLights(mesh), lights);
    assert.ok(mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]), 'the cube attributes come with it');
    assert.equal(lights.perRow, INSTANCE_LIGHTS_PER_ROW);
    assert.equal(lights.texture.image.width, 64 * 21);
    assert.equal(lights.texture.image.height, 3);
    assert.equal(lights.texture.type, THREE.FloatType);
    assert.equal(lights.texture.format, THREE.RGBAFormat);
    assert.equal(setupInstanceLights(mesh), lights, 'kept when large enough');
    const r = handResult(MIXED, { styleMask: [4, 8] });
    setInstanceLighting(mesh, 65, r, 2, 9);
    const want = packLocalLights(r, 2, new Float32Array(PACKED_LIGHTS_FLOATS));
    assert.deepEqual(lights.data.subarray(65 * 84, 66 * 84), want); // row 1, second instance: texel 21 * 65
    assert.deepEqual(Array.from(lights.styleMask.subarray(130, 132)), [4, 8]);
    assert.equal(lights.stylesVersion[65], 9);
    assert.equal(lights.lightCount(65), 4);
    assert.deepEqual(Array.from(mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[1]).array.subarray(195, 198)),
      Array.from(CUBE.subarray(3, 6)));
    lights.clear(65);
    assert.equal(lights.lightCount(65), 0);
    assert.throws(() => lights.offsetOf(130), /^RangeError: InstanceLights: instance 130/);
    const small = new THREE.InstancedMesh(new THREE.SphereGeometry(1), mesh.material, 3);
    assert.equal(setupInstanceLights(small).texture.image.width, 3 * 21);
    disposeInstanceLights(small);
    assert.equal(getInstanceLights(small), undefined);
  });

  it('swaps the drawn mesh\'s texture into the sampler and forces three to upload it when it changes', () => {
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const a = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 2);
    const b = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 2);
    const plain = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 2);
    setupInstanceLights(a);
    setupInstanceLights(b);
    setupInstanceCubes(plain);
    const uniform = compile(m, 'lambert', { instancing: true }).uniforms[INSTANCE_LIGHTS_UNIFORM];
    const unbound = [];
    const renderer = { state: { useProgram: (p) => unbound.push(p) } };
    m.onBeforeRender(renderer, null, null, a.geometry, a);
    assert.equal(uniform.value, getInstanceLights(a).texture);
    assert.deepEqual(unbound, [null]);
    m.onBeforeRender(renderer, null, null, a.geometry, a);
    assert.equal(unbound.length, 1, 'the same texture again: nothing to force');
    m.onBeforeRender(renderer, null, null, b.geometry, b);
    assert.equal(uniform.value, getInstanceLights(b).texture);
    assert.equal(unbound.length, 2);
    m.onBeforeRender(renderer, null, null, plain.geometry, plain);
    assert.equal(uniform.value.image.width, 1, 'no lights: the 1x1 texture (no instance has lights)');
    assert.equal(unbound.length, 3);
    const c = m.clone();
    assert.notEqual(compile(c, 'lambert', { instancing: true }).uniforms[INSTANCE_LIGHTS_UNIFORM], uniform,
      'a clone has its own sampler uniform');
  });

  it('lights instances with computeLighting on a 1.1 sidecar and re-lights only the ones a changed style touched', () => {
    const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(0.1), new THREE.MeshLambertMaterial(), 3);
    const m = new THREE.Matrix4();
    [[10, 0, 0], [20, 0, 0], [30, 0, 0]].forEach((p, i) => mesh.setMatrixAt(i, m.makeTranslation(p[0], p[2], -p[1])));
    const fake = fakeLitSidecar(handResult(MIXED.slice(0, 2), { styleMask: [1 << 5, 0] }));
    assert.equal(updateInstanceCubes(mesh, fake), 3);
    assert.equal(fake.calls, 3);
    const lights = getInstanceLights(mesh);
    assert.equal(lights.lightCount(2), 2);
    assert.equal(lights.data[2 * 84 + 4], 30, 'light 0 of instance 2 (position x = its origin, from the fake)');
    assert.equal(refreshInstanceCubes(mesh, fake), 0);
    fake.change(9);
    assert.equal(refreshInstanceCubes(mesh, fake), 0);
    lights.styleMask[2] = 0; // instance 1 touches nothing now
    fake.change(5);
    assert.equal(refreshInstanceCubes(mesh, fake), 2);
    assert.equal(fake.calls, 5);
    // A 1.0 sidecar afterwards: cubes alone, the lights cleared.
    updateInstanceCubes(mesh, sidecar);
    assert.equal(lights.lightCount(0), 0);
  });
});

// --- with the real client (format 1.1 fixture: LIGHT_TREE of fixture.mjs) -------------------------------------------

const LAMP = [16, 0, 0]; // LIGHT_TREE leaf 2: cluster 1, lit, indoors
const lit11 = await buildSidecar(lightTree([
  light({ origin: [24, 4, 6], intensity: [40, 30, 20], style: 32 }), // a switchable lamp near LAMP
  light({ origin: [8, -6, 10], intensity: [10, 12, 30], quadratic: 0.5 }), // constant
  light({ type: 'spot', origin: [16, 0, 40], normal: [0, 0, -1], intensity: [200, 200, 150], stopdot: 0.95, stopdot2: 0.9, style: 5 }),
  light({ origin: [-40, 40, 40], intensity: [1, 1, 1] }), // dim and far: folded
  light({ origin: [20, 10, 0], intensity: [5, 5, 5], style: 40 }), // style 40 (not in the manifest: "m")
], { lightStyles: [{ style: 32, pattern: 'mz', startsOn: true, targetnames: ['lamp'] }] }));
const sidecar11 = parseSidecar(lit11.manifest, lit11.stored);

/** computeLighting at a point into a fresh result. */
const lightingAt = (sc, p) => sc.computeLighting(p[0], p[1], p[2], new LightingResult());

describe('AmbientCubeEntity on a real 1.1 sidecar', () => {
  it('is lit by computeLighting: its lighting, cube and block are the client\'s, bit for bit', () => {
    assert.ok(sidecar11.hasLights);
    const e = new AmbientCubeEntity(new THREE.Object3D());
    assert.ok(e.lighting instanceof LightingResult, 'the core\'s class (computeLighting requires it)');
    e.setLightingOrigin({ x: LAMP[0], y: LAMP[1], z: LAMP[2] }, 'source');
    const want = lightingAt(sidecar11, LAMP);
    assert.ok(want.count >= 2, `local lights at the lamp: ${want.count}`);
    assert.equal(e.update(sidecar11), want.lit);
    for (const k of ['leaf', 'lit', 'count', 'folded', 'candidates']) assert.equal(e.lighting[k], want[k], k);
    for (const k of ['ambientCube', 'cube', 'index', 'type', 'position', 'direction', 'color', 'attenuation', 'cone', 'score', 'styleMask']) {
      assert.deepEqual(e.lighting[k], want[k], k);
    }
    assert.deepEqual(e.cube, want.cube);
    assert.deepEqual(e.uniforms.get(new Float32Array(18)), want.cube);
    assert.deepEqual(e.uniforms.getLights(new Float32Array(PACKED_LIGHTS_FLOATS)),
      packLocalLights(want, 1, new Float32Array(PACKED_LIGHTS_FLOATS)));
    // A 1.0 sidecar keeps the cube alone, even for the same entity.
    e.update(sidecar);
    assert.equal(e.uniforms.lightCount, 0);
  });

  it('re-lights when a style it touched changes (switched, animated), not for others', () => {
    const sc = parseSidecar(lit11.manifest, lit11.stored);
    const e = new AmbientCubeEntity(new THREE.Object3D());
    e.setLightingOrigin({ x: LAMP[0], y: LAMP[1], z: LAMP[2] }, 'source');
    e.update(sc);
    const touched = e.lighting.styleMask;
    assert.ok(touched[1] & (1 << 0), 'style 32 touched');
    const before = e.lightings;
    const countOn = e.lighting.count;
    sc.lightStyles.setValue(7, 0.25); // nobody uses style 7
    assert.equal(e.refresh(sc), false);
    sc.lightStyles.setOn('lamp', false);
    assert.equal(e.refresh(sc), true, 'the lamp was switched off');
    assert.deepEqual(e.lighting.cube, lightingAt(sc, LAMP).cube);
    assert.equal(e.lighting.count, lightingAt(sc, LAMP).count);
    assert.ok(e.lighting.count < countOn || !Array.from(e.lighting.index).includes(0), 'the lamp is no longer a local light');
    assert.ok(e.lighting.styleMask[1] & 1, 'a style at 0 is still touched (so switching it on re-lights)');
    sc.lightStyles.setOn('lamp', true);
    assert.equal(e.refresh(sc), true);
    assert.equal(e.lighting.count, countOn);
    // Animated: style 32 plays 'mz' at 10 characters a second; each change re-lights once.
    let relit = 0;
    for (let t = 0; t <= 0.95; t += 0.05) {
      sc.lightStyles.advance(t);
      if (e.refresh(sc)) relit++;
    }
    assert.ok(relit >= 8 && relit <= 10, `re-lit ${relit} times over 1 s of 'mz'`);
    assert.equal(e.lightings, before + 2 + relit, "off, on, and each animated change");
  });

  it('allocates nothing per update or refresh beyond the computeLighting call itself', (t) => {
    // Measured in bytes: the growth of V8's young generation over a run with no collection in it (the fewest over
    // 20 runs). An update (origin, computeLighting, packing, upload) or a refresh (mask check, re-lighting every
    // other call) may allocate at most 24 bytes a call more than the bare computeLighting call with the same
    // coordinates (slack for a double or two V8 may box depending on what it inlined). Seen: 0.1 bytes for all
    // three. A Vector3 per call measured 112 bytes, a one-element array 56.
    const sc = parseSidecar(lit11.manifest, lit11.stored);
    const root = new THREE.Group().add(new THREE.Mesh(new THREE.SphereGeometry(0.1)));
    const e = new AmbientCubeEntity(root);
    const out = new LightingResult();
    const origin = { x: 0.5, y: 0.5, z: 0.5 };
    const loops = {
      update: (n) => {
        for (let i = 0; i < n; i++) {
          root.position.set(LAMP[0] + (i % 7), LAMP[2], -LAMP[1]);
          e.update(sc);
        }
      },
      refresh: (n) => {
        for (let i = 0; i < n; i++) {
          if (i % 2 === 0) sc.lightStyles.setValue(32, (i % 4) / 4);
          e.refresh(sc);
        }
      },
      bare: (n) => {
        for (let i = 0; i < n; i++) {
          root.position.set(LAMP[0] + (i % 7), LAMP[2], -LAMP[1]);
          origin.x = LAMP[0] + (i % 7);
          origin.y = LAMP[1];
          origin.z = LAMP[2];
          sc.computeLighting(origin.x, origin.y, origin.z, out);
        }
      },
    };
    const bytes = {};
    for (const [name, loop] of Object.entries(loops)) {
      loop(50_000);
      bytes[name] = bytesPerCall(loop);
    }
    t.diagnostic(`bytes per call: update ${bytes.update.toFixed(1)}, refresh ${bytes.refresh.toFixed(1)}, bare computeLighting ${bytes.bare.toFixed(1)}`);
    assert.ok(bytes.update <= bytes.bare + 24, `update ${bytes.update} vs bare ${bytes.bare}`);
    assert.ok(bytes.refresh <= bytes.bare + 24, `refresh ${bytes.refresh} vs bare ${bytes.bare}`);
  });

  it('lights every instance of an InstancedMesh with computeLighting (cube attributes and lights texels)', () => {
    const points = [LAMP, [20, 2, -4], [-16, 0, 0], [48, 0, 0]];
    const mesh = new THREE.InstancedMesh(new THREE.SphereGeometry(0.1), new THREE.MeshLambertMaterial(), points.length);
    const m = new THREE.Matrix4();
    points.forEach((p, i) => mesh.setMatrixAt(i, m.makeTranslation(sourceToThreePosition(p[0], p[1], p[2], new THREE.Vector3(), 2))));
    updateInstanceCubes(mesh, sidecar11, { scale: 2 });
    const lights = getInstanceLights(mesh);
    points.forEach((p, i) => {
      const want = lightingAt(sidecar11, p);
      assert.deepEqual(lights.data.subarray(84 * i, 84 * i + 84), packLocalLights(want, 2, new Float32Array(PACKED_LIGHTS_FLOATS)), `instance ${i}`);
      const face0 = mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]).array;
      assert.deepEqual(Array.from(face0.subarray(3 * i, 3 * i + 3)), Array.from(want.cube.subarray(0, 3)));
      assert.deepEqual(Array.from(lights.styleMask.subarray(2 * i, 2 * i + 2)), Array.from(want.styleMask));
    });
  });
});

describe('leafcube GLSL chunks and users\' shaders (patchLeafcubeShader)', () => {
  /** A user's shader pair that includes the chunks. */
  const shaders = {
    vertexShader: '#include <leafcube_pars_vertex>\nvoid main() {\n#include <leafcube_vertex>\n}',
    fragmentShader: '#include <leafcube_pars_fragment>\nvoid main() { vec3 l = leafcubeLighting( vec3( 0.0 ), vec3( 0.0, 1.0, 0.0 ) ); }',
  };

  it('registers the chunks in THREE.ShaderChunk under prefixed names, and the built-in patch injects the same GLSL', () => {
    for (const [name, text] of Object.entries(LEAFCUBE_CHUNKS)) {
      assert.match(name, /^leafcube_/);
      assert.equal(THREE.ShaderChunk[name], text);
    }
    const f = compile(patchAmbientCubeMaterial(new THREE.MeshLambertMaterial()), 'lambert').fragmentShader;
    assert.ok(f.includes(LEAFCUBE_FUNCTIONS), 'declared once: the patch injects the chunk text itself');
  });

  it('does not depend on three\'s <common> (a RawShaderMaterial can include it): no PI, saturate, includes', () => {
    for (const [name, text] of Object.entries(LEAFCUBE_CHUNKS)) {
      const code = text.replace(/\/\/[^\n]*/g, '');
      for (const word of ['PI', 'RECIPROCAL_PI', 'saturate', 'pow2', 'EPSILON', 'inverseTransformDirection', 'varying', 'attribute']) {
        assert.ok(!new RegExp(`\\b${word}\\b`).test(code), `${name} uses ${word}`);
      }
      assert.ok(!code.includes('#include'), `${name} includes nothing`);
    }
    const f = LEAFCUBE_CHUNKS.leafcube_pars_fragment;
    assert.ok(f.includes('vec3 leafcubeAmbientCube( const in vec3 threeWorldNormal )'));
    assert.ok(f.includes('vec3 leafcubeLocalLights( const in vec3 P, const in vec3 N )'));
    assert.ok(f.includes('bool leafcubeLocalLight( const in int i, const in vec3 P, out vec3 D, out vec3 color, out float weight )'));
    assert.match(f, /#if defined\( LEAFCUBE_PLAIN_UNIFORMS \)\nuniform vec4 leafcubeCube\[ 6 \];\nuniform vec4 leafcubeLightInfo;/);
    assert.match(f, /#else\nlayout\(std140\) uniform LeafcubeAmbientCube \{/);
  });

  it('binds the drawn object\'s block (default) or points plain uniforms at its vectors, with uniformsNeedUpdate', () => {
    const geometry = new THREE.SphereGeometry(1);
    for (const declarations of ['block', 'uniforms']) {
      const m = patchLeafcubeShader(new THREE.ShaderMaterial(shaders), { declarations, fallbackCube: CUBE });
      assert.ok(isLeafcubeShader(m));
      assert.equal('LEAFCUBE_PLAIN_UNIFORMS' in m.defines, declarations === 'uniforms');
      const a = new THREE.Mesh(geometry, m);
      const group = new THREE.Group().add(new THREE.Mesh(geometry, m));
      const entity = new AmbientCubeEntity(a).setCube(CUBE.map((v) => v / 2));
      const groupEntity = new AmbientCubeEntity(group);
      assert.equal(findBoundAmbientCube(group.children[0]), groupEntity.uniforms);
      for (const [object, want] of [[a, entity.uniforms], [group.children[0], groupEntity.uniforms],
        [new THREE.Mesh(geometry, m), getLeafcubeShaderFallback(m)]]) {
        m.uniformsNeedUpdate = false;
        m.onBeforeRender(null, null, null, geometry, object, null);
        if (declarations === 'block') {
          assert.equal(m.uniformsGroups[0], want.group);
        } else {
          assert.equal(m.uniforms.leafcubeCube.value, want.faces);
          assert.equal(m.uniforms.leafcubeLightInfo.value, want.lightInfo);
          assert.equal(m.uniforms.leafcubeLights.value, want.lights);
          assert.equal(m.uniformsNeedUpdate, true, 'three uploads a ShaderMaterial\'s uniforms between draws only with the flag');
        }
      }
      assert.deepEqual(getLeafcubeShaderFallback(m).get(new Float32Array(18)), CUBE);
      const c = m.clone();
      assert.ok(isLeafcubeShader(c), 'a clone stays patched');
      assert.notEqual(getLeafcubeShaderFallback(c), getLeafcubeShaderFallback(m));
      assert.deepEqual(getLeafcubeShaderFallback(c).get(new Float32Array(18)), CUBE);
      assert.deepEqual(c.defines, m.defines);
    }
  });

  it('keeps the material\'s own onBeforeRender (after), and re-patching only changes the fallback cube', () => {
    const seen = [];
    const m = new THREE.ShaderMaterial(shaders);
    m.onBeforeRender = () => seen.push('own');
    patchLeafcubeShader(m);
    m.onBeforeRender(null, null, null, new THREE.BufferGeometry(), new THREE.Mesh());
    assert.deepEqual(seen, ['own']);
    assert.equal(patchLeafcubeShader(m, { fallbackCube: CUBE }), m);
    assert.deepEqual(getLeafcubeShaderFallback(m).get(new Float32Array(18)), CUBE);
  });

  it('instanced: the sampler follows the drawn InstancedMesh\'s lights texture; wrong objects and options throw', () => {
    const m = patchLeafcubeShader(new THREE.RawShaderMaterial({ ...shaders, glslVersion: THREE.GLSL3 }), { instanced: true });
    assert.equal(m.defines.LEAFCUBE_INSTANCED, '');
    const a = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 2);
    const b = new THREE.InstancedMesh(new THREE.SphereGeometry(1), m, 2);
    a.name = 'a';
    assert.throws(() => m.onBeforeRender(null, null, null, a.geometry, a), /^Error: LeafcubeShader: InstancedMesh "a" has no per-instance cube attributes/);
    const la = setupInstanceLights(a);
    const lb = setupInstanceLights(b);
    m.onBeforeRender(null, null, null, a.geometry, a);
    assert.equal(m.uniforms[INSTANCE_LIGHTS_UNIFORM].value, la.texture);
    m.uniformsNeedUpdate = false;
    m.onBeforeRender(null, null, null, b.geometry, b);
    assert.equal(m.uniforms[INSTANCE_LIGHTS_UNIFORM].value, lb.texture);
    assert.equal(m.uniformsNeedUpdate, true);
    assert.throws(() => m.onBeforeRender(null, null, null, a.geometry, new THREE.Mesh(a.geometry, m)),
      /LeafcubeShader: object "" drawn with a material patched with instanced: true/);
    assert.throws(() => patchLeafcubeShader(new THREE.RawShaderMaterial(shaders)), /^TypeError: LeafcubeShader: a RawShaderMaterial needs glslVersion: THREE.GLSL3/);
    assert.throws(() => patchLeafcubeShader(/** @type {any} */ (new THREE.MeshBasicMaterial())), /^TypeError: LeafcubeShader: patchLeafcubeShader needs a ShaderMaterial/);
    assert.throws(() => patchLeafcubeShader(new THREE.ShaderMaterial(shaders), /** @type {any} */ ({ declarations: 'ubo' })),
      /^TypeError: LeafcubeShader: declarations must be 'block' or 'uniforms'/);
  });
});

describe('leafcube-client/webgpu node materials (structure; pixels: test/browser/webgpu.test.mjs)', () => {
  const kinds = [
    [webgpu.LeafcubeLambertNodeMaterial, 'LeafcubeLambertNodeMaterial', 'isMeshLambertNodeMaterial'],
    [webgpu.LeafcubePhongNodeMaterial, 'LeafcubePhongNodeMaterial', 'isMeshPhongNodeMaterial'],
    [webgpu.LeafcubeStandardNodeMaterial, 'LeafcubeStandardNodeMaterial', 'isMeshStandardNodeMaterial'],
    [webgpu.LeafcubePhysicalNodeMaterial, 'LeafcubePhysicalNodeMaterial', 'isMeshPhysicalNodeMaterial'],
  ];

  it('subclasses three\'s node materials with a type of their own and a Node-valued property', () => {
    for (const [Ctor, type, flag] of kinds) {
      const m = new Ctor({ color: 0x808080, fallbackCube: CUBE });
      assert.equal(Ctor.type, type, 'its own program cache type');
      assert.equal(m.type, type);
      assert.equal(m[flag], true);
      assert.ok(webgpu.isLeafcubeNodeMaterial(m));
      assert.equal(m.leafcubeValuesNode.isNode, true, 'a Node property: three refreshes static objects each frame');
      assert.equal(m.color.getHex(), 0x808080, 'the base parameters still apply');
      assert.deepEqual(m.leafcubeFallback.get(new Float32Array(18)), CUBE);
      const c = m.clone();
      assert.ok(webgpu.isLeafcubeNodeMaterial(c) && c.type === type);
      assert.notEqual(c.leafcubeFallback, m.leafcubeFallback);
      assert.deepEqual(c.leafcubeFallback.get(new Float32Array(18)), CUBE);
    }
    assert.equal(webgpu.NODE_VALUES_VEC4S, 27);
    assert.equal(webgpu.isLeafcubeNodeMaterial(new THREE.MeshLambertMaterial()), false);
  });
});

describe("patchAmbientCubeMaterial irradiance: 'vertexColor' (baked props)", () => {
  it("leaves the default program as it was: 'cube' and no option compile the same shaders and key", () => {
    for (const [Ctor, lib] of MATERIALS) {
      for (const parameters of [{}, { instancing: true }]) {
        const plain = compile(patchAmbientCubeMaterial(new Ctor()), lib, parameters);
        const cube = compile(patchAmbientCubeMaterial(new Ctor(), { irradiance: 'cube' }), lib, parameters);
        assert.equal(cube.vertexShader, plain.vertexShader, `${lib}: vertex`);
        assert.equal(cube.fragmentShader, plain.fragmentShader, `${lib}: fragment`);
        assert.ok(!plain.fragmentShader.includes('vLeafcubeVertexIrradiance') && !plain.vertexShader.includes('vLeafcubeVertexIrradiance'));
      }
      assert.equal(patchAmbientCubeMaterial(new Ctor(), { irradiance: 'cube' }).customProgramCacheKey(), 'leafcube-ambient-cube/4');
    }
  });

  it('reads the color attribute in the vertex stage and adds it to the irradiance, in its own program', () => {
    for (const [Ctor, lib] of MATERIALS) {
      for (const localLightSpecular of [false, true]) {
        const m = patchAmbientCubeMaterial(new Ctor(), { irradiance: 'vertexColor', localLightSpecular });
        const s = compile(m, lib);
        assert.match(s.vertexShader, /#if ! defined\( USE_COLOR \) && ! defined\( USE_COLOR_ALPHA \)\nin vec3 color;/);
        assert.match(s.vertexShader, /vLeafcubeVertexIrradiance = color\.rgb;/);
        const f = s.fragmentShader;
        assert.match(f, /in vec3 vLeafcubeVertexIrradiance;/);
        // After the cube (or cube + lights) is written, inside RE_IndirectDiffuse, before the lightmap adds.
        const add = f.indexOf('irradiance += PI * vLeafcubeVertexIrradiance;');
        const cube = localLightSpecular ? f.indexOf('irradiance = PI * leafcubeAmbientCube') : f.indexOf('irradiance = PI * leafcubeLighting');
        assert.ok(cube > 0 && add > cube && add < f.indexOf('#include <lights_fragment_maps>'), `${lib}: order`);
        assert.equal(m.customProgramCacheKey(), `leafcube-ambient-cube/4${localLightSpecular ? '+specular' : ''}+vertexColor`);
        assert.equal(m.clone().customProgramCacheKey(), m.customProgramCacheKey(), 'a clone keeps it');
      }
    }
  });

  it('switches on a patched material (a new program), refuses unknown modes and vertexColors: true', () => {
    const m = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const version = m.version;
    patchAmbientCubeMaterial(m, { irradiance: 'vertexColor' });
    assert.equal(m.customProgramCacheKey(), 'leafcube-ambient-cube/4+vertexColor');
    assert.ok(m.version > version, 'needsUpdate');
    patchAmbientCubeMaterial(m, {});
    assert.equal(m.customProgramCacheKey(), 'leafcube-ambient-cube/4+vertexColor', 'an absent option keeps it');
    patchAmbientCubeMaterial(m, { irradiance: 'cube' });
    assert.equal(m.customProgramCacheKey(), 'leafcube-ambient-cube/4');
    for (const bad of ['vertexColors', 'color', 1, null]) {
      assert.throws(() => patchAmbientCubeMaterial(new THREE.MeshLambertMaterial(), { irradiance: bad }),
        /AmbientCubeMaterial: irradiance must be one of 'cube', 'vertexColor', got/);
    }
    const v = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ vertexColors: true }), { irradiance: 'vertexColor' });
    assert.throws(() => compile(v, 'lambert'), /irradiance 'vertexColor' reads the color attribute as light: set the material's vertexColors to false \(found true\)/);
  });

  it('createBakedPropMesh binds options.lighting (cube and local lights) to the mesh', () => {
    // A StaticProps stand-in with one baked prop of 3 vertices (the members createBakedPropMesh reads).
    const props = {
      origins: new Float32Array([10, 20, 30]), angles: new Float32Array(3), scales: new Float32Array([1]),
      model: () => 0, modelName: () => 'models/x.mdl', bakedVertexCount: () => 3,
      bakedLinearColors: () => new Float32Array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]),
    };
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(9), 3));
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial(), { irradiance: 'vertexColor' });
    const r = createLightingResult();
    r.cube.set(CUBE);
    r.count = 1;
    r.type[0] = 1;
    r.position.set([1, 2, 3]);
    r.color.set([4, 5, 6]);
    r.attenuation.set([0, 0, 1, 0]);
    r.cone.set([-2, -2, 1]);
    const mesh = all.createBakedPropMesh(/** @type {any} */ (props), 0, geometry, material, { lighting: r, scale: 2 });
    const u = getBoundAmbientCube(mesh);
    assert.ok(u instanceof AmbientCubeUniforms);
    assert.deepEqual(u.get(new Float32Array(18)), CUBE);
    assert.equal(u.lightCount, 1);
    assert.equal(u.lightInfo.y, 2, 'the scale');
    assert.deepEqual(Array.from(mesh.geometry.getAttribute('color').array), Array.from(props.bakedLinearColors()));
    assert.equal(getBoundAmbientCube(all.createBakedPropMesh(/** @type {any} */ (props), 0, geometry, material)), undefined,
      'no binding without options.lighting');
  });
});

describe("StaticPropInstances { baked }: baked props drawn with irradiance 'vertexColor' and bakedLighting", async () => {
  const { StaticPropLighting } = await import('../src/props.js');
  // The format 1.2 fixture of test/props.test.mjs (props 1 and 3 baked; style 32 lights baked prop 1), in brief.
  const origins = [[10, 30, -60], [40, 50, -64], [-30, 10, -40], [8, -10, -50]];
  const tree = {
    ...lightTree([
      light({ origin: [20, 40, 10], intensity: [400, 300, 200] }),
      light({ origin: [50, 30, 0], intensity: [90, 90, 90], style: 32, cluster: 0 }),
      light({ origin: [-40, 0, 30], intensity: [50, 60, 70], style: 33, cluster: 2 }),
    ], { lightStyles: [{ style: 32, pattern: 'm', startsOn: true, targetnames: ['lamp'] },
      { style: 33, pattern: 'mz', startsOn: true, targetnames: ['flicker'] }] }),
    leafContents: [1, 0, 0, 0, 0],
    propOrigins: origins,
    propAngles: origins.map((_, i) => [0, 45 * i, 0]),
    propScales: origins.map(() => 1),
    propFades: origins.map(() => [-1, 0]),
    propInfo: origins.map((_, i) => [[0, 1, 1, 0][i], i, 0, 0]),
    propLightingOrigins: [[10, 30, 5], [40, 50, -20], [-30, 10, 20], [8, -10, 0]],
    propBaked: [[0, 0], [0, 3], [0, 0], [3, 1]],
    bakedMeshes: [[0, 0, 3], [1, 3, 2], [0, 5, 2], [0, 7, 1]],
    bakedColors: Array.from({ length: 8 }, (_, v) => [v * 30, 255 - v * 20, 128, 255]),
  };
  const built = await buildSidecar(tree, { formatVersion: '1.2' });
  const s = parseSidecar({ ...built.manifest, staticProps: {
    lumpVersion: 10, recordSize: 72, compressed: false, reason: null, models: ['models/a.mdl', 'models/b.mdl'],
    modelFiles: [{ foundIn: null, illumPosition: null, problem: 'not found' }, { foundIn: null, illumPosition: null, problem: 'not found' }],
    lightingOriginSources: { stored: 4, illumposition: 0, fallback: 0 }, fallback: 'test',
    baked: { flavour: 'hdr', props: 2, refused: [], missing: [], reason: null },
  } }, built.stored);
  const box = new THREE.BoxGeometry(1, 1, 1);
  const lod0 = (n) => {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
    return g;
  };

  it('draws baked props as meshes of their own bound to bakedLighting, the others instanced', () => {
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const bakedMaterial = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial(), { irradiance: 'vertexColor' });
    const asked = [];
    const instances = new all.StaticPropInstances(s, { geometry: () => box, material, baked: {
      material: bakedMaterial, geometry: (prop, model, name) => {
        asked.push([prop, model, name]);
        return lod0(s.staticProps.bakedVertexCount(prop, 0));
      } } });
    assert.deepEqual(asked, [[1, 1, 'models/b.mdl'], [3, 0, 'models/a.mdl']]);
    assert.deepEqual([...instances.instanceOf], [0, -1, 0, -1], 'baked props are not instanced');
    assert.deepEqual([...instances.bakedMeshes.keys()], [1, 3]);
    const lighting = instances.lighting;
    assert.ok(lighting instanceof StaticPropLighting);
    for (const [i, mesh] of instances.bakedMeshes) {
      assert.equal(mesh.material, bakedMaterial);
      assert.ok(instances.group.children.includes(mesh));
      const r = lighting.bakedLighting(i);
      const u = getBoundAmbientCube(mesh);
      assert.deepEqual(u.get(new Float32Array(18)), Float32Array.from(r.cube));
      assert.equal(u.lightCount, r.count);
    }
    const u1 = getBoundAmbientCube(instances.bakedMeshes.get(1));
    assert.ok(lighting.bakedLighting(1).count > 0, 'fixture: baked prop 1 has a styled light');
    const before = u1.getLights(new Float32Array(84));
    assert.equal(instances.refresh(), 0, 'nothing changed');
    // Switching style 32 off re-uploads baked prop 1 (its uploaded mask had the style; the new result has not).
    s.lightStyles.setValue(32, 0);
    assert.ok(instances.refresh() >= 1);
    assert.equal(u1.lightCount, lighting.bakedLighting(1).count);
    assert.notDeepEqual(u1.getLights(new Float32Array(84)), before);
    s.lightStyles.setValue(32, 1);
    instances.refresh();
    assert.deepEqual(u1.getLights(new Float32Array(84)), before, 'switched back on');
    instances.dispose();
    assert.equal(instances.group.children.length, 0);
    assert.equal(instances.bakedMeshes.size, 0);
    assert.throws(() => new all.StaticPropInstances(s, { geometry: () => box, material, baked: { material: bakedMaterial } }),
      /StaticPropInstances: options.baked needs geometry/);
  });
});
