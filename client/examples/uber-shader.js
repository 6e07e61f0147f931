/**
 * An "uber-shader" as a game client draws its entities: one THREE.ShaderMaterial, shared by every model
 * (`Group.clone()` shares materials), with a flat `ambient + sun * N.L` path (`useSunLighting`). Switched to
 * leafcube's lighting, the engine's leaf ambient cube plus the entity's four local lights, in three places marked
 * "leafcube (n/3)": include the chunk, call `leafcubeLighting`, patch the material. Each entity then draws with its
 * own values (an AmbientCubeEntity per model root) although all share the material.
 *
 *     import { AmbientCubeEntity, SOURCE_UNITS_PER_METRE } from 'leafcube-client';
 *     import { createUberMaterial } from './uber-shader.js'; // this repository's client/examples (not published)
 *     const material = createUberMaterial({ useSunLighting: false, color: [0.8, 0.8, 0.8] });
 *     const model = new THREE.Group().add(new THREE.Mesh(geometry, material));
 *     for (const p of spawns) {
 *       const entity = new AmbientCubeEntity(model.clone(), { scale: SOURCE_UNITS_PER_METRE });
 *       entity.object.position.copy(p);
 *       scene.add(entity.object);
 *       entity.update(sidecar);           // when it moves; entity.refresh(sidecar) each frame for light styles
 *     }
 *
 * Colours are linear; the output goes through three's `<colorspace_fragment>` (renderer.outputColorSpace).
 * The world normal uses the model matrix's rotation: uniform scales only (a non-uniform scale needs the inverse
 * transpose).
 */

import { ShaderMaterial } from 'three';
import { patchLeafcubeShader } from 'leafcube-client';

export const uberVertexShader = /* glsl */ `
out vec3 vWorldNormal;
out vec3 vWorldPosition;
void main() {
	vec4 world = modelMatrix * vec4( position, 1.0 );
	vWorldPosition = world.xyz;
	vWorldNormal = mat3( modelMatrix ) * normal;
	gl_Position = projectionMatrix * viewMatrix * world;
}
`;

export const uberFragmentShader = /* glsl */ `
uniform vec3 albedo;
#ifdef USE_SUN_LIGHTING
uniform vec3 ambientColor;
uniform vec3 sunColor;
uniform vec3 sunDirection; // towards the sun, world space, unit
#else
#include <leafcube_pars_fragment> // leafcube (1/3)
#endif
in vec3 vWorldNormal;
in vec3 vWorldPosition;
void main() {
	vec3 n = normalize( vWorldNormal );
#ifdef USE_SUN_LIGHTING
	vec3 light = ambientColor + sunColor * max( dot( n, sunDirection ), 0.0 );
#else
	vec3 light = leafcubeLighting( vWorldPosition, n ); // leafcube (2/3): cube + local lights
#endif
	gl_FragColor = vec4( albedo * light, 1.0 );
	#include <colorspace_fragment>
}
`;

/**
 * The uber material.
 * @param {{ useSunLighting?: boolean, color?: number[], ambient?: number[], sun?: number[], sunDirection?: number[] }}
 *   [options] `useSunLighting` (default true): the flat path; false: leafcube's; `color`: linear albedo; `ambient`,
 *   `sun`: linear colours of the flat path; `sunDirection`: towards the sun (normalised here)
 * @returns {ShaderMaterial}
 */
export function createUberMaterial(options = {}) {
  const useSunLighting = options.useSunLighting ?? true;
  const [dx, dy, dz] = options.sunDirection ?? [0.4, 1, 0.6];
  const length = Math.hypot(dx, dy, dz);
  const material = new ShaderMaterial({
    vertexShader: uberVertexShader,
    fragmentShader: uberFragmentShader,
    defines: useSunLighting ? { USE_SUN_LIGHTING: '' } : {},
    uniforms: {
      albedo: { value: options.color ?? [1, 1, 1] },
      ambientColor: { value: options.ambient ?? [0.2, 0.2, 0.2] },
      sunColor: { value: options.sun ?? [0.5, 0.5, 0.5] },
      sunDirection: { value: [dx / length, dy / length, dz / length] },
    },
  });
  if (!useSunLighting) patchLeafcubeShader(material); // leafcube (3/3): each drawn entity's own values
  return material;
}
