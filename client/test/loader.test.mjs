import assert from 'node:assert/strict';
import { createServer } from 'node:http';
import { after, before, describe, it } from 'node:test';

import { Loader, LoadingManager } from 'three';

import { AmbientSidecar, SidecarError, fzstdDecoder, isSidecarLayout } from '../src/core.js';
import { AmbientSidecarLoader } from '../src/loader.js';
import * as all from '../index.js';
import { TREE, buildSidecar, clone, sha256 } from './fixture.mjs';

const plain = await buildSidecar();
const zstd = await buildSidecar(TREE, { compression: 'zstd' });
const v2 = clone(plain.manifest);
v2.formatVersion = '2.0';
const evil = clone(plain.manifest);
evil.buffer.uri = '../plain/arrays.bin';
const corrupt = plain.stored.slice();
corrupt[plain.manifest.arrays.sampleColors.byteOffset] ^= 1;
const badTree = clone(TREE);
badTree.nodes[0][2] = 7;
const badIndex = await buildSidecar(badTree);

// three's FileLoader reports progress with the browser's ProgressEvent, which Node lacks: a minimal stand-in.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    this.lengthComputable = init.lengthComputable ?? false;
    this.loaded = init.loaded ?? 0;
    this.total = init.total ?? 0;
  }
};

/** @type {Record<string, Uint8Array | string>} */
const FILES = {
  '/plain/manifest.json': plain.manifestBytes,
  '/plain/arrays.bin': plain.stored,
  '/zstd/manifest.json': zstd.manifestBytes,
  '/zstd/arrays.bin.zst': zstd.stored,
  '/v2/manifest.json': JSON.stringify(v2),
  '/v2/arrays.bin': plain.stored,
  '/evil/manifest.json': JSON.stringify(evil),
  '/nobuffer/manifest.json': plain.manifestBytes,
  '/corrupt/manifest.json': plain.manifestBytes,
  '/corrupt/arrays.bin': corrupt,
  '/short/manifest.json': zstd.manifestBytes,
  '/short/arrays.bin.zst': zstd.stored.subarray(0, zstd.stored.length - 1),
  '/badindex/manifest.json': badIndex.manifestBytes,
  '/badindex/arrays.bin': badIndex.stored,
};

let server;
let base;
const requests = [];

before(async () => {
  server = createServer((req, res) => {
    const path = new URL(req.url, 'http://x').pathname;
    requests.push(path);
    const body = FILES[path];
    if (body === undefined) {
      res.writeHead(404).end('not found');
      return;
    }
    res.writeHead(200, { 'content-type': 'application/octet-stream' }).end(body);
  });
  await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
  base = `http://127.0.0.1:${server.address().port}`;
});

after(() => new Promise((resolve) => server.close(resolve)));

/** A LoadingManager that records its callbacks. */
function trackingManager() {
  const events = [];
  const manager = new LoadingManager(
    () => events.push('load'),
    undefined,
    (url) => events.push(`error ${url}`),
  );
  manager.onStart = (url) => events.push(`start ${url}`);
  return { manager, events };
}

