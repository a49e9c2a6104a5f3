// Small pieces several views share: state badges, error boxes, buttons that show their work.
import { h, replace } from './dom.js';
import { STATE_LOOK, SENSOR_SHORT, num, when } from './format.js';

// A device state: icon, word and colour class; reconnecting says why.
export function stateBadge(device) {
  const look = STATE_LOOK[device.state] || { icon: '?', word: device.state || 'unknown' };
  const badge = h('span', { class: `state state-${device.state}`, 'data-state': device.state },
    h('span', { class: 'state-icon', 'aria-hidden': 'true' }, look.icon), ' ', look.word);
  return badge;
}

// An error in plain words with what to do, where it happened.
export function errorBox(err, { onDismiss } = {}) {
  if (!err) return null;
  const name = err.errorName || err.name_ || '';
  const box = h('div', { class: 'error-box', role: 'alert', 'data-error': name },
    h('p', { class: 'error-message' }, h('strong', {}, 'Problem: '), err.message || String(err)),
    err.hint ? h('p', { class: 'error-hint' }, h('strong', {}, 'What to do: '), err.hint) : null,
    name ? h('p', { class: 'error-code' }, `(${name})`) : null,
    onDismiss ? h('button', { type: 'button', class: 'link', onclick: onDismiss }, 'Dismiss') : null);
  return box;
}

// A place a view shows the outcome of its last action (error or success note).
export class Outcome {
  constructor(className = 'outcome') {
    this.el = h('div', { class: className, 'aria-live': 'polite' });
  }
  error(err) {
    replace(this.el, errorBox(err, { onDismiss: () => this.clear() }));
  }
  ok(message) {
    replace(this.el, h('p', { class: 'ok-note', role: 'status' }, '✓ ', message));
  }
  // A longer outcome (a list, a table) that is still a success.
  show(node) {
    replace(this.el, h('div', { class: 'ok-report', role: 'status' }, node));
  }
  clear() {
    this.el.replaceChildren();
  }
}

// Runs an async action from a button: disables it and shows "…" while it runs, reports the
// error (or success message) in `outcome`. Returns the action's result or undefined.
export async function runAction(button, outcome, fn, { busyText, okText } = {}) {
  const label = button ? button.textContent : '';
  if (button) {
    button.disabled = true;
    button.setAttribute('aria-busy', 'true');
    if (busyText) button.textContent = busyText;
  }
  try {
    const result = await fn();
    if (outcome) {
      // okText: words for a success note, a node for a longer report, empty for nothing.
      const said = typeof okText === 'function' ? okText(result) : okText;
      if (said instanceof Node) outcome.show(said);
      else if (said) outcome.ok(said);
      else outcome.clear();
    }
    return result;
  } catch (e) {
    if (outcome) outcome.error(e);
    else console.error(e);
    return undefined;
  } finally {
    if (button) {
      button.disabled = false;
      button.removeAttribute('aria-busy');
      if (busyText) button.textContent = label;
    }
  }
}

// A labelled figure: name, value and unit.
export function figure(label, value, unit = '', attrs = {}) {
  return h('div', { class: 'figure', ...attrs }, h('span', { class: 'figure-label' }, label),
    h('span', { class: 'figure-value' }, value, unit ? h('span', { class: 'figure-unit' }, ` ${unit}`) : null));
}

// A device as people name it, with its id (names of emulated or factory-fresh devices repeat).
export function deviceLabel(device, id = device?.id) {
  const name = device?.name || id;
  return h('span', { class: 'device-label' }, name, name !== id ? h('span', { class: 'id' }, ` ${id}`) : null);
}

