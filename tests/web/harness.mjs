// The browser tests' harness: the real shimmercald with emulated Shimmers (--simulate) on
// loopback, its emulator control channel, Debian's Chromium driven by playwright-core, and
// artefacts (screenshots) written where CTest can keep them. Everything is bounded in time.
import { spawn } from 'node:child_process';
import { mkdtempSync, rmSync, mkdirSync, readFileSync, existsSync, copyFileSync, writeFileSync } from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

export const SOURCE_DIR = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
export const DAEMON = process.env.SHIMMERCAL_DAEMON || path.join(SOURCE_DIR, 'build/daemon/shimmercald');
export const ARTIFACTS = process.env.SHIMMERCAL_WEB_ARTIFACTS || path.join(SOURCE_DIR, 'build/tests/web/artifacts');
const CHROMIUM = process.env.SHIMMERCAL_CHROMIUM || '/usr/bin/chromium';

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

export async function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.once('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

// Polls `fn` until it returns a truthy value or `timeoutMs` passes (then throws `what`).
export async function until(fn, { timeoutMs = 15000, intervalMs = 100, what = 'condition' } = {}) {
  const end = Date.now() + timeoutMs;
  let last;
  while (Date.now() < end) {
    try {
      last = await fn();
      if (last) return last;
    } catch (e) {
      last = e;
    }
    await sleep(intervalMs);
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}${last instanceof Error ? `: ${last.message}` : ''}`);
}

// The emulator's control channel (docs/emulator.md): one command per line, one JSON reply
// line each, in order.
export class Control {
  constructor(port) {
    this.port = port;
    this.queue = [];
    this.buffer = '';
  }
  async open() {
    await until(() => new Promise((resolve) => {
      const s = net.connect(this.port, '127.0.0.1');
      s.once('connect', () => { this.socket = s; resolve(true); });
      s.once('error', () => resolve(false));
    }), { timeoutMs: 10000, what: `the emulator control port ${this.port}` });
    this.socket.setEncoding('utf8');
    this.socket.on('data', (chunk) => {
      this.buffer += chunk;
      let i;
      while ((i = this.buffer.indexOf('\n')) >= 0) {
        const line = this.buffer.slice(0, i);
        this.buffer = this.buffer.slice(i + 1);
        const waiter = this.queue.shift();
        if (waiter) waiter(line);
      }
    });
    return this;
  }
  // Sends a command; resolves with the parsed reply, rejects on {ok: false}.
  send(command, { timeoutMs = 120000 } = {}) {
    return new Promise((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error(`control command '${command}' got no reply`)), timeoutMs);
      this.queue.push((line) => {
        clearTimeout(timer);
        const reply = JSON.parse(line);
        if (reply.ok === false) reject(new Error(`control '${command}': ${reply.error?.message}`));
        else resolve(reply);
      });
      this.socket.write(`${command}\n`);
    });
  }
  close() {
    this.socket?.destroy();
  }
}

// The real daemon. `devices` emulated Shimmers (sim-1 ..), optional profiles, token (given as
// --token, or with `tokenFile` in a mode-0600 file given as --token-file), extra args.
export class Daemon {
  constructor({ devices = 1, profiles = [], token = null, tokenFile = false, fast = false, args = [], stateDir = null } = {}) {
    this.opts = { devices, profiles, token, tokenFile, fast, args };
    this.dir = mkdtempSync(path.join(os.tmpdir(), 'shimmercal-web-'));
    this.stateDir = stateDir || path.join(this.dir, 'state');
    this.logs = '';
  }

  async start() {
    this.port = this.port || await freePort();
    this.controlPort = this.controlPort || await freePort();
    const o = this.opts;
    const argv = ['--listen', `127.0.0.1:${this.port}`, '--state-dir', this.stateDir,
      '--web-root', path.join(SOURCE_DIR, 'web'), '--log-target', 'stderr', '--log-level', 'info',
      '--simulate', String(o.devices), '--simulate-control-port', String(this.controlPort)];
    if (o.profiles.length) argv.push('--simulate-profiles', o.profiles.join(','));
    if (o.token && o.tokenFile) {
      const file = path.join(this.dir, 'token');
      writeFileSync(file, `${o.token}\n`, { mode: 0o600 });
      argv.push('--token-file', file);
    } else if (o.token) argv.push('--token', o.token);
    if (o.fast) argv.push('--simulate-fast');
    argv.push(...o.args);
    this.proc = spawn(DAEMON, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
    const keep = (b) => { this.logs = (this.logs + b.toString()).slice(-200000); };
    this.proc.stdout.on('data', keep);
    this.proc.stderr.on('data', keep);
    this.exited = new Promise((resolve) => this.proc.once('exit', (code, signal) => resolve({ code, signal })));
    await until(async () => {
      if (this.proc.exitCode !== null) throw new Error(`shimmercald exited: ${this.logs.slice(-2000)}`);
      const r = await fetch(`${this.url}healthz`).catch(() => null);
      return r && r.ok;
    }, { timeoutMs: 20000, what: 'shimmercald /healthz' });
    this.control = await new Control(this.controlPort).open();
    return this;
  }

  get url() {
    return `http://127.0.0.1:${this.port}/`;
  }

  // JSON-RPC over POST /rpc, for test set-up and checks (the page itself uses the WebSocket).
  async rpc(method, params = {}) {
    const headers = { 'Content-Type': 'application/json' };
    if (this.opts.token) headers.Authorization = `Bearer ${this.opts.token}`;
    const r = await fetch(`${this.url}rpc`, { method: 'POST', headers, body: JSON.stringify({ jsonrpc: '2.0', id: 1, method, params }) });
    const body = await r.json();
    if (body.error) {
      const e = new Error(`${method}: ${body.error.message}`);
      e.rpc = body.error;
      throw e;
    }
    return body.result;
  }

  // JSON-RPC over an HTTP connection of its own, closed after the reply, so a lease the call
  // takes ends with it (rpc() goes through fetch's keep-alive pool, whose idle connection
  // keeps holding the device, and the next call may then get deviceBusy). Resolves with the
  // whole response ({result} or {error}).
  rpcOnce(method, params = {}, { timeoutMs = 150000 } = {}) {
    const body = JSON.stringify({ jsonrpc: '2.0', id: 1, method, params });
    const headers = { 'Content-Type': 'application/json', 'Content-Length': Buffer.byteLength(body), Connection: 'close' };
    if (this.opts.token) headers.Authorization = `Bearer ${this.opts.token}`;
    return new Promise((resolve, reject) => {
      const req = http.request({ host: '127.0.0.1', port: this.port, path: '/rpc', method: 'POST', agent: false, headers, timeout: timeoutMs }, (res) => {
        let data = '';
        res.setEncoding('utf8');
        res.on('data', (chunk) => { data += chunk; });
        res.on('end', () => {
          try {
            resolve(JSON.parse(data));
          } catch (e) {
            reject(new Error(`${method}: the reply is not JSON (${e.message})`));
          }
        });
      });
      req.on('timeout', () => req.destroy(new Error(`${method} got no reply within ${timeoutMs} ms`)));
      req.on('error', reject);
      req.end(body);
    });
  }

  // SIGTERM and wait; SIGKILL after 15 s.
  async stop() {
    if (!this.proc || this.proc.exitCode !== null) return;
    this.control?.close();
    this.proc.kill('SIGTERM');
    const timer = setTimeout(() => this.proc.kill('SIGKILL'), 15000);
    await this.exited;
    clearTimeout(timer);
  }

  // Stops and starts again on the same ports and state directory.
  async restart() {
    await this.stop();
    await this.start();
  }

  async dispose() {
    await this.stop();
    rmSync(this.dir, { recursive: true, force: true });
  }
}

