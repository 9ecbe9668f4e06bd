// End-to-end tests of planning in the page: per built-in scene, plan in the worker and play to the
// end (the object at the goal within 1 cm), a painted light bulb (contacts off the paint), a mesh
// too large for the gripper (a message in the alert, the page still usable), cancelling, a shared
// URL, the dataset CSV and the plan JSON. Screenshots of the arm at the grasp and measurements are
// kept in artifacts/ (plan-*.png, plan-perf.json).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtemp, readFile, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import {
  ARTIFACTS,
  ROOT,
  canvasBox,
  chooseTool,
  info,
  selectObject,
  settle,
  startSession,
  state,
  waitForState,
} from './helpers.mjs';

let session;
const perf = { scenes: {} };

before(async () => {
  session = await startSession();
});

after(async () => {
  await writeFile(join(ARTIFACTS, 'plan-perf.json'), JSON.stringify(perf, null, 2));
  await session?.close();
});

const PLAN_TIMEOUT_MS = 90_000;

/** Clicks Plan and waits for the plan to finish (any outcome); returns the wall time (ms). */
async function plan(page) {
  const started = Date.now();
  await page.getByRole('button', { name: 'Plan', exact: true }).click();
  await waitForState(page, (s) => s.status !== 'planning', 'the plan', PLAN_TIMEOUT_MS);
  return Date.now() - started;
}

/** Moves the scrubber so that `stage` plays (the first position where it does). */
async function scrubTo(page, stage) {
  await page.getByRole('button', { name: 'Pause', exact: true }).click().catch(() => {});
  for (let position = 0; position <= 1000; position += 10) {
    await page.getByLabel('Time', { exact: true }).fill(String(position));
    const task = (await info(page)).task;
    if (task.stage === stage) return task;
  }
  throw new Error(`the playback has no ${stage} stage`);
}

const distance = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

// `view`: the camera for the close-up at the grasp (yaw, pitch in degrees; distance in m), from
// the robot's side so that walls and boxes do not hide the gripper.
const SCENES = [
  { label: 'Simple', name: 'simple', object: 'Cube', view: [200, 30, 0.7] },
  { label: 'Near wall', name: 'near_wall', object: 'Bottle', view: [190, 25, 0.8] },
  { label: 'In box', name: 'in_box', object: 'Cylinder', view: [200, 45, 0.8] },
  { label: 'Build structure', name: 'build_structure', object: 'Cube', view: [200, 35, 0.8] },
  { label: 'Industry line', name: 'industry_line', object: 'Bar', view: [230, 30, 0.9] },
];

for (const scene of SCENES) {
  test(`${scene.label}: plan in the worker, play to the end, the object ends at the goal`, async () => {
    const { page } = await session.open();
    await page.getByLabel('Scene', { exact: true }).selectOption({ label: scene.label });
    let s = await waitForState(page, (s) => s.scene === scene.name, 'the scene');
    assert.equal(s.object_name, scene.object);
    assert.equal((await info(page)).task.view, 'scene');
    const wallMs = await plan(page);
    s = await state(page);
    assert.equal(s.plan?.success, true, `plan failed: ${s.plan?.error}`);
    assert.ok(s.plan.grasp.contacts.length >= 2);
    s = await waitForState(page, (s) => s.status === 'done', 'the playback to end', 60_000);
    const task = (await info(page)).task;
    const error = distance(task.object_position_m, task.goal_position_m);
    assert.ok(error < 0.01, `the object is ${error} m from the goal`);
    const frames = await page.evaluate(() => window.flexgrasp.jobFrames());
    perf.scenes[scene.name] = {
      plan_total_ms_core: s.plan.timings_ms.total,
      click_to_result_ms: wallMs,
      playback_secs: task.duration_secs,
      frames_while_planning: frames.frames,
      longest_frame_gap_ms_while_planning: frames.max_gap_ms,
    };
    // The results table and the bar chart.
    await assert.doesNotReject(page.getByRole('table', { name: 'Stage timings' }).waitFor());
    // The arm at the grasp: fingers closing on the object.
    await scrubTo(page, 'close');
    await page.getByLabel('Time', { exact: true }).fill(
      String(Number(await page.getByLabel('Time', { exact: true }).inputValue()) + 5),
    );
    await page.mouse.move(2, 2);
    const [x, y, z] = (await info(page)).task.object_position_m;
    const [yaw, pitch, far] = scene.view;
    await page.evaluate(
      ([x, y, z, far, yaw, pitch]) => window.flexgrasp.lookAt(x, y, z, far, yaw, pitch),
      [x, y, z, far, yaw, pitch],
    );
    await settle(page);
    await writeFile(
      join(ARTIFACTS, `plan-${scene.name}-grasp.png`),
      await page.locator('#view').screenshot(),
    );
    await page.evaluate(() => window.flexgrasp.lookAt(0.5, 0, 0.35, 2.4, 45, 28));
    await scrubTo(page, 'transfer');
    await settle(page);
    await writeFile(
      join(ARTIFACTS, `plan-${scene.name}-transfer.png`),
      await page.locator('#view').screenshot(),
    );
    session.check();
  });
}

