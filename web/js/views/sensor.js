// One sensor's tab on the Device view: its calibration run (start, the steps through the
// sensor's procedure module, solve with both methods side by side, apply, write) and its
// parameters (application beside device, differences marked until written, manual entry).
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
import { state, runKey, touch } from '../store.js';
import { SENSOR_LABEL, SENSITIVITY_UNIT, num, ago, when } from '../format.js';
import { Outcome, runAction, errorBox, driftTable, importReport } from '../components.js';
import { parameterFileInput } from '../files.js';
import * as accel from './accel.js';
import * as gyro from './gyro.js';
import * as mag from './mag.js';

// Loaded with the page, not on demand (main.js says why).
const PROCEDURES = { lnAccel: accel, wrAccel: accel, gyro, mag };

const METHODS = [
  { id: 'shimmer', label: 'Shimmer method', name: 'Shimmer method', about: 'the manual’s formulas (Appendix III and IV)' },
  { id: 'best', label: 'Best estimate', name: 'best estimate', about: 'a fit of every sample, with uncertainties' },
];
const METHOD_LABEL = { shimmer: 'Shimmer method', best: 'best estimate', manual: 'manual entry', device: 'the device’s values', datasheet: 'datasheet values' };
const AXES = ['x', 'y', 'z'];
const KINDS = ['offset', 'sensitivity', 'alignment'];
const KIND_LABEL = { offset: 'Offset', sensitivity: 'Sensitivity', alignment: 'Alignment' };

// The device stores whole counts, and hundredths for the alignment and the gyroscope's
// sensitivity: cells equal at that resolution are not marked. Whether the device holds the
// application's parameters is the daemon's differs_from_device: a write stores their best joint
// representation (rows need not be unit length), so cells are compared only while that is true.
function resolution(sensor, kind) {
  if (kind === 'alignment') return 0.01;
  if (kind === 'sensitivity' && sensor === 'gyro') return 0.01;
  return 1;
}
const onGrid = (x, r) => Math.round(x / r) * r;
function sameOnDevice(sensor, kind, a, b) {
  const r = resolution(sensor, kind);
  return Math.abs(onGrid(a, r) - onGrid(b, r)) < r * 1e-3;
}

const DIGITS = { offset: 1, sensitivity: 2, alignment: 3 };
function fmt(kind, x) {
  if (typeof x !== 'number' || !Number.isFinite(x)) return '–';
  const s = x.toFixed(DIGITS[kind]);
  const t = s.includes('.') ? s.replace(/0+$/, '').replace(/\.$/, '') : s;
  return t === '-0' ? '0' : t;
}

// A standard deviation to two significant digits, without an exponent down to 1e-5.
const sdText = (u) => (u !== 0 && Math.abs(u) < 1e-5 ? u.toExponential(1) : String(Number(u.toPrecision(2))));

// The value of (kind, i, j) in a parameters object.
const valueAt = (p, kind, i, j) => (kind === 'alignment' ? p?.alignment?.[i]?.[j] : p?.[kind]?.[i]);

function paramsEqual(a, b, rel = 1e-9) {
  if (!a || !b) return false;
  for (const kind of KINDS) {
    for (let i = 0; i < 3; i++) {
      for (let j = 0; j < (kind === 'alignment' ? 3 : 1); j++) {
        const x = valueAt(a, kind, i, j);
        const y = valueAt(b, kind, i, j);
        if (typeof x !== 'number' || typeof y !== 'number') return false;
        if (Math.abs(x - y) > rel * Math.max(1, Math.abs(x), Math.abs(y))) return false;
      }
    }
  }
  return true;
}

// Parameters as a table: offset, sensitivity and the three alignment rows, x y z across.
// `compare` (the other side) marks what differs at the device's resolution; `sd` adds ±.
function paramsTable(sensor, params, { caption, compare = null, sd = null, testid }) {
  const cell = (kind, i, j) => {
    const v = valueAt(params, kind, i, j);
    const other = compare ? valueAt(compare, kind, i, j) : undefined;
    const differs = compare && typeof v === 'number' && typeof other === 'number' && !sameOnDevice(sensor, kind, v, other);
    const u = sd ? (kind === 'alignment' ? sd.alignment_sd?.[i]?.[j] : sd[`${kind}_sd`]?.[i]) : undefined;
    const attrs = { 'data-param': kind, 'data-i': String(i) };
    if (kind === 'alignment') attrs['data-j'] = String(j);
    if (differs) attrs.class = 'differs';
    return h('td', attrs,
      differs ? h('span', { class: 'diff-mark', 'aria-hidden': 'true' }, '≠ ') : null,
      h('span', { class: 'value' }, fmt(kind, v)),
      typeof u === 'number' ? h('span', { class: 'sd' }, ` ± ${sdText(u)}`) : null,
      differs ? h('span', { class: 'visually-hidden' }, ' (differs from the device)') : null);
  };
  const unitOf = { offset: 'counts', sensitivity: SENSITIVITY_UNIT[sensor], alignment: '' };
  return h('table', { class: 'params-table', 'data-testid': testid },
    h('caption', {}, caption),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, h('span', { class: 'visually-hidden' }, 'Parameter')), AXES.map((a) => h('th', { scope: 'col' }, a)))),
    h('tbody', {},
      ['offset', 'sensitivity'].map((kind) => h('tr', {},
        h('th', { scope: 'row' }, KIND_LABEL[kind], h('span', { class: 'unit' }, ` (${unitOf[kind]})`)),
        [0, 1, 2].map((i) => cell(kind, i)))),
      [0, 1, 2].map((i) => h('tr', { class: i === 0 ? 'first-alignment' : null },
        h('th', { scope: 'row' }, i === 0 ? 'Alignment ' : h('span', { class: 'visually-hidden' }, 'Alignment '), h('span', { class: 'unit' }, `sensor ${AXES[i]}`)),
        [0, 1, 2].map((j) => cell('alignment', i, j))))));
}

