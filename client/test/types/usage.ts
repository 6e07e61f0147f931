/**
 * Type-checked (never run) use of every entry point of package.json "exports", by the package's own name (so the
 * "types" conditions are what resolves): `npm run typecheck`. Each `// @ts-expect-error` line is a use the
 * declarations must refuse; tsc fails when one is accepted.
 */

import * as THREE from 'three';

import * as root from 'leafcube-client';
import {
  AmbientSidecar,
  FORMAT,
  LightStyles,
  LightingResult,
  SidecarError,
  parseManifest,
  parseSidecar,
  parseSidecarAsync,
  sha256Hex,
} from 'leafcube-client/core';
import type { CubeOutput, LightStyleEntry, ParseOptions, SidecarArrays, SidecarErrorCode } from 'leafcube-client/core';
import {
  BUILTIN_LIGHT_STYLES,
  LEAF_FLAGS_SKY,
  LIGHT_SKY,
  LIGHT_STYLE_COUNT,
  MAX_LOCAL_LIGHTS,
  WorldLights,
  clearLighting,
  lightStyleValue,
  lightStylesProblem,
} from 'leafcube-client/lighting';
import type { WorldLightArrays } from 'leafcube-client/lighting';
import { AmbientSidecarLoader } from 'leafcube-client/loader';
import { LookupRecorder, TRACE_FORMAT_NAME, decodeTrace } from 'leafcube-client/recorder';
import type { Trace } from 'leafcube-client/recorder';
import {
  SOURCE_UNITS_PER_METRE,
  cubeToThreeFaceOrder,
  sourceToThreeDirection,
  sourceToThreePosition,
  threeToSourcePosition,
} from 'leafcube-client/space';
import type { XYZ } from 'leafcube-client/space';
import {
  AmbientCubeEntity,
  describeLocalLight,
  evaluateAmbientCube,
  patchAmbientCubeMaterial,
  refreshInstanceCubes,
  setInstanceCube,
  setupInstanceCubes,
  updateInstanceCubes,
} from 'leafcube-client/three';
import pkg from 'leafcube-client/package.json' with { type: 'json' };

declare const manifestText: string;
declare const stored: Uint8Array;
declare const storedBuffer: ArrayBuffer;

/** Compile-time equality of two types. */
type Equal<A, B> = (<T>() => T extends A ? 1 : 2) extends <T>() => T extends B ? 1 : 2 ? true : false;
function expectType<T extends true>(): void {}

// --- the package root re-exports the subpaths ---------------------------------------------------------------------
expectType<Equal<typeof root.parseSidecar, typeof parseSidecar>>();
expectType<Equal<typeof root.AmbientSidecarLoader, typeof AmbientSidecarLoader>>();
expectType<Equal<typeof root.LookupRecorder, typeof LookupRecorder>>();
expectType<Equal<typeof root.patchAmbientCubeMaterial, typeof patchAmbientCubeMaterial>>();
expectType<Equal<typeof root.sourceToThreePosition, typeof sourceToThreePosition>>();
expectType<Equal<typeof root.LightingResult, typeof LightingResult>>();
const name: string = pkg.name;

// --- core: parsing and lookups -------------------------------------------------------------------------------------
export function lookups(): number {
  const options: ParseOptions = { maxByteLength: 1 << 20 };
  const sidecar: AmbientSidecar = parseSidecar(manifestText, stored, options);
  const leaf: number = sidecar.findLeaf(0, 0, 64);
  const cube = new Float32Array(18);
  const lit: boolean = sidecar.sampleAmbientCube(0, 0, 64, cube);
  sidecar.sampleAmbientCubeInLeaf(leaf, 0, 0, 64, [] as number[], 0);
  const out: CubeOutput = new Float64Array(18);
  sidecar.sampleAmbientCube(1, 2, 3, out, 0);
  const arrays: SidecarArrays = sidecar.arrays;
  const planes: Float32Array = arrays.planes;
  const lightParams: Float32Array | undefined = arrays.lightParams;
  const version: string = sidecar.formatVersion;
  const count: number = sidecar.counts.leafs + sidecar.lightCount;
  const manifest: Record<string, any> = parseManifest(manifestText);
  // @ts-expect-error: positions are numbers
  sidecar.findLeaf('0', 0, 0);
  // @ts-expect-error: the output is 18 numbers, not a string
  sidecar.sampleAmbientCube(0, 0, 0, 'cube');
  // @ts-expect-error: the views are read-only properties
  sidecar.arrays = arrays;
  // @ts-expect-error: a 1.1 array may be absent
  const info: Int32Array = arrays.lightInfo;
  return leaf + Number(lit) + planes.length + (lightParams?.length ?? 0) + version.length + count +
    Object.keys(manifest).length + info.length;
}

