/**
 * leafcube-client/props: `sidecar.staticProps` (zero-copy views, accessors, baked colours decoded by VRAD's rule)
 * and StaticPropLighting (each prop lit at its lighting origin exactly as computeLighting and the spec's literal
 * reference give it there, re-lit only when a style it touched changes; baked props keep their styled lights).
 * The sidecars are the test fixture's trees (fixture.mjs) with the format 1.2 arrays added.
 */

import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { AmbientSidecar, LightingResult, SidecarError, parseSidecar } from '../src/core.js';
import {
  BAKED_COLOR_LINEAR,
  LIGHTING_ORIGIN_FALLBACK,
  LIGHTING_ORIGIN_ILLUMPOSITION,
  LIGHTING_ORIGIN_STORED,
  STATIC_PROP_FLAGS,
  StaticPropLighting,
  StaticProps,
  staticPropsOf,
} from '../src/props.js';
import * as root from '../index.js';
import { buildSidecar, light, lightTree, referenceLighting } from './fixture.mjs';

const LIGHTS = [
  light({ origin: [20, 40, 10], intensity: [400, 300, 200] }), // style 0: VRAD bakes it into a .vhv
  light({ origin: [50, 30, 0], intensity: [90, 90, 90], style: 32, cluster: 0 }), // styled: lights baked props too
  light({ origin: [-40, 0, 30], intensity: [50, 60, 70], style: 33, cluster: 2 }), // seen from leaf 3 alone
];
const STYLES = [
  { style: 32, pattern: 'm', startsOn: true, targetnames: ['lamp'] },
  { style: 33, pattern: 'mz', startsOn: true, targetnames: ['flicker'] },
];
// Lighting origins: two props in leaf 1 (x >= 0, y >= 16), one in leaf 3 (x < 0, z >= -8), one borrowing (leaf 2).
const LIGHTING = [[10, 30, 5], [40, 50, -20], [-30, 10, 20], [8, -10, 0]];
const ORIGINS = [[10, 30, -60], [40, 50, -64], [-30, 10, -40], [8, -10, -50]];
const MESHES = [[0, 0, 3], [1, 3, 2], [0, 5, 2], [0, 7, 1]];
const COLORS = Array.from({ length: 8 }, (_, v) => [v * 30, 255 - v * 20, 128, 255]);

/** A format 1.2 fixture tree: LIGHT_TREE with LIGHTS and four props (props 1 and 3 baked). */
function propTree({ baked = [[0, 0], [0, 3], [0, 0], [3, 1]], meshes = MESHES, colors = COLORS, model = [0, 1, 1, 0] } = {}) {
  return {
    ...lightTree(LIGHTS, { lightStyles: STYLES }),
    leafContents: [1, 0, 0, 0, 0],
    propOrigins: ORIGINS,
    propAngles: ORIGINS.map((_, i) => [0, 45 * i, 0]),
    propScales: ORIGINS.map(() => 1),
    propFades: ORIGINS.map(() => [-1, 0]),
    propInfo: ORIGINS.map((_, i) => [model[i], i, i === 2 ? 0x80000002 | 0 : 0x40 * (i % 2), i % 3]),
    propLightingOrigins: LIGHTING,
    propBaked: baked,
    bakedMeshes: meshes,
    bakedColors: colors,
  };
}

const STATIC_PROPS_INFO = {
  lumpVersion: 10,
  recordSize: 72,
  compressed: false,
  reason: null,
  models: ['models/props/crate01.mdl', 'models/props_c17/lamp.mdl'],
  modelFiles: [{ foundIn: 'gameDir', illumPosition: [0, 0, 12], problem: null }, { foundIn: null, illumPosition: null, problem: 'not found' }],
  lightingOriginSources: { stored: 2, illumposition: 1, fallback: 1 },
  fallback: 'test',
  baked: { flavour: 'hdr', props: 2, refused: [], missing: [], reason: null },
};