// How far parameters moved from others: offset in counts, sensitivity in %, each sensor axis'
// direction in degrees.
function movement(sensor, p, from) {
  const rows = [];
  const off = [0, 1, 2].map((i) => p.offset[i] - from.offset[i]);
  const sens = [0, 1, 2].map((i) => (100 * (p.sensitivity[i] - from.sensitivity[i])) / from.sensitivity[i]);
  const ang = [0, 1, 2].map((i) => {
    const a = p.alignment[i];
    const b = from.alignment[i];
    const c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (Math.hypot(...a) * Math.hypot(...b));
    return (Math.acos(Math.max(-1, Math.min(1, c))) * 180) / Math.PI;
  });
  const sign = (x, d) => `${x > 0 ? '+' : ''}${x.toFixed(d)}`;
  rows.push(['Offset', 'counts', off.map((x) => sign(x, 1))]);
  rows.push(['Sensitivity', '%', sens.map((x) => sign(x, 2))]);
  rows.push(['Axis direction', '°', ang.map((x) => x.toFixed(2))]);
  return h('table', { class: 'moved-table' },
    h('caption', {}, 'Change from the parameters on the device now'),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, h('span', { class: 'visually-hidden' }, 'Parameter')), AXES.map((a) => h('th', { scope: 'col' }, a)))),
    h('tbody', {}, rows.map(([label, unit, values]) => h('tr', {},
      h('th', { scope: 'row' }, label, h('span', { class: 'unit' }, ` (${unit})`)),
      values.map((v) => h('td', {}, v))))));
}

const originText = (p) => {
  if (!p) return '';
  const label = METHOD_LABEL[p.origin] || p.origin || 'unknown';
  if (p.origin === 'device') return 'The application uses the device’s own values.';
  const at = p.set_at ? ` (${ago(p.set_at) || when(p.set_at)})` : '';
  if (p.origin === 'datasheet') return 'The application uses the chip’s datasheet values (the device holds none of its own).';
  if (p.origin === 'file') {
    const solved = p.solved_at || p.method ? ` (${p.method ? `${METHOD_LABEL[p.method] || p.method}` : 'solved'}${p.solved_at ? `, ${when(p.solved_at)}` : ''})` : '';
    return `Loaded from a parameter file${at}${solved}.`;
  }
  return p.origin === 'manual' ? `Entered by hand${at}.` : `Solved with the ${label}${at}.`;
};

