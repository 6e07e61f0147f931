#!/usr/bin/env node
/**
 * A tiny static file server for the viewer and the browser tests, on 127.0.0.1 only.
 *
 * Serves the client folder (its pages, `src/`, `index.js` and `node_modules/`) at `/`, and each mounted folder
 * (a sidecar) at its prefix, e.g. `/sidecar/` -> `build/view/leafcube_sample/`. GET and HEAD only; paths are
 * resolved inside their root (no `..`, no symlink escapes checked beyond `realpath`); no directory listings.
 *
 *     node client/viewer/server.mjs --sidecar DIR [--world FILE.glb] [--port 8000] [--page /viewer/] [--port-hint TEXT]
 *
 * `--world` (the map's `leafcube preview`, beside the sidecar) is served from its folder at `/world/` and the page
 * opened with `?world=/world/NAME.glb`, which the viewer draws around the samples.
 *
 * A port already in use ends it with one line naming the port and another to pick (a free one of the next 20): "e.g.
 * --port 8001", or `--port-hint` with {port} replaced (`make view` passes "make view PORT={port}"); exit 1.
 *
 * @module leafcube-client/viewer/server
 */

import { createReadStream, promises as fs } from 'node:fs';
import { createServer } from 'node:http';
import { createServer as createNetServer } from 'node:net';
import { basename, dirname, extname, join, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';

const PREFIX = 'leafcube server: ';
/** The client folder (this file's parent's parent). */
export const CLIENT_ROOT = resolve(dirname(fileURLToPath(import.meta.url)), '..');

const TYPES = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8',
  '.cjs': 'text/javascript; charset=utf-8',
  '.json': 'application/json; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.map': 'application/json; charset=utf-8',
  '.png': 'image/png',
  '.wasm': 'application/wasm',
  '.glb': 'model/gltf-binary',
};

/**
 * @param {string} root
 * @param {string} rel a decoded URL path below the mount
 * @returns {Promise<string | null>} the file, or null when it is outside root or not a file
 */
async function resolveInside(root, rel) {
  const full = resolve(root, `.${sep}${rel}`);
  if (full !== root && !full.startsWith(root + sep)) return null;
  try {
    const real = await fs.realpath(full);
    const realRoot = await fs.realpath(root);
    if (real !== realRoot && !real.startsWith(realRoot + sep)) return null;
    const stat = await fs.stat(real);
    if (stat.isDirectory()) {
      const index = join(real, 'index.html');
      return (await fs.stat(index).catch(() => null))?.isFile() ? index : null;
    }
    return stat.isFile() ? real : null;
  } catch {
    return null;
  }
}

/**
 * Starts the server.
 * @param {{ port?: number, root?: string, mounts?: Record<string, string>, log?: boolean, index?: string }} [options]
 *   `port` 0 (default) picks a free one; `root` defaults to the client folder; `mounts` maps URL prefixes
 *   ("/sidecar/") to folders; `index`, when given, is where "/" redirects (e.g. "/viewer/")
 * @returns {Promise<{ server: import('node:http').Server, url: string, close: () => Promise<void> }>}
 *   `url` is "http://127.0.0.1:PORT/"
 */
export async function startServer(options = {}) {
  const root = resolve(options.root ?? CLIENT_ROOT);
  const mounts = Object.entries(options.mounts ?? {}).map(([prefix, dir]) => {
    if (!prefix.startsWith('/') || !prefix.endsWith('/')) throw new Error(`${PREFIX}mount ${prefix} must be /name/`);
    return /** @type {const} */ ([prefix, resolve(dir)]);
  });
  mounts.sort((a, b) => b[0].length - a[0].length);
  const server = createServer(async (req, res) => {
    try {
      if (req.method !== 'GET' && req.method !== 'HEAD') {
        res.writeHead(405, { allow: 'GET, HEAD' }).end();
        return;
      }
      const path = decodeURIComponent(new URL(req.url ?? '/', 'http://127.0.0.1').pathname);
      if (path.includes('\0')) {
        res.writeHead(400).end();
        return;
      }
      if (path === '/' && options.index) {
        res.writeHead(302, { location: options.index }).end();
        return;
      }
      let base = root;
      let rel = path;
      for (const [prefix, dir] of mounts) {
        if (path.startsWith(prefix)) {
          base = dir;
          rel = path.slice(prefix.length);
          break;
        }
      }
      const file = await resolveInside(base, rel);
      if (file === null) {
        res.writeHead(404, { 'content-type': 'text/plain' }).end(`not found: ${path}\n`);
        return;
      }
      const stat = await fs.stat(file);
      res.writeHead(200, {
        'content-type': TYPES[/** @type {keyof TYPES} */ (extname(file).toLowerCase())] ?? 'application/octet-stream',
        'content-length': stat.size,
        'cache-control': 'no-store',
      });
      if (req.method === 'HEAD') res.end();
      else createReadStream(file).pipe(res);
    } catch (e) {
      if (!res.headersSent) res.writeHead(500, { 'content-type': 'text/plain' });
      res.end(`${PREFIX}${e instanceof Error ? e.message : e}\n`);
    }
  });
  await new Promise((ok, fail) => {
    server.once('error', fail);
    server.listen(options.port ?? 0, '127.0.0.1', () => ok(undefined));
  });
  const address = /** @type {import('node:net').AddressInfo} */ (server.address());
  const url = `http://127.0.0.1:${address.port}/`;
  return {
    server,
    url,
    close: () => new Promise((ok) => {
      server.closeAllConnections?.();
      server.close(() => ok(undefined));
    }),
  };
}

