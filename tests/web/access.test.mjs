// The dashboard on a shared machine: a daemon that requires the token on loopback too
// (require_token_on_loopback, with a token_file) asks for it in the sign-in box; the token
// entered there opens the device list and is kept for the tab only, so a reload stays signed
// in and another tab asks again.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage } from './harness.mjs';

let browser;
let daemon;
after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

test('require_token_on_loopback: sign in on 127.0.0.1, see the devices, stay signed in across a reload', async () => {
  const token = 'shared-lab-pc-token-0123456789';
  daemon = await new Daemon({ devices: 2, token, tokenFile: true, args: ['--require-token-on-loopback'] }).start();
  browser = await launchBrowser();
  // Loopback is no exception any more: a call without the token is refused.
  const refused = await fetch(`${daemon.url}rpc`, {
    method: 'POST',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ jsonrpc: '2.0', id: 1, method: 'devices.list' }),
  });
  assert.equal(refused.status, 401);
  assert.equal((await daemon.rpc('server.info')).auth.token_required, true);

  const page = await openPage(browser, daemon.url);
  const dialog = page.locator('#signin');
  await dialog.waitFor({ state: 'visible' });
  assert.match(await dialog.textContent(), /requires a token/);
  assert.equal(await page.locator('article[data-device]').count(), 0, 'no device is shown before signing in');
  await page.fill('#signin-token', token);
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.locator('#link-status[data-status="open"]').waitFor({ timeout: 15000 });
  await page.locator('article[data-device="sim-1"]').waitFor();
  await page.locator('article[data-device="sim-2"]').waitFor();
  assert.equal(await dialog.isVisible(), false);
  assert.equal(await page.evaluate(() => sessionStorage.getItem('shimmercal.token')), token);
  assert.equal(await page.evaluate(() => localStorage.length), 0, 'the token is not kept beyond the tab');

  await page.reload();
  await page.locator('#link-status[data-status="open"]').waitFor({ timeout: 15000 });
  await page.locator('article[data-device="sim-2"]').waitFor();
  assert.equal(await dialog.isVisible(), false);

  // Another tab has its own session storage: it asks again.
  const other = await page.context().newPage();
  await other.goto(daemon.url);
  await other.locator('#signin').waitFor({ state: 'visible' });
  await other.close();

  const unexpected = page.errors.filter((e) => !/WebSocket connection to .* failed|status code: 401|401 \(Unauthorized\)/.test(e));
  assert.deepEqual(unexpected, []);
  await page.context().close();
});
