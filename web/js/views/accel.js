// The accelerometer procedure (both accelerometers): the six faces as pictures of the Shimmer
// case, a live "which face is up" and stillness indicator, automatic capture (put the device on
// a face and let go), one button per face, and extra static poses for the best method.
// The contract with sensor.js: mount(el, ctx) -> { update(state, keys), onRunEvent(e), unmount() }.
import { h, replace, text } from '../dom.js';
import { state } from '../store.js';
import { errorBox } from '../components.js';
import * as streams from '../streams.js';

export const FACES = ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'];
const AXIS_WORD = { 'x+': '+x', 'x-': '−x', 'y+': '+y', 'y-': '−y', 'z+': '+z', 'z-': '−z' };

// The device must rest this long on a face (by the live stream) before automatic capture
// begins its step; the step itself then waits for the run's own stillness detector.
const AUTO_SETTLE_MS = 700;
// A face is "up" within this angle (the daemon's face check uses 30 deg).
const FACE_TOLERANCE_DEG = 25;
// Stillness from the stream: every axis within this spread (m/s^2) over the window.
const STILL_SPREAD = 0.35;
const STILL_WINDOW_S = 0.8;

// ---------------------------------------------------------------------------------------
// The case, drawn from a small model per hardware. Case frame: x along the length, y across,
// z out of the top (the face with the button and the LED); the dock connector is on the -x
// end. Sizes in mm, near enough to tell the faces apart.
const CASES = {
  Shimmer3: { name: 'Shimmer3', L: 65, W: 32, T: 12, r: 7, body: [214, 22, 44], top: [214, 30, 62],
    button: { x: 19, y: -7, r: 4 }, led: { x: 19, y: 8, r: 2.2 }, dock: { w: 18, h: 5 } },
  Shimmer2r: { name: 'Shimmer2r', L: 53, W: 32, T: 19, r: 4, body: [205, 8, 62], top: [205, 10, 78],
    button: { x: 15, y: -8, r: 3.2 }, led: { x: 15, y: 8, r: 2 }, dock: { w: 16, h: 6 } },
};
export function caseModel(hardware) {
  return CASES[hardware] || CASES.Shimmer3;
}

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const scale = (a, k) => [a[0] * k, a[1] * k, a[2] * k];
const unit = (a) => scale(a, 1 / Math.hypot(...a));

// world_from_case for "face up": that case axis points up (world z); the others horizontal.
function attitude(face) {
  const axis = { x: 0, y: 1, z: 2 }[face[0]];
  const sign = face[1] === '+' ? 1 : -1;
  const cols = [null, null, null];
  cols[axis] = [0, 0, sign];
  // One other axis points to the viewer's right-front (world +x), the third follows.
  const other = axis === 0 ? 2 : 0;
  cols[other] = [1, 0, 0];
  const third = 3 - axis - other;
  // Right-handed: col[i] x col[i+1] = col[i+2].
  if ((third + 1) % 3 === axis) cols[third] = cross(cols[axis], cols[other]);
  else cols[third] = cross(cols[other], cols[axis]);
  return (v) => [
    cols[0][0] * v[0] + cols[1][0] * v[1] + cols[2][0] * v[2],
    cols[0][1] * v[0] + cols[1][1] * v[1] + cols[2][1] * v[2],
    cols[0][2] * v[0] + cols[1][2] * v[1] + cols[2][2] * v[2],
  ];
}

// The camera: looking from the front right, a little from above.
const AZ = (-60 * Math.PI) / 180;
const EL = (24 * Math.PI) / 180;
const VIEW = [Math.cos(EL) * Math.cos(AZ), Math.cos(EL) * Math.sin(AZ), Math.sin(EL)]; // towards the viewer
const RIGHT = unit([-Math.sin(AZ), Math.cos(AZ), 0]);
const UP = cross(VIEW, RIGHT);
const project = (p) => [dot(p, RIGHT), -dot(p, UP)];
const pts = (list) => list.map((p) => project(p).map((c) => c.toFixed(2)).join(',')).join(' ');

function roundedOutline(L, W, r, perCorner = 4) {
  const out = [];
  const corners = [[L / 2 - r, W / 2 - r, 0], [-L / 2 + r, W / 2 - r, 90], [-L / 2 + r, -W / 2 + r, 180], [L / 2 - r, -W / 2 + r, 270]];
  for (const [cx, cy, a0] of corners) {
    for (let i = 0; i <= perCorner; i++) {
      const a = ((a0 + (90 * i) / perCorner) * Math.PI) / 180;
      out.push([cx + r * Math.cos(a), cy + r * Math.sin(a)]);
    }
  }
  return out;
}

