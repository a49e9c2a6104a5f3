// Parameter files (.ini) from the dashboard against the real daemon: Save ALL to file is a
// download of the application's parameters; Load ALL from file fills the application (marked
// as differing from the device, which is not written); a sensor's tab loads only its sensor
// from an ALL file; a malformed file is refused with its line and nothing changes; a file of
// other chips is refused until the user confirms loading it anyway; implausible values on
// the device are said.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

let daemon;
let browser;
let page;
let saved; // the text Save ALL to file downloaded

before(async () => {
  // sim-1 has the new IMU chips; sim-2 the old ones (its files do not match sim-1's chips).
  daemon = await new Daemon({ devices: 2, profiles: ['shimmer3-ls016-newimu', 'shimmer3-ls016'] }).start();
  browser = await launchBrowser();
  page = await openPage(browser, `${daemon.url}#/device/sim-1/gyro`);
  await page.locator('#link-status[data-status="open"]').waitFor();
  await page.locator('button[data-action="connect"]', { hasText: 'Connect' }).click();
  await page.locator('.device-head [data-state="connected"], .device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
});

after(async () => {
  await page?.context().close();
  await browser?.close();
  await daemon?.dispose();
});

const appOf = async (sensor) => (await daemon.rpc('params.get', { device: 'sim-1', sensor, source: 'app' })).sensors[0];
const deviceOf = async (sensor) => (await daemon.rpc('params.get', { device: 'sim-1', sensor, source: 'device' })).sensors[0];

// The value line `key = ...` of section `[name ...]` in a parameter file's text.
function sectionOf(text, sensor) {
  const start = text.search(new RegExp(`^\\[${sensor} `, 'm'));
  assert.ok(start >= 0, `a [${sensor} …] section in\n${text}`);
  const next = text.slice(start + 1).search(/^\[/m);
  return { start, end: next < 0 ? text.length : start + 1 + next };
}
function withValue(text, sensor, key, value) {
  const { start, end } = sectionOf(text, sensor);
  const body = text.slice(start, end).replace(new RegExp(`^${key}\\s*=.*$`, 'm'), `${key} = ${value}`);
  return text.slice(0, start) + body + text.slice(end);
}
function lineOf(text, sensor, key) {
  const { start, end } = sectionOf(text, sensor);
  const at = start + text.slice(start, end).search(new RegExp(`^${key}\\s*=`, 'm'));
  return text.slice(0, at).split('\n').length;
}

// Picks `text` as the file in the chooser the button opens.
async function loadFile(button, name, text) {
  const [chooser] = await Promise.all([page.waitForEvent('filechooser'), button.click()]);
  await chooser.setFiles({ name, mimeType: 'text/plain', buffer: Buffer.from(text, 'utf8') });
}

test('Save ALL to file: a download of every sensor the application holds, readable as the format says', async () => {
  const [download] = await Promise.all([
    page.waitForEvent('download', { timeout: 20000 }),
    page.getByRole('button', { name: 'Save ALL to file' }).click(),
  ]);
  assert.match(download.suggestedFilename(), /\.ini$/);
  saved = readFileSync(await download.path(), 'utf8');
  assert.match(saved, /^\[device\]$/m);
  assert.match(saved, /^hardware\s*=\s*Shimmer3$/m);
  for (const s of ['lnAccel', 'wrAccel', 'gyro', 'mag']) sectionOf(saved, s);
  // The application holds the device's own values so far: the file says the same numbers.
  const gyro = await deviceOf('gyro');
  const { start, end } = sectionOf(saved, 'gyro');
  const offsets = saved.slice(start, end).match(/^offset\s*=\s*(.+)$/m)[1].trim().split(/\s+/).map(Number);
  assert.deepEqual(offsets, gyro.parameters.offset);
  await page.getByText(new RegExp(`^✓ Saved ${download.suggestedFilename().replace(/[.]/g, '\\.')}: \\d+ parameter sets`)).waitFor();
  assert.deepEqual(page.errors, []);
});

test('Load ALL from file fills the application, marked as differing, and writes nothing to the device', async () => {
  const before = await deviceOf('gyro');
  const edited = withValue(saved, 'gyro', 'offset', '11 -22 33.5');
  await loadFile(page.getByRole('button', { name: 'Load ALL from file…' }), 'edited.ini', edited);
  const report = page.locator('[data-testid="import-report"]');
  await report.waitFor();
  assert.match(await report.textContent(), /Loaded \d+ parameter sets? from edited\.ini into the application/);
  const gyroItem = report.locator('li[data-loaded^="gyro/"]');
  assert.equal(await gyroItem.getAttribute('data-active'), 'true');
  assert.match(await gyroItem.textContent(), /in use now; differs from the device/);

  const app = await appOf('gyro');
  assert.deepEqual(app.parameters.offset, [11, -22, 33.5]);
  assert.equal(app.differs_from_device, true);
  assert.deepEqual((await deviceOf('gyro')).parameters, before.parameters, 'the device was not written');

  // The gyroscope tab marks what differs until it is saved.
  const panel = page.locator('.sensor-params');
  await until(async () => (await panel.locator('.differs-line').getAttribute('data-differs')) === 'true', { what: 'the difference marked' });
  assert.match(await panel.locator('[data-testid="params-app"] td[data-param="offset"][data-i="2"]').textContent(), /33\.5/);
  assert.ok(await panel.locator('[data-testid="params-app"] td.differs').count() >= 3);
  await screenshot(page, 'parameter-file-loaded');
  assert.deepEqual(page.errors, []);
});

test('a malformed file is refused with its line and key, and changes nothing', async () => {
  const before = await appOf('gyro');
  const broken = withValue(saved, 'gyro', 'sensitivity', '65.5 zero 65.5');
  const line = lineOf(broken, 'gyro', 'sensitivity');
  await loadFile(page.locator('.sensor-params').getByRole('button', { name: 'Load from file…' }), 'broken.ini', broken);
  const box = page.locator('.sensor-params .error-box[data-error="invalidParameterFile"]');
  await box.waitFor();
  const words = await box.textContent();
  assert.match(words, /broken\.ini/);
  assert.match(words, new RegExp(`line ${line}\\b`));
  assert.match(words, /sensitivity/);
  assert.deepEqual((await appOf('gyro')).parameters, before.parameters, 'nothing changed');
  assert.deepEqual(page.errors, []);
});

test('a sensor tab loads only its sensor from an ALL file', async () => {
  const lnBefore = await appOf('lnAccel');
  const edited = withValue(withValue(saved, 'gyro', 'offset', '-5 6 -7'), 'lnAccel', 'offset', '1 2 3');
  await loadFile(page.locator('.sensor-params').getByRole('button', { name: 'Load from file…' }), 'all.ini', edited);
  const report = page.locator('.sensor-params [data-testid="import-report"]');
  await report.waitFor();
  assert.equal(await report.locator('li[data-loaded^="gyro/"]').count(), 1);
  assert.equal(await report.locator('li[data-loaded^="lnAccel/"]').count(), 0);
  assert.deepEqual((await appOf('gyro')).parameters.offset, [-5, 6, -7]);
  assert.deepEqual((await appOf('lnAccel')).parameters, lnBefore.parameters, 'the other sensors are left as they were');
  assert.deepEqual(page.errors, []);
});

test('a file of other chips is refused until the user confirms, then loaded', async () => {
  // sim-2's accelerometer file (old IMU chips) for sim-1 (new IMU chips).
  await daemon.rpc('device.connect', { device: 'sim-2' });
  const other = await daemon.rpc('params.exportIni', { device: 'sim-2', sensors: ['lnAccel'] });
  await daemon.rpc('device.disconnect', { device: 'sim-2' });
  await daemon.rpc('device.release', { device: 'sim-2' }).catch(() => {});
  const otherSet = (await daemon.rpc('params.get', { device: 'sim-2', sensor: 'lnAccel', source: 'device' })).sensors[0].parameters;
  const before = await appOf('lnAccel');

  await page.getByRole('tab', { name: 'Low-noise accelerometer' }).click();
  const panel = page.locator('.sensor-params');
  await panel.getByRole('button', { name: 'Load from file…' }).waitFor();

  // Declined: nothing loaded, and said so.
  page.once('dialog', (d) => {
    assert.match(d.message(), /other hardware/);
    d.dismiss();
  });
  await loadFile(panel.getByRole('button', { name: 'Load from file…' }), other.filename, other.text);
  await panel.getByText(`✓ ${other.filename} was not loaded: it is for other hardware.`).waitFor();
  assert.deepEqual((await appOf('lnAccel')).parameters, before.parameters);

  // Accepted: loaded with the override.
  page.once('dialog', (d) => d.accept());
  await loadFile(panel.getByRole('button', { name: 'Load from file…' }), other.filename, other.text);
  await panel.locator('[data-testid="import-report"] li[data-loaded^="lnAccel/"]').waitFor();
  assert.deepEqual((await appOf('lnAccel')).parameters.offset, otherSet.offset);
  assert.deepEqual(page.errors, []);
});

test('Save to file on a sensor tab: that sensor only', async () => {
  const [download] = await Promise.all([
    page.waitForEvent('download', { timeout: 20000 }),
    page.locator('.sensor-params').getByRole('button', { name: 'Save to file' }).click(),
  ]);
  const text = readFileSync(await download.path(), 'utf8');
  sectionOf(text, 'lnAccel');
  for (const s of ['wrAccel', 'gyro', 'mag']) assert.doesNotMatch(text, new RegExp(`^\\[${s} `, 'm'));
  assert.deepEqual(page.errors, []);
});

test('implausible values stored on the device are said, not used as a calibration', async () => {
  // The new-IMU firmware's defaults hold the ±8 g sensitivity in the ±4 g slot (docs/emulator.md).
  await page.locator('#cfg-range-wrAccel').selectOption({ label: '±4 g' });
  await page.getByRole('button', { name: 'Apply configuration' }).click();
  await page.getByText('✓ Configuration applied').waitFor({ timeout: 20000 });
  await page.getByRole('tab', { name: 'Wide-range accelerometer' }).click();
  const warning = page.locator('.sensor-params [data-testid="params-warnings"] li[data-warning="implausibleStoredParameters"]');
  await warning.first().waitFor({ timeout: 20000 });
  assert.match(await warning.first().textContent(), /±4 g/);
  assert.deepEqual(page.errors, []);
});

test('axe finds no serious or critical violation with an import report shown', async () => {
  assert.deepEqual(await axeViolations(page), []);
});
