import assert from 'node:assert/strict';
import { execFile } from 'node:child_process';
import { mkdtemp, mkdir, readFile, rm, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { parseSidecarAsync } from '../src/core.js';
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
    assert.match(stdout, /^usage: trace\.mjs SIDECAR_DIR POINTS\.f64 -o TRACE\.msgpack/);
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
      [[], /expected SIDECAR_DIR and POINTS\.f64/],
      [[path.join(tmp, 'plain'), points], /missing -o/],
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
      [['--style', '32=z'], /--style, --on, --off and --time need --lighting/],
      [['--time', '1'], /need --lighting/],
      [['--lighting', '--style'], /--style needs STYLE=PATTERN/],
      [['--lighting', '--style', '32'], /--style 32: expected STYLE=PATTERN or STYLE=VALUE/],
      [['--lighting', '--style', '32='], /expected STYLE=PATTERN/],
      [['--lighting', '--style', '64=m'], /style 64 is not in 0\.\.63/],
      [['--lighting', '--style', 'nobody=m'], /no light style has the targetname "nobody"/],
      [['--lighting', '--style', '32=mZ'], /--style 32=mZ: not a pattern of 'a'\.\.'z' or a number/],
      [['--lighting', '--style', '32=-1'], /--style 32: LightStyles: a style value must be a finite number >= 0/],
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

  it('skips the sha256 checks with --no-verify', async () => {
    const out = path.join(tmp, 'corrupt.msgpack');
    const { code, stderr } = await run(path.join(tmp, 'corrupt'), path.join(tmp, 'points.f64'), '--no-verify', '-o', out);
    assert.equal(code, 0, stderr);
  });
});

function sidecarUri(kind) {
  return kind === 'zstd' ? 'arrays.bin.zst' : 'arrays.bin';
}
