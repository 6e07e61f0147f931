#!/usr/bin/env node
/**
 * trace.mjs: look up points in a sidecar; write a leafcube.trace msgpack and/or print the lookups as JSON.
 *
 *   node client/bin/trace.mjs SIDECAR_DIR [POINTS] [-o TRACE.msgpack] [--json] [--point X,Y,Z]... [--no-verify]
 *       [--lighting] [--style STYLE=PATTERN|VALUE]... [--on STYLE]... [--off STYLE]... [--time SECONDS]
 *
 * POINTS is a .npy file (told by its first bytes, the .npy magic) of an (N, 3) integer or float array, or raw
 * little-endian float64 x, y, z triples in Source units: the files `leafcube lookup` reads, by the same rules.
 * The sidecar is read from disk with the core module only (no three.js); its sha256 sums are verified unless
 * --no-verify. The trace (format 1.2) names the sidecar by its manifest sha256 and by what it holds (the
 * manifest's buffer.sha256, source.sha256, source.fileName and lighting.flavour), which `leafcube replay`
 * identifies it by, whatever its compression. With --lighting (implied by a style option or --time) every point
 * is a computeLighting with the light styles set as asked. --json prints the lookups as `leafcube lookup --json`
 * does, field for field. One summary line goes to stderr. Exit codes: 0 done, 2 bad input (usage, missing file,
 * bad points file, bad sidecar, bad style or time), 141 stdout or stderr closed by its reader, 1 anything else.
 */

import { open, readFile, stat, writeFile } from 'node:fs/promises';
import path from 'node:path';
import process from 'node:process';

import { LightingResult, parseLayout, parseSidecarAsync } from '../src/core.js';
import { LookupRecorder } from '../src/recorder.js';

const USAGE = `usage: trace.mjs SIDECAR_DIR [POINTS] [-o TRACE.msgpack] [--json] [--point X,Y,Z]... [--no-verify]
         [--lighting] [--style STYLE=PATTERN|VALUE]... [--on STYLE]... [--off STYLE]... [--time SECONDS]

Looks up points in the sidecar SIDECAR_DIR (manifest.json + arrays.bin or arrays.bin.zst) and writes a
leafcube.trace msgpack (format 1.2: the sidecar named by its manifest sha256 and by content, its buffer, source
and flavour) and/or prints the lookups as JSON. It reads what \`leafcube lookup\` reads, with the same options.

POINTS: a file that starts with the .npy magic (\\x93NUMPY) is a .npy of an (N, 3) array (integers or floats of 1
to 8 bytes, either byte order, C or Fortran order; as np.save writes it); any other file is raw little-endian
float64 x, y, z triples (N * 24 bytes, Source units), unless its name ends in .npy or it is plainly something
else (text, an .npz, a pickle, a BSP), which is refused. Optional with --point.

  -o, --output FILE   write the trace to FILE
  --json              print the lookups as one JSON document on stdout, one point a line, as leafcube lookup
                      --json does: {"count", "lighting", "time", "styleValues" (with lighting), "points":
                      [{"position", "leaf", "lit", "solid", "cube" (6 x 3), "lights", "scores", "litCube"
                      (with lighting)}]}; cubes are the float32 values, NaN and infinities null. With a format
                      1.1+ sidecar the JSON has the world lighting whether or not the trace records it.
                      At least one of -o and --json is needed.
  --point X,Y,Z       look up this point too (Source units; after the file's points); repeatable
  --no-verify         skip the sha256 checks of the sidecar
  --lighting          record computeLighting for every point: local lights, folded cube and the style values
                      (without it and the options below, the trace is cube only)
  --style STYLE=P     (repeatable; implies --lighting) STYLE plays pattern P ('a'..'z', from time 0), or holds
                      the value P when P is a number (>= 0; 1 = 'm'), not animated. STYLE is a style number
                      0..63 or a light targetname from the manifest (every style of those lights); an unknown
                      one is refused.
  --on STYLE          (repeatable; implies --lighting) switch STYLE (number or targetname) on: its default
                      pattern from time 0 (the manifest's, else the built-in one, else 'm'; also for a light
                      that starts off)
  --off STYLE         (repeatable; implies --lighting) switch STYLE off ('a', 0)
  --time SECONDS      (implies --lighting) advance the styles to this time (seconds from 0, 0 or more; 10
                      characters a second) after the --style/--on/--off settings, which apply in order at time 0
  -h, --help          show this help

Exit status: 0 done, 2 bad input, 141 output closed by its reader, 1 unexpected failure.`;

