// The Data analysis view (#/data/DEVICE): live plots of every sensor from the raw or the
// calibrated stream (uPlot), the magnetometer's XY / YZ / XZ circles (the manual's Fig. 7-8
// and 7-11) and a verification panel that judges the calibration from the live calibrated
// stream: |g| of the accelerometers at rest, the flatness of the field length while the
// magnetometer is turned, the gyroscope's bias at rest, each against its expected value.
//
// Samples never go through the store: streams.js keeps ring buffers per channel, this view
// copies them into typed arrays it allocated when the stream's layout became known, and draws
// on requestAnimationFrame only after new samples came. Both subscriptions ask for a display
// rate (DISPLAY_RATE_HZ) so a 512 Hz device costs the page what a 100 Hz one does.
import uPlot from '../../vendor/uplot/uPlot.esm.js';
import { h, replace, text } from '../dom.js';
import { state } from '../store.js';
import { href } from '../router.js';
import { SENSOR_LABEL, SENSOR_SHORT } from '../format.js';
import { stateBadge, Outcome, runAction, errorBox } from '../components.js';
import * as streams from '../streams.js';

export const title = (r) => (r.device ? `Data · ${r.device}` : 'Data');

const DISPLAY_RATE_HZ = 100; // what plots need; the daemon decimates to it
const BUFFER_S = 60; // the longest time window
const WINDOWS_S = [5, 10, 30, 60];
const PLOT_INTERVAL_MS = 50; // each plot redrawn at most 20 times a second
const PLOTS_PER_FRAME = 2;
const CHECK_INTERVAL_MS = 200; // verification figures and circles
const STALL_S = 3; // streaming without samples for this long is reported
const SENSOR_ORDER = ['lnAccel', 'wrAccel', 'gyro', 'mag'];
const AXES = ['X', 'Y', 'Z'];
// Okabe-Ito colours (told apart with colour-blindness); the legend names every line too.
const COLOURS = ['#d55e00', '#009e73', '#0072b2'];

// What the verification panel expects and when it calls a figure good.
export const EXPECT = {
  gravity: 9.81, // m/s², standard gravity; local gravity differs by at most ±0.3 %
  gravityTolPct: 1.0, // a six-face calibration reaches 0.01-0.5 %; datasheet values are 2-6 % off
  fieldSpreadPct: 2.0, // RMS spread of |m|; the Shimmer method reaches about 2 %, best 0.1 %
  gyroBiasDps: 0.5, // mean rate at rest per axis; datasheet offsets leave several °/s
};
const STILL_WINDOW_S = 1.5;
const STILL_ACCEL_SD = 0.15; // m/s² per axis: a hand-held device moves more than this
const STILL_GYRO_SD = 1.0; // °/s per axis
const FIELD_WINDOW_S = 10; // the last N s of the magnetometer
const FIELD_MIN_TURN = 0.8; // resultant length of the field directions: below, it was turned

const UNIT_LOOK = { 'm/s^2': 'm/s²', 'deg/s': '°/s', Ga: 'Ga', counts: 'counts' };
const unitLook = (u) => UNIT_LOOK[u] || u || '';

function fmt(x, digits = 3) {
  return Number.isFinite(x) ? x.toFixed(digits) : '–';
}
function signed(x, digits = 2) {
  if (!Number.isFinite(x)) return '–';
  const s = x.toFixed(digits);
  return x >= 0 && !s.startsWith('-') ? `+${s}` : s.replace('-', '−');
}
function sensorsIn(channels) {
  return SENSOR_ORDER.filter((s) => AXES.every((a) => channels.includes(`${s}${a}`)));
}

// One sensor's live plot: three lines (X, Y, Z) against seconds before now.
class SensorPlot {
  constructor(sensor, unit) {
    this.sensor = sensor;
    this.unit = unit;
    this.capacity = 0;
    this.u = null;
    this.windowS = 10;
    this.drawnAt = -Infinity;
    this.drawnVersion = -1;
    this.values = AXES.map((a) => h('span', { class: 'legend-value' }, '–'));
    this.plotEl = h('div', { class: 'plot-canvas', role: 'img' });
    this.el = h('figure', { class: 'data-plot panel', 'data-sensor': sensor, 'data-points': '0' },
      h('figcaption', {},
        h('span', { class: 'plot-title' }, SENSOR_LABEL[sensor]),
        h('span', { class: 'plot-unit' }, ` (${unitLook(unit)})`)),
      this.plotEl,
      h('ul', { class: 'plot-legend', 'aria-label': `${SENSOR_SHORT[sensor]} channels` },
        AXES.map((a, i) => h('li', {},
          h('span', { class: `plot-swatch plot-swatch-${a.toLowerCase()}`, 'aria-hidden': 'true' }),
          h('span', { class: 'legend-name' }, `${a}`), ' ', this.values[i],
          h('span', { class: 'legend-unit' }, ` ${unitLook(unit)}`)))));
    this.describe();
  }

  describe() {
    this.plotEl.setAttribute('aria-label', `${SENSOR_LABEL[this.sensor]}: X, Y and Z in ${unitLook(this.unit)} over the last ${this.windowS} s`);
  }

  // Allocates the arrays for a stream of `capacity` samples (once per stream layout).
  allocate(capacity) {
    if (capacity === this.capacity) return;
    this.capacity = capacity;
    this.t = new Float64Array(capacity);
    this.x = new Float64Array(capacity);
    this.y = AXES.map(() => new Float64Array(capacity));
  }