/**
 * Whether `port` on 127.0.0.1 can be listened on now.
 * @param {number} port
 * @returns {Promise<boolean>}
 */
function isFree(port) {
  return new Promise((done) => {
    const probe = createNetServer();
    probe.once('error', () => done(false));
    probe.listen(port, '127.0.0.1', () => probe.close(() => done(true)));
  });
}

/**
 * The one line to say when the server could not listen on `port`, or null for another error: the port in use (or
 * not allowed) and the command with another one, a free one when one of the next 20 is.
 * @param {unknown} error what listen() failed with
 * @param {number} port
 * @param {string} hint the command to suggest, "{port}" standing for the port (e.g. "make view PORT={port}")
 * @returns {Promise<string | null>}
 */
async function listenError(error, port, hint) {
  const code = /** @type {{ code?: unknown }} */ (error)?.code;
  if (code !== 'EADDRINUSE' && code !== 'EACCES') return null;
  let other = port < 1024 ? 8000 : port + 1;
  for (let p = other; p < Math.min(other + 20, 65536); p++) {
    if (await isFree(p)) {
      other = p;
      break;
    }
  }
  const what = code === 'EADDRINUSE' ? 'is already in use' : 'is not allowed to this user';
  return `${PREFIX}port ${port} on 127.0.0.1 ${what}: pick another, e.g. ${hint.replaceAll('{port}', String(other))}`;
}

/**
 * @param {string[]} argv
 */
async function main(argv) {
  /** @type {Record<string, string>} */
  const args = { port: '8000', page: '/viewer/' };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--help' || a === '-h') {
      console.log('usage: server.mjs --sidecar DIR [--world FILE.glb] [--port 8000] [--page /viewer/] ' +
        '[--port-hint "make view PORT={port}"]');
      return;
    }
    if (!a.startsWith('--') || i + 1 >= argv.length) throw new Error(`${PREFIX}bad argument ${a}`);
    args[a.slice(2)] = argv[++i];
  }
  /** @type {Record<string, string>} */
  const mounts = args.sidecar ? { '/sidecar/': args.sidecar } : {};
  if (args.sidecar) {
    await fs.stat(join(args.sidecar, 'manifest.json')).catch(() => {
      throw new Error(`${PREFIX}${args.sidecar} has no manifest.json`);
    });
  }
  if (args.world) {
    if (!(await fs.stat(args.world).catch(() => null))?.isFile()) throw new Error(`${PREFIX}--world ${args.world}: no such file`);
    mounts['/world/'] = dirname(resolve(args.world));
    const page = new URL(args.page, 'http://127.0.0.1/');
    page.searchParams.set('world', `/world/${encodeURIComponent(basename(args.world))}`);
    args.page = `${page.pathname}${page.search}`;
  }
  const port = Number(args.port);
  if (!/^\d+$/.test(args.port) || port > 65535) {
    throw new Error(`${PREFIX}port ${args.port} is not a port number (0 to 65535; 0 picks a free one)`);
  }
  let started;
  try {
    started = await startServer({ port, mounts, index: args.page });
  } catch (e) {
    // The port in use is one line saying so and how to pick another (--port-hint: the command that runs this).
    throw new Error((await listenError(e, port, args['port-hint'] ?? '--port {port}')) ??
      `${PREFIX}cannot listen on 127.0.0.1:${port}: ${e instanceof Error ? e.message : e}`);
  }
  const { url } = started;
  const page = new URL(args.page, url).href; // the viewer loads /sidecar/ by default
  console.log(`leafcube viewer: ${page}  (Ctrl-C to stop)`);
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  main(process.argv.slice(2)).catch((e) => {
    console.error(e instanceof Error ? e.message : e);
    process.exit(1);
  });
}