/** An error that exits with status 2 and a one-line message. */
class InputError extends Error {}

/** stdout or stderr was closed by its reader (`| head`): exit 141 quietly, as `leafcube` does. */
const EXIT_BROKEN_PIPE = 141;

/** A decimal number as both command lines read one (pipeline/leafcube/reference/lighting.py DECIMAL_NUMBER). */
const DECIMAL = /^[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?$/;
const PATTERN = /^[a-z]+$/;
const STYLE_COUNT = 64;
const STYLE_RATE = 10;

/**
 * @typedef {{ kind: 'pattern', target: string, pattern: string } | { kind: 'value', target: string, value: number }
 *   | { kind: 'on' | 'off', target: string }} StyleSetting
 */

/**
 * @param {string} text
 * @returns {number | null} the number, or null when `text` is not a decimal number
 */
function decimal(text) {
  return DECIMAL.test(text) ? Number(text) : null;
}

/**
 * `--style STYLE=PATTERN|VALUE`, as leafcube's parse_style_setting reads it.
 * @param {string} text
 * @returns {StyleSetting}
 */
function parseStyle(text) {
  const eq = text.indexOf('=');
  if (eq <= 0 || eq === text.length - 1) throw new InputError(`--style ${text}: expected STYLE=PATTERN or STYLE=VALUE`);
  const target = text.slice(0, eq);
  const setting = text.slice(eq + 1);
  if (PATTERN.test(setting)) return { kind: 'pattern', target, pattern: setting };
  const value = decimal(setting);
  if (value === null || !Number.isFinite(value) || value < 0) {
    throw new InputError(`--style ${text}: expected a pattern of 'a'..'z' or a finite number >= 0 (1 = 'm') after the '='`);
  }
  return { kind: 'value', target, value };
}

/**
 * `--point X,Y,Z`: three finite decimal numbers (spaces or tabs around each allowed).
 * @param {string} text
 * @returns {[number, number, number]}
 */
function parsePoint(text) {
  const coords = text.split(',').map((part) => decimal(part.replace(/^[ \t]+|[ \t]+$/g, '')));
  if (coords.length !== 3 || coords.some((c) => c === null || !Number.isFinite(c))) {
    throw new InputError(`--point ${text}: expected X,Y,Z, three finite numbers (Source units)`);
  }
  return /** @type {[number, number, number]} */ (coords);
}

/**
 * `--time SECONDS`: a finite decimal number >= 0.
 * @param {string} text
 */
function parseTime(text) {
  const seconds = decimal(text);
  if (seconds === null || !Number.isFinite(seconds * STYLE_RATE)) {
    throw new InputError(`--time ${text}: not a finite number of seconds`);
  }
  if (seconds < 0) {
    throw new InputError(`--time ${text}: a negative time is refused (seconds since the map started, 0 or more)`);
  }
  return seconds;
}

/**
 * @param {string[]} argv
 * @returns {{ help: true } | { help: false, sidecarDir: string, pointsPath: string | null, points: number[][],
 *   output: string | null, json: boolean, verify: boolean, lighting: boolean, settings: StyleSetting[],
 *   time: number | null }}
 */
function parseArgs(argv) {
  const positional = [];
  let output = null;
  let json = false;
  let verify = true;
  let lighting = false;
  /** @type {StyleSetting[]} */
  const settings = [];
  /** @type {number[][]} */
  const points = [];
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
    } else if (arg === '--json') {
      json = true;
    } else if (arg === '--no-verify') {
      verify = false;
    } else if (arg === '--lighting') {
      lighting = true;
    } else if (is(arg, '--point')) {
      const { value, next } = valueOf(i, '--point', 'X,Y,Z');
      i = next;
      points.push(parsePoint(value));
    } else if (is(arg, '--style')) {
      const { value, next } = valueOf(i, '--style', 'STYLE=PATTERN or STYLE=VALUE');
      i = next;
      settings.push(parseStyle(value));
    } else if (is(arg, '--on') || is(arg, '--off')) {
      const name = is(arg, '--on') ? '--on' : '--off';
      const { value, next } = valueOf(i, name, 'a style number or targetname');
      i = next;
      if (value === '') throw new InputError(`${name} needs a style number or targetname`);
      settings.push({ kind: name === '--on' ? 'on' : 'off', target: value });
    } else if (is(arg, '--time')) {
      const { value, next } = valueOf(i, '--time', 'a time in seconds');
      i = next;
      time = parseTime(value);
    } else if (arg.startsWith('-') && arg !== '-') {
      throw new InputError(`unknown option ${arg} (see --help)`);
    } else {
      positional.push(arg);
    }
  }
  if (positional.length === 0 || positional.length > 2) {
    throw new InputError('expected SIDECAR_DIR and POINTS (a .npy or raw float64 file; optional with --point) (see --help)');
  }
  if (positional.length === 1 && points.length === 0) {
    throw new InputError('no points: give POINTS (a .npy or raw float64 file) and/or --point X,Y,Z');
  }
  if (!output && !json) throw new InputError('nothing to write: give -o TRACE.msgpack and/or --json (see --help)');
  // A style setting or a time asks for lighting: the trace records it (as leafcube lookup always computes it).
  lighting ||= settings.length > 0 || time !== null;
  return {
    help: false, sidecarDir: positional[0], pointsPath: positional[1] ?? null, points, output, json, verify, lighting,
    settings, time,
  };
}