  create(width) {
    const axis = { stroke: '#454d57', grid: { stroke: '#e6e9ee', width: 1 }, ticks: { stroke: '#d5dae1', width: 1 }, font: '12px system-ui, sans-serif', labelFont: '12px system-ui, sans-serif' };
    this.u = new uPlot({
      width: Math.max(200, width),
      height: 190,
      pxAlign: 0,
      cursor: { show: false },
      legend: { show: false },
      scales: { x: { time: false, range: () => [-this.windowS, 0] } },
      axes: [
        { ...axis, label: 'seconds before now', labelSize: 18, values: (u, splits) => splits.map((v) => (v === 0 ? 'now' : String(-v))) },
        { ...axis, label: unitLook(this.unit), labelSize: 18, size: 58 },
      ],
      series: [{}, ...AXES.map((a, i) => ({ label: a, stroke: COLOURS[i], width: 1, points: { show: false } }))],
    }, [[], [], [], []], this.plotEl);
  }

  resize(width) {
    if (this.u && Math.abs(this.u.width - width) > 2) this.u.setSize({ width: Math.max(200, width), height: 190 });
  }

  // Copies the window out of the stream's rings and draws it; returns the points drawn.
  draw(stream, windowS) {
    if (windowS !== this.windowS) {
      this.windowS = windowS;
      this.describe();
    }
    const rings = AXES.map((a) => stream.channel(`${this.sensor}${a}`));
    if (!this.u || !stream.time || rings.some((r) => !r) || !this.capacity) return 0;
    const n = stream.time.copyTo(this.t);
    if (n === 0) return 0;
    // Seconds before the newest sample, walking back; a clock jump (reconnection) or a
    // non-increasing stamp counts as one sample period, so the window stays continuous.
    const t = this.t;
    const x = this.x;
    const period = 1 / (stream.rateHz || 1);
    let xi = 0;
    x[n - 1] = 0;
    let start = n - 1;
    for (let i = n - 1; i > 0; i--) {
      let dt = t[i] - t[i - 1];
      if (!(dt > 0 && dt < 5)) dt = period;
      xi -= dt;
      if (xi < -windowS) break;
      x[i - 1] = xi;
      start = i - 1;
    }
    for (let c = 0; c < 3; c++) rings[c].copyTo(this.y[c]);
    this.last = [this.y[0][n - 1], this.y[1][n - 1], this.y[2][n - 1]];
    const columns = Math.max(100, Math.round(this.u.bbox.width / (window.devicePixelRatio || 1)));
    if (n - start > 2 * columns) {
      // More samples than the plot has pixel columns (long windows): each column keeps its
      // lowest and highest value, in their order, so peaks stay visible at a fraction of the
      // drawing cost.
      const m = this.decimate(start, n, columns);
      this.u.setData([this.dx.subarray(0, m), this.dy[0].subarray(0, m), this.dy[1].subarray(0, m), this.dy[2].subarray(0, m)]);
    } else {
      this.u.setData([x.subarray(start, n), this.y[0].subarray(start, n), this.y[1].subarray(start, n), this.y[2].subarray(start, n)]);
    }
    return n - start;
  }

  decimate(start, n, columns) {
    if (!this.dx || this.dx.length < 2 * columns) {
      this.dx = new Float64Array(2 * columns + 2);
      this.dy = AXES.map(() => new Float64Array(2 * columns + 2));
    }
    const per = (n - start) / columns;
    let m = 0;
    for (let b = 0; b < columns; b++) {
      const i0 = start + Math.floor(b * per);
      const i1 = Math.min(n, start + Math.floor((b + 1) * per));
      if (i1 <= i0) continue;
      this.dx[m] = this.x[i0];
      this.dx[m + 1] = this.x[i1 - 1];
      for (let c = 0; c < 3; c++) {
        const y = this.y[c];
        let lo = i0;
        let hi = i0;
        for (let i = i0 + 1; i < i1; i++) {
          if (y[i] < y[lo]) lo = i;
          if (y[i] > y[hi]) hi = i;
        }
        this.dy[c][m] = y[Math.min(lo, hi)];
        this.dy[c][m + 1] = y[Math.max(lo, hi)];
      }
      m += 2;
    }
    return m;
  }

  legend() {
    if (!this.last) return;
    const digits = this.unit === 'counts' ? 0 : this.unit === 'Ga' ? 3 : 2;
    for (let c = 0; c < 3; c++) text(this.values[c], signed(this.last[c], digits));
  }

  destroy() {
    this.u?.destroy();
    this.u = null;
  }
}

// The calibrated field in the XY, YZ and XZ planes: centred circles of equal radius after a
// good calibration (manual Fig. 7-8 and 7-11). One scale for the three planes.
class MagCircles {
  constructor() {
    const planes = [['X', 'Y', 0, 1], ['Y', 'Z', 1, 2], ['X', 'Z', 0, 2]];
    this.planes = planes.map(([a, b, i, j]) => {
      const canvas = h('canvas', { width: 220, height: 220, class: 'circle-canvas', role: 'img',
        'aria-label': `Calibrated magnetic field in the ${a}${b} plane` });
      const caption = h('figcaption', { class: 'circle-caption' }, `${a}${b}: waiting for samples`);
      const el = h('figure', { class: 'mag-circle', 'data-plane': `${a}${b}` }, canvas, caption);
      return { a, b, i, j, canvas, caption, el };
    });
    this.el = h('div', { class: 'mag-circles' }, this.planes.map((p) => p.el));
  }

