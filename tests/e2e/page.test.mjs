// End-to-end tests of the built page (dist/, from `trunk build --release`) in Debian's headless
// Chromium, driven by playwright-core. The page is served from a sub-path by a tiny static server on
// 127.0.0.1, which also checks that the page uses relative URLs only.
//
// Run: `make test` (all tests), or after a build: `cd tests/e2e && node --test`.
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { access, mkdir, mkdtemp, rm } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { serveStatic } from './server.mjs';

const HERE = dirname(fileURLToPath(import.meta.url));
const DIST = process.env.FLEXGRASP_DIST ?? join(HERE, '..', '..', 'dist');
const ARTIFACTS = join(HERE, 'artifacts');
const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';
// Served below a sub-path: the page must work wherever dist/ is copied to.
const PREFIX = '/some/sub/path/';
const READY_TIMEOUT_MS = 60_000;

// docs: shared/TOOLCHAIN.md. Playwright adds --headless itself (headless: true) and the
// --user-data-dir (a fresh temporary profile, launchPersistentContext below).
const CHROMIUM_ARGS = [
  '--no-sandbox',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
  // One flag set for WebGL2 and WebGPU on a canvas without a GPU (the coming wgpu renderer).
  '--enable-unsafe-webgpu',
  '--enable-features=Vulkan',
  '--use-vulkan=swiftshader',
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
];

let server;
let profile;
let context;
let page;
let readyError;
const consoleErrors = [];
const pageErrors = [];
const requestUrls = [];
const blocked = [];
const wasmResponses = [];

function isLocal(url) {
  const { protocol, hostname } = new URL(url);
  return protocol === 'data:' || protocol === 'blob:' || hostname === '127.0.0.1';
}

before(async () => {
  await access(join(DIST, 'index.html')).catch(() => {
    throw new Error(`${DIST}/index.html is missing: build the page first (trunk build --release)`);
  });
  server = await serveStatic(DIST, PREFIX);
  profile = await mkdtemp(join(tmpdir(), 'flexgrasp-e2e-profile-'));
  context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: CHROMIUM_ARGS,
    viewport: { width: 1280, height: 800 },
  });
  // Nothing may leave the machine: anything not on 127.0.0.1 is recorded and aborted.
  await context.route(
    () => true,
    (route) => {
      const url = route.request().url();
      if (isLocal(url)) return route.continue();
      blocked.push(url);
      return route.abort('blockedbyclient');
    },
  );
  page = context.pages()[0] ?? (await context.newPage());
  page.on('console', (message) => {
    if (message.type() === 'error') consoleErrors.push(message.text());
  });
  page.on('pageerror', (error) => pageErrors.push(String(error)));
  page.on('request', (request) => requestUrls.push(request.url()));
  page.on('response', (response) => {
    if (new URL(response.url()).pathname.endsWith('.wasm')) wasmResponses.push(response);
  });

  await page.goto(server.url, { waitUntil: 'load' });
  try {
    // Ready, or failed visibly: either way the page has settled.
    await page.waitForFunction(
      () =>
        window.flexgrasp !== undefined || document.querySelector('#error:not([hidden])') !== null,
      null,
      { timeout: READY_TIMEOUT_MS },
    );
  } catch (error) {
    readyError = error;
  }
  await mkdir(ARTIFACTS, { recursive: true });
  await page.screenshot({ path: join(ARTIFACTS, 'page.png'), fullPage: true });
});

after(async () => {
  await context?.close();
  await server?.close();
  if (profile) await rm(profile, { recursive: true, force: true });
});

async function pageProblems() {
  const alert = await page
    .locator('[role="alert"]')
    .textContent()
    .catch(() => null);
  return JSON.stringify({ alert, consoleErrors, pageErrors, readyError: readyError?.message });
}

test('the page loads the wasm module', async () => {
  assert.equal(wasmResponses.length, 1, `one .wasm response expected: ${requestUrls.join(' ')}`);
  const [wasm] = wasmResponses;
  assert.equal(wasm.status(), 200);
  assert.equal(wasm.headers()['content-type'], 'application/wasm');
  assert.ok(
    (await wasm.body()).subarray(0, 4).equals(Buffer.from([0, 0x61, 0x73, 0x6d])),
    'the .wasm response is a WebAssembly module',
  );
  assert.equal(
    await page.evaluate(() => typeof window.flexgrasp),
    'object',
    `window.flexgrasp is set once the module started: ${await pageProblems()}`,
  );
});

test('the page shows that it is ready', async () => {
  const status = page.getByRole('status');
  assert.ok(await status.isVisible(), 'the status line is visible');
  const text = (await status.textContent()).trim();
  assert.match(
    text,
    /^Ready — Cube: [1-9]\d* faces, \d+ forbidden$/,
    `status text: ${await pageProblems()}`,
  );
  assert.equal(await page.locator('[role="alert"]').isVisible(), false, 'no error is shown');
  assert.ok(await page.locator('canvas#viewport').isVisible(), 'the 3D view placeholder is shown');
});

test('window.flexgrasp.state() reports the parsed built-in cube', async () => {
  const { state, plain } = await page.evaluate(() => {
    const state = window.flexgrasp.state();
    return { state, plain: Object.getPrototypeOf(state) === Object.prototype };
  });
  assert.ok(plain, 'state() returns a plain object');
  assert.deepEqual(Object.keys(state).sort(), ['faces', 'forbidden_faces', 'object_name', 'ready']);
  assert.equal(state.ready, true);
  assert.equal(state.object_name, 'Cube');
  assert.ok(Number.isInteger(state.faces) && state.faces > 0, `faces: ${state.faces}`);
  assert.ok(
    Number.isInteger(state.forbidden_faces) &&
      state.forbidden_faces >= 0 &&
      state.forbidden_faces <= state.faces,
    `forbidden_faces: ${state.forbidden_faces}`,
  );
  const text = (await page.getByRole('status').textContent()).trim();
  assert.equal(text, `Ready — Cube: ${state.faces} faces, ${state.forbidden_faces} forbidden`);
});

test('the browser offers WebGL2 and a WebGPU adapter to the page', async () => {
  const gpu = await page.evaluate(async () => {
    const canvas = document.createElement('canvas');
    const webgl2 = canvas.getContext('webgl2') !== null;
    let adapter = false;
    if (navigator.gpu) {
      const timeout = new Promise((resolve) => setTimeout(() => resolve(null), 10_000));
      adapter = (await Promise.race([navigator.gpu.requestAdapter(), timeout])) !== null;
    }
    return { webgl2, webgpu: Boolean(navigator.gpu), adapter };
  });
  assert.deepEqual(gpu, { webgl2: true, webgpu: true, adapter: true });
});

test('all requests stay on 127.0.0.1 and below the page path (relative URLs)', () => {
  assert.deepEqual(blocked, [], 'requests to other hosts');
  assert.deepEqual(
    requestUrls.filter((url) => !isLocal(url)),
    [],
  );
  assert.ok(server.requests.length >= 3, `requests: ${server.requests.join(' ')}`);
  assert.deepEqual(
    server.requests.filter((path) => !path.startsWith(PREFIX)),
    [],
    'paths outside the page folder',
  );
});

test('no console errors and no page errors', () => {
  assert.deepEqual(pageErrors, [], 'page errors');
  assert.deepEqual(consoleErrors, [], 'console errors');
});
