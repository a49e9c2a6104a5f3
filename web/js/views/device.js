// The Device view: connection and streaming, sampling rate, accelerometer option and ranges
// (enabled only where the device accepts them), ALL parameters to and from the device, and a
// tab per sensor (views/sensor.js) for its parameters and calibration.
import { h, replace, text } from '../dom.js';
import { state } from '../store.js';
import { href, go, SENSORS } from '../router.js';
import { SENSOR_LABEL, SENSOR_SHORT } from '../format.js';
import { stateBadge, Outcome, runAction, importReport } from '../components.js';
import { parameterFileInput } from '../files.js';
import * as sensorView from './sensor.js';

export const title = (r) => `${r.device || 'Device'}${r.sensor ? ` · ${SENSOR_SHORT[r.sensor]}` : ''}`;

// Sampling rates the Shimmer clock divides well (32768 Hz / n), as the manual's list.
const RATES_HZ = [10.24, 51.2, 102.4, 128, 204.8, 256, 512, 1024];

function sensorsOf(device) {
  const have = new Set(Object.keys(device.chips || {}));
  return SENSORS.filter((s) => have.has(s));
}

function pickDevice(root, app) {
  const list = [...state.devices.values()];
  replace(root, h('h1', {}, 'Choose a device'),
    list.length ? h('ul', {}, list.map((d) => h('li', {}, h('a', { href: href({ view: 'device', device: d.id }) }, d.name || d.id), ' ', stateBadge(d))))
      : h('p', {}, 'No devices yet. ', h('a', { href: '#/lab' }, 'Add one on the Lab view.')));
}

