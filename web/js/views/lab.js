// The Lab view (home): a card per device with its state, identity, lease and per-sensor
// calibration; scan, add by URI, remove; select several devices for a batch calibration.
import { h, replace, text } from '../dom.js';
import { state, touch } from '../store.js';
import { href, go, SENSORS } from '../router.js';
import { SENSOR_SHORT, when, ago } from '../format.js';
import { stateBadge, Outcome, runAction, errorBox } from '../components.js';

export const title = () => 'Lab';

// Latest history entry per device and sensor: "calibrated when, by which method".
async function loadHistory(app, id) {
  try {
    const r = await app.rpc.call('history.list', { device: id, limit: 50 });
    state.history.set(id, r.entries);
    touch('history');
  } catch {
    /* no history: the cards say "not calibrated" */
  }
}

function sensorRows(device, appParams, history) {
  const available = new Set((device.calibration || []).map((c) => c.sensor));
  for (const s of Object.keys(device.chips || {})) available.add(s);
  const rows = [];
  for (const sensor of SENSORS) {
    if (device.hardware && !available.has(sensor)) continue;
    const app = appParams?.sensors?.find((p) => p.sensor === sensor);
    const last = history?.find((e) => e.sensor === sensor && !e.quality?.error);
    const differs = app?.differs_from_device;
    // What the device holds at the current range: its own calibration or the datasheet values.
    const range = device.ranges?.[sensor]?.code;
    const stored = (device.calibration || []).find((c) => c.sensor === sensor && c.range?.code === range);
    const onDevice = stored?.source === 'stored';
    rows.push(h('tr', { 'data-sensor': sensor },
      h('th', { scope: 'row' }, SENSOR_SHORT[sensor]),
      h('td', {}, last ? h('span', { class: 'badge done' }, '✓ calibrated')
        : onDevice ? h('span', { class: 'badge stored', title: 'the device holds calibration parameters for this range' }, 'stored on device')
          : h('span', { class: 'badge none' }, 'datasheet values')),
      h('td', {}, last ? `${ago(last.created_at) || when(last.created_at)}, ${last.method}` : stored?.calibrated_at ? when(stored.calibrated_at) : '–'),
      h('td', {}, differs ? h('span', { class: 'badge differs', title: 'the application holds parameters that are not on the device yet' }, '≠ not written to device') : app ? 'same as device' : '–')));
  }
  return rows;
}

