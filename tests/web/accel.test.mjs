// The accelerometer procedure on the sensor tab against the real daemon: a whole six-face
// calibration by clicking as a user would (with a wrong face on the way), one by only moving
// the emulated device (automatic capture, faces in a shuffled order), the two solutions side
// by side, the difference from the device marked, the write and its read-back.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

const FACES = ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'];
let daemon;
let browser;

before(async () => {
  daemon = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016-newimu'] }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

// The emulated device on `face`, and the motion over.
async function place(face) {
  await daemon.control.send(`face 0 ${face}`);
  await daemon.control.send('wait-idle 0');
}

// The Device view of sim-1 on the low-noise accelerometer's tab, connected by this page.
async function openTab() {
  const page = await openPage(browser, `${daemon.url}#/device/sim-1/lnAccel`);
  await page.locator('#link-status[data-status="open"]').waitFor();
  const connect = page.locator('button[data-action="connect"]');
  await connect.waitFor();
  if ((await connect.textContent()).trim() === 'Connect') await connect.click();
  await page.locator('.device-head [data-state="connected"], .device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await page.locator('.face-card').first().waitFor();
  return page;
}

const card = (page, face) => page.locator(`.face-card[data-face="${face}"]`);

async function startRun(page) {
  const start = page.locator('button[data-action="start-run"]');
  await until(async () => !(await start.isDisabled()), { what: 'the start button enabled' });
  // Starting again over captured steps asks first; the user agrees.
  page.once('dialog', (d) => d.accept());
  await start.click();
  try {
      await until(async () => (await page.locator('.run-state').getAttribute('data-run-state')) === 'collecting', { what: 'the run collecting' });
    } catch (e) {
      throw new Error(`${e.message}; the run panel says: ${await page.locator('.sensor-run').innerText()}`);
    }
  }

  // The live indicator shows `face` up and the device still.
  async function liveShows(page, face) {
    await page.locator(`.live-face-value[data-live-face="${face}"]`).waitFor({ timeout: 20000 });
    await page.locator('.live-still[data-still="still"]').waitFor({ timeout: 20000 });
  }

  test('six faces by clicking, a wrong face recovered from, both solutions, written and read back', async () => {
    const page = await openTab();
  try {
    await startRun(page);
    // Clicking, not automatic.
    await page.getByLabel('Automatic capture').uncheck();

    // A wrong face: x+ is up, the user asks for z+.
    await place('x+');
    await liveShows(page, 'x+');
    await card(page, 'z+').getByRole('button', { name: 'Capture z+' }).click();
    const wrong = card(page, 'z+').locator('.error-box');
    await wrong.waitFor({ timeout: 20000 });
    assert.match(await wrong.textContent(), /x\+ is up, not z\+/);
    assert.match(await wrong.locator('.error-hint').textContent(), /What to do: turn the device/);
    assert.equal(await card(page, 'z+').getAttribute('data-state'), 'failed');
    assert.match(await card(page, 'z+').locator('.face-status').textContent(), /Not captured/);

    // Solving before the faces are captured: the solver's refusal, at the Solve button.
    await page.getByRole('button', { name: 'Solve (both methods)' }).click();
    const solveError = page.locator('.solve-area .error-box[data-error="missingFace"]');
    await solveError.waitFor({ timeout: 30000 });
    assert.match(await solveError.textContent(), /Problem: faces x\+, x-, y\+, y-, z\+ and z- were not captured/);
    assert.match(await solveError.textContent(), /What to do: capture/);
    assert.equal(await page.locator('.solution').count(), 0, 'no solution is shown');
    assert.equal(await page.locator('.run-state').getAttribute('data-run-state'), 'collecting');

    let n = 0;
    for (const face of FACES) {
      await place(face);
      await liveShows(page, face);
      await card(page, face).getByRole('button', { name: `Capture ${face}` }).click();
      if (n === 3) {
        // Mid-run: three faces captured, the fourth capturing.
        await card(page, face).locator('.face-status', { hasText: 'Capturing' }).waitFor({ timeout: 20000 });
        await screenshot(page, 'sensor-accel');
      }
      await until(async () => (await card(page, face).getAttribute('data-state')) === 'captured', { timeoutMs: 30000, what: `${face} captured` });
      assert.match(await card(page, face).locator('.face-status').textContent(), /✓ Captured, \d+\.\d° from level/);
      n++;
      assert.equal(await page.locator('.face-count').getAttribute('data-captured'), String(n));
    }
    // The wrong face's error went with its capture.
    assert.equal(await card(page, 'z+').locator('.error-box').count(), 0);
    assert.equal(await page.locator('.run-state').getAttribute('data-run-state'), 'ready');
    assert.match(await page.locator('.run-state').textContent(), /Not solved yet/);
    // Honest progress: not full before the solution.
    const bar = page.locator('progress.run-progress');
    assert.ok(Number(await bar.getAttribute('value') ?? await bar.evaluate((b) => b.value)) < Number(await bar.evaluate((b) => b.max)));

    // Solve: both methods side by side.
    await page.getByRole('button', { name: 'Solve (both methods)' }).click();
    const shimmer = page.locator('.solution[data-method="shimmer"]');
    const best = page.locator('.solution[data-method="best"]');
    await best.locator('table.params-table').waitFor({ timeout: 60000 });
    await shimmer.locator('table.params-table').waitFor();
    assert.equal(await bar.evaluate((b) => b.value), await bar.evaluate((b) => b.max));
    // Quality figures with units, uncertainties for the best method, the change from the device.
    assert.ok(await shimmer.locator('tr[data-figure="norm_error_rms_pct"] td').textContent().then((t) => / %$/.test(t.trim())));
    assert.ok((await best.locator('tr[data-figure]').count()) > 3);
    assert.ok((await best.locator('.params-table .sd').count()) >= 9, 'the best method shows its uncertainties');
    await best.locator('table.moved-table').waitFor();
    // The best estimate was solved last: it is the application's parameters, not on the device.
    assert.equal(await best.getAttribute('data-applied'), 'true');
    assert.equal(await shimmer.getAttribute('data-applied'), 'false');
    const params = page.locator('.sensor-params');
    await params.locator('.differs-line[data-differs="true"]').waitFor();
    assert.match(await params.locator('.differs-line').textContent(), /Not on the device yet/);
    assert.ok((await params.locator('[data-testid="params-app"] td.differs').count()) > 0);
    assert.match(await params.locator('[data-testid="params-app"] td.differs').first().textContent(), /≠/);
    assert.equal(await page.locator('.run-state').getAttribute('data-run-state'), 'applied');
    await screenshot(page, 'sensor-solutions');

    // Apply the Shimmer method, then the best estimate again.
    await shimmer.getByRole('button', { name: 'Apply Shimmer method' }).click();
    await until(async () => (await shimmer.getAttribute('data-applied')) === 'true', { what: 'shimmer applied' });
    assert.equal(await best.getAttribute('data-applied'), 'false');
    const app = await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'app' });
    assert.equal(app.sensors[0].origin, 'shimmer');

    // Write the best estimate: applied, written, read back.
    await best.getByRole('button', { name: 'Write to device' }).click();
    await best.locator('.stored-note, .error-box').first().waitFor({ timeout: 60000 });
    assert.equal(await best.locator('.error-box').count(), 0, await best.innerText());
    await best.locator('.stored-note', { hasText: 'Stored on device ✓ (read back)' }).waitFor();
    assert.equal(await best.getAttribute('data-applied'), 'true');
    await params.locator('.differs-line[data-differs="false"]').waitFor();
    assert.equal(await params.locator('td.differs').count(), 0);
    assert.equal(await page.locator('.run-state').getAttribute('data-run-state'), 'stored');
    // What the page shows as the device's is what the device holds.
    const onDevice = (await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'device' })).sensors[0];
    const shownOffset = await params.locator('[data-testid="params-device"] td[data-param="offset"] .value').allTextContents();
    assert.deepEqual(shownOffset.map(Number), onDevice.parameters.offset);

    const violations = await axeViolations(page);
    assert.deepEqual(violations, []);
    assert.deepEqual(page.errors, []);
  } finally {
    await page.context().close();
  }
});

