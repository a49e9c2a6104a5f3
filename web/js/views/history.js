// The History view (#/history, #/history/DEVICE): past calibration runs, newest first, paged
// with history.list's next_before, filtered by device and sensor, with their headline quality
// figures and warnings; a run's detail (history.get): parameters with their uncertainty, every
// quality figure, the warnings with what to do; re-solving it with both methods beside the
// stored solution (history.resolve); and its recording as a .jsonl download (history.get with
// samples, saved through a Blob: nothing leaves this origin).
import { h, replace, text } from '../dom.js';
import { state } from '../store.js';
import { go, SENSORS } from '../router.js';
import { SENSOR_LABEL, SENSOR_SHORT, SENSITIVITY_UNIT, num, when, ago } from '../format.js';
import { Outcome, runAction, errorBox, driftTable } from '../components.js';
import { saveTextFile } from '../files.js';

export const title = (r) => (r.device ? `History · ${r.device}` : 'History');

const PAGE_SIZE = 12;
const METHOD_WORDS = { best: 'Best estimate', shimmer: 'Shimmer method' };
const UNIT_LOOK = { deg: '°', 'deg/s': '°/s', dps: '°/s', '%': '%', 'm/s^2': 'm/s²' };
const unitLook = (u) => (u in UNIT_LOOK ? UNIT_LOOK[u] : u || '');

// The figures a row shows, best first, per sensor (the names the solvers use).
const HEADLINE = {
  accel: ['predicted_norm_error_rms_pct', 'norm_error_rms_pct', 'predicted_direction_error_rms_deg', 'face_direction_error_max_deg', 'face_placement_rms_deg'],
  gyro: ['predicted_scale_error_rms_pct', 'predicted_axis_error_rms_deg', 'stationary_noise_dps', 'alignment_nonorthogonality_deg', 'sensitivity_vs_datasheet_pct'],
  mag: ['predicted_norm_error_rms_pct', 'norm_error_rms_pct', 'coverage_pct', 'predicted_heading_error_rms_deg', 'residual_norm_rms_pct'],
};
const FIGURE_WORDS = {
  predicted_norm_error_rms_pct: (s) => `${s === 'mag' ? '|m|' : '|g|'} error (predicted RMS)`,
  norm_error_rms_pct: (s) => `${s === 'mag' ? '|m|' : '|g|'} error RMS`,
  predicted_direction_error_rms_deg: () => 'direction error (predicted RMS)',
  face_direction_error_max_deg: () => 'largest face direction error',
  face_placement_rms_deg: () => 'face placement RMS',
  predicted_scale_error_rms_pct: () => 'scale error (predicted RMS)',
  predicted_axis_error_rms_deg: () => 'axis error (predicted RMS)',
  stationary_noise_dps: () => 'noise at rest',
  alignment_nonorthogonality_deg: () => 'axes off 90°',
  sensitivity_vs_datasheet_pct: () => 'sensitivity vs datasheet',
  coverage_pct: () => 'sphere covered',
  predicted_heading_error_rms_deg: () => 'heading error (predicted RMS)',
  residual_norm_rms_pct: () => 'fit residual RMS',
};
const family = (sensor) => (sensor === 'gyro' ? 'gyro' : sensor === 'mag' ? 'mag' : 'accel');
function figureName(name, sensor) {
  const f = FIGURE_WORDS[name];
  return f ? f(family(sensor)) : name.replace(/_(pct|deg|dps)$/, '').replace(/_/g, ' ');
}
function figureValue(f) {
  const u = unitLook(f.unit);
  return `${num(f.value, 3)}${u ? (u === '°' || u === '%' ? `${u === '%' ? ' ' : ''}${u}` : ` ${u}`) : ''}`;
}
function headline(entry) {
  const figs = entry.quality?.figures || [];
  const wanted = HEADLINE[family(entry.sensor)] || [];
  const picked = wanted.map((n) => figs.find((f) => f.name === n)).filter(Boolean);
  return picked.slice(0, 2);
}
function sensorWords(sensor) {
  return SENSOR_LABEL[sensor] || SENSOR_LABEL[sensor === 'accel' ? 'lnAccel' : sensor] || sensor;
}

