// Performance in the browser.
//
// Painting a 100k-face scan: the koala figurine
// (assets/meshes/objects/oded_koala_figurine.obj, 99,994 faces) is uploaded, then a 200-sample
// paint stroke is dispatched over it as pointer events. The page times every brush pick with
// performance.now() (window.flexgrasp.pickStats()); the stroke is timed from its first event to
// the frame that shows it. Numbers are written to artifacts/perf-koala.json.
//
// Planning and playback (issue 7's targets: a plan within 2x of the native CLI for the same scene
// and seed, no frame longer than 50 ms while the worker plans, playback at the display's rate):
// per scene the release CLI (`flexgrasp plan --scene ... --seed 0 --json`, FLEXGRASP_CLI or
// $CARGO_TARGET_DIR/release/flexgrasp) plans the same request as the page, the page plans it in
// its worker (the first plan of the page, then warm repeats) while a requestAnimationFrame loop
// and a long-task observer watch the main thread, and playback is counted frame by frame with the
// page's own main-thread timings (window.flexgrasp.timings()). Numbers are written to
// artifacts/perf-plan.json; only generous sanity bounds are asserted (the machine is shared).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { access, readFile, writeFile } from 'node:fs/promises';
import { loadavg } from 'node:os';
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

// --- planning and playback ---------------------------------------------------------------------

const CLI =
  process.env.FLEXGRASP_CLI ??
  join(process.env.CARGO_TARGET_DIR ?? join(ROOT, 'target'), 'release', 'flexgrasp');
const PLAN_SCENES = [
  { label: 'Simple', name: 'simple' },
  { label: 'Near wall', name: 'near_wall' },
  { label: 'In box', name: 'in_box' },
];
const NATIVE_RUNS = 7;
const WARM_RUNS = 6;
const planPerf = { load_average_before: loadavg(), scenes: {} };

const median = (values) => {
  const sorted = [...values].sort((a, b) => a - b);
  return sorted.length ? sorted[Math.floor(sorted.length / 2)] : null;
};

/** The native CLI's plan of `scene` (its first object to goal a, two-finger gripper, seed 0). */
async function nativePlan(scene) {
  const file = join(ROOT, 'assets', 'scenes', `${scene}.json`);
  const object = JSON.parse(await readFile(file, 'utf8')).objects[0].name;
  const args = ['plan', '--scene', file, '--object', object, '--goal', 'a', '--gripper', 'two-finger', '--seed', '0', '--json'];
  return JSON.parse(execFileSync(CLI, args, { encoding: 'utf8' }));
}

/**
 * Clicks Plan and watches the main thread until the plan arrived and two more frames were drawn:
 * requestAnimationFrame deltas, long tasks, and (with `orbit`) a camera turn every frame so that
 * the view redraws throughout. Returns the plan, the wall time and what the watch saw.
 */
async function watchedPlan(page, { orbit = false } = {}) {
  const watched = await page.evaluate(async (orbit) => {
    const long = [];
    const observer = new PerformanceObserver((list) => {
      for (const entry of list.getEntries()) long.push({ start: entry.startTime, ms: entry.duration });
    });
    observer.observe({ type: 'longtask' });
    const gaps = [];
    const started = performance.now();
    document.getElementById('plan').click();
    let arrived = null;
    await new Promise((done) => {
      let last = null;
      let after = 0;
      let yaw = 30;
      const loop = (t) => {
        if (last !== null) gaps.push({ at: t - started, ms: t - last });
        last = t;
        if (orbit) window.flexgrasp.lookAt(0.5, 0, 0.3, 2.2, (yaw += 2), 30);
        if (arrived === null && window.flexgrasp.state().status !== 'planning') arrived = t - started;
        if (arrived !== null && ++after > 2) return done();
        requestAnimationFrame(loop);
      };
      requestAnimationFrame(loop);
    });
    await new Promise((done) => setTimeout(done, 0));
    observer.disconnect();
    return { gaps, long: long.filter((e) => e.start >= started).map((e) => ({ ...e, start: e.start - started })), arrived };
  }, orbit);
  const s = await state(page);
  const whilePlanning = watched.gaps.filter((g) => g.at <= watched.arrived);
  const atArrival = watched.gaps.filter((g) => g.at > watched.arrived);
  return {
    plan: s.plan,
    click_to_result_ms: watched.arrived,
    frames: watched.gaps.length,
    longest_frame_ms_while_planning: Math.max(0, ...whilePlanning.map((g) => g.ms)),
    longest_frame_ms_at_arrival: Math.max(0, ...atArrival.map((g) => g.ms)),
    long_tasks_ms: watched.long.map((e) => Math.round(e.ms)),
  };
}

