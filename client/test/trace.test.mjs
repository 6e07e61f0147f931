import assert from 'node:assert/strict';
import { execFile, spawn } from 'node:child_process';
import { mkdtemp, mkdir, readFile, rm, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { LightingResult, parseSidecarAsync } from '../src/core.js';
import { LookupRecorder, decodeTrace } from '../src/recorder.js';
import { TREE, buildSidecar, clone, light, lightTree, randomLights, sha256 } from './fixture.mjs';

const TRACE = fileURLToPath(new URL('../bin/trace.mjs', import.meta.url));

/** Runs trace.mjs; resolves with { code, stdout, stderr }. */
function run(...args) {
  return new Promise((resolve) => {
    execFile(process.execPath, [TRACE, ...args], (error, stdout, stderr) => {
      resolve({ code: error ? error.code : 0, stdout, stderr });
    });
  });
}

/** Writes a sidecar directory. */
async function writeSidecar(dir, fixture, manifestBytes = fixture.manifestBytes) {
  await mkdir(dir, { recursive: true });
  await writeFile(path.join(dir, 'manifest.json'), manifestBytes);
  await writeFile(path.join(dir, fixture.manifest.buffer.uri), fixture.stored);
}


/** Runs trace.mjs --json with these arguments; resolves with the parsed document (exit 0 and one stderr line checked). */
async function runJson(...args) {
  const { code, stdout, stderr } = await run(...args, '--json');
  assert.equal(code, 0, `${args.join(' ')}: ${stderr}`);
  assert.equal(stderr.trimEnd().split('\n').length, 1, stderr);
  return JSON.parse(stdout);
}

/**
 * A .npy file's bytes: magic, version, header (padded to 64 as np.save does) and the data.
 * @param {string} descr
 * @param {number[]} shape
 * @param {Uint8Array} data
 * @param {{ version?: number, fortran?: boolean, header?: string }} [options]
 */
function npyBytes(descr, shape, data, { version = 1, fortran = false, header } = {}) {
  const shapeText = `(${shape.join(', ')}${shape.length === 1 ? ',' : ''})`;
  let text = header ?? `{'descr': '${descr}', 'fortran_order': ${fortran ? 'True' : 'False'}, 'shape': ${shapeText}, }`;
  const prefix = version === 1 ? 10 : 12;
  const encoded = () => new TextEncoder().encode(text);
  while ((prefix + encoded().length + 1) % 64 !== 0) text += ' ';
  text += '\n';
  const head = encoded();
  const out = new Uint8Array(prefix + head.length + data.length);
  out.set([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, version, 0]);
  const view = new DataView(out.buffer);
  if (version === 1) view.setUint16(8, head.length, true);
  else view.setUint32(8, head.length, true);
  out.set(head, prefix);
  out.set(data, prefix + head.length);
  return out;
}

/** The points (rows of x, y, z) in a .npy dtype, C or Fortran order. */
function npyData(points, kind, little = true, fortran = false) {
  const size = Number(kind.slice(1));
  const n = points.length;
  const out = new Uint8Array(n * 3 * size);
  const view = new DataView(out.buffer);
  for (let i = 0; i < n; i++) {
    for (let j = 0; j < 3; j++) {
      const o = size * (fortran ? j * n + i : 3 * i + j);
      const v = points[i][j];
      ({
        i1: () => view.setInt8(o, v), u1: () => view.setUint8(o, v),
        i2: () => view.setInt16(o, v, little), u2: () => view.setUint16(o, v, little),
        i4: () => view.setInt32(o, v, little), u4: () => view.setUint32(o, v, little),
        i8: () => view.setBigInt64(o, BigInt(v), little), u8: () => view.setBigUint64(o, BigInt(v), little),
        f2: () => view.setUint16(o, toHalf(v), little),
        f4: () => view.setFloat32(o, v, little), f8: () => view.setFloat64(o, v, little),
      })[kind]();
    }
  }
  return out;
}

/** Half-precision bits of a small integer (exact for |v| <= 2048). */
function toHalf(v) {
  if (v === 0) return Object.is(v, -0) ? 0x8000 : 0;
  const sign = v < 0 ? 0x8000 : 0;
  const a = Math.abs(v);
  const e = Math.floor(Math.log2(a));
  return sign | ((e + 15) << 10) | Math.round((a / 2 ** e - 1) * 1024);
}

let tmp;
const LIT_POINTS = [[16, 0, 0], [16, 32, 0], [-16, 0, 0], [48, 0, 0], [-16, 0, -32], [NaN, 0, 0], [20, 0, -10], [10, 10, 10]];
const POINTS = [
  [10, 20, 0], [10, 0, 0], [-10, 0, 0], [-10, 0, -20], [0, 16, -64], [NaN, 0, 0], [Infinity, 5, 5], [0, 0, 0],
  [12.5, 17.25, -3.125], [-63.5, 63.5, 63.5],
];

before(async () => {
  tmp = await mkdtemp(path.join(tmpdir(), 'leafcube-trace-'));
  const plain = await buildSidecar();
  const zstd = await buildSidecar(TREE, { compression: 'zstd' });
  await writeSidecar(path.join(tmp, 'plain'), plain);
  await writeSidecar(path.join(tmp, 'zstd'), zstd);
  const v2 = clone(plain.manifest);
  v2.formatVersion = '2.0';
  await writeSidecar(path.join(tmp, 'v2'), plain, JSON.stringify(v2));
  const anonymous = clone(plain.manifest);
  delete anonymous.source.sha256;
  await writeSidecar(path.join(tmp, 'anonymous'), plain, JSON.stringify(anonymous));
  const corrupt = { ...plain, stored: plain.stored.slice() };
  corrupt.stored[plain.manifest.arrays.sampleColors.byteOffset] ^= 1;
  await writeSidecar(path.join(tmp, 'corrupt'), corrupt);
  await writeFile(path.join(tmp, 'points.f64'), new Uint8Array(Float64Array.from(POINTS.flat()).buffer));
  await writeFile(path.join(tmp, 'odd.f64'), new Uint8Array(25));
  const short = { ...plain, stored: plain.stored.slice(0, plain.stored.length - 16) };
  await writeSidecar(path.join(tmp, 'short'), short);
  const lit = await buildSidecar(lightTree([
    ...randomLights(41, 12),
    light({ origin: [16, 0, 20], style: 32, intensity: [50, 50, 50] }),
    light({ origin: [20, 0, -20], style: 33, intensity: [50, 50, 50] }),
  ], {
    lightStyles: [
      { style: 32, pattern: 'mzaz', startsOn: true, targetnames: ['lamp', 'hall'] },
      { style: 33, pattern: 'm', startsOn: false, targetnames: ['cellar'] },
    ],
  }), { compression: 'zstd' });
  await writeSidecar(path.join(tmp, 'lit'), lit);
  await writeFile(path.join(tmp, 'lit.f64'), new Uint8Array(Float64Array.from(LIT_POINTS.flat()).buffer));
  await writeSidecar(path.join(tmp, 'dirbuffer'), plain);
  await rm(path.join(tmp, 'dirbuffer', plain.manifest.buffer.uri));
  await mkdir(path.join(tmp, 'dirbuffer', plain.manifest.buffer.uri));
});

after(() => rm(tmp, { recursive: true, force: true }));

describe('bin/trace.mjs', () => {
  it('prints help', async () => {
    const { code, stdout } = await run('--help');
    assert.equal(code, 0);
    assert.match(stdout, /^usage: trace\.mjs SIDECAR_DIR \[POINTS\] \[-o TRACE\.msgpack\] \[--json\] \[--point X,Y,Z\]\.\.\./);
  });

  for (const kind of ['plain', 'zstd']) {
    it(`traces every point of a ${kind} sidecar`, async () => {
      const dir = path.join(tmp, kind);
      const out = path.join(tmp, `${kind}.msgpack`);
      const { code, stderr } = await run(dir, path.join(tmp, 'points.f64'), '-o', out);
      assert.equal(code, 0, stderr);
      const lines = stderr.trimEnd().split('\n');
      assert.equal(lines.length, 1);
      assert.match(lines[0], /^trace: 10 points \(7 lit, 3 unlit, 4 leafs\)/);

      const manifestBytes = await readFile(path.join(dir, 'manifest.json'));
      const manifest = JSON.parse(new TextDecoder().decode(manifestBytes));
      const trace = decodeTrace(await readFile(out));
      assert.equal(trace.formatVersion, '1.2');
      assert.equal(trace.manifestSha256, sha256(manifestBytes));
      assert.equal(trace.sidecarFormatVersion, '1.0');
      // The identity comes from the manifest, the same whatever the compression.
      assert.equal(trace.bufferSha256, manifest.buffer.sha256);
      assert.equal(trace.bufferSha256, (await buildSidecar()).manifest.buffer.sha256);
      assert.equal(trace.sourceSha256, manifest.source.sha256);
      assert.equal(trace.sourceFileName, manifest.source.fileName);
      assert.equal(trace.flavour, manifest.lighting.flavour);
      assert.equal(trace.count, POINTS.length);
      const sidecar = await parseSidecarAsync(manifestBytes, await readFile(path.join(dir, sidecarUri(kind))));
      const cube = new Float32Array(18);
      POINTS.forEach(([x, y, z], i) => {
        assert.ok(Object.is(trace.positions[3 * i], x));
        assert.equal(trace.leaf[i], sidecar.findLeaf(x, y, z));
        assert.equal(trace.lit[i], sidecar.sampleAmbientCube(x, y, z, cube) ? 1 : 0);
        assert.deepEqual(trace.cube.subarray(18 * i, 18 * i + 18), cube);
      });
    });
  }

  it('exits 2 with one line on bad input', async () => {
    const points = path.join(tmp, 'points.f64');
    const out = path.join(tmp, 'bad.msgpack');
    const cases = [
      [[], /expected SIDECAR_DIR and POINTS/],
      [[path.join(tmp, 'plain'), points], /nothing to write: give -o TRACE\.msgpack and\/or --json/],
      [[path.join(tmp, 'plain'), '-o', out], /no points: give POINTS .* and\/or --point X,Y,Z/],
      [[path.join(tmp, 'plain'), points, points, '-o', out], /expected SIDECAR_DIR and POINTS/],
      [[path.join(tmp, 'plain'), points, '-o'], /-o needs a file name/],
      [[path.join(tmp, 'plain'), points, '-o', out, '--fast'], /unknown option --fast/],
      [[path.join(tmp, 'nowhere'), points, '-o', out], /cannot read manifest .*nowhere.*: no such file/],
      [[path.join(tmp, 'plain'), path.join(tmp, 'none.f64'), '-o', out], /cannot read points .*: no such file/],
      [[path.join(tmp, 'plain'), path.join(tmp, 'odd.f64'), '-o', out], /25 bytes is not a multiple of 24/],
      [[path.join(tmp, 'v2'), points, '-o', out], /AmbientSidecar: sidecar format version 2\.0 is not supported/],
      [[path.join(tmp, 'anonymous'), points, '-o', out], /anonymous: LookupRecorder: the sidecar's manifest has no valid source\.sha256/],
      [[path.join(tmp, 'corrupt'), points, '-o', out], /buffer\.storedSha256 mismatch/],
      [[path.join(tmp, 'short'), points, '-o', out], /expected \d+ bytes \(manifest\), found \d+/],
      [[path.join(tmp, 'dirbuffer'), points, '-o', out], /is not a regular file/],
      [[path.join(tmp, 'plain'), tmp, '-o', out], /points .* is not a regular file/],
    ];
    for (const [args, re] of cases) {
      const { code, stderr } = await run(...args);
      assert.equal(code, 2, `${args.join(' ')}: ${stderr}`);
      assert.match(stderr, /^trace: [^\n]*\n$/, 'one line');
      assert.match(stderr, re);
    }
  });

  /** Runs trace.mjs --lighting with these options and compares with an in-process recorder after `setUp`. */
  async function compareLighting(options, setUp) {
    const dir = path.join(tmp, 'lit');
    const out = path.join(tmp, 'lit.msgpack');
    const { code, stderr } = await run(dir, path.join(tmp, 'lit.f64'), '-o', out, '--lighting', ...options);
    assert.equal(code, 0, stderr);
    assert.match(stderr, /^trace: 8 points \(\d+ lit, \d+ unlit, \d+ leafs\) .* lighting: 14 lights, \d+ points with local lights, \d+ style settings, t = [\d.]+ s; -> /);
    const trace = decodeTrace(await readFile(out));
    assert.equal(trace.formatVersion, '1.2');
    assert.equal(trace.sidecarFormatVersion, '1.1');
    const sidecar = await parseSidecarAsync(await readFile(path.join(dir, 'manifest.json')), await readFile(path.join(dir, 'arrays.bin.zst')));
    setUp(sidecar.lightStyles);
    const recorder = new LookupRecorder(sidecar, { lighting: true });
    for (const [x, y, z] of LIT_POINTS) recorder.record(sidecar, x, y, z);
    const expected = decodeTrace(recorder.toMsgpack());
    for (const key of ['leaf', 'lit', 'cube', 'lights', 'litCube', 'styleSet', 'styleValues', 'bufferSha256', 'flavour']) {
      assert.deepEqual(trace[key], expected[key], key);
    }
    assert.equal(trace.styleSetCount, 1);
    return trace;
  }

  it('records lighting with --lighting (default styles)', async () => {
    const trace = await compareLighting([], () => {});
    assert.equal(trace.styleValues[32], 1, 'mzaz at m');
    assert.equal(trace.styleValues[33], 0, 'starts off');
    assert.ok(trace.lights.some((j) => j >= 0));
  });

  it('sets styles with --style, --on, --off and --time', async () => {
    const trace = await compareLighting(
      ['--style', '33=az', '--on', 'cellar', '--style=lamp=0.25', '--off', '5', '--style', '40=2', '--time', '0.35'],
      (styles) => {
        styles.setPattern(33, 'az');
        styles.setOn('cellar', true);
        styles.setValue(32, 0.25);
        styles.setOn(5, false);
        styles.setValue(40, 2);
        styles.advance(0.35);
      },
    );
    assert.equal(trace.styleValues[33], 1, 'cellar on: m (after az)');
    assert.equal(trace.styleValues[32], 0.25);
    assert.equal(trace.styleValues[5], 0);
    assert.equal(trace.styleValues[40], 2);
    await compareLighting(['--time=1.25'], (styles) => styles.advance(1.25));
    await compareLighting(['--style', '32=b', '--time', '3'], (styles) => {
      styles.setPattern(32, 'b');
      styles.advance(3);
    });
  });

  it('refuses bad lighting options with exit 2 and one line', async () => {
    const lit = path.join(tmp, 'lit');
    const points = path.join(tmp, 'lit.f64');
    const out = path.join(tmp, 'bad-lit.msgpack');
    const cases = [
      [['--time', '-1'], /--time -1: a negative time is refused/],
      [['--lighting', '--time=-0.25'], /a negative time is refused/],
      [['--time', '1e400'], /--time 1e400: not a finite number of seconds/],
      [['--time', '1e308'], /not a finite number of seconds/], // its frame (10 a second) overflows
      [['--time', '0x10'], /not a finite number of seconds/],
      [['--time', ' 1'], /not a finite number of seconds/],
      [['--style', '32=1_0'], /--style 32=1_0: expected a pattern/],
      [['--style', '32=0x1'], /expected a pattern/],
      [['--style', '=m'], /expected STYLE=PATTERN or STYLE=VALUE/],
      [['--style', '\u0663=m'], /no light style has the targetname "\u0663"/], // an Arabic-Indic digit: a name
      [['--off', 'nobody'], /no light style has the targetname "nobody" \(this sidecar's targetnames: "cellar", "hall", "lamp"; or give a style number 0\.\.63\)/],
      [['--lighting', '--style'], /--style needs STYLE=PATTERN/],
      [['--lighting', '--style', '32'], /--style 32: expected STYLE=PATTERN or STYLE=VALUE/],
      [['--lighting', '--style', '32='], /expected STYLE=PATTERN/],
      [['--lighting', '--style', '64=m'], /style 64 is not in 0\.\.63/],
      [['--lighting', '--style', 'nobody=m'], /no light style has the targetname "nobody"/],
      [['--lighting', '--style', '32=mZ'], /--style 32=mZ: expected a pattern of 'a'\.\.'z' or a finite number/],
      [['--lighting', '--style', '32=-1'], /--style 32=-1: expected a pattern of 'a'\.\.'z' or a finite number >= 0/],
      [['--lighting', '--style', '32=Infinity'], /expected a pattern/],
      [['--lighting', '--on'], /--on needs a style number or targetname/],
      [['--lighting', '--off', 'nobody'], /no light style has the targetname/],
      [['--lighting', '--time', 'soon'], /--time soon: not a finite number of seconds/],
      [['--lighting', '--time', 'Infinity'], /not a finite number/],
    ];
    for (const [options, re] of cases) {
      const { code, stderr } = await run(lit, points, '-o', out, ...options);
      assert.equal(code, 2, `${options.join(' ')}: ${stderr}`);
      assert.match(stderr, /^trace: [^\n]*\n$/, 'one line');
      assert.match(stderr, re);
    }
  });

  it('documents the lighting options in --help', async () => {
    const { stdout } = await run('--help');
    for (const option of ['--lighting', '--style STYLE=P', '--on STYLE', '--off STYLE', '--time SECONDS']) {
      assert.ok(stdout.includes(option), option);
    }
  });

  it('prints the lookups with --json, with or without a trace, as computeLighting gives them', async () => {
    const dir = path.join(tmp, 'lit');
    const doc = await runJson(dir, path.join(tmp, 'lit.f64'));
    assert.deepEqual(Object.keys(doc), ['count', 'lighting', 'time', 'styleValues', 'points']);
    assert.equal(doc.count, LIT_POINTS.length);
    assert.equal(doc.lighting, true);
    assert.equal(doc.time, 0);
    const sidecar = await parseSidecarAsync(await readFile(path.join(dir, 'manifest.json')), await readFile(path.join(dir, 'arrays.bin.zst')));
    assert.deepEqual(doc.styleValues, Array.from(sidecar.lightStyles.values));
    const result = new LightingResult();
    LIT_POINTS.forEach(([x, y, z], i) => {
      const got = doc.points[i];
      assert.deepEqual(Object.keys(got), ['position', 'leaf', 'lit', 'solid', 'cube', 'lights', 'scores', 'litCube']);
      sidecar.computeLighting(x, y, z, result);
      assert.deepEqual(got.position, [x, y, z].map((v) => (Number.isFinite(v) ? v : null)));
      assert.equal(got.leaf, result.leaf);
      assert.equal(got.lit, result.lit);
      assert.equal(got.solid, sidecar.isSolidLeaf(result.leaf));
      assert.deepEqual(Float32Array.from(got.cube.flat()), result.ambientCube);
      assert.deepEqual(got.lights, Array.from(result.index));
      assert.deepEqual(got.scores, Array.from(result.score));
      assert.deepEqual(Float32Array.from(got.litCube.flat()), result.cube);
      assert.ok(got.cube.every((face) => face.length === 3) && got.cube.length === 6);
    });
    // -o and --json: the same document, and the trace as without --json.
    const out = path.join(tmp, 'json-and-trace.msgpack');
    const both = await runJson(dir, path.join(tmp, 'lit.f64'), '-o', out, '--lighting');
    assert.deepEqual(both, doc);
    const alone = path.join(tmp, 'trace-alone.msgpack');
    assert.equal((await run(dir, path.join(tmp, 'lit.f64'), '-o', alone, '--lighting')).code, 0);
    assert.deepEqual(decodeTrace(await readFile(out)).litCube, decodeTrace(await readFile(alone)).litCube);
    // A 1.0 sidecar: the cube alone.
    const plain = await runJson(path.join(tmp, 'plain'), path.join(tmp, 'points.f64'));
    assert.deepEqual(Object.keys(plain), ['count', 'lighting', 'points']);
    assert.equal(plain.lighting, false);
    assert.deepEqual(Object.keys(plain.points[0]), ['position', 'leaf', 'lit', 'solid', 'cube']);
    assert.deepEqual(plain.points[6].position, [null, 5, 5]); // Infinity: null, as JSON has no such number
    // No points at all: an empty list.
    await writeFile(path.join(tmp, 'empty.f64'), new Uint8Array(0));
    assert.deepEqual((await runJson(path.join(tmp, 'plain'), path.join(tmp, 'empty.f64'))).points, []);
  });

  it('looks up --point X,Y,Z after the file\'s points', async () => {
    const dir = path.join(tmp, 'lit');
    const fromFile = await runJson(dir, path.join(tmp, 'lit.f64'), '--off', 'lamp');
    const finite = LIT_POINTS.filter((p) => p.every(Number.isFinite));
    const options = finite.flatMap((p, i) => (i % 2 ? ['--point', p.join(',')] : [`--point=${p.join(' , ')}`]));
    const fromPoints = await runJson(dir, ...options, '--off', 'lamp');
    assert.deepEqual(fromPoints.points, fromFile.points.filter((p) => p.position.every((v) => v !== null)));
    const mixed = await runJson(dir, path.join(tmp, 'lit.f64'), '--point', '-16,0,-32', '--off', 'lamp');
    assert.equal(mixed.count, LIT_POINTS.length + 1);
    assert.deepEqual(mixed.points.at(-1), fromFile.points[4]); // [-16, 0, -32]: a value starting with '-'
    for (const bad of ['1,2', '1,2,3,4', '1,2,x', 'nan,0,0', '1e999,0,0', '0x10,0,0', '', '1,,3']) {
      const { code, stderr } = await run(dir, '--point', bad, '--json');
      assert.equal(code, 2, bad);
      assert.match(stderr, /^trace: --point [^\n]*: expected X,Y,Z, three finite numbers \(Source units\)\n$/);
    }
  });

  it('reads .npy points (versions 1-3, integer and float dtypes, either byte order, C or Fortran order)', async () => {
    const dir = path.join(tmp, 'lit');
    const ints = [[16, 0, 0], [16, 32, 0], [20, 0, 10], [10, 10, 10], [48, 0, 0]];
    const expected = await runJson(dir, ...ints.flatMap((p) => ['--point', p.join(',')]));
    const cases = [];
    for (const kind of ['f8', 'f4', 'f2', 'i1', 'u1', 'i2', 'u2', 'i4', 'u4', 'i8', 'u8']) {
      for (const order of kind.endsWith('1') ? ['|'] : ['<', '>']) cases.push({ descr: `${order}${kind}`, kind });
    }
    cases.push({ descr: '<f8', kind: 'f8', version: 2 }, { descr: '<f8', kind: 'f8', version: 3 });
    cases.push({ descr: '<i4', kind: 'i4', fortran: true }, { descr: '>f4', kind: 'f4', fortran: true, version: 2 });
    for (const { descr, kind, version = 1, fortran = false } of cases) {
      const file = path.join(tmp, `points-${descr.replace(/[<>|]/, '')}-${version}-${fortran}.npy`);
      await writeFile(file, npyBytes(descr, [ints.length, 3], npyData(ints, kind, descr[0] !== '>', fortran), { version, fortran }));
      assert.deepEqual(await runJson(dir, file), expected, `${descr} v${version} fortran ${fortran}`);
    }
    // The name does not decide: a .npy named .f64 is a .npy; raw float64 named .bin is raw.
    await writeFile(path.join(tmp, 'npy-named.f64'), npyBytes('<f8', [ints.length, 3], npyData(ints, 'f8')));
    assert.deepEqual(await runJson(dir, path.join(tmp, 'npy-named.f64')), expected);
    await writeFile(path.join(tmp, 'raw.bin'), npyData(ints, 'f8'));
    assert.deepEqual(await runJson(dir, path.join(tmp, 'raw.bin')), expected);
    // An empty (0, 3) array.
    await writeFile(path.join(tmp, 'none.npy'), npyBytes('<f8', [0, 3], new Uint8Array(0)));
    assert.equal((await runJson(dir, path.join(tmp, 'none.npy'))).count, 0);
  });

  it('refuses points files it does not read with exit 2 and one line', async () => {
    const dir = path.join(tmp, 'lit');
    const f8 = npyData([[1, 2, 3], [4, 5, 6]], 'f8');
    const files = {
      'text.npy': [new TextEncoder().encode('1 2 3\n4 5 6\n'), /text\.npy: a text file, not a \.npy array \(no \\x93NUMPY magic\)/],
      'binary.npy': [f8, /binary\.npy: a binary file, not a \.npy array/],
      'empty.npy': [new Uint8Array(0), /an empty file, not a \.npy array/],
      'text.txt': [new TextEncoder().encode('1.0, 2.0, 3.0\n4.0, 5.0, 6.0\n1, 2, 3, 4, 5\n'), /text\.txt: a text file, neither a \.npy array nor raw float64 points/],
      'zip.bin': [Uint8Array.from([0x50, 0x4b, 3, 4, ...new Uint8Array(44)]), /an \.npz archive/],
      'map.bin': [Uint8Array.from([...new TextEncoder().encode('VBSP'), 20, ...new Uint8Array(43)]), /a BSP map/],
      'pickle.bin': [Uint8Array.from([0x80, 4, ...new Uint8Array(45), 0x2e]), /a Python pickle/],
      'odd.bin': [new Uint8Array(40), /40 bytes is not a multiple of 24/],
      'complex.npy': [npyBytes('<c16', [2, 3], new Uint8Array(96)), /holds a '<c16' array of shape \(2, 3\)/],
      'bool.npy': [npyBytes('|b1', [2, 3], new Uint8Array(6)), /holds a '\|b1' array/],
      'f16.npy': [npyBytes('<f16', [1, 3], new Uint8Array(48)), /holds a '<f16' array/],
      'shape.npy': [npyBytes('<f8', [3, 2], new Uint8Array(48)), /of shape \(3, 2\)/],
      'flat.npy': [npyBytes('<f8', [6], new Uint8Array(48)), /of shape \(6,\)/],
      'object.npy': [npyBytes('|O', [1, 3], new Uint8Array(8)), /holds Python objects/],
      'structured.npy': [npyBytes('', [2], new Uint8Array(48), { header: "{'descr': [('x', '<f8'), ('y', '<f8'), ('z', '<f8')], 'fortran_order': False, 'shape': (2,), }" }), /holds a structured array of shape \(2,\)/],
      'truncated.npy': [npyBytes('<f8', [2, 3], f8.subarray(0, 40)), /the \.npy file is truncated \(168 bytes, its header says 176\)/],
      'extra.npy': [npyBytes('<f8', [2, 3], Uint8Array.from([...f8, 0])), /has 1 bytes after its array/],
      'v4.npy': [Uint8Array.from([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 4, 0, 0, 0]), /\.npy format version 4\.0 is not read/],
      'short.npy': [Uint8Array.from([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 1]), /a damaged \.npy header/],
      'header.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), 'extra': 1}" }), /a damaged \.npy header \(expected a dict of descr, fortran_order and shape\)/],
      'twice.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f8', 'descr': '<f8', 'fortran_order': False, 'shape': (2, 3)}" }), /a damaged \.npy header \(a bad or repeated key descr\)/],
      'code.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f8', 'fortran_order': False, 'shape': __import__('os')}" }), /a damaged \.npy header \(unexpected "_"/],
      'escape.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f\\x38', 'fortran_order': False, 'shape': (2, 3)}" }), /a damaged \.npy header \(a bad string/],
      'order.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f8', 'fortran_order': 0, 'shape': (2, 3)}" }), /a damaged \.npy header \(fortran_order 0\)/],
      'list-shape.npy': [npyBytes('<f8', [2, 3], f8, { header: "{'descr': '<f8', 'fortran_order': False, 'shape': [2, 3]}" }), /a damaged \.npy header \(shape\)/],
    };
    for (const [name, [bytes, re]] of Object.entries(files)) {
      const file = path.join(tmp, `bad-${name}`);
      await writeFile(file, bytes);
      const { code, stdout, stderr } = await run(dir, file, '--json');
      assert.equal(code, 2, `${name}: ${stderr}`);
      assert.equal(stdout, '');
      assert.match(stderr, /^trace: [^\n]*\n$/, `${name}: one line`);
      assert.match(stderr, re, name);
      if (!name.startsWith('v4') && !name.startsWith('short')) assert.match(stderr, /\(N, 3\) array of integers or floats/);
    }
  });

  it('a style option or --time implies --lighting', async () => {
    const out = path.join(tmp, 'implied.msgpack');
    const { code, stderr } = await run(path.join(tmp, 'lit'), path.join(tmp, 'lit.f64'), '-o', out, '--off', 'lamp', '--time', '0.1');
    assert.equal(code, 0, stderr);
    assert.match(stderr, /lighting: 14 lights, .* 1 style settings, t = 0\.1 s;/);
    const trace = decodeTrace(await readFile(out));
    assert.equal(trace.styleValues[32], 0);
    assert.ok(trace.litCube instanceof Float32Array);
  });

  it('exits 141 quietly when its stdout is closed by the reader', async () => {
    const many = new Float64Array(3 * 50000).map((_, i) => (i % 3 === 0 ? 16 : i % 7));
    await writeFile(path.join(tmp, 'many.f64'), new Uint8Array(many.buffer));
    const child = spawn(process.execPath, [TRACE, path.join(tmp, 'lit'), path.join(tmp, 'many.f64'), '--json']);
    child.stdout.destroy(); // the reader goes away before the first write
    let stderr = '';
    child.stderr.on('data', (d) => { stderr += d; });
    const code = await new Promise((resolve) => child.on('close', resolve));
    assert.equal(code, 141, stderr);
    assert.equal(stderr, '');
  });

  it('skips the sha256 checks with --no-verify', async () => {
    const out = path.join(tmp, 'corrupt.msgpack');
    const { code, stderr } = await run(path.join(tmp, 'corrupt'), path.join(tmp, 'points.f64'), '--no-verify', '-o', out);
    assert.equal(code, 0, stderr);
  });
});

function sidecarUri(kind) {
  return kind === 'zstd' ? 'arrays.bin.zst' : 'arrays.bin';
}
