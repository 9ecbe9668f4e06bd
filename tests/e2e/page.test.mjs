// End-to-end tests of the built page (dist/, from `trunk build --release`) in Debian's headless
// Chromium, driven by playwright-core: start-up, the test API, the renderer choice, the camera,
// resizing and high-DPI, redraw on demand, and the size and start-up time budgets. The page is
// served from a sub-path by a tiny static server on 127.0.0.1, which also checks that the page
// uses relative URLs only.
//
// Run: `make test` (all tests), or after a build: `cd tests/e2e && node --test`.
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { readdir, readFile, writeFile } from 'node:fs/promises';
import { join } from 'node:path';
import { gzipSync } from 'node:zlib';
import {
  ARTIFACTS,
  DIST,
  PREFIX,
  canvasBox,
  dragOnCanvas,
  info,
  isLocal,
  settle,
  startSession,
  state,
} from './helpers.mjs';

const BUILTIN_NAMES = ['Cube', 'Cylinder', 'Sphere', 'Bottle', 'Light bulb', 'Flashlight'];
const MAX_WASM_GZIP_BYTES = 2 * 1024 * 1024;
const MAX_FIRST_FRAME_MS = 3000;

let session;
let page;
let loadMs;
const measured = {};

before(async () => {
  session = await startSession();
  ({ page, loadMs } = await session.open());
  await settle(page);
  await page.screenshot({ path: join(ARTIFACTS, 'page.png'), fullPage: true });
});

after(async () => {
  await writeFile(join(ARTIFACTS, 'page-perf.json'), `${JSON.stringify(measured, null, 2)}\n`);
  await session?.close();
});

test('the page loads the wasm module', async () => {
  const wasm = session.problems.wasmResponses;
  assert.equal(wasm.length, 1, `one .wasm response expected: ${session.problems.requests.join(' ')}`);
  assert.equal(wasm[0].status(), 200);
  assert.equal(wasm[0].headers()['content-type'], 'application/wasm');
  assert.ok(
    (await wasm[0].body()).subarray(0, 4).equals(Buffer.from([0, 0x61, 0x73, 0x6d])),
    'the .wasm response is a WebAssembly module',
  );
  assert.equal(await page.evaluate(() => typeof window.flexgrasp), 'object');
});

test('the page shows that it is ready, with the renderer it chose', async () => {
  const status = page.getByRole('status');
  assert.ok(await status.isVisible(), 'the status line is visible');
  assert.match(
    (await status.textContent()).trim(),
    /^Ready — Cube: 48 faces, 0 forbidden\. Tool: Orbit\./,
  );
  assert.equal(await page.getByRole('alert').isVisible(), false, 'no error is shown');
  assert.ok(await page.locator('canvas#viewport').isVisible(), 'the 3D view is shown');
  // Automatic choice: this Chromium has WebGPU.
  assert.equal((await page.locator('#renderer').textContent()).trim(), 'WebGPU');
});

test('window.flexgrasp.state() is a plain object with the documented fields', async () => {
  const { value, plain } = await page.evaluate(() => {
    const value = window.flexgrasp.state();
    return { value, plain: Object.getPrototypeOf(value) === Object.prototype };
  });
  assert.ok(plain, 'state() returns a plain object');
  assert.deepEqual(value, {
    ready: true,
    renderer: 'webgpu',
    faces: 48,
    forbidden_faces: 0,
    object_name: 'Cube',
    tool: 'orbit',
    scene: 'simple',
    gripper: 'two_finger_adaptive',
    algorithm: 'analytical',
    goal: 'a',
    status: 'idle',
    plan: null,
    candidates_shown: 0,
  });
});

test('the Object list offers the built-in objects', async () => {
  const select = page.getByLabel('Object', { exact: true });
  const options = await select.locator('option').allTextContents();
  assert.deepEqual(options, BUILTIN_NAMES);
  for (const name of ['Upload mesh', 'Units', 'Brush size']) {
    assert.ok(await page.getByLabel(name, { exact: true }).isVisible(), `${name} control`);
  }
  for (const name of ['Orbit', 'Paint', 'Erase', 'Fill region', 'Undo', 'Redo', 'Clear paint']) {
    assert.ok(await page.getByRole('button', { name, exact: true }).isVisible(), `${name} button`);
  }
  assert.ok(await page.getByRole('button', { name: 'Download painted OBJ' }).count());
});

test(`the first frame is drawn within ${MAX_FIRST_FRAME_MS} ms`, async () => {
  const { display } = await info(page);
  measured.first_frame_ms = display.first_frame_ms;
  measured.load_to_ready_ms = loadMs;
  assert.ok(display.first_frame_ms > 0, JSON.stringify(display));
  assert.ok(
    display.first_frame_ms < MAX_FIRST_FRAME_MS,
    `first frame after ${display.first_frame_ms} ms`,
  );
});

test(`the wasm module is under ${MAX_WASM_GZIP_BYTES} bytes gzipped`, async () => {
  const files = (await readdir(DIST)).filter((name) => name.endsWith('.wasm'));
  assert.equal(files.length, 1, files.join(' '));
  const bytes = await readFile(join(DIST, files[0]));
  const gzipped = gzipSync(bytes, { level: 9 }).length;
  measured.wasm_bytes = bytes.length;
  measured.wasm_gzip_bytes = gzipped;
  assert.ok(gzipped < MAX_WASM_GZIP_BYTES, `${gzipped} bytes gzipped`);
});

