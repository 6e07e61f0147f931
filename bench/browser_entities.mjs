/**
 * Browser bench (headless Chromium, software WebGL2): 1,000 and 10,000 entities, each with its own ambient cube,
 * drawn with one shared leafcube material against one cloned material per entity, for the built-in patch
 * (patched MeshLambertMaterial, a std140 block per entity) and a user's ShaderMaterial with the leafcube chunks
 * (plain uniforms). Both scenes of a pair are built first and measured alternately, `rounds` rounds of 2 frames
 * each (the machine's load then moves both alike). Per run: median frame time (waited for with a 1-pixel
 * readPixels) and median CPU time of renderer.render(), the first frame (compile and uploads), programs, draw
 * calls, uniform blocks and their bytes, JS heap growth while building.
 * The page is client/test/browser/bench.page.js.
 *
 *     node bench/browser_entities.mjs [out.json] [--quick]
 *
 * Writes the JSON to out.json (default: stdout). Needs /usr/bin/chromium (LEAFCUBE_CHROMIUM overrides).
 */

import { writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const HERE = dirname(fileURLToPath(import.meta.url));
const { openTestPage } = await import(join(HERE, '..', 'client', 'test', 'browser', 'harness.mjs'));

const args = process.argv.slice(2);
const quick = args.includes('--quick');
const out = args.find((a) => !a.startsWith('--'));
const rounds = quick ? 3 : 5;
const frames = 2;
const median = (v) => {
  const s = [...v].sort((a, b) => a - b);
  return s.length % 2 ? s[s.length >> 1] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
};

const opened = await openTestPage('test/browser/bench.html');
const { page, consoleProblems } = opened;
const runs = [];
try {
  for (const material of ['lambert', 'shader']) {
    for (const count of [1000, 10000]) {
      // Both scenes at once, measured alternately (round by round): the machine's load moves both alike.
      const modes = ['shared', 'clone'];
      const info = {};
      const times = { shared: { cpu: [], total: [] }, clone: { cpu: [], total: [] } };
      for (const mode of modes) {
        info[mode] = await page.evaluate((s) => window.leafcubeBench.setup(s), { key: mode, count, mode, material, size: 256 });
      }
      for (let r = 0; r < rounds; r++) {
        for (const mode of r % 2 ? [...modes].reverse() : modes) {
          const t = await page.evaluate(([k, f]) => window.leafcubeBench.measure(k, f), [mode, frames]);
          times[mode].cpu.push(...t.cpu);
          times[mode].total.push(...t.total);
        }
      }
      for (const mode of modes) {
        const glError = await page.evaluate((k) => window.leafcubeBench.dispose(k), mode);
        const r = { material, count, mode, rounds, frames, ...info[mode], frameMs: median(times[mode].total),
          frameMsMin: Math.min(...times[mode].total), renderCpuMs: median(times[mode].cpu),
          renderCpuMsMin: Math.min(...times[mode].cpu), glError };
        process.stderr.write(`browser entities: ${material} ${mode} ${count}: frame ${r.frameMs.toFixed(1)} ms ` +
          `(render() CPU ${r.renderCpuMs.toFixed(1)} ms), first ${r.firstFrameMs.toFixed(0)} ms, ${r.programs} programs, ` +
          `${r.materials} materials, ${r.uniformBlockBytes} uniform-block bytes, heap +${(r.heapBytes / 1e6).toFixed(1)} MB\n`);
        runs.push(r);
      }
    }
  }
  const revision = await page.evaluate(() => window.leafcubeBench.REVISION);
  // A page that logged errors (a shader that failed to compile, a 404) measured something else: say so.
  if (consoleProblems.length > 0) throw new Error(`browser entities: the page logged problems:\n${consoleProblems.join('\n')}`);
  const text = `${JSON.stringify({ three: revision, rounds, frames, runs }, null, 1)}\n`;
  if (out) writeFileSync(out, text);
  else process.stdout.write(text);
} finally {
  await opened.close();
}