export async function parsing(): Promise<string | null> {
  const sidecar = await parseSidecarAsync(manifestText, storedBuffer, { verifySha256: true });
  const hex: string = await sha256Hex(stored);
  const declared: string = FORMAT.version;
  try {
    parseSidecar('{}', stored);
  } catch (e) {
    if (e instanceof SidecarError) {
      const code: SidecarErrorCode = e.code;
      const reason: string = e.reason;
      const url: string | null = e.url;
      return `${code} ${reason} ${url} ${hex} ${declared}`;
    }
  }
  // @ts-expect-error: verifySha256 is a boolean
  await parseSidecarAsync(manifestText, stored, { verifySha256: 'yes' });
  // @ts-expect-error: not a code of SIDECAR_ERROR_CODES
  new SidecarError('nope', 'reason');
  return sidecar.manifestSha256;
}

// --- lighting: LightingResult, computeLighting, LightStyles --------------------------------------------------------
export function lighting(sidecar: AmbientSidecar): number {
  const result = new LightingResult();
  const same: LightingResult = sidecar.computeLighting(100, -20, 64.5, result);
  const folded: Float32Array = same.cube;
  let sum = folded[0] + result.ambientCube[0];
  for (let i = 0; i < result.count; i++) {
    const type: number = result.type[i];
    if (type === LIGHT_SKY) sum += result.direction[3 * i];
    sum += result.color[3 * i] + result.position[3 * i] + result.attenuation[4 * i] + result.cone[3 * i] + result.score[i];
  }
  const mask: Uint32Array = result.styleMask;
  const styles: LightStyles = sidecar.lightStyles;
  const changed: boolean = styles.setOn('desk_lamp', false) || styles.setOn(32, true);
  styles.setPattern(33, 'mmamammmmammamamaaamammma');
  styles.setValue(34, 0.5);
  styles.advance(1.25);
  const pattern: string | null = styles.patternOf(33);
  const named: number[] = styles.stylesOf('desk_lamp');
  const entries: readonly LightStyleEntry[] = styles.styles;
  const fresh = new LightStyles([{ style: 32, pattern: 'az', startsOn: true, targetnames: ['lamp'] }]);
  sum += fresh.values[32] + fresh.changedAt[32] + fresh.version + fresh.time + lightStyleValue('m');
  const problem: string | null = lightStylesProblem([{ style: 0 }]);
  const constants: [0 | 1 | 2 | 3, 64, 4, 1] = [LIGHT_SKY, LIGHT_STYLE_COUNT, MAX_LOCAL_LIGHTS, LEAF_FLAGS_SKY];
  const flicker: string = BUILTIN_LIGHT_STYLES[1];
  clearLighting(result);
  // @ts-expect-error: computeLighting writes into a LightingResult, not an array
  sidecar.computeLighting(0, 0, 0, new Float32Array(18));
  // @ts-expect-error: the result's arrays are preallocated (read-only properties)
  result.cube = new Float32Array(18);
  // @ts-expect-error: an entry has a pattern, startsOn and targetnames
  new LightStyles([{ style: 1 }]);
  // @ts-expect-error: setOn needs on = true or false
  styles.setOn('desk_lamp');
  // @ts-expect-error: a style value is a number
  styles.setValue(1, 'm');
  // @ts-expect-error: LIGHT_SKY is the literal 3
  const notSky: 2 = LIGHT_SKY;
  return sum + mask[0] + Number(changed) + (pattern?.length ?? 0) + named.length + entries.length +
    (problem?.length ?? 0) + constants.length + flicker.length + notSky;
}

export function worldLights(arrays: WorldLightArrays, out: LightingResult): number {
  const lights = new WorldLights(arrays, { leafs: 1, lights: 0, clusters: 0, visibleLights: 0 }, (message) => {
    throw new Error(message);
  });
  lights.evaluate(0, true, 0, 0, 0, new Float64Array(64), out);
  // @ts-expect-error: the style values are a Float64Array
  lights.evaluate(0, true, 0, 0, 0, [1, 1], out);
  return lights.listRow(0) + lights.count + lights.longestList;
}

