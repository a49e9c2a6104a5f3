// The parameters panel of a sensor's tab against the real daemon: the application's values
// beside the device's, manual entry (a value the daemon refuses, shown at its field, and a
// valid one), the difference marked until saved, save with its read-back, a write whose
// read-back fails, and load from the device.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

let daemon;
let browser;
let page;

before(async () => {
  daemon = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016-newimu'] }).start();
  browser = await launchBrowser();
  page = await openPage(browser, `${daemon.url}#/device/sim-1/lnAccel`);
  await page.locator('#link-status[data-status="open"]').waitFor();
  await page.locator('button[data-action="connect"]', { hasText: 'Connect' }).click();
  await page.locator('.device-head [data-state="connected"], .device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
});

after(async () => {
  await page?.context().close();
  await browser?.close();
  await daemon?.dispose();
});

const panel = () => page.locator('.sensor-params');
const appCell = (kind, i, j) => panel().locator(`[data-testid="params-app"] td[data-param="${kind}"][data-i="${i}"]${j === undefined ? '' : `[data-j="${j}"]`}`);
const deviceCell = (kind, i, j) => panel().locator(`[data-testid="params-device"] td[data-param="${kind}"][data-i="${i}"]${j === undefined ? '' : `[data-j="${j}"]`}`);
const field = (label) => panel().getByLabel(label, { exact: true });

async function openForm() {
  const edit = panel().getByRole('button', { name: 'Enter parameters by hand…' });
  if ((await edit.getAttribute('aria-expanded')) !== 'true') await edit.click();
  await panel().locator('form.manual-entry').waitFor();
}

test('the application beside the device, at the device resolution, in the manual units', async () => {
  await appCell('offset', 0).waitFor();
  const device = (await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'device' })).sensors[0];
  assert.equal(Number(await deviceCell('offset', 0).locator('.value').textContent()), device.parameters.offset[0]);
  assert.equal(Number(await deviceCell('sensitivity', 2).locator('.value').textContent()), device.parameters.sensitivity[2]);
  assert.equal(Number(await deviceCell('alignment', 0, 1).locator('.value').textContent()), device.parameters.alignment[0][1]);
  assert.match(await panel().locator('[data-testid="params-app"]').textContent(), /counts per m\/s²/);
  assert.match(await panel().locator('.params-info').textContent(), /±2 g.*device’s own values/);
  assert.equal(await panel().locator('.differs-line').getAttribute('data-differs'), 'false');
  assert.equal(await panel().locator('td.differs').count(), 0);
  assert.equal(await panel().getByRole('button', { name: 'Save to device' }).isDisabled(), true, 'nothing to save');
});

test('manual entry: a refused value is shown at its field, a valid one goes into the application, marked until saved', async () => {
  await openForm();
  assert.equal(await field('x (Offset x)').inputValue(), '2253', 'the form starts from the application’s values');

  // Not a number: said at the field before anything is sent.
  await field('y (Offset y)').fill('twelve');
  await panel().getByRole('button', { name: 'Set in the application' }).click();
  const offsetError = panel().locator('fieldset.entry-offset .field-error .error-box');
  await offsetError.waitFor();
  assert.match(await offsetError.textContent(), /offset y: “twelve” is not a number/);
  assert.equal(await field('y (Offset y)').getAttribute('aria-invalid'), 'true');
  await field('y (Offset y)').fill('2253');

  // A zero sensitivity: the daemon refuses it (invalidParameters) and the page says so there.
  await field('x (Sensitivity x)').fill('0');
  await panel().getByRole('button', { name: 'Set in the application' }).click();
  const sensError = panel().locator('fieldset.entry-sensitivity .field-error .error-box');
  await sensError.waitFor();
  assert.match(await sensError.textContent(), /sensitivity of axis x is zero/);
  assert.match(await sensError.locator('.error-hint').textContent(), /What to do:/);
  assert.match(await sensError.locator('.error-code').textContent(), /invalidParameters/);
  assert.equal(await field('x (Sensitivity x)').getAttribute('aria-invalid'), 'true');
  assert.equal(await panel().locator('fieldset.entry-offset .error-box').count(), 0, 'the earlier error went');
  const unchanged = await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'app' });
  assert.equal(unchanged.sensors[0].origin, 'device', 'nothing was set');

  // Valid values.
  await field('x (Sensitivity x)').fill('91.5');
  await field('x (Offset x)').fill('2100');
  await panel().getByRole('button', { name: 'Set in the application' }).click();
  await panel().locator('form.manual-entry').waitFor({ state: 'hidden' });
  await panel().locator('.differs-line[data-differs="true"]').waitFor();
  assert.match(await panel().locator('.differs-line').textContent(), /Not on the device yet/);
  assert.equal(await appCell('offset', 0).locator('.value').textContent(), '2100');
  assert.match(await appCell('offset', 0).getAttribute('class'), /differs/);
  assert.match(await appCell('offset', 0).textContent(), /≠/);
  assert.match(await deviceCell('offset', 0).getAttribute('class'), /differs/);
  // 91.5 is stored as 92 (whole counts), the same as the device: not marked.
  assert.equal(await appCell('sensitivity', 0).getAttribute('class'), null);
  assert.equal(await appCell('offset', 1).getAttribute('class'), null);
  assert.match(await panel().locator('.params-info').textContent(), /Entered by hand/);
  const app = await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'app' });
  assert.equal(app.sensors[0].origin, 'manual');
  assert.equal(app.sensors[0].parameters.offset[0], 2100);
  assert.equal(app.sensors[0].differs_from_device, true);
  await screenshot(page, 'params-differ');
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
});

