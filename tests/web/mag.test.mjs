// The magnetometer tab against the real daemon: a tumble through every orientation with the
// coverage filling (readout, map, 3D sphere), the arrow and the words naming what is still
// missing and changing as the sphere fills, the step ending by itself; a pose for the best
// method; a rotation ended too early refused with its hint; the sphere turned by keyboard;
// and the view without WebGL.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until, sleep } from './harness.mjs';

let daemon;
let browser;
let page;
let plain; // a browser without WebGL
let watcher; // its page, watching the run the first page holds

before(async () => {
  daemon = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016'] }).start();
  browser = await launchBrowser();
  page = await openPage(browser, `${daemon.url}#/device/sim-1/mag`);
});

after(async () => {
  await plain?.close();
  await browser?.close();
  await daemon?.dispose();
});

const rotation = () => page.locator('section.step-panel[data-step="rotate-xyz"]');

// A coarse picture of the 3D canvas: how many distinct colours, and a fingerprint.
const canvasLook = () => page.evaluate(() => {
  const c = document.querySelector('canvas.sphere-canvas');
  const small = document.createElement('canvas');
  small.width = 64;
  small.height = 40;
  const g = small.getContext('2d');
  g.drawImage(c, 0, 0, 64, 40);
  const d = g.getImageData(0, 0, 64, 40).data;
  const colours = new Set();
  let sum = 0;
  for (let i = 0; i < d.length; i += 4) {
    colours.add(`${d[i] >> 4},${d[i + 1] >> 4},${d[i + 2] >> 4}`);
    sum = (sum * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007;
  }
  return { colours: colours.size, sum };
});

async function settled() {
  await daemon.control.send('wait-idle 0');
  const t = (await daemon.rpc('calibration.status', { device: 'sim-1', sensor: 'mag' })).device_time_s;
  await until(async () => {
    const s = await daemon.rpc('calibration.status', { device: 'sim-1', sensor: 'mag' });
    return s.motion.still && s.device_time_s > t + 1;
  }, { timeoutMs: 30000, what: 'the device still again' });
}

test('connect and start: the rotation step shows the 3D sphere and the map', async () => {
  await page.locator('#link-status[data-status="open"]').waitFor();
  await page.locator('[data-action="connect"]').click();
  await page.locator('.device-head [data-state="connected"], .device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  const start = page.locator('[data-action="start-run"]');
  await until(async () => !(await start.isDisabled()), { what: 'Start calibration enabled' });
  await start.click();
  await until(async () => !(await rotation().getByRole('button', { name: 'Begin rotation' }).isDisabled()), { what: 'Begin rotation enabled' });
  assert.equal(await page.locator('canvas.sphere-canvas').count(), 1, 'WebGL works in this browser: the 3D view is there');
  assert.equal(await rotation().locator('svg.coverage-map rect.bin').count(), 100, 'the map has the daemon\'s 100 regions');
  // Where the field points now reaches the map from the live stream before the step begins.
  await until(async () => Number(await rotation().locator('svg.coverage-map .map-current').getAttribute('cx')) >= 0, { what: 'the field direction on the map' });
  assert.equal(await rotation().locator('output.readings').textContent(), '0', 'no readings before the rotation');
  assert.deepEqual(page.errors, []);
});

test('without WebGL the view says so in words and keeps the map, the figures and the missing list', async () => {
  plain = await launchBrowser({ args: ['--disable-3d-apis'] });
  watcher = await openPage(plain, `${daemon.url}#/device/sim-1/mag`);
  const panel = watcher.locator('section.step-panel[data-step="rotate-xyz"]');
  await panel.waitFor();
  await until(async () => /cannot show the 3D sphere \(WebGL 2 is not available\)/.test(await panel.textContent()), { what: 'the no-WebGL note' });
  assert.equal(await watcher.locator('canvas.sphere-canvas').count(), 0);
  assert.equal(await panel.locator('svg.coverage-map rect.bin').count(), 100);
  await until(async () => /Another client holds this device/.test(await watcher.locator('.motion').textContent()), { what: 'the watcher told who holds the device' });
  assert.ok(await panel.getByRole('button', { name: 'Begin rotation' }).isDisabled(), 'a watcher cannot begin a step');
  assert.deepEqual(watcher.errors, []);
});

test('a tumble fills the sphere; the arrow and the words follow what is missing; the step ends by itself', async () => {
  await rotation().getByRole('button', { name: 'Begin rotation' }).click();
  await rotation().getByRole('button', { name: 'End rotation' }).waitFor();
  await daemon.control.send('tumble 0 35');
  const seen = [];
  let shot = false;
  const t0 = Date.now();
  while (Date.now() - t0 < 70000) {
    const s = await page.evaluate(() => {
      const panel = document.querySelector('section.step-panel[data-step="rotate-xyz"]');
      return {
        coverage: Number.parseFloat(panel.querySelector('output.coverage-pct').dataset.coverage || 'NaN'),
        target: panel.querySelector('[data-arrow-target]').dataset.arrowTarget,
        words: panel.querySelector('[data-arrow-target]').textContent,
        missing: [...panel.querySelectorAll('.missing-list li:not(.none)')].map((li) => li.textContent),
        missingMarks: new Set([...panel.querySelectorAll('svg.coverage-map .pole-mark.missing')].map((m) => m.dataset.pole)).size,
        hatched: panel.querySelectorAll('svg.coverage-map rect.bin[data-level="0"]').length,
        done: Boolean(panel.querySelector('.step-result')),
        error: panel.querySelector('.error-box')?.textContent || '',
      };
    });
    seen.push(s);
    if (!shot && s.coverage >= 30 && s.coverage <= 60 && s.target) {
      shot = true;
      await screenshot(page, 'sensor-mag');
    }
    if (s.done || s.error) break;
    await sleep(300);
  }
  assert.ok(Number(await rotation().locator('output.readings').textContent()) > 300, 'the readings of the rotation are drawn');
  const coverages = seen.map((s) => s.coverage).filter(Number.isFinite);
  assert.ok(coverages.length > 5, 'coverage readouts seen');
  assert.ok(coverages[0] < 50 && Math.max(...coverages) >= 65, `the coverage readout rose: ${coverages.join(' ')}`);
  const pointed = seen.filter((s) => s.target);
  assert.ok(pointed.length > 0, 'the arrow pointed somewhere');
  for (const s of pointed) {
    // The arrow's target is one of the regions named missing at that moment (or an empty region).
    assert.ok(s.missing.includes(s.target) || (s.missing.length === 0 && s.target === 'the nearest empty region of the sphere'),
      `arrow target "${s.target}" among the missing: ${s.missing.join(', ')}`);
    assert.match(s.words, /^The arrow points to: /);
    assert.ok(s.missingMarks === s.missing.length, 'the map marks the missing axis directions');
  }
  assert.ok(pointed.some((s) => /axis pointing (up|down)|upside down|magnetic|the magnetic field/.test(s.target)), 'a region named in words');
  assert.ok(new Set(seen.map((s) => s.missing.join('|'))).size >= 2, 'the missing regions changed as the sphere filled');
  assert.ok(new Set(pointed.map((s) => s.target)).size >= 2 || seen.some((s) => !s.target && s.coverage > 60), 'the arrow moved on');
  const hatched = seen.map((s) => s.hatched);
  assert.ok(hatched[hatched.length - 1] < hatched.find((n) => n > 0), `fewer empty regions on the map: ${hatched.join(' ')}`);
  assert.ok(shot, 'a screenshot with the sphere partly covered');

  const last = seen[seen.length - 1];
  if (!last.done && !last.error) {
    await rotation().getByRole('button', { name: 'End rotation' }).click();
  }
  await rotation().locator('.step-result, .error-box').first().waitFor({ timeout: 30000 });
  const result = await rotation().locator('.step-result').textContent().catch(() => '');
  assert.match(result, /rotate-xyz: \d+ % of the sphere covered in \d+ s/);
  assert.match(await page.locator('.motion-steps button[data-step="rotate-xyz"]').textContent(), /done/);
  assert.match(await page.locator('[id="run-info-mag"]').textContent(), /every required step done/);
  // The 3D view drew the sphere (many colours, not a blank canvas).
  assert.ok((await canvasLook()).colours > 12, 'the sphere is drawn');
  assert.deepEqual(page.errors, []);
  // The watcher without WebGL followed the same rotation on its map.
  const w = watcher.locator('section.step-panel[data-step="rotate-xyz"]');
  assert.ok(Number.parseFloat(await w.locator('output.coverage-pct').getAttribute('data-coverage')) >= 65, 'the watcher saw the coverage');
  assert.ok(await w.locator('svg.coverage-map rect.bin[data-level="2"], svg.coverage-map rect.bin[data-level="3"]').count() >= 65);
  assert.match(await w.locator('.step-result').textContent(), /rotate-xyz: \d+ % of the sphere covered/);
  assert.deepEqual(watcher.errors, []);
  await screenshot(watcher, 'sensor-mag-nowebgl');
});

test('the sphere turns by keyboard', async () => {
  const viewport = rotation().locator('.sphere-viewport');
  await viewport.focus();
  const before = await canvasLook();
  await page.keyboard.press('ArrowLeft');
  await page.keyboard.press('ArrowUp');
  await until(async () => (await canvasLook()).sum !== before.sum, { timeoutMs: 5000, what: 'the view turned' });
  await page.keyboard.press('Home');
  assert.deepEqual(page.errors, []);
});

test('a pose for the best method, then a rotation ended too early is refused with what to do', async () => {
  await settled();
  await page.locator('.motion-steps button[data-step="pose"]').click();
  const posePanel = page.locator('section.step-panel[data-step="pose"]');
  await posePanel.getByRole('button', { name: 'Begin pose' }).click();
  await posePanel.locator('.step-result').waitFor({ timeout: 30000 });
  assert.equal(await posePanel.locator('output.pose-count').textContent(), '1');
  assert.match(await page.locator('.motion-steps button[data-step="pose"]').textContent(), /1 captured/);

  await page.locator('.motion-steps button[data-step="rotate-xyz"]').click();
  await rotation().getByRole('button', { name: 'Begin rotation' }).click();
  await rotation().getByRole('button', { name: 'End rotation' }).waitFor();
  await daemon.control.send('turn 0 z 120 3');
  await daemon.control.send('wait-idle 0');
  await sleep(1500);
  await rotation().getByRole('button', { name: 'End rotation' }).click();
  const box = rotation().locator('.error-box');
  await box.waitFor({ timeout: 20000 });
  assert.match(await box.textContent(), /poorCoverage|insufficientData/);
  assert.match(await box.textContent(), /What to do: /);
  assert.match(await rotation().textContent(), /earlier rotation of this run is kept/);
  assert.deepEqual(page.errors, []);
});

test('axe finds no serious or critical violation on the magnetometer tab', async () => {
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
  assert.deepEqual(await axeViolations(watcher), [], 'nor on the view without WebGL');
  await screenshot(page, 'sensor-mag-done');
});
