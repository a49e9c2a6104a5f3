// The dashboard's model of the daemon: keeps the store in step with the daemon through the
// RPC client (devices, application parameters, calibration runs) and turns `event`
// notifications into state changes. Views call these functions; none of them touches the DOM
// except announce(), which speaks through the page's ARIA live region.
import { RpcClient } from './rpc.js';
import { state, set, touch, runKey } from './store.js';
import { SENSORS } from './router.js';
import { saveTextFile, readPickedFile } from './files.js';

const TOKEN_KEY = 'shimmercal.token';

function socketUrl() {
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${scheme}//${location.host}/ws`;
}

export const rpc = new RpcClient({ url: socketUrl(), token: sessionStorage.getItem(TOKEN_KEY) });

// Listeners for run events (progress, completed, failed, solutionReady) by `${device}/${sensor}`.
const runListeners = new Map();
export function onRunEvent(device, sensor, fn) {
  const key = runKey(device, sensor);
  if (!runListeners.has(key)) runListeners.set(key, new Set());
  runListeners.get(key).add(fn);
  return () => runListeners.get(key)?.delete(fn);
}

// Listeners for every event (the batch view, the history view).
const eventListeners = new Set();
export function onEvent(fn) {
  eventListeners.add(fn);
  return () => eventListeners.delete(fn);
}

let liveRegion = null;
let lastAnnouncement = '';
export function announce(message) {
  if (!liveRegion) liveRegion = document.getElementById('announcer');
  if (!liveRegion || !message || message === lastAnnouncement) return;
  lastAnnouncement = message;
  liveRegion.textContent = message;
}

export function signIn(token) {
  sessionStorage.setItem(TOKEN_KEY, token);
  rpc.setToken(token);
}

export function signOut() {
  sessionStorage.removeItem(TOKEN_KEY);
  rpc.setToken(null);
}

export async function refreshDevices() {
  const list = await rpc.call('devices.list');
  const devices = new Map();
  for (const d of list.devices) devices.set(d.id, d);
  set({ devices });
  await Promise.all(list.devices.filter((d) => d.hardware).map((d) => refreshAppParams(d.id).catch(() => {})));
  return devices;
}

export async function refreshDevice(id) {
  const d = await rpc.call('device.get', { device: id });
  state.devices.set(id, d);
  touch('devices');
  return d;
}

// Throttled device.get after events (a burst of events makes one call).
const pendingRefresh = new Map();
export function refreshDeviceSoon(id, { params = false } = {}) {
  const p = pendingRefresh.get(id) || { params: false, timer: null };
  p.params = p.params || params;
  if (!p.timer) {
    p.timer = setTimeout(async () => {
      pendingRefresh.delete(id);
      try {
        const d = await refreshDevice(id);
        if (p.params && d.hardware) await refreshAppParams(id);
      } catch {
        /* removed meanwhile, or disconnected from the daemon */
      }
    }, 150);
  }
  pendingRefresh.set(id, p);
}

export async function refreshAppParams(id) {
  const r = await rpc.call('params.get', { device: id, source: 'app' });
  state.appParams.set(id, r);
  touch('appParams');
  return r;
}

export async function refreshRun(device, sensor) {
  try {
    const status = await rpc.call('calibration.status', { device, sensor });
    state.runs.set(runKey(device, sensor), status);
  } catch (e) {
    if (e.errorName !== 'runNotFound') throw e;
    state.runs.set(runKey(device, sensor), null);
  }
  touch('runs');
  return state.runs.get(runKey(device, sensor));
}

// The lease: does this browser hold the device?
export function heldByMe(device) {
  return Boolean(device && device.lease && state.clientId && device.lease.client_id === state.clientId);
}
export function heldByOther(device) {
  return Boolean(device && device.lease && !heldByMe(device));
}
export function noteLease(device) {
  // The daemon gives a lease to the caller of a successful connect or calibration.start:
  // that is how this page learns its own client id.
  if (device && device.lease && device.lease.client_id) set({ clientId: device.lease.client_id });
}

