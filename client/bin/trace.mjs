#!/usr/bin/env node
/**
 * trace.mjs: look up many points in a sidecar and write a leafcube.trace msgpack.
 *
 *   node client/bin/trace.mjs SIDECAR_DIR POINTS.f64 -o TRACE.msgpack [--no-verify]
 *       [--lighting [--style STYLE=PATTERN|VALUE]... [--on STYLE]... [--off STYLE]... [--time SECONDS]]
 *
 * POINTS.f64 holds raw little-endian float64 x, y, z triples in Source units. The sidecar is read from disk with
 * the core module only (no three.js); its sha256 sums are verified unless --no-verify. The trace (format 1.2)
 * names the sidecar by its manifest sha256 and by what it holds (the manifest's buffer.sha256, source.sha256,
 * source.fileName and lighting.flavour), which `leafcube replay` identifies it by, whatever its compression.
 * With --lighting every point is a computeLighting with the light styles set as asked. One summary line goes to
 * stderr. Exit codes: 0 done, 2 bad input (usage, missing file, bad points length, bad sidecar, bad style),
 * 1 anything else.
 */

import { readFile, stat, writeFile } from 'node:fs/promises';
import path from 'node:path';
import process from 'node:process';

import { parseLayout, parseSidecarAsync } from '../src/core.js';
import { LookupRecorder } from '../src/recorder.js';

const USAGE = `usage: trace.mjs SIDECAR_DIR POINTS.f64 -o TRACE.msgpack [--no-verify]
         [--lighting [--style STYLE=PATTERN|VALUE]... [--on STYLE]... [--off STYLE]... [--time SECONDS]]

Looks up every point of POINTS.f64 (raw little-endian float64 x, y, z triples, Source units) in the sidecar
SIDECAR_DIR (manifest.json + arrays.bin or arrays.bin.zst) and writes a leafcube.trace msgpack (format 1.2:
the sidecar named by its manifest sha256 and by content, its buffer, source and flavour).

  -o, --output FILE   where to write the trace (required)
  --no-verify         skip the sha256 checks of the sidecar
  --lighting          record computeLighting for every point: local lights, folded cube and the style values
                      (without it the trace is cube only)
  --style STYLE=P     (with --lighting; repeatable) STYLE plays pattern P ('a'..'z', from time 0), or holds the
                      value P when P is a number (>= 0; 1 = 'm'). STYLE is a style number 0..63 or a light
                      targetname from the manifest (every style of those lights).
  --on STYLE          (with --lighting; repeatable) switch STYLE (number or targetname) on: its default pattern
  --off STYLE         (with --lighting; repeatable) switch STYLE off ('a', 0)
  --time SECONDS      (with --lighting) advance the styles to this time (seconds from 0, 10 characters a
                      second) after the --style/--on/--off settings, which apply in order at time 0
  -h, --help          show this help

Exit status: 0 done, 2 bad input, 1 unexpected failure.`;

/** An error that exits with status 2 and a one-line message. */
class InputError extends Error {}

/**
 * @typedef {{ kind: 'style', target: string, value: string } | { kind: 'on' | 'off', target: string }} StyleSetting
 */

/**
 * @param {string[]} argv
 * @returns {{ help: true } | { help: false, sidecarDir: string, pointsPath: string, output: string, verify: boolean,
 *   lighting: boolean, settings: StyleSetting[], time: number | null }}
 */