/**
 * One more plan under Chromium's tracing: the worker's planning task and the main thread's frames
 * (BeginMainFrame), each as wall time and as the thread's own CPU time. On a shared machine the
 * two differ by the time a thread waited for a core.
 */
async function tracedPlan(page) {
  await session.browser.startTracing(page, { categories: ['devtools.timeline', 'toplevel', 'blink', 'cc'] });
  await page.getByRole('button', { name: 'Plan', exact: true }).click();
  await waitForState(page, (s) => s.status !== 'planning', 'the traced plan');
  await page.waitForTimeout(300);
  const trace = JSON.parse((await session.browser.stopTracing()).toString('utf8'));
  await page.getByRole('button', { name: 'Pause', exact: true }).click();
  const events = trace.traceEvents ?? trace;
  const names = new Map();
  for (const e of events) {
    if (e.ph === 'M' && e.name === 'thread_name') names.set(`${e.pid}:${e.tid}`, e.args.name);
  }
  const complete = events.filter((e) => e.ph === 'X' && e.dur !== undefined);
  const onThread = (name) => complete.filter((e) => names.get(`${e.pid}:${e.tid}`) === name);
  const worker = onThread('DedicatedWorker thread')
    .filter((e) => e.name === 'ThreadControllerImpl::RunTask')
    .sort((a, b) => b.dur - a.dur)[0];
  const frames = onThread('CrRendererMain').filter((e) => e.name === 'ProxyMain::BeginMainFrame');
  const ms = (us) => (us ?? 0) / 1000;
  return {
    worker_plan_task: worker && { wall_ms: ms(worker.dur), cpu_ms: ms(worker.tdur) },
    main_thread_frames: frames.length,
    main_thread_frame_wall_ms_max: Math.max(0, ...frames.map((e) => ms(e.dur))),
    main_thread_frame_cpu_ms_max: Math.max(0, ...frames.map((e) => ms(e.tdur))),
    main_thread_frame_cpu_ms_median: median(frames.map((e) => ms(e.tdur))),
  };
}

/** Per-name medians and maxima of the page's timings. */
function summarise(timings) {
  return Object.fromEntries(
    Object.entries(timings).map(([name, span]) => [
      name,
      { count: span.count, median_ms: median(span.recent_ms), max_ms: span.max_ms, mean_ms: span.total_ms / span.count },
    ]),
  );
}

