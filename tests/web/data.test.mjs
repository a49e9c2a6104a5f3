// The Data analysis view against the real daemon: connect and stream through the page, the raw
// and calibrated plots fill, the verification panel judges |g|, the gyroscope bias and the
// field length, the magnetometer circles are drawn, a dropped link freezes the plots with a
// note and they resume, a daemon restart is recovered from, and axe finds nothing serious.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until, sleep } from './harness.mjs';

let daemon;
let browser;

// Two old-IMU Shimmer3s: sim-1 keeps the calibration the firmware wrote (datasheet values),
// sim-2 gets the emulator's true parameters in the application.
before(async () => {
  daemon = await new Daemon({ devices: 2, profiles: ['shimmer3-ls016'] }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

async function call(method, params) {
  const r = await daemon.rpcOnce(method, params);
  assert.ok(r.result, `${method} ${JSON.stringify(params)}: ${JSON.stringify(r.error)}`);
  return r.result;
}

const samples = async (page) => Number(await page.locator('#data-received').getAttribute('data-samples'));

// Waits until the page has received `more` samples beyond what it had.
async function samplesRise(page, more = 20, what = 'samples') {
  const start = await samples(page);
  await until(async () => (await samples(page)) >= start + more, { timeoutMs: 20000, what: `${what} to rise past ${start + more}` });
}

// Pixels of a plot's canvas in the series' colours (the grid and axes are grey).
function colouredPixels(page, selector) {
  return page.evaluate((sel) => {
    const canvas = document.querySelector(sel);
    if (!canvas) return -1;
    const { data } = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height);
    let n = 0;
    for (let i = 0; i < data.length; i += 4) {
      const [r, g, b, a] = [data[i], data[i + 1], data[i + 2], data[i + 3]];
      if (a > 100 && Math.max(r, g, b) - Math.min(r, g, b) > 60) n++;
    }
    return n;
  }, selector);
}

function measured(row) {
  return row.locator('.verify-measured').textContent();
}

test('connect and stream from the page; the raw and the calibrated plots receive points', async () => {
  const page = await openPage(browser, `${daemon.url}#/data/sim-1`);
  await page.locator('#link-status[data-status="open"]').waitFor();
  const notice = page.locator('#stream-notice');
  await notice.getByText('is disconnected').waitFor();
  await notice.getByRole('button', { name: 'Start streaming' }).click();
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  assert.equal(await notice.textContent(), '', 'the notice goes once the device streams');

  // Raw: four plots in counts, filling.
  for (const sensor of ['lnAccel', 'wrAccel', 'gyro', 'mag']) {
    await page.locator(`.data-plot[data-sensor="${sensor}"] figcaption`).getByText('(counts)').waitFor();
  }
  await samplesRise(page, 30, 'raw samples');
  assert.match(await page.locator('#data-received').textContent(), /raw samples received · 51\.2 samples\/s/);
  const plot = page.locator('.data-plot[data-sensor="gyro"]');
  await until(async () => Number(await plot.getAttribute('data-points')) > 20, { what: 'gyro points drawn' });
  await until(async () => (await colouredPixels(page, '.data-plot[data-sensor="gyro"] canvas')) > 200, { what: 'the gyro plot\'s lines drawn' });
  assert.match(await plot.locator('.plot-legend').textContent(), /X [+−]\d+ counts.*Y [+−]\d+ counts.*Z [+−]\d+ counts/);

  // Calibrated: the same plots in physical units.
  await page.getByRole('radio', { name: 'Calibrated' }).check();
  await page.locator('.data-plot[data-sensor="lnAccel"] figcaption').getByText('(m/s²)').waitFor();
  await page.locator('.data-plot[data-sensor="gyro"] figcaption').getByText('(°/s)').waitFor();
  await page.locator('.data-plot[data-sensor="mag"] figcaption').getByText('(Ga)').waitFor();
  await until(async () => /calibrated samples received/.test(await page.locator('#data-received').textContent()), { what: 'the calibrated readout' });
  await samplesRise(page, 30, 'calibrated samples');
  await until(async () => Number(await page.locator('.data-plot[data-sensor="lnAccel"]').getAttribute('data-points')) > 20, { what: 'lnAccel points drawn' });
  await until(async () => (await colouredPixels(page, '.data-plot[data-sensor="lnAccel"] canvas')) > 200, { what: 'the calibrated plot\'s lines drawn' });
  // The device lies on its back (z up): calibrated lnAccel Z near +9.8 m/s².
  const legend = await page.locator('.data-plot[data-sensor="lnAccel"] .plot-legend').textContent();
  const z = Number(legend.match(/Z ([+−][\d.]+) m\/s²/)[1].replace('−', '-'));
  assert.ok(z > 8.5 && z < 11.5, `calibrated lnAccel Z ${z} m/s² with the +z axis up`);

  // The verification panel with the firmware's datasheet calibration. Tolerance 10 %: the
  // emulated unit's true errors are drawn like a real unit's (gain SD 2 %, offset SD 40 counts,
  // about 0.5 m/s² per axis on the KXRB5-2042's 83 counts per m/s²), so datasheet values are
  // a few % off (this seed: about +5.6 %); a stream in counts, g or the wrong axes would be far
  // outside it. The panel must also say which verdict, in words.
  const row = page.locator('tr[data-check="lnAccel-g"]');
  await until(async () => /m\/s²/.test(await measured(row)), { timeoutMs: 20000, what: 'a |g| figure' });
  const g = Number((await measured(row)).match(/^([\d.]+) m\/s²/)[1]);
  assert.ok(Math.abs(g - 9.81) / 9.81 < 0.10, `|g| ${g} m/s² within 10 % of 9.81`);
  const verdict = await row.locator('.verify-verdict').getAttribute('data-result');
  assert.equal(verdict, Math.abs(g - 9.81) / 9.81 <= 0.01 ? 'pass' : 'attention');
  assert.match(await row.locator('.verify-verdict').textContent(), verdict === 'pass' ? /✓ Pass/ : /⚠ Needs attention/);
  assert.match(await row.textContent(), /on each face so far: z\+/);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('with the true parameters on the device the verification passes and the circles are drawn', async () => {
  // Set-up over HTTP: connect sim-2, write the emulator's true parameters at the current
  // ranges to the device (with no parameters of its own, the application uses the device's,
  // and so does the calibrated stream), start streaming.
  const device = await call('device.connect', { device: 'sim-2' });
  const truth = await daemon.control.send('truth 1');
  for (const sensor of ['lnAccel', 'wrAccel', 'gyro', 'mag']) {
    const code = device.ranges[sensor].code;
    const t = truth.sensors[sensor].ranges.find((x) => x.code === code);
    assert.ok(t, `truth of ${sensor} at range code ${code}`);
    await call('params.writeToDevice', { device: 'sim-2', sensor, range_code: code, parameters: { offset: t.offset, sensitivity: t.sensitivity, alignment: t.alignment } });
  }
  await call('device.startStreaming', { device: 'sim-2' });

  const page = await openPage(browser, `${daemon.url}#/data/sim-2`);
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await page.getByRole('radio', { name: 'Calibrated' }).check();
  await page.getByLabel('Time window').selectOption('30');
  await page.locator('#verify-params').getByText('LN accel stored values at ±2 g').waitFor();

  // |g| at rest within 0.8 %, with the verdict Pass, for both accelerometers. The device
  // stores whole counts of sensitivity: rounding 81-84 counts per m/s² (the KXRB5-2042) moves
  // |g| by up to 0.6 %; the noise of 1.5 s of samples is 0.02 %. Datasheet values are 5 % off
  // on this unit (the first test), so a stream that ignored the written values would fail.
  for (const s of ['lnAccel', 'wrAccel']) {
    const row = page.locator(`tr[data-check="${s}-g"]`);
    await until(async () => (await row.locator('.verify-verdict').getAttribute('data-result')) === 'pass', { timeoutMs: 20000, what: `${s} |g| to pass` });
    const text = await measured(row);
    const dev = Number(text.match(/\(([+−][\d.]+) %\)/)[1].replace('−', '-'));
    assert.ok(Math.abs(dev) < 0.8, `${s} |g| ${text}`);
    assert.match(await row.locator('.verify-verdict').textContent(), /✓ Pass/);
  }
  // The gyroscope's bias at rest: every axis within 0.1 °/s (noise 0.05 °/s per sample).
  const bias = page.locator('tr[data-check="gyro-bias"]');
  await until(async () => (await bias.locator('.verify-verdict').getAttribute('data-result')) === 'pass', { timeoutMs: 20000, what: 'the gyro bias to pass' });
  const axes = (await measured(bias)).match(/[+−][\d.]+/g).map((x) => Number(x.replace('−', '-')));
  assert.equal(axes.length, 3);
  for (const b of axes) assert.ok(Math.abs(b) < 0.1, `gyro bias ${axes} °/s`);
  await page.locator('.rest-indicator[data-rest="yes"]').waitFor();

  // Turned through every orientation, the field length stays flat: spread under 1.5 % (the
  // magnetometer's noise alone is about 0.4 %; datasheet values give several %).
  const flat = page.locator('tr[data-check="mag-flatness"]');
  assert.equal(await flat.locator('.verify-verdict').getAttribute('data-result'), 'waiting', 'a device at rest says nothing about flatness');
  await daemon.control.send('tumble 1 14');
  await page.locator('.rest-indicator[data-rest="no"]').waitFor({ timeout: 15000 });
  await until(async () => (await flat.locator('.verify-verdict').getAttribute('data-result')) !== 'waiting', { timeoutMs: 30000, what: 'a flatness verdict' });
  const spreadText = await measured(flat);
  const spread = Number(spreadText.match(/spread ([\d.]+) %/)[1]);
  assert.ok(spread < 1.5, `field spread ${spreadText}`);
  assert.equal(await flat.locator('.verify-verdict').getAttribute('data-result'), 'pass');
  await daemon.control.send('wait-idle 1', { timeoutMs: 60000 });

  // The circles: the three planes drawn from the calibrated field.
  for (const plane of ['XY', 'YZ', 'XZ']) {
    assert.ok(await colouredPixels(page, `.mag-circle[data-plane="${plane}"] canvas`) > 300, `${plane} circle drawn`);
    assert.match(await page.locator(`.mag-circle[data-plane="${plane}"] figcaption`).textContent(), /centre \([+−][\d.]+, [+−][\d.]+\) Ga, radius 0\.\d+ Ga/);
  }
  await page.locator('.rest-indicator[data-rest="yes"]').waitFor({ timeout: 20000 });
  await sleep(1000);
  await screenshot(page, 'data');
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('a dropped link freezes the plots with a note; they resume when the device streams again', async () => {
  const page = await openPage(browser, `${daemon.url}#/data/sim-1`);
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await samplesRise(page, 20, 'samples before the drop');
  // Record every note and frozen state the page shows (the reconnection takes about half a
  // second, faster than polling could be sure to see).
  await page.evaluate(() => {
    window.seen = [];
    const note = document.getElementById('data-link-note');
    const plots = document.getElementById('data-plots');
    const record = () => window.seen.push({ frozen: plots.dataset.frozen, note: note.hidden ? '' : note.textContent });
    new MutationObserver(record).observe(note, { childList: true, characterData: true, subtree: true, attributes: true });
    new MutationObserver(record).observe(plots, { attributes: true, attributeFilter: ['data-frozen'] });
  });
  await daemon.control.send('fault 0 drop');
  await until(() => page.evaluate(() => window.seen.some((s) => s.frozen === 'true' && /link to the device dropped/.test(s.note))),
    { timeoutMs: 20000, what: 'the frozen plots with their note' });
  await until(() => page.evaluate(() => window.seen.some((s) => s.frozen === 'false' && /restored it and the plots resumed/.test(s.note))),
    { timeoutMs: 30000, what: 'the plots to resume' });
  assert.equal(await page.locator('#data-plots').getAttribute('data-frozen'), 'false');
  await samplesRise(page, 20, 'samples after the drop');
  assert.ok(Number(await page.locator('.data-plot[data-sensor="gyro"]').getAttribute('data-points')) > 20);
  assert.match(await page.locator('#data-link-note').textContent(), /The link dropped at .* for [\d.]+ s; the daemon restored it/);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('axe finds no serious or critical violation on the Data view', async () => {
  const page = await openPage(browser, `${daemon.url}#/data/sim-2`);
  await page.locator('.data-plot[data-sensor="mag"] canvas').waitFor({ timeout: 20000 });
  await page.locator('tr[data-check="gyro-bias"]').waitFor();
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('after a daemon restart the view subscribes again and the plots resume', async () => {
  const page = await openPage(browser, `${daemon.url}#/data/sim-1`);
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await samplesRise(page, 20, 'samples before the restart');
  await daemon.restart();
  // The emulated devices start again disconnected: the page offers to start streaming.
  const notice = page.locator('#stream-notice');
  await notice.getByText('is disconnected').waitFor({ timeout: 30000 });
  await notice.getByRole('button', { name: 'Start streaming' }).click();
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await samplesRise(page, 20, 'samples after the restart');
  assert.equal(await page.locator('#data-plots').getAttribute('data-frozen'), 'false');
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('parameters the application holds but has not written are what the calibrated stream applies', async () => {
  // sim-2 streams with its true gyroscope parameters on the device. A gyroscope offset
  // entered by hand, 10 °/s off on every axis, is not written to the device: the verification
  // must judge it (so a fresh calibration can be checked before it is stored) and say so.
  const device = await call('device.connect', { device: 'sim-2' });
  const truth = (await daemon.control.send('truth 1')).sensors.gyro.ranges.find((x) => x.code === device.ranges.gyro.code);
  const gyro = { offset: truth.offset, sensitivity: truth.sensitivity, alignment: truth.alignment };
  await call('params.writeToDevice', { device: 'sim-2', sensor: 'gyro', parameters: gyro });
  await call('device.startStreaming', { device: 'sim-2' });
  const offset = gyro.offset.map((o, i) => o + 10 * gyro.sensitivity[i]);
  await call('params.set', { device: 'sim-2', sensor: 'gyro', parameters: { ...gyro, offset } });
  const page = await openPage(browser, `${daemon.url}#/data/sim-2`);
  await page.getByRole('radio', { name: 'Calibrated' }).check();
  await page.locator('#verify-params').getByText("Gyro the application's values (entered by hand)").waitFor({ timeout: 15000 });
  assert.match(await page.locator('#verify-params [data-pending]').getAttribute('data-pending'), /Gyro/);
  const bias = page.locator('tr[data-check="gyro-bias"]');
  await until(async () => (await bias.locator('.verify-verdict').getAttribute('data-result')) === 'attention', { timeoutMs: 20000, what: 'the gyro bias to need attention' });
  const axes = (await measured(bias)).match(/[+−][\d.]+/g).map((x) => Math.abs(Number(x.replace('−', '-'))));
  // 10 °/s on every sensor axis, turned into the case frame by the (nearly orthogonal) alignment.
  for (const b of axes) assert.ok(Math.abs(b - 10) < 1, `a 10 °/s offset entered by hand reads ${axes} °/s`);
  // Back to the device's values: the bias passes again.
  await call('params.set', { device: 'sim-2', sensor: 'gyro', parameters: gyro });
  await until(async () => (await bias.locator('.verify-verdict').getAttribute('data-result')) === 'pass', { timeoutMs: 20000, what: 'the gyro bias to pass again' });
  assert.deepEqual(page.errors, []);
  await page.context().close();
});