export function mount(root, { app, device, sensor }) {
  const key = runKey(device, sensor);
  const label = SENSOR_LABEL[sensor];
  const outcome = new Outcome();
  const stepOutcome = new Outcome();
  const solveOutcome = new Outcome();
  const paramsOutcome = new Outcome();
  const methodOutcome = { shimmer: new Outcome(), best: new Outcome() };
  let procedure = null;
  let disposed = false;
  let appP = null; // params.get {source: app}: sensors[0]
  let devP = null; // params.get {source: device}: sensors[0]
  let paramsError = null;
  let solving = null; // the method being solved
  let lastWrite = null; // parameters written from the parameters panel and read back
  let deviceSignature = '';
  let capturedCount = null; // a solve error concerns the steps captured when it was made

  // ---- the run ---------------------------------------------------------------------------
  const startBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'start-run' }, 'Start calibration');
  const runInfo = h('p', { class: 'note', id: `run-info-${sensor}` });
  const stages = {};
  const stageList = h('ol', { class: 'run-stages', 'aria-label': 'Calibration stages' },
    [['collect', 'Collect'], ['solve', 'Solve'], ['apply', 'Apply'], ['store', 'Store on device']].map(([id, word], i) => {
      stages[id] = h('li', { 'data-stage': id, 'data-status': 'todo' }, h('span', { class: 'stage-mark', 'aria-hidden': 'true' }, String(i + 1)), ' ', word,
        h('span', { class: 'visually-hidden stage-status' }, ': to do'));
      return stages[id];
    }));
  const stateLine = h('p', { class: 'run-state', id: `run-state-${sensor}`, 'data-run-state': 'none' });
  const runBar = h('progress', { class: 'run-progress', max: '7', value: '0', 'aria-labelledby': `run-state-${sensor}` });
  const procedureEl = h('div', { class: 'procedure' });
  const solveBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'solve' }, 'Solve (both methods)');
  const solveNote = h('span', { class: 'note' }, 'The Shimmer method first, then the best estimate; the one applied last becomes the application’s parameters.');
  const solutionsEl = h('div', { class: 'solutions', 'aria-live': 'polite' });

  startBtn.addEventListener('click', () => {
    const r = state.runs.get(key);
    const sol = state.solutions.get(key);
    if (r && r.completed_steps.length && !(sol && sol.run === r.run) &&
      !confirm(`Start again? The ${r.completed_steps.length} step${r.completed_steps.length === 1 ? '' : 's'} captured in this run are not solved yet; a new run starts from none.`)) return;
    runAction(startBtn, outcome, async () => {
      const status = await app.rpc.call('calibration.start', { device, sensor });
      state.runs.set(key, status);
      touch('runs');
      await app.refreshDevice(device).then(app.noteLease).catch(() => {});
      app.refreshRun(device, sensor).catch(() => {});
      app.announce(`${label} calibration started`);
    }, { busyText: 'Starting…' });
  });

  const ctx = {
    app, device, sensor,
    run: () => state.runs.get(key) || null,
    beginStep: (step, opts = {}) => app.rpc.call('calibration.beginStep', { device, sensor, step, wait: false, ...opts }),
    endStep: (step) => app.rpc.call('calibration.endStep', { device, sensor, step }, { timeoutMs: 60000 }),
    outcome: stepOutcome,
  };

  // ---- solving, applying, writing --------------------------------------------------------
  const solutionsOf = () => {
    const sol = state.solutions.get(key);
    const r = state.runs.get(key);
    return sol && (!r || sol.run === r.run) ? sol : null;
  };
  const hasSolution = (sol) => Boolean(sol && (sol.shimmer?.result || sol.best?.result));
  const isApplied = (sol, m) => {
    const res = sol?.[m]?.result;
    if (!res || !appP) return false;
    if ((appP.origin === 'shimmer' || appP.origin === 'best') && appP.origin !== m) return false;
    return paramsEqual(appP.parameters, res.solution.parameters, 1e-12);
  };
  const storedVerified = (written) => Boolean(written && appP && appP.differs_from_device === false && devP && paramsEqual(devP.parameters, written, 1e-6));

  solveBtn.addEventListener('click', () => runAction(solveBtn, solveOutcome, async () => {
    const r = state.runs.get(key);
    const entry = { run: r?.run || null, shimmer: null, best: null, written: null };
    try {
      for (const m of ['shimmer', 'best']) {
        solving = m;
        renderStage();
        try {
          entry[m] = { result: await app.rpc.call('calibration.solve', { device, sensor, method: m }, { timeoutMs: 120000 }) };
        } catch (e) {
          entry[m] = { error: e };
        }
      }
    } finally {
      solving = null;
    }
    if (entry.shimmer.error && entry.best.error) {
      renderStage();
      const a = entry.shimmer.error;
      const b = entry.best.error;
      if (a.errorName === b.errorName && a.message === b.message) throw a;
      return { neither: [a, b] };
    }
    state.solutions.set(key, entry);
    touch('solutions');
    await refreshParams();
    const applied = entry.best.result ? 'best estimate' : 'Shimmer method';
    app.announce(`${label} solved; the ${applied} is in the application`);
    return 'ok';
  }, { busyText: 'Solving…' }).then((r) => {
    if (r?.neither) {
      replace(solveOutcome.el, h('p', { class: 'note' }, 'Neither method could solve this run:'),
        h('h4', {}, 'Shimmer method'), errorBox(r.neither[0]), h('h4', {}, 'Best estimate'), errorBox(r.neither[1]));
    }
  }));

  async function apply(m) {
    const sol = state.solutions.get(key);
    const prev = sol[m].result;
    try {
      sol[m] = { result: await app.rpc.call('calibration.solve', { device, sensor, method: m }, { timeoutMs: 120000 }) };
    } catch (e) {
      // The run is gone (started again elsewhere, daemon restarted): enter its parameters.
      if (e.errorName !== 'runNotFound') throw e;
      await app.rpc.call('params.set', { device, sensor, parameters: prev.solution.parameters, range_code: prev.range_code });
    }
    touch('solutions');
    await refreshParams();
    if (!isApplied(sol, m)) throw Object.assign(new Error('the application holds other parameters than this solution after applying it'), { hint: 'solve again', errorName: 'applyMismatch' });
    app.announce(`${METHOD_LABEL[m]} applied`);
  }

  // After a write: the device's values read again, compared with what was written; the app
  // must read as "same as the device" too.
  async function verifyStored(written) {
    await app.refreshDevice(device).catch(() => {});
    await refreshParams();
    if (!devP || !paramsEqual(devP.parameters, written, 1e-6)) {
      throw Object.assign(new Error('the device reports other parameters than those written'), { errorName: 'readBackMismatch', hint: 'use Load from device to see what it holds, then save again' });
    }
    if (appP?.differs_from_device) {
      throw Object.assign(new Error('the application’s parameters still differ from the device’s after the write'), { errorName: 'readBackMismatch', hint: 'save to the device again' });
    }
  }

  async function writeSensor() {
    const res = await app.rpc.call('params.writeToDevice', { device, sensors: [sensor] }, { timeoutMs: 60000 });
    const w = (res.written || []).find((x) => x.sensor === sensor || (sensor === 'lnAccel' && x.sensor === 'accel'));
    if (!w) return null;
    await verifyStored(w.parameters);
    return w.parameters;
  }

  async function writeMethod(m) {
    const sol = state.solutions.get(key);
    if (!isApplied(sol, m)) await apply(m);
    const written = await writeSensor();
    if (!written) throw Object.assign(new Error('nothing was written: the application holds no parameters of its own for this sensor'), { errorName: 'nothingWritten', hint: 'apply a solution first' });
    sol.written = { method: m, parameters: written };
    lastWrite = written;
    touch('solutions');
    app.announce(`${METHOD_LABEL[m]} stored on the device and read back`);
  }

  function solutionColumn(sol, m) {
    const meta = METHODS.find((x) => x.id === m.id);
    const entry = sol[m.id];
    const res = entry?.result;
    const applied = isApplied(sol, m.id);
    const stored = applied && sol.written?.method === m.id && storedVerified(sol.written.parameters);
    const col = h('article', { class: 'solution', 'data-method': m.id, 'data-applied': String(applied), 'data-stored': String(stored), 'aria-labelledby': `sol-${sensor}-${m.id}` },
      h('header', {},
        h('h3', { id: `sol-${sensor}-${m.id}` }, meta.label),
        h('p', { class: 'note' }, meta.about),
        h('p', { class: 'solution-badges' },
          applied ? h('span', { class: 'badge applied' }, '● In the application') : null,
          stored ? h('span', { class: 'badge done stored-note' }, 'Stored on device ✓ (read back)') : null)));
    if (!entry) {
      col.append(h('p', { class: 'note' }, 'Not solved.'));
      return col;
    }
    if (entry.error) {
      col.append(errorBox(entry.error));
      return col;
    }
    const s = res.solution;
    col.append(paramsTable(sensor, s.parameters, { caption: 'Parameters', sd: s.uncertainty || null, testid: `solution-params-${m.id}` }));
    if (s.uncertainty) col.append(h('p', { class: 'note' }, '± one standard deviation (the best method’s uncertainty).'));
    // The figures of the whole solution first; those of each face folded below.
    const quality = s.quality || [];
    const perStep = quality.filter((f) => /^face_[xyz][+-]_/.test(f.name));
    const overall = quality.filter((f) => !perStep.includes(f));
    const figuresTable = (list, caption) => h('table', { class: 'figures-table' },
      h('caption', { class: 'visually-hidden' }, caption),
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Figure'), h('th', { scope: 'col' }, 'Value'))),
      h('tbody', {}, list.map((f) => h('tr', { 'data-figure': f.name },
        h('th', { scope: 'row' }, f.description ? f.description[0].toUpperCase() + f.description.slice(1) : f.name, h('span', { class: 'figure-name' }, ` ${f.name}`)),
        h('td', {}, num(f.value, 3), f.unit ? ` ${f.unit}` : '')))));
    col.append(h('h4', {}, 'Quality'), figuresTable(overall, `Quality figures of the ${meta.label}`));
    if (perStep.length) {
      col.append(h('details', { class: 'per-step' },
        h('summary', {}, `Per face (${perStep.length} figures)`),
        figuresTable(perStep, `Quality figures of each face, ${meta.label}`)));
    }
    const warnings = s.warnings || [];
    col.append(h('h4', {}, 'Warnings'), warnings.length
      ? h('ul', { class: 'warnings' }, warnings.map((w) => h('li', { 'data-warning': w.code },
        h('p', {}, h('span', { 'aria-hidden': 'true' }, '⚠ '), h('strong', {}, 'Warning: '), w.message),
        w.hint ? h('p', { class: 'error-hint' }, h('strong', {}, 'What to do: '), w.hint) : null,
        h('p', { class: 'error-code' }, `(${w.code})`))))
      : h('p', { class: 'note' }, 'None.'));
    if (devP?.parameters) col.append(movement(sensor, s.parameters, devP.parameters));
    if ('drift' in res) col.append(driftTable(res.drift, { testid: `solution-drift-${m.id}` }));
    // What storing costs: the device holds whole counts and hundredths (the daemon chooses the
    // closest representable set); the application keeps the full precision.
    const storedNorm = quality.find((f) => f.name === 'as_stored_norm_error_rms_pct');
    const storedDir = quality.find((f) => f.name === 'as_stored_direction_error_rms_deg');
    if (storedNorm) {
      col.append(h('p', { class: 'note as-stored', 'data-testid': `as-stored-${m.id}` },
        `On the device (whole counts and hundredths) it reads ${num(storedNorm.value, 2)} % RMS in magnitude${storedDir ? ` and ${num(storedDir.value, 2)}° in direction` : ''} off this solution.`));
    }
    const applyBtn = h('button', { type: 'button', 'data-action': 'apply', 'data-method': m.id, disabled: applied }, applied ? `${meta.label} applied` : `Apply ${meta.name}`);
    const writeBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'write', 'data-method': m.id, disabled: stored }, 'Write to device');
    applyBtn.addEventListener('click', () => runAction(applyBtn, methodOutcome[m.id], () => apply(m.id), { busyText: 'Applying…' }));
    writeBtn.addEventListener('click', () => runAction(writeBtn, methodOutcome[m.id], () => writeMethod(m.id), { busyText: 'Writing…' }));
    col.append(h('div', { class: 'actions' }, applyBtn, writeBtn), methodOutcome[m.id].el);
    return col;
  }

  function renderSolutions() {
    const sol = solutionsOf();
    const focused = document.activeElement;
    const focusKey = focused && solutionsEl.contains(focused) ? `[data-action="${focused.dataset.action}"][data-method="${focused.dataset.method}"]` : null;
    if (!hasSolution(sol)) {
      replace(solutionsEl);
      return;
    }
    replace(solutionsEl, h('h3', { class: 'visually-hidden' }, 'Solutions side by side'), METHODS.map((m) => solutionColumn(sol, m)));
    if (focusKey) solutionsEl.querySelector(focusKey)?.focus();
  }

  function setStage(id, status) {
    const li = stages[id];
    li.dataset.status = status;
    text(li.querySelector('.stage-status'), `: ${status === 'done' ? 'done' : status === 'current' ? 'now' : 'to do'}`);
    if (status === 'current') li.setAttribute('aria-current', 'step');
    else li.removeAttribute('aria-current');
  }

  function renderStage() {
    const r = state.runs.get(key);
    const sol = solutionsOf();
    const d = state.devices.get(device);
    const required = r?.required_steps?.length || 0;
    const done = r ? required - (r.pending_steps?.length || 0) : 0;
    const solved = hasSolution(sol);
    const applied = solved ? METHODS.map((m) => m.id).find((m) => isApplied(sol, m)) : null;
    const stored = applied && sol.written?.method === applied && storedVerified(sol.written.parameters);
    let id;
    let words;
    if (!r && !solved) {
      id = 'none';
      words = 'No calibration run yet: start one to collect the steps.';
    } else if (solving) {
      id = 'solving';
      words = `Solving with the ${METHOD_LABEL[solving]}… (every step is collected; no result yet)`;
    } else if (r?.active_step || (!solved && done < required)) {
      id = 'collecting';
      words = `Collecting: ${done} of ${required} required steps captured${r?.pending_steps?.length ? `; still needed: ${r.pending_steps.join(' ')}` : ''}. Not solved yet.`;
    } else if (!solved) {
      id = 'ready';
      words = `Collected: all ${required} required steps captured. Not solved yet: press Solve.`;
    } else if (!applied) {
      id = 'solved';
      words = 'Solved. The application holds other parameters than either solution: apply one.';
    } else if (stored) {
      id = 'stored';
      words = `Stored on device ✓ (read back): the ${METHOD_LABEL[applied]} is on the device.`;
    } else if (appP?.differs_from_device) {
      id = 'applied';
      words = `Solved: the ${METHOD_LABEL[applied]} is the application’s parameters, not on the device yet. Write it to the device to keep it.`;
    } else {
      id = 'applied';
      words = `Solved: the ${METHOD_LABEL[applied]} is the application’s parameters; the device holds the same values.`;
    }
    stateLine.dataset.runState = id;
    text(stateLine, words);
    const order = ['collect', 'solve', 'apply', 'store'];
    const current = { none: 'collect', collecting: 'collect', ready: 'solve', solving: 'solve', solved: 'apply', applied: 'store', stored: null }[id];
    const ci = current ? order.indexOf(current) : order.length;
    order.forEach((s, i) => setStage(s, i < ci ? 'done' : i === ci && id !== 'none' ? 'current' : 'todo'));
    // Honest progress: the steps, then the solution; full only once solved.
    runBar.max = required + 1 || 7;
    runBar.value = solved ? runBar.max : Math.min(done, required);
    runBar.hidden = !r && !solved;
    const connected = d && (d.state === 'connected' || d.state === 'streaming');
    solveBtn.disabled = !r || Boolean(solving) || Boolean(r.active_step) || !connected || app.heldByOther(d);
  }

  // ---- parameters ------------------------------------------------------------------------
  const paramsTitle = h('h2', { id: `params-title-${sensor}` }, `Parameters of the ${label.toLowerCase()}`);
  const paramsInfo = h('p', { class: 'note params-info' });
  const differsBadge = h('p', { class: 'differs-line' });
  const paramsGrid = h('div', { class: 'params-grid' });
  const storedEl = h('p', { class: 'stored-line', role: 'status' });
  const saveBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'save-to-device' }, 'Save to device');
  const loadBtn = h('button', { type: 'button', 'data-action': 'load-from-device' }, 'Load from device');
  const editBtn = h('button', { type: 'button', 'data-action': 'edit-params', 'aria-expanded': 'false' }, 'Enter parameters by hand…');
  const saveFileBtn = h('button', { type: 'button', 'data-action': 'save-file' }, 'Save to file');
  const loadFileBtn = h('button', { type: 'button', 'data-action': 'load-file' }, 'Load from file…');
  const fileInput = parameterFileInput(`load-file-input-${sensor}`);
  const warningsEl = h('div', { class: 'params-warnings' });

  // This sensor to and from a parameter file: every range the application holds for it; a
  // file with more sensors (an ALL file) gives only this one.
  saveFileBtn.addEventListener('click', () => runAction(saveFileBtn, paramsOutcome, () => app.saveParametersToFile(device, { sensors: [sensor] }),
    { busyText: 'Saving…', okText: (x) => `Saved ${x.name}: the application’s ${label.toLowerCase()} parameters (${x.sets.length} range${x.sets.length === 1 ? '' : 's'}).` }));
  loadFileBtn.addEventListener('click', () => runAction(loadFileBtn, paramsOutcome, async () => {
    const d = state.devices.get(device);
    const res = await app.loadParametersFromFile(device, fileInput, {
      sensors: [sensor],
      confirmOverride: (e, name) => confirm(`${name} is for other hardware: ${e.message}. Load its ${label.toLowerCase()} parameters into ${d?.name || device} anyway?`),
    });
    if (res && !res.declined) await refreshParams();
    return res;
  }, { busyText: 'Loading…', okText: (res) => (!res ? '' : res.declined ? `${res.name} was not loaded: it is for other hardware.` : importReport(res)) }));

  saveBtn.addEventListener('click', () => runAction(saveBtn, paramsOutcome, async () => {
    lastWrite = null;
    const written = await writeSensor();
    if (!written) return 'skipped';
    lastWrite = written;
    renderParams();
    app.announce(`${label} parameters stored on the device and read back`);
    return 'stored';
  }, { busyText: 'Saving…', okText: (r) => (r === 'skipped' ? 'Nothing to save: the application holds the device’s own values.' : '') }).then((r) => {
    if (r === 'stored') paramsOutcome.clear();
  }));

  loadBtn.addEventListener('click', () => runAction(loadBtn, paramsOutcome, async () => {
    await app.deviceCall('params.readFromDevice', device);
    await refreshParams();
    if (appP?.differs_from_device && devP) {
      if (!confirm('The application’s parameters of this sensor are not on the device. Replace them with the values the device holds?')) return 'kept';
      await app.rpc.call('params.set', { device, sensor, parameters: devP.parameters, range_code: devP.range?.code });
      await refreshParams();
    }
    return 'loaded';
  }, { busyText: 'Loading…', okText: (r) => (r === 'kept' ? 'Read the device again; the application keeps its own parameters.' : 'Loaded from the device: the application holds the values the device stores.') }));

  // Manual entry (the manual's Appendix IV route).
  const inputs = {};
  const fieldErrors = {};
  const form = h('form', { class: 'manual-entry', hidden: true, 'aria-labelledby': `manual-title-${sensor}`, novalidate: true });
  const formOutcome = new Outcome();
  const submitBtn = h('button', { type: 'submit', class: 'primary' }, 'Set in the application');
  const cancelBtn = h('button', { type: 'button' }, 'Cancel');
  const fieldset = (kind, legend) => {
    const errId = `pe-${sensor}-${kind}-err`;
    fieldErrors[kind] = h('div', { class: 'field-error', id: errId });
    const cells = [];
    const rows = kind === 'alignment' ? 3 : 1;
    for (let i = 0; i < rows; i++) {
      for (let j = 0; j < 3; j++) {
        const idx = kind === 'alignment' ? `${i}-${j}` : `${j}`;
        const id = `pe-${sensor}-${kind}-${idx}`;
        const name = kind === 'alignment' ? `Alignment row ${AXES[i]}, ${AXES[j]}` : `${KIND_LABEL[kind]} ${AXES[j]}`;
        const input = h('input', { id, name: id, type: 'text', inputmode: 'decimal', autocomplete: 'off', 'aria-describedby': errId, 'data-param': kind, 'data-index': idx });
        inputs[`${kind}-${idx}`] = input;
        cells.push(h('div', { class: 'field' }, h('label', { for: id }, kind === 'alignment' ? `${AXES[i]}·${AXES[j]}` : AXES[j], h('span', { class: 'visually-hidden' }, ` (${name})`)), input));
      }
    }
    return h('fieldset', { class: `entry-${kind}` }, h('legend', {}, legend), h('div', { class: kind === 'alignment' ? 'entry-grid3' : 'entry-row' }, cells), fieldErrors[kind]);
  };
  form.append(
    h('h3', { id: `manual-title-${sensor}` }, 'Enter parameters by hand'),
    h('p', { class: 'note' }, 'The values go into the application only; Save to device stores them. Alignment rows are the sensor axes in the case frame.'),
    fieldset('offset', 'Offset (counts)'),
    fieldset('sensitivity', `Sensitivity (${SENSITIVITY_UNIT[sensor]})`),
    fieldset('alignment', 'Alignment (row: sensor axis; columns: case x, y, z)'),
    h('div', { class: 'actions' }, submitBtn, cancelBtn), formOutcome.el);

  function fillForm(p) {
    for (const kind of KINDS) {
      for (let i = 0; i < (kind === 'alignment' ? 3 : 1); i++) {
        for (let j = 0; j < 3; j++) {
          const idx = kind === 'alignment' ? `${i}-${j}` : `${j}`;
          const v = kind === 'alignment' ? p?.alignment?.[i]?.[j] : p?.[kind]?.[j];
          inputs[`${kind}-${idx}`].value = typeof v === 'number' ? String(Number(v.toPrecision(10))) : '';
        }
      }
    }
    clearFieldErrors();
  }
  function clearFieldErrors() {
    for (const input of Object.values(inputs)) input.removeAttribute('aria-invalid');
    for (const el of Object.values(fieldErrors)) el.replaceChildren();
    formOutcome.clear();
  }
  function showFieldError(kind, idx, err) {
    if (idx !== null && inputs[`${kind}-${idx}`]) {
      inputs[`${kind}-${idx}`].setAttribute('aria-invalid', 'true');
      inputs[`${kind}-${idx}`].focus();
    }
    replace(fieldErrors[kind], errorBox(err));
  }
  // Which field an error concerns: error.data.field ("params.parameters.offset[2]"), else the
  // parameter and axis the message names ("sensitivity of axis x is zero").
  function fieldOf(err) {
    const f = err.field || '';
    let m = f.match(/parameters\.(offset|sensitivity|alignment)(?:\[(\d)\])?(?:\[(\d)\])?/);
    if (m) {
      const kind = m[1];
      if (kind === 'alignment') return { kind, idx: m[2] !== undefined && m[3] !== undefined ? `${m[2]}-${m[3]}` : null };
      return { kind, idx: m[2] !== undefined ? m[2] : null };
    }
    m = (err.message || '').match(/\b(offset|sensitivity|alignment)\b/i);
    if (m) {
      const kind = m[1].toLowerCase();
      const axis = (err.message || '').match(/\baxis ([xyz])\b/i);
      return { kind, idx: axis && kind !== 'alignment' ? String(AXES.indexOf(axis[1].toLowerCase())) : null };
    }
    return null;
  }

  editBtn.addEventListener('click', () => {
    const open = form.hidden;
    form.hidden = !open;
    editBtn.setAttribute('aria-expanded', String(open));
    if (open) {
      fillForm(appP?.parameters || devP?.parameters);
      inputs['offset-0'].focus();
    }
  });
  cancelBtn.addEventListener('click', () => {
    form.hidden = true;
    editBtn.setAttribute('aria-expanded', 'false');
    editBtn.focus();
  });
  form.addEventListener('submit', (ev) => {
    ev.preventDefault();
    clearFieldErrors();
    const parameters = { offset: [], sensitivity: [], alignment: [[], [], []] };
    for (const kind of KINDS) {
      for (let i = 0; i < (kind === 'alignment' ? 3 : 1); i++) {
        for (let j = 0; j < 3; j++) {
          const idx = kind === 'alignment' ? `${i}-${j}` : `${j}`;
          const raw = inputs[`${kind}-${idx}`].value.trim().replace(',', '.');
          const v = raw === '' ? NaN : Number(raw);
          if (!Number.isFinite(v)) {
            const what = kind === 'alignment' ? `alignment row ${AXES[i]}, column ${AXES[j]}` : `${kind} ${AXES[j]}`;
            showFieldError(kind, idx, { errorName: 'notANumber', message: raw === '' ? `${what}: enter a number` : `${what}: “${raw}” is not a number`, hint: 'use digits, a point for decimals and an optional minus sign' });
            return;
          }
          if (kind === 'alignment') parameters.alignment[i][j] = v;
          else parameters[kind][j] = v;
        }
      }
    }
    runAction(submitBtn, null, async () => {
      try {
        await app.rpc.call('params.set', { device, sensor, parameters, range_code: appP?.range?.code ?? devP?.range?.code });
      } catch (e) {
        const where = fieldOf(e);
        if (where) showFieldError(where.kind, where.idx, e);
        else formOutcome.error(e);
        return;
      }
      await refreshParams();
      form.hidden = true;
      editBtn.setAttribute('aria-expanded', 'false');
      paramsOutcome.ok('Set in the application (not on the device yet: Save to device stores them).');
      app.announce(`${label} parameters entered by hand`);
    }, { busyText: 'Setting…' });
  });

  function renderParams() {
    const d = state.devices.get(device);
    const connected = d && (d.state === 'connected' || d.state === 'streaming');
    const other = app.heldByOther(d);
    // Saving is for values the device does not hold yet.
    saveBtn.disabled = !connected || other || !appP || !appP.differs_from_device;
    saveBtn.className = appP?.differs_from_device ? 'primary' : '';
    loadBtn.disabled = !connected || other;
    editBtn.disabled = !connected || other;
    saveFileBtn.disabled = !d?.hardware || (!appP && !devP);
    loadFileBtn.disabled = !d?.hardware || other;
    // The device's stored values checked against the chip's datasheet (e.g. a slot holding
    // another range's sensitivity): never used silently as if calibrated.
    const warnings = [...(devP?.warnings || []), ...(appP?.warnings || [])]
      .filter((w, i, all) => all.findIndex((x) => x.code === w.code && x.message === w.message) === i);
    replace(warningsEl, warnings.length ? h('ul', { class: 'warnings', 'data-testid': 'params-warnings' }, warnings.map((w) => h('li', { 'data-warning': w.code },
      h('p', {}, h('span', { 'aria-hidden': 'true' }, '⚠ '), h('strong', {}, 'Warning: '), w.message),
      w.hint ? h('p', { class: 'error-hint' }, h('strong', {}, 'What to do: '), w.hint) : null))) : null);
    if (!appP && !devP) {
      text(paramsInfo, paramsError ? `The parameters cannot be read: ${paramsError.message}` : !connected ? 'Connect the device to see its parameters.' : 'Reading the parameters…');
      replace(differsBadge);
      replace(paramsGrid);
      replace(storedEl);
      return;
    }
    const range = appP?.range?.label || devP?.range?.label || '';
    text(paramsInfo, `${range ? `At ${range}${appP?.chip ? ` (${appP.chip})` : ''}. ` : ''}${originText(appP)}`);
    const differs = Boolean(appP?.differs_from_device);
    differsBadge.dataset.differs = String(differs);
    replace(differsBadge, differs
      ? h('span', { class: 'badge differs' }, '≠ Not on the device yet: the values marked ≠ differ from the device’s. Save to device to store them.')
      : appP ? h('span', { class: 'badge done' }, '= The device holds the application’s values.') : null);
    const devSource = devP?.origin === 'datasheet' ? ' (its memory is blank: datasheet defaults)' : '';
    replace(paramsGrid,
      h('div', { class: 'params-side', 'data-side': 'app' },
        appP ? paramsTable(sensor, appP.parameters, { caption: 'In the application', compare: differs ? devP?.parameters : null, testid: 'params-app' }) : h('p', { class: 'note' }, 'No application parameters.')),
      h('div', { class: 'params-side', 'data-side': 'device' },
        devP ? paramsTable(sensor, devP.parameters, { caption: `Stored on the device${devSource}`, compare: differs ? appP?.parameters : null, testid: 'params-device' }) : h('p', { class: 'note' }, 'The device’s parameters are not known.')));
    replace(storedEl, lastWrite && storedVerified(lastWrite) ? h('span', { class: 'ok-note stored-note' }, 'Stored on device ✓ (read back)') : null);
  }

  // Reads both sides again. A caller awaiting it sees the newest values: when a later read
  // overtook this one, the promise follows that read.
  let paramsSeq = 0;
  let paramsLatest = null;
  function refreshParams() {
    const my = ++paramsSeq;
    const p = (async () => {
      const [a, dv] = await Promise.allSettled([
        app.rpc.call('params.get', { device, sensor, source: 'app' }),
        app.rpc.call('params.get', { device, sensor, source: 'device' }),
      ]);
      if (disposed) return undefined;
      if (my !== paramsSeq) return paramsLatest;
      appP = a.status === 'fulfilled' ? a.value.sensors?.[0] || null : null;
      devP = dv.status === 'fulfilled' ? dv.value.sensors?.[0] || null : null;
      paramsError = a.status === 'rejected' ? a.reason : dv.status === 'rejected' ? dv.reason : null;
      renderParams();
      renderSolutions();
      renderStage();
      return undefined;
    })();
    paramsLatest = p;
    return p;
  }
  let paramsTimer = null;
  function refreshParamsSoon() {
    clearTimeout(paramsTimer);
    paramsTimer = setTimeout(() => refreshParams().catch(() => {}), 120);
  }

  // The run's status keeps the last solve of each method: after a reload (or when another
  // browser solved) the solutions appear again, as they were replied.
  function adoptRunSolutions(run) {
    if (!run?.solutions || state.solutions.get(key)?.run === run.run) return;
    const entry = (m) => (run.solutions[m] ? { result: run.solutions[m] } : null);
    state.solutions.set(key, { run: run.run, shimmer: entry('shimmer'), best: entry('best'), written: null });
    renderSolutions();
    renderStage();
  }

  // ---- layout ----------------------------------------------------------------------------
  root.append(
    h('section', { class: 'panel sensor-run', 'aria-labelledby': `run-title-${sensor}` },
      h('h2', { id: `run-title-${sensor}` }, `Calibrate the ${label.toLowerCase()}`),
      stageList, stateLine, runBar,
      h('div', { class: 'actions' }, startBtn, runInfo),
      outcome.el, procedureEl, stepOutcome.el,
      h('div', { class: 'solve-area' },
        h('div', { class: 'actions' }, solveBtn, solveNote),
        solveOutcome.el),
      solutionsEl),
    h('section', { class: 'panel sensor-params', 'aria-labelledby': `params-title-${sensor}` },
      paramsTitle, paramsInfo, differsBadge, paramsGrid, storedEl,
      warningsEl,
      h('div', { class: 'actions' }, saveBtn, loadBtn, editBtn),
      h('div', { class: 'actions' }, saveFileBtn, loadFileBtn, fileInput),
      paramsOutcome.el, form));

  procedure = PROCEDURES[sensor].mount(procedureEl, ctx);
  procedure.update?.(state, new Set(['runs', 'devices']));
  const offEvents = app.onRunEvent(device, sensor, (e) => {
    procedure?.onRunEvent?.(e);
    if (e.type === 'solutionReady' || e.type === 'appParameters') refreshParamsSoon();
  });
  app.refreshRun(device, sensor).catch(() => {});
  refreshParams().catch(() => {});
  renderStage();

  return {
    update(s, keys) {
      if (keys.has('runs')) adoptRunSolutions(s.runs.get(key));
      if (keys.has('runs') || keys.has('devices')) {
        const run = s.runs.get(key);
        const d = s.devices.get(device);
        const connected = d && (d.state === 'connected' || d.state === 'streaming');
        const count = run ? `${run.run}|${run.completed_steps.length}` : null;
        if (count !== capturedCount) {
          if (capturedCount !== null) solveOutcome.clear();
          capturedCount = count;
        }
        startBtn.disabled = !connected || app.heldByOther(d);
        text(startBtn, run ? 'Start again' : 'Start calibration');
        text(runInfo, run
          ? `Run at ${run.range?.label || 'the current range'}: ${run.completed_steps.length} step${run.completed_steps.length === 1 ? '' : 's'} done${run.pending_steps.length ? `, still needed: ${run.pending_steps.join(' ')}` : ', every required step done'}.`
          : !connected ? 'Connect the device to calibrate it.' : app.heldByOther(d) ? 'Another client holds this device.' : 'No run yet.');
        renderStage();
      }
      if (keys.has('devices')) {
        const d = s.devices.get(device);
        const sig = d ? JSON.stringify([d.state, d.ranges?.[sensor], d.calibration?.filter((c) => c.sensor === sensor)]) : '';
        if (sig !== deviceSignature) {
          deviceSignature = sig;
          refreshParamsSoon();
        }
        renderParams();
      }
      if (keys.has('appParams')) refreshParamsSoon();
      if (keys.has('solutions')) {
        renderSolutions();
        renderStage();
      }
      procedure?.update?.(s, keys);
    },
    unmount() {
      disposed = true;
      clearTimeout(paramsTimer);
      offEvents();
      procedure?.unmount?.();
    },
  };
}