export async function deviceCall(method, device, params = {}) {
  const result = await rpc.call(method, { device, ...params });
  if (result && result.id === device && result.state) {
    state.devices.set(device, result);
    noteLease(result);
    touch('devices');
  }
  return result;
}

// Parameter files (.ini, the manual's save/load workflow): the daemon writes and reads the
// text (params.exportIni, params.importIni); the browser saves and picks the file.
// `sensors` empty or absent: ALL. Every range the application holds is saved.
export async function saveParametersToFile(device, { sensors } = {}) {
  const res = await rpc.call('params.exportIni', { device, ...(sensors?.length ? { sensors } : {}), ranges: 'all', source: 'app' });
  const saved = saveTextFile(res.filename, res.text);
  return { ...saved, sets: res.sets || [] };
}

// Loads a file the user picks into the application (never the device). A file of other
// hardware is refused by the daemon; `confirmOverride(error)` decides whether to load it
// anyway ({declined: true} when not). Returns null when no file was picked.
export async function loadParametersFromFile(device, input, { sensors, confirmOverride } = {}) {
  const picked = await readPickedFile(input);
  if (!picked) return null;
  const params = { device, text: picked.text, ...(sensors?.length ? { sensors } : {}) };
  let res;
  try {
    res = await rpc.call('params.importIni', params);
  } catch (e) {
    if (e.errorName !== 'hardwareMismatch' || !confirmOverride) {
      e.message = `${picked.name}: ${e.message}`;
      throw e;
    }
    if (!confirmOverride(e, picked.name)) return { name: picked.name, declined: true };
    res = await rpc.call('params.importIni', { ...params, override_hardware: true });
  }
  await refreshAppParams(device).catch(() => {});
  announce(`Loaded ${res.loaded?.length || 0} parameter sets from ${picked.name} into the application`);
  return { name: picked.name, ...res };
}

function onEventNotification(e) {
  for (const fn of eventListeners) fn(e);
  const id = e.device;
  switch (e.type) {
    case 'deviceAdded':
    case 'deviceRemoved':
      refreshDevices().catch(() => {});
      if (e.type === 'deviceRemoved') announce(`Device ${id} was removed`);
      return;
    case 'deviceState': {
      const d = state.devices.get(id);
      if (d) {
        d.state = e.state;
        d.reason = e.reason;
        if (e.error) d.last_error = e.error;
        touch('devices');
      }
      announce(`${d?.name || id}: ${e.state}${e.reason ? ` (${e.reason})` : ''}`);
      refreshDeviceSoon(id, { params: e.state === 'connected' || e.state === 'streaming' });
      return;
    }
    case 'deviceLease': {
      const d = state.devices.get(id);
      if (d) {
        d.lease = e.lease;
        touch('devices');
      }
      return;
    }
    case 'deviceConfigured':
    case 'deviceParameters':
      refreshDeviceSoon(id, { params: true });
      return;
    case 'deviceCounters':
      return;
    case 'appParameters':
      refreshAppParams(id).catch(() => {});
      break;
    default:
      break;
  }
  if (e.sensor) {
    const key = runKey(id, e.sensor);
    const run = state.runs.get(key);
    if (run && e.type === 'stepProgress') {
      run.progress = e;
    }
    for (const fn of runListeners.get(key) || []) fn(e);
    if (e.type !== 'stepProgress') refreshRun(id, e.sensor).catch(() => {});
  }
}

let eventsSub = null;
export function start() {
  rpc.addEventListener('status', (ev) => set({ connection: ev.detail }));
  rpc.addEventListener('open', async (ev) => {
    set({ server: ev.detail });
    try {
      await refreshDevices();
      // Runs in progress survive a page reload or a daemon reconnection.
      for (const d of state.devices.values()) {
        if (d.hardware) for (const s of SENSORS) refreshRun(d.id, s).catch(() => {});
      }
    } catch (e) {
      console.warn('devices.list failed', e);
    }
  });
  eventsSub = rpc.subscribe('events.subscribe', {}, onEventNotification);
  rpc.start();
}

export function stop() {
  if (eventsSub) eventsSub.close();
}
