// The URL names the view, the device and the sensor, so a view can be linked to and
// reloaded: #/lab, #/device/ID, #/device/ID/SENSOR, #/data/ID, #/history, #/history/ID, #/hosts.
// Device ids are URI-encoded (they may contain ':' and '/').

export const SENSORS = ['lnAccel', 'wrAccel', 'gyro', 'mag'];
export const VIEWS = ['lab', 'device', 'data', 'history', 'batch', 'hosts'];

export function parseRoute(hash) {
  const parts = (hash || '').replace(/^#\/?/, '').split('/').filter(Boolean).map(decodeURIComponent);
  const view = VIEWS.includes(parts[0]) ? parts[0] : 'lab';
  const device = view === 'lab' || view === 'hosts' ? null : parts[1] || null;
  const sensor = view === 'device' && SENSORS.includes(parts[2]) ? parts[2] : null;
  return { view, device, sensor };
}

export function href({ view = 'lab', device = null, sensor = null } = {}) {
  let s = `#/${view}`;
  if (device) s += `/${encodeURIComponent(device)}`;
  if (device && sensor) s += `/${sensor}`;
  return s;
}

export function go(route) {
  const target = href(route);
  if (location.hash !== target) location.hash = target;
}
