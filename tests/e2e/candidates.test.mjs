// End-to-end tests of "Show candidates": ticking it draws the current object's best grasp
// candidates for the chosen gripper (contacts, pad discs), none on a painted face; they follow
// paint, gripper and object changes, are drawn at the object's pose in the scene view, and a mesh
// above the main thread's face limit is searched by the worker instead of freezing the page.
// Screenshots are kept in artifacts/ (candidates-*.png).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { writeFile } from 'node:fs/promises';
import { join } from 'node:path';
import {
  ARTIFACTS,
  ROOT,
  canvasBox,
  chooseTool,
  decodePng,
  selectObject,
  settle,
  startSession,
  state,
  waitForState,
} from './helpers.mjs';

const SHOWN_MAX = 30;
// The release CLI (built by the e2e stage before the tests), as perf.test.mjs finds it.
const CLI =
  process.env.FLEXGRASP_CLI ??
  join(process.env.CARGO_TARGET_DIR ?? join(ROOT, 'target'), 'release', 'flexgrasp');

let session;
let page;
// Search times (ms, the page's clock) per object and gripper: artifacts/candidates-perf.json.
const searchMs = {};

before(async () => {
  session = await startSession();
  ({ page } = await session.open());
});

after(async () => {
  await writeFile(join(ARTIFACTS, 'candidates-perf.json'), `${JSON.stringify(searchMs, null, 2)}\n`);
  await session?.close();
});

const candidates = () => page.evaluate(() => window.flexgrasp.candidates());
const forbidden = async () =>
  new Set(Array.from(await page.evaluate(() => window.flexgrasp.forbiddenFaces())));
async function recordSearch(what) {
  searchMs[what] = (await candidates()).compute_ms;
}
const checkbox = () => page.getByLabel('Show candidates', { exact: true });

/** The view as an image (pointer moved away so no brush outline is drawn), kept as `file`. */
async function viewImage(file) {
  await page.mouse.move(2, 2);
  await settle(page);
  const png = await page.locator('canvas#viewport').screenshot();
  if (file) await writeFile(join(ARTIFACTS, file), png);
  return decodePng(png);
}

/** Pixels that differ (by more than 40 in a channel) between two images of the same size. */
function changedPixels(a, b) {
  let count = 0;
  for (let i = 0; i < a.pixels.length; i += 4) {
    const d = Math.max(
      Math.abs(a.pixels[i] - b.pixels[i]),
      Math.abs(a.pixels[i + 1] - b.pixels[i + 1]),
      Math.abs(a.pixels[i + 2] - b.pixels[i + 2]),
    );
    if (d > 40) count++;
  }
  return count;
}

/** Asserts that no shown contact lies on a face of `red`; returns the shown candidates. */
async function assertOffPaint(red, what) {
  // Both read in one evaluate: no frame (which may update the overlay) can come between them.
  const { shown, count } = await page.evaluate(() => ({
    shown: window.flexgrasp.candidates().shown,
    count: window.flexgrasp.state().candidates_shown,
  }));
  assert.equal(count, shown.length);
  for (const candidate of shown) {
    for (const face of candidate.faces) assert.ok(!red.has(face), `${what}: contact on red face ${face}`);
  }
  return shown;
}

test('ticking "Show candidates" draws the painted bulb\'s candidates, none on its red glass', async () => {
  await selectObject(page, 'Light bulb');
  const red = await forbidden();
  assert.ok(red.size > 0, 'the built-in bulb has red glass');
  assert.equal((await state(page)).candidates_shown, 0);
  const before = await viewImage();
  await checkbox().check();
  const s = await waitForState(page, (s) => s.candidates_shown > 0, 'candidates to be shown');
  assert.ok(s.candidates_shown <= SHOWN_MAX, `${s.candidates_shown} shown`);
  const shown = await assertOffPaint(red, 'the bulb');
  for (let i = 1; i < shown.length; i++) assert.ok(shown[i - 1].quality >= shown[i].quality, 'best first');
  for (const c of shown) assert.equal(c.contacts.length, 2, 'two-finger pairs');
  await recordSearch('light bulb, two-finger');
  const after = await viewImage('candidates-bulb.png');
  const changed = changedPixels(before, after);
  assert.ok(changed > 200, `the candidates changed ${changed} pixels of the view`);
});

