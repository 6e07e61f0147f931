/**
 * leafcube-client/node: loadSidecar(dir, options) reads a sidecar folder from disk (manifest.json with a size cap,
 * checked before the buffer is opened; exactly storedByteLength bytes of the buffer), and refuses with the core's
 * SidecarError naming the file, one prefix.
 */

import assert from 'node:assert/strict';
import { mkdir, mkdtemp, rm, symlink, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { after, before, describe, it } from 'node:test';
import { pathToFileURL } from 'node:url';

import { AmbientSidecar, MAX_MANIFEST_BYTES, SidecarError, fzstdDecoder } from '../src/core.js';
import { loadSidecar } from '../src/node.js';
import { TREE, buildSidecar, clone, sha256 } from './fixture.mjs';

const plain = await buildSidecar();
const zstd = await buildSidecar(TREE, { compression: 'zstd' });

let root;
/** @param {string} name @param {Record<string, Uint8Array | string>} files @returns {Promise<string>} */
async function folder(name, files) {
  const dir = join(root, name);
  await mkdir(dir, { recursive: true });
  for (const [file, body] of Object.entries(files)) await writeFile(join(dir, file), body);
  return dir;
}

before(async () => {
  root = await mkdtemp(join(tmpdir(), 'leafcube-node-'));
});
after(() => rm(root, { recursive: true, force: true }));

/**
 * Asserts that `promise` rejects with a SidecarError of `code` about `file` (its path; null: about no file) whose
 * message matches `re` and has one "AmbientSidecar: " prefix.
 */
async function refused(promise, code, file, re) {
  await assert.rejects(promise, (e) => {
    assert.ok(e instanceof SidecarError, `a SidecarError: ${e}`);
    assert.equal(e.code, code, e.message);
    assert.equal(e.url, file, e.message);
    assert.match(e.message, re);
    assert.equal(e.message.split(/AmbientSidecar(?:Loader)?: /).length, 2, `one prefix: ${e.message}`);
    return true;
  });
}

describe('loadSidecar (leafcube-client/node)', () => {
  it('loads a folder, its manifest.json path and its file: URL', async () => {
    const dir = await folder('plain', { 'manifest.json': plain.manifestBytes, 'arrays.bin': plain.stored });
    for (const where of [dir, `${dir}/`, join(dir, 'manifest.json'), pathToFileURL(dir), pathToFileURL(dir).href]) {
      const s = await loadSidecar(where);
      assert.ok(s instanceof AmbientSidecar, String(where));
      assert.equal(s.findLeaf(-10, 0, 0), 3);
      assert.equal(s.findLeaf(10, 20, 0), 1);
      assert.equal(s.manifestSha256, sha256(plain.manifestBytes), 'the sha256 of manifest.json as read');
      assert.deepEqual(s.bytes, plain.raw);
    }
  });

  it('loads a zstd sidecar with parseSidecarAsync\'s options (verifySha256, zstdDecoder)', async () => {
    const dir = await folder('zstd', { 'manifest.json': zstd.manifestBytes, 'arrays.bin.zst': zstd.stored });
    const calls = [];
    const s = await loadSidecar(dir, {
      verifySha256: true,
      zstdDecoder: async (stored, byteLength) => {
        calls.push(byteLength);
        return fzstdDecoder(stored, byteLength);
      },
    });
    assert.deepEqual(calls, [zstd.raw.length]);
    assert.deepEqual(s.bytes, zstd.raw);
    assert.equal(s.manifest.buffer.compression, 'zstd');
  });

  it('refuses a missing folder or manifest.json (code manifest), naming the file', async () => {
    const missing = join(root, 'nowhere');
    await refused(loadSidecar(missing), 'manifest', join(missing, 'manifest.json'),
      /^AmbientSidecar: \/.*\/nowhere\/manifest\.json: no such file: not a sidecar folder \(`leafcube build MAP\.bsp -o DIR` makes one\)$/);
    const dir = await folder('empty', {});
    await refused(loadSidecar(dir), 'manifest', join(dir, 'manifest.json'), /manifest\.json: no such file: not a sidecar folder/);
    await mkdir(join(root, 'dirmanifest', 'manifest.json'), { recursive: true });
    await refused(loadSidecar(join(root, 'dirmanifest')), 'manifest', join(root, 'dirmanifest', 'manifest.json'),
      /manifest\.json: (not a regular file|is a folder, not a file)$/);
  });

  it('refuses a manifest.json over the cap before reading it', async () => {
    const big = new Uint8Array(MAX_MANIFEST_BYTES + 1).fill(0x20);
    const dir = await folder('big', { 'manifest.json': big, 'arrays.bin': plain.stored });
    await refused(loadSidecar(dir), 'manifest', join(dir, 'manifest.json'),
      new RegExp(`manifest\\.json is over ${MAX_MANIFEST_BYTES} bytes \\(${MAX_MANIFEST_BYTES + 1}\\)`));
  });

  it('checks the manifest before opening the buffer: a bad version or uri is refused with no buffer there', async () => {
    const v2 = clone(plain.manifest);
    v2.formatVersion = '2.0';
    const dirV2 = await folder('v2', { 'manifest.json': JSON.stringify(v2) });
    await refused(loadSidecar(dirV2), 'version', join(dirV2, 'manifest.json'),
      /^AmbientSidecar: .*\/v2\/manifest\.json: sidecar format version 2\.0 is not supported/);
    const evil = clone(plain.manifest);
    evil.buffer.uri = '../plain/arrays.bin';
    const dirEvil = await folder('evil', { 'manifest.json': JSON.stringify(evil) });
    await refused(loadSidecar(dirEvil), 'manifest', join(dirEvil, 'manifest.json'), /buffer\.uri "\.\.\/plain\/arrays\.bin"/);
    const dirJunk = await folder('junk', { 'manifest.json': 'not json' });
    await refused(loadSidecar(dirJunk), 'manifest', join(dirJunk, 'manifest.json'), /manifest/);
  });

  it('applies maxByteLength to the manifest, before the buffer is read', async () => {
    const dir = await folder('max', { 'manifest.json': plain.manifestBytes });
    await refused(loadSidecar(dir, { maxByteLength: 16 }), 'layout', join(dir, 'manifest.json'), /maxByteLength|16/);
  });

  it('refuses a missing buffer or one of another size (code buffer) before reading it', async () => {
    const dir = await folder('nobuffer', { 'manifest.json': plain.manifestBytes });
    await refused(loadSidecar(dir), 'buffer', join(dir, 'arrays.bin'), /\/nobuffer\/arrays\.bin: no such file \(the buffer file manifest\.json names\)$/);
    const short = await folder('short', { 'manifest.json': zstd.manifestBytes, 'arrays.bin.zst': zstd.stored.subarray(1) });
    await refused(loadSidecar(short), 'buffer', join(short, 'arrays.bin.zst'),
      new RegExp(`the stored buffer is ${zstd.stored.length - 1} bytes, the manifest declares storedByteLength ${zstd.stored.length}$`));
    const long = new Uint8Array(plain.stored.length + 1);
    long.set(plain.stored);
    const dirLong = await folder('long', { 'manifest.json': plain.manifestBytes, 'arrays.bin': long });
    await refused(loadSidecar(dirLong), 'buffer', join(dirLong, 'arrays.bin'), /is \d+ bytes, the manifest declares/);
  });

  it('passes the core\'s refusals of the buffer through with its path, once', async () => {
    const corrupt = plain.stored.slice();
    corrupt[plain.manifest.arrays.sampleColors.byteOffset] ^= 1;
    const dir = await folder('corrupt', { 'manifest.json': plain.manifestBytes, 'arrays.bin': corrupt });
    await refused(loadSidecar(dir, { verifySha256: true }), 'sha256', join(dir, 'arrays.bin'),
      /^AmbientSidecar: .*\/corrupt\/arrays\.bin: buffer\.storedSha256 mismatch/);
    assert.ok(await loadSidecar(dir), 'without verifySha256 the flipped colour byte is not looked at');
    const badTree = clone(TREE);
    badTree.nodes[0][2] = 7;
    const bad = await buildSidecar(badTree);
    const dirBad = await folder('badindex', { 'manifest.json': bad.manifestBytes, 'arrays.bin': bad.stored });
    await refused(loadSidecar(dirBad), 'index', join(dirBad, 'arrays.bin'), /node 0 child 1 is node 7, outside \[0, 3\)$/);
  });

  it('follows a symlinked folder, and refuses bad arguments with code option before touching the disk', async () => {
    const dir = await folder('linked-target', { 'manifest.json': plain.manifestBytes, 'arrays.bin': plain.stored });
    await symlink(dir, join(root, 'linked'));
    assert.equal((await loadSidecar(join(root, 'linked'))).findLeaf(-10, 0, 0), 3);
    for (const bad of [undefined, '', 42, null]) {
      await refused(loadSidecar(/** @type {any} */ (bad)), 'option', null, /the sidecar folder must be a path or a file: URL/);
    }
    await refused(loadSidecar(dir, /** @type {any} */ ('fast')), 'option', null, /options must be an object/);
    await refused(loadSidecar(dir, { zstdDecoder: /** @type {any} */ ('fzstd') }), 'option', null, /zstdDecoder/);
    await refused(loadSidecar('http://example.invalid/x/'), 'option', null,
      /^AmbientSidecar: http:\/\/example\.invalid\/x\/ is a URL: loadSidecar reads a folder on disk/);
  });
});
