// The History view against the real daemon: a low-noise accelerometer run made over HTTP in
// the set-up (the emulator's control channel moves the device face by face) and solved
// several times, then a second run, so the list has more than a page and the newest runs a
// previous calibration to compare with; the view lists the runs with their
// quality and warnings, pages, filters, shows a run's detail, re-solves it with both methods
// beside the stored solution, and exports its recording as a .jsonl download.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

let daemon;
let browser;
const DEV = 'sim-1';
const SOLVES = 14; // more than the view's page of 12

async function call(method, params) {
  const r = await daemon.rpcOnce(method, params);
  assert.ok(r.result, `${method} ${JSON.stringify(params)}: ${JSON.stringify(r.error)}`);
  return r.result;
}
const status = () => call('calibration.status', { device: DEV, sensor: 'lnAccel' });

// Moves the device with a control command and waits until the run has seen it move and then
// rest for 1.5 s (the stream lags the emulator, so the run's own view is what counts), as
// tests/integration/run_motion.hpp does.
async function move(command) {
  let s = await until(async () => {
    const x = await status();
    return x.motion?.still ? x : null;
  }, { timeoutMs: 30000, intervalMs: 20, what: 'the device at rest before moving it' });
  const t0 = s.device_time_s;
  await daemon.control.send(command);
  await daemon.control.send('wait-idle 0');
  await until(async () => {
    s = await status();
    const m = s.motion;
    return m && m.last_moved_s > t0 && m.still && s.device_time_s - m.still_since_s >= 1.5;
  }, { timeoutMs: 60000, intervalMs: 20, what: `the run to see '${command}' end` });
}