function warningList(warnings) {
  if (!warnings?.length) return h('p', { class: 'note' }, 'No warnings.');
  return h('ul', { class: 'hist-warnings' }, warnings.map((w) => (typeof w === 'string'
    ? h('li', { 'data-warning': w }, h('span', { class: 'hist-warn' }, '⚠ ', w))
    : h('li', { 'data-warning': w.code }, h('span', { class: 'hist-warn' }, '⚠ ', w.code), ' ', w.message || '',
      w.hint ? h('div', { class: 'hint' }, h('strong', {}, 'What to do: '), w.hint) : null))));
}

function paramsTable(sensor, solution) {
  const p = solution.parameters;
  if (!p) return null;
  const u = solution.uncertainty || {};
  const cell = (v, sdv, digits) => h('td', {}, num(v, digits), Number.isFinite(sdv) ? h('span', { class: 'note' }, ` ± ${num(sdv, 2)}`) : null);
  const unit = sensor === 'mag' && solution.output_unit === 'local' ? 'counts per unit field' : SENSITIVITY_UNIT[sensor] || 'counts per unit';
  return h('table', { class: 'hist-params' },
    h('caption', { class: 'visually-hidden' }, 'Parameters of the stored solution'),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Parameter'), h('th', { scope: 'col' }, 'X'), h('th', { scope: 'col' }, 'Y'), h('th', { scope: 'col' }, 'Z'))),
    h('tbody', {},
      h('tr', {}, h('th', { scope: 'row' }, 'Offset (counts)'), p.offset.map((v, i) => cell(v, u.offset_sd?.[i], 6))),
      h('tr', {}, h('th', { scope: 'row' }, `Sensitivity (${unit})`), p.sensitivity.map((v, i) => cell(v, u.sensitivity_sd?.[i], 6))),
      p.alignment.map((row, r) => h('tr', {}, h('th', { scope: 'row' }, `Alignment, ${'XYZ'[r]} axis`), row.map((v, i) => cell(v, u.alignment_sd?.[r]?.[i], 4))))));
}

