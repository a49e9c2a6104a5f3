// What a long-running lab page lives through: a daemon restart mid-session, a device whose
// link drops, and a daemon that requires a token (sign-in, kept for the tab, never in a URL).
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations } from './harness.mjs';

let browser;
const daemons = [];
after(async () => {
  await browser?.close();
  for (const d of daemons) await d.dispose();
});

async function startDaemon(opts) {
  const d = await new Daemon(opts).start();
  daemons.push(d);
  browser = browser || await launchBrowser();
  return d;
}

test('a dropped device link is shown with its reason and recovers by itself', async () => {
  const daemon = await startDaemon({ devices: 1, profiles: ['shimmer3-ls016'] });
  const page = await openPage(browser, daemon.url);
  const card = page.locator('article[data-device="sim-1"]');
  await card.getByRole('button', { name: 'Connect', exact: true }).click();
  await card.locator('[data-state="connected"]').waitFor({ timeout: 20000 });
  await daemon.rpc('device.startStreaming', { device: 'sim-1' }).catch(() => {});
  await page.goto(`${daemon.url}#/device/sim-1`);
  await page.getByRole('button', { name: 'Start streaming' }).click();
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  await daemon.control.send('fault 0 drop');
  await page.locator('.device-head [data-state="reconnecting"]').waitFor({ timeout: 20000 });
  const reason = await page.locator('.device-head .reason').textContent();
  assert.ok(reason.trim().length > 0, 'a reconnecting device says why');
  await screenshot(page, 'device-reconnecting');
  // It comes back streaming without anyone clicking.
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 30000 });
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('a daemon restart mid-session: the page says so, reconnects and restores its view', async () => {
  const daemon = await startDaemon({ devices: 2, profiles: ['shimmer3-ls016'] });
  const page = await openPage(browser, `${daemon.url}#/device/sim-2`);
  await page.getByRole('button', { name: 'Connect', exact: true }).click();
  await page.locator('.device-head [data-state="connected"]').waitFor({ timeout: 20000 });
  await daemon.stop();
  await page.locator('#link-status[data-status="reconnecting"]').waitFor({ timeout: 15000 });
  assert.equal(await page.locator('#banner').isVisible(), true);
  assert.match(await page.locator('#banner').textContent(), /lost its connection/);
  await screenshot(page, 'daemon-restart');
  await daemon.start();
  await page.locator('#link-status[data-status="open"]').waitFor({ timeout: 30000 });
  assert.equal(await page.locator('#banner').isVisible(), false);
  // Still on the same view, the device shown again (the new daemon's, disconnected).
  assert.match(page.url(), /#\/device\/sim-2$/);
  await page.locator('.device-head [data-state="disconnected"]').waitFor({ timeout: 15000 });
  await page.getByRole('button', { name: 'Connect', exact: true }).click();
  await page.locator('.device-head [data-state="connected"]').waitFor({ timeout: 20000 });
  // The only console errors allowed are the browser's own reports of the refused sockets.
  const unexpected = page.errors.filter((e) => !/WebSocket connection to .* failed|ERR_CONNECTION_REFUSED/.test(e));
  assert.deepEqual(unexpected, []);
  await page.context().close();
});

test('with a token: a sign-in box, a wrong token refused in words, the right one kept for the tab only', async () => {
  const token = 'lab-token-0123456789abcdef';
  const daemon = await startDaemon({ devices: 1, token });
  const page = await openPage(browser, daemon.url);
  const dialog = page.locator('#signin');
  await dialog.waitFor({ state: 'visible' });
  assert.match(await dialog.textContent(), /requires a token/);
  assert.deepEqual(await axeViolations(page), []);
  await screenshot(page, 'signin');
  await page.fill('#signin-token', 'not-the-token-000000');
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.locator('#signin-why', { hasText: 'refused this token' }).waitFor({ timeout: 15000 });
  await page.fill('#signin-token', token);
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.locator('#link-status[data-status="open"]').waitFor({ timeout: 15000 });
  await page.locator('article[data-device="sim-1"]').waitFor();
  assert.equal(await dialog.isVisible(), false);
  assert.ok(!page.url().includes(token), 'the token is never in the URL');
  assert.equal(await page.evaluate(() => sessionStorage.getItem('shimmercal.token')), token);
  assert.equal(await page.evaluate(() => localStorage.length), 0);
  // A reload in the same tab signs in by itself.
  await page.reload();
  await page.locator('#link-status[data-status="open"]').waitFor({ timeout: 15000 });
  const unexpected = page.errors.filter((e) => !/WebSocket connection to .* failed|status code: 401|401 \(Unauthorized\)/.test(e));
  assert.deepEqual(unexpected, []);
  await page.context().close();
});