before(async () => {
  daemon = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016'], fast: true }).start();
  await call('device.connect', { device: DEV });
  // Two runs: the first solved many times, the second once, so the newest entries have a
  // previous calibration from another run to be compared with.
  const sixFaces = async () => {
    await call('calibration.start', { device: DEV, sensor: 'lnAccel' });
    for (const face of ['x+', 'x-', 'y+', 'y-', 'z+', 'z-']) {
      await move(`face 0 ${face}`);
      const r = await call('calibration.beginStep', { device: DEV, sensor: 'lnAccel', step: face });
      assert.equal(r.completed, true, `${face}: ${JSON.stringify(r).slice(0, 300)}`);
    }
  };
  await sixFaces();
  // Each solve is a history entry: alternate the methods, the newest one best.
  for (let i = SOLVES - 1; i >= 1; i--) {
    await call('calibration.solve', { device: DEV, sensor: 'lnAccel', method: i % 2 === 0 ? 'best' : 'shimmer' });
  }
  await sixFaces();
  await call('calibration.solve', { device: DEV, sensor: 'lnAccel', method: 'best' });
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

const rows = (page) => page.locator('#history-table tbody tr');

test('the history lists the runs with their quality and warnings, pages, and shows a new run at once', async () => {
  const page = await openPage(browser, `${daemon.url}#/history`);
  await until(async () => (await rows(page).count()) === 12, { what: 'a first page of 12 runs' });
  const first = rows(page).first();
  assert.equal(await first.getAttribute('data-id'), String(SOLVES));
  assert.match(await first.textContent(), /LN accel/);
  assert.match(await first.textContent(), /±2 g/);
  assert.match(await first.textContent(), /Best estimate/);
  // The best method's headline figure and its warning (six faces only: fewPoses).
  assert.match(await first.locator('[data-figure="predicted_norm_error_rms_pct"]').textContent(), /\|g\| error \(predicted RMS\): [\d.e-]+ %/);
  await first.locator('[data-warning="fewPoses"]').waitFor();
  const second = rows(page).nth(1);
  assert.match(await second.textContent(), /Shimmer method/);
  assert.match(await second.locator('[data-figure="norm_error_rms_pct"]').textContent(), /\|g\| error RMS: [\d.e-]+ %/);
  assert.match(await page.locator('#history-summary').textContent(), /12 runs, newest first; older ones below/);

  // The older page.
  await page.getByRole('button', { name: 'Load older runs' }).click();
  await until(async () => (await rows(page).count()) === SOLVES, { what: `all ${SOLVES} runs` });
  assert.equal(await rows(page).last().getAttribute('data-id'), '1');
  assert.equal(await page.getByRole('button', { name: 'Load older runs' }).count(), 0, 'no button after the last page');

  // A run solved now (by another client) appears at the top by itself.
  await call('calibration.solve', { device: DEV, sensor: 'lnAccel', method: 'shimmer' });
  await until(async () => (await rows(page).first().getAttribute('data-id')) === String(SOLVES + 1), { what: 'the new run at the top' });
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('filters by device (in the URL) and sensor, and says so when nothing matches', async () => {
  const page = await openPage(browser, `${daemon.url}#/history`);
  await until(async () => (await rows(page).count()) === 12, { what: 'the first page' });
  await page.getByLabel('Device').selectOption(DEV);
  await page.waitForURL(/#\/history\/sim-1$/);
  await until(async () => (await rows(page).count()) === 12, { what: 'the runs of sim-1' });
  await page.getByLabel('Sensor').selectOption('gyro');
  await page.locator('#history-empty').getByText(/No solved runs of the gyroscope of .* yet/).waitFor();
  assert.equal(await page.locator('#history-table').isHidden(), true);
  await page.getByLabel('Sensor').selectOption('lnAccel');
  await until(async () => (await rows(page).count()) === 12, { what: 'the lnAccel runs again' });
  // Reloading keeps the device filter (the URL names it).
  await page.reload();
  await until(async () => (await rows(page).count()) === 12, { what: 'the runs after a reload' });
  assert.equal(await page.getByLabel('Device').inputValue(), DEV);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('a run\'s detail, re-solved with both methods beside the stored solution, and its recording exported', async () => {
  const page = await openPage(browser, `${daemon.url}#/history/${DEV}`);
  await until(async () => (await rows(page).count()) > 0, { what: 'the runs' });
  const id = await rows(page).first().getAttribute('data-id');
  await rows(page).first().getByRole('button', { name: `Details of run ${id}` }).click();
  const detail = page.locator('#history-detail');
  await detail.getByRole('heading', { name: new RegExp(`^Run ${id}: Low-noise accelerometer of `) }).waitFor();
  assert.equal(await detail.locator('[data-steps]').getAttribute('data-steps'), '6');
  assert.match(await detail.locator('[data-steps]').textContent(), /x\+ \(\d+ samples\), x- \(\d+ samples\)/);
  // Every quality figure with its description; the face |g| errors of six good faces are small.
  const face = detail.locator('#history-quality tr[data-figure="face_x+_norm_error_pct"]');
  assert.match(await face.textContent(), /calibrated \|g\| error on face x\+/);
  const faceErr = Number((await face.locator('td').textContent()).replace(/\s*%$/, ''));
  assert.ok(Math.abs(faceErr) < 0.1, `face x+ |g| error ${faceErr} %`);
  // The parameters: the KXRB5-2042's offsets are near 2047 counts.
  const offsets = (await detail.locator('.hist-params tbody tr').first().locator('td').allTextContents()).map((t) => Number(t.split(' ')[0]));
  assert.equal(offsets.length, 3);
  for (const o of offsets) assert.ok(Math.abs(o - 2047) < 200, `offset ${o}`);

  // Re-solve: three columns (stored, Shimmer, best), both solved, parameters that agree.
  await detail.getByRole('button', { name: 'Re-solve with both methods' }).click();
  const compare = detail.locator('#history-compare');
  await compare.waitFor({ timeout: 30000 });
  const heads = await compare.locator('.hist-compare-table thead th').allTextContents();
  assert.equal(heads.length, 4);
  assert.match(heads[1], /^Stored \(/);
  assert.equal(heads[2], 'Shimmer method, solved again');
  assert.equal(heads[3], 'Best estimate, solved again');
  assert.equal(await compare.locator('td[data-result="solved"]').count(), 3);
  const offsetRow = compare.locator('tbody tr', { hasText: 'Offset X (counts)' });
  const ox = (await offsetRow.locator('td').allTextContents()).map(Number);
  assert.equal(ox.length, 3);
  for (const v of ox) assert.ok(Math.abs(v - ox[0]) < 1, `offset X of the three columns: ${ox}`);
  await compare.locator('tbody tr', { hasText: 'calibrated |g| error on face x+' }).first().waitFor();
  await screenshot(page, 'history');

  // Export: a download of the recording, whose first line is its header.
  const [download] = await Promise.all([
    page.waitForEvent('download', { timeout: 30000 }),
    detail.getByRole('button', { name: 'Export recording (.jsonl)' }).click(),
  ]);
  // Named by the daemon (history.export): device, sensor, date and run.
  const recordingName = download.suggestedFilename();
  assert.match(recordingName, /sim-1/);
  assert.match(recordingName, /lnAccel/);
  assert.match(recordingName, new RegExp(`${id}\\D.*\\.jsonl$|${id}\\.jsonl$`));
  const file = readFileSync(await download.path(), 'utf8');
  const header = JSON.parse(file.slice(0, file.indexOf('\n')));
  assert.equal(header.format, 'shimmercal-recording/1');
  assert.equal(header.sensor, 'lnAccel');
  assert.equal(header.device.id, DEV);
  assert.ok(file.split('\n').some((l) => l.startsWith('{"type":"step","step":"z-"')), 'the recording holds the steps');
  await detail.getByText(`✓ Saved ${recordingName} (`).waitFor();

  // The solution as a parameter file: the stored parameters, the run's id as provenance.
  const [iniDownload] = await Promise.all([
    page.waitForEvent('download', { timeout: 30000 }),
    detail.getByRole('button', { name: 'Export parameters (.ini)' }).click(),
  ]);
  assert.match(iniDownload.suggestedFilename(), /\.ini$/);
  const ini = readFileSync(await iniDownload.path(), 'utf8');
  assert.match(ini, /^\[device\]$/m);
  assert.match(ini, /^\[lnAccel ±2 g\]$/m);
  assert.match(ini, new RegExp(`^history_id\\s*=\\s*${id}$`, 'm'));
  const iniOffsets = ini.match(/^offset\s*=\s*(.+)$/m)[1].trim().split(/\s+/).map(Number);
  for (let i = 0; i < 3; i++) assert.ok(Math.abs(iniOffsets[i] - offsets[i]) < 0.1, `offset ${i}: file ${iniOffsets[i]}, view ${offsets[i]}`);
  await detail.getByText(`✓ Saved ${iniDownload.suggestedFilename()}, a parameter file`).waitFor();

  // The second run compared with the first: the change from the previous calibration.
  const drift = detail.locator('[data-testid="history-drift"]');
  await drift.waitFor();
  assert.match(await drift.locator('caption').textContent(), /^Change from the previous calibration \(run \d+/);
  assert.notEqual(await drift.getAttribute('data-drift'), 'none');
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('a device without runs is said in words', async () => {
  const page = await openPage(browser, `${daemon.url}#/history/${DEV}`);
  await until(async () => (await rows(page).count()) > 0, { what: 'the runs' });
  await page.goto(`${daemon.url}#/history/nobody`);
  await page.locator('#history-empty').getByText(/No solved runs of nobody yet/).waitFor();
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('axe finds no serious or critical violation on the History view', async () => {
  const page = await openPage(browser, `${daemon.url}#/history`);
  await until(async () => (await rows(page).count()) > 0, { what: 'the runs' });
  await rows(page).first().getByRole('button', { name: /^Details of run/ }).click();
  await page.locator('#history-detail .hist-params').waitFor();
  await page.locator('#history-detail').getByRole('button', { name: 'Re-solve with both methods' }).click();
  await page.locator('#history-compare').waitFor({ timeout: 30000 });
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});