// The stored solution beside the re-solved ones: parameters, figures, warnings per column.
function comparison(sensor, res) {
  const columns = [{ title: `Stored (${METHOD_WORDS[res.stored?.method] || res.stored?.method || 'unknown'})`, sol: res.stored || {} },
    ...(res.solutions || []).map((s) => ({ title: `${METHOD_WORDS[s.method] || s.method}, solved again`, sol: s }))];
  const rows = [];
  const group = (label) => rows.push(h('tr', { class: 'group' }, h('th', { scope: 'colgroup', colspan: String(columns.length + 1) }, label)));
  const row = (label, cellOf) => rows.push(h('tr', {}, h('th', { scope: 'row' }, label), columns.map((c) => cellOf(c.sol))));
  const refused = (sol) => sol.error || (!sol.parameters && sol.method ? { message: 'no parameters' } : null);
  row('Result', (sol) => {
    const e = refused(sol);
    return e ? h('td', { class: 'refused', 'data-result': 'refused' }, '✗ Refused: ', e.message || e.code || '', e.hint ? h('div', {}, h('strong', {}, 'What to do: '), e.hint) : null, e.code ? h('div', { class: 'note' }, `(${e.code})`) : null)
      : h('td', { 'data-result': 'solved', class: 'hist-ok' }, '✓ Solved');
  });
  group('Parameters');
  const numCell = (v, digits) => h('td', { class: 'num' }, Number.isFinite(v) ? num(v, digits) : '–');
  for (let i = 0; i < 3; i++) row(`Offset ${'XYZ'[i]} (counts)`, (sol) => numCell(sol.parameters?.offset?.[i], 6));
  for (let i = 0; i < 3; i++) row(`Sensitivity ${'XYZ'[i]}`, (sol) => numCell(sol.parameters?.sensitivity?.[i], 6));
  for (let r = 0; r < 3; r++) {
    row(`Alignment, ${'XYZ'[r]} axis`, (sol) => {
      const a = sol.parameters?.alignment?.[r];
      return h('td', { class: 'num' }, a ? `(${a.map((v) => num(v, 3)).join(', ')})` : '–');
    });
  }
  // Figures at least two columns give are compared row by row; the ones only one method
  // gives are listed below, folded.
  group('Quality');
  const names = [];
  const descriptions = new Map();
  const count = new Map();
  for (const c of columns) {
    for (const f of c.sol.quality || []) {
      count.set(f.name, (count.get(f.name) || 0) + 1);
      if (!descriptions.has(f.name)) {
        names.push(f.name);
        descriptions.set(f.name, f.description || figureName(f.name, sensor));
      }
    }
  }
  const figureCell = (sol, name) => {
    const f = (sol.quality || []).find((x) => x.name === name);
    return h('td', { class: 'num' }, f ? figureValue(f) : '–');
  };
  for (const name of names.filter((n) => count.get(n) >= 2)) row(descriptions.get(name), (sol) => figureCell(sol, name));
  const single = columns.map((c) => ({ title: c.title, figs: (c.sol.quality || []).filter((f) => count.get(f.name) < 2) })).filter((c) => c.figs.length);
  group('Warnings');
  row('Warnings', (sol) => h('td', {}, (sol.warnings || []).length
    ? (sol.warnings || []).map((w) => h('span', { class: 'hist-warn', title: typeof w === 'string' ? w : `${w.message || ''}${w.hint ? ` (${w.hint})` : ''}` }, '⚠ ', typeof w === 'string' ? w : w.code))
    : 'none'));
  const notes = [res.note, ...(Array.isArray(res.notes) ? res.notes : [res.notes]), ...(res.solutions || []).map((s) => s.note)].filter((x) => typeof x === 'string' && x);
  return h('div', { class: 'hist-compare', id: 'history-compare' },
    h('h3', {}, 'Solved again from the stored samples'),
    notes.map((n) => h('p', { class: 'note' }, n)),
    h('p', { class: 'note' }, 'Nothing was written: the stored entry and the application\'s parameters stay as they were.'),
    h('div', { class: 'hist-compare-wrap', tabindex: '0', role: 'region', 'aria-label': 'Stored and re-solved solutions (scrolls sideways)' },
      h('table', { class: 'hist-compare-table' },
        h('caption', { class: 'visually-hidden' }, 'The stored solution beside the run solved again with each method'),
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, ''), columns.map((c) => h('th', { scope: 'col' }, c.title)))),
        h('tbody', {}, rows))),
    single.length ? h('details', { class: 'hist-single-figures' },
      h('summary', {}, `Figures only one method gives (${single.reduce((n, c) => n + c.figs.length, 0)})`),
      single.map((c) => [h('h4', {}, c.title),
        h('table', { class: 'hist-quality' },
          h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Figure'), h('th', { scope: 'col' }, 'Value'))),
          h('tbody', {}, c.figs.map((f) => h('tr', {}, h('th', { scope: 'row' }, f.description || figureName(f.name, sensor)), h('td', {}, figureValue(f))))))])) : null);
}

