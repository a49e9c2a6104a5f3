// The Hosts view: every shimmercald of the lab as this daemon sees it on its MQTT broker
// (lab.hosts), a card per host with its devices and their calibration progress. lab.hosts is
// polled while the view is shown: the lab's state changes seldom and a poll survives reconnects.
import { h, replace, text } from '../dom.js';
import { state, set } from '../store.js';
import { SENSOR_SHORT } from '../format.js';
import { stateBadge, errorBox } from '../components.js';

export const title = () => 'Hosts';

const POLL_MS = 2000;

function progressText(progress) {
  return Object.entries(progress || {}).map(([sensor, r]) => {
    let part = `${SENSOR_SHORT[sensor] || sensor} ${r.state || ''}`;
    if (r.step) part += ` ${r.step}${typeof r.fraction === 'number' ? ` ${Math.round(100 * r.fraction)}%` : ''}`;
    const done = Array.isArray(r.completed_steps) ? r.completed_steps.length : 0;
    if (done) part += ` (${done} step${done === 1 ? '' : 's'} done)`;
    return part;
  }).join('; ');
}

function deviceRow(d) {
  const progress = progressText(d.calibration_progress);
  const badge = d.reachable ? stateBadge(d)
    : h('span', { class: 'state state-unreachable', 'data-state': 'unreachable', title: `last published: ${d.last_state}` },
      h('span', { class: 'state-icon', 'aria-hidden': 'true' }, '✕'), ' Unreachable');
  return h('tr', { 'data-device': d.id },
    h('th', { scope: 'row', title: d.name || '' }, d.id),
    h('td', {}, badge),
    h('td', {}, d.hardware || '–'),
    h('td', { 'data-progress': '' }, progress || '–'));
}

function hostCard(host) {
  const url = host.dashboard_url;
  return h('article', { class: 'panel host-card', 'data-host': host.host, 'data-online': String(host.online), 'aria-labelledby': `host-${host.host}` },
    h('header', {},
      h('h2', { id: `host-${host.host}` }, host.host),
      h('span', { class: `state ${host.online ? 'state-connected' : 'state-unreachable'}`, 'data-host-state': host.online ? 'online' : 'offline' },
        h('span', { class: 'state-icon', 'aria-hidden': 'true' }, host.online ? '●' : '✕'), ' ',
        host.online ? 'Online' : `Offline${host.reason ? ` (${host.reason})` : ''}`)),
    h('dl', {},
      h('dt', {}, 'Version'), h('dd', {}, host.version ? `shimmercald ${host.version} (API ${host.api_version || '?'})` : 'not known (no status seen)'),
      h('dt', {}, 'Dashboard'), h('dd', {}, url ? h('a', { href: url, target: '_blank', rel: 'noopener' }, url) : '–')),
    host.devices.length
      ? h('table', { class: 'sensor-table' },
        h('caption', { class: 'visually-hidden' }, `Devices of ${host.host}`),
        h('thead', {}, h('tr', {}, h('th', {}, 'Device'), h('th', {}, 'State'), h('th', {}, 'Hardware'), h('th', {}, 'Calibration'))),
        h('tbody', {}, host.devices.map(deviceRow)))
      : h('p', { class: 'note' }, 'No devices.'));
}

export function mount(root, { app }) {
  const summary = h('p', { class: 'note', id: 'hosts-summary' }, 'Asking the daemon for the lab…');
  const problem = h('div');
  const cards = h('div', { class: 'cards hosts-cards', id: 'host-cards' });
  root.append(h('h1', {}, 'Hosts'), summary, problem, cards);

  let timer = null;
  let stopped = false;
  async function poll() {
    try {
      set({ labHosts: await app.rpc.call('lab.hosts'), labError: null });
    } catch (e) {
      set({ labError: e });
    }
    if (!stopped) timer = setTimeout(poll, POLL_MS);
  }
  poll();

  return {
    update(s, keys) {
      if (!keys.has('labHosts') && !keys.has('labError')) return;
      replace(problem, s.labError ? errorBox(s.labError) : null);
      const lab = s.labHosts;
      if (!lab) return;
      if (!lab.enabled) {
        text(summary, 'This daemon is not connected to a lab broker: set mqtt_url in its configuration (docs/lab.md) to see the other hosts here.');
        replace(cards);
        return;
      }
      const online = lab.hosts.filter((x) => x.online).length;
      const devices = lab.hosts.reduce((n, x) => n + x.devices.length, 0);
      text(summary, `${lab.hosts.length} host${lab.hosts.length === 1 ? '' : 's'}, ${online} online, ${devices} device${devices === 1 ? '' : 's'}.`);
      replace(cards, lab.hosts.length ? lab.hosts.map(hostCard) : h('p', { class: 'note' }, 'No host has published on the broker yet.'));
    },
    unmount() {
      stopped = true;
      clearTimeout(timer);
    },
  };
}