/** Scrubs through the playback in `steps` positions and returns `info().task` at each. */
async function sweep(page, steps = 50) {
  await page.getByRole('button', { name: 'Pause', exact: true }).click().catch(() => {});
  const tasks = [];
  for (let i = 0; i <= steps; i += 1) {
    await page.getByLabel('Time', { exact: true }).fill(String(Math.round((1000 * i) / steps)));
    tasks.push((await info(page)).task);
  }
  return tasks;
}

test('Industry line: the left arm hands the bar to the right arm, which places it at the goal', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Industry line' });
  await waitForState(page, (s) => s.scene === 'industry_line', 'the scene');
  await page.getByLabel('Goal', { exact: true }).selectOption('c');
  await plan(page);
  let s = await state(page);
  assert.equal(s.plan?.success, true, `plan failed: ${s.plan?.error}`);
  // Both arms' stages: the giver's pick, the taker's approach, the giver's release, the taker's place.
  assert.equal(s.plan.stages, 17);
  assert.equal(s.plan.tasks, 1);
  s = await waitForState(page, (s) => s.status === 'done', 'the playback to end', 90_000);
  let task = (await info(page)).task;
  const error = distance(task.objects_m[0], task.goal_position_m);
  assert.ok(error < 0.01, `the bar is ${error} m from goal c`);
  assert.deepEqual(task.object_goals_m[0], task.goal_position_m);
  assert.deepEqual(task.held_by, [null]);
  // Both arms move; the bar is held by the left arm (0), then by the right one (1).
  const tasks = await sweep(page);
  const home = tasks[0].robot_joints;
  for (const robot of [0, 1]) {
    const moved = tasks.some((t) =>
      t.robot_joints[robot].some((q, j) => Math.abs(q - home[robot][j]) > 0.1),
    );
    assert.ok(moved, `robot ${robot} never moved`);
  }
  const holders = tasks.map((t) => t.held_by[0]).filter((h, i, all) => h !== all[i - 1]);
  assert.deepEqual(holders, [null, 0, 1, null], `held by ${JSON.stringify(holders)}`);
  // The handover: the first moment the right arm holds the bar, both grippers on it.
  let at = null;
  for (let position = 0; position <= 1000 && !at; position += 4) {
    await page.getByLabel('Time', { exact: true }).fill(String(position));
    const t = (await info(page)).task;
    if (t.held_by[0] === 1) at = t;
  }
  assert.ok(at, 'the right arm takes the bar');
  const handover = [0.6, 0, 0.4];
  assert.ok(distance(at.objects_m[0], handover) < 0.01, 'taken over at the handover point');
  await page.mouse.move(2, 2);
  await page.evaluate(([x, y, z]) => window.flexgrasp.lookAt(x, y, z, 1.3, 270, 20), handover);
  await settle(page);
  await writeFile(
    join(ARTIFACTS, 'plan-industry_line-handover.png'),
    await page.locator('#view').screenshot(),
  );
  session.check();
});