// Headless Debian Chromium. Flags: no sandbox (root in CI), no network beyond loopback.
// `args`: more Chromium flags (e.g. --disable-3d-apis, a browser without WebGL).
export async function launchBrowser({ args = [] } = {}) {
  if (!existsSync(CHROMIUM)) throw new Error(`${CHROMIUM} is missing: run scripts/setup`);
  return chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--use-gl=swiftshader', '--enable-unsafe-swiftshader',
      '--ignore-gpu-blocklist', ...args],
    timeout: 30000,
  });
}

// A page that records console errors and uncaught exceptions; `errors` must stay empty.
export async function openPage(browser, url, { viewport = { width: 1366, height: 900 } } = {}) {
  const context = await browser.newContext({ viewport });
  const page = await context.newPage();
  page.errors = [];
  page.on('console', (m) => { if (m.type() === 'error') page.errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => page.errors.push(`pageerror: ${e.message}`));
  page.setDefaultTimeout(15000);
  await page.goto(url);
  return page;
}

// A screenshot as a test artefact; with SHIMMERCAL_UPDATE_SCREENSHOTS=1 also the committed
// copy under docs/images/.
export async function screenshot(page, name, options = {}) {
  mkdirSync(ARTIFACTS, { recursive: true });
  const file = path.join(ARTIFACTS, `${name}.png`);
  await page.screenshot({ path: file, fullPage: true, ...options });
  if (process.env.SHIMMERCAL_UPDATE_SCREENSHOTS === '1') {
    mkdirSync(path.join(SOURCE_DIR, 'docs/images'), { recursive: true });
    copyFileSync(file, path.join(SOURCE_DIR, 'docs/images', `${name}.png`));
  }
  return file;
}

// axe-core on the page: the serious and critical violations (should be none).
export async function axeViolations(page) {
  const source = readFileSync(path.join(SOURCE_DIR, 'node_modules/axe-core/axe.min.js'), 'utf8');
  // Evaluated through the DevTools protocol, which the page's CSP does not govern (an
  // injected <script> would be refused, as it should be).
  await page.evaluate(`${source};true`);
  const result = await page.evaluate(async () => {
    // eslint-disable-next-line no-undef
    const r = await axe.run(document, { resultTypes: ['violations'] });
    return r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.map((n) => n.target.join(' ')).slice(0, 5) }));
  });
  return result.filter((v) => v.impact === 'serious' || v.impact === 'critical');
}