function parseArgs(argv) {
  const positional = [];
  let output = null;
  let verify = true;
  let lighting = false;
  /** @type {StyleSetting[]} */
  const settings = [];
  let time = null;
  /** The value of an option given as `--name VALUE` or `--name=VALUE`. */
  const valueOf = (/** @type {number} */ i, /** @type {string} */ name, /** @type {string} */ what) => {
    const arg = argv[i];
    if (arg.startsWith(`${name}=`)) return { value: arg.slice(name.length + 1), next: i };
    if (i + 1 >= argv.length) throw new InputError(`${name} needs ${what}`);
    return { value: argv[i + 1], next: i + 1 };
  };
  const is = (/** @type {string} */ arg, /** @type {string} */ name) => arg === name || arg.startsWith(`${name}=`);
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === '-h' || arg === '--help') return { help: true };
    if (arg === '-o' || arg === '--output') {
      if (i + 1 >= argv.length) throw new InputError(`${arg} needs a file name`);
      output = argv[++i];
    } else if (arg.startsWith('--output=')) {
      output = arg.slice('--output='.length);
    } else if (arg === '--no-verify') {
      verify = false;
    } else if (arg === '--lighting') {
      lighting = true;
    } else if (is(arg, '--style')) {
      const { value, next } = valueOf(i, '--style', 'STYLE=PATTERN or STYLE=VALUE');
      i = next;
      const eq = value.indexOf('=');
      if (eq <= 0 || eq === value.length - 1) throw new InputError(`--style ${value}: expected STYLE=PATTERN or STYLE=VALUE`);
      settings.push({ kind: 'style', target: value.slice(0, eq), value: value.slice(eq + 1) });
    } else if (is(arg, '--on') || is(arg, '--off')) {
      const name = arg.startsWith('--on') ? '--on' : '--off';
      const { value, next } = valueOf(i, name, 'a style number or targetname');
      i = next;
      if (value === '') throw new InputError(`${name} needs a style number or targetname`);
      settings.push({ kind: name === '--on' ? 'on' : 'off', target: value });
    } else if (is(arg, '--time')) {
      const { value, next } = valueOf(i, '--time', 'a time in seconds');
      i = next;
      time = Number(value);
      if (value.trim() === '' || !Number.isFinite(time)) throw new InputError(`--time ${value}: not a finite number of seconds`);
    } else if (arg.startsWith('-') && arg !== '-') {
      throw new InputError(`unknown option ${arg} (see --help)`);
    } else {
      positional.push(arg);
    }
  }
  if (positional.length !== 2) throw new InputError('expected SIDECAR_DIR and POINTS.f64 (see --help)');
  if (!output) throw new InputError('missing -o TRACE.msgpack (see --help)');
  if (!lighting && (settings.length > 0 || time !== null)) {
    throw new InputError('--style, --on, --off and --time need --lighting');
  }
  return { help: false, sidecarDir: positional[0], pointsPath: positional[1], output, verify, lighting, settings, time };
}

/**
 * The styles a --style/--on/--off target names: a style number 0..63, or every style of a targetname.
 * @param {import('../src/lighting.js').LightStyles} styles
 * @param {string} target
 * @returns {number[]}
 */
function stylesNamed(styles, target) {
  if (/^\d+$/.test(target)) {
    const style = Number(target);
    if (style > 63) throw new InputError(`style ${target} is not in 0..63`);
    return [style];
  }
  const found = styles.stylesOf(target);
  if (found.length === 0) throw new InputError(`no light style has the targetname ${JSON.stringify(target)}`);
  return found;
}

/**
 * Applies the --style/--on/--off settings in order, then --time.
 * @param {import('../src/lighting.js').LightStyles} styles
 * @param {StyleSetting[]} settings
 * @param {number | null} time
 */
function applyStyles(styles, settings, time) {
  for (const setting of settings) {
    const targets = stylesNamed(styles, setting.target);
    try {
      for (const style of targets) {
        if (setting.kind === 'on' || setting.kind === 'off') {
          styles.setOn(style, setting.kind === 'on');
        } else if (/^[a-z]+$/.test(setting.value)) {
          styles.setPattern(style, setting.value);
        } else {
          const value = Number(setting.value);
          if (setting.value.trim() === '' || Number.isNaN(value)) {
            throw new InputError(`--style ${setting.target}=${setting.value}: not a pattern of 'a'..'z' or a number`);
          }
          styles.setValue(style, value);
        }
      }
    } catch (e) {
      if (e instanceof InputError) throw e;
      throw new InputError(`--${setting.kind} ${setting.target}: ${/** @type {Error} */ (e).message}`);
    }
  }
  if (time !== null) styles.advance(time);
}

/**
 * Read a whole input file, after checking it is a regular file of an acceptable size (a FIFO
 * would block, and a buffer of the wrong size is refused before it is read).
 * @param {string} file
 * @param {string} what
 * @param {{ maxBytes?: number, exactBytes?: number }} [limits]
 */