/** @param {object} [tree] */
async function propSidecar(tree = propTree()) {
  const plain = await buildSidecar(tree, { formatVersion: '1.2' });
  return parseSidecar({ ...plain.manifest, staticProps: STATIC_PROPS_INFO }, plain.stored);
}

const sidecar = await propSidecar();

/** The fields computeLighting writes, as plain values. @param {LightingResult} r */
function fields(r) {
  return {
    leaf: r.leaf, lit: r.lit, count: r.count, folded: r.folded, candidates: r.candidates,
    ambientCube: [...r.ambientCube], cube: [...r.cube], index: [...r.index], type: [...r.type], color: [...r.color],
    position: [...r.position], score: [...r.score], styleMask: [...r.styleMask],
  };
}

describe('sidecar.staticProps', () => {
  it('is one StaticProps per sidecar, viewing the sidecar buffer without copies', () => {
    const props = sidecar.staticProps;
    assert.ok(props instanceof StaticProps);
    assert.equal(props, staticPropsOf(sidecar));
    assert.equal(props.count, 4);
    for (const name of ['propOrigins', 'propAngles', 'propScales', 'propFades', 'propInfo', 'propLightingOrigins',
      'propBaked', 'bakedMeshes', 'bakedColors']) {
      const view = sidecar.arrays[name];
      assert.ok(view !== undefined, name);
      assert.equal(view.buffer, sidecar.bytes.buffer, name);
    }
    assert.equal(props.origins, sidecar.arrays.propOrigins);
    assert.equal(props.lightingOrigins, sidecar.arrays.propLightingOrigins);
    assert.deepEqual([...props.origins.subarray(3, 6)], [40, 50, -64]);
    assert.equal(root.staticPropsOf, staticPropsOf);
  });

  it('reads each prop field', () => {
    const props = sidecar.staticProps;
    assert.deepEqual([0, 1, 2, 3].map((i) => props.model(i)), [0, 1, 1, 0]);
    assert.equal(props.modelName(1), 'models/props_c17/lamp.mdl');
    assert.deepEqual([0, 1, 2, 3].map((i) => props.skin(i)), [0, 1, 2, 3]);
    assert.deepEqual([0, 1, 2, 3].map((i) => props.flags(i)), [0, 0x40, 0x80000002, 0x40]); // unsigned
    assert.ok(props.flags(2) & STATIC_PROP_FLAGS.USE_LIGHTING_ORIGIN);
    assert.deepEqual([0, 1, 2, 3].map((i) => props.lightingOriginSource(i)),
      [LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_ILLUMPOSITION, LIGHTING_ORIGIN_FALLBACK, LIGHTING_ORIGIN_STORED]);
    assert.deepEqual([0, 1, 2, 3].map((i) => props.isBaked(i)), [false, true, false, true]);
    assert.equal(props.manifestInfo.lumpVersion, 10);
    assert.throws(() => props.model(4), /StaticProps: prop 4 is not in \[0, 4\)/);
    assert.throws(() => props.flags(-1), RangeError);
  });

  it('gives the baked colours of a LOD in the .vhv order, decoded to linear by (2c / 255) ** 2.2', () => {
    const props = sidecar.staticProps;
    assert.deepEqual(props.bakedMeshesOf(1), [{ lod: 0, first: 0, count: 3 }, { lod: 1, first: 3, count: 2 },
      { lod: 0, first: 5, count: 2 }]);
    assert.deepEqual(props.bakedMeshesOf(0), []);
    assert.equal(props.bakedVertexCount(1), 5);
    assert.equal(props.bakedVertexCount(1, 1), 2);
    assert.equal(props.bakedVertexCount(0), 0);
    const lod0 = props.bakedLinearColors(1);
    const rows = [0, 1, 2, 5, 6]; // lod 0's meshes back to back: rows 0..2 then 5..6
    assert.deepEqual([...lod0], rows.flatMap((v) => COLORS[v].slice(0, 3).map((c) => BAKED_COLOR_LINEAR[c])));
    assert.deepEqual([...props.bakedLinearColors(1, 1)], [3, 4].flatMap((v) => COLORS[v].slice(0, 3).map((c) => BAKED_COLOR_LINEAR[c])));
    const out = new Float32Array(20).fill(-1);
    assert.equal(props.bakedLinearColors(3, 0, out), out);
    assert.deepEqual([...out.subarray(0, 4)], [...COLORS[7].slice(0, 3).map((c) => BAKED_COLOR_LINEAR[c]), -1]);
    assert.throws(() => props.bakedLinearColors(1, 0, new Float32Array(14)), /needs 15/);
  });

  it('decodes a byte as VRAD encoded it: round(255 * min(1, 0.5 * linear ** (1 / 2.2)))', () => {
    assert.equal(BAKED_COLOR_LINEAR[0], 0);
    assert.equal(BAKED_COLOR_LINEAR[255], Math.fround(2 ** 2.2));
    for (const linear of [0.01, 0.2, 0.5, 1, 1.7, 3]) {
      const c = Math.round(255 * Math.min(1, 0.5 * linear ** (1 / 2.2)));
      assert.ok(Math.abs(BAKED_COLOR_LINEAR[c] - linear) <= 0.03 * linear + 0.002, `${linear} -> ${c} -> ${BAKED_COLOR_LINEAR[c]}`);
    }
  });

  // (what, tree edit, manifest edit, code, words): the fixture's props 1 and 3 are baked with propBaked (0, 3), (3, 1);
  // bakedMeshes' colour ranges are (0, 3), (3, 2), (5, 2), (7, 1) of 8 colours. test/hostile.test.mjs reads the
  // Python suite's own lying sidecars; these are the same rules on the Node fixture, without Python.
  const LYING = [
    ['model past the dictionary', (t) => { t.propInfo[2][0] = 2; }, null, 'index', ['arrays.propInfo[2, 0]', '2-entry staticProps.models (0..1)', 'found 2']],
    ['model negative', (t) => { t.propInfo[0][0] = -1; }, null, 'index', ['arrays.propInfo[0, 0]', 'found -1']],
    ['empty dictionary', null, (m) => { m.models = []; m.modelFiles = []; }, 'index', ['arrays.propInfo[0, 0]', '0-entry staticProps.models, found 0']],
    ['source 3', (t) => { t.propInfo[3][3] = 3; }, null, 'index', ['arrays.propInfo[3, 3]', 'lighting origin source', 'found 3']],
    ['baked past the meshes', (t) => { t.propBaked[3] = [3, 2]; }, null, 'index', ['arrays.propBaked[3, 0:2]', '4 rows of bakedMeshes', '(3, 2)']],
    ['baked negative count', (t) => { t.propBaked[1] = [0, -3]; }, null, 'index', ['arrays.propBaked[1, 0:2]', '(0, -3)']],
    ['unbaked with a first', (t) => { t.propBaked[0] = [2, 0]; }, null, 'index', ['arrays.propBaked[0, 0:2]', 'expected (0, 0)', '(2, 0)']],
    ['baked overlap', (t) => { t.propBaked[3] = [2, 2]; }, null, 'index', ['arrays.propBaked[3, 0:2]', 'overlaps', "row 1's (0, 3)"]],
    ['baked out of order', (t) => { t.propBaked[1] = [1, 3]; t.propBaked[3] = [0, 1]; }, null, 'index', ['arrays.propBaked[3, 0:2]', 'comes before']],
    ['mesh past the colours', (t) => { t.bakedMeshes[3] = [0, 7, 2]; }, null, 'index', ['arrays.bakedMeshes[3, 1:3]', '8 rows of bakedColors', '(7, 2)']],
    ['mesh overlap', (t) => { t.bakedMeshes[1] = [1, 2, 2]; }, null, 'index', ['arrays.bakedMeshes[1, 1:3]', "row 0's (0, 3)"]],
    ['source counts', null, (m) => { m.lightingOriginSources = { stored: 1, illumposition: 2, fallback: 1 }; }, 'manifest',
      ['staticProps.lightingOriginSources: propInfo[:, 3] holds { stored: 2, illumposition: 1, fallback: 1 }', 'says { stored: 1']],
    ['baked count', null, (m) => { m.baked = { ...m.baked, props: 3 }; }, 'manifest', ['staticProps.baked.props: propBaked has 2 baked props, the manifest says 3']],
  ];
  for (const [what, editTree, editInfo, code, words] of LYING) {
    it(`refuses lying prop arrays on first use: ${what}`, async () => {
      const tree = structuredClone(propTree());
      editTree?.(tree);
      const info = structuredClone(STATIC_PROPS_INFO);
      editInfo?.(info);
      const plain = await buildSidecar(tree, { formatVersion: '1.2' });
      const lying = parseSidecar({ ...plain.manifest, staticProps: info }, plain.stored); // the lookups are fine
      assert.equal(typeof lying.findLeaf(0, 0, 0), 'number');
      for (const use of [() => lying.staticProps, () => staticPropsOf(lying), () => new StaticProps(lying), () => new StaticPropLighting(lying)]) {
        assert.throws(use, (e) => e instanceof SidecarError && e.code === code && words.every((w) => e.message.includes(w)) &&
          e.message.startsWith('AmbientSidecar: '), what);
      }
    });
  }

  it('lets through what the Python reader lets through: an empty mesh, gaps between ranges, NaN origins', async () => {
    for (const edit of [(t) => { t.bakedMeshes[2] = [0, 5, 0]; }, (t) => { t.bakedMeshes[3] = [0, 8, 0]; t.propBaked[3] = [3, 1]; },
      (t) => { t.propBaked[1] = [0, 2]; }, (t) => { t.propOrigins = t.propOrigins.map(() => [NaN, NaN, NaN]); }]) {
      const tree = structuredClone(propTree());
      edit(tree);
      assert.equal((await propSidecar(tree)).staticProps.count, 4);
    }
    assert.throws(() => new StaticProps(/** @type {any} */ ({})), TypeError);
  });

  it('is a getter of the sidecar class: a consumer of leafcube-client/core alone has it', async () => {
    const { execFile } = await import('node:child_process');
    const here = new URL('.', import.meta.url);
    // A process that imports core.js and nothing of props.js itself (the fixture imports only format.js).
    const script = `
      import { parseSidecar, AmbientSidecar } from ${JSON.stringify(new URL('../src/core.js', here).href)};
      import { buildSidecar } from ${JSON.stringify(new URL('./fixture.mjs', here).href)};
      const plain = await buildSidecar(${JSON.stringify(propTree())}, { formatVersion: '1.2' });
      const s = parseSidecar({ ...plain.manifest, staticProps: ${JSON.stringify(STATIC_PROPS_INFO)} }, plain.stored);
      const d = Object.getOwnPropertyDescriptor(AmbientSidecar.prototype, 'staticProps');
      console.log(JSON.stringify({ count: s.staticProps.count, getter: typeof d?.get, name: s.staticProps.constructor.name }));`;
    const out = await new Promise((resolve, reject) => execFile(process.execPath, ['--input-type=module', '-e', script],
      (error, stdout, stderr) => (error ? reject(new Error(stderr)) : resolve(stdout))));
    assert.deepEqual(JSON.parse(out), { count: 4, getter: 'function', name: 'StaticProps' });
    assert.ok(Object.getOwnPropertyDescriptor(AmbientSidecar.prototype, 'staticProps')?.get?.toString().includes('staticPropsOf'));
  });

  it('is empty for a sidecar before format 1.2', async () => {
    const plain = await buildSidecar(lightTree(LIGHTS));
    const old = parseSidecar(plain.manifest, plain.stored);
    assert.equal(old.staticProps.count, 0);
    assert.equal(old.staticProps.origins.length, 0);
    assert.equal(new StaticPropLighting(old).count, 0);
  });
});

