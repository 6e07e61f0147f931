/**
 * leafcube's entity-lighting GLSL (GLSL ES 3.00, independent of three's <common>), declared once: the built-in
 * patch injects it; users' shaders include it as ShaderChunk entries (three/shader.js registers them).
 * @module leafcube-client/three/glsl
 */

/** The std140 block name: "LeafcubeAmbientCube" (`vec4 leafcubeCube[6]; vec4 leafcubeLightInfo; vec4 leafcubeLights[20];`). */
export declare const AMBIENT_CUBE_BLOCK_NAME: 'LeafcubeAmbientCube';
/** The sampler uniform of the per-instance lights texture: "leafcubeInstanceLights". */
export declare const INSTANCE_LIGHTS_UNIFORM: 'leafcubeInstanceLights';
/** The per-instance vec3 attributes of an InstancedMesh, one per Source face: leafcubeCube0 .. leafcubeCube5. */
export declare const INSTANCE_CUBE_ATTRIBUTES: readonly string[];
/** Fragment declarations: instanced (LEAFCUBE_INSTANCED), plain uniforms (LEAFCUBE_PLAIN_UNIFORMS) or the std140 block. */
export declare const LEAFCUBE_DECLARATIONS: string;
/** leafcubeAmbientCube(worldNormal), leafcubeLocalLights(worldPosition, worldNormal), leafcubeLighting(...): linear RGB. */
export declare const LEAFCUBE_FUNCTIONS: string;
/** Vertex declarations of the instanced path (empty without LEAFCUBE_INSTANCED). */
export declare const LEAFCUBE_VERTEX_DECLARATIONS: string;
/** Vertex copy of the instanced path, inside main() (empty without LEAFCUBE_INSTANCED). */
export declare const LEAFCUBE_VERTEX_COPY: string;
/** The ShaderChunk entries: leafcube_pars_fragment (declarations + functions), leafcube_pars_vertex, leafcube_vertex. */
export declare const LEAFCUBE_CHUNKS: Readonly<{ leafcube_pars_fragment: string; leafcube_pars_vertex: string; leafcube_vertex: string }>;
