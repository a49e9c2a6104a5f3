// Responsiveness of the dashboard under load: eight emulated Shimmer3s streaming at 512 Hz,
// the Data view of one of them open with its raw plots (and the calibrated stream its
// verification panel and circles use), measured for 20 s in the page:
//
// - long tasks: PerformanceObserver('longtask') (every main-thread task over 50 ms); none may
//   last over 100 ms;
// - main-thread busy time: the renderer's own account of its main thread, from the DevTools
//   protocol (Performance.getMetrics): TaskDuration, the wall time of its tasks, asserted
//   under 35 % when the machine is not saturated (Linux CPU pressure "some" under 20 % over
//   the last 10 s, waited for up to a minute), since other work on the machine stretches
//   every task; and ThreadTime, its CPU time (which other work hardly changes), asserted
//   under 35 % in every case;
// - an idle probe in the page, printed only: timers set to expire at random moments report
//   how late they ran. It was meant as a second busy-time figure, but in headless Chromium
//   it reads 70-80 % even for an idle page on a machine that is not saturated (its timers are
//   woken late whatever the page does), so it measures the browser's timer wake-ups, not the
//   page.
// Figures and the command go into docs/performance.md ("Dashboard responsiveness").
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import os from 'node:os';
import { Daemon, launchBrowser, openPage, until, sleep } from './harness.mjs';

const DEVICES = 8;
const RATE_HZ = 512;
const MEASURE_S = 20;

let daemon;
let browser;

// How much of the time runnable threads wait for a CPU (Linux pressure stall information,
// the last 10 s), else the load average per core: the wall-clock figures include that wait,
// so they are taken once the machine is not saturated by other work (bounded wait).
function cpuPressure() {
  try {
    const line = readFileSync('/proc/pressure/cpu', 'utf8').split('\n').find((l) => l.startsWith('some'));
    return { kind: 'psi_some_avg10_pct', value: Number(line.match(/avg10=([\d.]+)/)[1]) };
  } catch {
    return { kind: 'load_per_core_pct', value: (100 * os.loadavg()[0]) / os.cpus().length };
  }
}
const QUIET_PRESSURE = 20;
async function quietEnough({ limit = QUIET_PRESSURE, waitS = 60 } = {}) {
  const end = Date.now() + waitS * 1000;
  let p = cpuPressure();
  while (p.value > limit && Date.now() < end) {
    await sleep(2000);
    p = cpuPressure();
  }
  return p;
}

async function call(method, params) {
  const r = await daemon.rpcOnce(method, params);
  assert.ok(r.result, `${method} ${JSON.stringify(params)}: ${JSON.stringify(r.error)}`);
  return r.result;
}

before(async () => {
  daemon = await new Daemon({ devices: DEVICES, profiles: ['shimmer3-ls016'] }).start();
  for (let i = 1; i <= DEVICES; i++) {
    const device = `sim-${i}`;
    await call('device.connect', { device });
    await call('device.configure', { device, rate_hz: RATE_HZ });
    const d = await call('device.startStreaming', { device });
    assert.equal(d.state, 'streaming');
    assert.equal(d.rate_hz, RATE_HZ);
  }
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await daemon?.dispose();
});

