// The gyroscope tab against the real daemon: the stationary step shown still and captured,
// each turn driven through the emulator's control channel while the dial counts up to 360°,
// the closure shown after the turn, an anticlockwise turn and a short turn ended by hand
// shown with their words and hints, and every required step done in the end.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until, sleep } from './harness.mjs';

let daemon;
let browser;
let page;

before(async () => {
  daemon = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016'] }).start();
  browser = await launchBrowser();
  page = await openPage(browser, `${daemon.url}#/device/sim-1/gyro`);
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

const panel = (step) => page.locator(`section.step-panel[data-step="${step}"]`);
const readout = (step) => panel(step).locator('.dial-readout');

// Samples the dial's readout while `during` runs; returns the angles seen.
async function watchDial(step, during) {
  const seen = [];
  let done = false;
  const watcher = (async () => {
    while (!done) {
      const t = await readout(step).textContent().catch(() => null);
      if (t) seen.push(Number.parseFloat(t));
      await sleep(150);
    }
  })();
  try {
    await during(seen);
  } finally {
    done = true;
    await watcher;
  }
  return seen;
}

// The run's view of the device settled still after a motion (the stream lags the emulator).
async function settled() {
  await daemon.control.send('wait-idle 0');
  const t = (await daemon.rpc('calibration.status', { device: 'sim-1', sensor: 'gyro' })).device_time_s;
  await until(async () => {
    const s = await daemon.rpc('calibration.status', { device: 'sim-1', sensor: 'gyro' });
    return s.motion.still && s.device_time_s > t + 1;
  }, { timeoutMs: 20000, what: 'the device still again' });
}

async function beginTurn(step) {
  await page.locator(`.motion-steps button[data-step="${step}"]`).click();
  await panel(step).getByRole('button', { name: /^Begin turn about/ }).click();
  await panel(step).getByRole('button', { name: 'End turn' }).waitFor();
  await until(async () => (await panel(step).locator('.live-message').textContent()).includes('turn the device'), { what: `${step} waiting for the turn` });
  await sleep(1200); // still before the turn: the offset and gravity reference
}

test('connect, start the run, and the steps are listed with their pictures', async () => {
  await page.locator('#link-status[data-status="open"]').waitFor();
  await page.locator('[data-action="connect"]').click();
  await page.locator('.device-head [data-state="connected"], .device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  const start = page.locator('[data-action="start-run"]');
  await until(async () => !(await start.isDisabled()), { what: 'Start calibration enabled' });
  await start.click();
  await until(async () => (await page.locator('.motion-steps button[data-step="rotate-x"]').textContent()).includes('to do'), { what: 'the steps to do' });
  for (const step of ['stationary', 'rotate-x', 'rotate-y', 'rotate-z', 'multi-pose']) {
    assert.equal(await page.locator(`.motion-steps button[data-step="${step}"]`).count(), 1);
  }
  // Each turn has its picture: the axis into the page and the clockwise arrow, described in words.
  await page.locator('.motion-steps button[data-step="rotate-y"]').click();
  const label = await panel('rotate-y').locator('svg.turn-picture').getAttribute('aria-label');
  assert.match(label, /looking along its \+y axis/);
  assert.match(label, /clockwise/);
  assert.match(await panel('rotate-y').textContent(), /clockwise as seen looking along \+y/);
  await page.locator('.motion-steps button[data-step="stationary"]').click();
  assert.deepEqual(page.errors, []);
});

test('the stationary step shows the device still, captures and completes', async () => {
  const p = panel('stationary');
  await p.getByRole('button', { name: 'Begin stationary' }).click();
  await p.locator('.still-indicator[data-still="true"]').waitFor();
  assert.match(await p.locator('.still-indicator').textContent(), /Still/);
  await until(async () => /hold still: capturing|stationary captured/.test(await p.textContent()), { what: 'capturing' });
  await p.locator('.step-result').waitFor({ timeout: 20000 });
  assert.match(await p.locator('.step-result').textContent(), /stationary captured: 5\.0 s still/);
  assert.match(await page.locator('.motion-steps button[data-step="stationary"]').textContent(), /done/);
  assert.deepEqual(page.errors, []);
});

test('a turn about x: the dial counts past 90° and 270° and the step ends by itself with its closure', async () => {
  await beginTurn('rotate-x');
  let shot = false;
  const seen = await watchDial('rotate-x', async (angles) => {
    const turn = daemon.control.send('turn 0 x 360 6');
    await until(async () => {
      const last = angles[angles.length - 1];
      if (!shot && last > 150 && last < 250) {
        shot = true;
        await screenshot(page, 'sensor-gyro');
      }
      return last > 300;
    }, { timeoutMs: 30000, what: 'the dial past 300°' });
    await turn;
  });
  assert.ok(seen.some((a) => a > 90 && a < 270), `the dial passed through the middle of the turn: ${seen.join(' ')}`);
  assert.ok(seen.some((a) => a > 270), `the dial passed 270°: ${seen.join(' ')}`);
  const result = panel('rotate-x').locator('.step-result');
  await result.waitFor({ timeout: 20000 });
  assert.match(await result.textContent(), /rotate-x: 3\d\d\.\d deg about x; closure \d+\.\d deg/);
  assert.equal(await result.locator('[data-figure="closure_deg"]').count(), 1);
  assert.match(await panel('rotate-x').locator('.offaxis-text').textContent(), /about y: [+−]\d+\.\d°, about z: [+−]\d+\.\d°/);
  assert.ok(shot, 'a screenshot mid-turn');
  assert.deepEqual(page.errors, []);
});

test('an anticlockwise turn is refused in words, with what to do', async () => {
  await settled();
  await beginTurn('rotate-y');
  const seen = await watchDial('rotate-y', async () => {
    await daemon.control.send('turn 0 -y 360 6');
    await panel('rotate-y').locator('.error-box').waitFor({ timeout: 30000 });
  });
  assert.ok(seen.some((a) => a < -90), `the dial ran backwards: ${seen.join(' ')}`);
  const box = panel('rotate-y').locator('.error-box');
  assert.match(await box.textContent(), /rotate-y was turned anticlockwise/);
  assert.match(await box.textContent(), /What to do: turn clockwise looking along \+y/);
  assert.match(await box.textContent(), /wrongTurnAxis/);
  assert.match(await page.locator('.motion-steps button[data-step="rotate-y"]').textContent(), /failed/);
  assert.deepEqual(page.errors, []);
});

test('the turns done right complete; a half turn ended by hand says it was too short', async () => {
  for (const [step, axis] of [['rotate-y', 'y'], ['rotate-z', 'z']]) {
    await settled();
    await beginTurn(step);
    await daemon.control.send(`turn 0 ${axis} 360 5`);
    await panel(step).locator('.step-result').waitFor({ timeout: 30000 });
    assert.equal(await panel(step).locator('.error-box').count(), 0);
    assert.match(await page.locator(`.motion-steps button[data-step="${step}"]`).textContent(), /done/);
  }
  assert.match(await page.locator('[id="run-info-gyro"]').textContent(), /every required step done/);

  // A repeat of rotate-z that stops half way and is ended with the button.
  await settled();
  await beginTurn('rotate-z');
  await daemon.control.send('turn 0 z 180 3');
  await daemon.control.send('wait-idle 0');
  await until(async () => Number.parseFloat(await readout('rotate-z').textContent()) > 150, { what: 'the half turn on the dial' });
  await panel('rotate-z').getByRole('button', { name: 'End turn' }).click();
  const box = panel('rotate-z').locator('.error-box');
  await box.waitFor();
  assert.match(await box.textContent(), /rotate-z turned only 1\d\d deg; a full turn of 360 deg is needed/);
  assert.match(await box.textContent(), /What to do: turn one full turn about z/);
  assert.match(await panel('rotate-z').textContent(), /earlier capture of this step is kept/);
  assert.deepEqual(page.errors, []);
});

test('multi-pose counts the poses live and ends with its button', async () => {
  await settled();
  await page.locator('.motion-steps button[data-step="multi-pose"]').click();
  const p = panel('multi-pose');
  await p.getByRole('button', { name: 'Begin multi-pose' }).click();
  await p.getByRole('button', { name: 'End multi-pose' }).waitFor();
  for (const command of ['hold 0 2.5', 'pose 0 50 0 0', 'hold 0 2.5', 'pose 0 50 45 0', 'hold 0 2.5', 'pose 0 0 45 70', 'hold 0 2.5',
    'pose 0 -40 10 140', 'hold 0 2.5']) await daemon.control.send(command);
  const counts = [];
  await until(async () => {
    counts.push(Number(await p.locator('output.pose-count').textContent()));
    return counts[counts.length - 1] >= 4;
  }, { timeoutMs: 45000, intervalMs: 250, what: 'four poses counted' });
  assert.ok(new Set(counts).size >= 3, `the pose count rose step by step: ${[...new Set(counts)].join(' ')}`);
  assert.equal(await p.locator('.pose-pips .pip.on').count(), counts[counts.length - 1]);
  await daemon.control.send('wait-idle 0');
  await p.getByRole('button', { name: 'End multi-pose' }).click();
  await p.locator('.step-result').waitFor({ timeout: 20000 });
  assert.match(await p.locator('.step-result').textContent(), /multi-pose: \d+ poses in \d+ s/);
  assert.match(await page.locator('.motion-steps button[data-step="multi-pose"]').textContent(), /done/);
  assert.deepEqual(page.errors, []);
});

test('axe finds no serious or critical violation on the gyroscope tab', async () => {
  await page.locator('.motion-steps button[data-step="rotate-x"]').click();
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
  await screenshot(page, 'sensor-gyro-done');
});
