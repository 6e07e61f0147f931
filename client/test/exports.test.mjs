/**
 * Every entry point of package.json "exports" (the package root among them): the names its JS module exports at
 * run time are exactly the value names its .d.ts declares. The declared names come from the TypeScript compiler
 * (one program over every entry point's declaration file; the type checker's exports of each module, aliases and
 * `export *` followed); interfaces, type aliases and `export type` / `import type` re-exports are types only, not
 * run-time exports. The run-time names are the keys of the module namespace from `await import()`.
 *
 * The same for every other module under src/ that has a declaration file beside it (foo.js and foo.d.ts): the
 * entry points re-export most of them, and a name a module exports but does not declare is not re-exported.
 */

import assert from 'node:assert/strict';
import { existsSync, readFileSync, readdirSync } from 'node:fs';
import { dirname, join, relative, resolve } from 'node:path';
import { describe, it } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

import ts from 'typescript';

const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const pkg = JSON.parse(readFileSync(join(ROOT, 'package.json'), 'utf8'));

/**
 * The entry points with a JS module: subpath, declaration file and module file (absolute).
 * @returns {{ subpath: string, types: string, module: string }[]}
 */
function entryPoints() {
  const out = [];
  for (const [subpath, target] of Object.entries(pkg.exports)) {
    if (typeof target === 'string') continue; // "./package.json": data, no declarations
    out.push({ subpath, types: resolve(ROOT, target.types), module: resolve(ROOT, target.default) });
  }
  return out;
}

/**
 * The modules under src/ with a declaration beside them that are not entry points.
 * @returns {{ subpath: null, types: string, module: string }[]}
 */
function otherModules() {
  const entries = new Set(entryPoints().map((e) => e.module));
  const out = [];
  for (const file of readdirSync(join(ROOT, 'src'), { recursive: true, encoding: 'utf8' }).sort()) {
    if (!file.endsWith('.js')) continue;
    const module = join(ROOT, 'src', file);
    const types = module.replace(/\.js$/, '.d.ts');
    if (!entries.has(module) && existsSync(types)) out.push({ subpath: null, types, module });
  }
  return out;
}

const ENTRIES = entryPoints();
const OTHERS = otherModules();

/** One program over every entry point's declarations (as test/types/usage.ts sees them, but no diagnostics). */
function declaredValueExports() {
  const program = ts.createProgram([...ENTRIES, ...OTHERS].map((e) => e.types), {
    target: ts.ScriptTarget.ES2022,
    module: ts.ModuleKind.NodeNext,
    moduleResolution: ts.ModuleResolutionKind.NodeNext,
    lib: ['lib.es2022.d.ts', 'lib.dom.d.ts'],
    types: [],
    strict: true,
    noEmit: true,
    skipLibCheck: true,
  });
  const checker = program.getTypeChecker();
  /** @type {Map<string, { values: Set<string>, types: Set<string>, unresolved: Set<string> }>} */
  const byFile = new Map();
  for (const { types } of [...ENTRIES, ...OTHERS]) {
    const source = program.getSourceFile(types);
    assert.ok(source, `${types} is in the program`);
    const moduleSymbol = checker.getSymbolAtLocation(source);
    assert.ok(moduleSymbol, `${types} is a module`);
    const values = new Set();
    const typeNames = new Set();
    const unresolved = new Set();
    for (const symbol of checker.getExportsOfModule(moduleSymbol)) {
      const name = symbol.getName();
      const kind = exportKind(checker, symbol);
      if (kind === 'unresolved') unresolved.add(name);
      else if (kind === 'value') values.add(name);
      else typeNames.add(name);
    }
    byFile.set(types, { values, types: typeNames, unresolved });
  }
  return byFile;
}

/**
 * 'value' for an export that exists at run time (const, function, class, enum, instantiated namespace), 'type' for
 * a type only (interface, type alias, or anything re-exported through `export type` / `import type`),
 * 'unresolved' for an alias to nothing (a re-export of a name its module does not declare).
 * @param {ts.TypeChecker} checker
 * @param {ts.Symbol} symbol
 * @returns {'value' | 'type' | 'unresolved'}
 */