// How far a solution moved from the previous calibration of the same device, sensor and
// range (the daemon's `drift`): a lab's repeatability figure. Each change says whether it
// is larger than the solution's own uncertainty (null: no uncertainty to compare with).
export function driftTable(drift, { testid = 'drift' } = {}) {
  if (!drift) return h('p', { class: 'note', 'data-testid': testid, 'data-drift': 'none' }, 'No earlier calibration of this sensor at this range, from another run, in the history: nothing to compare with yet.');
  const sign = (x, d) => (typeof x === 'number' && Number.isFinite(x) ? `${x > 0 ? '+' : ''}${x.toFixed(d)}` : '–');
  const verdict = (exceeds) => (exceeds === true ? h('span', { class: 'badge differs' }, 'more than its uncertainty')
    : exceeds === false ? h('span', { class: 'badge done' }, 'within its uncertainty') : h('span', { class: 'note' }, 'no uncertainty to compare'));
  const rows = [
    ['Offset', drift.offset?.unit || '', drift.offset?.per_axis, (x) => sign(x, 4), `|Δ| ${num(drift.offset?.norm, 3)}`, drift.offset?.exceeds_uncertainty],
    ['Sensitivity', '%', drift.sensitivity_percent?.per_axis, (x) => sign(x, 3), `max ${num(drift.sensitivity_percent?.max_abs, 3)} %`, drift.sensitivity_percent?.exceeds_uncertainty],
    ['Axis direction', '°', drift.alignment_deg?.per_axis, (x) => (typeof x === 'number' ? x.toFixed(3) : '–'), `rotation ${num(drift.alignment_deg?.rotation, 3)}°`, drift.alignment_deg?.exceeds_uncertainty],
  ];
  const prev = drift.previous || {};
  return h('div', { class: 'drift', 'data-testid': testid, 'data-drift': drift.exceeds_uncertainty ? 'exceeds' : 'within' },
    h('table', { class: 'moved-table' },
      h('caption', {}, `Change from the previous calibration (run ${prev.history_id ?? '?'}, ${when(prev.solved_at)}${prev.method ? `, ${prev.method}` : ''})`),
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, h('span', { class: 'visually-hidden' }, 'Parameter')),
        ['x', 'y', 'z'].map((a) => h('th', { scope: 'col' }, a)), h('th', { scope: 'col' }, 'Overall'), h('th', { scope: 'col' }, 'Against the uncertainty'))),
      h('tbody', {}, rows.map(([label, unit, values, f, overall, exceeds]) => h('tr', {},
        h('th', { scope: 'row' }, label, unit ? h('span', { class: 'unit' }, ` (${unit})`) : null),
        [0, 1, 2].map((i) => h('td', {}, f(values?.[i]))),
        h('td', {}, overall),
        h('td', {}, verdict(exceeds)))))),
    h('p', { class: 'note' }, drift.exceeds_uncertainty
      ? 'The parameters moved more than this solution’s uncertainty since the previous calibration: the sensor changed, or one of the two runs was done differently.'
      : 'The parameters agree with the previous calibration within this solution’s uncertainty.'));
}

// What params.importIni loaded: each (sensor, range) set, which one is in use now (the
// device's current range) and whether it differs from the device, then the file's warnings.
export function importReport(res) {
  const loaded = res.loaded || [];
  const differs = loaded.some((l) => l.differs_from_device);
  return h('div', { class: 'import-report', 'data-testid': 'import-report' },
    h('p', { class: 'ok-note' }, `✓ Loaded ${loaded.length} parameter set${loaded.length === 1 ? '' : 's'} from ${res.name} into the application${res.file?.hardware ? ` (a ${res.file.hardware} file)` : ''}.`),
    h('ul', {}, loaded.map((l) => h('li', { 'data-loaded': `${l.sensor}/${l.range?.code}`, 'data-active': String(Boolean(l.active)) },
      `${SENSOR_SHORT[l.sensor] || l.sensor} at ${rangeWords(l.range)}: `,
      l.active ? (l.differs_from_device ? 'in use now; differs from the device (≠)' : 'in use now; the device holds the same values')
        : 'kept for when the sensor is set to this range'))),
    differs ? h('p', { class: 'note' }, 'Nothing was written to the device: Save to device stores the values marked ≠.') : null,
    res.warnings?.length ? h('ul', { class: 'warnings' }, res.warnings.map((w) => h('li', { 'data-warning': w.code },
      h('span', { 'aria-hidden': 'true' }, '⚠ '), h('strong', {}, 'Warning: '), w.line ? `line ${w.line}: ` : '', w.message))) : null);
}

export function rangeWords(range) {
  if (!range) return 'an unknown range';
  if (range.label) return range.label;
  if (typeof range.full_scale === 'number') return `±${num(range.full_scale, 3)}${range.unit ? ` ${range.unit}` : ''}`;
  return `range code ${range.code}`;
}