export function mount(root, { app, route }) {
  let r = route;
  let sensor = '';
  let entries = [];
  let nextBefore = null;
  let persistent = true;
  let loadSeq = 0;
  let loadedOnce = false;
  let selected = null;
  let detailSeq = 0;
  let pendingReload = null;

  const outcome = new Outcome();
  const deviceSel = h('select', { id: 'history-device' });
  const sensorSel = h('select', { id: 'history-sensor' }, h('option', { value: '' }, 'All sensors'),
    SENSORS.map((s) => h('option', { value: s }, SENSOR_LABEL[s])));
  const summary = h('p', { class: 'note', id: 'history-summary', role: 'status' });
  const persistNote = h('p', { class: 'warn-note', hidden: true },
    '⚠ This daemon keeps its history in memory only (it has no state directory): the runs below are lost when it stops.');
  const body = h('tbody', {});
  const table = h('table', { class: 'history-table', id: 'history-table', hidden: true },
    h('caption', { class: 'visually-hidden' }, 'Past calibration runs, newest first'),
    h('thead', {}, h('tr', {},
      ['When', 'Device', 'Sensor, range', 'Method', 'Quality', 'Warnings'].map((t) => h('th', { scope: 'col' }, t)),
      h('th', { scope: 'col' }, h('span', { class: 'visually-hidden' }, 'Details')))),
    body);
  const empty = h('div', { id: 'history-empty', hidden: true });
  const moreBtn = h('button', { type: 'button', 'data-action': 'more', hidden: true }, 'Load older runs');
  const detail = h('section', { class: 'panel history-detail', id: 'history-detail', 'aria-labelledby': 'history-detail-title', hidden: true });

  deviceSel.addEventListener('change', () => go({ view: 'history', device: deviceSel.value || null }));
  sensorSel.addEventListener('change', () => {
    sensor = sensorSel.value;
    load();
  });
  moreBtn.addEventListener('click', () => runAction(moreBtn, outcome, () => load({ more: true }), { busyText: 'Loading…' }));

  root.append(
    h('h1', {}, 'Calibration history'),
    h('p', { class: 'note' }, 'Every solved run with its quality. Open one to see its parameters, solve it again with both methods, or save its recording (shimmercal solve reads it offline).'),
    h('form', { class: 'toolbar history-filters', 'aria-label': 'Filter the history', onsubmit: (ev) => ev.preventDefault() },
      h('div', { class: 'field' }, h('label', { for: 'history-device' }, 'Device'), deviceSel),
      h('div', { class: 'field' }, h('label', { for: 'history-sensor' }, 'Sensor'), sensorSel)),
    persistNote, summary, outcome.el, empty,
    h('div', { class: 'hist-table-wrap', tabindex: '0', role: 'region', 'aria-label': 'Past calibration runs (scrolls sideways on a narrow screen)' }, table),
    h('div', { class: 'actions' }, moreBtn), detail);

  function fillDevices() {
    const ids = new Map();
    for (const d of state.devices.values()) ids.set(d.id, d.name || d.id);
    for (const e of entries) if (!ids.has(e.device.id)) ids.set(e.device.id, e.device.name || e.device.id);
    if (r.device && !ids.has(r.device)) ids.set(r.device, r.device);
    const options = [['', 'All devices'], ...[...ids.entries()].map(([id, name]) => [id, name === id ? id : `${name} (${id})`])];
    const key = options.map((o) => o.join('|')).join(',');
    if (deviceSel.dataset.key !== key) {
      deviceSel.dataset.key = key;
      replace(deviceSel, options.map(([v, label]) => h('option', { value: v }, label)));
    }
    deviceSel.value = r.device || '';
  }

  function filterWords() {
    const what = sensor ? sensorWords(sensor).toLowerCase() : '';
    const dev = r.device ? (state.devices.get(r.device)?.name || r.device) : '';
    if (what && dev) return `of the ${what} of ${dev}`;
    if (what) return `of the ${what}`;
    if (dev) return `of ${dev}`;
    return '';
  }

  function rowOf(e) {
    const figs = headline(e);
    const warnings = e.quality?.warnings || [];
    const btn = h('button', { type: 'button', 'data-action': 'details', 'aria-label': `Details of run ${e.id}` }, 'Details');
    btn.addEventListener('click', () => showDetail(e.id));
    return h('tr', { 'data-id': String(e.id), 'data-sensor': e.sensor, 'aria-current': selected === e.id ? 'true' : null },
      h('th', { scope: 'row' }, when(e.created_at), h('div', { class: 'note' }, ago(e.created_at))),
      h('td', {}, e.device.name || e.device.id, e.device.name && e.device.name !== e.device.id ? h('div', { class: 'note' }, e.device.id) : null),
      h('td', { class: 'nowrap' }, SENSOR_SHORT[e.sensor] || e.sensor, h('div', { class: 'note' }, e.range?.label || 'range not recorded')),
      h('td', { class: 'nowrap' }, METHOD_WORDS[e.method] || e.method),
      h('td', {}, e.quality?.error
        ? h('span', { class: 'hist-fail', 'data-quality': 'error' }, '✗ failed: ', e.quality.error)
        : figs.length ? h('div', { class: 'hist-figs' }, figs.map((f) => h('span', { 'data-figure': f.name }, h('span', { class: 'hist-fig-name' }, `${figureName(f.name, e.sensor)}: `), figureValue(f))))
          : '–'),
      h('td', {}, warnings.length ? warnings.map((w) => h('span', { class: 'hist-warn', 'data-warning': w }, '⚠ ', w)) : h('span', { class: 'hist-ok' }, 'none')),
      h('td', {}, btn));
  }

  function render() {
    fillDevices();
    persistNote.hidden = persistent;
    table.hidden = entries.length === 0;
    replace(body, entries.map(rowOf));
    moreBtn.hidden = !nextBefore;
    const f = filterWords();
    if (!entries.length && loadedOnce) {
      empty.hidden = false;
      replace(empty, h('p', { class: 'panel hist-empty-note' }, f
        ? `No solved runs ${f} yet. `
        : 'No calibration runs in the history yet. A run appears here once it is solved: ',
      h('a', { href: r.device ? `#/device/${encodeURIComponent(r.device)}` : '#/lab' }, r.device ? 'calibrate a sensor of this device' : 'calibrate a device'), '.'));
    } else empty.hidden = true;
    text(summary, loadedOnce ? entries.length ? `${entries.length} run${entries.length === 1 ? '' : 's'}${f ? ` ${f}` : ''}, newest first${nextBefore ? '; older ones below' : ''}.` : '' : 'Loading the history…');
  }

  let waitingForLink = false;
  async function load({ more = false } = {}) {
    const seq = ++loadSeq;
    if (state.connection.status !== 'open') {
      // Asked again once the dashboard's connection to the daemon is open.
      waitingForLink = true;
      text(summary, 'Waiting for the connection to the daemon…');
      return;
    }
    waitingForLink = false;
    const params = { limit: PAGE_SIZE };
    if (r.device) params.device = r.device;
    if (sensor) params.sensor = sensor;
    if (more && nextBefore) params.before = nextBefore;
    if (!more) outcome.clear();
    let res;
    try {
      res = await app.rpc.call('history.list', params);
    } catch (e) {
      if (seq !== loadSeq) return;
      loadedOnce = true;
      if (!more) {
        entries = [];
        nextBefore = null;
      }
      render();
      empty.hidden = false;
      replace(empty, h('p', {}, 'The history could not be read.'), errorBox(e),
        h('button', { type: 'button', 'data-action': 'retry', onclick: () => load() }, 'Try again'));
      return;
    }
    if (seq !== loadSeq) return;
    loadedOnce = true;
    entries = more ? [...entries, ...res.entries] : res.entries;
    nextBefore = res.next_before ?? null;
    persistent = res.persistent !== false;
    render();
  }

  async function showDetail(id) {
    const seq = ++detailSeq;
    selected = id;
    for (const tr of body.querySelectorAll('tr')) {
      if (tr.dataset.id === String(id)) tr.setAttribute('aria-current', 'true');
      else tr.removeAttribute('aria-current');
    }
    detail.hidden = false;
    replace(detail, h('h2', { id: 'history-detail-title', tabindex: '-1' }, `Run ${id}`), h('p', { class: 'note' }, 'Loading…'));
    detail.scrollIntoView({ block: 'start' });
    let g;
    try {
      g = await app.rpc.call('history.get', { id });
    } catch (e) {
      if (seq !== detailSeq) return;
      replace(detail, h('h2', { id: 'history-detail-title', tabindex: '-1' }, `Run ${id}`), errorBox(e));
      return;
    }
    if (seq !== detailSeq) return;
    renderDetail(g);
    detail.querySelector('h2')?.focus({ preventScroll: true });
  }

  function renderDetail(g) {
    const localOutcome = new Outcome();
    const compareEl = h('div', {});
    const resolveBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'resolve' }, 'Re-solve with both methods');
    const exportBtn = h('button', { type: 'button', 'data-action': 'export' }, 'Export recording (.jsonl)');
    const iniBtn = h('button', { type: 'button', 'data-action': 'export-ini', disabled: !g.solution?.parameters }, 'Export parameters (.ini)');
    resolveBtn.addEventListener('click', () => runAction(resolveBtn, localOutcome, async () => {
      const res = await app.rpc.call('history.resolve', { id: g.id, method: 'both' }, { timeoutMs: 120000 });
      replace(compareEl, comparison(g.sensor, res));
    }, { busyText: 'Solving…' }));
    // history.export gives the recording and the solution as a parameter file, named by the
    // daemon (device, sensor, range, date, run).
    const exportFile = (which) => runAction(which === 'ini' ? iniBtn : exportBtn, localOutcome, async () => {
      const files = await app.rpc.call('history.export', { id: g.id }, { timeoutMs: 120000 });
      const f = files?.[which];
      if (!f || typeof f.text !== 'string') {
        throw Object.assign(new Error(which === 'ini' ? 'the daemon sent no parameter file for this run' : 'the daemon sent no recording for this run'),
          { hint: 'the history entry may be damaged; see the daemon log' });
      }
      return saveTextFile(f.filename, f.text, which === 'ini' ? 'text/plain' : 'application/x-ndjson');
    }, { busyText: 'Preparing…', okText: (x) => (which === 'ini'
      ? `Saved ${x.name}, a parameter file: Load from file on the Device view reads it.`
      : `Saved ${x.name} (${Math.max(1, Math.round(x.bytes / 1024))} KB), a shimmercal-recording/1 file: shimmercal solve reads it as it is.`) });
    exportBtn.addEventListener('click', () => exportFile('recording'));
    iniBtn.addEventListener('click', () => exportFile('ini'));

    const sol = g.solution || {};
    const steps = (g.steps || []).map((s) => `${s.step} (${s.samples} samples)`).join(', ');
    const chips = Object.entries(g.chips || {}).map(([s, c]) => `${SENSOR_SHORT[s] || s}: ${c}`).join(', ');
    replace(detail,
      h('h2', { id: 'history-detail-title', tabindex: '-1' }, `Run ${g.id}: ${sensorWords(g.sensor)} of ${g.device.name || g.device.id}`),
      h('dl', {},
        h('dt', {}, 'Solved'), h('dd', {}, `${when(g.created_at)} (${ago(g.created_at)})`),
        h('dt', {}, 'Device'), h('dd', {}, `${g.device.name || g.device.id} (${g.device.id}), ${g.device.hardware || ''} ${g.device.firmware || ''}`.trim()),
        chips ? [h('dt', {}, 'Chips'), h('dd', {}, chips)] : null,
        h('dt', {}, 'Range'), h('dd', {}, g.range?.label || 'not recorded'),
        h('dt', {}, 'Sampling rate'), h('dd', {}, g.rate_hz ? `${num(g.rate_hz, 4)} Hz` : '–'),
        h('dt', {}, 'Method'), h('dd', {}, METHOD_WORDS[g.method] || g.method),
        h('dt', {}, 'Run by'), h('dd', {}, g.client || '–'),
        h('dt', {}, 'Steps'), h('dd', { 'data-steps': String((g.steps || []).length) }, steps || '–'),
        h('dt', {}, 'Recording'), h('dd', {}, `${g.recording_format || 'unknown format'}, ${g.recording_bytes ? `${Math.max(1, Math.round(g.recording_bytes / 1024))} KB` : 'size unknown'}`)),
      h('div', { class: 'actions' }, resolveBtn, exportBtn, iniBtn),
      localOutcome.el,
      sol.error ? [h('h3', {}, 'The stored result is an error'), errorBox(sol.error)] : null,
      sol.parameters ? [h('h3', {}, 'Parameters'), paramsTable(g.sensor, sol)] : null,
      sol.parameters ? [h('h3', {}, 'Change from the previous calibration'), driftTable(g.drift, { testid: 'history-drift' })] : null,
      sol.quality?.length ? [h('h3', {}, 'Quality'),
        h('table', { class: 'hist-quality', id: 'history-quality' },
          h('caption', { class: 'visually-hidden' }, 'Quality figures of the stored solution'),
          h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Figure'), h('th', { scope: 'col' }, 'Value'))),
          h('tbody', {}, sol.quality.map((f) => h('tr', { 'data-figure': f.name }, h('th', { scope: 'row' }, f.description || figureName(f.name, g.sensor)), h('td', {}, figureValue(f))))))] : null,
      h('h3', {}, 'Warnings'),
      warningList(g.warnings?.length ? g.warnings : sol.warnings),
      compareEl);
  }

  // A run solved meanwhile (this browser or another client) appears at the top.
  const offEvents = app.onEvent((e) => {
    if (e.type !== 'solutionReady') return;
    if (r.device && e.device !== r.device) return;
    clearTimeout(pendingReload);
    pendingReload = setTimeout(() => load(), 500);
  });

  render();
  load();

  return {
    route(next) {
      const changed = next.device !== r.device;
      r = next;
      if (changed) {
        detail.hidden = true;
        selected = null;
        load();
      }
    },
    update(s, keys) {
      if (keys.has('devices')) fillDevices();
      if (keys.has('connection') && s.connection.status === 'open' && (waitingForLink || (!empty.hidden && empty.querySelector('.error-box')))) load();
    },
    unmount() {
      offEvents();
      clearTimeout(pendingReload);
    },
  };
}
