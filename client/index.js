/**
 * leafcube-client: load a leafcube sidecar and look up Source leaf ambient cubes in three.js.
 *
 * Subpath exports (no three.js needed): `leafcube-client/core` (parsing, lookups, computeLighting; it re-exports
 * LightingResult and LightStyles), `leafcube-client/lighting` (those and the evaluation itself),
 * `leafcube-client/space` (Source <-> three.js conversions), `leafcube-client/recorder` (lookup traces). This
 * entry adds the three.js loader and `leafcube-client/three` (materials lit by ambient cubes, entities, instanced
 * crowds) and re-exports all of them. Every sidecar refused is a `SidecarError` (with a `code`).
 *
 * @module leafcube-client
 */

export * from './src/core.js';
export * from './src/space.js';
export * from './src/recorder.js';
export * from './src/props.js';
export * from './src/loader.js';
export * from './src/three/index.js';
export * from './src/three/props.js';