describe('StaticPropLighting', () => {
  it('lights each prop at its lighting origin as computeLighting and the spec give it there', () => {
    const lighting = new StaticPropLighting(sidecar);
    assert.equal(lighting.count, 4);
    const tree = propTree();
    for (let i = 0; i < 4; i++) {
      const [x, y, z] = LIGHTING[i];
      const expected = sidecar.computeLighting(x, y, z, new LightingResult());
      assert.deepEqual(fields(lighting.result(i)), fields(expected), `prop ${i}`);
      const ref = referenceLighting(tree, x, y, z, sidecar.lightStyles.values);
      assert.deepEqual([...lighting.result(i).index.subarray(0, ref.local.length)], ref.local.map((l) => l.index), `prop ${i}`);
      assert.equal(lighting.result(i), lighting.result(i)); // the same object
    }
    // Prop 2 stands in the solid, unlit leaf 0; its lighting origin is in leaf 3.
    assert.equal(sidecar.findLeaf(...ORIGINS[2]), 0);
    assert.equal(sidecar.computeLighting(...ORIGINS[2], new LightingResult()).lit, false);
    assert.equal(lighting.result(2).leaf, 3);
    assert.equal(lighting.result(2).lit, true);
    assert.ok(lighting.result(0).count >= 2, 'the lights reach prop 0');
    assert.throws(() => lighting.result(4), RangeError);
  });

  it('re-lights only the props whose touched styles changed', () => {
    const fresh = new StaticPropLighting(sidecar);
    const styles = sidecar.lightStyles;
    const touches = (/** @type {number} */ i, /** @type {number} */ s) => (fresh.result(i).styleMask[s >> 5] >>> (s & 31)) & 1;
    const with32 = [0, 1, 2, 3].filter((i) => touches(i, 32));
    const without32 = [0, 1, 2, 3].filter((i) => !touches(i, 32));
    assert.ok(with32.length > 0 && without32.length > 0, `fixture: some props see style 32 (${with32}), some not`);
    assert.equal(fresh.refresh(), 0); // nothing changed
    styles.setValue(32, 0.25);
    assert.equal(fresh.refresh(), with32.length);
    assert.deepEqual([...fresh.relit()], with32);
    for (let i = 0; i < 4; i++) {
      const [x, y, z] = LIGHTING[i];
      assert.deepEqual(fields(fresh.result(i)), fields(sidecar.computeLighting(x, y, z, new LightingResult())), `prop ${i}`);
      assert.equal(fresh.versionOf(i), styles.version);
    }
    assert.equal(fresh.refresh(), 0);
    styles.setValue(32, 1);
  });

  it('lights a baked prop with its styled lights alone, no cube [inferred]', () => {
    const lighting = new StaticPropLighting(sidecar);
    const styles = sidecar.lightStyles;
    const i = 0; // lit by the style-0 light and the style-32 one
    const full = lighting.result(i);
    const lit = [...full.index.subarray(0, full.count)];
    assert.ok(lit.includes(0) && lit.includes(1), `fixture: prop 0 sees lights 0 and 1 (${lit})`);
    const baked = lighting.bakedLighting(i);
    assert.ok(!baked.index.subarray(0, baked.count).includes(0), 'the style-0 light is in the vertex colours');
    assert.ok(baked.index.subarray(0, baked.count).includes(1));
    assert.ok(baked.ambientCube.every((v) => v === 0));
    const ref = referenceLighting(propTree(), ...LIGHTING[i], Float64Array.from(styles.values, (v, s) => (s === 0 ? 0 : v)));
    assert.deepEqual([...baked.index.subarray(0, baked.count)], ref.local.map((l) => l.index));
    assert.equal(lighting.bakedLighting(i), baked); // cached while no touched style changes
    styles.setValue(32, 0);
    const off = lighting.bakedLighting(i);
    assert.ok(!off.index.subarray(0, off.count).includes(1), 'switched off');
    styles.setValue(32, 1);
  });

  it('refuses another sidecar\'s props', async () => {
    const other = await propSidecar();
    assert.throws(() => new StaticPropLighting(sidecar, other.staticProps), TypeError);
  });
});