function exportKind(checker, symbol) {
  let s = symbol;
  for (let depth = 0; s.flags & ts.SymbolFlags.Alias; depth++) {
    if (depth > 64) return 'unresolved';
    if ((s.declarations ?? []).some(isTypeOnlyAlias)) return 'type';
    const next = checker.getImmediateAliasedSymbol(s);
    if (next === undefined) return 'unresolved';
    s = next;
  }
  if (s.flags & ts.SymbolFlags.Value) return 'value';
  if (s.flags & ts.SymbolFlags.Type) return 'type';
  return 'unresolved';
}

/** An `export type { X }`, `export { type X }`, `import type { X }` or `import { type X }` declaration. */
function isTypeOnlyAlias(/** @type {ts.Declaration} */ d) {
  if (ts.isExportSpecifier(d)) return d.isTypeOnly || d.parent.parent.isTypeOnly;
  if (ts.isImportSpecifier(d)) return d.isTypeOnly || d.parent.parent.isTypeOnly;
  if (ts.isImportClause(d)) return d.isTypeOnly;
  if (ts.isNamespaceImport(d)) return d.parent.isTypeOnly;
  if (ts.isNamespaceExport(d)) return d.parent.isTypeOnly;
  if (ts.isImportEqualsDeclaration(d)) return d.isTypeOnly;
  return false;
}

/** @param {Set<string>} a @param {Set<string>} b @returns {string[]} the names of a not in b, sorted */
const minus = (a, b) => [...a].filter((n) => !b.has(n)).sort();

describe('package.json "exports": run-time exports and declarations', () => {
  it('lists a declaration file and a module for every entry point, and main/types match "."', () => {
    assert.ok(ENTRIES.length >= 2, 'entry points');
    for (const e of ENTRIES) {
      assert.ok(existsSync(e.types), `${e.subpath}: ${e.types} exists`);
      assert.ok(existsSync(e.module), `${e.subpath}: ${e.module} exists`);
      assert.ok(e.types.endsWith('.d.ts'), `${e.subpath}: types is a .d.ts`);
    }
    const root = pkg.exports['.'];
    assert.equal(resolve(ROOT, pkg.main), resolve(ROOT, root.default), 'main is exports["."].default');
    assert.equal(resolve(ROOT, pkg.types), resolve(ROOT, root.types), 'types is exports["."].types');
  });

  const declared = declaredValueExports();
  for (const e of [...ENTRIES, ...OTHERS]) {
    const files = `${relative(ROOT, e.module)} and ${relative(ROOT, e.types)}`;
    const title = e.subpath === null ? `${files} (not an entry point)`
      : `${e.subpath === '.' ? pkg.name : `${pkg.name}${e.subpath.slice(1)}`}: ${files}`;
    it(`${title} export the same values`, async () => {
      const runtime = new Set(Object.keys(await import(pathToFileURL(e.module).href)));
      const d = /** @type {NonNullable<ReturnType<typeof declared.get>>} */ (declared.get(e.types));
      const problems = [];
      const undeclared = minus(runtime, d.values);
      const typeOnly = undeclared.filter((n) => d.types.has(n));
      if (undeclared.length > typeOnly.length) {
        problems.push(`exported at run time but not declared: ${undeclared.filter((n) => !d.types.has(n)).join(', ')}`);
      }
      if (typeOnly.length > 0) problems.push(`exported at run time but declared as a type only: ${typeOnly.join(', ')}`);
      const missing = minus(d.values, runtime);
      if (missing.length > 0) problems.push(`declared but not exported at run time: ${missing.join(', ')}`);
      if (d.unresolved.size > 0) problems.push(`declared as re-exports of nothing: ${[...d.unresolved].sort().join(', ')}`);
      assert.deepEqual(problems, [], files);
      assert.ok(runtime.size > 0, 'the module exports something');
    });
  }
});