test('planning: the page against the native CLI for the same scene and seed, the main thread watched', async (t) => {
  const cli = await access(CLI).then(() => true, () => false);
  if (!cli) return t.skip(`no release CLI at ${CLI} (cargo build --release -p flexgrasp-cli)`);
  for (const scene of PLAN_SCENES) {
    const native = [];
    let reference;
    for (let run = 0; run < NATIVE_RUNS; run++) {
      reference = await nativePlan(scene.name);
      assert.equal(reference.success, true, `native ${scene.name}: ${reference.error}`);
      native.push(reference.timings_ms.total);
    }
    const { page } = await session.open();
    await page.getByLabel('Scene', { exact: true }).selectOption({ label: scene.label });
    await waitForState(page, (s) => s.scene === scene.name, 'the scene');
    await settle(page);
    // The page warms its worker up after the first frame: wait for that (as a user would read
    // the page first), and report when it was done.
    const warmUp = await page
      .waitForFunction(() => (window.flexgrasp.timings()['warm-up plan: done at']?.count ?? 0) >= 3, null, { timeout: 20_000 })
      .then(() => page.evaluate(() => window.flexgrasp.timings()))
      .catch(() => null);
    await page.evaluate(() => window.flexgrasp.resetTimings());
    const runs = [];
    for (let run = 0; run < 1 + WARM_RUNS; run++) {
      const result = await watchedPlan(page, { orbit: run >= 1 + WARM_RUNS / 2 });
      assert.equal(result.plan?.success, true, `page ${scene.name}: ${result.plan?.error}`);
      // The same request: the same grasp and the same number of candidates tried.
      assert.deepEqual(result.plan.grasp.faces, reference.grasp.faces, 'the same grasp as the CLI');
      runs.push(result);
      await page.getByRole('button', { name: 'Pause', exact: true }).click();
      await settle(page);
    }
    const traced = await tracedPlan(page);
    const page_total = runs.map((r) => r.plan.timings_ms.total);
    const warm = page_total.slice(1);
    const idle = runs.slice(1, 1 + WARM_RUNS / 2);
    const orbiting = runs.slice(1 + WARM_RUNS / 2);
    planPerf.scenes[scene.name] = {
      native_total_ms: native,
      native_median_ms: median(native),
      page_first_total_ms: page_total[0],
      page_warm_total_ms: warm,
      page_warm_median_ms: median(warm),
      ratio_first: page_total[0] / median(native),
      ratio_warm_median: median(warm) / median(native),
      click_to_result_ms: runs.map((r) => Math.round(r.click_to_result_ms)),
      longest_frame_ms_while_planning_view_idle: runs.slice(0, 1 + WARM_RUNS / 2).map((r) => Math.round(r.longest_frame_ms_while_planning)),
      longest_frame_ms_while_planning_view_orbiting: orbiting.map((r) => Math.round(r.longest_frame_ms_while_planning)),
      longest_frame_ms_at_plan_arrival: runs.map((r) => Math.round(r.longest_frame_ms_at_arrival)),
      long_tasks_ms: runs.map((r) => r.long_tasks_ms),
      frames_watched: runs.map((r) => r.frames),
      idle_runs: idle.length,
      warm_up: warmUp && {
        done_at_ms_since_load: warmUp['warm-up plan: done at']?.recent_ms,
        plan_totals_ms: warmUp['warm-up plan: total']?.recent_ms,
      },
      main_thread: summarise(await page.evaluate(() => window.flexgrasp.timings())),
      traced_plan: traced,
    };
    // Sanity only: the machine is shared, numbers are reported, not judged.
    assert.ok(median(warm) < 50 * median(native) + 200, `${scene.name}: warm page plans ${median(warm)} ms`);
  }
  session.check();
});

test('playback: frames per second and what a frame costs on the main thread', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await waitForState(page, (s) => s.scene === 'simple', 'the scene');
  await page.getByRole('button', { name: 'Plan', exact: true }).click();
  await waitForState(page, (s) => s.status === 'executing', 'the playback', 90_000);
  await page.getByRole('button', { name: 'Pause', exact: true }).click();
  await page.getByLabel('Time', { exact: true }).fill('0');
  await page.getByLabel('Speed', { exact: true }).selectOption('0.25');
  await page.evaluate(() => window.flexgrasp.resetTimings());
  const drawnBefore = await page.evaluate(() => window.flexgrasp.framesDrawn());
  await page.getByRole('button', { name: 'Play', exact: true }).click();
  const watched = await page.evaluate(async () => {
    const gaps = [];
    const started = performance.now();
    await new Promise((done) => {
      let last = null;
      const loop = (t) => {
        if (last !== null) gaps.push(t - last);
        last = t;
        if (t - started > 3000) return done();
        requestAnimationFrame(loop);
      };
      requestAnimationFrame(loop);
    });
    return { gaps, seconds: (performance.now() - started) / 1000 };
  });
  const drawn = (await page.evaluate(() => window.flexgrasp.framesDrawn())) - drawnBefore;
  const timings = summarise(await page.evaluate(() => window.flexgrasp.timings()));
  const fps = drawn / watched.seconds;
  planPerf.playback = {
    frames_drawn: drawn,
    seconds: watched.seconds,
    fps,
    animation_frames_per_second: watched.gaps.length / watched.seconds,
    frame_interval_median_ms: median(watched.gaps),
    frame_interval_max_ms: Math.max(...watched.gaps),
    main_thread: timings,
    renderer: (await state(page)).renderer,
    adapter: (await page.evaluate(() => window.flexgrasp.info())).display.adapter,
  };
  assert.ok(drawn > 5, `${drawn} frames in ${watched.seconds} s of playback`);
  session.check();
});

after(async () => {
  planPerf.load_average_after = loadavg();
  await writeFile(join(ARTIFACTS, 'perf-plan.json'), `${JSON.stringify(planPerf, null, 2)}\n`);
});