  // m: [Float64Array x3] holding n samples, the last `count` drawn.
  draw(m, n, count) {
    const from = Math.max(0, n - count);
    let extent = 0;
    let sumNorm = 0;
    for (let k = from; k < n; k++) {
      const x = m[0][k];
      const y = m[1][k];
      const z = m[2][k];
      extent = Math.max(extent, Math.abs(x), Math.abs(y), Math.abs(z));
      sumNorm += Math.sqrt(x * x + y * y + z * z);
    }
    const points = n - from;
    const radius = points ? sumNorm / points : 0;
    extent = Math.max(extent, radius) * 1.15 || 1;
    const dpr = window.devicePixelRatio || 1;
    for (const p of this.planes) {
      const css = p.canvas.clientWidth || 220;
      const size = Math.round(css * dpr);
      if (p.canvas.width !== size) {
        p.canvas.width = size;
        p.canvas.height = size;
      }
      const ctx = p.canvas.getContext('2d');
      const half = size / 2;
      const scale = half / extent;
      ctx.clearRect(0, 0, size, size);
      ctx.lineWidth = dpr;
      ctx.strokeStyle = '#c4cad3';
      ctx.beginPath();
      ctx.moveTo(0, half);
      ctx.lineTo(size, half);
      ctx.moveTo(half, 0);
      ctx.lineTo(half, size);
      ctx.stroke();
      if (radius > 0) {
        // The circle a perfect calibration fills: centred, radius |m|.
        ctx.setLineDash([4 * dpr, 4 * dpr]);
        ctx.strokeStyle = '#5a6472';
        ctx.beginPath();
        ctx.arc(half, half, radius * scale, 0, 2 * Math.PI);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.fillStyle = 'rgba(0, 114, 178, 0.55)';
      ctx.beginPath();
      const r = 1.5 * dpr;
      let minA = Infinity; let maxA = -Infinity; let minB = Infinity; let maxB = -Infinity;
      for (let k = from; k < n; k++) {
        const va = m[p.i][k];
        const vb = m[p.j][k];
        if (va < minA) minA = va;
        if (va > maxA) maxA = va;
        if (vb < minB) minB = vb;
        if (vb > maxB) maxB = vb;
        ctx.rect(half + va * scale - r, half - vb * scale - r, 2 * r, 2 * r);
      }
      ctx.fill();
      ctx.fillStyle = '#454d57';
      ctx.font = `${12 * dpr}px system-ui, sans-serif`;
      ctx.fillText(`+${p.a}`, size - 22 * dpr, half - 6 * dpr);
      ctx.fillText(`+${p.b}`, half + 6 * dpr, 14 * dpr);
      if (points) {
        const ca = (maxA + minA) / 2;
        const cb = (maxB + minB) / 2;
        const spanR = ((maxA - minA) + (maxB - minB)) / 4;
        text(p.caption, `${p.a}${p.b}: centre (${signed(ca, 3)}, ${signed(cb, 3)}) Ga, radius ${fmt(spanR, 3)} Ga`);
      } else text(p.caption, `${p.a}${p.b}: waiting for samples`);
    }
    return points;
  }
}

function mean(a, from, n) {
  let s = 0;
  for (let k = from; k < n; k++) s += a[k];
  return s / (n - from);
}
function sd(a, from, n, mu) {
  let s = 0;
  for (let k = from; k < n; k++) s += (a[k] - mu) * (a[k] - mu);
  return Math.sqrt(s / (n - from));
}

// The verification panel: one row per check, each with what was measured, what is expected
// and a verdict in words and icon (never colour alone).
const VERDICT = {
  pass: ['✓', 'Pass'],
  attention: ['⚠', 'Needs attention'],
  waiting: ['…', 'Waiting'],
};

class Verification {
  constructor() {
    this.rows = new Map();
    this.still = h('p', { class: 'rest-indicator', 'data-rest': 'unknown' }, '…');
    this.body = h('tbody', {});
    this.paramsNote = h('p', { class: 'note', id: 'verify-params' });
    this.el = h('section', { class: 'panel verification', 'aria-labelledby': 'verify-title' },
      h('h2', { id: 'verify-title' }, 'Verification'),
      h('p', { class: 'note' }, 'Judged live from the calibrated stream, whichever stream the plots show.'),
      this.still,
      h('table', { class: 'verify-table' },
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Check'), h('th', { scope: 'col' }, 'Measured'),
          h('th', { scope: 'col' }, 'Expected'), h('th', { scope: 'col' }, 'Result'))),
        this.body),
      this.paramsNote);
    this.last = new Map(); // check -> {at, verdict, value, detail}: the last conclusive figure
    this.faces = { lnAccel: new Map(), wrAccel: new Map() };
  }

  layout(sensors) {
    const key = sensors.join(',');
    if (this.key === key) return;
    this.key = key;
    this.rows.clear();
    const rows = [];
    for (const s of ['lnAccel', 'wrAccel']) {
      if (sensors.includes(s)) rows.push(this.row(`${s}-g`, `${SENSOR_LABEL[s]}: |g| at rest`, `${EXPECT.gravity} m/s² ± ${EXPECT.gravityTolPct} %`));
    }
    if (sensors.includes('mag')) rows.push(this.row('mag-flatness', `Magnetometer: field length while turned (last ${FIELD_WINDOW_S} s)`, `spread ≤ ${EXPECT.fieldSpreadPct} %`));
    if (sensors.includes('gyro')) rows.push(this.row('gyro-bias', 'Gyroscope: bias at rest', `0 °/s ± ${EXPECT.gyroBiasDps} °/s per axis`));
    replace(this.body, rows.length ? rows : h('tr', {}, h('td', { colspan: '4' }, 'The stream carries no sensor this panel checks.')));
  }

  row(check, label, expected) {
    const measured = h('span', { class: 'verify-measured' }, '–');
    const detail = h('span', { class: 'verify-detail note' });
    const icon = h('span', { class: 'verify-verdict-icon', 'aria-hidden': 'true' }, '…');
    const word = h('span', { class: 'verify-verdict-word' }, 'Waiting');
    const result = h('td', { class: 'verify-verdict', 'data-result': 'waiting' }, icon, ' ', word);
    const tr = h('tr', { 'data-check': check }, h('th', { scope: 'row' }, label),
      h('td', {}, measured, h('br', {}), detail), h('td', {}, expected), result);
    this.rows.set(check, { tr, measured, detail, icon, word, result });
    return tr;
  }

  set(check, verdict, measured, detail) {
    const r = this.rows.get(check);
    if (!r) return;
    const [icon, word] = VERDICT[verdict];
    text(r.icon, icon);
    text(r.word, word);
    if (r.result.dataset.result !== verdict) r.result.dataset.result = verdict;
    text(r.measured, measured);
    text(r.detail, detail || '');
  }

  // A conclusive figure is kept: putting the device down to read the screen, or picking it
  // up after it lay still, must not make the answer disappear.
  conclude(check, verdict, measured, detail, now) {
    this.last.set(check, { at: now, verdict, measured, detail });
    this.set(check, verdict, measured, detail);
  }

  recall(check, now, waitingText) {
    const l = this.last.get(check);
    if (!l) {
      this.set(check, 'waiting', '–', waitingText);
      return;
    }
    const age = Math.round((now - l.at) / 1000);
    this.set(check, l.verdict, l.measured, `${l.detail ? `${l.detail}; ` : ''}measured ${age} s ago. ${waitingText}`);
  }

  // c: {n, rate, arrays by channel name}; `now` in ms.
  update(c, now) {
    const { n, rate } = c;
    const stillCount = Math.min(n, Math.round(STILL_WINDOW_S * rate));
    const from = n - stillCount;
    const enough = stillCount >= Math.max(4, rate * 1.0);
    const ch = (name) => c.arrays[name];
    // Still: every accelerometer and gyroscope axis steady over the last 1.5 s.
    let still = enough;
    const means = {};
    for (const s of ['lnAccel', 'wrAccel', 'gyro']) {
      if (!ch(`${s}X`)) continue;
      means[s] = AXES.map((a) => mean(ch(`${s}${a}`), from, n));
      if (!enough) continue;
      const limit = s === 'gyro' ? STILL_GYRO_SD : STILL_ACCEL_SD;
      for (let i = 0; i < 3; i++) if (sd(ch(`${s}${AXES[i]}`), from, n, means[s][i]) > limit) still = false;
    }
    const stillWord = !enough ? 'Collecting samples…' : still ? '● The device is at rest' : '↻ The device is moving';
    text(this.still, stillWord);
    this.still.dataset.rest = !enough ? 'unknown' : still ? 'yes' : 'no';

    for (const s of ['lnAccel', 'wrAccel']) {
      if (!ch(`${s}X`) || !this.rows.has(`${s}-g`)) continue;
      if (!(enough && still)) {
        this.recall(`${s}-g`, now, 'Lay the device still on a face to judge |g|.');
        continue;
      }
      let sum = 0;
      for (let k = from; k < n; k++) {
        const x = ch(`${s}X`)[k];
        const y = ch(`${s}Y`)[k];
        const z = ch(`${s}Z`)[k];
        sum += Math.sqrt(x * x + y * y + z * z);
      }
      const g = sum / stillCount;
      const dev = ((g - EXPECT.gravity) / EXPECT.gravity) * 100;
      // Which face is up: the axis gravity points along (within 25°).
      const m = means[s];
      const norm = Math.hypot(m[0], m[1], m[2]);
      let k = 0;
      for (let i = 1; i < 3; i++) if (Math.abs(m[i]) > Math.abs(m[k])) k = i;
      if (norm > 0 && Math.abs(m[k]) / norm > Math.cos((25 * Math.PI) / 180)) {
        this.faces[s].set(`${AXES[k].toLowerCase()}${m[k] >= 0 ? '+' : '−'}`, dev);
      }
      const faces = [...this.faces[s].entries()].map(([f, d]) => `${f} ${signed(d, 2)} %`).join(' · ');
      this.conclude(`${s}-g`, Math.abs(dev) <= EXPECT.gravityTolPct ? 'pass' : 'attention',
        `${fmt(g, 3)} m/s² (${signed(dev, 2)} %)`, faces ? `on each face so far: ${faces}` : '', now);
    }

    if (ch('gyroX') && this.rows.has('gyro-bias')) {
      if (enough && still) {
        const b = means.gyro;
        const worst = Math.max(...b.map(Math.abs));
        this.conclude('gyro-bias', worst <= EXPECT.gyroBiasDps ? 'pass' : 'attention',
          `X ${signed(b[0], 2)}, Y ${signed(b[1], 2)}, Z ${signed(b[2], 2)} °/s`, `largest ${fmt(worst, 2)} °/s`, now);
      } else this.recall('gyro-bias', now, 'Lay the device still to measure the bias.');
    }

    if (ch('magX') && this.rows.has('mag-flatness')) {
      const count = Math.min(n, Math.round(FIELD_WINDOW_S * rate));
      const f0 = n - count;
      const mx = ch('magX');
      const my = ch('magY');
      const mz = ch('magZ');
      let sum = 0;
      let ux = 0; let uy = 0; let uz = 0;
      for (let k = f0; k < n; k++) {
        const l = Math.sqrt(mx[k] * mx[k] + my[k] * my[k] + mz[k] * mz[k]);
        sum += l;
        if (l > 0) {
          ux += mx[k] / l;
          uy += my[k] / l;
          uz += mz[k] / l;
        }
      }
      const mu = count ? sum / count : 0;
      let sq = 0;
      for (let k = f0; k < n; k++) {
        const l = Math.sqrt(mx[k] * mx[k] + my[k] * my[k] + mz[k] * mz[k]);
        sq += (l - mu) * (l - mu);
      }
      const spread = mu > 0 ? (Math.sqrt(sq / count) / mu) * 100 : NaN;
      // How much the field's direction varied: 1 when it never moved, near 0 after a tumble.
      const resultant = count ? Math.hypot(ux, uy, uz) / count : 1;
      if (count >= rate * 3 && resultant < FIELD_MIN_TURN) {
        this.conclude('mag-flatness', spread <= EXPECT.fieldSpreadPct ? 'pass' : 'attention',
          `spread ${fmt(spread, 2)} % (|m| ${fmt(mu, 3)} Ga)`, 'RMS deviation of |m| from its mean', now);
      } else this.recall('mag-flatness', now, 'Turn the device slowly through many orientations.');
    }
  }
}

