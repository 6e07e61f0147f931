#!/usr/bin/env node
/**
 * For the props tests (tests/client/test_props_parity.py, tests/verify/test_props_replay.py): light every static
 * prop of a sidecar with the JS client (leafcube-client/props StaticPropLighting), record it with the recorder's
 * recordProps, and dump what Python compares.
 *
 *   node props_trace.mjs SIDECAR_DIR TRACE.msgpack EXTRA.bin [--value STYLE=VALUE]... [--time SECONDS] [--cube-only]
 *
 * --value holds a style at a value (LightStyles#setValue) before the props are lit, then the styles advance to
 * --time and the props are refreshed (StaticPropLighting#refresh), as a renderer does each frame. The trace records
 * lighting unless --cube-only. EXTRA.bin, little-endian: BAKED_COLOR_LINEAR (float32 x 256); per prop the baked
 * run-time lighting (bakedLighting): lights int32 x 4, cube float32 x 18, styleMask uint32 x 2; then the LOD-0
 * linear colours (float32 x 3 per vertex) of every baked prop in prop order. Prints "props R relit K" on stdout.
 */

import { writeFile } from 'node:fs/promises';
import process from 'node:process';

import { loadSidecar } from '../../client/src/node.js';
import { BAKED_COLOR_LINEAR, StaticPropLighting } from '../../client/src/props.js';
import { LookupRecorder } from '../../client/src/recorder.js';

const [dir, tracePath, extraPath, ...rest] = process.argv.slice(2);
const sidecar = await loadSidecar(dir);
const values = [];
let time = 0;
let lighting = true;
for (let k = 0; k < rest.length; k++) {
  if (rest[k] === '--value') {
    const [style, value] = rest[++k].split('=');
    values.push([Number(style), Number(value)]);
  } else if (rest[k] === '--time') {
    time = Number(rest[++k]);
  } else if (rest[k] === '--cube-only') {
    lighting = false;
  } else {
    throw new Error(`props_trace.mjs: unknown option ${rest[k]}`);
  }
}
const props = new StaticPropLighting(sidecar); // lit at the start state
for (const [style, value] of values) sidecar.lightStyles.setValue(style, value);
sidecar.lightStyles.advance(time);
const relit = props.refresh();
const recorder = new LookupRecorder(sidecar, { lighting });
recorder.recordProps(sidecar, props);
await writeFile(tracePath, recorder.toMsgpack());

const r = props.count;
const parts = [new Uint8Array(BAKED_COLOR_LINEAR.buffer.slice(0))];
for (let i = 0; i < r; i++) {
  const b = props.bakedLighting(i);
  parts.push(new Uint8Array(b.index.slice().buffer), new Uint8Array(b.cube.slice().buffer),
    new Uint8Array(b.styleMask.slice().buffer));
}
for (let i = 0; i < r; i++) {
  if (props.props.isBaked(i)) parts.push(new Uint8Array(props.props.bakedLinearColors(i).buffer));
}
const total = parts.reduce((n, p) => n + p.byteLength, 0);
const out = new Uint8Array(total);
let offset = 0;
for (const p of parts) {
  out.set(p, offset);
  offset += p.byteLength;
}
await writeFile(extraPath, out);
process.stdout.write(`props ${r} relit ${relit}\n`);