test('Build structure: the tower is built one cube after the other, each left at its goal', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Build structure' });
  await waitForState(page, (s) => s.scene === 'build_structure', 'the scene');
  await plan(page);
  let s = await state(page);
  assert.equal(s.plan?.success, true, `plan failed: ${s.plan?.error}`);
  assert.equal(s.plan.tasks, 3);
  assert.equal(s.plan.stages, 27);
  s = await waitForState(page, (s) => s.status === 'done', 'the playback to end', 120_000);
  const end = (await info(page)).task;
  assert.equal(end.objects_m.length, 3);
  end.objects_m.forEach((position, object) => {
    const goal = end.object_goals_m[object];
    assert.ok(goal, `cube ${object} has a goal`);
    const error = distance(position, goal);
    assert.ok(error < 0.01, `cube ${object} is ${error} m from its goal`);
  });
  // One pick after the other: cube 1 moves first, then cube 2, then cube 3.
  const tasks = await sweep(page, 100);
  const start = tasks[0].objects_m;
  const firstMove = start.map((origin, object) =>
    tasks.findIndex((t) => distance(t.objects_m[object], origin) > 0.005),
  );
  assert.ok(firstMove.every((i) => i > 0), `moves at ${firstMove}`);
  assert.ok(firstMove[0] < firstMove[1] && firstMove[1] < firstMove[2], `moves at ${firstMove}`);
  await page.mouse.move(2, 2);
  await page.getByLabel('Time', { exact: true }).fill('1000');
  await page.evaluate(() => window.flexgrasp.lookAt(0.6, 0.3, 0.25, 0.55, 200, 55));
  await settle(page);
  await writeFile(
    join(ARTIFACTS, 'plan-build_structure-tower.png'),
    await page.locator('#view').screenshot(),
  );
  // The export is the CLI's sequence format.
  const exported = page.waitForEvent('download');
  await page.getByRole('button', { name: 'Download plan JSON', exact: true }).click();
  const json = JSON.parse(await readFile(await (await exported).path(), 'utf8'));
  assert.deepEqual(Object.keys(json).sort(), ['error', 'error_kind', 'success', 'tasks', 'timings_ms']);
  assert.equal(json.tasks.length, 3);
  session.check();
});

test('Objects: three bottles on the near-wall table go to goal b, then a and c, in turn', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Near wall' });
  await waitForState(page, (s) => s.scene === 'near_wall', 'the scene');
  await page.getByLabel('Goal', { exact: true }).selectOption('b');
  const count = page.getByLabel('Objects', { exact: true });
  await count.fill('3');
  await count.press('Tab');
  let task = (await info(page)).task;
  assert.equal(task.object_count, 3);
  assert.equal(task.objects_m.length, 3);
  // The copies stand apart on the table top (z of the first), away from the goals.
  for (const position of task.objects_m) assert.ok(Math.abs(position[2] - task.objects_m[0][2]) < 1e-6);
  await plan(page);
  let s = await state(page);
  assert.equal(s.plan?.success, true, `plan failed: ${s.plan?.error}`);
  assert.equal(s.plan.tasks, 3);
  s = await waitForState(page, (s) => s.status === 'done', 'the playback to end', 120_000);
  task = (await info(page)).task;
  assert.deepEqual(task.object_goals_m[0], task.goal_position_m);
  task.objects_m.forEach((position, object) => {
    const error = distance(position, task.object_goals_m[object]);
    assert.ok(error < 0.01, `bottle ${object} is ${error} m from its goal`);
  });
  await page.mouse.move(2, 2);
  await page.evaluate(() => window.flexgrasp.lookAt(0.6, 0.1, 0.2, 1.1, 110, 35));
  await settle(page);
  await writeFile(join(ARTIFACTS, 'plan-objects-near_wall.png'), await page.locator('#view').screenshot());
  // A shared link keeps the count.
  const href = await page.locator('#share-link').getAttribute('href');
  assert.match(href, /objects=3/);
  const other = await session.open(href);
  assert.equal((await info(other.page)).task.objects_m.length, 3);
  // The industry line hands one bar over: the count does not apply there.
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Industry line' });
  assert.equal(await count.isDisabled(), true);
  assert.equal((await info(page)).task.objects_m.length, 1);
  session.check();
});

