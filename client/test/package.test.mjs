/**
 * The npm package as published: `npm pack --dry-run --json` lists exactly the package's own files (index.js and
 * index.d.ts, src/**, bin/**, README.md, LICENSE, package.json: no tests, fixtures, viewer or configuration);
 * package.json is publishable (not private, a version, MIT, engines) with three an optional peer whose range is the
 * one the tests run (the installed three satisfies it, and the README names it); the entry points without three.js
 * import no three at run time, only leafcube-client/webgpu imports three's node system (three/webgpu, three/tsl),
 * and no entry point but leafcube-client/node imports a Node built-in.
 */

import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync, readFileSync } from 'node:fs';
import { dirname, join, relative, resolve } from 'node:path';
import { describe, it } from 'node:test';
import { fileURLToPath } from 'node:url';

import ts from 'typescript';

const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const pkg = JSON.parse(readFileSync(join(ROOT, 'package.json'), 'utf8'));

/** What `npm pack --dry-run --json` would publish: the paths, sorted. */
function packedFiles() {
  const done = spawnSync('npm', ['pack', '--dry-run', '--json', '--ignore-scripts'], {
    cwd: ROOT,
    encoding: 'utf8',
    env: { ...process.env, npm_config_loglevel: 'error' },
  });
  assert.equal(done.status, 0, `npm pack --dry-run failed: ${done.stderr}`);
  const [report] = JSON.parse(done.stdout);
  assert.equal(report.name, pkg.name);
  assert.equal(report.version, pkg.version);
  return report.files.map((/** @type {{ path: string }} */ f) => f.path).sort();
}

/** The packed file list is the package's own code and documents, nothing else. */
const ALLOWED = [
  /^package\.json$/,
  /^README\.md$/,
  /^LICENSE$/,
  /^index\.(js|d\.ts)$/,
  /^src\/([\w-]+\/)*[\w-]+\.(js|d\.ts)$/,
  /^bin\/[\w-]+\.mjs$/,
];

/**
 * @param {string} range
 * @returns {(version: string) => boolean} whether a version satisfies a caret range `^0.M.P` or a pair
 *   `>=0.M.P <0.N.0` (the forms the peer range may take here; anything else fails the test)
 */
function rangeCheck(range) {
  const parse = (/** @type {string} */ v) => v.split('.').map(Number);
  const cmp = (/** @type {number[]} */ a, /** @type {number[]} */ b) => a[0] - b[0] || a[1] - b[1] || a[2] - b[2];
  let m = /^\^0\.(\d+)\.(\d+)$/.exec(range);
  if (m) {
    const low = [0, Number(m[1]), Number(m[2])];
    const high = [0, Number(m[1]) + 1, 0];
    return (v) => cmp(parse(v), low) >= 0 && cmp(parse(v), high) < 0;
  }
  m = /^>=(\d+\.\d+\.\d+) <(\d+\.\d+\.\d+)$/.exec(range);
  if (m) {
    const [low, high] = [parse(m[1]), parse(m[2])];
    return (v) => cmp(parse(v), low) >= 0 && cmp(parse(v), high) < 0;
  }
  assert.fail(`peerDependencies.three ${JSON.stringify(range)}: expected ^0.M.P or >=A.B.C <D.E.F`);
}

/**
 * The modules a module imports at run time, followed through relative imports: the files (absolute) and the bare
 * specifiers (packages and built-ins). Type-only imports (`import type`, JSDoc `import('...')`) are not run-time.
 * @param {string} entry
 */
function runtimeImports(entry) {
  const files = new Set();
  const bare = new Set();
  const todo = [entry];
  while (todo.length > 0) {
    const file = /** @type {string} */ (todo.pop());
    if (files.has(file)) continue;
    files.add(file);
    const source = ts.createSourceFile(file, readFileSync(file, 'utf8'), ts.ScriptTarget.ES2022, true);
    for (const statement of source.statements) {
      let specifier = null;
      if (ts.isImportDeclaration(statement) && !statement.importClause?.isTypeOnly) specifier = statement.moduleSpecifier;
      if (ts.isExportDeclaration(statement) && !statement.isTypeOnly) specifier = statement.moduleSpecifier ?? null;
      if (specifier === null || !ts.isStringLiteral(specifier)) continue;
      const name = specifier.text;
      if (name.startsWith('.')) todo.push(resolve(dirname(file), name));
      else bare.add(name);
    }
  }
  return { files, bare };
}

