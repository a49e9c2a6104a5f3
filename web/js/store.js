// The application state, in one place. Views read it and subscribe; they change it only
// through set() or the actions in actions.js, and re-render when it changes (not per frame:
// live samples do not go through the store, see streams.js).

const listeners = new Set();

export const state = {
  // The link to the daemon: connecting | open | reconnecting | signin | closed
  connection: { status: 'connecting', attempt: 0, retry_in_s: 0, message: '' },
  server: null, // server.info
  devices: new Map(), // id -> the device.get form of the device
  appParams: new Map(), // id -> params.get {source: app} result (sensors with differs_from_device)
  runs: new Map(), // `${id}/${sensor}` -> calibration.status result (or null when none)
  solutions: new Map(), // `${id}/${sensor}` -> {shimmer, best, applied, written} solve results
  history: new Map(), // id -> history.list entries of that device
  route: { view: 'lab', device: null, sensor: null },
  selection: new Set(), // device ids selected on the Lab view for a batch
  clientId: null,
  labHosts: null, // lab.hosts, polled by the Hosts view
  labError: null,
};

let scheduled = false;
const changedKeys = new Set();

// Merges `patch` into the state and notifies subscribers once per animation frame.
export function set(patch) {
  for (const [k, v] of Object.entries(patch)) {
    state[k] = v;
    changedKeys.add(k);
  }
  notify();
}

// Marks a key changed after an in-place update of a Map or Set in the state.
export function touch(...keys) {
  for (const k of keys) changedKeys.add(k);
  notify();
}

function notify() {
  if (scheduled) return;
  scheduled = true;
  queueMicrotask(() => {
    scheduled = false;
    const keys = new Set(changedKeys);
    changedKeys.clear();
    for (const fn of [...listeners]) {
      try {
        fn(state, keys);
      } catch (e) {
        console.error('view update failed', e);
      }
    }
  });
}

export function subscribe(fn) {
  listeners.add(fn);
  return () => listeners.delete(fn);
}

export const runKey = (device, sensor) => `${device}/${sensor}`;