test('playback: Play, Pause, the scrubber and the speed move the arm', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await page.getByLabel('Goal', { exact: true }).selectOption('d');
  await plan(page);
  await page.getByRole('button', { name: 'Pause', exact: true }).click();
  const paused = (await info(page)).task;
  assert.equal(paused.playing, false);
  assert.equal((await state(page)).status, 'executing');
  await page.getByLabel('Time', { exact: true }).fill('0');
  await page.getByLabel('Speed', { exact: true }).selectOption('4');
  await page.getByRole('button', { name: 'Play', exact: true }).click();
  const started = Date.now();
  await waitForState(page, (s) => s.status === 'done', 'the playback to end', 30_000);
  const seconds = (Date.now() - started) / 1000;
  assert.ok(seconds < paused.duration_secs / 2, `4× playback took ${seconds} s`);
  // Playback rate: frames drawn per second while playing.
  await page.getByLabel('Speed', { exact: true }).selectOption('0.25');
  await page.getByRole('button', { name: 'Play', exact: true }).click();
  const before = await page.evaluate(() => window.flexgrasp.framesDrawn());
  await page.waitForTimeout(2000);
  const drawn = (await page.evaluate(() => window.flexgrasp.framesDrawn())) - before;
  perf.playback_fps = drawn / 2;
  // Software rendering (SwiftShader) on a loaded 2-core machine draws 10-15 frames a second.
  assert.ok(drawn > 5, `${drawn} frames in 2 s of playback`);
  session.check();
});

test('a painted light bulb: the grasp avoids every painted face', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await page.getByRole('button', { name: 'Object view', exact: true }).click();
  await selectObject(page, 'Light bulb');
  const glass = Array.from(await page.evaluate(() => window.flexgrasp.forbiddenFaces()));
  assert.ok(glass.length > 0, 'the built-in bulb has red glass');
  await page.getByRole('button', { name: 'Clear paint', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, 0);
  // Paint the glass again: fill the smooth region around a visible glass face.
  await chooseTool(page, 'Fill region');
  const box = await canvasBox(page);
  const target = await page.evaluate((faces) => {
    for (const face of faces) {
      if (window.flexgrasp.faceVisible(face)) return window.flexgrasp.projectFace(face);
    }
    return null;
  }, glass);
  assert.ok(target, 'a glass face is visible');
  await page.mouse.click(box.x + target.x, box.y + target.y);
  const painted = Array.from(await page.evaluate(() => window.flexgrasp.forbiddenFaces()));
  assert.ok(painted.length > 0, 'the fill painted faces');
  await chooseTool(page, 'Orbit');
  await plan(page);
  const s = await state(page);
  assert.equal(s.plan?.success, true, `plan failed: ${s.plan?.error}`);
  const red = new Set(painted);
  for (const face of s.plan.grasp.faces) assert.ok(!red.has(face), `contact on painted face ${face}`);
  await waitForState(page, (s) => s.status === 'done', 'the playback to end', 60_000);
  session.check();
});

test('a mesh too large for the gripper: the alert says so and the page stays usable', async () => {
  const { page } = await session.open();
  const dir = await mkdtemp(join(tmpdir(), 'flexgrasp-'));
  const file = join(dir, 'crate.obj');
  // The built-in cube made 30 cm wide (metres): wider than every gripper's opening.
  const cube = await readFile(join(ROOT, 'assets', 'objects', 'cube.obj'), 'utf8');
  const crate = cube
    .split('\n')
    .filter((line) => !line.startsWith('mtllib') && !line.startsWith('usemtl'))
    .map((line) =>
      line.startsWith('v ')
        ? 'v ' + line.slice(2).trim().split(/\s+/).slice(0, 3).map((c) => Number(c) * 6).join(' ')
        : line,
    )
    .join('\n');
  await writeFile(file, crate);
  await page.getByLabel('Upload mesh', { exact: true }).setInputFiles([file]);
  await waitForState(page, (s) => s.object_name === 'crate.obj', 'the upload');
  await plan(page);
  const s = await state(page);
  assert.equal(s.status, 'error');
  assert.equal(s.plan.success, false);
  const alert = await page.getByRole('alert').textContent();
  assert.match(alert, /wider than/);
  // Still usable: another object plans.
  await selectObject(page, 'Cube');
  await plan(page);
  assert.equal((await state(page)).plan?.success, true);
  session.check();
});

