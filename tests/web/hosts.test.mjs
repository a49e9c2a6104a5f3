// The Hosts view against two real daemons and a real Mosquitto started here: the page of host A
// shows both hosts and their devices from the broker's retained topics, and host B killed
// turns offline by its last will, its devices unreachable.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, writeFileSync, rmSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { Daemon, launchBrowser, openPage, screenshot, axeViolations, until, freePort } from './harness.mjs';

// On PATH, or where Debian's package puts it (/usr/sbin is not on every user's PATH).
function findMosquitto() {
  try {
    return execFileSync('sh', ['-c', 'command -v mosquitto'], { encoding: 'utf8' }).trim();
  } catch {
    return existsSync('/usr/sbin/mosquitto') ? '/usr/sbin/mosquitto' : null;
  }
}
const MOSQUITTO = findMosquitto();
const skip = MOSQUITTO ? false : 'mosquitto is not installed (scripts/setup installs it)';

let broker;
let brokerDir;
let brokerLog = '';
let hostA;
let hostB;
let browser;

before(async () => {
  if (skip) return;
  brokerDir = mkdtempSync(path.join(os.tmpdir(), 'shimmercal-web-mqtt-'));
  const port = await freePort();
  // Anonymous on loopback only; `user` keeps a root-run broker from dropping to "mosquitto".
  writeFileSync(path.join(brokerDir, 'mosquitto.conf'),
    `listener ${port} 127.0.0.1\nallow_anonymous true\npersistence false\nuser ${os.userInfo().username}\n`);
  broker = spawn(MOSQUITTO, ['-c', path.join(brokerDir, 'mosquitto.conf')], { stdio: ['ignore', 'pipe', 'pipe'] });
  broker.stderr.on('data', (b) => { brokerLog += b; });
  broker.stdout.on('data', (b) => { brokerLog += b; });
  const url = `mqtt://127.0.0.1:${port}`;
  const mqtt = (name) => ['--mqtt-url', url, '--host-name', name, '--mqtt-keepalive-s', '5'];
  hostA = await new Daemon({ devices: 2, profiles: ['shimmer3-ls016', 'shimmer3-ls016-newimu'], args: mqtt('bench-a') }).start();
  hostB = await new Daemon({ devices: 1, profiles: ['shimmer3-ls016'], args: mqtt('bench-b') }).start();
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await hostA?.dispose();
  await hostB?.dispose();
  broker?.kill('SIGTERM');
  if (brokerDir) rmSync(brokerDir, { recursive: true, force: true });
});

test('the Hosts view shows every host of the lab and follows one going offline', { skip }, async () => {
  const page = await openPage(browser, `${hostA.url}#/hosts`);
  await page.locator('#link-status[data-status="open"]').waitFor();
  const a = page.locator('article.host-card[data-host="bench-a"]');
  const b = page.locator('article.host-card[data-host="bench-b"]');
  await until(async () => (await a.locator('tbody tr').count()) === 2 && (await b.locator('tbody tr').count()) === 1,
    { timeoutMs: 20000, what: `both hosts with their devices (broker log: ${brokerLog.slice(-500)})` });
  assert.equal(await page.locator('article.host-card').count(), 2);
  for (const card of [a, b]) {
    assert.equal(await card.getAttribute('data-online'), 'true');
    assert.match(await card.textContent(), /shimmercald \S+ \(API /);
  }
  // A change on B reaches A's page through the broker: B's device connected shows its hardware.
  const connected = await hostB.rpcOnce('device.connect', { device: 'sim-1' });
  assert.ok(connected.result, JSON.stringify(connected.error));
  await b.locator('tr[data-device="sim-1"] [data-state="connected"], tr[data-device="sim-1"] [data-state="streaming"]').waitFor({ timeout: 20000 });
  await until(async () => /Shimmer3/.test(await b.locator('tr[data-device="sim-1"]').textContent()), { what: 'the hardware of bench-b sim-1' });
  assert.equal(await b.locator('a').getAttribute('href'), `http://127.0.0.1:${hostB.port}/`);
  assert.equal(await page.locator('#nav a[data-view="hosts"]').getAttribute('aria-current'), 'page');
  assert.deepEqual(await axeViolations(page), []);
  await screenshot(page, 'hosts');

  // Its last will, published by the broker once the keep-alive lapses.
  hostB.proc.kill('SIGKILL');
  await b.locator('[data-host-state="offline"]').waitFor({ timeout: 20000 });
  await b.locator('tr[data-device="sim-1"] [data-state="unreachable"]').waitFor();
  assert.match(await b.textContent(), /Offline \(connection lost\)/);
  assert.equal(await a.getAttribute('data-online'), 'true');
  assert.deepEqual(page.errors, []);
  await page.context().close();
});

test('without mqtt_url the Hosts view says how to join a lab', async () => {
  const alone = await new Daemon({ devices: 1 }).start();
  const own = await launchBrowser();
  try {
    assert.deepEqual(await alone.rpc('lab.hosts'), { enabled: false, hosts: [] });
    const page = await openPage(own, `${alone.url}#/hosts`);
    await page.getByText('set mqtt_url').waitFor();
    assert.equal(await page.locator('article.host-card').count(), 0);
    assert.deepEqual(page.errors, []);
  } finally {
    await own.close();
    await alone.dispose();
  }
});
