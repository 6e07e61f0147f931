#!/usr/bin/env node
/**
 * Runs the Khronos glTF validator (client/node_modules/gltf-validator) on each GLB named on the command line and
 * prints one JSON line per file: {"file", "errors", "warnings", "infos", "messages": [first 10 errors/warnings]}.
 * Exit 0 when every file was validated (whatever it found), 1 when one could not be read.
 *
 *     node tests/preview/validate_glb.mjs a.glb b.glb
 */
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const require = createRequire(resolve(dirname(fileURLToPath(import.meta.url)), '../../client/package.json'));
const validator = require('gltf-validator');

let failed = false;
for (const file of process.argv.slice(2)) {
  try {
    const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), { maxIssues: 100 });
    const messages = report.issues.messages.filter((m) => m.severity <= 1).slice(0, 10)
      .map((m) => `${m.severity === 0 ? 'error' : 'warning'} ${m.code} ${m.pointer ?? ''}: ${m.message}`);
    console.log(JSON.stringify({ file, errors: report.issues.numErrors, warnings: report.issues.numWarnings,
      infos: report.issues.numInfos, messages }));
  } catch (e) {
    failed = true;
    console.log(JSON.stringify({ file, errors: -1, messages: [String(e)] }));
  }
}
process.exit(failed ? 1 : 0);