// --- the loader (three.js Loader) ---------------------------------------------------------------------------------
export async function loading(): Promise<AmbientSidecar> {
  const loader = new AmbientSidecarLoader(new THREE.LoadingManager()).setVerifySha256(true).setZstdDecoder(null);
  const loaderBase: THREE.Loader<AmbientSidecar> = loader;
  loader.load('maps/itemtest/', (s) => s.findLeaf(0, 0, 0), undefined, (e: Error) => e.message);
  const parsed: AmbientSidecar = await loader.parse(manifestText, stored);
  // @ts-expect-error: setVerifySha256 takes a boolean
  loader.setVerifySha256('yes');
  return loaderBase === loader ? parsed : loader.loadAsync('maps/itemtest/');
}

// --- the recorder and traces --------------------------------------------------------------------------------------
export function recording(sidecar: AmbientSidecar): Trace {
  const recorder = new LookupRecorder(sidecar, { lighting: true, initialCapacity: 1024 });
  const lit: boolean = recorder.record(sidecar, 0, 0, 64);
  const bytes: Uint8Array = recorder.toMsgpack();
  const trace = decodeTrace(bytes);
  const format: typeof TRACE_FORMAT_NAME = trace.format;
  const positions: Float64Array = trace.positions;
  const lights: Int32Array | undefined = trace.lights;
  recorder.clear();
  // @ts-expect-error: record needs x, y and z
  recorder.record(sidecar, 0, 0);
  // @ts-expect-error: a trace is bytes, not text
  decodeTrace('leafcube.trace');
  return lit && format && positions && lights ? trace : decodeTrace(storedBuffer);
}

// --- space helpers ------------------------------------------------------------------------------------------------
export function space(): THREE.Vector3 {
  const v = new THREE.Vector3();
  const same: THREE.Vector3 = sourceToThreePosition(1, 2, 3, v, SOURCE_UNITS_PER_METRE);
  const p: XYZ = threeToSourcePosition(same.x, same.y, same.z, { x: 0, y: 0, z: 0 }, SOURCE_UNITS_PER_METRE);
  sourceToThreeDirection(0, 0, 1, v);
  const threeCube: Float32Array = cubeToThreeFaceOrder(new Float32Array(18));
  const into: number[] = cubeToThreeFaceOrder(new Float32Array(18), new Array<number>(18));
  // @ts-expect-error: a target needs x, y and z
  sourceToThreePosition(1, 2, 3, { x: 0, y: 0 });
  return p.x + threeCube[0] + into[0] > 0 ? same : v;
}

// --- three.js: materials, entities, instanced crowds --------------------------------------------------------------
export function scene(sidecar: AmbientSidecar): number {
  const material = patchAmbientCubeMaterial(new THREE.MeshLambertMaterial({ color: 0xffffff }));
  const lambert: THREE.MeshLambertMaterial = material; // the patch returns the material it was given
  const standard: THREE.MeshStandardMaterial = patchAmbientCubeMaterial(new THREE.MeshStandardMaterial(), {
    fallbackCube: new Float32Array(18),
  });
  const geometry = new THREE.SphereGeometry(1, 16, 8);
  const model = new THREE.Group().add(new THREE.Mesh(geometry, lambert), new THREE.Mesh(geometry, standard));
  const entity = new AmbientCubeEntity(model, { scale: SOURCE_UNITS_PER_METRE });
  entity.setLightingOrigin({ x: 0, y: 0.5, z: 0 }, 'local').setLightingOrigin(null);
  const lit: boolean = entity.update(sidecar);
  const relit: boolean = entity.refresh(sidecar);
  const result: LightingResult = entity.lighting;
  const text: string = result.count > 0 ? describeLocalLight(result, 0) : '';
  const irradiance = evaluateAmbientCube(entity.cube, 0, 0, 1, new Float32Array(3));
  const crowd = new THREE.InstancedMesh(geometry.clone(), material, 4);
  setupInstanceCubes(crowd);
  setInstanceCube(crowd, 0, entity.cube);
  const n: number = updateInstanceCubes(crowd, sidecar, { scale: SOURCE_UNITS_PER_METRE }) +
    refreshInstanceCubes(crowd, sidecar);
  // @ts-expect-error: the patch takes a three.js material
  patchAmbientCubeMaterial(42);
  // @ts-expect-error: scale is a number (Source units per scene unit)
  new AmbientCubeEntity(model, { scale: 'metres' });
  // @ts-expect-error: the origin's space is 'local', 'world' or 'source'
  entity.setLightingOrigin({ x: 0, y: 0, z: 0 }, 'scene');
  // @ts-expect-error: the entity's cube is read-only
  entity.cube = new Float32Array(18);
  return Number(lit) + Number(relit) + text.length + irradiance[0] + n + name.length;
}