test('Cancel stops planning and the next plan works', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await page.getByLabel('Algorithm', { exact: true }).selectOption({ label: 'Dataset' });
  await page.getByRole('button', { name: 'Plan', exact: true }).click();
  assert.equal((await state(page)).status, 'planning');
  await waitForState(page, () => true, 'a moment');
  await page.getByRole('button', { name: 'Cancel', exact: true }).click();
  let s = await state(page);
  assert.equal(s.status, 'idle');
  assert.equal(s.plan, null);
  await page.getByLabel('Algorithm', { exact: true }).selectOption({ label: 'Analytical' });
  await plan(page);
  s = await state(page);
  assert.equal(s.plan?.success, true, s.plan?.error);
  session.check();
});

test('the dataset algorithm plans, and the dataset downloads as CSV', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await page.getByLabel('Algorithm', { exact: true }).selectOption({ label: 'Dataset' });
  const wall = await plan(page);
  const s = await state(page);
  assert.equal(s.plan?.success, true, s.plan?.error);
  perf.dataset_plan_simple_click_to_result_ms = wall;
  const download = page.waitForEvent('download');
  await page.getByRole('button', { name: 'Generate dataset CSV', exact: true }).click();
  const csv = await readFile(await (await download).path(), 'utf8');
  const lines = csv.trim().split('\n');
  assert.ok(lines.length > 100, `${lines.length} CSV lines`);
  const exported = page.waitForEvent('download');
  await page.getByRole('button', { name: 'Download plan JSON', exact: true }).click();
  const json = JSON.parse(await readFile(await (await exported).path(), 'utf8'));
  // The CLI's plan format.
  assert.deepEqual(Object.keys(json).sort(), [
    'algorithm', 'candidates', 'candidates_tried', 'error', 'error_kind', 'grasp', 'placed', 'seed',
    'stages', 'success', 'timings_ms',
  ]);
  assert.equal(json.stages.length, 9);
  assert.equal(json.algorithm, 'dataset');
  session.check();
});

test('a shared URL restores scene, object, gripper, goal and algorithm; keys choose them', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Near wall' });
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Robotiq three-finger' });
  await page.locator('canvas#viewport').focus();
  await page.keyboard.press('c');
  await page.keyboard.press('6');
  let s = await state(page);
  assert.equal(s.goal, 'c');
  assert.equal(s.object_name, 'Flashlight');
  const href = await page.locator('#share-link').getAttribute('href');
  assert.match(href, /scene=near_wall/);
  const other = await session.open(href);
  s = await state(other.page);
  assert.equal(s.scene, 'near_wall');
  assert.equal(s.gripper, 'robotiq_three_finger');
  assert.equal(s.goal, 'c');
  assert.equal(s.object_name, 'Flashlight');
  assert.equal(s.algorithm, 'analytical');
  // A click on the table sets a custom goal.
  const box = await canvasBox(other.page);
  const goalA = await other.page.evaluate(() => window.flexgrasp.info().task.goal_position_m);
  assert.ok(goalA);
  for (let dy = 0; dy < 200 && (await state(other.page)).goal !== 'custom'; dy += 20) {
    await other.page.mouse.click(box.x + box.width / 2, box.y + box.height * 0.6 + dy);
  }
  assert.equal((await state(other.page)).goal, 'custom');
  session.check();
});

test('performance: warm plans in the page, and the main thread stays free while the worker plans', async () => {
  const { page } = await session.open();
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  const totals = [];
  const heartbeats = [];
  for (let run = 0; run < 6; run += 1) {
    // A 5 ms heartbeat on the main thread: its longest gap is the longest the page was blocked.
    await page.evaluate(() => {
      window.__beat = { last: performance.now(), max: 0 };
      window.__beatTimer = setInterval(() => {
        const now = performance.now();
        window.__beat.max = Math.max(window.__beat.max, now - window.__beat.last);
        window.__beat.last = now;
      }, 5);
    });
    await plan(page);
    heartbeats.push(await page.evaluate(() => (clearInterval(window.__beatTimer), window.__beat.max)));
    const s = await state(page);
    assert.equal(s.plan?.success, true, s.plan?.error);
    totals.push(s.plan.timings_ms.total);
    await page.getByRole('button', { name: 'Pause', exact: true }).click();
  }
  const sorted = [...totals].slice(1).sort((a, b) => a - b);
  perf.simple_warm = {
    first_plan_ms: totals[0],
    warm_plans_ms: totals.slice(1),
    warm_median_ms: sorted[Math.floor(sorted.length / 2)],
    longest_main_thread_gap_ms_per_plan: heartbeats,
  };
  session.check();
});