export function mount(root, { app, route }) {
  let r = route;
  let sensorPanel = null;
  let sensorKey = null;
  const outcome = new Outcome();
  const els = {};

  function build() {
    const device = state.devices.get(r.device);
    if (!r.device || !device) {
      pickDevice(root, app);
      sensorKey = null;
      return false;
    }
    els.heading = h('h1', {}, device.name || device.id);
    els.badge = h('span', {});
    els.lease = h('span', { class: 'note', 'data-lease': '' });
    els.reason = h('span', { class: 'reason' });
    els.connect = h('button', { type: 'button', 'data-action': 'connect' }, 'Connect');
    els.stream = h('button', { type: 'button', 'data-action': 'stream' }, 'Start streaming');
    els.connect.addEventListener('click', () => {
      const d = state.devices.get(r.device);
      const on = d.state === 'connected' || d.state === 'streaming' || d.state === 'reconnecting';
      runAction(els.connect, outcome, () => app.deviceCall(on ? 'device.disconnect' : 'device.connect', r.device), { busyText: on ? 'Disconnecting…' : 'Connecting…' });
    });
    els.stream.addEventListener('click', () => {
      const d = state.devices.get(r.device);
      const on = d.state === 'streaming';
      runAction(els.stream, outcome, () => app.deviceCall(on ? 'device.stopStreaming' : 'device.startStreaming', r.device), { busyText: on ? 'Stopping…' : 'Starting…' });
    });

    // Configuration.
    els.rate = h('select', { id: 'cfg-rate' });
    els.option = h('select', { id: 'cfg-accel-option' }, h('option', { value: 'lowNoise' }, 'Low-noise'), h('option', { value: 'wideRange' }, 'Wide-range'));
    els.ranges = {};
    const rangeFields = [];
    for (const [key, label] of [['wrAccel', 'Wide-range accelerometer range'], ['gyro', 'Gyroscope range'], ['mag', 'Magnetometer range']]) {
      els.ranges[key] = h('select', { id: `cfg-range-${key}` });
      rangeFields.push(h('div', { class: 'field', 'data-range': key }, h('label', { for: `cfg-range-${key}` }, label), els.ranges[key]));
    }
    els.apply = h('button', { type: 'submit', class: 'primary' }, 'Apply configuration');
    els.configForm = h('form', { class: 'toolbar', 'aria-label': 'Device configuration' },
      h('div', { class: 'field' }, h('label', { for: 'cfg-rate' }, 'Sampling rate'), els.rate),
      h('div', { class: 'field', 'data-range': 'option' }, h('label', { for: 'cfg-accel-option' }, 'Accelerometer'), els.option),
      rangeFields, els.apply);
    els.configNote = h('p', { class: 'note' });
    els.configForm.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const d = state.devices.get(r.device);
      const params = {};
      const rate = Number(els.rate.value);
      if (rate && Math.abs(rate - (d.rate_hz || 0)) > 1e-6) params.rate_hz = rate;
      if (d.hardware === 'Shimmer3') {
        params.accel = { option: els.option.value };
        // The wide-range accelerometer by name: `accel.range` would be the range of the
        // accelerometer the option selects, the low-noise one by default.
        const code = els.ranges.wrAccel.value;
        if (code !== '' && Number(code) !== d.ranges?.wrAccel?.code) params.wrAccel = { range_code: Number(code) };
      }
      for (const k of ['gyro', 'mag']) {
        const code = els.ranges[k].value;
        if (code !== '' && Number(code) !== d.ranges?.[k]?.code) params[k] = { range_code: Number(code) };
      }
      runAction(els.apply, outcome, () => app.deviceCall('device.configure', r.device, params), { busyText: 'Applying…', okText: 'Configuration applied' });
    });

    // ALL parameters.
    els.writeAll = h('button', { type: 'button', 'data-action': 'write-all' }, 'Save ALL to device');
    els.readAll = h('button', { type: 'button', 'data-action': 'read-all' }, 'Load ALL from device');
    els.resetAll = h('button', { type: 'button', class: 'danger', 'data-action': 'reset-all' }, 'Reset ALL on device…');
    els.writeAll.addEventListener('click', () => runAction(els.writeAll, outcome, async () => {
      const res = await app.rpc.call('params.writeToDevice', { device: r.device }, { timeoutMs: 60000 });
      await app.refreshDevice(r.device);
      await app.refreshAppParams(r.device);
      return res;
    }, { busyText: 'Writing…', okText: (res) => `Stored on the device and read back: ${(res.written || []).map((w) => SENSOR_SHORT[w.sensor] || w.sensor).join(', ') || 'nothing to write'}${res.skipped?.length ? ` (skipped: ${res.skipped.map((s) => SENSOR_SHORT[s.sensor || s] || s.sensor || s).join(', ')})` : ''}` }));
    els.readAll.addEventListener('click', () => runAction(els.readAll, outcome, async () => {
      await app.deviceCall('params.readFromDevice', r.device);
      await app.refreshAppParams(r.device);
    }, { busyText: 'Reading…', okText: 'Read the calibration memory of the device again' }));
    els.resetAll.addEventListener('click', () => {
      const d = state.devices.get(r.device);
      if (!confirm(`Reset the calibration memory of ${d.name || d.id} to the firmware defaults? The parameters stored on the device are lost (the application's and the history's are kept).`)) return;
      runAction(els.resetAll, outcome, async () => {
        await app.deviceCall('params.resetDevice', r.device);
        await app.refreshAppParams(r.device);
      }, { busyText: 'Resetting…', okText: 'The device holds the firmware defaults now' });
    });

    // ALL parameters to and from a file (.ini): the application's parameters of every sensor
    // and every range it holds; loading fills the application only.
    els.saveFile = h('button', { type: 'button', 'data-action': 'save-all-file' }, 'Save ALL to file');
    els.loadFile = h('button', { type: 'button', 'data-action': 'load-all-file' }, 'Load ALL from file…');
    els.fileInput = parameterFileInput('load-all-file-input');
    els.saveFile.addEventListener('click', () => runAction(els.saveFile, outcome, () => app.saveParametersToFile(r.device),
      { busyText: 'Saving…', okText: (x) => `Saved ${x.name}: ${x.sets.length} parameter set${x.sets.length === 1 ? '' : 's'} of the application (every sensor, every range it holds).` }));
    els.loadFile.addEventListener('click', () => runAction(els.loadFile, outcome, () => {
      const d = state.devices.get(r.device);
      return app.loadParametersFromFile(r.device, els.fileInput, {
        confirmOverride: (e, name) => confirm(`${name} is for other hardware: ${e.message}. Load its parameters into ${d.name || d.id} anyway?`),
      });
    }, { busyText: 'Loading…', okText: (res) => (!res ? '' : res.declined ? `${res.name} was not loaded: it is for other hardware.` : importReport(res)) }));

    els.tablist = h('div', { role: 'tablist', 'aria-label': 'Sensors' });
    els.tabpanel = h('div', { role: 'tabpanel', id: 'sensor-panel', tabindex: '0' });

    replace(root,
      h('p', {}, h('a', { href: '#/lab' }, '← Lab')),
      h('header', { class: 'device-head' }, els.heading, h('p', {}, els.badge, ' ', els.reason, ' ', els.lease)),
      h('section', { class: 'panel', 'aria-labelledby': 'conn-title' },
        h('h2', { id: 'conn-title' }, 'Connection'),
        h('div', { class: 'actions' }, els.connect, els.stream, h('a', { class: 'button', href: href({ view: 'data', device: r.device }) }, 'Live data')),
        h('h2', {}, 'Configuration'), els.configForm, els.configNote,
        h('h2', {}, 'All sensors'),
        h('div', { class: 'actions' }, els.writeAll, els.readAll, els.resetAll),
        h('div', { class: 'actions' }, els.saveFile, els.loadFile, els.fileInput),
        outcome.el),
      els.tablist, els.tabpanel);
    return true;
  }

  function fillSelect(select, options, current) {
    const want = options.map((o) => `${o.value}|${o.label}`).join(',');
    if (select.dataset.options !== want) {
      replace(select, options.map((o) => h('option', { value: o.value }, o.label)));
      select.dataset.options = want;
      select.dataset.shown = '';
    }
    // Show the device's value unless the user is choosing another.
    const shown = String(current ?? '');
    if (select.dataset.shown !== shown && document.activeElement !== select) {
      select.value = shown;
      select.dataset.shown = shown;
    }
  }

  function updateDevice() {
    const d = state.devices.get(r.device);
    if (!d) return;
    text(els.heading, d.name || d.id);
    replace(els.badge, stateBadge(d));
    text(els.reason, d.state === 'reconnecting' || d.state === 'disconnected' ? d.reason || d.last_error?.message || '' : '');
    const mine = app.heldByMe(d);
    const other = app.heldByOther(d);
    text(els.lease, !d.lease ? 'Free' : mine ? 'Held by this browser' : `Held by another client (${d.lease.peer || d.lease.client_id}): you can watch`);
    els.lease.dataset.lease = !d.lease ? 'free' : mine ? 'mine' : 'other';
    const connected = d.state === 'connected' || d.state === 'streaming';
    text(els.connect, connected ? 'Disconnect' : d.state === 'reconnecting' ? 'Stop reconnecting' : 'Connect');
    els.connect.className = connected ? '' : 'primary';
    els.connect.disabled = other || d.state === 'connecting';
    text(els.stream, d.state === 'streaming' ? 'Stop streaming' : 'Start streaming');
    els.stream.disabled = other || !connected;
    const configurable = connected && !other;
    for (const el of [els.rate, els.option, els.apply, ...Object.values(els.ranges), els.writeAll, els.readAll, els.resetAll]) el.disabled = !configurable;
    els.resetAll.disabled = !configurable || d.capabilities?.reset_calibration === false;
    // Files need the device's hardware and chips (known once it was connected).
    els.saveFile.disabled = !d.hardware;
    els.loadFile.disabled = !d.hardware || other;
    text(els.configNote, !connected ? 'Connect the device to change its configuration.' : other ? 'Another client holds this device; you can watch but not change it.' : d.state === 'streaming' ? 'Changing a range while a calibration runs aborts that run (a calibration belongs to one range).' : '');

    const rates = [...RATES_HZ];
    if (d.rate_hz && !rates.some((x) => Math.abs(x - d.rate_hz) < 1e-3)) rates.push(d.rate_hz);
    rates.sort((a, b) => a - b);
    fillSelect(els.rate, rates.map((x) => ({ value: String(x), label: `${x} Hz` })), d.rate_hz ? String(rates.find((x) => Math.abs(x - d.rate_hz) < 1e-3)) : '');
    const shimmer3 = d.hardware === 'Shimmer3';
    els.option.closest('.field').hidden = !shimmer3;
    fillSelect(els.option, [{ value: 'lowNoise', label: 'Low-noise' }, { value: 'wideRange', label: 'Wide-range' }], d.accel_option || 'lowNoise');
    for (const k of ['wrAccel', 'gyro', 'mag']) {
      const options = d.range_options?.[k] || [];
      els.ranges[k].closest('.field').hidden = options.length === 0;
      if (options.length <= 1) els.ranges[k].disabled = true;
      fillSelect(els.ranges[k], options.map((o) => ({ value: String(o.code), label: o.label || `code ${o.code}` })), d.ranges?.[k]?.code ?? '');
    }

    // Tabs: one per sensor the device has.
    const sensors = d.hardware ? sensorsOf(d) : [];
    const current = r.sensor && sensors.includes(r.sensor) ? r.sensor : sensors[0] || null;
    const tabsKey = `${sensors.join(',')}|${current}`;
    if (els.tablist.dataset.key !== tabsKey) {
      els.tablist.dataset.key = tabsKey;
      const hadFocus = els.tablist.contains(document.activeElement);
      replace(els.tablist, sensors.map((s) => {
        const tab = h('a', { role: 'tab', id: `tab-${s}`, href: href({ view: 'device', device: r.device, sensor: s }),
          'aria-selected': String(s === current), 'aria-controls': 'sensor-panel', tabindex: s === current ? '0' : '-1', class: 'button' }, SENSOR_LABEL[s]);
        tab.addEventListener('keydown', (ev) => {
          const i = sensors.indexOf(s);
          const next = ev.key === 'ArrowRight' ? sensors[(i + 1) % sensors.length] : ev.key === 'ArrowLeft' ? sensors[(i + sensors.length - 1) % sensors.length] : null;
          if (next) {
            ev.preventDefault();
            go({ view: 'device', device: r.device, sensor: next });
          }
        });
        return tab;
      }));
      // Arrow keys move between tabs: the focus follows to the tab now selected.
      if (hadFocus && current) document.getElementById(`tab-${current}`)?.focus();
      if (!sensors.length) replace(els.tabpanel, h('p', { class: 'note' }, d.hardware ? 'This device has no sensor shimmercal calibrates.' : 'Connect the device once to see its sensors.'));
    }
    const key = current ? `${r.device}/${current}` : null;
    if (key !== sensorKey) {
      sensorPanel?.unmount?.();
      sensorPanel = null;
      sensorKey = key;
      if (current) {
        els.tabpanel.setAttribute('aria-labelledby', `tab-${current}`);
        els.tabpanel.replaceChildren();
        sensorPanel = sensorView.mount(els.tabpanel, { app, device: r.device, sensor: current });
      }
    }
  }

  let built = false;
  return {
    route(next) {
      const deviceChanged = next.device !== r.device;
      r = next;
      if (deviceChanged) {
        sensorPanel?.unmount?.();
        sensorPanel = null;
        sensorKey = null;
        built = false;
      }
      this.update(state, new Set(['devices', 'runs', 'appParams']));
    },
    update(s, keys) {
      if (!built || keys.has('devices')) {
        if (!built) built = build();
        else if (!s.devices.has(r.device)) built = build();
        if (built) updateDevice();
      }
      sensorPanel?.update?.(s, keys);
    },
    unmount() {
      sensorPanel?.unmount?.();
    },
  };
}
