/**
 * three.js integration: built-in materials lit by Source leaf ambient cubes, per entity and per instance.
 * @module leafcube-client/three
 */

export * from './lights.js';
export * from './material.js';
export * from './entity.js';
export * from './glsl.js';
export * from './shader.js';
