// Boot: the router picks a view module, the app module keeps the state in step with the
// daemon, and the shell (link status, banner, sign-in) follows the state.
import { state, subscribe, set } from './store.js';
import { parseRoute } from './router.js';
import * as app from './app.js';
import { text } from './dom.js';
import * as lab from './views/lab.js';
import * as hosts from './views/hosts.js';
import * as device from './views/device.js';
import * as data from './views/data.js';
import * as history from './views/history.js';
import * as batch from './views/batch.js';

// Every view is loaded with the page: a module fetched later would fail for good if the daemon
// were away at that moment (a failed module fetch is not retried), and they are small.
const views = { lab, device, data, history, batch, hosts };

const root = document.getElementById('view');
let current = null; // {name, device, sensor, instance}

function route() {
  const r = parseRoute(location.hash);
  // A view without a device falls back to the last one looked at.
  if ((r.view === 'device' || r.view === 'data') && !r.device && state.route.device) r.device = state.route.device;
  set({ route: r });
  for (const a of document.querySelectorAll('#nav a')) {
    if (a.dataset.view === r.view) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  if (current && current.name === r.view && current.instance.route) {
    current.instance.route(r);
    return;
  }
  const mod = views[r.view];
  if (current) current.instance.unmount?.();
  root.replaceChildren();
  const instance = mod.mount(root, { app, route: r });
  current = { name: r.view, instance };
  instance.update?.(state, new Set(['devices', 'runs', 'appParams', 'route', 'connection']));
  document.title = `shimmercal · ${mod.title ? mod.title(r) : r.view}`;
}

subscribe((s, keys) => {
  if (current) current.instance.update?.(s, keys);
  if (keys.has('connection')) showConnection(s.connection);
});

const LINK_LOOK = {
  connecting: ['◌', 'Connecting to the daemon…'],
  open: ['●', 'Connected to the daemon'],
  reconnecting: ['↻', 'Daemon unreachable, reconnecting'],
  signin: ['🔒', 'Sign-in needed'],
};

function showConnection(c) {
  const el = document.getElementById('link-status');
  const [icon, word] = LINK_LOOK[c.status] || ['?', c.status];
  el.dataset.status = c.status;
  text(el.querySelector('.state-icon'), icon);
  const retry = c.status === 'reconnecting' && c.retry_in_s ? ` (next try in ${c.retry_in_s} s)` : '';
  text(el.querySelector('.link-word'), `${word}${retry}`);
  const banner = document.getElementById('banner');
  if (c.status === 'reconnecting') {
    banner.hidden = false;
    text(banner, `The dashboard lost its connection to shimmercald${c.message ? `: ${c.message}` : ''}. It reconnects by itself; what you see may be out of date until then.`);
  } else banner.hidden = true;
  if (c.status === 'open') app.announce('Connected to the daemon');
  if (c.status === 'reconnecting' && c.attempt === 1) app.announce('Lost the connection to the daemon; reconnecting');
  const dialog = document.getElementById('signin');
  if (c.status === 'signin') {
    text(document.getElementById('signin-why'), `${c.message[0].toUpperCase()}${c.message.slice(1)}. Enter the token from the daemon's token file.`);
    if (!dialog.open) dialog.showModal();
  } else if (dialog.open) dialog.close();
}

document.getElementById('signin-form').addEventListener('submit', (ev) => {
  const token = document.getElementById('signin-token').value.trim();
  if (!token) {
    ev.preventDefault();
    return;
  }
  document.getElementById('signin-token').value = '';
  app.signIn(token);
});

window.addEventListener('hashchange', route);
app.start();
route();