test('the view redraws only when something changed', async () => {
  await settle(page);
  const idle = await page.evaluate(
    () =>
      new Promise((done) => {
        const before = window.flexgrasp.framesDrawn();
        setTimeout(() => done(window.flexgrasp.framesDrawn() - before), 600);
      }),
  );
  assert.equal(idle, 0, 'no frames while idle');
  const before = await page.evaluate(() => window.flexgrasp.framesDrawn());
  await dragOnCanvas(page, { x: 300, y: 300 }, { x: 380, y: 320 }, 8);
  await settle(page);
  const after = await page.evaluate(() => window.flexgrasp.framesDrawn());
  assert.ok(after > before, `frames ${before} → ${after} while orbiting`);
});

test('orbit, pan, zoom and double click move the camera like OrbitControls', async () => {
  const project = () => page.evaluate(() => window.flexgrasp.projectFace(0));
  await page.locator('canvas#viewport').dblclick({ position: { x: 20, y: 20 } });
  await settle(page);
  const framed = await project();
  // Left drag orbits.
  await dragOnCanvas(page, { x: 400, y: 300 }, { x: 500, y: 300 }, 10);
  const orbited = await project();
  assert.ok(Math.hypot(orbited.x - framed.x, orbited.y - framed.y) > 5, 'orbit moved the face');
  // Shift + drag pans: a face moves with the pointer.
  await page.keyboard.down('Shift');
  await dragOnCanvas(page, { x: 400, y: 300 }, { x: 450, y: 300 }, 5);
  await page.keyboard.up('Shift');
  const panned = await project();
  assert.ok(Math.abs(panned.x - orbited.x - 50) < 6, `pan: ${orbited.x} → ${panned.x}`);
  // Right drag pans too.
  const box = await canvasBox(page);
  await page.mouse.move(box.x + 400, box.y + 300);
  await page.mouse.down({ button: 'right' });
  await page.mouse.move(box.x + 400, box.y + 340, { steps: 4 });
  await page.mouse.up({ button: 'right' });
  const rightPanned = await project();
  assert.ok(Math.abs(rightPanned.y - panned.y - 40) < 6, `pan: ${panned.y} → ${rightPanned.y}`);
  // The wheel zooms out: the face moves towards the view's centre.
  const centre = { x: box.width / 2, y: box.height / 2 };
  const spread = (p) => Math.hypot(p.x - centre.x, p.y - centre.y);
  await page.mouse.wheel(0, 400);
  await settle(page);
  const zoomed = await project();
  assert.ok(spread(zoomed) < spread(rightPanned), 'zooming out brings the face to the centre');
  // A double click frames the object again: the camera looks at its centre from the framing
  // distance.
  const zoomedCamera = (await info(page)).camera;
  await page.locator('canvas#viewport').dblclick({ position: { x: 20, y: 20 } });
  await settle(page);
  const { camera, bounds_m: [min, max] } = await info(page);
  camera.target_m.forEach((c, i) => assert.ok(Math.abs(c - (min[i] + max[i]) / 2) < 1e-6));
  assert.ok(camera.distance_m < zoomedCamera.distance_m, 'zoomed back in');
  assert.equal(camera.yaw_rad, zoomedCamera.yaw_rad, 'the view direction stays');
  assert.equal((await state(page)).forbidden_faces, 0, 'orbiting paints nothing');
});

test('keys O, P, E and F choose the tool', async () => {
  await page.locator('canvas#viewport').focus();
  for (const [key, tool, label] of [
    ['p', 'paint', 'Paint'],
    ['e', 'erase', 'Erase'],
    ['f', 'fill', 'Fill region'],
    ['o', 'orbit', 'Orbit'],
  ]) {
    await page.keyboard.press(key);
    assert.equal((await state(page)).tool, tool);
    const pressed = await page
      .getByRole('button', { name: label, exact: true })
      .getAttribute('aria-pressed');
    assert.equal(pressed, 'true', `${label} is pressed`);
  }
});

test('the canvas follows the window size at the device pixel ratio', async () => {
  const { page: hidpi } = await session.open('', { width: 900, height: 700, deviceScaleFactor: 2 });
  const measure = () =>
    hidpi.evaluate(() => {
      const canvas = document.querySelector('canvas#viewport');
      return {
        width: canvas.width,
        height: canvas.height,
        css: [canvas.clientWidth, canvas.clientHeight],
        ratio: window.devicePixelRatio,
      };
    });
  await settle(hidpi);
  let size = await measure();
  assert.equal(size.ratio, 2);
  assert.equal(size.width, Math.round(size.css[0] * 2), JSON.stringify(size));
  assert.equal(size.height, Math.round(size.css[1] * 2), JSON.stringify(size));
  await hidpi.setViewportSize({ width: 1100, height: 600 });
  await hidpi.waitForFunction(() => {
    const canvas = document.querySelector('canvas#viewport');
    return canvas.width === Math.round(canvas.clientWidth * 2);
  });
  await settle(hidpi);
  size = await measure();
  assert.equal(size.height, Math.round(size.css[1] * 2), JSON.stringify(size));
  assert.deepEqual((await info(hidpi)).display.canvas_px, [size.width, size.height]);
  await hidpi.screenshot({ path: join(ARTIFACTS, 'page-hidpi.png') });
});

test('all requests stay on 127.0.0.1 and below the page path (relative URLs)', () => {
  const { server } = session;
  assert.ok(server.requests.length >= 3, `requests: ${server.requests.join(' ')}`);
  assert.deepEqual(
    server.requests.filter((path) => !path.startsWith(PREFIX)),
    [],
    'paths outside the page folder',
  );
  assert.deepEqual(session.problems.requests.filter((url) => !isLocal(url)), []);
});

test('no console errors, no page errors, nothing blocked', () => {
  session.check();
});
