// One sensor's tab on the Device view: its calibration run (start, the steps through the
// sensor's procedure module, solve) and its parameters (application beside device).
//
// The procedure modules (accel.js for both accelerometers, gyro.js, mag.js) show the steps
// and their live feedback. Their contract:
//   mount(el, ctx) -> { update(state, keys), onRunEvent(event), unmount() }
//   ctx = { app, device, sensor,
//           run()                  the run's calibration.status (state.runs), or null
//           beginStep(step, opts)  calibration.beginStep with wait: false (outcome by events)
//           endStep(step)          calibration.endStep
//           outcome }              an Outcome for errors of the step actions
import { h, replace, text } from '../dom.js';
import { state, runKey } from '../store.js';
import { SENSOR_LABEL } from '../format.js';
import { Outcome, runAction } from '../components.js';

const PROCEDURES = {
  lnAccel: () => import('./accel.js'),
  wrAccel: () => import('./accel.js'),
  gyro: () => import('./gyro.js'),
  mag: () => import('./mag.js'),
};

export function mount(root, { app, device, sensor }) {
  const key = runKey(device, sensor);
  const outcome = new Outcome();
  const stepOutcome = new Outcome();
  const startBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'start-run' }, 'Start calibration');
  const runInfo = h('p', { class: 'note', id: `run-info-${sensor}` });
  const procedureEl = h('div', { class: 'procedure' });
  let procedure = null;
  let disposed = false;

  startBtn.addEventListener('click', () => runAction(startBtn, outcome, async () => {
    const status = await app.rpc.call('calibration.start', { device, sensor });
    state.runs.set(key, status);
    await app.refreshDevice(device).then(app.noteLease).catch(() => {});
    app.refreshRun(device, sensor);
    app.announce(`${SENSOR_LABEL[sensor]} calibration started`);
  }, { busyText: 'Starting…' }));

  const ctx = {
    app, device, sensor,
    run: () => state.runs.get(key) || null,
    beginStep: (step, opts = {}) => app.rpc.call('calibration.beginStep', { device, sensor, step, wait: false, ...opts }),
    endStep: (step) => app.rpc.call('calibration.endStep', { device, sensor, step }, { timeoutMs: 60000 }),
    outcome: stepOutcome,
  };

  root.append(
    h('section', { class: 'panel', 'aria-labelledby': `run-title-${sensor}` },
      h('h2', { id: `run-title-${sensor}` }, `Calibrate the ${SENSOR_LABEL[sensor].toLowerCase()}`),
      h('div', { class: 'actions' }, startBtn, runInfo),
      outcome.el, procedureEl, stepOutcome.el));

  PROCEDURES[sensor]().then((mod) => {
    if (disposed) return;
    procedure = mod.mount(procedureEl, ctx);
    procedure.update?.(state, new Set(['runs', 'devices']));
  });
  const offEvents = app.onRunEvent(device, sensor, (e) => procedure?.onRunEvent?.(e));
  app.refreshRun(device, sensor).catch(() => {});

  return {
    update(s, keys) {
      if (keys.has('runs') || keys.has('devices')) {
        const run = s.runs.get(key);
        const d = s.devices.get(device);
        const connected = d && (d.state === 'connected' || d.state === 'streaming');
        startBtn.disabled = !connected || app.heldByOther(d);
        text(startBtn, run ? 'Start again' : 'Start calibration');
        text(runInfo, run
          ? `Run at ${run.range?.label || 'the current range'}: ${run.completed_steps.length} step${run.completed_steps.length === 1 ? '' : 's'} done${run.pending_steps.length ? `, still needed: ${run.pending_steps.join(' ')}` : ', every required step done'}.`
          : !connected ? 'Connect the device to calibrate it.' : app.heldByOther(d) ? 'Another client holds this device.' : 'No run yet.');
      }
      procedure?.update?.(s, keys);
    },
    unmount() {
      disposed = true;
      offEvents();
      procedure?.unmount?.();
    },
  };
}