function circle3(center, u, v, r, n = 14) {
  const out = [];
  for (let i = 0; i < n; i++) {
    const a = (2 * Math.PI * i) / n;
    out.push([0, 1, 2].map((k) => center[k] + r * (Math.cos(a) * u[k] + Math.sin(a) * v[k])));
  }
  return out;
}

const hsl = ([hue, s, l], shade) => `hsl(${hue} ${s}% ${Math.max(8, Math.min(92, l + shade)).toFixed(0)}%)`;

// One picture of the case with `face` up: an SVG element with a title, the case's faces shaded,
// its button, LED and dock connector, the table under it and the case axes (the one up marked).
export function casePicture(hardware, face, { idPrefix = '' } = {}) {
  const m = caseModel(hardware);
  const R = attitude(face);
  const light = unit([0.3, -0.5, 1]);
  const outline = roundedOutline(m.L, m.W, m.r);
  const top = outline.map(([x, y]) => [x, y, m.T / 2]);
  const bottom = outline.map(([x, y]) => [x, y, -m.T / 2]);
  const polys = [];
  const shadeOf = (nCase) => dot(R(nCase), light) * 14;
  // Side walls (filled without edges of their own: the rounded corners are many thin walls),
  // then the case's visible edges: along the walls seen, and where seen turns to unseen.
  const edges = [];
  const seen = outline.map((_, i) => {
    const j = (i + 1) % outline.length;
    const edge = sub([...outline[j], 0], [...outline[i], 0]);
    return dot(R(unit([edge[1], -edge[0], 0])), VIEW) > 1e-6;
  });
  for (let i = 0; i < outline.length; i++) {
    const j = (i + 1) % outline.length;
    const prev = (i + outline.length - 1) % outline.length;
    if (seen[i] !== seen[prev]) edges.push([top[i], bottom[i]]);
    if (!seen[i]) continue;
    const edge = sub([...outline[j], 0], [...outline[i], 0]);
    const n = unit([edge[1], -edge[0], 0]);
    const fill = hsl(m.body, shadeOf(n));
    polys.push({ cls: 'case-side', fill, stroke: fill, p: [top[i], top[j], bottom[j], bottom[i]] });
    edges.push([top[i], top[j]], [bottom[i], bottom[j]]);
  }
  const topN = [0, 0, 1];
  const showTop = dot(R(topN), VIEW) > 0;
  const showBottom = dot(R([0, 0, -1]), VIEW) > 0;
  if (showTop) polys.push({ cls: 'case-top', fill: hsl(m.top, shadeOf(topN)), p: top });
  if (showBottom) polys.push({ cls: 'case-bottom', fill: hsl(m.body, shadeOf([0, 0, -1]) - 6), p: [...bottom].reverse() });
  // Marks: button and LED on the top, the dock connector on the -x end.
  const marks = [];
  if (showTop) {
    marks.push({ cls: 'case-button', p: circle3([m.button.x, m.button.y, m.T / 2 + 0.01], [1, 0, 0], [0, 1, 0], m.button.r) });
    marks.push({ cls: 'case-led', p: circle3([m.led.x, m.led.y, m.T / 2 + 0.01], [1, 0, 0], [0, 1, 0], m.led.r) });
  }
  if (dot(R([-1, 0, 0]), VIEW) > 0) {
    const x = -m.L / 2 - 0.01;
    const { w, h: dh } = m.dock;
    marks.push({ cls: 'case-dock', p: [[x, -w / 2, -dh / 2], [x, w / 2, -dh / 2], [x, w / 2, dh / 2], [x, -w / 2, dh / 2]] });
  }
  // The table: a slab under the lowest point of the case.
  const corners = [];
  for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) corners.push(R([sx * m.L / 2, sy * m.W / 2, sz * m.T / 2]));
  const floor = Math.min(...corners.map((c) => c[2])) - 0.5;
  const ext = 44;
  const table = [[-ext, -ext, floor], [ext, -ext, floor], [ext, ext, floor], [-ext, ext, floor]];
  // Axes: from the centre out, beyond the case.
  const half = { x: m.L / 2, y: m.W / 2, z: m.T / 2 };
  const axes = ['x', 'y', 'z'].map((a, i) => {
    const dir = [0, 0, 0];
    dir[i] = 1;
    const w = R(dir);
    const up = face[0] === a;
    const len = half[a] + (up ? 20 : 13);
    const tip = scale(w, len);
    const [tx, ty] = project(tip);
    const [ox, oy] = project([0, 0, 0]);
    const dx = tx - ox;
    const dy = ty - oy;
    const l = Math.hypot(dx, dy) || 1;
    const ux = dx / l;
    const uy = dy / l;
    const head = [[tx, ty], [tx - 6 * ux + 3.2 * uy, ty - 6 * uy - 3.2 * ux], [tx - 6 * ux - 3.2 * uy, ty - 6 * uy + 3.2 * ux]];
    return { a, up, depth: dot(w, VIEW), line: [ox, oy, tx - 4 * ux, ty - 4 * uy], head, label: [tx + 6 * ux, ty + 6 * uy] };
  }).sort((p, q) => p.depth - q.depth);
  const upWord = AXIS_WORD[face];
  const titleId = `${idPrefix}case-${face}-title`;
  return h('svg:svg', { viewBox: '-62 -60 124 112', class: `case-picture case-${m.name.toLowerCase()}`, role: 'img', 'aria-labelledby': titleId, 'data-face': face },
    h('svg:title', { id: titleId }, `${m.name} lying with its ${upWord} axis pointing up`),
    h('svg:polygon', { class: 'case-table', points: pts(table) }),
    polys.map((q) => h('svg:polygon', { class: q.cls, fill: q.fill, stroke: q.stroke, points: pts(q.p.map(R)) })),
    h('svg:path', { class: 'case-edge', d: edges.map(([a, b]) => `M${pts([R(a)])}L${pts([R(b)])}`).join('') }),
    marks.map((q) => h('svg:polygon', { class: q.cls, points: pts(q.p.map(R)) })),
    axes.map((x) => h('svg:g', { class: `case-axis${x.up ? ' axis-up' : ''}`, 'data-axis': x.a },
      h('svg:line', { x1: x.line[0].toFixed(2), y1: x.line[1].toFixed(2), x2: x.line[2].toFixed(2), y2: x.line[3].toFixed(2) }),
      h('svg:polygon', { points: x.head.map((p) => p.map((c) => c.toFixed(2)).join(',')).join(' ') }),
      h('svg:text', { x: x.label[0].toFixed(2), y: (x.label[1] + 3).toFixed(2), 'text-anchor': 'middle' }, x.a))),
    h('svg:g', { class: 'world-up' },
      h('svg:line', { x1: '-54', y1: '10', x2: '-54', y2: '-38' }),
      h('svg:polygon', { points: '-54,-45 -58,-36 -50,-36' }),
      h('svg:text', { x: '-54', y: '22', 'text-anchor': 'middle' }, 'up')));
}

