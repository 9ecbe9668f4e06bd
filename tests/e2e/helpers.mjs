// Shared helpers of the end-to-end tests: serving dist/, launching Debian's headless Chromium with
// the flags that make WebGPU and WebGL2 render without a GPU, blocking every request that would
// leave 127.0.0.1, collecting console and page errors, waiting for the page, driving the view and
// reading screenshots.
import assert from 'node:assert/strict';
import { access, mkdir } from 'node:fs/promises';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { inflateSync } from 'node:zlib';
import { chromium } from 'playwright-core';
import { serveStatic } from './server.mjs';

export const HERE = dirname(fileURLToPath(import.meta.url));
export const ROOT = join(HERE, '..', '..');
export const DIST = process.env.FLEXGRASP_DIST ?? join(ROOT, 'dist');
export const ARTIFACTS = join(HERE, 'artifacts');
export const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';
// Served below a sub-path: the page must work wherever dist/ is copied to.
export const PREFIX = '/some/sub/path/';
export const READY_TIMEOUT_MS = 60_000;

// docs: shared/TOOLCHAIN.md. Playwright adds --headless and a fresh temporary profile itself.
export const CHROMIUM_ARGS = [
  '--no-sandbox',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
  // One flag set for WebGL2 and WebGPU on a canvas without a GPU.
  '--enable-unsafe-webgpu',
  '--enable-features=Vulkan',
  '--use-vulkan=swiftshader',
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
];

export function isLocal(url) {
  const { protocol, hostname } = new URL(url);
  return protocol === 'data:' || protocol === 'blob:' || hostname === '127.0.0.1';
}

/**
 * Serves dist/ and launches Chromium. Resolves to a session with `open(query, options)` (a new
 * page of its own context), `check()` (asserts no console/page errors and no foreign requests so
 * far) and `close()`.
 */
export async function startSession() {
  await access(join(DIST, 'index.html')).catch(() => {
    throw new Error(`${DIST}/index.html is missing: build the page first (trunk build --release)`);
  });
  await mkdir(ARTIFACTS, { recursive: true });
  const server = await serveStatic(DIST, PREFIX);
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: CHROMIUM_ARGS,
  });
  const problems = { consoleErrors: [], pageErrors: [], blocked: [], requests: [], wasmResponses: [] };
  const contexts = [];

  async function open(query = '', { width = 1280, height = 800, deviceScaleFactor = 1 } = {}) {
    const context = await browser.newContext({
      viewport: { width, height },
      deviceScaleFactor,
      acceptDownloads: true,
    });
    contexts.push(context);
    // Nothing may leave the machine: anything not on 127.0.0.1 is recorded and aborted.
    await context.route(
      () => true,
      (route) => {
        const url = route.request().url();
        if (isLocal(url)) return route.continue();
        problems.blocked.push(url);
        return route.abort('blockedbyclient');
      },
    );
    const page = await context.newPage();
    page.on('console', (message) => {
      if (message.type() === 'error') problems.consoleErrors.push(message.text());
    });
    page.on('pageerror', (error) => problems.pageErrors.push(String(error)));
    page.on('request', (request) => problems.requests.push(request.url()));
    page.on('response', (response) => {
      if (new URL(response.url()).pathname.endsWith('.wasm')) problems.wasmResponses.push(response);
    });
    const started = Date.now();
    await page.goto(server.url + query, { waitUntil: 'load' });
    await waitReady(page);
    return { page, context, loadMs: Date.now() - started };
  }

  function check() {
    assert.deepEqual(problems.pageErrors, [], 'page errors');
    assert.deepEqual(problems.consoleErrors, [], 'console errors');
    assert.deepEqual(problems.blocked, [], 'requests to other hosts');
    assert.deepEqual(
      problems.requests.filter((url) => !isLocal(url)),
      [],
      'requests leaving 127.0.0.1',
    );
  }

  async function close() {
    for (const context of contexts) await context.close().catch(() => {});
    await browser.close();
    await server.close();
  }

  return { server, browser, problems, open, check, close };
}

/** Waits until `window.flexgrasp.state().ready`, or throws with what the page shows. */
export async function waitReady(page, timeout = READY_TIMEOUT_MS) {
  try {
    await page.waitForFunction(() => window.flexgrasp?.state().ready === true, null, { timeout });
  } catch (error) {
    const alert = await page.locator('[role="alert"]').textContent().catch(() => null);
    const status = await page.locator('[role="status"]').textContent().catch(() => null);
    throw new Error(`the page did not get ready: status ${status}, alert ${alert}: ${error}`);
  }
}

export const state = (page) => page.evaluate(() => window.flexgrasp.state());
export const info = (page) => page.evaluate(() => window.flexgrasp.info());