describe('three/props', async () => {
  const THREE = await import('three');
  const { sourceToThreePosition } = await import('../src/space.js');
  const { INSTANCE_CUBE_ATTRIBUTES, getInstanceLights, patchAmbientCubeMaterial } = await import('../src/three/index.js');
  const { StaticPropInstances, createBakedColorAttribute, createBakedPropMesh, staticPropMatrix } = await import('../src/three/props.js');

  it('places a model point where the engine does: AngleMatrix (yaw Z, pitch Y, roll X), scale, origin', async () => {
    const tree = propTree();
    tree.propAngles = [[30, 120, -45], [-80, 10, 170], [0, -90, 0], [12.5, 200, 33]];
    tree.propScales = [1, 2.5, 0.5, 1];
    const s = await propSidecar(tree);
    const props = s.staticProps;
    const scale = 39.37;
    for (let i = 0; i < 4; i++) {
      const [p, y, r] = tree.propAngles[i].map((d) => (d * Math.PI) / 180);
      const source = new THREE.Matrix4().makeRotationZ(y).multiply(new THREE.Matrix4().makeRotationY(p))
        .multiply(new THREE.Matrix4().makeRotationX(r));
      for (const local of [[10, 0, 0], [0, 7, 0], [0, 0, 5], [3, -4, 12]]) {
        const world = new THREE.Vector3(...local).multiplyScalar(tree.propScales[i]).applyMatrix4(source)
          .add(new THREE.Vector3(...ORIGINS[i]));
        const expected = sourceToThreePosition(world.x, world.y, world.z, new THREE.Vector3(), scale);
        const model = sourceToThreePosition(local[0], local[1], local[2], new THREE.Vector3(), scale);
        const got = model.applyMatrix4(staticPropMatrix(props, i, scale, new THREE.Matrix4()));
        assert.ok(got.distanceTo(expected) < 1e-5, `prop ${i} ${local}: ${got.toArray()} vs ${expected.toArray()}`);
      }
    }
  });

  it('draws each model as one InstancedMesh lit per instance, re-lit when a style changes', () => {
    const lighting = new StaticPropLighting(sidecar);
    const box = new THREE.BoxGeometry(1, 1, 1);
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    const instances = new StaticPropInstances(sidecar, { geometry: (model) => (model === 0 ? box : null), material, lighting });
    assert.deepEqual([...instances.meshes.keys()], [0]);
    const mesh = /** @type {import('three').InstancedMesh} */ (instances.meshes.get(0));
    assert.equal(mesh.count, 2);
    assert.deepEqual([...instances.propsOf.get(0)], [0, 3]); // model 0's props, in prop order
    assert.deepEqual([...instances.instanceOf], [0, -1, -1, 1]);
    assert.equal(instances.group.children.length, 1);
    const check = () => {
      for (const [k, i] of [[0, 0], [1, 3]]) {
        const cube = lighting.result(i).cube;
        for (let f = 0; f < 6; f++) {
          const a = mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[f]);
          assert.deepEqual([a.getX(k), a.getY(k), a.getZ(k)], [cube[3 * f], cube[3 * f + 1], cube[3 * f + 2]], `prop ${i} face ${f}`);
        }
        assert.equal(getInstanceLights(mesh)?.lightCount(k), lighting.result(i).count);
      }
    };
    check();
    const before = lighting.result(0).cube.slice();
    sidecar.lightStyles.setValue(32, 0.25);
    assert.ok(instances.refresh() > 0);
    check();
    assert.notDeepEqual([...lighting.result(0).cube, ...lighting.result(0).color], [...before, ...new Float32Array(12)]);
    assert.equal(instances.refresh(), 0);
    sidecar.lightStyles.setValue(32, 1);
    instances.refresh();
    instances.dispose();
    assert.equal(instances.group.children.length, 0);
    assert.throws(() => new StaticPropInstances(sidecar, /** @type {any} */ ({ material })), /options.geometry/);
  });

  it('draws one geometry given for several models: each mesh its own instance attributes, the buffers shared', () => {
    const lighting = new StaticPropLighting(sidecar);
    const box = new THREE.BoxGeometry(1, 1, 1);
    const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial());
    // Twice over the same geometry: a second StaticPropInstances (or another InstancedMesh) must not be disturbed.
    const both = [0, 1].map(() => new StaticPropInstances(sidecar, { geometry: () => box, material, lighting }));
    for (const instances of both) {
      assert.deepEqual([...instances.meshes.keys()], [0, 1]);
      assert.deepEqual([...instances.propsOf.get(0)], [0, 3]);
      assert.deepEqual([...instances.propsOf.get(1)], [1, 2]);
      for (const [model, mesh] of instances.meshes) {
        assert.notEqual(mesh.geometry, box);
        assert.equal(mesh.geometry.getAttribute('position'), box.getAttribute('position')); // shared, not copied
        assert.equal(mesh.geometry.index, box.index);
        assert.deepEqual(mesh.geometry.groups, box.groups);
        const which = instances.propsOf.get(model);
        for (let k = 0; k < which.length; k++) {
          const cube = lighting.result(which[k]).cube;
          for (let f = 0; f < 6; f++) {
            const a = mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[f]);
            assert.equal(a.count, which.length);
            assert.deepEqual([a.getX(k), a.getY(k), a.getZ(k)], [cube[3 * f], cube[3 * f + 1], cube[3 * f + 2]], `model ${model} prop ${which[k]}`);
          }
          assert.equal(getInstanceLights(mesh)?.lightCount(k), lighting.result(which[k]).count);
        }
      }
    }
    const [m0, m1] = [both[0].meshes.get(0), both[0].meshes.get(1)];
    assert.notEqual(m0.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]), m1.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]));
    assert.notEqual(getInstanceLights(m0), getInstanceLights(m1));
    assert.equal(box.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]), undefined); // the caller's geometry is not changed
    sidecar.lightStyles.setValue(32, 0.25);
    lighting.refresh();
    both[0].update();
    both[1].update();
    for (const instances of both) {
      const mesh = instances.meshes.get(1);
      const cube = lighting.result(2).cube;
      assert.deepEqual([mesh.geometry.getAttribute(INSTANCE_CUBE_ATTRIBUTES[0]).getX(1)], [cube[0]]);
    }
    sidecar.lightStyles.setValue(32, 1);
    lighting.refresh();
    for (const instances of both) instances.dispose();
    assert.equal(getInstanceLights(m0), undefined);
    assert.equal(box.getAttribute('position').count, 24); // still whole for the caller
  });

  it('gives a baked prop its linear colours as a vertex colour attribute on shared geometry', () => {
    const props = sidecar.staticProps;
    const colors = createBakedColorAttribute(props, 1);
    assert.equal(colors.itemSize, 3);
    assert.equal(colors.count, 5);
    assert.deepEqual([...colors.array], [...props.bakedLinearColors(1)]);
    assert.throws(() => createBakedColorAttribute(props, 0), /no baked colours/);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(15), 3));
    const material = new THREE.MeshBasicMaterial({ vertexColors: true });
    const mesh = createBakedPropMesh(props, 1, geometry, material, { scale: 2 });
    assert.equal(mesh.geometry.getAttribute('position'), geometry.getAttribute('position')); // shared
    assert.equal(mesh.geometry.getAttribute('color').count, 5);
    assert.equal(geometry.getAttribute('color'), undefined); // the caller's geometry is not changed
    assert.deepEqual(mesh.position.toArray(), [40 / 2, -64 / 2, -50 / 2]);
    const wrong = new THREE.BufferGeometry();
    wrong.setAttribute('position', new THREE.BufferAttribute(new Float32Array(12), 3));
    assert.throws(() => createBakedPropMesh(props, 1, wrong, material), /5 baked vertices at LOD 0; the geometry has 4 vertices/);
  });
});

