// End-to-end tests of loading and painting: upload an OBJ + MTL with red faces, paint a stroke,
// undo and redo it, fill a region, preprocess, export and upload the download again, and bad
// files (an alert, the previous mesh stays, the page keeps working).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdir, readFile } from 'node:fs/promises';
import { join } from 'node:path';
import {
  ARTIFACTS,
  ROOT,
  canvasBox,
  chooseTool,
  dragOnCanvas,
  info,
  selectObject,
  settle,
  startSession,
  state,
  waitForState,
} from './helpers.mjs';

// The YCB mug with its handle-side half red; counts as `flexgrasp mesh --json` reports them
// (6 degenerate and 3 duplicate faces of the 16,384 are dropped).
const MUG = {
  obj: join(ROOT, 'assets/meshes/fragile/ycb_025_mug_fragile.obj'),
  mtl: join(ROOT, 'assets/meshes/fragile/ycb_025_mug_fragile.mtl'),
  name: 'ycb_025_mug_fragile.obj',
  faces: 16375,
  forbidden: 8912,
};

let session;
let page;

before(async () => {
  session = await startSession();
  ({ page } = await session.open());
});

after(async () => {
  await session?.close();
});

const upload = (files) => page.getByLabel('Upload mesh', { exact: true }).setInputFiles(files);
const alert = () => page.getByRole('alert');

/** A horizontal stroke across the middle of the view, as the mouse would paint it. */
async function strokeAcross(fromFraction = 0.3, toFraction = 0.7, height = 0.5) {
  const box = await canvasBox(page);
  await dragOnCanvas(
    page,
    { x: box.width * fromFraction, y: box.height * height },
    { x: box.width * toFraction, y: box.height * height },
    25,
  );
  await settle(page);
}

test('an uploaded OBJ with its MTL shows its faces and red (forbidden) faces', async () => {
  await upload([MUG.obj, MUG.mtl]);
  const loaded = await waitForState(page, (s) => s.object_name === MUG.name, 'the mug');
  assert.equal(loaded.faces, MUG.faces);
  assert.equal(loaded.forbidden_faces, MUG.forbidden);
  await settle(page);
  assert.equal(await alert().isVisible(), false, 'no error');
  assert.equal((await page.locator('#faces').textContent()).trim(), '16,375');
  assert.equal((await page.locator('#forbidden').textContent()).trim(), '8,912');
  assert.match((await page.locator('#size').textContent()).trim(), /^11\.7 × 9\.3 × 8\.1 cm$/);
  const details = await info(page);
  assert.equal(details.units, 'm', 'metres guessed from an 11.7 cm bounding box');
  assert.ok(details.units_guessed);
  assert.ok(details.objects.includes(MUG.name), 'the upload joins the Object list');
  assert.match(
    (await page.getByRole('status').textContent()).trim(),
    /^Ready — ycb_025_mug_fragile\.obj: 16375 faces, 8912 forbidden\./,
  );
  await page.screenshot({ path: join(ARTIFACTS, 'paint-1-uploaded.png') });
});

