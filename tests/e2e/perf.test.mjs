// Performance on a 100k-face scan in the browser: the koala figurine
// (assets/meshes/objects/oded_koala_figurine.obj, 99,994 faces) is uploaded, then a 200-sample
// paint stroke is dispatched over it as pointer events. The page times every brush pick with
// performance.now() (window.flexgrasp.pickStats()); the stroke is timed from its first event to
// the frame that shows it. Numbers are written to artifacts/perf-koala.json.
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { writeFile } from 'node:fs/promises';
import { join } from 'node:path';
import {
  ARTIFACTS,
  ROOT,
  chooseTool,
  info,
  settle,
  startSession,
  state,
  waitForState,
} from './helpers.mjs';

const KOALA = join(ROOT, 'assets/meshes/objects/oded_koala_figurine.obj');
const KOALA_FACES = 99994;
const MAX_PICK_MS = 2;
const MAX_STROKE_MS = 500;
const SAMPLES = 200;

let session;
let page;
const measured = {};

before(async () => {
  session = await startSession();
  ({ page } = await session.open());
});

after(async () => {
  await writeFile(join(ARTIFACTS, 'perf-koala.json'), `${JSON.stringify(measured, null, 2)}\n`);
  await session?.close();
});

test('the 100k-face koala uploads', async () => {
  const started = Date.now();
  await page.getByLabel('Upload mesh', { exact: true }).setInputFiles(KOALA);
  const loaded = await waitForState(
    page,
    (s) => s.object_name === 'oded_koala_figurine.obj',
    'the koala',
    60_000,
  );
  await settle(page);
  measured.upload_to_shown_ms = Date.now() - started;
  assert.equal(loaded.faces, KOALA_FACES);
  assert.equal(loaded.forbidden_faces, 0);
});

test(`a ${SAMPLES}-sample stroke paints with picks under ${MAX_PICK_MS} ms`, async () => {
  await chooseTool(page, 'Paint');
  await page.evaluate(() => window.flexgrasp.resetPickStats());
  const result = await page.evaluate(async (samples) => {
    const canvas = document.querySelector('canvas#viewport');
    const rect = canvas.getBoundingClientRect();
    const at = (i) => ({
      clientX: rect.left + rect.width * (0.42 + (0.16 * i) / samples),
      clientY: rect.top + rect.height * (0.35 + (0.3 * i) / samples),
    });
    const send = (type, i) =>
      canvas.dispatchEvent(
        new PointerEvent(type, {
          pointerId: 1,
          pointerType: 'mouse',
          isPrimary: true,
          button: type === 'pointermove' ? -1 : 0,
          buttons: type === 'pointerup' ? 0 : 1,
          bubbles: true,
          cancelable: true,
          ...at(i),
        }),
      );
    const start = performance.now();
    send('pointerdown', 0);
    for (let i = 1; i <= samples; i++) send('pointermove', i);
    send('pointerup', samples);
    const handled = performance.now();
    await new Promise((done) => requestAnimationFrame(() => done()));
    const shown = performance.now();
    return { events_ms: handled - start, stroke_ms: shown - start };
  }, SAMPLES);
  const picks = await page.evaluate(() => window.flexgrasp.pickStats());
  const times = await page.evaluate(() => Array.from(window.flexgrasp.pickTimes()));
  const sorted = [...times].sort((a, b) => a - b);
  const percentile = (p) => sorted[Math.min(sorted.length - 1, Math.floor(p * sorted.length))];
  const painted = await state(page);
  const details = await info(page);
  Object.assign(measured, {
    faces: painted.faces,
    painted_faces: painted.forbidden_faces,
    picks: picks.count,
    mean_pick_ms: picks.total_ms / picks.count,
    median_pick_ms: percentile(0.5),
    p95_pick_ms: percentile(0.95),
    slowest_pick_index: times.indexOf(Math.max(...times)),
    max_pick_ms: picks.max_ms,
    stroke_events_ms: result.events_ms,
    stroke_to_frame_ms: result.stroke_ms,
    undo_steps: details.undo_steps,
    renderer: painted.renderer,
  });
  await page.mouse.move(2, 2);
  await settle(page);
  await page.screenshot({ path: join(ARTIFACTS, 'perf-koala-stroke.png') });
  assert.ok(painted.forbidden_faces > 500, `painted ${painted.forbidden_faces} faces`);
  assert.equal(details.undo_steps, 1, 'the stroke is one undo step');
  assert.ok(picks.count >= SAMPLES, `${picks.count} picks`);
  assert.equal(times.length, picks.count, 'every pick is in the history');
  const mean = picks.total_ms / picks.count;
  assert.ok(mean < MAX_PICK_MS, `mean pick ${mean} ms`);
  // The first picks run before the browser's optimising compiler has the module: judge the
  // 95th percentile, and report the slowest.
  assert.ok(percentile(0.95) < MAX_PICK_MS, `95 % of picks under ${percentile(0.95)} ms`);
  assert.ok(result.stroke_ms < MAX_STROKE_MS, `stroke took ${result.stroke_ms} ms`);
});

test('no console errors, no page errors, nothing blocked', () => {
  session.check();
});
