#!/usr/bin/env node
/**
 * Runs a test command whose output is node's test runner TAP, keeps the TAP in a file and prints one summary line.
 *
 *     node client/test/summarize.mjs --name NAME --log FILE -- COMMAND [ARG...]
 *
 * Everything COMMAND writes goes to FILE. What it writes before its TAP starts ("TAP version ...": the commands
 * make echoes, an install's progress) and after the TAP's closing lines is shown as it comes; the TAP itself is not.
 * At the end come the failing tests, when any failed (each with its path of suite names, the output it wrote and
 * the error node reported: location, message, expected and actual, stack), then one line
 *
 *     NAME: P passed, F failed[, S skipped]
 *
 * from the runner's closing lines (`# pass`, `# fail`; cancelled tests count as failed, todo ones as skipped). The
 * exit code is COMMAND's when it failed, else 1 when a test failed or the TAP stopped before its closing lines,
 * else 0. A COMMAND that writes no TAP at all (`make -n`) is shown whole and its exit code passed on.
 *
 * A test helper of the repository's Makefile (`make test-client`, `make test`), not part of the package.
 */

import { spawn } from 'node:child_process';
import { createWriteStream, mkdirSync } from 'node:fs';
import { constants } from 'node:os';
import { dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const USAGE = 'usage: summarize.mjs --name NAME --log FILE -- COMMAND [ARG...]';

/** The runner's closing lines, at the top level of the TAP. */
const CLOSING = /^# (tests|suites|pass|fail|cancelled|skipped|todo|duration_ms) (\d+(?:\.\d+)?)$/;

/**
 * Reads a TAP stream line by line: the closing counts, and the failing tests with what to show of each.
 */
export class TapSummary {
  constructor() {
    /** @type {Record<string, number>} */
    this.counts = {};
    /** Whether the stream reached its last closing line (`# duration_ms`). */
    this.closed = false;
    /** @type {{ path: string[], output: string[], details: string[], parent: boolean }[]} */
    this.failures = [];
    /** @type {string[]} the names of the subtests open at each depth */
    this.names = [];
    /** @type {string[][]} comment lines (test output) at each depth since its last result */
    this.output = [];
    /** @type {{ indent: number, entry: { details: string[] } } | null} a failure whose YAML block is being read */
    this.block = null;
  }

  /** @param {string} line one line of TAP, without its newline */
  push(line) {
    const indent = line.length - line.trimStart().length;
    const depth = Math.floor(indent / 4);
    const text = line.trimStart();
    if (this.block !== null) {
      if (indent >= this.block.indent + 2 && text !== '---') {
        if (text === '...' && indent === this.block.indent + 2) this.block = null;
        else this.block.entry.details.push(line.slice(this.block.indent + 2));
        return;
      }
      if (text === '---') return;
      this.block = null;
    }
    if (depth === 0) {
      const m = CLOSING.exec(line);
      if (m) {
        this.counts[m[1]] = Number(m[2]);
        if (m[1] === 'duration_ms') this.closed = true;
        return;
      }
    }
    let m = /^# Subtest: (.*)$/.exec(text);
    if (m) {
      this.names.length = depth;
      this.names[depth] = m[1];
      return;
    }
    m = /^(not ok|ok) \d+ - (.*?)(?: # (SKIP|TODO)\b.*)?$/.exec(text);
    if (m) {
      const output = this.output[depth] ?? [];
      this.output[depth] = [];
      this.output.length = depth + 1;
      if (m[1] === 'not ok' && m[3] !== 'TODO') {
        const entry = { path: [...this.names.slice(0, depth), m[2]], output, details: [], parent: false };
        this.failures.push(entry);
        this.block = { indent, entry };
      }
      this.names.length = depth;
      return;
    }
    if (text.startsWith('# ')) (this.output[depth] ??= []).push(text.slice(2));
  }

  /**
   * The failing tests to show: those that failed themselves (a suite whose only error is that its subtests
   * failed is left out), each as lines.
   * @returns {string[]}
   */
  failingLines() {
    const out = [];
    for (const f of this.failures) {
      if (f.details.some((d) => /^failureType: '?subtestsFailed'?$/.test(d))) continue;
      out.push(`not ok: ${f.path.join(' > ')}`);
      for (const o of f.output) out.push(`  # ${o}`);
      for (const d of f.details) {
        if (/^(duration_ms|type):/.test(d)) continue;
        out.push(`  ${d}`);
      }
    }
    return out;
  }

  /** @returns {{ passed: number, failed: number, skipped: number } | null} null when the closing lines are missing */
  totals() {
    const c = this.counts;
    if (c.pass === undefined || c.fail === undefined) return null;
    return { passed: c.pass, failed: c.fail + (c.cancelled ?? 0), skipped: (c.skipped ?? 0) + (c.todo ?? 0) };
  }
}

/**
 * @param {{ passed: number, failed: number, skipped: number }} t
 * @param {string} name
 */
export function summaryLine(t, name) {
  return `${name}: ${t.passed} passed, ${t.failed} failed${t.skipped > 0 ? `, ${t.skipped} skipped` : ''}`;
}

/**
 * @param {string[]} argv
 * @returns {Promise<number>} the exit code
 */
async function main(argv) {
  const split = argv.indexOf('--');
  /** @type {Record<string, string>} */
  const opts = {};
  const own = split < 0 ? argv : argv.slice(0, split);
  for (let i = 0; i < own.length; i += 2) {
    if (!['--name', '--log'].includes(own[i]) || own[i + 1] === undefined) {
      process.stderr.write(`${USAGE}\n`);
      return 2;
    }
    opts[own[i].slice(2)] = own[i + 1];
  }
  const command = split < 0 ? [] : argv.slice(split + 1);
  if (command.length === 0 || !opts.name || !opts.log) {
    process.stderr.write(`${USAGE}\n`);
    return 2;
  }
  mkdirSync(dirname(resolve(opts.log)), { recursive: true });
  const log = createWriteStream(opts.log);
  const tap = new TapSummary();
  let inTap = false;
  let sawTap = false;

  const child = spawn(command[0], command.slice(1), { stdio: ['inherit', 'pipe', 'pipe'] });
  /**
   * @param {NodeJS.ReadableStream} stream
   * @param {NodeJS.WriteStream} echo
   * @param {boolean} isStdout TAP comes on stdout only
   */
  const lines = (stream, echo, isStdout) => new Promise((done) => {
    let rest = '';
    const line = (/** @type {string} */ l) => {
      log.write(`${l}\n`);
      if (isStdout && !inTap && !tap.closed && /^TAP version \d+$/.test(l)) {
        inTap = true;
        sawTap = true;
        return;
      }
      if (isStdout && inTap) {
        tap.push(l);
        if (tap.closed) inTap = false;
        return;
      }
      echo.write(`${l}\n`);
    };
    stream.setEncoding('utf8');
    stream.on('data', (chunk) => {
      const parts = (rest + chunk).split('\n');
      rest = /** @type {string} */ (parts.pop());
      for (const p of parts) line(p);
    });
    stream.on('end', () => {
      if (rest !== '') line(rest);
      done(undefined);
    });
  });
  const [status] = await Promise.all([
    new Promise((done) => {
      child.on('error', (e) => {
        process.stderr.write(`${opts.name}: cannot run ${command[0]}: ${e.message}\n`);
        done(127);
      });
      // Killed by a signal: 128 + its number, as a shell reports it.
      child.on('close', (code, signal) => done(code ?? 128 + (signal ? constants.signals[signal] : 0)));
    }),
    lines(/** @type {NodeJS.ReadableStream} */ (child.stdout), process.stdout, true),
    lines(/** @type {NodeJS.ReadableStream} */ (child.stderr), process.stderr, false),
  ]);
  await new Promise((done) => log.end(done));

  if (!sawTap) return /** @type {number} */ (status);
  const failing = tap.failingLines();
  const totals = tap.totals();
  if (failing.length > 0) {
    process.stdout.write(`${opts.name}: failing tests (the whole TAP: ${opts.log}):\n${failing.join('\n')}\n`);
  }
  if (totals === null) {
    process.stdout.write(`${opts.name}: the TAP stopped before its closing lines (exit ${status}): see ${opts.log}\n`);
    return status === 0 ? 1 : /** @type {number} */ (status);
  }
  process.stdout.write(`${summaryLine(totals, opts.name)}\n`);
  if (status !== 0) return /** @type {number} */ (status);
  return totals.failed > 0 ? 1 : 0;
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  main(process.argv.slice(2)).then((code) => {
    process.exitCode = code;
  });
}
