/**
 * The GLSL of leafcube's entity lighting, declared once: the built-in material patch (three/material.js) injects
 * it, and users' own shaders include it from `THREE.ShaderChunk` under prefixed names (three/shader.js registers
 * them). GLSL ES 3.00 (`in` / `out`, `texelFetch`, `gl_InstanceID`), and nothing from three's `<common>` (no `PI`,
 * no `saturate`), so that a `RawShaderMaterial` with `glslVersion: THREE.GLSL3` can include it as well as a
 * `ShaderMaterial` or a built-in material.
 *
 * Chunks (the keys of {@link LEAFCUBE_CHUNKS}):
 * - `leafcube_pars_fragment`: the declarations, then the functions
 *     `vec3 leafcubeAmbientCube( vec3 worldNormal )`: the cube's irradiance for a unit normal in three's world space
 *       (Source faces +X, -X, +Y, -Y, +Z, -Z mapped as three (x, y, z) -> Source (x, -z, y), weights n * n);
 *     `vec3 leafcubeLocalLights( vec3 worldPosition, vec3 worldNormal )`: the entity's up to four local lights
 *       (Lambert: color * dist * cone * max(0, N.D) each; position in three world space, scene units);
 *     `vec3 leafcubeLighting( vec3 worldPosition, vec3 worldNormal )`: their sum, the engine's diffuse light;
 *     `bool leafcubeLocalLight( int i, vec3 worldPosition, out vec3 D, out vec3 color, out float weight )`: light i
 *       alone (false past the entity's count): its unit world direction D and color x dist x cone, for a shader's
 *       own specular (the built-in patch's `localLightSpecular` hands it to three's direct-light BRDF).
 *   Linear RGB; multiply by the albedo (no 1/PI: Source's lighting is albedo x light).
 *   Where the values come from is chosen by a define: `LEAFCUBE_INSTANCED` (per-instance attributes and the
 *   lights texture of an InstancedMesh), `LEAFCUBE_PLAIN_UNIFORMS` (plain uniforms `leafcubeCube[6]`,
 *   `leafcubeLightInfo`, `leafcubeLights[20]`, all vec4), else the std140 block {@link AMBIENT_CUBE_BLOCK_NAME}.
 * - `leafcube_pars_vertex`, `leafcube_vertex`: for `LEAFCUBE_INSTANCED` only (empty otherwise): the per-instance
 *   cube attributes and the instance index passed to the fragment shader. Include them in the vertex shader
 *   (declarations at global scope; `leafcube_vertex` inside main()).
 *
 * @module leafcube-client/three/glsl
 */

import { FORMAT } from '../format.js';
import { MAX_LOCAL_LIGHTS, PACKED_LIGHTS_VEC4S } from './lights.js';

/**
 * The name of the std140 uniform block:
 * `uniform LeafcubeAmbientCube { vec4 leafcubeCube[6]; vec4 leafcubeLightInfo; vec4 leafcubeLights[20]; }`
 * (the cube, then the packed local lights: see {@link module:leafcube-client/three/lights}).
 */
export const AMBIENT_CUBE_BLOCK_NAME = 'LeafcubeAmbientCube';

/** The sampler uniform of an InstancedMesh's per-instance local lights (an InstanceLights texture). */
export const INSTANCE_LIGHTS_UNIFORM = 'leafcubeInstanceLights';

/**
 * The per-instance vec3 attributes an InstancedMesh needs, one per cube face in Source order
 * (+X, -X, +Y, -Y, +Z, -Z), linear RGB.
 */
export const INSTANCE_CUBE_ATTRIBUTES = Object.freeze([
  'leafcubeCube0',
  'leafcubeCube1',
  'leafcubeCube2',
  'leafcubeCube3',
  'leafcubeCube4',
  'leafcubeCube5',
]);

/**
 * A number as a GLSL ES 3.00 float literal (always with a decimal point or an exponent: GLSL does not convert an
 * int literal to float).
 * @param {number} value finite
 */
function glslFloat(value) {
  const text = String(value);
  return /[.e]/.test(text) ? text : `${text}.0`;
}