function card(app, device) {
  const appParams = state.appParams.get(device.id);
  const history = state.history.get(device.id);
  const selected = state.selection.has(device.id);
  const outcome = new Outcome();
  const name = device.name || device.bt_name || device.id;
  const lease = device.lease;
  const leaseText = !lease ? 'free' : app.heldByMe(device) ? 'this browser' : `another client (${lease.peer || lease.client_id})`;
  const chips = device.chips ? SENSORS.filter((s) => device.chips[s]).map((s) => `${SENSOR_SHORT[s]}: ${device.chips[s]}`).join(', ') : '';
  const connected = device.state === 'connected' || device.state === 'streaming';

  const connectBtn = h('button', { type: 'button', class: connected ? '' : 'primary', 'data-action': connected ? 'disconnect' : 'connect',
    disabled: device.state === 'connecting' || app.heldByOther(device) },
  connected ? 'Disconnect' : device.state === 'reconnecting' ? 'Stop reconnecting' : 'Connect');
  connectBtn.addEventListener('click', () => runAction(connectBtn, outcome,
    () => app.deviceCall(connected || device.state === 'reconnecting' ? 'device.disconnect' : 'device.connect', device.id),
    { busyText: connected ? 'Disconnecting…' : 'Connecting…' }));

  const removeBtn = h('button', { type: 'button', class: 'danger', 'data-action': 'remove' }, 'Remove');
  removeBtn.addEventListener('click', () => {
    if (!confirm(`Remove ${name} from the daemon's device list? Its calibration history is kept.`)) return;
    runAction(removeBtn, outcome, async () => {
      await app.rpc.call('devices.remove', { device: device.id });
      state.selection.delete(device.id);
      await app.refreshDevices();
    });
  });

  const checkbox = h('input', { type: 'checkbox', id: `sel-${device.id}`, checked: selected,
    onchange: (ev) => {
      if (ev.target.checked) state.selection.add(device.id);
      else state.selection.delete(device.id);
      touch('selection');
    } });

  return h('article', { class: 'panel device-card', 'data-device': device.id, 'aria-labelledby': `name-${device.id}` },
    h('header', {},
      h('div', {},
        h('h2', { id: `name-${device.id}` }, h('a', { href: href({ view: 'device', device: device.id }) }, name)),
        h('div', { class: 'id' }, device.id)),
      h('label', { class: 'select', for: `sel-${device.id}` }, checkbox, 'Select')),
    h('p', {}, stateBadge(device),
      device.state === 'reconnecting' || device.last_error
        ? h('span', { class: 'reason' }, ' ', device.reason || device.last_error?.message || '')
        : device.reason && device.state === 'disconnected' ? h('span', { class: 'muted' }, ' ', device.reason) : null),
    h('dl', {},
      h('dt', {}, 'Hardware'), h('dd', {}, device.hardware || 'not known until connected'),
      h('dt', {}, 'Firmware'), h('dd', {}, device.firmware || '–'),
      chips ? [h('dt', {}, 'Chips'), h('dd', {}, chips)] : null,
      h('dt', {}, 'Battery'), h('dd', {}, typeof device.battery_volts === 'number' ? `${device.battery_volts.toFixed(2)} V` : '–'),
      h('dt', {}, 'Held by'), h('dd', { 'data-lease': lease ? 'held' : 'free' }, leaseText),
      h('dt', {}, 'Link'), h('dd', {}, device.uri)),
    device.hardware ? h('table', { class: 'sensor-table' },
      h('caption', { class: 'visually-hidden' }, `Calibration of ${name}`),
      h('thead', {}, h('tr', {}, h('th', {}, 'Sensor'), h('th', {}, 'Status'), h('th', {}, 'Last run'), h('th', {}, 'App vs device'))),
      h('tbody', {}, sensorRows(device, appParams, history))) : null,
    h('div', { class: 'actions' }, connectBtn,
      h('a', { class: 'button', href: href({ view: 'device', device: device.id }) }, 'Calibrate…'),
      h('a', { class: 'button', href: href({ view: 'data', device: device.id }) }, 'Data'),
      removeBtn),
    outcome.el);
}

function addForm(app) {
  const outcome = new Outcome();
  const uri = h('input', { id: 'add-uri', name: 'uri', required: true, placeholder: '/dev/rfcomm0, bt://00:06:66:AA:BB:CC or tcp://host:port', size: 40, maxlength: 256 });
  const name = h('input', { id: 'add-name', name: 'name', placeholder: 'optional', maxlength: 128 });
  const submit = h('button', { type: 'submit', class: 'primary' }, 'Add device');
  const form = h('form', { class: 'toolbar', 'aria-label': 'Add a device by URI' },
    h('div', { class: 'field' }, h('label', { for: 'add-uri' }, 'Device URI'), uri),
    h('div', { class: 'field' }, h('label', { for: 'add-name' }, 'Name'), name),
    submit);
  form.addEventListener('submit', (ev) => {
    ev.preventDefault();
    runAction(submit, outcome, async () => {
      const params = { uri: uri.value.trim() };
      if (name.value.trim()) params.name = name.value.trim();
      const r = await app.rpc.call('devices.add', params);
      uri.value = '';
      name.value = '';
      await app.refreshDevices();
      return r;
    }, { okText: (r) => `Added ${r.id}` });
  });
  return h('div', {}, form, outcome.el);
}