test('the candidates follow the paint: filling the side under a contact moves them off it', async () => {
  await selectObject(page, 'Cube');
  await waitForState(page, (s) => s.object_name === 'Cube' && s.candidates_shown > 0, "the cube's candidates");
  const { shown } = await candidates();
  await chooseTool(page, 'Fill region');
  const target = await page.evaluate((shown) => {
    for (const candidate of shown) {
      for (const face of candidate.faces) {
        if (window.flexgrasp.faceVisible(face)) return { face, at: window.flexgrasp.projectFace(face) };
      }
    }
    return null;
  }, shown);
  assert.ok(target, 'a contact face is visible');
  const box = await canvasBox(page);
  await page.mouse.click(box.x + target.at.x, box.y + target.at.y);
  const red = await forbidden();
  assert.ok(red.has(target.face), 'the fill painted the contact face');
  await chooseTool(page, 'Orbit');
  await settle(page);
  await waitForState(page, (s) => s.candidates_shown > 0, 'candidates after painting');
  const now = await assertOffPaint(red, 'after the fill');
  assert.ok(
    now.every((c) => !c.faces.includes(target.face)),
    `no candidate on the newly painted face ${target.face}`,
  );
  await viewImage('candidates-cube-painted.png');
  await page.getByRole('button', { name: 'Undo', exact: true }).click();
  await waitForState(page, (s) => s.forbidden_faces === 0, 'the paint undone');
});

test('another gripper shows its own candidates (triples for the three-finger parallel)', async () => {
  await selectObject(page, 'Cylinder');
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Three-finger parallel' });
  await settle(page);
  const s = await waitForState(
    page,
    (s) => s.gripper === 'three_finger_parallel' && s.candidates_shown > 0,
    'three-finger candidates',
  );
  const { shown } = await candidates();
  assert.equal(shown.length, s.candidates_shown);
  for (const c of shown) assert.equal(c.contacts.length, 3, 'three-jaw triples');
  await recordSearch('cylinder, three-finger parallel');
  await viewImage('candidates-cylinder-three-finger.png');
  await selectObject(page, 'Sphere');
  await waitForState(page, (s) => s.object_name === 'Sphere' && s.candidates_shown > 0, 'sphere candidates');
  await recordSearch('sphere, three-finger parallel');
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Two-finger adaptive' });
});

test('in the scene view the candidates are drawn at the object on the table', async () => {
  await page.getByLabel('Scene', { exact: true }).selectOption({ label: 'Simple' });
  await waitForState(page, (s) => s.scene === 'simple' && s.object_name === 'Cube', 'the simple scene');
  // The overlay follows the object at the next frame: until then it may still show the last one's.
  await settle(page);
  await waitForState(page, (s) => s.candidates_shown > 0, 'the cube\'s candidates');
  await assertOffPaint(await forbidden(), 'the cube');
  const position = (await page.evaluate(() => window.flexgrasp.info())).task.object_position_m;
  await page.evaluate(([x, y, z]) => window.flexgrasp.lookAt(x, y, z + 0.025, 0.35, 210, 35), position);
  const shown = await viewImage('candidates-scene-cube.png');
  await checkbox().uncheck();
  await waitForState(page, (s) => s.candidates_shown === 0, 'no candidates after unticking');
  const hidden = await viewImage();
  const changed = changedPixels(shown, hidden);
  assert.ok(changed > 200, `unticking removed ${changed} changed pixels around the cube`);
});

test('an uploaded scan below the face limit shows candidates off its paint (search times recorded)', async () => {
  await page.getByRole('button', { name: 'Object view', exact: true }).click();
  await checkbox().check();
  await page
    .getByLabel('Upload mesh', { exact: true })
    .setInputFiles(join(ROOT, 'assets/meshes/objects/drake_yellow_bell_pepper.obj'));
  await waitForState(
    page,
    (s) => s.object_name === 'drake_yellow_bell_pepper.obj' && s.candidates_shown > 0,
    'the pepper and its candidates',
  );
  await recordSearch('bell pepper (968 faces), two-finger');
  await assertOffPaint(await forbidden(), 'the pepper');
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Three-finger parallel' });
  await waitForState(page, (s) => s.gripper === 'three_finger_parallel', 'the gripper');
  await settle(page);
  await recordSearch('bell pepper (968 faces), three-finger parallel');
  await viewImage('candidates-pepper-three-finger.png');
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Two-finger adaptive' });
});