// ---------------------------------------------------------------------------------------
// Live face from the stream: raw counts through datasheet parameters (what the daemon's face
// check uses), so a bad calibration on the device cannot fool the indicator.
function inverse3(m) {
  const [a, b, c] = m[0];
  const [d, e, f] = m[1];
  const [g, hh, i] = m[2];
  const A = e * i - f * hh;
  const B = -(d * i - f * g);
  const C = d * hh - e * g;
  const det = a * A + b * B + c * C;
  if (!Number.isFinite(det) || Math.abs(det) < 1e-9) return null;
  return [
    [A / det, -(b * i - c * hh) / det, (b * f - c * e) / det],
    [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
    [C / det, -(a * hh - b * g) / det, (a * e - b * d) / det],
  ];
}

export function faceOf(v) {
  const n = Math.hypot(v[0], v[1], v[2]);
  if (!(n > 1)) return null;
  let best = 0;
  for (let i = 1; i < 3; i++) if (Math.abs(v[i]) > Math.abs(v[best])) best = i;
  const face = `${'xyz'[best]}${v[best] >= 0 ? '+' : '-'}`;
  const tilt = (Math.acos(Math.min(1, Math.abs(v[best]) / n)) * 180) / Math.PI;
  return { face, tilt };
}

class LiveFace {
  constructor(capacity = 128) {
    this.buf = new Float64Array(capacity * 3);
    this.t = new Float64Array(capacity);
    this.capacity = capacity;
    this.n = 0;
    this.head = 0;
    this.calib = new Map(); // channel prefix -> {offset, sensitivity, inverse alignment}
    this.face = null;
    this.tilt = NaN;
    this.still = false;
    this.at = 0; // performance.now() of the last sample
  }
  setParameters(prefix, p) {
    const inv = p && inverse3(p.alignment);
    if (inv) this.calib.set(prefix, { b: p.offset, k: p.sensitivity, inv });
  }
  reset() {
    this.n = 0;
    this.head = 0;
    this.face = null;
    this.still = false;
  }
  // Adds a stream batch; `prefixes` in order of preference (this sensor, the other accelerometer).
  add(batch, prefixes) {
    let prefix = null;
    let ix = -1;
    for (const p of prefixes) {
      ix = batch.channels.indexOf(`${p}X`);
      if (ix >= 0 && this.calib.has(p) && batch.channels[ix + 1] === `${p}Y` && batch.channels[ix + 2] === `${p}Z`) {
        prefix = p;
        break;
      }
    }
    if (!prefix) return false;
    if (this.prefix !== prefix) {
      this.reset();
      this.prefix = prefix;
    }
    const { b, k, inv } = this.calib.get(prefix);
    const dt = 1 / batch.rate_hz;
    for (let r = 0; r < batch.samples.length; r++) {
      const row = batch.samples[r];
      const u = [(row[ix] - b[0]) / k[0], (row[ix + 1] - b[1]) / k[1], (row[ix + 2] - b[2]) / k[2]];
      const i = this.head;
      for (let c = 0; c < 3; c++) this.buf[i * 3 + c] = inv[c][0] * u[0] + inv[c][1] * u[1] + inv[c][2] * u[2];
      this.t[i] = batch.t0 + r * dt;
      this.head = (i + 1) % this.capacity;
      if (this.n < this.capacity) this.n++;
    }
    this.at = performance.now();
    this.judge();
    return true;
  }
  judge() {
    if (!this.n) return;
    const last = (this.head + this.capacity - 1) % this.capacity;
    const tEnd = this.t[last];
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    const mean = [0, 0, 0];
    let count = 0;
    let span = 0;
    for (let j = 0; j < this.n; j++) {
      const i = (last - j + this.capacity) % this.capacity;
      if (tEnd - this.t[i] > STILL_WINDOW_S) break;
      span = tEnd - this.t[i];
      for (let c = 0; c < 3; c++) {
        const x = this.buf[i * 3 + c];
        lo[c] = Math.min(lo[c], x);
        hi[c] = Math.max(hi[c], x);
        mean[c] += x;
      }
      count++;
    }
    for (let c = 0; c < 3; c++) mean[c] /= count;
    const f = faceOf(mean);
    this.face = f ? f.face : null;
    this.tilt = f ? f.tilt : NaN;
    this.still = count >= 3 && span >= STILL_WINDOW_S * 0.7 && [0, 1, 2].every((c) => hi[c] - lo[c] < STILL_SPREAD);
  }
}

// ---------------------------------------------------------------------------------------

const figureValue = (summary, name) => summary?.figures?.find((f) => f.name === name)?.value;

export function mount(el, ctx) {
  const { app, device, sensor } = ctx;
  const otherAccel = sensor === 'lnAccel' ? 'wrAccel' : 'lnAccel';
  const live = new LiveFace();
  let hardware = state.devices.get(device)?.hardware || 'Shimmer3';
  let stream = null;
  let streamDeviceState = null;
  let progress = null; // the last stepProgress event {step, fraction, still, message, live, at}
  let localActive = null; // {step, at} from beginStep replies and stepStarted
  let pendingBegin = null; // the step whose beginStep call is in flight
  let settledSince = 0; // performance.now() since the device rests on liveFace
  let settledFace = null;
  let blockedFace = null; // automatic capture of this face failed on the face: wait until the device moves
  let blockedUntil = 0; // after any failure of an automatic capture, a pause before the next
  let faceStepAvailable = false;
  const errors = new Map(); // step -> error shown at its card
  let disposed = false;
  let tick = null;

  // The live indicator.
  const liveFaceEl = h('span', { class: 'live-face-value', 'data-live-face': '' }, '–');
  const liveTiltEl = h('span', { class: 'live-tilt' });
  const liveStillEl = h('span', { class: 'live-still', 'data-still': 'unknown' }, h('span', { class: 'still-icon', 'aria-hidden': 'true' }, '?'), ' ', h('span', { class: 'still-word' }, 'unknown'));
  const liveSourceEl = h('span', { class: 'note live-source' });
  const livePicture = h('div', { class: 'live-picture', 'aria-hidden': 'true' });
  const liveEl = h('div', { class: 'live-indicator', role: 'group', 'aria-label': 'Which face is up now' },
    livePicture,
    h('div', { class: 'live-text' },
      h('p', { class: 'live-line' }, h('span', { class: 'live-label' }, 'Face up now: '), liveFaceEl, ' ', liveTiltEl),
      h('p', { class: 'live-line' }, h('span', { class: 'live-label' }, 'Motion: '), liveStillEl),
      h('p', { class: 'live-line' }, liveSourceEl)));

  const autoBox = h('input', { type: 'checkbox', id: `auto-capture-${sensor}`, checked: true, 'data-action': 'auto-capture' });
  const autoNote = h('p', { class: 'note', id: `auto-note-${sensor}` });
  autoBox.addEventListener('change', () => {
    blockedFace = null;
    render();
  });
  const countEl = h('p', { class: 'face-count', id: `face-count-${sensor}` });

  // Face cards.
  const cards = new Map();
  const grid = h('ol', { class: 'face-grid', 'aria-label': 'The six faces' });
  for (const f of FACES) {
    const status = h('p', { class: 'face-status' });
    const bar = h('progress', { max: '1', value: '0', hidden: true, 'aria-label': `Capture of ${f}` });
    const message = h('p', { class: 'face-message note' });
    const err = h('div', { class: 'face-error' });
    const btn = h('button', { type: 'button', 'data-action': 'capture', 'data-step': f }, `Capture ${f}`);
    btn.addEventListener('click', () => begin(f, { auto: false }));
    const picture = h('div', { class: 'face-picture' });
    const nowBadge = h('span', { class: 'badge up-now', hidden: true }, '▲ up now');
    const card = h('li', { class: 'face-card', 'data-face': f, 'data-state': 'missing' },
      h('h4', { class: 'face-title' }, `${AXIS_WORD[f]} up `, h('span', { class: 'face-code' }, `(${f})`), ' ', nowBadge),
      picture, status, bar, message, err, btn);
    cards.set(f, { card, status, bar, message, err, btn, picture, nowBadge });
  }
  replace(grid, FACES.map((f) => cards.get(f).card));

  // Extra poses.
  const poseCount = h('span', { class: 'pose-count', 'data-pose-count': '0' }, '0');
  const poseBtn = h('button', { type: 'button', 'data-action': 'capture', 'data-step': 'pose' }, 'Capture a pose');
  poseBtn.addEventListener('click', () => begin('pose', { auto: false }));
  const poseBar = h('progress', { max: '1', value: '0', hidden: true, 'aria-label': 'Capture of a pose' });
  const poseMessage = h('p', { class: 'note' });
  const poseErr = h('div', { class: 'face-error' });

  function drawPictures() {
    for (const f of FACES) replace(cards.get(f).picture, casePicture(hardware, f, { idPrefix: `${sensor}-` }));
  }
  drawPictures();

  el.append(
    h('div', { class: 'accel-procedure' },
      h('div', { class: 'accel-head' },
        liveEl,
        h('div', { class: 'accel-controls' },
          h('h3', {}, 'Six faces'),
          h('p', { class: 'note' }, 'Lay the device on a flat, steady surface with each face up in turn, in any order, and keep your hands off it for about 3 s. Each picture shows the case lying that way: the marked axis points up.'),
          h('div', { class: 'auto-capture' }, autoBox, h('label', { for: `auto-capture-${sensor}` }, 'Automatic capture'),
            h('span', { class: 'note' }, '(a face is captured as soon as the device rests on it; no click needed)')),
          autoNote, countEl)),
      grid,
      h('p', { class: 'note case-legend' }, 'In the pictures the blue axis points up; the white button and the green LED are on the +z side, the yellow dock connector on the −x end.'),
      h('section', { class: 'poses', 'aria-labelledby': `poses-title-${sensor}` },
        h('h3', { id: `poses-title-${sensor}` }, 'Extra poses (best method)'),
        h('p', { class: 'note' }, 'After the six faces, hold the device still in other attitudes (against a book, on a box corner). Twelve or more poses in different attitudes let the best method remove the error of imperfectly placed faces.'),
        h('div', { class: 'actions' }, poseBtn, h('span', {}, 'Poses captured: ', poseCount)),
        poseBar, poseMessage, poseErr)));

  // ---- data ------------------------------------------------------------------------------
  const run = () => ctx.run();
  const captured = () => {
    const r = run();
    const out = new Map();
    for (const s of r?.completed_steps || []) if (FACES.includes(s.step)) out.set(s.step, s);
    return out;
  };
  const activeStep = () => {
    if (pendingBegin) return pendingBegin;
    if (localActive) return localActive.step;
    return run()?.active_step?.step || null;
  };
  // The card a step's events belong to ('face' names no face until it has one).
  const cardStep = (step, e) => (step === 'face' ? e?.live?.face_up || live.face : step);

  async function loadParameters() {
    for (const s of [sensor, otherAccel]) {
      const d = state.devices.get(device);
      if (!d || !(d.chips && d.chips[s])) continue;
      try {
        const p = await app.rpc.call('params.get', { device, sensor: s, source: 'defaults' });
        live.setParameters(s, p.sensors[0].parameters);
      } catch {
        // Without datasheet values, the device's stored parameters (device.get calibration).
        const code = d.ranges?.[s]?.code;
        const c = (d.calibration || []).find((x) => x.sensor === s && x.range?.code === code);
        if (c) live.setParameters(s, c.parameters);
      }
    }
  }

  function openStream() {
    stream?.close();
    stream = streams.open(device, 'raw', {
      rateHz: 25,
      windowS: 3,
      onBatch: (batch) => {
        if (live.add(batch, [sensor, otherAccel])) onLive();
      },
      onReady: () => renderLive(),
    });
  }

  function liveView() {
    // While a step runs its own view is the truth (the run's stillness detector).
    if (progress && performance.now() - progress.at < 1500 && progress.live?.face_up) {
      return { face: progress.live.face_up, tilt: progress.live.tilt_deg, still: progress.still, source: 'the step in progress' };
    }
    if (live.n && performance.now() - live.at < 2000) {
      return { face: live.tilt <= 45 ? live.face : null, tilt: live.tilt, still: live.still, source: 'the live stream' };
    }
    return null;
  }

  function onLive() {
    const v = liveView();
    const now = performance.now();
    const restingOn = v && v.still && v.face && v.tilt <= FACE_TOLERANCE_DEG ? v.face : null;
    if (restingOn !== settledFace) {
      settledFace = restingOn;
      settledSince = now;
    }
    if (v && !v.still) blockedFace = null;
    renderLive();
    maybeAutoCapture();
  }

  function maybeAutoCapture() {
    if (!autoBox.checked || disposed) return;
    const r = run();
    const d = state.devices.get(device);
    if (!r || !d || app.heldByOther(d) || d.state !== 'streaming') return;
    if (activeStep()) return;
    const f = settledFace;
    if (!f || performance.now() - settledSince < AUTO_SETTLE_MS) return;
    if (captured().has(f) || blockedFace === f || performance.now() < blockedUntil) return;
    begin(f, { auto: true });
  }

  async function begin(step, { auto }) {
    if (activeStep()) return;
    const target = cardStep(step);
    errors.delete(target);
    if (step === 'pose') replace(poseErr);
    pendingBegin = step;
    render();
    const useFace = auto && faceStepAvailable && FACES.includes(step);
    try {
      const r = await ctx.beginStep(useFace ? 'face' : step, { timeout_s: 60 });
      localActive = { step: r?.step || (useFace ? 'face' : step), at: performance.now() };
      if (r && r.completed && r.summary) localActive = null;
    } catch (e) {
      if (auto) noteAutoFailure(step, e.errorName);
      errors.set(step, e);
    } finally {
      pendingBegin = null;
      render();
    }
  }

  // A failed automatic capture is not begun again at once: after a face problem (wrongFace,
  // deviceMoved) only once the device has moved; after anything else (linkLost, ...) a pause.
  function noteAutoFailure(step, code) {
    blockedUntil = performance.now() + 4000;
    if (code === 'wrongFace' || code === 'deviceMoved') blockedFace = step;
  }

  // ---- rendering -------------------------------------------------------------------------
  let liveKey = '';
  function renderLive() {
    const v = liveView();
    const d = state.devices.get(device);
    let key;
    if (v) {
      key = `${v.face}|${Math.round(v.tilt)}|${v.still}|${v.source}`;
      if (key === liveKey) return;
      liveKey = key;
      text(liveFaceEl, v.face ? `${AXIS_WORD[v.face]} (${v.face})` : 'between faces');
      liveFaceEl.dataset.liveFace = v.face || '';
      text(liveTiltEl, Number.isFinite(v.tilt) ? `${Math.round(v.tilt)}° from level` : '');
      liveStillEl.dataset.still = v.still ? 'still' : 'moving';
      text(liveStillEl.querySelector('.still-icon'), v.still ? '●' : '≈');
      text(liveStillEl.querySelector('.still-word'), v.still ? 'still' : 'moving');
      text(liveSourceEl, `from ${v.source}`);
      const pictureFace = v.face || null;
      if (livePicture.dataset.face !== (pictureFace || '')) {
        livePicture.dataset.face = pictureFace || '';
        replace(livePicture, pictureFace ? casePicture(hardware, pictureFace, { idPrefix: `${sensor}-live-` }) : null);
      }
    } else {
      const why = !d || !(d.state === 'connected' || d.state === 'streaming') ? 'the device is not connected'
        : d.state !== 'streaming' ? 'the device is not streaming (starting the run starts it)'
          : stream?.stream?.error ? stream.stream.error.message : 'waiting for live data';
      key = `none|${why}`;
      if (key === liveKey) return;
      liveKey = key;
      text(liveFaceEl, 'not known');
      liveFaceEl.dataset.liveFace = '';
      text(liveTiltEl, '');
      liveStillEl.dataset.still = 'unknown';
      text(liveStillEl.querySelector('.still-icon'), '?');
      text(liveStillEl.querySelector('.still-word'), 'not known');
      text(liveSourceEl, why);
      livePicture.dataset.face = '';
      replace(livePicture);
    }
    for (const f of FACES) cards.get(f).nowBadge.hidden = !(v && v.face === f);
  }

  function render() {
    if (disposed) return;
    const r = run();
    const d = state.devices.get(device);
    const done = captured();
    const active = activeStep();
    const activeCard = active ? cardStep(active, progress) : null;
    const canAct = Boolean(r) && d && !app.heldByOther(d) && (d.state === 'streaming' || d.state === 'connected');
    for (const f of FACES) {
      const c = cards.get(f);
      const cap = done.get(f);
      const err = errors.get(f);
      const capturing = activeCard === f;
      const st = capturing ? 'capturing' : cap ? 'captured' : err ? 'failed' : 'missing';
      c.card.dataset.state = st;
      if (capturing) {
        const p = progress && cardStep(progress.step, progress) === f ? progress : null;
        const still = p ? p.still : null;
        text(c.status, p && p.fraction > 0 ? `◐ Capturing… ${Math.round(p.fraction * 100)} %` : still === false ? '◐ Waiting: the device is moving' : '◐ Waiting for the device to be still');
        c.bar.hidden = false;
        c.bar.value = p ? p.fraction : 0;
        text(c.message, p?.message || '');
      } else if (cap) {
        const tilt = figureValue(cap, 'tilt_deg');
        text(c.status, `✓ Captured${Number.isFinite(tilt) ? `, ${tilt.toFixed(1)}° from level` : ''}`);
        c.bar.hidden = true;
        const warns = cap.warnings || [];
        text(c.message, warns.length ? warns.map((w) => `⚠ ${w.message}${w.hint ? ` (${w.hint})` : ''}`).join(' ') : '');
      } else {
        text(c.status, err ? '✗ Not captured' : '○ Missing');
        c.bar.hidden = true;
        text(c.message, '');
      }
      const shownErr = c.err.firstChild?.dataset?.for;
      const errKey = err ? `${err.errorName || err.code}|${err.message}` : '';
      if (shownErr !== errKey) {
        const box = err ? errorBox(err, { onDismiss: () => { errors.delete(f); render(); } }) : null;
        if (box) box.dataset.for = errKey;
        replace(c.err, box);
      }
      c.btn.disabled = !canAct || Boolean(active);
      text(c.btn, cap ? `Capture ${f} again` : `Capture ${f}`);
    }
    // Poses.
    const poses = (r?.completed_steps || []).filter((s) => s.step === 'pose').length;
    text(poseCount, String(poses));
    poseCount.dataset.poseCount = String(poses);
    poseBtn.disabled = !canAct || Boolean(active);
    const poseActive = active === 'pose';
    poseBar.hidden = !poseActive;
    if (poseActive && progress?.step === 'pose') {
      poseBar.value = progress.fraction || 0;
      text(poseMessage, progress.message || '');
    } else if (!poseActive) text(poseMessage, poses ? (poses < 12 ? `${12 - poses} more in different attitudes recommended for the best method.` : 'Enough poses for the best method’s sphere fit.') : '');
    const perr = errors.get('pose');
    const pKey = perr ? `${perr.errorName}|${perr.message}` : '';
    if ((poseErr.firstChild?.dataset?.for || '') !== pKey) {
      const box = perr ? errorBox(perr, { onDismiss: () => { errors.delete('pose'); render(); } }) : null;
      if (box) box.dataset.for = pKey;
      replace(poseErr, box);
    }
    // Counts and the automatic-capture note.
    const n = [...done.keys()].length;
    text(countEl, r ? `${n} of 6 faces captured${n < 6 ? `; missing: ${FACES.filter((f) => !done.has(f)).join(' ')}` : ': ready to solve'}` : 'Start a calibration run to capture the faces.');
    countEl.dataset.captured = String(n);
    text(autoNote, !autoBox.checked ? 'Automatic capture is off: press a face’s button once the device lies on that face.'
      : !r ? 'Starts with the run.'
        : n === 6 ? 'Every face is captured. Use a face’s button to capture it again.'
          : active ? `Capturing ${activeCard || active}: keep your hands off the device.`
            : 'Waiting: put the device on a face that is not captured yet and let go.');
    renderLive();
  }

  function watchDevice() {
    const d = state.devices.get(device);
    if (d?.hardware && d.hardware !== hardware) {
      hardware = d.hardware;
      drawPictures();
      livePicture.dataset.face = '';
      liveKey = '';
    }
    const st = d?.state || null;
    if (st !== streamDeviceState) {
      const wasStreaming = streamDeviceState === 'streaming';
      streamDeviceState = st;
      // stream.subscribe is refused while the device does not stream: open it again then.
      if (st === 'streaming' && (!stream || stream.stream.error || !wasStreaming)) {
        loadParameters().then(() => { if (!disposed) openStream(); });
      }
      if (st !== 'streaming') live.reset();
    }
  }

  watchDevice();
  // The live view ages out without new samples (a stalled stream is not "still").
  tick = setInterval(() => {
    renderLive();
    maybeAutoCapture();
  }, 500);
  render();

  return {
    update(s, keys) {
      if (keys.has('devices')) watchDevice();
      if (keys.has('runs') || keys.has('devices')) {
        const r = run();
        faceStepAvailable = Boolean(r?.steps?.includes('face'));
        // The status is the truth about the step in progress, except just after a begin.
        if (localActive && !r?.active_step && performance.now() - localActive.at > 1500) localActive = null;
        render();
      }
    },
    onRunEvent(e) {
      switch (e.type) {
        case 'stepStarted':
          localActive = { step: e.step, at: performance.now() };
          progress = null;
          errors.delete(cardStep(e.step, e));
          break;
        case 'stepProgress':
          progress = { ...e, at: performance.now() };
          onLive();
          break;
        case 'stepCompleted': {
          const real = e.summary?.step || e.step;
          errors.delete(real);
          if (e.step === 'face') errors.delete('face');
          localActive = null;
          progress = null;
          ctx.app.announce(`${real} captured`);
          break;
        }
        case 'stepFailed': {
          const target = cardStep(e.step, progress || e);
          errors.set(FACES.includes(target) || target === 'pose' ? target : e.step, { errorName: e.error?.code, message: e.error?.message, hint: e.error?.hint });
          localActive = null;
          progress = null;
          if (autoBox.checked) noteAutoFailure(target, e.error?.code);
          ctx.app.announce(`${target} not captured: ${e.error?.message || 'failed'}`);
          break;
        }
        case 'runStarted':
        case 'runAborted':
          localActive = null;
          progress = null;
          errors.clear();
          break;
        default:
          return;
      }
      render();
    },
    unmount() {
      disposed = true;
      clearInterval(tick);
      stream?.close();
    },
  };
}
