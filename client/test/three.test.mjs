import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import * as THREE from 'three';

import { parseSidecar } from '../src/core.js';
import { SOURCE_UNITS_PER_METRE, sourceToThreePosition } from '../src/space.js';
import {
  AMBIENT_CUBE_BLOCK_NAME,
  AmbientCubeEntity,
  AmbientCubeUniforms,
  INSTANCE_CUBE_ATTRIBUTES,
  bindAmbientCube,
  evaluateAmbientCube,
  getBoundAmbientCube,
  getFallbackAmbientCube,
  isAmbientCubeMaterial,
  patchAmbientCubeMaterial,
  setInstanceCube,
  setupInstanceCubes,
  updateInstanceCubes,
} from '../src/three/index.js';
import * as all from '../index.js';
import { buildSidecar } from './fixture.mjs';

const plain = await buildSidecar();
const sidecar = parseSidecar(plain.manifestBytes, plain.stored);
const CUBE = Float32Array.from({ length: 18 }, (_, i) => (i + 1) / 20);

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

  it('injects the uniform block and the irradiance before lights_fragment_maps (Lambert and Standard)', () => {
    for (const [Ctor, lib] of [[THREE.MeshLambertMaterial, 'lambert'], [THREE.MeshStandardMaterial, 'standard'],
      [THREE.MeshPhysicalMaterial, 'physical'], [THREE.MeshPhongMaterial, 'phong'], [THREE.MeshToonMaterial, 'toon']]) {
      const m = patchAmbientCubeMaterial(new Ctor());
      const s = compile(m, lib);
      assert.match(s.fragmentShader, new RegExp(`uniform ${AMBIENT_CUBE_BLOCK_NAME} \\{`));
      const inject = s.fragmentShader.indexOf('irradiance = PI * leafcubeAmbient(');
      assert.ok(inject > 0 && inject < s.fragmentShader.indexOf('#include <lights_fragment_maps>'), lib);
      assert.ok(!s.fragmentShader.includes('#define LEAFCUBE_INSTANCED'));
      const inst = compile(m, lib, { instancing: true });
      assert.ok(inst.fragmentShader.includes('#define LEAFCUBE_INSTANCED'));
      assert.ok(inst.vertexShader.includes('vLeafcubeCube5 = leafcubeCube5;'));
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
    assert.equal(m.customProgramCacheKey(), 'leafcube-ambient-cube/1|own-key');
    const s = compile(m, 'standard');
    assert.ok(s.fragmentShader.startsWith('// own') && s.fragmentShader.includes('leafcubeAmbient('));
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
    assert.ok(compile(c, 'standard').fragmentShader.includes('leafcubeAmbient('));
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