test('save to device: stored and read back, the marks go', async () => {
  await panel().getByRole('button', { name: 'Save to device' }).click();
  await panel().locator('.stored-line .stored-note').waitFor({ timeout: 60000 });
  assert.equal(await panel().locator('.stored-line').textContent(), 'Stored on device ✓ (read back)');
  assert.equal(await panel().locator('.differs-line').getAttribute('data-differs'), 'false');
  assert.equal(await panel().locator('td.differs').count(), 0);
  assert.equal(await deviceCell('offset', 0).locator('.value').textContent(), '2100');
  const device = (await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'device' })).sensors[0];
  assert.equal(device.parameters.offset[0], 2100);
});

test('a write whose read-back differs is an error, never "stored"', async () => {
  await openForm();
  await field('z (Offset z)').fill('2300');
  await panel().getByRole('button', { name: 'Set in the application' }).click();
  await panel().locator('.differs-line[data-differs="true"]').waitFor();
  assert.equal(await panel().locator('.stored-line .stored-note').count(), 0, 'new values are not stored yet');
  await daemon.control.send('fault 0 bad-write');
  await panel().getByRole('button', { name: 'Save to device' }).click();
  const error = panel().locator('.outcome .error-box');
  await error.waitFor({ timeout: 60000 });
  assert.match(await error.textContent(), /read back differ/);
  assert.match(await error.textContent(), /What to do: write them again/);
  assert.match(await error.locator('.error-code').textContent(), /writeVerifyFailed/);
  assert.equal(await panel().locator('.stored-line .stored-note').count(), 0);
  assert.equal(await panel().locator('.differs-line').getAttribute('data-differs'), 'true');
});

test('load from device: the application takes the values the device holds', async () => {
  page.once('dialog', (d) => d.accept());
  await panel().getByRole('button', { name: 'Load from device' }).click();
  await panel().locator('.outcome .ok-note', { hasText: 'Loaded from the device' }).waitFor({ timeout: 30000 });
  await panel().locator('.differs-line[data-differs="false"]').waitFor();
  assert.equal(await panel().locator('td.differs').count(), 0);
  const device = (await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'device' })).sensors[0];
  const app = await daemon.rpc('params.get', { device: 'sim-1', sensor: 'lnAccel', source: 'app' });
  assert.deepEqual(app.sensors[0].parameters.offset, device.parameters.offset);
  assert.equal(await appCell('offset', 2).locator('.value').textContent(), String(device.parameters.offset[2]));
  assert.deepEqual(page.errors, []);
});

test('the gyroscope tab has its own units', async () => {
  await page.locator('#tab-gyro').click();
  await page.locator('.sensor-params [data-testid="params-app"]').waitFor();
  assert.match(await page.locator('.sensor-params [data-testid="params-app"]').textContent(), /counts per °\/s/);
  assert.deepEqual(page.errors, []);
});