test('six faces by only moving the device (automatic capture, shuffled order)', async () => {
  const order = [...FACES].sort(() => Math.random() - 0.5);
  // The device already lies on the first face when the run starts: that one goes by itself too.
  await place(order[0]);
  const page = await openTab();
  try {
    assert.equal(await page.getByLabel('Automatic capture').isChecked(), true, 'automatic capture is on by default');
    await startRun(page);
    let n = 0;
    for (const face of order) {
      await place(face);
      await until(async () => (await card(page, face).getAttribute('data-state')) === 'captured', { timeoutMs: 30000, what: `${face} captured by itself (order ${order.join(' ')})` });
      n++;
      assert.equal(await page.locator('.face-count').getAttribute('data-captured'), String(n));
    }
    // An extra pose for the best method, by its button.
    await daemon.control.send('pose 0 25 -35 10');
    await daemon.control.send('wait-idle 0');
    await page.getByRole('button', { name: 'Capture a pose' }).click();
    await page.locator('.pose-count[data-pose-count="1"]').waitFor({ timeout: 30000 });
    await page.getByRole('button', { name: 'Solve (both methods)' }).click();
    await page.locator('.solution[data-method="best"] table.params-table').waitFor({ timeout: 60000 });
    // The same device solved again: the application holds the new best estimate; the device's
    // values from the first calibration may well be the same at its resolution (whole counts).
    await until(async () => (await page.locator('.solution[data-method="best"]').getAttribute('data-applied')) === 'true', { what: 'the best estimate applied' });
    assert.equal(await page.locator('.run-state').getAttribute('data-run-state'), 'applied');
    assert.match(await page.locator('.run-state').textContent(), /best estimate is the application’s parameters/);
    // The second calibration of this accelerometer: each solution says how far it moved from
    // the first.
    // What storing it costs, from the daemon's as_stored figures.
    assert.match(await page.locator('[data-testid="as-stored-best"]').textContent(), /^On the device \(whole counts and hundredths\) it reads [\d.]+ % RMS in magnitude and [\d.]+° in direction off this solution\.$/);
    const drift = page.locator('[data-testid="solution-drift-best"]');
    await drift.waitFor();
    assert.notEqual(await drift.getAttribute('data-drift'), 'none');
    assert.match(await drift.locator('caption').textContent(), /^Change from the previous calibration \(run \d+/);
    const bestOffset = await page.locator('[data-testid="solution-params-best"] td[data-param="offset"][data-i="0"] .value').textContent();
    // A reload finds both solutions again (the run's status keeps them), still applied.
    await page.reload();
    await page.locator('.solution[data-method="shimmer"] table.params-table').waitFor({ timeout: 20000 });
    await page.locator('.solution[data-method="best"] table.params-table').waitFor();
    assert.equal(await page.locator('[data-testid="solution-params-best"] td[data-param="offset"][data-i="0"] .value').textContent(), bestOffset);
    await until(async () => (await page.locator('.solution[data-method="best"]').getAttribute('data-applied')) === 'true', { what: 'the best estimate shown as applied after the reload' });
    assert.deepEqual(page.errors, []);
  } finally {
    await page.context().close();
  }
});

test('the wide-range accelerometer: a dropped link during a capture is said at its face, and the face is captured once the device is back', async () => {
  await place('y-');
  const page = await openPage(browser, `${daemon.url}#/device/sim-1/wrAccel`);
  try {
    await page.locator('#link-status[data-status="open"]').waitFor();
    await page.locator('.face-card').first().waitFor();
    assert.match(await page.locator('.sensor-run h2').textContent(), /wide-range accelerometer/);
    await startRun(page);
    // Automatic capture begins y- by itself; the link drops while it captures.
    await until(async () => (await card(page, 'y-').getAttribute('data-state')) === 'capturing', { timeoutMs: 20000, what: 'y- capturing' });
    await daemon.control.send('fault 0 drop');
    const error = card(page, 'y-').locator('.error-box');
    await error.waitFor({ timeout: 30000 });
    assert.match(await error.getAttribute('data-error'), /linkLost/);
    assert.match(await error.textContent(), /What to do: /);
    // The device reconnects by itself and the face is captured without a click.
    await until(async () => (await card(page, 'y-').getAttribute('data-state')) === 'captured', { timeoutMs: 60000, what: 'y- captured after the reconnection' });
    assert.equal(await card(page, 'y-').locator('.error-box').count(), 0);
    assert.deepEqual(page.errors, []);
  } finally {
    await page.context().close();
  }
});
