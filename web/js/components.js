// Small pieces several views share: state badges, error boxes, buttons that show their work.
import { h, replace } from './dom.js';
import { STATE_LOOK } from './format.js';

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
      if (okText) outcome.ok(typeof okText === 'function' ? okText(result) : okText);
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
