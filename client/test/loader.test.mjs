import assert from 'node:assert/strict';
import { createServer } from 'node:http';
import { after, before, describe, it } from 'node:test';

import { Loader, LoadingManager } from 'three';

import { AmbientSidecar } from '../src/core.js';
import { AmbientSidecarLoader } from '../src/loader.js';
import * as all from '../index.js';
import { TREE, buildSidecar, clone, sha256 } from './fixture.mjs';

const plain = await buildSidecar();
const zstd = await buildSidecar(TREE, { compression: 'zstd' });
const v2 = clone(plain.manifest);
v2.formatVersion = '2.0';
const evil = clone(plain.manifest);
evil.buffer.uri = '../plain/arrays.bin';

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

  it('rejects with an AmbientSidecarLoader error from parse', async () => {
    await assert.rejects(new AmbientSidecarLoader().parse(JSON.stringify(v2), plain.stored),
      /^Error: AmbientSidecarLoader: AmbientSidecar: sidecar format version 2\.0 is not supported/);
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

  it('reports a missing file, a bad version and a bad uri through onError and the manager', async () => {
    const cases = [
      [`${base}/missing/`, /^AmbientSidecarLoader: could not load the manifest: .*\/missing\/manifest\.json.*404/],
      [`${base}/nobuffer/manifest.json`, /^AmbientSidecarLoader: could not load the buffer: .*\/nobuffer\/arrays\.bin.*404/],
      [`${base}/v2/`, /^AmbientSidecarLoader: .*manifest\.json: AmbientSidecar: sidecar format version 2\.0/],
      [`${base}/evil/`, /^AmbientSidecarLoader: .*buffer\.uri "\.\.\/plain\/arrays\.bin" is not a plain file name/],
    ];
    for (const [url, re] of cases) {
      const { manager, events } = trackingManager();
      const error = await new Promise((resolve) => {
        new AmbientSidecarLoader(manager).load(url, () => resolve(null), undefined, resolve);
      });
      assert.ok(error instanceof Error, url);
      assert.match(error.message, re);
      await new Promise((resolve) => setTimeout(resolve, 10));
      assert.ok(events.some((e) => e.startsWith('error ')), `${url}: manager.itemError was called`);
      assert.equal(events.at(-1), 'load', `${url}: the manager still finishes`);
    }
    assert.ok(!requests.includes('/v2/arrays.bin'), 'a refused manifest does not fetch its buffer');
  });
});
