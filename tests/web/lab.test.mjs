// The Lab view against the real daemon: loads clean, lists the emulated devices, connects
// one, renders untrusted names as text, passes axe, and the served page has its CSP.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until } from './harness.mjs';

let daemon;
let browser;

before(async () => {
  daemon = await new Daemon({ devices: 3, profiles: ['shimmer3-ls016-newimu', 'shimmer3-ls016', 'shimmer2r-bts12'] }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

test('the dashboard is served with a strict Content-Security-Policy and the right types', async () => {
  const index = await fetch(daemon.url);
  assert.equal(index.status, 200);
  const csp = index.headers.get('content-security-policy');
  assert.match(csp, /script-src 'self'/);
  assert.doesNotMatch(csp, /unsafe-inline/);
  assert.match(index.headers.get('content-type'), /^text\/html/);
  const js = await fetch(`${daemon.url}js/main.js`);
  assert.match(js.headers.get('content-type'), /^text\/javascript/);
  const vendor = await fetch(`${daemon.url}vendor/uplot/uPlot.esm.js`);
  assert.equal(vendor.status, 200, 'uPlot is vendored into web/vendor by scripts/setup');
  assert.ok(js.headers.get('etag'));
});

test('the Lab view lists every device with its state, and connects one', async () => {
  const page = await openPage(browser, daemon.url);
  await page.locator('#link-status[data-status="open"]').waitFor();
  const cards = page.locator('article.device-card');
  await until(async () => (await cards.count()) === 3, { what: 'three device cards' });
  const card = page.locator('article[data-device="sim-1"]');
  await card.getByRole('button', { name: 'Connect', exact: true }).click();
  await card.locator('[data-state="connected"], [data-state="streaming"]').waitFor({ timeout: 20000 });
  await card.getByText('Shimmer3').first().waitFor();
  await card.locator('[data-lease="held"]').waitFor();
  assert.match(await card.locator('[data-lease]').textContent(), /this browser/);
  await card.locator('table.sensor-table tr[data-sensor="gyro"]').waitFor();
  await screenshot(page, 'lab');
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('a device name is shown as text, never run as HTML', async () => {
  const hostile = '<img src=x onerror="window.__pwned=1">';
  const added = await daemon.rpc('devices.add', { uri: 'tcp://127.0.0.1:9', name: hostile });
  const page = await openPage(browser, daemon.url);
  const card = page.locator(`article[data-device="${added.id}"]`);
  await card.waitFor();
  assert.equal(await card.locator('h2').textContent(), hostile);
  assert.equal(await card.locator('img').count(), 0);
  assert.equal(await page.evaluate(() => window.__pwned), undefined);
  await daemon.rpc('devices.remove', { device: added.id });
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('axe finds no serious or critical violation on the Lab view', async () => {
  const page = await openPage(browser, daemon.url);
  await page.locator('article.device-card').first().waitFor();
  const violations = await axeViolations(page);
  assert.deepEqual(violations, []);
  await page.context().close();
});
