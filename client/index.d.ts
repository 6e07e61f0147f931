/**
 * leafcube-client: load a leafcube sidecar and look up Source leaf ambient cubes (and, format 1.1, world lights)
 * in three.js. Subpaths without three.js: "leafcube-client/core", "leafcube-client/lighting",
 * "leafcube-client/space", "leafcube-client/recorder".
 * @module leafcube-client
 */

export * from './src/core.js';
export * from './src/space.js';
export * from './src/recorder.js';
export * from './src/props.js';
export * from './src/loader.js';
export * from './src/three/index.js';
export * from './src/three/props.js';
