// Several devices on one stand: the same step sequence for all of them, each device's state
// per step, and one summary table at the end (solve, compare, write all).
import { h, replace, text } from '../dom.js';
import { state, runKey } from '../store.js';
import { href, SENSORS } from '../router.js';
import { SENSOR_LABEL, fixed } from '../format.js';
import { Outcome, runAction, stateBadge, errorBox, deviceLabel } from '../components.js';

export const title = () => 'Batch';

// The manual's sequence per sensor; the stand carries every device, so one step at a time.
const SEQUENCE = {
  lnAccel: ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'],
  wrAccel: ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'],
  gyro: ['stationary', 'rotate-x', 'rotate-y', 'rotate-z'],
  mag: ['rotate-xyz'],
};
const ROTATIONS = new Set(['rotate-x', 'rotate-y', 'rotate-z', 'rotate-xyz', 'multi-pose']);
const INSTRUCTION = {
  'x+': 'Put the stand down with every device\'s +x axis pointing up, then let go.',
  'x-': 'Turn the stand so that every +x axis points down, then let go.',
  'y+': 'Put the stand down with every +y axis pointing up, then let go.',
  'y-': 'Turn the stand so that every +y axis points down, then let go.',
  'z+': 'Put the stand down with every +z axis pointing up (the usual way up), then let go.',
  'z-': 'Turn the stand upside down (every +z axis pointing down), then let go.',
  face: 'Put the stand down on any face not captured yet and let go: each device captures the face that is up.',
  stationary: 'Leave the stand on a steady surface and do not touch it for 5 s.',
  'rotate-x': 'Turn the stand one full turn clockwise about x (looking along +x), then hold still.',
  'rotate-y': 'Turn the stand one full turn clockwise about y (looking along +y), then hold still.',
  'rotate-z': 'Turn the stand one full turn clockwise about z (looking along +z), then hold still.',
  'rotate-xyz': 'Turn the stand slowly through every orientation: each side, upside down, pointing up and down.',
};
// The figure that sums up a solution, per sensor.
const HEADLINE = {
  lnAccel: ['norm_error_rms_pct', 'predicted_norm_error_rms_pct'],
  wrAccel: ['norm_error_rms_pct', 'predicted_norm_error_rms_pct'],
  gyro: ['scale_error_max_pct', 'predicted_scale_error_rms_pct', 'bias_sd_dps'],
  mag: ['norm_error_rms_pct', 'field_norm_error_rms_pct', 'residual_norm_rms_pct'],
};

function headline(sensor, solution) {
  const figures = solution?.quality || [];
  for (const name of HEADLINE[sensor]) {
    const f = figures.find((q) => q.name === name);
    if (f) return f;
  }
  return figures[0] || null;
}

