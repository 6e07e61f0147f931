/**
 * test/summarize.mjs, the Makefile's wrapper of TAP test runs: the TAP goes to a file, what comes before it is
 * shown, the failing tests' details are shown, and the last line is "NAME: N passed, N failed" (the plain closing
 * line CI reads), with a correct exit code.
 */

import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { after, describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import { TapSummary, summaryLine } from './summarize.mjs';

const SCRIPT = join(dirname(fileURLToPath(import.meta.url)), 'summarize.mjs');
const dir = mkdtempSync(join(tmpdir(), 'leafcube-summarize-'));
after(() => rmSync(dir, { recursive: true, force: true }));

writeFileSync(join(dir, 'pass.test.mjs'), `
import { describe, it } from 'node:test';
console.log('chatter the summary hides');
describe('suite', () => {
  it('one', () => {});
  it('two', () => {});
  it('later', { skip: 'not yet' }, () => {});
});
`);
writeFileSync(join(dir, 'fail.test.mjs'), `
import assert from 'node:assert/strict';
import { describe, it } from 'node:test';
describe('outer', () => {
  describe('inner', () => {
    it('adds', () => assert.equal(1 + 1, 3, 'one and one'));
    it('fine', () => {});
  });
});
`);
writeFileSync(join(dir, 'crash.test.mjs'), "import './missing-module.mjs';\n");

// This file runs under node --test, which tells its children so (NODE_TEST_CONTEXT): the runs below are not its.
const env = { ...process.env };
delete env.NODE_TEST_CONTEXT;

/** Runs summarize.mjs with `command`; returns its exit code, stdout and stderr and the log. */
function run(name, ...command) {
  const log = join(dir, 'logs', `${name}.tap`);
  const done = spawnSync(process.execPath, [SCRIPT, '--name', name, '--log', log, '--', ...command], { cwd: dir, encoding: 'utf8', env });
  let logText = null;
  try {
    logText = readFileSync(log, 'utf8');
  } catch {
    // no log
  }
  return { status: done.status, stdout: done.stdout, stderr: done.stderr, log: logText };
}

const shell = (script) => ['/bin/sh', '-c', script];
const nodeTest = (...files) => `"${process.execPath}" --test ${files.join(' ')}`;

describe('summarize.mjs', () => {
  it('keeps the TAP in the log and prints what came before it and one summary line', () => {
    const r = run('client', ...shell(`echo "before the tests"; ${nodeTest('pass.test.mjs')}`));
    assert.equal(r.status, 0, r.stderr);
    assert.deepEqual(r.stdout.split('\n'), ['before the tests', 'client: 2 passed, 0 failed, 1 skipped', '']);
    assert.match(r.log, /^before the tests\nTAP version 13\n/);
    assert.match(r.log, /^# pass 2$/m);
    assert.match(r.log, /chatter the summary hides/);
  });

  it('shows the failing tests with their path, error and location, and exits 1', () => {
    const r = run('client', ...shell(nodeTest('pass.test.mjs', 'fail.test.mjs', 'crash.test.mjs')));
    assert.equal(r.status, 1);
    const lines = r.stdout.trimEnd().split('\n');
    assert.equal(lines.at(-1), 'client: 3 passed, 2 failed, 1 skipped', 'the summary is the last line');
    assert.equal(lines[0], `client: failing tests (the whole TAP: ${join(dir, 'logs', 'client.tap')}):`);
    assert.ok(lines.includes('not ok: outer > inner > adds'), r.stdout);
    assert.ok(!lines.some((l) => /^not ok: outer( > inner)?$/.test(l)), 'suites that only hold failures are left out');
    assert.match(r.stdout, /one and one/);
    assert.match(r.stdout, /location: '.*fail\.test\.mjs:\d+:\d+'/);
    assert.match(r.stdout, /^not ok: .*crash\.test\.mjs$/m);
    assert.match(r.stdout, /missing-module\.mjs/, 'a file that crashed shows what it wrote');
    assert.ok(!r.stdout.includes('chatter the summary hides'), 'the output of passing tests is not shown');
    assert.ok(!/^ok \d/m.test(r.stdout), 'no TAP result lines');
  });

  it('passes on the command\'s exit code, and fails a TAP that stops early', () => {
    const exit3 = run('x', ...shell(`${nodeTest('pass.test.mjs')}; exit 3`));
    assert.equal(exit3.status, 3);
    assert.match(exit3.stdout, /^x: 2 passed, 0 failed, 1 skipped$/m);
    const cut = run('cut', ...shell('echo "TAP version 13"; echo "ok 1 - one"'));
    assert.equal(cut.status, 1);
    assert.match(cut.stdout, /^cut: the TAP stopped before its closing lines \(exit 0\): see .*cut\.tap$/m);
  });

  it('shows a command that writes no TAP as it is (make -n), stderr included', () => {
    const r = run('browser', ...shell('echo "cd client && node --test x"; echo oops >&2; exit 0'));
    assert.equal(r.status, 0);
    assert.equal(r.stdout, 'cd client && node --test x\n');
    assert.equal(r.stderr, 'oops\n');
    const missing = run('m', join(dir, 'no-such-command'));
    assert.equal(missing.status, 127);
    assert.match(missing.stderr, /^m: cannot run .*no-such-command/);
    const usage = spawnSync(process.execPath, [SCRIPT, '--name', 'x'], { encoding: 'utf8' });
    assert.equal(usage.status, 2);
    assert.match(usage.stderr, /^usage: summarize\.mjs/);
  });

  it('reads node\'s TAP: counts, todo and skip, nested failures', () => {
    const tap = new TapSummary();
    for (const line of [
      '# Subtest: a', '    # Subtest: b', '    not ok 1 - b', '      ---', "      error: 'boom'", '      ...',
      '    # Subtest: c', '    not ok 2 - c # TODO later', '    1..2', 'not ok 1 - a', '  ---',
      "  failureType: 'subtestsFailed'", '  ...', '# pass 4', '# fail 1', '# cancelled 1', '# skipped 2', '# todo 1',
      '# duration_ms 12.5',
    ]) tap.push(line);
    assert.ok(tap.closed);
    assert.deepEqual(tap.failingLines(), ['not ok: a > b', "  error: 'boom'"]);
    assert.deepEqual(tap.totals(), { passed: 4, failed: 2, skipped: 3 });
    assert.equal(summaryLine(/** @type {any} */ (tap.totals()), 'client'), 'client: 4 passed, 2 failed, 3 skipped');
    assert.equal(new TapSummary().totals(), null);
  });
});