describe('AmbientSidecarLoader', () => {
  it('is a three.js Loader exported from the package entry', () => {
    assert.ok(new AmbientSidecarLoader() instanceof Loader);
    assert.equal(all.AmbientSidecarLoader, AmbientSidecarLoader);
    assert.equal(typeof all.parseSidecar, 'function');
    assert.equal(typeof all.LookupRecorder, 'function');
    assert.equal(typeof all.cubeToThreeFaceOrder, 'function');
  });

  it('parses manifest text and an ArrayBuffer', async () => {
    const loader = new AmbientSidecarLoader();
    const s = await loader.parse(plain.manifestText, plain.stored.buffer);
    assert.ok(s instanceof AmbientSidecar);
    assert.equal(s.findLeaf(-10, 0, 0), 3);
    assert.equal(s.manifestSha256, sha256(plain.manifestBytes));
    const z = await loader.setVerifySha256(true).parse(zstd.manifestBytes, zstd.stored);
    assert.equal(z.counts.samples, 3);
  });

  it('rejects with the SidecarError from parse, its message prefixed once', async () => {
    await assert.rejects(new AmbientSidecarLoader().parse(JSON.stringify(v2), plain.stored),
      (e) => e instanceof SidecarError && e.code === 'version' && e.url === null &&
        /^AmbientSidecar: sidecar format version 2\.0 is not supported/.test(e.message));
    await assert.rejects(new AmbientSidecarLoader().parse(plain.manifestText, 'bytes'),
      (e) => e instanceof SidecarError && e.code === 'buffer');
  });

  it('takes a zstd decoder, as KTX2Loader takes its transcoder', async () => {
    const calls = [];
    const decoder = async (stored, byteLength) => {
      calls.push(byteLength);
      return fzstdDecoder(stored, byteLength);
    };
    const loader = new AmbientSidecarLoader().setZstdDecoder(decoder).setVerifySha256(true);
    assert.equal(loader.zstdDecoder, decoder);
    const s = await loader.loadAsync(`${base}/zstd/`);
    assert.deepEqual(calls, [zstd.raw.length]);
    assert.deepEqual(s.bytes, zstd.raw);
    // A decoder that lies about the output is refused, with the buffer's URL.
    loader.setZstdDecoder((stored, byteLength) => new Uint8Array(byteLength + 16));
    await assert.rejects(loader.loadAsync(`${base}/zstd/`),
      (e) => e instanceof SidecarError && e.code === 'zstd' && e.url === `${base}/zstd/arrays.bin.zst` &&
        /^AmbientSidecar: http:.*\/zstd\/arrays\.bin\.zst: the zstd frame inflated to \d+ bytes, beyond/.test(e.message));
    assert.equal(loader.setZstdDecoder(null).zstdDecoder, null, 'null: back to the default');
    assert.ok(await loader.loadAsync(`${base}/zstd/`));
    for (const bad of ['fzstd', 42, {}]) {
      assert.throws(() => loader.setZstdDecoder(bad), (e) => e instanceof SidecarError && e.code === 'option');
    }
  });

  it('checks the manifest once: the buffer is parsed from the checked layout', async () => {
    const seen = [];
    class Recording extends AmbientSidecarLoader {
      parse(manifest, buffer) {
        seen.push(manifest);
        return super.parse(manifest, buffer);
      }
    }
    const s = await new Recording().loadAsync(`${base}/plain/`);
    assert.equal(seen.length, 1);
    assert.ok(isSidecarLayout(seen[0]), 'parse() got the layout parseLayout made, not the manifest bytes');
    assert.equal(s.layout, seen[0]);
    assert.equal(s.manifestSha256, sha256(plain.manifestBytes), 'still hashed from the exact bytes');
  });

  it('loads a sidecar directory over http, with and without a trailing slash', async () => {
    for (const url of [`${base}/plain/`, `${base}/plain`]) {
      const { manager, events } = trackingManager();
      const s = await new AmbientSidecarLoader(manager).loadAsync(url);
      assert.equal(s.findLeaf(10, 20, 0), 1);
      assert.equal(s.manifestSha256, sha256(plain.manifestBytes));
      assert.equal(events.at(-1), 'load');
      assert.ok(events.includes(`start ${base}/plain/manifest.json`));
    }
  });

  it('loads a zstd sidecar from its manifest URL, with setPath and progress', async () => {
    const progress = [];
    const loader = new AmbientSidecarLoader().setPath(`${base}/zstd/`).setVerifySha256(true);
    const s = await loader.loadAsync('manifest.json', (e) => progress.push(e.loaded));
    assert.equal(s.manifest.buffer.compression, 'zstd');
    assert.equal(s.findLeaf(-10, 0, 0), 3);
    assert.ok(progress.length >= 1);
  });

  it('reports a missing file, a bad version, a bad uri and a bad buffer through onError and the manager', async () => {
    // [url, message, code (null: not a SidecarError), the file the error names]
    const cases = [
      [`${base}/missing/`, /^AmbientSidecarLoader: could not load the manifest: .*\/missing\/manifest\.json.*404/, null],
      [`${base}/nobuffer/manifest.json`, /^AmbientSidecarLoader: could not load the buffer: .*\/nobuffer\/arrays\.bin.*404/, null],
      [`${base}/v2/`, /^AmbientSidecar: http:.*\/v2\/manifest\.json: sidecar format version 2\.0 is not supported/, 'version', '/v2/manifest.json'],
      [`${base}/evil/`, /^AmbientSidecar: http:.*\/evil\/manifest\.json: buffer\.uri "\.\.\/plain\/arrays\.bin" is not a plain file name/, 'manifest', '/evil/manifest.json'],
      [`${base}/corrupt/`, /^AmbientSidecar: http:.*\/corrupt\/arrays\.bin: buffer\.storedSha256 mismatch/, 'sha256', '/corrupt/arrays.bin'],
      [`${base}/short/`, /^AmbientSidecar: http:.*\/short\/arrays\.bin\.zst: the stored buffer is \d+ bytes, the manifest declares storedByteLength/, 'buffer', '/short/arrays.bin.zst'],
      [`${base}/badindex/`, /^AmbientSidecar: http:.*\/badindex\/arrays\.bin: node 0 child 1 is node 7, outside \[0, 3\)/, 'index', '/badindex/arrays.bin'],
    ];
    for (const [url, re, code, file] of cases) {
      const { manager, events } = trackingManager();
      const error = await new Promise((resolve) => {
        new AmbientSidecarLoader(manager).setVerifySha256(true).load(url, () => resolve(null), undefined, resolve);
      });
      assert.ok(error instanceof Error, url);
      assert.match(error.message, re);
      assert.ok(!/AmbientSidecar(Loader)?: .*AmbientSidecar/.test(error.message), `one prefix: ${error.message}`);
      if (code === null) {
        assert.ok(!(error instanceof SidecarError), url);
        assert.ok(error.cause instanceof Error, 'the network error is the cause');
      } else {
        assert.ok(error instanceof SidecarError, url);
        assert.equal(error.code, code);
        assert.equal(error.url, base + file);
        assert.ok(error.cause instanceof SidecarError && error.cause.url === null, 'the original error is the cause');
      }
      await new Promise((resolve) => setTimeout(resolve, 10));
      assert.ok(events.some((e) => e.startsWith('error ')), `${url}: manager.itemError was called`);
      assert.equal(events.at(-1), 'load', `${url}: the manager still finishes`);
    }
    assert.ok(!requests.includes('/v2/arrays.bin'), 'a refused manifest does not fetch its buffer');
  });

  it('refuses a file path or file: URL in Node at once with its own error, every time, pointing to loadSidecar', async () => {
    const before = requests.length;
    for (const url of ['build/view/itemtest/', '/tmp/sidecar', './maps/x/manifest.json', 'file:///tmp/sidecar/', 'C:\\maps\\x\\']) {
      for (let call = 0; call < 2; call++) { // the second call of the same URL settles too
        const { manager, events } = trackingManager();
        const errors = [];
        const loaded = [];
        const loader = new AmbientSidecarLoader(manager);
        loader.load(url, (s) => loaded.push(s), undefined, (e) => errors.push(e));
        assert.deepEqual(errors, [], 'reported asynchronously, as a fetch error would be');
        await new Promise((resolve) => setTimeout(resolve, 10));
        assert.equal(errors.length, 1, `${url}: onError once`);
        assert.deepEqual(loaded, []);
        const [error] = errors;
        assert.ok(!(error instanceof SidecarError) && error instanceof Error);
        assert.match(error.message, /^AmbientSidecarLoader: \S.* is not an http\(s\) URL, and in Node fetch reads nothing else .*: load a sidecar from disk with loadSidecar\(dir\) from 'leafcube-client\/node'$/);
        assert.ok(error.message.includes(url.endsWith('.json') ? url : 'manifest.json'), error.message);
        assert.ok(!/Failed to parse URL/.test(error.message));
        assert.ok(events.some((e) => e.startsWith('error ')), 'manager.itemError was called');
        assert.equal(events.at(-1), 'load', 'the manager still finishes');
        await assert.rejects(loader.loadAsync(url), (e) => e.message === error.message, 'loadAsync rejects as well');
      }
    }
    // setPath and the manager's URL modifier apply first: a path made an http URL loads.
    const manager = new LoadingManager();
    manager.setURLModifier((u) => u.replace(/^maps\//, `${base}/`));
    assert.ok(await new AmbientSidecarLoader(manager).loadAsync('maps/plain/'));
    assert.ok(await new AmbientSidecarLoader().setPath(`${base}/`).loadAsync('plain'));
    assert.equal(requests.length, before + 4, 'nothing was fetched for the refused URLs');
  });
});
