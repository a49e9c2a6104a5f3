// Numbers, units and times for people.

export const SENSOR_LABEL = {
  lnAccel: 'Low-noise accelerometer',
  wrAccel: 'Wide-range accelerometer',
  gyro: 'Gyroscope',
  mag: 'Magnetometer',
};
export const SENSOR_SHORT = { lnAccel: 'LN accel', wrAccel: 'WR accel', gyro: 'Gyro', mag: 'Mag' };

// Unit of the sensitivity (counts per ...) of each sensor's parameters.
export const SENSITIVITY_UNIT = { lnAccel: 'counts per m/s²', wrAccel: 'counts per m/s²', gyro: 'counts per °/s', mag: 'counts per Ga' };

export function num(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return '–';
  if (typeof x !== 'number') return String(x);
  if (Number.isInteger(x) && Math.abs(x) < 1e6) return String(x);
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(digits - 1);
  return x.toFixed(Math.max(0, digits - Math.max(0, Math.floor(Math.log10(a || 1)) + 1) + 1));
}

export function fixed(x, d = 2) {
  return typeof x === 'number' && Number.isFinite(x) ? x.toFixed(d) : '–';
}

export function when(iso) {
  if (!iso) return 'never';
  const t = new Date(iso);
  if (Number.isNaN(t.getTime())) return String(iso);
  return t.toLocaleString(undefined, { dateStyle: 'medium', timeStyle: 'short' });
}

export function ago(iso) {
  if (!iso) return '';
  const s = (Date.now() - new Date(iso).getTime()) / 1000;
  if (!Number.isFinite(s)) return '';
  if (s < 60) return 'just now';
  if (s < 3600) return `${Math.round(s / 60)} min ago`;
  if (s < 86400) return `${Math.round(s / 3600)} h ago`;
  return `${Math.round(s / 86400)} days ago`;
}

// A device state as icon + word (+ colour by CSS class): never colour alone.
export const STATE_LOOK = {
  disconnected: { icon: '○', word: 'Disconnected' },
  connecting: { icon: '◌', word: 'Connecting' },
  connected: { icon: '●', word: 'Connected' },
  streaming: { icon: '▶', word: 'Streaming' },
  reconnecting: { icon: '↻', word: 'Reconnecting' },
};