/** Waits until the state satisfies `predicate` (run in Node on each polled state). */
export async function waitForState(page, predicate, what, timeout = 30_000) {
  const deadline = Date.now() + timeout;
  let last;
  while (Date.now() < deadline) {
    last = await state(page);
    if (predicate(last)) return last;
    await page.waitForTimeout(50);
  }
  throw new Error(`timed out waiting for ${what}; last state ${JSON.stringify(last)}`);
}

/** Resolves after the page drew the frames it had pending (two animation frames). */
export async function settle(page) {
  await page.evaluate(
    () => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(() => done()))),
  );
}

/** The canvas's box in page coordinates. */
export async function canvasBox(page) {
  const box = await page.locator('canvas#viewport').boundingBox();
  assert.ok(box, 'the canvas is laid out');
  return box;
}

/** Clicks a tool button by its exact accessible name. */
export async function chooseTool(page, name) {
  await page.getByRole('button', { name, exact: true }).click();
}

/** Drags the mouse from `from` to `to` (canvas CSS px) in `steps` moves. */
export async function dragOnCanvas(page, from, to, steps = 20, options = {}) {
  const box = await canvasBox(page);
  await page.mouse.move(box.x + from.x, box.y + from.y);
  await page.mouse.down(options);
  await page.mouse.move(box.x + to.x, box.y + to.y, { steps });
  await page.mouse.up(options);
}

/** Selects an object of the "Object" list by its visible name and waits until it is shown. */
export async function selectObject(page, name) {
  await page.getByLabel('Object', { exact: true }).selectOption({ label: name });
  await waitForState(page, (s) => s.object_name === name, `${name} to be shown`);
  await settle(page);
}

/** Counts pixels of an RGBA image (see decodePng) in a rectangle that satisfy `test([r,g,b])`. */
export function countPixels(image, test, rect = { x: 0, y: 0, width: image.width, height: image.height }) {
  let count = 0;
  const x1 = Math.min(image.width, rect.x + rect.width);
  const y1 = Math.min(image.height, rect.y + rect.height);
  for (let y = Math.max(0, rect.y); y < y1; y++) {
    for (let x = Math.max(0, rect.x); x < x1; x++) {
      const i = (y * image.width + x) * 4;
      if (test(image.pixels[i], image.pixels[i + 1], image.pixels[i + 2])) count++;
    }
  }
  return count;
}

export const isRed = (r, g, b) => r > 120 && g < 70 && b < 70 && r > 2.5 * Math.max(g, b);

/**
 * Decodes an 8-bit, non-interlaced RGB or RGBA PNG (what Chromium's screenshots are) into
 * `{ width, height, pixels }` with four bytes a pixel.
 */
export function decodePng(buffer) {
  assert.ok(buffer.subarray(0, 8).equals(Buffer.from([137, 80, 78, 71, 13, 10, 26, 10])), 'a PNG');
  let offset = 8;
  let width, height, colorType;
  const data = [];
  while (offset < buffer.length) {
    const length = buffer.readUInt32BE(offset);
    const type = buffer.toString('latin1', offset + 4, offset + 8);
    const body = buffer.subarray(offset + 8, offset + 8 + length);
    if (type === 'IHDR') {
      width = body.readUInt32BE(0);
      height = body.readUInt32BE(4);
      assert.equal(body[8], 8, '8-bit PNG');
      colorType = body[9];
      assert.ok(colorType === 2 || colorType === 6, `RGB or RGBA PNG, not type ${colorType}`);
      assert.equal(body[12], 0, 'not interlaced');
    } else if (type === 'IDAT') {
      data.push(body);
    } else if (type === 'IEND') {
      break;
    }
    offset += 12 + length;
  }
  const channels = colorType === 6 ? 4 : 3;
  const stride = width * channels;
  const raw = inflateSync(Buffer.concat(data));
  const pixels = Buffer.alloc(width * height * 4);
  let previous = Buffer.alloc(stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = Buffer.from(raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1)));
    for (let i = 0; i < stride; i++) {
      const left = i >= channels ? line[i - channels] : 0;
      const up = previous[i];
      const upLeft = i >= channels ? previous[i - channels] : 0;
      let predictor = 0;
      if (filter === 1) predictor = left;
      else if (filter === 2) predictor = up;
      else if (filter === 3) predictor = (left + up) >> 1;
      else if (filter === 4) {
        const p = left + up - upLeft;
        const pa = Math.abs(p - left);
        const pb = Math.abs(p - up);
        const pc = Math.abs(p - upLeft);
        predictor = pa <= pb && pa <= pc ? left : pb <= pc ? up : upLeft;
      }
      line[i] = (line[i] + predictor) & 0xff;
    }
    for (let x = 0; x < width; x++) {
      for (let c = 0; c < 4; c++) {
        pixels[(y * width + x) * 4 + c] = c < channels ? line[x * channels + c] : 255;
      }
    }
    previous = line;
  }
  return { width, height, pixels };
}