describe('the npm package', () => {
  it('packs only index.js, index.d.ts, src/**, bin/**, README.md, LICENSE and package.json', () => {
    const files = packedFiles();
    const stray = files.filter((f) => !ALLOWED.some((re) => re.test(f)));
    assert.deepEqual(stray, [], 'files that are not the package (tests, fixtures, the viewer, configuration)');
    for (const f of files) assert.ok(!/(^|\/)(test|tests|fixtures?|viewer|node_modules)\//.test(f), f);
    // Everything package.json points at is in it.
    const needed = ['package.json', 'README.md', 'LICENSE', pkg.main, pkg.types, ...Object.values(pkg.bin)];
    for (const target of Object.values(pkg.exports)) {
      if (typeof target === 'string') needed.push(target);
      else needed.push(target.types, target.default);
    }
    for (const n of needed) assert.ok(files.includes(relative('.', n)), `${n} is packed`);
    // Every module a packed entry point imports is packed too.
    for (const target of Object.values(pkg.exports)) {
      if (typeof target === 'string') continue;
      for (const file of runtimeImports(resolve(ROOT, target.default)).files) {
        assert.ok(files.includes(relative(ROOT, file)), `${relative(ROOT, file)} (imported by ${target.default}) is packed`);
      }
    }
    assert.ok(files.includes('src/node.js') && files.includes('src/node.d.ts'));
  });

  it('is publishable: not private, a version, MIT with the LICENSE file, Node 20+, a runnable bin', () => {
    assert.equal(pkg.private, undefined, 'no "private": npm publish refuses a private package');
    assert.match(pkg.version, /^\d+\.\d+\.\d+$/);
    assert.equal(pkg.license, 'MIT');
    assert.equal(readFileSync(join(ROOT, 'LICENSE'), 'utf8'), readFileSync(join(ROOT, '..', 'LICENSE'), 'utf8'),
      'client/LICENSE is the repository\'s LICENSE');
    assert.match(readFileSync(join(ROOT, 'LICENSE'), 'utf8'), /^MIT License/);
    assert.equal(pkg.engines?.node, '>=20');
    assert.equal(pkg.type, 'module');
    for (const bin of Object.values(pkg.bin)) {
      assert.match(readFileSync(join(ROOT, bin), 'utf8'), /^#!\/usr\/bin\/env node\n/, `${bin} has a shebang`);
    }
    assert.deepEqual(Object.keys(pkg.dependencies).sort(), ['@msgpack/msgpack', 'fzstd'], 'run-time dependencies');
  });

  it('has three as an optional peer, in the range the tests run (and the README names)', () => {
    assert.deepEqual(Object.keys(pkg.peerDependencies), ['three']);
    assert.deepEqual(pkg.peerDependenciesMeta, { three: { optional: true } });
    const range = pkg.peerDependencies.three;
    const satisfies = rangeCheck(range);
    const installed = JSON.parse(readFileSync(join(ROOT, 'node_modules', 'three', 'package.json'), 'utf8')).version;
    assert.ok(satisfies(installed), `the three the tests run (${installed}) is in the peer range ${range}`);
    const dev = pkg.devDependencies.three;
    assert.ok(satisfies(dev.replace(/^[\^~]/, '')), `devDependencies.three ${dev} is in the peer range ${range}`);
    assert.ok(satisfies(pkg.devDependencies['@types/three'].replace(/^[\^~]/, '')), '@types/three matches');
    const readme = readFileSync(join(ROOT, 'README.md'), 'utf8');
    assert.ok(readme.includes(`\`"three": "${range}"\``), `README.md names the peer range ${range}`);
    assert.ok(readme.includes(`three ${installed.replace(/\.\d+$/, '')}`), `README.md names the tested three (${installed})`);
  });

  it('entry points without three.js import no three, and only leafcube-client/node imports Node built-ins', () => {
    const withThree = new Set(['.', './loader', './three', './webgpu']);
    // three's node system (three/webgpu, three/tsl): leafcube-client/webgpu only, so WebGL users never load it.
    const NODE_SYSTEM = ['three/webgpu', 'three/tsl'];
    const withNodes = new Set(['./webgpu']);
    for (const [subpath, target] of Object.entries(pkg.exports)) {
      if (typeof target === 'string') continue;
      const { bare } = runtimeImports(resolve(ROOT, target.default));
      const packages = [...bare].filter((b) => !b.startsWith('node:'));
      for (const b of packages) {
        assert.ok(b === 'three' || (NODE_SYSTEM.includes(b) && withNodes.has(subpath)) || b in pkg.dependencies,
          `${subpath} imports ${b}, which is not a dependency`);
      }
      assert.equal(packages.includes('three'), withThree.has(subpath), `${subpath} ${withThree.has(subpath) ? 'needs' : 'must not import'} three`);
      assert.equal(packages.some((b) => NODE_SYSTEM.includes(b)), withNodes.has(subpath),
        `${subpath} ${withNodes.has(subpath) ? 'needs' : 'must not import'} three's node system`);
      const builtins = [...bare].filter((b) => b.startsWith('node:'));
      if (subpath === './node') assert.ok(builtins.length > 0);
      else assert.deepEqual(builtins, [], `${subpath} runs in browsers: no Node built-ins`);
    }
    assert.ok(existsSync(join(ROOT, 'src', 'node.js')));
  });
});
