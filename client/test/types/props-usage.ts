/**
 * Type-checked (never run) use of leafcube-client/props and the three.js props helper, by the package's own name:
 * `npm run typecheck`. Each `// @ts-expect-error` line is a use the declarations must refuse.
 */

import * as THREE from 'three';

import { StaticPropInstances, createBakedPropMesh, staticPropMatrix } from 'leafcube-client';
import { parseSidecar } from 'leafcube-client/core';
import {
  BAKED_COLOR_LINEAR,
  LIGHTING_ORIGIN_ILLUMPOSITION,
  STATIC_PROP_FLAGS,
  StaticPropLighting,
  StaticProps,
  staticPropsOf,
} from 'leafcube-client/props';

declare const manifest: string;
declare const arrays: ArrayBuffer;
const sidecar = parseSidecar(manifest, arrays);
const props: StaticProps = sidecar.staticProps;
const same: StaticProps = staticPropsOf(sidecar);
const origins: Float32Array = props.origins;
const isIllum: boolean = props.lightingOriginSource(0) === LIGHTING_ORIGIN_ILLUMPOSITION;
const lamp: boolean = (props.flags(0) & STATIC_PROP_FLAGS.USE_LIGHTING_ORIGIN) !== 0;
const linear: number = BAKED_COLOR_LINEAR[128];
const colours: Float32Array = props.bakedLinearColors(0, 0);
const lighting = new StaticPropLighting(sidecar);
const cube: Float32Array = lighting.result(0).cube;
const relit: number = lighting.refresh();
const baked = lighting.bakedLighting(0).styleMask;
const instances = new StaticPropInstances(sidecar, {
  geometry: (_model, name) => (name.endsWith('.mdl') ? new THREE.BoxGeometry() : null),
  material: new THREE.MeshLambertMaterial(),
  scale: 39.37,
});
const group: THREE.Group = instances.group;
const matrix: THREE.Matrix4 = staticPropMatrix(props, 0, 1, new THREE.Matrix4());
const mesh: THREE.Mesh = createBakedPropMesh(props, 0, new THREE.BufferGeometry(), new THREE.MeshBasicMaterial());
// @ts-expect-error the props are read-only
props.count = 3;
// @ts-expect-error a geometry callback is required
new StaticPropInstances(sidecar, { material: new THREE.MeshLambertMaterial() });
export { same, origins, isIllum, lamp, linear, colours, cube, relit, baked, group, matrix, mesh };