function pickDevice(root, missing = null) {
  const list = [...state.devices.values()];
  replace(root, h('h1', {}, 'Live data'),
    missing ? h('p', { class: 'warn-note', role: 'status' }, `The daemon has no device ${missing} (it may have been removed).`) : null,
    h('p', {}, 'Choose a device to see its live samples.'),
    list.length ? h('ul', { class: 'device-list' }, list.map((d) => h('li', {}, h('a', { href: href({ view: 'data', device: d.id }) }, d.name || d.id), ' ', stateBadge(d))))
      : h('p', {}, 'No devices yet. ', h('a', { href: '#/lab' }, 'Add one on the Lab view.')));
}

export function mount(root, { app, route }) {
  let r = route;
  let view = null;

  function build() {
    view?.dispose();
    view = null;
    const d = state.devices.get(r.device);
    if (!r.device || !d) {
      pickDevice(root);
      return;
    }
    view = buildView(root, app, r.device);
  }

  build();
  return {
    route(next) {
      if (next.device !== r.device) {
        r = next;
        build();
      }
    },
    update(s, keys) {
      if (!view) {
        if (keys.has('devices') && r.device && s.devices.has(r.device)) build();
        else if (keys.has('devices')) pickDevice(root, r.device && s.devices.size ? r.device : null);
        return;
      }
      if (keys.has('devices') && !s.devices.has(r.device)) {
        // Removed meanwhile (by this browser or another client).
        view.dispose();
        view = null;
        pickDevice(root, r.device);
        return;
      }
      view.update(s, keys);
    },
    unmount() {
      view?.dispose();
    },
  };
}