function scanPanel(app) {
  const outcome = new Outcome();
  const results = h('div', { class: 'scan-results' });
  const btn = h('button', { type: 'button', 'data-action': 'scan' }, 'Scan for devices');
  btn.addEventListener('click', () => runAction(btn, outcome, async () => {
    const r = await app.rpc.call('devices.scan');
    const known = new Set([...state.devices.values()].map((d) => d.uri));
    const rows = r.ports.map((p) => {
      const add = h('button', { type: 'button', disabled: known.has(p.uri) }, known.has(p.uri) ? 'Added' : 'Add');
      add.addEventListener('click', () => runAction(add, outcome, async () => {
        await app.rpc.call('devices.add', { uri: p.uri });
        await app.refreshDevices();
        add.textContent = 'Added';
        add.disabled = true;
      }));
      return h('tr', {}, h('td', {}, p.uri), h('td', {}, p.description || p.kind), h('td', {}, p.likely_shimmer ? 'likely a Shimmer' : ''), h('td', {}, add));
    });
    const notes = [r.bluez_message, r.serial_message].filter(Boolean).map((m) => h('p', { class: 'note' }, m));
    replace(results, rows.length
      ? h('table', {}, h('thead', {}, h('tr', {}, h('th', {}, 'URI'), h('th', {}, 'What'), h('th', {}, ''), h('th', {}, ''))), h('tbody', {}, rows))
      : h('p', { class: 'note' }, 'No serial ports or paired Shimmers found.'), notes);
  }, { busyText: 'Scanning…' }));
  return h('div', {}, btn, results, outcome.el);
}

export function mount(root, { app }) {
  const heading = h('h1', {}, 'Lab');
  const summary = h('p', { class: 'note', id: 'lab-summary' });
  const batchBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'batch', disabled: true }, 'Calibrate selected together');
  batchBtn.addEventListener('click', () => go({ view: 'batch' }));
  const cards = h('div', { class: 'cards', id: 'device-cards' });
  const empty = h('p', { class: 'note', hidden: true }, 'No devices yet: scan for paired Shimmers and serial ports, or add one by its URI.');
  root.append(heading, summary,
    h('section', { class: 'panel', 'aria-labelledby': 'add-title' }, h('h2', { id: 'add-title' }, 'Add devices'), scanPanel(app), addForm(app)),
    h('div', { class: 'actions' }, batchBtn, h('span', { class: 'note', id: 'selection-note' })),
    empty, cards);

  const historyAsked = new Set();
  return {
    update(s, keys) {
      if (!['devices', 'appParams', 'history', 'selection', 'clientId'].some((k) => keys.has(k))) return;
      const list = [...s.devices.values()];
      for (const d of list) {
        if (!historyAsked.has(d.id)) {
          historyAsked.add(d.id);
          loadHistory(app, d.id);
        }
      }
      for (const id of [...s.selection]) if (!s.devices.has(id)) s.selection.delete(id);
      const streaming = list.filter((d) => d.state === 'streaming').length;
      const connected = list.filter((d) => d.state === 'connected' || d.state === 'streaming').length;
      text(summary, `${list.length} device${list.length === 1 ? '' : 's'}, ${connected} connected, ${streaming} streaming.`);
      empty.hidden = list.length > 0;
      // Keep focus where it was across the re-render (a card's button, say).
      const focused = document.activeElement;
      const focusKey = focused && root.contains(focused) ? [focused.closest('[data-device]')?.dataset.device, focused.dataset.action || focused.id] : null;
      replace(cards, list.map((d) => card(app, d)));
      if (focusKey && focusKey[0]) {
        const again = cards.querySelector(`[data-device="${CSS.escape(focusKey[0])}"] ${focusKey[1] && !focusKey[1].startsWith('sel-') ? `[data-action="${focusKey[1]}"]` : 'input[type=checkbox]'}`);
        again?.focus();
      }
      batchBtn.disabled = s.selection.size < 1;
      text(document.getElementById('selection-note'), s.selection.size ? `${s.selection.size} selected` : 'Select devices to calibrate them together on one stand.');
    },
  };
}