test(`the Data view stays responsive with ${DEVICES} devices streaming at ${RATE_HZ} Hz`, async () => {
  const page = await openPage(browser, `${daemon.url}#/data/sim-1`);
  await page.locator('.device-head [data-state="streaming"]').waitFor({ timeout: 20000 });
  for (const sensor of ['lnAccel', 'wrAccel', 'gyro', 'mag']) {
    await page.locator(`.data-plot[data-sensor="${sensor}"] figcaption`).getByText('(counts)').waitFor();
  }
  // The daemon decimates to the display rate: 512 Hz / 5 = 102.4 Hz.
  await until(async () => /102\.4 samples\/s \(1 in 5 of the device's 512 Hz\)/.test(await page.locator('#data-received').textContent()),
    { what: 'the decimated stream' });
  await until(async () => Number(await page.locator('.data-plot[data-sensor="gyro"]').getAttribute('data-points')) > 100, { what: 'the plots drawing' });
  await sleep(2000); // warm-up: layouts, first draws, JIT
  const pressureBefore = await quietEnough();

  const cdp = await page.context().newCDPSession(page);
  await cdp.send('Performance.enable');
  const metric = async () => {
    const { metrics } = await cdp.send('Performance.getMetrics');
    const get = (name) => metrics.find((m) => m.name === name)?.value ?? NaN;
    return { task: get('TaskDuration'), thread: get('ThreadTime'), script: get('ScriptDuration'), layout: get('LayoutDuration'), style: get('RecalcStyleDuration') };
  };
  const samplesBefore = Number(await page.locator('#data-received').getAttribute('data-samples'));
  const m0 = await metric();
  const load0 = os.loadavg()[0];

  const inPage = await page.evaluate(async (ms) => {
    const longTasks = [];
    const observer = new PerformanceObserver((list) => {
      for (const e of list.getEntries()) longTasks.push(e.duration);
    });
    observer.observe({ type: 'longtask' });
    // Every probe's expiry is drawn before the measurement starts and all the timers are set
    // at once, so when one is due never depends on how late an earlier one ran.
    const late = [];
    const t0 = performance.now();
    await new Promise((resolve) => {
      let due = t0;
      let pending = 0;
      while (due - t0 < ms) {
        due += 4 + Math.random() * 16;
        const at = due;
        pending++;
        setTimeout(() => {
          late.push(performance.now() - at);
          if (--pending === 0) resolve();
        }, at - t0);
      }
    });
    const wall = performance.now() - t0;
    observer.disconnect();
    late.sort((a, b) => a - b);
    return {
      wall,
      probes: late.length,
      busyShare: late.filter((x) => x > 2).length / late.length,
      meanLateMs: late.reduce((a, b) => a + b, 0) / late.length,
      p99LateMs: late[Math.floor(late.length * 0.99)],
      longTasks,
    };
  }, MEASURE_S * 1000);

  const m1 = await metric();
  const samplesAfter = Number(await page.locator('#data-received').getAttribute('data-samples'));
  const load1 = os.loadavg()[0];
  const wallS = inPage.wall / 1000;
  const busyPct = 100 * inPage.busyShare;
  const taskPct = (100 * (m1.task - m0.task)) / wallS;
  const cpuPct = (100 * (m1.thread - m0.thread)) / wallS;
  const scriptPct = (100 * (m1.script - m0.script)) / wallS;
  const layoutPct = (100 * (m1.layout - m0.layout + m1.style - m0.style)) / wallS;
  const longest = inPage.longTasks.length ? Math.max(...inPage.longTasks) : 0;
  const samplesPerS = (samplesAfter - samplesBefore) / wallS;
  const figures = {
    devices: DEVICES,
    rate_hz: RATE_HZ,
    measured_s: +wallS.toFixed(1),
    long_tasks: inPage.longTasks.length,
    longest_task_ms: +longest.toFixed(1),
    long_task_total_ms: +inPage.longTasks.reduce((a, b) => a + b, 0).toFixed(1),
    busy_pct_probe: +busyPct.toFixed(1),
    probes: inPage.probes,
    probe_late_mean_ms: +inPage.meanLateMs.toFixed(2),
    probe_late_p99_ms: +inPage.p99LateMs.toFixed(1),
    task_duration_pct: +taskPct.toFixed(1),
    main_thread_cpu_pct: +cpuPct.toFixed(1),
    script_pct: +scriptPct.toFixed(1),
    style_layout_pct: +layoutPct.toFixed(1),
    raw_samples_per_s: +samplesPerS.toFixed(1),
    load_average_1min: [+load0.toFixed(2), +load1.toFixed(2)],
    cpu_pressure: { [pressureBefore.kind]: [pressureBefore.value, cpuPressure().value] },
  };
  console.log(`dashboard responsiveness: ${JSON.stringify(figures)}`);

  const contention = `(CPU pressure ${JSON.stringify(figures.cpu_pressure)}, load average ${figures.load_average_1min}: other work on the machine stretches every task)`;
  assert.ok(longest <= 100, `a long task of ${longest.toFixed(1)} ms (no task may exceed 100 ms) ${contention}`);
  assert.ok(cpuPct < 35, `the main thread's CPU time is ${cpuPct.toFixed(1)} % of the wall time (limit 35 %)`);
  const saturated = Math.max(pressureBefore.value, figures.cpu_pressure[pressureBefore.kind][1]) > QUIET_PRESSURE;
  if (saturated) {
    console.log(`the machine stayed saturated by other work ${contention}: the main thread's task time (${taskPct.toFixed(1)} %) is not asserted, its CPU time (${cpuPct.toFixed(1)} %) is`);
  } else {
    assert.ok(taskPct < 35, `main thread busy (task time) ${taskPct.toFixed(1)} % of the time (limit 35 %) ${contention}`);
  }
  // The page kept up with the stream it plots (102.4 Hz): a page that dropped batches, or a
  // view that stopped drawing, would make the figures above meaningless.
  assert.ok(samplesPerS > 0.9 * 102.4, `${samplesPerS.toFixed(1)} raw samples per second reached the page`);
  assert.deepEqual(page.errors, []);
  await page.context().close();
});