test('a paint stroke raises the forbidden count; undo and redo take it back and forth', async () => {
  const before = await state(page);
  await chooseTool(page, 'Paint');
  assert.equal((await state(page)).tool, 'paint');
  await strokeAcross();
  const painted = await state(page);
  assert.ok(
    painted.forbidden_faces > before.forbidden_faces + 50,
    `forbidden ${before.forbidden_faces} → ${painted.forbidden_faces}`,
  );
  assert.equal(painted.faces, before.faces);
  assert.equal(
    (await page.locator('#forbidden').textContent()).trim(),
    painted.forbidden_faces.toLocaleString('en-US'),
    'the count in the panel follows',
  );
  assert.equal((await info(page)).undo_steps, 1, 'one stroke is one undo step');
  await page.screenshot({ path: join(ARTIFACTS, 'paint-2-stroke.png') });

  await page.getByRole('button', { name: 'Undo', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, before.forbidden_faces, 'undo');
  await page.getByRole('button', { name: 'Redo', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, painted.forbidden_faces, 'redo');
  // The keyboard does the same.
  await page.locator('canvas#viewport').focus();
  await page.keyboard.press('Control+z');
  assert.equal((await state(page)).forbidden_faces, before.forbidden_faces, 'Ctrl+Z');
  await page.keyboard.press('Control+Shift+Z');
  assert.equal((await state(page)).forbidden_faces, painted.forbidden_faces, 'Ctrl+Shift+Z');

  // Erasing over the same path lowers the count again, below the loaded one (the loaded red
  // faces under the stroke are erased too).
  await chooseTool(page, 'Erase');
  await strokeAcross();
  const erased = await state(page);
  assert.ok(erased.forbidden_faces < before.forbidden_faces, JSON.stringify(erased));
  await page.keyboard.press('Control+z');
  assert.equal((await state(page)).forbidden_faces, painted.forbidden_faces);
  await settle(page);
});

test('Fill region fills the smooth region around the clicked face', async () => {
  await selectObject(page, 'Cube');
  await chooseTool(page, 'Fill region');
  assert.equal((await state(page)).tool, 'fill');
  // The topmost visible face on screen is on the cube's top side.
  const target = await page.evaluate(() => {
    let best = null;
    for (let face = 0; face < 48; face++) {
      const p = window.flexgrasp.projectFace(face);
      if (p && window.flexgrasp.faceVisible(face) && (!best || p.y < best.y)) best = { ...p, face };
    }
    return best;
  });
  assert.ok(target, 'a visible face');
  await page.locator('canvas#viewport').click({ position: { x: target.x, y: target.y } });
  const filled = await state(page);
  assert.equal(filled.forbidden_faces, 8, 'one side of the cube (2 × 2 cells, 8 triangles)');
  assert.equal((await info(page)).undo_steps, 1);
  await settle(page);
  await page.screenshot({ path: join(ARTIFACTS, 'paint-3-fill.png') });
  // A drag with the fill tool orbits and fills nothing.
  await dragOnCanvas(page, { x: 300, y: 300 }, { x: 360, y: 300 }, 6);
  assert.equal((await state(page)).forbidden_faces, 8);
  await page.getByRole('button', { name: 'Clear paint', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, 0, 'cleared');
  await page.getByRole('button', { name: 'Undo', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, 8, 'clearing is undone in one step');
});

test('preprocessing keeps the paint and reports the face counts', async () => {
  await page.getByLabel('Subdivide levels', { exact: true }).fill('1');
  await page.getByRole('button', { name: 'Subdivide', exact: true }).click();
  let result = await waitForState(page, (s) => s.faces === 192, 'the subdivided cube');
  assert.equal(result.forbidden_faces, 32, 'each painted face became four');
  assert.match(
    (await page.locator('#preprocess-result').textContent()).trim(),
    /^Subdivide: 48 → 192 faces \(32 forbidden\)$/,
  );
  await page.getByLabel('Decimate ratio', { exact: true }).fill('0.5');
  await page.getByRole('button', { name: 'Decimate', exact: true }).click();
  result = await waitForState(page, (s) => s.faces < 192, 'the decimated cube');
  assert.ok(result.forbidden_faces > 0, JSON.stringify(result));
  assert.match(
    (await page.locator('#preprocess-result').textContent()).trim(),
    /^Decimate: 192 → \d+ faces/,
  );
  await page.getByRole('button', { name: 'Convex hull', exact: true }).click();
  await page.waitForFunction(() =>
    document.querySelector('#preprocess-result').textContent.startsWith('Convex hull'),
  );
  assert.ok((await state(page)).forbidden_faces > 0, 'the hull inherits the paint');
  await settle(page);
});

test('Download painted OBJ saves OBJ + MTL that load again with the same counts', async () => {
  await selectObject(page, MUG.name);
  const expected = await state(page);
  assert.ok(expected.forbidden_faces !== MUG.forbidden, 'the mug carries the stroke');
  const downloads = [];
  const twoDownloads = new Promise((done) => {
    page.on('download', (download) => {
      downloads.push(download);
      if (downloads.length === 2) done();
    });
  });
  await page.getByRole('button', { name: 'Download painted OBJ' }).click();
  await twoDownloads;
  const names = downloads.map((d) => d.suggestedFilename()).sort();
  assert.deepEqual(names, ['ycb_025_mug_fragile.mtl', 'ycb_025_mug_fragile.obj']);
  // Saved under their own names (the OBJ's mtllib names the MTL) and uploaded again as they
  // are: they replace the mug in the list.
  const folder = join(ARTIFACTS, 'export');
  await mkdir(folder, { recursive: true });
  const paths = [];
  for (const download of downloads) {
    const path = join(folder, download.suggestedFilename());
    await download.saveAs(path);
    paths.push(path);
  }
  const objText = await readFile(paths.find((p) => p.endsWith('.obj')), 'utf8');
  assert.match(objText, /^mtllib ycb_025_mug_fragile\.mtl$/m);
  assert.match(await readFile(paths.find((p) => p.endsWith('.mtl')), 'utf8'), /^newmtl forbidden\nKa 0 0 0\nKd 1\.0 0\.0 0\.0$/m);
  await page.getByRole('button', { name: 'Clear paint', exact: true }).click();
  assert.equal((await state(page)).forbidden_faces, 0);
  await upload(paths);
  const again = await waitForState(
    page,
    (s) => s.object_name === MUG.name && s.forbidden_faces > 0,
    'the export loaded again',
  );
  assert.equal(again.faces, expected.faces);
  assert.equal(again.forbidden_faces, expected.forbidden_faces);
  assert.equal(await alert().isVisible(), false);
});

test('a bad file shows an alert in plain words and the previous mesh stays', async () => {
  const before = await state(page);
  await upload([{ name: 'broken.obj', mimeType: 'text/plain', buffer: Buffer.from('v 0 0 0\nf 1 2 9\n') }]);
  await alert().waitFor({ state: 'visible' });
  assert.match((await alert().textContent()).trim(), /^Could not load broken\.obj: /);
  assert.deepEqual(await state(page), before, 'the previous mesh stays loaded');
  assert.ok(!(await info(page)).objects.includes('broken.obj'));

  // Too many faces: refused from the header, before any work.
  await upload([{ name: 'huge.off', mimeType: 'text/plain', buffer: Buffer.from('OFF\n3 1500000 0\n') }]);
  await page.waitForFunction(() => document.querySelector('#error').textContent.includes('huge.off'));
  const text = (await alert().textContent()).trim();
  assert.match(text, /huge\.off: it has 1,500,000 faces, more than this page's limit of 1,000,000/);
  assert.deepEqual(await state(page), before);
  await page.screenshot({ path: join(ARTIFACTS, 'paint-4-bad-file.png') });

  // Not a mesh at all.
  await upload([{ name: 'notes.txt', mimeType: 'text/plain', buffer: Buffer.from('hello') }]);
  await page.waitForFunction(() => document.querySelector('#error').textContent.includes('notes.txt'));

  // The page still works: painting raises the count, and a good load hides the alert.
  await chooseTool(page, 'Paint');
  await strokeAcross(0.35, 0.65, 0.45);
  assert.ok((await state(page)).forbidden_faces > before.forbidden_faces, 'still paints');
  await selectObject(page, 'Bottle');
  assert.equal(await alert().isVisible(), false, 'the alert is gone after a good load');
  assert.deepEqual(
    { faces: (await state(page)).faces, forbidden: (await state(page)).forbidden_faces },
    { faces: 800, forbidden: 360 },
  );
});

test('files dropped on the view load; the unit is guessed and can be changed', async () => {
  // A tetrahedron 50 units across: millimetres by the size rule.
  const off = 'OFF\n4 4 0\n0 0 0\n50 0 0\n0 50 0\n0 0 50\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n';
  await page.evaluate((text) => {
    const transfer = new DataTransfer();
    transfer.items.add(new File([text], 'tetra.off', { type: 'text/plain' }));
    const view = document.querySelector('#view');
    for (const type of ['dragenter', 'dragover', 'drop']) {
      view.dispatchEvent(
        new DragEvent(type, { dataTransfer: transfer, bubbles: true, cancelable: true }),
      );
    }
  }, off);
  const loaded = await waitForState(page, (s) => s.object_name === 'tetra.off', 'the dropped file');
  assert.equal(loaded.faces, 4);
  assert.equal(await page.locator('#drop-hint').isVisible(), false, 'the drop hint is hidden again');
  assert.equal(await page.getByLabel('Units', { exact: true }).inputValue(), 'mm');
  assert.equal((await page.locator('#size').textContent()).trim(), '5.0 × 5.0 × 5.0 cm');
  assert.equal((await page.locator('#units-note').textContent()).trim(), 'guessed from the size');
  await page.getByLabel('Units', { exact: true }).selectOption('cm');
  await page.waitForFunction(() => document.querySelector('#size').textContent.startsWith('50.0'));
  assert.deepEqual((await info(page)).units, 'cm');
  assert.equal((await page.locator('#units-note').textContent()).trim(), '');
  await settle(page);
});

test('no console errors, no page errors, nothing blocked', () => {
  session.check();
});