test('a mesh above the face limit is searched by the worker, off its paint, and the page stays usable', async () => {
  await page
    .getByLabel('Upload mesh', { exact: true })
    .setInputFiles(join(ROOT, 'assets/meshes/objects/ycb_005_tomato_soup_can.obj'));
  const started = Date.now();
  await waitForState(page, (s) => s.object_name === 'ycb_005_tomato_soup_can.obj', 'the soup can', 60_000);
  const loadedMs = Date.now() - started;
  // The overlay follows the object at the next frame (until then it shows the pepper's); then
  // it shows nothing but a note that the worker is searching (never "decimate") until the reply.
  await settle(page);
  const { note: waiting } = await candidates();
  assert.doesNotMatch(waiting, /decimate/i);
  const s = await waitForState(
    page,
    (s) => s.object_name === 'ycb_005_tomato_soup_can.obj' && s.faces > 2000 && s.candidates_shown > 0,
    "the can's candidates from the worker",
    60_000,
  );
  const shownMs = Date.now() - started;
  assert.ok(s.candidates_shown <= SHOWN_MAX, `${s.candidates_shown} shown`);
  const shown = await assertOffPaint(await forbidden(), 'the soup can');
  for (const c of shown) assert.equal(c.contacts.length, 2, 'two-finger pairs');
  // The worker's candidates are the native CLI's for the same file, best first.
  const cli = JSON.parse(
    execFileSync(CLI, ['grasps', join(ROOT, 'assets/meshes/objects/ycb_005_tomato_soup_can.obj'), '--json'], {
      encoding: 'utf8',
    }),
  );
  assert.deepEqual(
    shown.map((c) => c.faces),
    cli.candidates.slice(0, shown.length).map((c) => c.faces),
    "the page's candidates are the CLI's",
  );
  assert.equal((await candidates()).note, '');
  // The note under the box is rewritten with the page's next refresh.
  await page.waitForFunction(() => document.querySelector('#candidates-note').textContent === '', null, {
    timeout: 10_000,
  });
  await recordSearch('tomato soup can (16k faces), two-finger, in the worker');
  searchMs['tomato soup can: upload to loaded (ms, wall)'] = loadedMs;
  searchMs['tomato soup can: upload to candidates shown (ms, wall)'] = shownMs;
  assert.ok(shownMs < 30_000, `loading and the worker's search took ${shownMs} ms`);
  await viewImage('candidates-soup-can-worker.png');
  // The page stayed usable: another gripper is searched by the worker too.
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Three-finger parallel' });
  await waitForState(page, (s) => s.gripper === 'three_finger_parallel', 'the gripper');
  await settle(page);
  await page.waitForFunction(
    () => {
      const c = window.flexgrasp.candidates();
      return c.shown.length > 0 || (c.note !== '' && !/background/i.test(c.note));
    },
    null,
    { timeout: 60_000 },
  );
  const three = await candidates();
  for (const c of three.shown) assert.equal(c.contacts.length, 3, 'three-jaw triples');
  await recordSearch('tomato soup can (16k faces), three-finger parallel, in the worker');
  await page.getByLabel('Gripper', { exact: true }).selectOption({ label: 'Two-finger adaptive' });
  await waitForState(page, (s) => s.gripper === 'two_finger_adaptive', 'two fingers again');
  await settle(page);
  await waitForState(page, (s) => s.candidates_shown > 0, 'two-finger candidates again', 60_000);
  // Decimated below the limit, its candidates are found on the main thread.
  await page.getByLabel('Decimate ratio', { exact: true }).fill('0.1');
  await page.getByRole('button', { name: 'Decimate', exact: true }).click();
  await waitForState(page, (s) => s.faces <= 2000 && s.candidates_shown > 0, 'the decimated can\'s candidates', 60_000);
  await page.waitForFunction(() => document.querySelector('#candidates-note').textContent === '', null, {
    timeout: 10_000,
  });
  await recordSearch('tomato soup can decimated to 10 %, two-finger');
  await selectObject(page, 'Cube');
  await waitForState(page, (s) => s.candidates_shown > 0, 'the cube\'s candidates again');
  session.check();
});