/** The declarations of the fragment stage: where the cube and the lights are read from (chosen by a define). */
export const LEAFCUBE_DECLARATIONS = /* glsl */ `
// leafcube: Source leaf ambient cube, faces +X, -X, +Y, -Y, +Z, -Z (Source axes), linear RGB, and up to
// ${MAX_LOCAL_LIGHTS} local lights (three world space, scene units; distances in Source units: x scale)
#if defined( LEAFCUBE_INSTANCED )
in vec3 vLeafcubeCube0;
in vec3 vLeafcubeCube1;
in vec3 vLeafcubeCube2;
in vec3 vLeafcubeCube3;
in vec3 vLeafcubeCube4;
in vec3 vLeafcubeCube5;
#define LEAFCUBE_FACE0 vLeafcubeCube0
#define LEAFCUBE_FACE1 vLeafcubeCube1
#define LEAFCUBE_FACE2 vLeafcubeCube2
#define LEAFCUBE_FACE3 vLeafcubeCube3
#define LEAFCUBE_FACE4 vLeafcubeCube4
#define LEAFCUBE_FACE5 vLeafcubeCube5
// per instance ${PACKED_LIGHTS_VEC4S} RGBA32F texels (count, scale, 0, 0; then 5 per light), rows of whole instances
flat in int vLeafcubeInstance;
uniform highp sampler2D ${INSTANCE_LIGHTS_UNIFORM};
// where the instance's texels start; x < 0: no lights texture (the 1x1 default) or an instance past its rows
ivec2 leafcubeLightsBase() {
	ivec2 size = textureSize( ${INSTANCE_LIGHTS_UNIFORM}, 0 );
	int perRow = size.x / ${PACKED_LIGHTS_VEC4S};
	if ( perRow == 0 ) return ivec2( - 1 );
	ivec2 base = ivec2( ( vLeafcubeInstance % perRow ) * ${PACKED_LIGHTS_VEC4S}, vLeafcubeInstance / perRow );
	return base.y >= size.y ? ivec2( - 1 ) : base;
}
#define LEAFCUBE_LIGHTS_BASE ivec2 leafcubeBase = leafcubeLightsBase();
#define LEAFCUBE_LIGHT_INFO ( leafcubeBase.x < 0 ? vec4( 0.0, 1.0, 0.0, 0.0 ) : texelFetch( ${INSTANCE_LIGHTS_UNIFORM}, leafcubeBase, 0 ) )
#define LEAFCUBE_LIGHT( i, k ) texelFetch( ${INSTANCE_LIGHTS_UNIFORM}, leafcubeBase + ivec2( 1 + 5 * ( i ) + ( k ), 0 ), 0 )
#else
#if defined( LEAFCUBE_PLAIN_UNIFORMS )
uniform vec4 leafcubeCube[ 6 ];
uniform vec4 leafcubeLightInfo; // count, scale (Source units per scene unit), 0, 0
uniform vec4 leafcubeLights[ ${MAX_LOCAL_LIGHTS * 5} ]; // 5 per light
#else
layout(std140) uniform ${AMBIENT_CUBE_BLOCK_NAME} {
	vec4 leafcubeCube[ 6 ];
	vec4 leafcubeLightInfo; // count, scale (Source units per scene unit), 0, 0
	vec4 leafcubeLights[ ${MAX_LOCAL_LIGHTS * 5} ]; // 5 per light
};
#endif
#define LEAFCUBE_FACE0 leafcubeCube[ 0 ].rgb
#define LEAFCUBE_FACE1 leafcubeCube[ 1 ].rgb
#define LEAFCUBE_FACE2 leafcubeCube[ 2 ].rgb
#define LEAFCUBE_FACE3 leafcubeCube[ 3 ].rgb
#define LEAFCUBE_FACE4 leafcubeCube[ 4 ].rgb
#define LEAFCUBE_FACE5 leafcubeCube[ 5 ].rgb
#define LEAFCUBE_LIGHTS_BASE
#define LEAFCUBE_LIGHT_INFO leafcubeLightInfo
#define LEAFCUBE_LIGHT( i, k ) leafcubeLights[ 5 * ( i ) + ( k ) ]
#endif
`;