async function readInput(file, what, limits = {}) {
  try {
    const info = await stat(file);
    if (!info.isFile()) throw new InputError(`${what} ${file} is not a regular file`);
    if (limits.maxBytes !== undefined && info.size > limits.maxBytes) {
      throw new InputError(`${what} ${file}: ${info.size} bytes, over the ${limits.maxBytes}-byte limit`);
    }
    if (limits.exactBytes !== undefined && info.size !== limits.exactBytes) {
      throw new InputError(`${what} ${file}: expected ${limits.exactBytes} bytes (manifest), found ${info.size}`);
    }
    return await readFile(file);
  } catch (e) {
    if (e instanceof InputError) throw e;
    const err = /** @type {NodeJS.ErrnoException} */ (e);
    throw new InputError(`cannot read ${what} ${file}: ${err.code === 'ENOENT' ? 'no such file' : err.message}`);
  }
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  if (args.help) {
    process.stdout.write(`${USAGE}\n`);
    return;
  }

  const manifestPath = path.join(args.sidecarDir, 'manifest.json');
  const manifestBytes = await readInput(manifestPath, 'manifest', { maxBytes: 1 << 20 });
  // The manifest is checked once (format first, the buffer-uri rule, the whole layout); the buffer
  // is read only then, and parsing takes the checked layout.
  let layout;
  try {
    layout = parseLayout(manifestBytes);
  } catch (e) {
    throw new InputError(`${manifestPath}: ${/** @type {Error} */ (e).message}`);
  }
  const bufferBytes = await readInput(path.join(args.sidecarDir, layout.uri), 'buffer', {
    exactBytes: layout.storedByteLength,
  });

  let sidecar;
  try {
    sidecar = await parseSidecarAsync(layout, bufferBytes, { verifySha256: args.verify });
  } catch (e) {
    throw new InputError(`${args.sidecarDir}: ${/** @type {Error} */ (e).message}`);
  }

  const pointBytes = await readInput(args.pointsPath, 'points');
  if (pointBytes.byteLength % 24 !== 0) {
    throw new InputError(`${args.pointsPath}: ${pointBytes.byteLength} bytes is not a multiple of 24 ` +
      '(float64 x, y, z triples)');
  }
  const n = pointBytes.byteLength / 24;
  const view = new DataView(pointBytes.buffer, pointBytes.byteOffset, pointBytes.byteLength);

  if (args.lighting) applyStyles(sidecar.lightStyles, args.settings, args.time);

  let recorder;
  try {
    recorder = new LookupRecorder(sidecar, { initialCapacity: Math.max(1, n), lighting: args.lighting });
  } catch (e) {
    throw new InputError(`${args.sidecarDir}: ${/** @type {Error} */ (e).message}`); // a manifest without its identity
  }
  let lit = 0;
  for (let i = 0; i < n; i++) {
    const o = 24 * i;
    if (recorder.record(sidecar, view.getFloat64(o, true), view.getFloat64(o + 8, true), view.getFloat64(o + 16, true))) {
      lit++;
    }
  }
  const trace = recorder.toMsgpack();
  await writeFile(args.output, trace);
  const leafs = new Set(recorder.leaf).size;
  let lighting = '';
  if (args.lighting) {
    const lights = recorder.lights;
    let withLights = 0;
    for (let i = 0; i < n; i++) if (lights[4 * i] >= 0) withLights++;
    lighting = ` lighting: ${sidecar.lightCount} lights, ${withLights} points with local lights, ` +
      `${args.settings.length} style settings, t = ${sidecar.lightStyles.time} s;`;
  }
  process.stderr.write(
    `trace: ${n} points (${lit} lit, ${n - lit} unlit, ${leafs} leafs) in ${args.sidecarDir} ` +
      `[manifest ${sidecar.manifestSha256?.slice(0, 12)}]${lighting} -> ${args.output} (${trace.byteLength} bytes)\n`,
  );
}

main().catch((e) => {
  if (e instanceof InputError) {
    process.stderr.write(`trace: ${e.message}\n`);
    process.exitCode = 2;
  } else {
    process.stderr.write(`trace: unexpected failure: ${e?.stack ?? e}\n`);
    process.exitCode = 1;
  }
});
