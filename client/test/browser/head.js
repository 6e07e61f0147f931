/**
 * The one head of the browser test pages (index, shaders, webgpu, bench .html): each page is its title and
 * `<script src="./head.js" data-page="./x.page.js"></script>`. This classic script runs while the head is parsed,
 * before any module loads, so the import map it inserts governs every module of the page; then it adds the page
 * module (deferred: it runs once the document is parsed, as a module script at the end of <body> did).
 *
 * The import map names every bare specifier any page uses (the WebGL pages never import the WebGPU ones, so those
 * entries load nothing there). client/viewer/index.html keeps its own copy: the viewer must not depend on tests.
 */
(() => {
  const IMPORTS = {
    three: '/node_modules/three/build/three.module.js',
    'three/addons/': '/node_modules/three/examples/jsm/',
    'three/webgpu': '/node_modules/three/build/three.webgpu.js',
    'three/tsl': '/node_modules/three/build/three.tsl.js',
    fzstd: '/node_modules/fzstd/esm/index.mjs',
    '@msgpack/msgpack': '/node_modules/@msgpack/msgpack/dist.esm/index.mjs',
    'leafcube-client': '/index.js',
    'leafcube-client/webgpu': '/src/webgpu/index.js',
  };
  const self = document.currentScript;
  const page = self?.dataset.page;
  if (!page) throw new Error('head.js: the script element needs data-page="./x.page.js"');
  /** @param {'link' | 'style' | 'script'} tag @param {Record<string, string>} props */
  const add = (tag, props) => document.head.appendChild(Object.assign(document.createElement(tag), props));
  add('link', { rel: 'icon', href: 'data:,' }); // no /favicon.ico request (a 404 fails the tests)
  add('style', { textContent: 'html, body { margin: 0; background: #000; } canvas { display: block; }' });
  add('script', { type: 'importmap', textContent: JSON.stringify({ imports: IMPORTS }) });
  add('script', { type: 'module', src: page });
})();