function buildView(root, app, id) {
  const outcome = new Outcome();
  let kind = 'raw';
  let windowS = 10;
  let plotHandle = null; // streams.open handle of the plotted stream
  let calHandle = null; // and of the calibrated stream (the same Stream when kind is calibrated)
  let openedRate; // the display rate the streams were opened with (null: the device rate)
  let plots = new Map(); // sensor -> SensorPlot
  let plotSensorsKey = '';
  let raf = 0;
  let timer = 0;
  let timerDue = 0;
  let plotVersion = 0; // bumped by new samples, a new window or size: plots drawn before are stale
  let checksDirty = false;
  let lastCheckAt = 0;
  let lastLegendAt = 0;
  let lastBatchAt = 0;
  let lastState = null;
  let frozen = false;
  let dropStartedAt = null;
  let resuming = false; // between a dropped link and streaming again
  let disposed = false;
  let calScratch = null; // {capacity, names, arrays}: copies of the calibrated channels

  const heading = h('h1', {}, 'Live data');
  const badge = h('span', {});
  const notice = h('div', { class: 'stream-notice', id: 'stream-notice' });
  const linkNote = h('p', { class: 'data-link-note', id: 'data-link-note', role: 'status', 'aria-live': 'polite', hidden: true });
  const received = h('p', { class: 'data-received note', id: 'data-received', 'data-samples': '0', 'aria-live': 'off' }, 'No samples yet.');
  const kindRaw = h('input', { type: 'radio', name: 'data-kind', id: 'kind-raw', value: 'raw', checked: true });
  const kindCal = h('input', { type: 'radio', name: 'data-kind', id: 'kind-calibrated', value: 'calibrated' });
  const windowSel = h('select', { id: 'data-window' }, WINDOWS_S.map((w) => h('option', { value: String(w), selected: w === windowS }, `${w} s`)));
  const plotsEl = h('div', { class: 'data-plots', id: 'data-plots', 'data-frozen': 'false', 'data-kind': kind });
  const plotsSection = h('section', { 'aria-labelledby': 'plots-title' },
    h('h2', { id: 'plots-title', class: 'visually-hidden' }, 'Live plots'), plotsEl);
  const circles = new MagCircles();
  const circlesCaption = h('p', { class: 'note' });
  const circlesSection = h('section', { class: 'panel circles-panel', 'aria-labelledby': 'circles-title', hidden: true },
    h('h2', { id: 'circles-title' }, 'Magnetometer circles'),
    h('p', { class: 'note' }, 'The calibrated field in each plane while you turn the device. After a good calibration each is a centred circle, all three of the same radius (the dashed circle is the mean |m|).'),
    circles.el, circlesCaption);
  const verify = new Verification();

  for (const input of [kindRaw, kindCal]) {
    input.addEventListener('change', () => {
      if (!input.checked) return;
      kind = input.value;
      plotsEl.dataset.kind = kind;
      reopenPlotStream();
    });
  }
  windowSel.addEventListener('change', () => {
    windowS = Number(windowSel.value);
    plotVersion++;
    checksDirty = true;
    schedule();
  });

  const toolbar = h('div', { class: 'toolbar data-toolbar' },
    h('fieldset', { class: 'data-kind' }, h('legend', {}, 'Plot'),
      h('label', { for: 'kind-raw' }, kindRaw, ' Raw (counts)'),
      h('label', { for: 'kind-calibrated' }, kindCal, ' Calibrated')),
    h('div', { class: 'field' }, h('label', { for: 'data-window' }, 'Time window'), windowSel),
    received);

  replace(root,
    h('p', {}, h('a', { href: '#/lab' }, '← Lab'), ' · ', h('a', { href: href({ view: 'device', device: id }) }, 'Device and calibration')),
    h('header', { class: 'device-head' }, heading, h('p', {}, badge)),
    notice, outcome.el, toolbar, linkNote, plotsSection,
    h('div', { class: 'data-checks' }, verify.el, circlesSection));

  // Plots and circles scrolled out of sight are not drawn (they are when they come back).
  const hidden = new WeakSet();
  const visibility = new IntersectionObserver((changes) => {
    for (const c of changes) {
      if (c.isIntersecting) hidden.delete(c.target);
      else hidden.add(c.target);
    }
    plotVersion++;
    checksDirty = true;
    schedule();
  });
  visibility.observe(circlesSection);

  const resize = new ResizeObserver(() => {
    for (const p of plots.values()) p.resize(p.plotEl.clientWidth);
    checksDirty = true;
    schedule();
  });
  resize.observe(plotsEl);

  // Draws on animation frames: each plot at most every PLOT_INTERVAL_MS and at most
  // PLOTS_PER_FRAME plots in one frame (the ones drawn longest ago), the checks and circles
  // every CHECK_INTERVAL_MS in a frame without plots, so no frame's work grows with the
  // number of plots. Between them a timer waits rather than asking for frames that draw
  // nothing (each frame asked for costs the browser a rendering pass).
  const plotDirty = (p) => p.drawnVersion !== plotVersion && !hidden.has(p.el);
  function nextDue() {
    let due = Infinity;
    for (const p of plots.values()) if (plotDirty(p)) due = Math.min(due, p.drawnAt + PLOT_INTERVAL_MS);
    if (checksDirty) due = Math.min(due, lastCheckAt + CHECK_INTERVAL_MS);
    return due;
  }

  function schedule() {
    if (raf || disposed || frozen) return;
    const now = performance.now();
    const due = nextDue();
    if (due === Infinity || (timer && timerDue <= due)) return;
    clearTimeout(timer);
    timer = 0;
    if (due <= now + 4) raf = requestAnimationFrame(frame);
    else {
      timerDue = due;
      timer = setTimeout(() => {
        timer = 0;
        if (!disposed) raf = requestAnimationFrame(frame);
      }, due - now);
    }
  }

  function frame(now) {
    raf = 0;
    if (disposed || frozen) return;
    const due = [...plots.values()].filter((p) => plotDirty(p) && now - p.drawnAt >= PLOT_INTERVAL_MS - 4)
      .sort((a, b) => a.drawnAt - b.drawnAt).slice(0, PLOTS_PER_FRAME);
    const checksDue = checksDirty && now - lastCheckAt >= CHECK_INTERVAL_MS - 4;
    // Plots come first, but checks waiting twice their interval (frames late on a busy
    // machine, every one finding a plot due) take the frame.
    if (due.length && !(checksDue && now - lastCheckAt >= 2 * CHECK_INTERVAL_MS)) drawPlots(due, now);
    else if (checksDue) {
      checksDirty = false;
      lastCheckAt = now;
      runChecks(now);
    }
    schedule();
  }

  function drawPlots(list, now) {
    const s = plotHandle?.stream;
    if (!s || !s.time) return;
    for (const p of list) {
      p.drawnAt = now;
      p.drawnVersion = plotVersion;
      const drawn = p.draw(s, windowS);
      if (p.el.dataset.points !== String(drawn)) p.el.dataset.points = String(drawn);
    }
    if (now - lastLegendAt >= 250) {
      lastLegendAt = now;
      for (const p of plots.values()) p.legend();
      const rate = s.rateHz ? `${+s.rateHz.toFixed(1)} samples/s` : '';
      const dev = state.devices.get(id);
      const of = dev?.rate_hz && s.rateHz && Math.abs(dev.rate_hz - s.rateHz) > 1e-6 ? ` (1 in ${Math.round(dev.rate_hz / s.rateHz)} of the device's ${+dev.rate_hz.toFixed(1)} Hz)` : '';
      text(received, `${s.samples.toLocaleString('en')} ${kind} samples received · ${rate}${of}`);
      received.dataset.samples = String(s.samples);
    }
  }

  function runChecks(now) {
    const s = calHandle?.stream;
    if (!s || !s.time || !s.time.length) return;
    const cap = s.time.capacity;
    if (!calScratch || calScratch.capacity !== cap || calScratch.names !== s.channels.join(',')) {
      const arrays = {};
      for (const name of s.channels) arrays[name] = new Float64Array(cap);
      calScratch = { capacity: cap, names: s.channels.join(','), arrays };
    }
    let n = 0;
    for (const name of s.channels) n = s.channel(name).copyTo(calScratch.arrays[name]);
    verify.update({ n, rate: s.rateHz, arrays: calScratch.arrays }, now);
    if (calScratch.arrays.magX && !hidden.has(circlesSection)) {
      const m = [calScratch.arrays.magX, calScratch.arrays.magY, calScratch.arrays.magZ];
      const drawn = circles.draw(m, n, Math.round(windowS * s.rateHz));
      circlesSection.dataset.points = String(drawn);
      text(circlesCaption, `Last ${windowS} s: ${drawn} samples (choose the time window above).`);
    }
  }

  function layoutPlots(stream) {
    const sensors = sensorsIn(stream.channels);
    const key = `${stream.kind}|${sensors.join(',')}|${stream.units.join(',')}`;
    for (const p of plots.values()) p.allocate(stream.time.capacity);
    if (key === plotSensorsKey) return;
    plotSensorsKey = key;
    for (const p of plots.values()) {
      visibility.unobserve(p.el);
      p.destroy();
    }
    plots = new Map();
    const els = [];
    for (const sensor of sensors) {
      const unit = stream.units[stream.channels.indexOf(`${sensor}X`)];
      const p = new SensorPlot(sensor, unit);
      p.windowS = windowS;
      p.allocate(stream.time.capacity);
      plots.set(sensor, p);
      els.push(p.el);
    }
    replace(plotsEl, els.length ? els : h('p', { class: 'note' }, 'The stream carries no accelerometer, gyroscope or magnetometer channel.'));
    for (const p of plots.values()) {
      p.describe();
      p.create(p.plotEl.clientWidth || 500);
      visibility.observe(p.el);
    }
  }

  function onPlotReady(stream) {
    if (disposed || stream !== plotHandle?.stream) return;
    if (stream.error) {
      showStreamError(stream.error);
      return;
    }
    layoutPlots(stream);
    plotVersion++;
    schedule();
  }

  function onCalReady(stream) {
    if (disposed || stream !== calHandle?.stream) return;
    if (stream.error) {
      showStreamError(stream.error);
      return;
    }
    const sensors = sensorsIn(stream.channels);
    verify.layout(sensors);
    circlesSection.hidden = !sensors.includes('mag');
    checksDirty = true;
    schedule();
  }

  function showStreamError(e) {
    outcome.error(e);
  }

  function onPlotBatch() {
    lastBatchAt = performance.now();
    plotVersion++;
    schedule();
  }
  function onCalBatch() {
    lastBatchAt = performance.now();
    checksDirty = true;
    schedule();
  }

  function displayRate(d) {
    return d.rate_hz && d.rate_hz > DISPLAY_RATE_HZ ? DISPLAY_RATE_HZ : null;
  }

  function reopenPlotStream() {
    plotHandle?.close();
    plotHandle = null;
    plotSensorsKey = '';
    const d = state.devices.get(id);
    if (!d || d.state !== 'streaming') return;
    plotHandle = streams.open(id, kind, { rateHz: openedRate, windowS: BUFFER_S, onBatch: onPlotBatch, onReady: onPlotReady });
  }

  function openStreams() {
    const d = state.devices.get(id);
    closeStreams();
    openedRate = displayRate(d);
    outcome.clear();
    calHandle = streams.open(id, 'calibrated', { rateHz: openedRate, windowS: BUFFER_S, onBatch: onCalBatch, onReady: onCalReady });
    reopenPlotStream();
    lastBatchAt = performance.now();
  }

  function closeStreams() {
    plotHandle?.close();
    calHandle?.close();
    plotHandle = null;
    calHandle = null;
    plotSensorsKey = '';
  }

  const startBtn = h('button', { type: 'button', class: 'primary', 'data-action': 'start-streaming' }, 'Start streaming');
  startBtn.addEventListener('click', () => runAction(startBtn, outcome, async () => {
    let d = state.devices.get(id);
    if (d.state === 'disconnected') d = await app.deviceCall('device.connect', id);
    if (d.state !== 'streaming') await app.deviceCall('device.startStreaming', id);
  }, { busyText: 'Starting…' }));

  function showNotice(d) {
    const other = app.heldByOther(d);
    let words = null;
    if (d.state === 'disconnected') {
      words = other ? `${d.name || id} is disconnected and another client holds it.` : `${d.name || id} is disconnected. Start streaming connects it first; the plots and checks need its live samples.`;
    } else if (d.state === 'connected') {
      words = other ? `${d.name || id} is connected but not streaming, and another client (${d.lease.peer || d.lease.client_id}) holds it: you can watch once it streams.`
        : `${d.name || id} is connected but not streaming: the plots and checks need its live samples.`;
    } else if (d.state === 'connecting') words = `${d.name || id} is connecting…`;
    if (!words) {
      if (notice.dataset.state) {
        notice.replaceChildren();
        delete notice.dataset.state;
      }
      return;
    }
    notice.dataset.state = d.state;
    startBtn.disabled = other || d.state === 'connecting';
    replace(notice, h('div', { class: 'panel data-notice' }, h('p', {}, words),
      d.last_error && d.state === 'disconnected' ? errorBox(d.last_error) : null,
      h('div', { class: 'actions' }, startBtn)));
  }

  function setFrozen(on, why) {
    if (on === frozen && !why) return;
    frozen = on;
    plotsEl.dataset.frozen = String(on);
    plotsEl.classList.toggle('frozen', on);
    if (why) {
      linkNote.hidden = false;
      text(linkNote, why);
    }
    if (!on) schedule();
  }

  function onDevice(d) {
    text(heading, `Live data · ${d.name || d.id}`);
    replace(badge, stateBadge(d));
    const prev = lastState;
    lastState = d.state;
    if (d.state === 'reconnecting') resuming = true;
    // While the daemon restores a dropped link (connecting, connected, then streaming by
    // itself) the subscriptions and their buffers are kept, and the plots stay frozen.
    if (resuming && (d.state === 'connecting' || d.state === 'connected')) return;
    const resumed = resuming && d.state === 'streaming';
    if (d.state !== 'reconnecting') resuming = false;
    showNotice(d);
    if (d.state === 'streaming') {
      const rateChanged = displayRate(d) !== openedRate;
      // A subscription survives a reconnection; after a stop or a disconnect it is made again.
      const restarted = prev !== null && prev !== 'streaming' && !resumed;
      if (!calHandle || rateChanged || restarted || calHandle.stream.error) openStreams();
      if (frozen) {
        const lasted = dropStartedAt ? (performance.now() - dropStartedAt) / 1000 : null;
        setFrozen(false, resumed
          ? `The link dropped at ${new Date(Date.now() - (lasted || 0) * 1000).toLocaleTimeString()}${lasted ? ` for ${lasted.toFixed(1)} s` : ''}; the daemon restored it and the plots resumed.`
          : 'Streaming again; the plots resumed.');
        dropStartedAt = null;
      }
    } else if (d.state === 'reconnecting') {
      if (!frozen) dropStartedAt = performance.now();
      setFrozen(true, `The link to the device dropped${d.reason ? ` (${d.reason})` : ''}. The plots are frozen at the last samples and resume by themselves when it streams again.`);
    } else {
      // Stopped or disconnected: nothing comes; the notice offers to start again.
      if (calHandle) closeStreams();
      if (prev === 'streaming' || prev === 'reconnecting') setFrozen(true, 'The device stopped streaming; the plots show the last samples.');
    }
  }

  // A stream that says it streams but brings nothing is reported (a stalled link).
  const watchdog = setInterval(() => {
    const d = state.devices.get(id);
    if (!d || d.state !== 'streaming' || !calHandle) return;
    const quiet = (performance.now() - lastBatchAt) / 1000;
    if (quiet > STALL_S) {
      linkNote.hidden = false;
      text(linkNote, `No samples for ${Math.round(quiet)} s although the device is streaming; the plots show the last samples.`);
      linkNote.dataset.stalled = 'true';
    } else if (linkNote.dataset.stalled) {
      delete linkNote.dataset.stalled;
      text(linkNote, 'Samples are arriving again.');
    }
  }, 1000);

  // Which parameters the calibrated stream applies, per sensor: the application's where it
  // holds some (a solved run or manual entry, checked here before they are written), else
  // the device's (stored, or the datasheet's when nothing is stored).
  function paramsNote() {
    const d = state.devices.get(id);
    if (!d?.ranges) {
      replace(verify.paramsNote);
      return;
    }
    const app = state.appParams.get(id);
    const ORIGIN = { best: 'solved by the best estimate', shimmer: 'solved by the Shimmer method', manual: 'entered by hand' };
    const parts = [];
    const pending = [];
    for (const sensor of SENSOR_ORDER) {
      const range = d.ranges[sensor];
      if (!range || !d.chips?.[sensor]) continue;
      const inApp = (app?.sensors || []).find((x) => x.sensor === sensor && x.range?.code === range.code);
      let words;
      if (inApp && inApp.origin !== 'device' && inApp.origin !== 'datasheet') {
        words = `the application's values (${ORIGIN[inApp.origin] || inApp.origin})`;
        if (inApp.differs_from_device) pending.push(SENSOR_SHORT[sensor] || sensor);
      } else {
        const entry = (d.calibration || []).find((c) => c.sensor === sensor && c.range?.code === range.code);
        words = !entry ? 'datasheet values' : entry.source === 'stored' ? 'stored values' : entry.source === 'datasheetDefault' ? 'datasheet values (none stored)' : entry.source;
      }
      parts.push(`${SENSOR_SHORT[sensor]} ${words}${range.label ? ` at ${range.label}` : ''}`);
    }
    const key = `${parts.join(';')}|${pending.join(',')}`;
    if (verify.paramsNote.dataset.key === key) return;
    verify.paramsNote.dataset.key = key;
    replace(verify.paramsNote,
      `The calibrated stream applies: ${parts.join('; ')}.`,
      pending.length ? h('span', { class: 'pending-params', 'data-pending': pending.join(',') }, ' The application\'s parameters of ',
        pending.join(', '), ' are not on the device yet: ', h('a', { href: href({ view: 'device', device: id }) }, 'write them on the Device view'),
        ' once these checks pass.') : null);
  }

  const d0 = state.devices.get(id);
  onDevice(d0);
  paramsNote();

  return {
    update(s, keys) {
      if (keys.has('devices') || keys.has('clientId')) {
        const d = s.devices.get(id);
        if (d) onDevice(d);
      }
      if (keys.has('appParams') || keys.has('devices')) paramsNote();
      if (keys.has('connection') && s.connection.status !== 'open' && s.connection.status !== 'connecting') {
        setFrozen(true, 'The dashboard lost its connection to the daemon; the plots resume when it is back.');
      } else if (keys.has('connection') && s.connection.status === 'open' && frozen && s.devices.get(id)?.state === 'streaming') {
        setFrozen(false, 'Connected to the daemon again; the plots resumed.');
      }
    },
    dispose() {
      disposed = true;
      clearInterval(watchdog);
      if (raf) cancelAnimationFrame(raf);
      clearTimeout(timer);
      visibility.disconnect();
      resize.disconnect();
      closeStreams();
      for (const p of plots.values()) p.destroy();
    },
  };
}