/**
 * The styles a --style/--on/--off target names: a style number 0..63, or every style of a targetname.
 * @param {import('../src/lighting.js').LightStyles} styles
 * @param {string} target
 * @returns {number[]}
 */
function stylesNamed(styles, target) {
  if (/^[0-9]+$/.test(target)) {
    const style = Number(target);
    if (style >= STYLE_COUNT) throw new InputError(`style ${target} is not in 0..${STYLE_COUNT - 1}`);
    return [style];
  }
  const found = styles.stylesOf(target);
  if (found.length === 0) {
    const names = [...new Set(styles.styles.flatMap((e) => e.targetnames))].sort();
    let known = names.slice(0, 10).map((n) => JSON.stringify(n)).join(', ');
    if (names.length > 10) known += ` and ${names.length - 10} more`;
    throw new InputError(`no light style has the targetname ${JSON.stringify(target)} ` +
      `(this sidecar's targetnames: ${known || 'none'}; or give a style number 0..${STYLE_COUNT - 1})`);
  }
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
    for (const style of stylesNamed(styles, setting.target)) {
      if (setting.kind === 'on' || setting.kind === 'off') styles.setOn(style, setting.kind === 'on');
      else if (setting.kind === 'pattern') styles.setPattern(style, setting.pattern);
      else styles.setValue(style, setting.value);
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

/** A BSP given where a sidecar folder is expected: say to build its sidecar first, as leafcube lookup does. */
async function refuseBsp(/** @type {string} */ dir) {
  let head = '';
  try {
    if (!(await stat(dir)).isFile()) return;
    const handle = await open(dir, 'r');
    try {
      const { buffer, bytesRead } = await handle.read(Buffer.alloc(4), 0, 4, 0);
      head = buffer.subarray(0, bytesRead).toString('latin1');
    } finally {
      await handle.close();
    }
  } catch {
    return;
  }
  if (head === 'VBSP' || head === 'PSBV' || path.extname(dir).toLowerCase() === '.bsp') {
    const folder = dir.slice(0, dir.length - path.extname(dir).length);
    throw new InputError(`${dir}: is a BSP map; trace reads a sidecar folder: build its sidecar first ` +
      `(leafcube build ${dir} -o ${folder}) and trace in that folder`);
  }
}

// ------------------------------------------------------------------------------------------------
// Points files: the rules of leafcube lookup (pipeline/leafcube/cli.py _read_points)

const NPY_MAGIC = Buffer.from([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59]); // \x93NUMPY
/** The .npy dtypes of points (either byte order; '|' and '=' read as little-endian). */
const NPY_POINT_DTYPE = /^[<>|=]?(?:[iu][1248]|f[248])$/;
const POINTS_EXPECTED = 'trace reads POINTS as a .npy file of an (N, 3) array of integers or floats (as np.save ' +
  'writes it) or as raw little-endian float64 x, y, z triples (N * 24 bytes); a .npy is told by its first bytes, \\x93NUMPY';

/**
 * What a file without the .npy magic is when it is plainly not raw float64 points, or null.
 * @param {Uint8Array} data
 */
function whatFile(data) {
  if (data.length === 0) return 'an empty file';
  if (data[0] === 0x50 && data[1] === 0x4b && data[2] === 0x03 && data[3] === 0x04) {
    return 'an .npz archive (save the points array alone, with np.save)';
  }
  if (data.length >= 2 && data[0] === 0x80 && data[1] >= 2 && data[1] <= 5 && data[data.length - 1] === 0x2e) {
    return 'a Python pickle (pickles are never loaded)';
  }
  const magic = Buffer.from(data.subarray(0, 4)).toString('latin1');
  if (magic === 'VBSP' || magic === 'PSBV') return 'a BSP map';
  const head = data.subarray(0, 64);
  if (head.every((b) => (b >= 32 && b < 127) || b === 9 || b === 10 || b === 13)) return 'a text file';
  return null;
}

/** A Python tuple in a .npy header. */
class Tuple {
  constructor(/** @type {unknown[]} */ items) {
    this.items = items;
  }
}

/**
 * The Python literal of a .npy header, by the grammar leafcube reads (cli.py _npy_literal): dicts with string keys
 * (no key twice), strings without escapes, True, False, None, non-negative integers, tuples and lists.
 * @param {string} text
 * @returns {unknown} a Map for a dict, a Tuple, an array for a list, a string, number, boolean or null
 */
function npyLiteral(text) {
  let pos = 0;
  const fail = (/** @type {string} */ why) => new InputError(why);
  const skip = () => {
    while (pos < text.length && ' \t\r\n'.includes(text[pos])) pos++;
  };
  /** After an item: true after a comma, false before `close`. */
  const commaOrEnd = (/** @type {string} */ close) => {
    skip();
    if (pos < text.length && text[pos] === ',') {
      pos++;
      return true;
    }
    if (pos >= text.length || text[pos] !== close) throw fail(`expected ',' or '${close}' at character ${pos}`);
    return false;
  };
  /** @returns {unknown} */
  const value = () => {
    skip();
    if (pos >= text.length) throw fail('it ends early');
    const c = text[pos];
    if (c === "'" || c === '"') {
      const end = text.indexOf(c, pos + 1);
      const string = text.slice(pos + 1, end);
      if (end < 0 || string.includes('\\') || string.includes('\n')) throw fail(`a bad string at character ${pos}`);
      pos = end + 1;
      return string;
    }
    if (c === '{') {
      pos++;
      const entries = new Map();
      for (;;) {
        skip();
        if (pos < text.length && text[pos] === '}') {
          pos++;
          return entries;
        }
        const key = value();
        skip();
        if (pos >= text.length || text[pos] !== ':') throw fail(`expected ':' at character ${pos}`);
        pos++;
        if (typeof key !== 'string' || entries.has(key)) throw fail(`a bad or repeated key ${String(key)}`);
        entries.set(key, value());
        if (!commaOrEnd('}')) {
          pos++;
          return entries;
        }
      }
    }
    if (c === '(' || c === '[') {
      const close = c === '(' ? ')' : ']';
      pos++;
      const items = [];
      for (;;) {
        skip();
        if (pos < text.length && text[pos] === close) {
          pos++;
          return c === '(' ? new Tuple(items) : items;
        }
        items.push(value());
        if (!commaOrEnd(close)) {
          pos++;
          if (c === '(' && items.length === 1) return items[0]; // (x) is x, as in Python; (x,) a tuple
          return c === '(' ? new Tuple(items) : items;
        }
      }
    }
    if (c >= '0' && c <= '9') {
      let end = pos;
      while (end < text.length && text[end] >= '0' && text[end] <= '9') end++;
      const number = Number(text.slice(pos, end));
      pos = end;
      return number;
    }
    for (const [word, meaning] of /** @type {const} */ ([['True', true], ['False', false], ['None', null]])) {
      if (text.startsWith(word, pos)) {
        pos += word.length;
        return meaning;
      }
    }
    throw fail(`unexpected ${JSON.stringify(c)} at character ${pos}`);
  };
  const result = value();
  skip();
  if (pos !== text.length) throw fail(`unexpected ${JSON.stringify(text[pos])} at character ${pos}`);
  return result;
}

/** A .npy shape as Python prints it: (5, 2), (9,). */
function shapeText(/** @type {unknown[]} */ shape) {
  return `(${shape.join(', ')}${shape.length === 1 ? ',' : ''})`;
}

/** IEEE half precision bits as a number (exact). */
function half(/** @type {number} */ bits) {
  const sign = bits & 0x8000 ? -1 : 1;
  const exponent = (bits >> 10) & 0x1f;
  const fraction = bits & 0x3ff;
  if (exponent === 0) return sign * fraction * 2 ** -24;
  if (exponent === 31) return fraction ? NaN : sign * Infinity;
  return sign * (1024 + fraction) * 2 ** (exponent - 25);
}

/**
 * The (N, 3) points of a .npy file (its magic checked), as float64 x, y, z triples.
 * @param {string} file
 * @param {Buffer} data
 * @returns {Float64Array}
 */
function readNpy(file, data) {
  const damaged = (/** @type {string} */ why) => new InputError(`${file}: a damaged .npy header (${why}); ${POINTS_EXPECTED}`);
  if (data.length < 8) throw damaged('the file ends in its first 8 bytes');
  const major = data[6];
  const minor = data[7];
  if (![1, 2, 3].includes(major) || minor !== 0) {
    throw new InputError(`${file}: .npy format version ${major}.${minor} is not read (1.0, 2.0 and 3.0 are); ${POINTS_EXPECTED}`);
  }
  const start = major === 1 ? 10 : 12;
  if (data.length < start) throw damaged('the file ends in its header length');
  const headerEnd = start + (major === 1 ? data.readUInt16LE(8) : data.readUInt32LE(8));
  if (data.length < headerEnd) throw new InputError(`${file}: the .npy file is truncated (in its header); ${POINTS_EXPECTED}`);
  let header;
  try {
    const text = new TextDecoder(major === 3 ? 'utf-8' : 'latin1', { fatal: true }).decode(data.subarray(start, headerEnd));
    header = npyLiteral(text);
  } catch (e) {
    throw damaged(/** @type {Error} */ (e).message);
  }
  const keys = header instanceof Map ? [...header.keys()].sort().join(',') : '';
  if (!(header instanceof Map) || keys !== 'descr,fortran_order,shape') {
    throw damaged('expected a dict of descr, fortran_order and shape');
  }
  const descr = header.get('descr');
  const fortran = header.get('fortran_order');
  const shape = header.get('shape');
  if (typeof fortran !== 'boolean') throw damaged(`fortran_order ${String(fortran)}`);
  if (!(shape instanceof Tuple) || !shape.items.every((n) => typeof n === 'number')) throw damaged('shape');
  const dims = /** @type {number[]} */ (shape.items);
  if (typeof descr === 'string' && descr.replace(/^[<>|=]/, '') === 'O') {
    throw new InputError(`${file}: holds Python objects (pickled), which are never loaded; ${POINTS_EXPECTED}`);
  }
  if (typeof descr !== 'string' || !NPY_POINT_DTYPE.test(descr) || dims.length !== 2 || dims[1] !== 3) {
    const type = typeof descr === 'string' ? `'${descr}'` : 'structured';
    throw new InputError(`${file}: holds a ${type} array of shape ${shapeText(dims)}; ${POINTS_EXPECTED}`);
  }
  const kind = descr.replace(/^[<>|=]/, '');
  const size = Number(kind.slice(1));
  const little = descr[0] !== '>';
  const n = dims[0];
  const expected = headerEnd + n * 3 * size;
  if (data.length < expected) {
    throw new InputError(`${file}: the .npy file is truncated (${data.length} bytes, its header says ${expected}); ${POINTS_EXPECTED}`);
  }
  if (data.length > expected) {
    throw new InputError(`${file}: the .npy file has ${data.length - expected} bytes after its array; ${POINTS_EXPECTED}`);
  }
  const view = new DataView(data.buffer, data.byteOffset + headerEnd, n * 3 * size);
  /** @type {(offset: number) => number} */
  const read = {
    i1: (/** @type {number} */ o) => view.getInt8(o),
    u1: (/** @type {number} */ o) => view.getUint8(o),
    i2: (/** @type {number} */ o) => view.getInt16(o, little),
    u2: (/** @type {number} */ o) => view.getUint16(o, little),
    i4: (/** @type {number} */ o) => view.getInt32(o, little),
    u4: (/** @type {number} */ o) => view.getUint32(o, little),
    i8: (/** @type {number} */ o) => Number(view.getBigInt64(o, little)),
    u8: (/** @type {number} */ o) => Number(view.getBigUint64(o, little)),
    f2: (/** @type {number} */ o) => half(view.getUint16(o, little)),
    f4: (/** @type {number} */ o) => view.getFloat32(o, little),
    f8: (/** @type {number} */ o) => view.getFloat64(o, little),
  }[/** @type {'f8'} */ (kind)];
  const points = new Float64Array(3 * n);
  for (let i = 0; i < n; i++) {
    for (let j = 0; j < 3; j++) points[3 * i + j] = read(size * (fortran ? j * n + i : 3 * i + j));
  }
  return points;
}

/**
 * The points of a POINTS file: a .npy array when it starts with the .npy magic, else raw little-endian float64.
 * @param {string} file
 * @returns {Promise<Float64Array>}
 */
async function readPoints(file) {
  const data = await readInput(file, 'points');
  if (data.subarray(0, 6).equals(NPY_MAGIC)) return readNpy(file, data);
  const what = whatFile(data);
  if (file.toLowerCase().endsWith('.npy')) {
    throw new InputError(`${file}: ${what ?? 'a binary file'}, not a .npy array (no \\x93NUMPY magic); ${POINTS_EXPECTED}`);
  }
  if (what !== null && data.length > 0) {
    throw new InputError(`${file}: ${what}, neither a .npy array nor raw float64 points; ${POINTS_EXPECTED}`);
  }
  if (data.byteLength % 24 !== 0) {
    throw new InputError(`${file}: ${data.byteLength} bytes is not a multiple of 24 (raw float64 x, y, z triples), ` +
      `and the file has no .npy magic; ${POINTS_EXPECTED}`);
  }
  const view = new DataView(data.buffer, data.byteOffset, data.byteLength);
  const points = new Float64Array(data.byteLength / 8);
  for (let i = 0; i < points.length; i++) points[i] = view.getFloat64(8 * i, true);
  return points;
}

// ------------------------------------------------------------------------------------------------
// Output

/**
 * Writes text to a stream and waits until it is handed on (so that a slow or closed reader is noticed).
 * @param {NodeJS.WritableStream} stream
 * @param {string} text
 * @returns {Promise<void>}
 */
function send(stream, text) {
  return new Promise((resolve, reject) => {
    stream.write(text, (error) => (error ? reject(error) : resolve()));
  });
}

/** The 18 cube values as 6 faces of r, g, b. */
function faces(/** @type {Float32Array} */ cube) {
  const out = [];
  for (let f = 0; f < 6; f++) out.push([cube[3 * f], cube[3 * f + 1], cube[3 * f + 2]]);
  return out;
}

/**
 * Prints the --json document (one point a line), field for field what `leafcube lookup --json` prints.
 * @param {import('../src/core.js').AmbientSidecar} sidecar
 * @param {Float64Array} points
 * @param {{ lit: number, leafs: Set<number>, withLights: number, counted: boolean }} stats filled in unless counted
 */
async function printJson(sidecar, points, stats) {
  const n = points.length / 3;
  const lighting = 'lightParams' in sidecar.arrays;
  /** @type {Record<string, unknown>} */
  const head = { count: n, lighting };
  if (lighting) {
    head.time = sidecar.lightStyles.time;
    head.styleValues = Array.from(sidecar.lightStyles.values);
  }
  let chunk = `${JSON.stringify(head).slice(0, -1)},"points":[`;
  const result = new LightingResult();
  const cube = new Float32Array(18);
  const solid = typeof sidecar.isSolidLeaf === 'function' ? (/** @type {number} */ leaf) => sidecar.isSolidLeaf(leaf) : null;
  for (let i = 0; i < n; i++) {
    const x = points[3 * i];
    const y = points[3 * i + 1];
    const z = points[3 * i + 2];
    let leaf;
    let lit;
    if (lighting) {
      sidecar.computeLighting(x, y, z, result);
      leaf = result.leaf;
      lit = result.lit;
      cube.set(result.ambientCube);
    } else {
      leaf = sidecar.findLeaf(x, y, z);
      lit = sidecar.sampleAmbientCubeInLeaf(leaf, x, y, z, cube, 0);
    }
    /** @type {Record<string, unknown>} */
    const point = { position: [x, y, z], leaf, lit };
    if (solid !== null) point.solid = solid(leaf);
    point.cube = faces(cube);
    if (!stats.counted) {
      if (lit) stats.lit++;
      stats.leafs.add(leaf);
      if (lighting && result.count > 0) stats.withLights++;
    }
    if (lighting) {
      point.lights = Array.from(result.index);
      point.scores = Array.from(result.score);
      point.litCube = faces(result.cube);
    }
    chunk += (i === 0 ? '\n' : ',\n') + JSON.stringify(point);
    if (chunk.length >= 1 << 16) {
      await send(process.stdout, chunk);
      chunk = '';
    }
  }
  await send(process.stdout, `${chunk}${n ? '\n' : ''}]}\n`);
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  if (args.help) {
    await send(process.stdout, `${USAGE}\n`);
    return;
  }

  await refuseBsp(args.sidecarDir);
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

  const fromFile = args.pointsPath === null ? new Float64Array(0) : await readPoints(args.pointsPath);
  const points = new Float64Array(fromFile.length + 3 * args.points.length);
  points.set(fromFile);
  points.set(args.points.flat(), fromFile.length);
  const n = points.length / 3;

  applyStyles(sidecar.lightStyles, args.settings, args.time); // unknown targetnames are refused here

  /** For the summary line: from the first pass over the points (the recorder's, else the JSON's). */
  const stats = { lit: 0, leafs: new Set(), withLights: 0, counted: false };
  let done = '';
  if (args.output) {
    let recorder;
    try {
      recorder = new LookupRecorder(sidecar, { initialCapacity: Math.max(1, n), lighting: args.lighting });
    } catch (e) {
      throw new InputError(`${args.sidecarDir}: ${/** @type {Error} */ (e).message}`); // a manifest without its identity
    }
    for (let i = 0; i < n; i++) {
      if (recorder.record(sidecar, points[3 * i], points[3 * i + 1], points[3 * i + 2])) stats.lit++;
    }
    stats.leafs = new Set(recorder.leaf);
    if (args.lighting) {
      const lights = recorder.lights;
      for (let i = 0; i < n; i++) if (lights[4 * i] >= 0) stats.withLights++;
    }
    stats.counted = true;
    const trace = recorder.toMsgpack();
    try {
      await writeFile(args.output, trace);
    } catch (e) {
      throw new InputError(`cannot write ${args.output}: ${/** @type {Error} */ (e).message}`);
    }
    done = ` -> ${args.output} (${trace.byteLength} bytes)`;
  }
  if (args.json) {
    await printJson(sidecar, points, stats);
    done += `${done ? ' and' : ' ->'} stdout (JSON)`;
  }
  let lighting = '';
  if (args.lighting) {
    lighting = ` lighting: ${sidecar.lightCount} lights, ${stats.withLights} points with local lights, ` +
      `${args.settings.length} style settings, t = ${sidecar.lightStyles.time} s;`;
  }
  await send(process.stderr,
    `trace: ${n} points (${stats.lit} lit, ${n - stats.lit} unlit, ${stats.leafs.size} leafs) in ${args.sidecarDir} ` +
      `[manifest ${sidecar.manifestSha256?.slice(0, 12)}]${lighting}${done}\n`,
  );
}

/** Whether an error is a write to a reader that went away. */
function closedPipe(/** @type {unknown} */ e) {
  const code = /** @type {NodeJS.ErrnoException} */ (e)?.code;
  return code === 'EPIPE' || code === 'ERR_STREAM_DESTROYED';
}

for (const stream of [process.stdout, process.stderr]) {
  stream.on('error', (e) => {
    if (closedPipe(e)) process.exit(EXIT_BROKEN_PIPE); // nothing more can be said: quietly, as leafcube does
    throw e;
  });
}

main().catch((e) => {
  if (closedPipe(e)) {
    process.exit(EXIT_BROKEN_PIPE);
  } else if (e instanceof InputError) {
    process.stderr.write(`trace: ${e.message}\n`);
    process.exitCode = 2;
  } else {
    process.stderr.write(`trace: unexpected failure: ${e?.stack ?? e}\n`);
    process.exitCode = 1;
  }
});