describe('LookupRecorder#recordProps', async () => {
  const { LookupRecorder, decodeTrace } = await import('../src/recorder.js');
  const plain = await buildSidecar(propTree(), { formatVersion: '1.2' });
  const withSha = parseSidecar({ ...plain.manifest, staticProps: STATIC_PROPS_INFO }, plain.stored, { manifestSha256: 'a'.repeat(64) });

  it('records each prop\'s lighting as the client holds it, at its lighting origin, tagged with the prop', () => {
    const lighting = new StaticPropLighting(withSha);
    const recorder = new LookupRecorder(withSha, { lighting: true });
    recorder.record(withSha, 1, 2, 3); // a plain lookup first
    assert.equal(recorder.recordProps(withSha, lighting), 4);
    assert.equal(recorder.recordProps(withSha, lighting, [2]), 1);
    const trace = decodeTrace(recorder.toMsgpack());
    assert.equal(trace.count, 6);
    assert.deepEqual([...trace.prop], [-1, 0, 1, 2, 3, 2]);
    for (const [row, i] of [[1, 0], [2, 1], [3, 2], [4, 3], [5, 2]]) {
      const r = lighting.result(i);
      assert.deepEqual([...trace.positions.subarray(3 * row, 3 * row + 3)], LIGHTING[i]);
      assert.equal(trace.leaf[row], r.leaf);
      assert.deepEqual([...trace.cube.subarray(18 * row, 18 * row + 18)], [...r.ambientCube]);
      assert.deepEqual([...trace.litCube.subarray(18 * row, 18 * row + 18)], [...r.cube]);
      assert.deepEqual([...trace.lights.subarray(4 * row, 4 * row + 4)], [...r.index]);
    }
    assert.equal(trace.styleSetCount, 1);
    assert.equal(recorder.propCount, 5);
    recorder.clear();
    recorder.record(withSha, 1, 2, 3);
    assert.equal(decodeTrace(recorder.toMsgpack()).prop, undefined); // no prop records: no field
  });

  it('refuses another sidecar\'s lighting and bad prop indices', async () => {
    const other = parseSidecar({ ...plain.manifest, staticProps: STATIC_PROPS_INFO }, plain.stored, { manifestSha256: 'b'.repeat(64) });
    const recorder = new LookupRecorder(withSha);
    assert.throws(() => recorder.recordProps(withSha, new StaticPropLighting(other)), /LookupRecorder: recordProps needs the sidecar's own/);
    assert.throws(() => recorder.recordProps(withSha, new StaticPropLighting(withSha), [7]), RangeError);
    const { encode, decode } = await import('@msgpack/msgpack');
    recorder.recordProps(withSha, new StaticPropLighting(withSha));
    const t = /** @type {any} */ (decode(recorder.toMsgpack()));
    t.prop = new Uint8Array(new Int32Array([0, -2, 1, 2]).buffer);
    assert.throws(() => decodeTrace(encode(t)), /decodeTrace: prop\[1\] is -2, below -1/);
    t.prop = new Uint8Array(12);
    assert.throws(() => decodeTrace(encode(t)), /prop must be bin of 16 bytes/);
  });
});