export function mount(root, { app }) {
  const outcome = new Outcome();
  const sensorSelect = h('select', { id: 'batch-sensor' }, SENSORS.map((s) => h('option', { value: s }, SENSOR_LABEL[s])));
  const methodSelect = h('select', { id: 'batch-method' }, h('option', { value: 'best' }, 'Best estimate'), h('option', { value: 'shimmer' }, 'Shimmer (the manual\'s method)'));
  const startBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'batch-start' }, 'Start on every device');
  const stepArea = h('section', { class: 'panel', 'aria-labelledby': 'batch-steps-title', hidden: true });
  const summaryArea = h('section', { class: 'panel', 'aria-labelledby': 'batch-summary-title', hidden: true });
  const deviceList = h('div', { id: 'batch-devices' });
  let batch = null; // {sensor, devices: [id], step, perDevice: Map id -> {status, message, error, solution, written}}
  let offEvents = null;

  const ids = () => [...state.selection].filter((id) => state.devices.has(id));

  function renderDevices() {
    const list = ids();
    replace(deviceList, list.length
      ? h('ul', { class: 'batch-list' }, list.map((id) => {
        const d = state.devices.get(id);
        return h('li', { 'data-device': id }, deviceLabel(d), ' ', stateBadge(d), app.heldByOther(d) ? h('span', { class: 'reason' }, ' held by another client') : null);
      }))
      : h('p', {}, 'No devices selected. ', h('a', { href: '#/lab' }, 'Select devices on the Lab view.')));
    startBtn.disabled = list.length === 0 || Boolean(batch && batch.busy);
  }

  function perDevice(id) {
    return batch.perDevice.get(id);
  }

  function renderSteps() {
    if (!batch) return;
    stepArea.hidden = false;
    const seq = SEQUENCE[batch.sensor];
    const rows = batch.devices.map((id) => {
      const p = perDevice(id);
      const run = state.runs.get(runKey(id, batch.sensor));
      const done = new Set((run?.completed_steps || []).map((s) => s.step));
      return h('tr', { 'data-device': id },
        h('th', { scope: 'row' }, deviceLabel(state.devices.get(id), id)),
        seq.map((step) => h('td', { 'data-step': step, class: done.has(step) ? 'done' : '' }, done.has(step) ? '✓' : batch.step === step && p.status === 'running' ? '…' : '–')),
        h('td', { class: 'batch-status' }, p.error ? errorBox(p.error) : p.message || ''));
    });
    const stepButtons = seq.map((step) => {
      const b = h('button', { type: 'button', 'data-step': step, disabled: Boolean(batch.step) && batch.step !== step }, batch.step === step && ROTATIONS.has(step) ? `End ${step} on all` : `${ROTATIONS.has(step) ? 'Begin' : 'Capture'} ${step} on all`);
      b.addEventListener('click', () => (batch.step === step ? endStep(b, step) : beginStep(b, step)));
      return b;
    });
    // Accelerometers: whichever face is up, the same on every device of the stand.
    if (batch.sensor === 'lnAccel' || batch.sensor === 'wrAccel') {
      const b = h('button', { type: 'button', 'data-step': 'face', disabled: Boolean(batch.step) && batch.step !== 'face' }, 'Capture the face that is up, on all');
      b.addEventListener('click', () => beginStep(b, 'face'));
      stepButtons.unshift(b);
    }
    const solveBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'batch-solve', disabled: Boolean(batch.step) }, 'Solve every device');
    solveBtn.addEventListener('click', () => solveAll(solveBtn));
    replace(stepArea,
      h('h2', { id: 'batch-steps-title' }, `${SENSOR_LABEL[batch.sensor]} on ${batch.devices.length} device${batch.devices.length === 1 ? '' : 's'}`),
      h('p', { class: 'instruction', id: 'batch-instruction' }, batch.step ? INSTRUCTION[batch.step] : 'Choose the next step. Do them in any order; a step done again replaces the earlier capture.'),
      h('p', { class: 'note' }, batch.devices.length > 1 ? 'A device that fails a step keeps what it captured; do the step again for it alone from its own tab, or again for all.' : ''),
      h('div', { class: 'actions' }, stepButtons, solveBtn),
      h('table', { class: 'batch-table' },
        h('thead', {}, h('tr', {}, h('th', {}, 'Device'), seq.map((s) => h('th', {}, s)), h('th', {}, 'Status'))),
        h('tbody', {}, rows)));
  }

  function renderSummary() {
    if (!batch || !batch.solved) return;
    summaryArea.hidden = false;
    const writeBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'batch-write' }, 'Write every solution to its device');
    writeBtn.addEventListener('click', () => writeAll(writeBtn));
    const rows = batch.devices.map((id) => {
      const p = perDevice(id);
      const s = p.solution?.solution;
      const f = headline(batch.sensor, s);
      return h('tr', { 'data-device': id },
        h('th', { scope: 'row' }, deviceLabel(state.devices.get(id), id)),
        h('td', {}, p.solveError ? 'failed' : s ? s.method : '–'),
        h('td', {}, f ? `${fixed(f.value, 3)} ${f.unit}` : '–', f ? h('div', { class: 'note' }, f.description) : null),
        h('td', {}, s?.warnings?.length ? s.warnings.map((w) => h('div', { class: 'warn-note' }, `⚠ ${w.message}`)) : p.solveError ? errorBox(p.solveError) : 'none'),
        h('td', { 'data-written': p.written ? 'yes' : 'no' }, p.writeError ? errorBox(p.writeError) : p.written ? '✓ stored on device (read back)' : 'not written'));
    });
    replace(summaryArea,
      h('h2', { id: 'batch-summary-title' }, 'Summary'),
      h('table', { class: 'batch-summary' },
        h('thead', {}, h('tr', {}, h('th', {}, 'Device'), h('th', {}, 'Method'), h('th', {}, 'Quality'), h('th', {}, 'Warnings'), h('th', {}, 'Device memory'))),
        h('tbody', {}, rows)),
      h('div', { class: 'actions' }, writeBtn));
  }

  async function start() {
    const sensor = sensorSelect.value;
    const devices = ids();
    batch = { sensor, devices, step: null, perDevice: new Map(devices.map((id) => [id, { status: 'idle', message: '' }])), busy: true };
    summaryArea.hidden = true;
    renderSteps();
    await Promise.all(devices.map(async (id) => {
      const p = perDevice(id);
      try {
        const d = state.devices.get(id);
        if (d.state !== 'connected' && d.state !== 'streaming') {
          p.message = 'connecting…';
          renderSteps();
          await app.deviceCall('device.connect', id);
        }
        const status = await app.rpc.call('calibration.start', { device: id, sensor });
        state.runs.set(runKey(id, sensor), status);
        p.message = 'ready';
        p.error = null;
      } catch (e) {
        p.error = e;
      }
    }));
    offEvents?.();
    const offs = devices.map((id) => app.onRunEvent(id, sensor, (e) => onRunEvent(id, e)));
    offEvents = () => offs.forEach((f) => f());
    batch.busy = false;
    renderDevices();
    renderSteps();
    app.announce(`Batch calibration of the ${SENSOR_LABEL[sensor].toLowerCase()} started on ${devices.length} devices`);
  }

  function onRunEvent(id, e) {
    if (!batch) return;
    const p = perDevice(id);
    if (e.type === 'stepProgress') {
      const m = e.message || '';
      if (p.message !== m) {
        p.message = m;
        const cell = stepArea.querySelector(`tr[data-device="${CSS.escape(id)}"] .batch-status`);
        if (cell && !p.error) text(cell, m);
      }
      return;
    }
    if (e.type === 'stepCompleted') {
      p.status = 'done';
      p.message = e.summary?.message || `${e.step} captured`;
      p.error = null;
    } else if (e.type === 'stepFailed') {
      p.status = 'failed';
      p.error = { message: e.error?.message, hint: e.error?.hint, errorName: e.error?.code };
    } else return;
    if (batch.step && batch.devices.every((d) => perDevice(d).status !== 'running')) {
      const failed = batch.devices.filter((d) => perDevice(d).status === 'failed').length;
      app.announce(`${batch.step} done on ${batch.devices.length - failed} of ${batch.devices.length} devices`);
      batch.step = null;
    }
    renderSteps();
  }

  async function beginStep(button, step) {
    batch.step = step;
    for (const id of batch.devices) Object.assign(perDevice(id), { status: 'running', error: null, message: 'waiting…' });
    renderSteps();
    await Promise.all(batch.devices.map(async (id) => {
      try {
        await app.rpc.call('calibration.beginStep', { device: id, sensor: batch.sensor, step, wait: false });
      } catch (e) {
        Object.assign(perDevice(id), { status: 'failed', error: e });
      }
    }));
    if (batch.devices.every((id) => perDevice(id).status !== 'running')) batch.step = null;
    renderSteps();
  }

  async function endStep(button, step) {
    await Promise.all(batch.devices.map(async (id) => {
      if (perDevice(id).status !== 'running') return;
      try {
        await app.rpc.call('calibration.endStep', { device: id, sensor: batch.sensor, step }, { timeoutMs: 60000 });
      } catch (e) {
        Object.assign(perDevice(id), { status: 'failed', error: e });
      }
    }));
    batch.step = null;
    renderSteps();
  }

  async function solveAll(button) {
    await runAction(button, outcome, async () => {
      await Promise.all(batch.devices.map(async (id) => {
        const p = perDevice(id);
        p.written = false;
        p.writeError = null;
        try {
          p.solution = await app.rpc.call('calibration.solve', { device: id, sensor: batch.sensor, method: methodSelect.value }, { timeoutMs: 60000 });
          p.solveError = null;
        } catch (e) {
          p.solution = null;
          p.solveError = e;
        }
      }));
      batch.solved = true;
      renderSummary();
      const ok = batch.devices.filter((id) => perDevice(id).solution).length;
      app.announce(`Solved ${ok} of ${batch.devices.length} devices`);
    }, { busyText: 'Solving…' });
  }

  async function writeAll(button) {
    await runAction(button, outcome, async () => {
      for (const id of batch.devices) {
        const p = perDevice(id);
        if (!p.solution) continue;
        try {
          await app.rpc.call('params.writeToDevice', { device: id, sensors: [batch.sensor] }, { timeoutMs: 60000 });
          p.written = true;
          p.writeError = null;
        } catch (e) {
          p.writeError = e;
        }
      }
      renderSummary();
      app.announce('Written to the devices');
    }, { busyText: 'Writing…' });
  }

  startBtn.addEventListener('click', () => runAction(startBtn, outcome, start, { busyText: 'Starting…' }));
  root.append(h('p', {}, h('a', { href: '#/lab' }, '← Lab')),
    h('h1', {}, 'Calibrate several devices together'),
    h('p', { class: 'note' }, 'Fix the selected devices to one stand with their axes aligned; every step runs on all of them at once and each device is judged on its own.'),
    h('section', { class: 'panel', 'aria-labelledby': 'batch-devices-title' },
      h('h2', { id: 'batch-devices-title' }, 'Devices'), deviceList,
      h('div', { class: 'toolbar' },
        h('div', { class: 'field' }, h('label', { for: 'batch-sensor' }, 'Sensor'), sensorSelect),
        h('div', { class: 'field' }, h('label', { for: 'batch-method' }, 'Method'), methodSelect),
        startBtn),
      outcome.el),
    stepArea, summaryArea);

  return {
    update(s, keys) {
      if (keys.has('devices') || keys.has('selection')) renderDevices();
      if (keys.has('runs') && batch && !batch.busy) renderSteps();
    },
    unmount() {
      offEvents?.();
    },
  };
}