/** The lighting functions (after {@link LEAFCUBE_DECLARATIONS}). */
export const LEAFCUBE_FUNCTIONS = /* glsl */ `
// The Source shader's evaluation (common_vs_fxc.h AmbientLight): w = n * n, one face per axis by sign.
vec3 leafcubeAmbientCube( const in vec3 threeWorldNormal ) {
	vec3 n = vec3( threeWorldNormal.x, - threeWorldNormal.z, threeWorldNormal.y ); // three -> Source axes
	vec3 w = n * n;
	return w.x * ( n.x < 0.0 ? LEAFCUBE_FACE1 : LEAFCUBE_FACE0 )
		+ w.y * ( n.y < 0.0 ? LEAFCUBE_FACE3 : LEAFCUBE_FACE2 )
		+ w.z * ( n.z < 0.0 ? LEAFCUBE_FACE5 : LEAFCUBE_FACE4 );
}
// A surface light's emitter term is its cosine -D.direction where that is > this, else 0 (the spec's surface cut,
// ON_EPSILON / 10 as in the engine's Engine_WorldLightAngle; float32(0.01) here decides as the engine's float vs double).
const float leafcubeSurfaceEmitterMin = ${glslFloat(FORMAT.constants.surfaceEmitterMin)};
// Local light i of the entity at P (world position): false when i >= its light count; else D, the unit world direction
// towards the light, its color and weight = dist * cone (the spec's per-pixel terms but N.D: the diffuse term is
// color * weight * max(0, N.D); a shader's own specular can use D, color and weight too).
// Per light: position, type | direction, radius | color | constant, linear, quadratic | stopdot, stopdot2, exponent.
bool leafcubeLocalLight( const in int i, const in vec3 P, out vec3 D, out vec3 color, out float weight ) {
	LEAFCUBE_LIGHTS_BASE
	vec4 info = LEAFCUBE_LIGHT_INFO;
	if ( i >= int( info.x ) ) return false;
	float scale = info.y;
	vec4 lp = LEAFCUBE_LIGHT( i, 0 );
	vec4 ld = LEAFCUBE_LIGHT( i, 1 );
	float dist;
	if ( lp.w > 2.5 ) { // sun: the light travels along direction
		D = - ld.xyz;
		dist = 1.0;
	} else {
		vec3 toLight = ( lp.xyz - P ) * scale; // Source units
		float d2 = dot( toLight, toLight );
		float d = sqrt( d2 );
		D = d > 0.0 ? toLight / d : vec3( 0.0 );
		if ( ld.w > 0.0 && d > ld.w ) {
			dist = 0.0; // beyond the radius
		} else if ( lp.w < 0.5 ) {
			dist = 1.0 / max( 1.0, d2 ); // surface
		} else {
			vec4 la = LEAFCUBE_LIGHT( i, 3 );
			float den = la.x + la.y * d + la.z * d2;
			dist = den > 0.0 ? 1.0 / den : 0.0;
		}
	}
	vec4 lc = LEAFCUBE_LIGHT( i, 4 );
	float cosine = - dot( D, ld.xyz );
	float cone;
	if ( lp.w < 0.5 ) { // surface: the emitter cosine, 0 seen edge-on or from behind (a threshold, not a ramp)
		cone = cosine > leafcubeSurfaceEmitterMin ? cosine : 0.0;
	} else {
		cone = cosine <= lc.y ? 0.0 : cosine >= lc.x ? 1.0 : pow( ( cosine - lc.y ) / ( lc.x - lc.y ), lc.z );
	}
	color = LEAFCUBE_LIGHT( i, 2 ).rgb;
	weight = dist * cone;
	return true;
}
// The local lights' diffuse light (the spec's per-pixel terms): color * dist * cone * max(0, N.D) each; P world
// position, N world normal.
vec3 leafcubeLocalLights( const in vec3 P, const in vec3 N ) {
	vec3 sum = vec3( 0.0 );
	for ( int i = 0; i < ${MAX_LOCAL_LIGHTS}; i ++ ) {
		vec3 D;
		vec3 color;
		float weight;
		if ( ! leafcubeLocalLight( i, P, D, color, weight ) ) break;
		sum += color * ( weight * max( 0.0, dot( N, D ) ) );
	}
	return sum;
}
// The engine's diffuse light at a point of the entity: the cube plus the local lights (multiply by the albedo).
vec3 leafcubeLighting( const in vec3 P, const in vec3 N ) {
	return leafcubeAmbientCube( N ) + leafcubeLocalLights( P, N );
}
`;

/** The vertex-stage declarations of the instanced path (global scope). */
export const LEAFCUBE_VERTEX_DECLARATIONS = /* glsl */ `
#if defined( LEAFCUBE_INSTANCED )
in vec3 leafcubeCube0;
in vec3 leafcubeCube1;
in vec3 leafcubeCube2;
in vec3 leafcubeCube3;
in vec3 leafcubeCube4;
in vec3 leafcubeCube5;
out vec3 vLeafcubeCube0;
out vec3 vLeafcubeCube1;
out vec3 vLeafcubeCube2;
out vec3 vLeafcubeCube3;
out vec3 vLeafcubeCube4;
out vec3 vLeafcubeCube5;
flat out int vLeafcubeInstance;
#endif
`;

/** The vertex-stage copy of the instanced path (inside main()). */
export const LEAFCUBE_VERTEX_COPY = /* glsl */ `
#if defined( LEAFCUBE_INSTANCED )
	vLeafcubeCube0 = leafcubeCube0;
	vLeafcubeCube1 = leafcubeCube1;
	vLeafcubeCube2 = leafcubeCube2;
	vLeafcubeCube3 = leafcubeCube3;
	vLeafcubeCube4 = leafcubeCube4;
	vLeafcubeCube5 = leafcubeCube5;
	vLeafcubeInstance = gl_InstanceID;
#endif
`;

/**
 * The chunks users' shaders include (`#include <leafcube_pars_fragment>` ...), by their ShaderChunk names.
 * @type {Readonly<{ leafcube_pars_fragment: string, leafcube_pars_vertex: string, leafcube_vertex: string }>}
 */
export const LEAFCUBE_CHUNKS = Object.freeze({
  leafcube_pars_fragment: `${LEAFCUBE_DECLARATIONS}${LEAFCUBE_FUNCTIONS}`,
  leafcube_pars_vertex: LEAFCUBE_VERTEX_DECLARATIONS,
  leafcube_vertex: LEAFCUBE_VERTEX_COPY,
});
