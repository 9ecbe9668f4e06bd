// End-to-end tests of the two renderers: with `?renderer=webgl` and `?renderer=webgpu` the page
// starts that backend, draws the object (its pixels are on screen) and shows a painted stroke in
// red where it was painted. Screenshots are kept in artifacts/ (render-<backend>-*.png).
import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { writeFile } from 'node:fs/promises';
import { join } from 'node:path';
import {
  ARTIFACTS,
  chooseTool,
  countPixels,
  decodePng,
  dragOnCanvas,
  isRed,
  selectObject,
  settle,
  startSession,
  state,
} from './helpers.mjs';

let session;

before(async () => {
  session = await startSession();
});

after(async () => {
  await session?.close();
});

/** The canvas as an image (the pointer moved away first, so no brush outline is drawn on it). */
async function canvasImage(page, file) {
  await page.mouse.move(2, 2);
  await settle(page);
  const png = await page.locator('canvas#viewport').screenshot();
  await writeFile(join(ARTIFACTS, file), png);
  return decodePng(png);
}

// The bottle's body colour (0.30, 0.62, 0.45), lit: green above red and blue.
const isBody = (r, g, b) => g > r + 30 && g > b + 10;

for (const backend of ['webgl', 'webgpu']) {
  test(`?renderer=${backend} draws the object and the paint`, async () => {
    const { page } = await session.open(`?renderer=${backend}`);
    assert.equal((await state(page)).renderer, backend);
    const label = backend === 'webgpu' ? 'WebGPU' : 'WebGL2';
    assert.equal((await page.locator('#renderer').textContent()).trim(), label);

    await selectObject(page, 'Bottle');
    const plain = await canvasImage(page, `render-${backend}-bottle.png`);
    const area = plain.width * plain.height;
    const body = countPixels(plain, isBody);
    // The gizmo's x axis is red too: leave out the bottom-left corner.
    const outsideGizmo = { x: 100, y: 0, width: plain.width - 100, height: plain.height };
    const neck = countPixels(plain, isRed, outsideGizmo);
    assert.ok(body > area * 0.03, `${body} body pixels of ${area}`);
    assert.ok(neck > area * 0.003, `${neck} red (neck) pixels of ${area}`);

    // Paint a horizontal stroke across the body, below the middle of the view.
    await chooseTool(page, 'Paint');
    const before = (await state(page)).forbidden_faces;
    const y = Math.round(plain.height * 0.62);
    const [x0, x1] = [Math.round(plain.width * 0.45), Math.round(plain.width * 0.55)];
    await dragOnCanvas(page, { x: x0, y }, { x: x1, y }, 12);
    assert.ok((await state(page)).forbidden_faces > before, 'the stroke painted faces');
    const painted = await canvasImage(page, `render-${backend}-painted.png`);
    // Along the stroke, inside the brush, the view is red now; before it was the body.
    const band = { x: x0 + 20, y: y - 4, width: x1 - x0 - 40, height: 9 };
    const bandArea = band.width * band.height;
    assert.ok(countPixels(plain, isRed, band) < bandArea * 0.1, 'the band was not red before');
    const red = countPixels(painted, isRed, band);
    assert.ok(red > bandArea * 0.8, `${red} of ${bandArea} stroke pixels are red`);
    assert.ok(
      countPixels(painted, isRed, outsideGizmo) > neck + bandArea * 0.8,
      'more red than before',
    );
  });
}

test('no console errors, no page errors, nothing blocked', () => {
  session.check();
});
