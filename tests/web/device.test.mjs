// The Device view and the keyboard: configuration enabled only where the device accepts it,
// a range change applied and read back, every control reachable and operable by keyboard
// with a visible focus, and the Lab view readable on a tablet.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

let daemon;
let browser;

before(async () => {
  daemon = await new Daemon({ devices: 2, profiles: ['shimmer3-ls016', 'shimmer2r-bts12'] }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

test('configuration is enabled only while connected; a range change is applied and read back', async () => {
  const page = await openPage(browser, `${daemon.url}#/device/sim-1`);
  const gyroRange = page.locator('#cfg-range-gyro');
  await gyroRange.waitFor({ state: 'attached' });
  assert.equal(await gyroRange.isDisabled(), true, 'ranges cannot be chosen before the device is connected');
  assert.match(await page.locator('.device-head + .panel .note').first().textContent(), /Connect the device/);
  await page.getByRole('button', { name: 'Connect', exact: true }).click();
  await page.locator('.device-head [data-state="connected"]').waitFor({ timeout: 20000 });
  await until(async () => !(await gyroRange.isDisabled()), { what: 'the gyroscope range enabled' });
  // The choices are the chip's ranges, as the daemon lists them.
  const device = await daemon.rpc('device.get', { device: 'sim-1' });
  const labels = await gyroRange.locator('option').allTextContents();
  assert.deepEqual(labels, device.range_options.gyro.map((r) => r.label));
  const target = device.range_options.gyro.find((r) => r.full_scale === 1000);
  await gyroRange.selectOption(String(target.code));
  await page.getByRole('button', { name: 'Apply configuration' }).click();
  await page.getByText('Configuration applied').waitFor({ timeout: 20000 });
  const after = await daemon.rpc('device.get', { device: 'sim-1' });
  assert.equal(after.ranges.gyro.full_scale, 1000);
  assert.equal(await gyroRange.inputValue(), String(target.code));
  assert.deepEqual(await axeViolations(page), []);
  await screenshot(page, 'device');
  // A Shimmer2r has no accelerometer option; its view does not offer one.
  await page.goto(`${daemon.url}#/device/sim-2`);
  await page.getByRole('button', { name: 'Connect', exact: true }).click();
  await page.locator('.device-head [data-state="connected"]').waitFor({ timeout: 20000 });
  assert.equal(await page.locator('#cfg-accel-option').isVisible(), false);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('the keyboard reaches and operates the controls, with a visible focus', async () => {
  // The page of the test before held sim-1; its lease ends once the daemon has seen that
  // page's socket close, a moment after the page went.
  await until(async () => (await daemon.rpcOnce('device.connect', { device: 'sim-1' })).result, { what: 'sim-1 free to connect' });
  const page = await openPage(browser, `${daemon.url}#/lab`);
  await page.locator('article[data-device="sim-1"]').waitFor();
  // Tab through the page until the first card's Disconnect/Connect button has the focus.
  let reached = false;
  for (let i = 0; i < 60 && !reached; i++) {
    await page.keyboard.press('Tab');
    reached = await page.evaluate(() => {
      const el = document.activeElement;
      return Boolean(el && el.dataset.action && el.closest('[data-device="sim-1"]'));
    });
  }
  assert.ok(reached, 'a card button is reachable with Tab');
  const outline = await page.evaluate(() => getComputedStyle(document.activeElement).outlineStyle);
  assert.notEqual(outline, 'none', 'the focused control shows a focus ring');
  // Sensor tabs move with the arrow keys.
  await page.goto(`${daemon.url}#/device/sim-1/lnAccel`);
  await page.locator('#tab-lnAccel').focus();
  await page.keyboard.press('ArrowRight');
  await until(() => page.url().endsWith('#/device/sim-1/wrAccel'), { what: 'the next tab by ArrowRight' });
  await until(() => page.evaluate(() => document.activeElement?.id === 'tab-wrAccel'), { what: 'focus on the new tab' });
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('the Lab view on a tablet', async () => {
  const page = await openPage(browser, `${daemon.url}#/lab`, { viewport: { width: 768, height: 1024 } });
  await page.locator('article[data-device="sim-2"]').waitFor();
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
  assert.ok(overflow <= 0, `no horizontal scrolling on a tablet (overflow ${overflow} px)`);
  await screenshot(page, 'lab-tablet');
  await page.context().close();
});
