// Several devices at once: a batch of three from one page (one stand, the same steps, one
// summary), two browsers each calibrating its own device, and a second browser watching a
// device the first one holds.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

const FACES = ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'];
let daemon;
let browser;

before(async () => {
  daemon = await new Daemon({ devices: 5, profiles: ['shimmer3-ls016'] }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

// Every emulated device of `indices` to face `face` up, then still.
async function placeAll(indices, face) {
  for (const i of indices) await daemon.control.send(`face ${i} ${face}`);
  for (const i of indices) await daemon.control.send(`wait-idle ${i}`);
}

async function selectOnLab(page, ids) {
  await page.goto(`${daemon.url}#/lab`);
  for (const id of ids) await page.locator(`article[data-device="${id}"] input[type=checkbox]`).check();
  await page.getByRole('button', { name: 'Calibrate selected together' }).click();
  await page.locator('h1', { hasText: 'Calibrate several devices together' }).waitFor();
}

// The batch flow on the open batch view: start, six faces, solve; returns the summary rows.
async function sixFaceBatch(page, indices, ids) {
  await page.selectOption('#batch-sensor', 'lnAccel');
  await page.getByRole('button', { name: 'Start on every device' }).click();
  for (const id of ids) await page.locator(`.batch-table tr[data-device="${id}"]`).waitFor({ timeout: 30000 });
  for (const [i, face] of FACES.entries()) {
    await placeAll(indices, face);
    // Half the faces by name, half as "the face that is up".
    const name = i % 2 ? 'Capture the face that is up, on all' : `Capture ${face} on all`;
    await page.getByRole('button', { name }).click();
    for (const id of ids) {
      await page.locator(`.batch-table tr[data-device="${id}"] td[data-step="${face}"].done`).waitFor({ timeout: 45000 });
    }
  }
  await page.getByRole('button', { name: 'Solve every device' }).click();
  await page.locator('.batch-summary').waitFor({ timeout: 60000 });
}

test('a batch of three devices from one page: the same steps for all, one summary, written to each', async () => {
  const page = await openPage(browser, daemon.url);
  const ids = ['sim-1', 'sim-2', 'sim-3'];
  await page.locator('article.device-card').first().waitFor();
  await selectOnLab(page, ids);
  await sixFaceBatch(page, [0, 1, 2], ids);
  for (const id of ids) {
    const row = page.locator(`.batch-summary tr[data-device="${id}"]`);
    assert.match(await row.locator('td').nth(0).textContent(), /best/);
    assert.match(await row.locator('td').nth(1).textContent(), /%/);
  }
  await screenshot(page, 'batch');
  await page.getByRole('button', { name: 'Write every solution to its device' }).click();
  for (const id of ids) {
    await page.locator(`.batch-summary tr[data-device="${id}"] td[data-written="yes"]`).waitFor({ timeout: 60000 });
  }
  // The application's parameters now match the device's, as the daemon says.
  for (const id of ids) {
    const app = await daemon.rpc('params.get', { device: id, sensor: 'lnAccel', source: 'app' });
    assert.equal(app.sensors[0].differs_from_device, false, `${id} still differs after the write`);
    assert.equal(app.sensors[0].origin, 'best');
  }
  assert.deepEqual(await axeViolations(page), []);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('two browsers calibrate two devices at once, and a third watches a held device', async () => {
  const a = await openPage(browser, daemon.url);
  const b = await openPage(browser, daemon.url);
  await Promise.all([a, b].map((p) => p.locator('article.device-card').first().waitFor()));
  await selectOnLab(a, ['sim-4']);
  await selectOnLab(b, ['sim-5']);
  await Promise.all([sixFaceBatch(a, [3], ['sim-4']), sixFaceBatch(b, [4], ['sim-5'])]);
  assert.match(await a.locator('.batch-summary tr[data-device="sim-4"] td').nth(0).textContent(), /best/);
  assert.match(await b.locator('.batch-summary tr[data-device="sim-5"] td').nth(0).textContent(), /best/);

  // A third browser sees that sim-4 is held by another client and can only watch.
  const c = await openPage(browser, `${daemon.url}#/device/sim-4`);
  await c.locator('[data-lease="other"]').waitFor();
  assert.match(await c.locator('[data-lease]').first().textContent(), /another client/);
  assert.equal(await c.getByRole('button', { name: 'Disconnect' }).isDisabled(), true);
  assert.equal(await c.locator('#cfg-rate').isDisabled(), true);
  for (const p of [a, b, c]) {
    assert.deepEqual(p.errors, []);
    await p.context().close();
  }
});
