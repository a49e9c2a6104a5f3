// The gyroscope procedure (mounted by sensor.js, whose header has the contract): the
// stationary step (stillness-gated: it captures once the device is still), the three turns
// (rotate-x, rotate-y, rotate-z, each with a picture of the turn, a live dial of the integrated
// angle towards 360°, the rotation off the turn's axis and, after the turn, the closure) and
// multi-pose (best method, the pose count live). Steps in any order, any number of times.
//
// Live values come from the run's stepProgress events (about 10 per second). Text changes
// when an event brings a change; the dial's needle and arcs are drawn on requestAnimationFrame
// from the latest event by setting attributes of elements built once.
//
// A few helpers here are shared with mag.js (stillIndicator, progressLine, stepSummary,
// stepError): both procedures show steps the same way.
import { h, replace, text } from '../dom.js';
import { num } from '../format.js';
import { figure, errorBox, Outcome, runAction } from '../components.js';

const AXES = 'xyz';
// Thresholds of docs/calibrating.md ("Gyroscope"); the API does not report them.
const TURN_MIN_DEG = 300;
const TURN_MAX_DEG = 420;
const TURN_AXIS_LIMIT_DEG = 45;
const POSE_MINIMUM = 4;
const POSE_TARGET = 12;

// Shimmer3 case, approximate outer size in mm along the case axes (for the pictures only).
const CASE_MM = [51, 34, 14];
// What the picture of a turn shows when looking along +axis (the axis points into the page):
// which case axis points right and which up, with its sign. Right-handed: looking along +x,
// +y points left and +z up; along +y, +x right and +z up; along +z, +x left and +y up.
const VIEW = [
  { right: [1, -1], up: [2, 1] },
  { right: [0, 1], up: [2, 1] },
  { right: [0, -1], up: [1, 1] },
];

const STEPS = {
  stationary: {
    title: 'Stationary',
    kind: 'static',
    what: 'the gyroscope offset at rest',
    words: 'Place the device on a motionless surface and take your hands off it, then press Begin. The step waits until the device is still, captures 5 s and ends by itself. Let the device warm up for a few minutes first: the offset drifts while it warms.',
  },
  'rotate-x': { title: 'Turn about x', kind: 'turn', axis: 0 },
  'rotate-y': { title: 'Turn about y', kind: 'turn', axis: 1 },
  'rotate-z': { title: 'Turn about z', kind: 'turn', axis: 2 },
  'multi-pose': {
    title: 'Multi-pose',
    kind: 'poses',
    what: 'scale and axes from gravity between turns (best method)',
    words: `Press Begin, then alternate: hold the device still for 2 s, turn it a quarter to half a turn to a new attitude (about a different axis each time), hold it still again. A pose counts after 1.5 s of stillness following a turn of at least 30°. The step ends by itself after ${POSE_TARGET} poses, or press End; at least ${POSE_MINIMUM} are needed.`,
  },
};
for (const a of [0, 1, 2]) {
  const x = AXES[a];
  const s = STEPS[`rotate-${x}`];
  s.what = `one full clockwise turn about ${x}`;
  s.words = `Rest the device against something with a flat face so that its ${x} axis is horizontal${a === 2 ? ' (on its side)' : ''}. Press Begin, hold still for a second, then turn it one full turn clockwise as seen looking along +${x} (the +${x} axis points away from you, into the clock face) and stop exactly where you started. Hold it still: a second later the step ends by itself once it has turned at least ${TURN_MIN_DEG}°. You can also press End turn.`;
}

// Friendly names of the step summaries' figures (the description is the fallback).
export const FIGURE_LABEL = {
  turn_deg: 'Turned about the axis',
  rotation_deg: 'Whole rotation',
  cross_axis_pct: 'Rotation off the axis',
  closure_deg: 'Closure (stopped away from the start)',
  still_before_s: 'Still before the turn',
  still_after_s: 'Still after the turn',
  duration_s: 'Duration',
  restarts: 'Restarts (the device moved)',
  noise_sd_counts: 'Noise at rest (largest axis)',
  poses: 'Poses held',
  coverage_pct: 'Sphere covered',
  coverage_gap_score: 'Gap score (0 is perfect)',
  fit_error_pct: 'Field-length spread (RMS)',
  axis_span_ratio: 'Least / most explored axis',
  overflow_samples: 'Overflowed readings left out',
  dip_deg: 'Field dip',
};

// ---- Pieces shared with mag.js

// The stillness detector's judgement as icon and word (never colour alone).
export function stillIndicator() {
  const el = h('p', { class: 'still-indicator', 'data-still': 'unknown' },
    h('span', { class: 'still-icon', 'aria-hidden': 'true' }, '?'), ' ', h('span', { class: 'still-word' }, 'Stillness not known yet'));
  return {
    el,
    set(still, note = '') {
      const v = still === true ? 'true' : still === false ? 'false' : 'unknown';
      if (el.dataset.still !== v) el.dataset.still = v;
      text(el.firstChild, still === true ? '✓' : still === false ? '≈' : '?');
      text(el.lastChild, `${still === true ? 'Still' : still === false ? 'Moving' : 'Stillness not known yet'}${note ? ` ${note}` : ''}`);
    },
  };
}

// The step's message and its fraction of the acceptance criterion (a labelled <progress>).
export function progressLine(id, label) {
  const bar = h('progress', { id, max: '1', value: '0', 'aria-label': label });
  const pct = h('span', { class: 'progress-pct' });
  const message = h('p', { class: 'live-message', 'aria-live': 'off' });
  const el = h('div', { class: 'progress-line' }, message, h('div', { class: 'progress-row' }, bar, pct));
  return {
    el,
    message,
    set(fraction, msg) {
      const f = Math.max(0, Math.min(1, Number(fraction) || 0));
      if (bar.value !== f) bar.value = f;
      text(pct, `${Math.floor(f * 100)} %`);
      if (msg !== undefined) text(message, msg);
    },
    clear() {
      bar.value = 0;
      text(pct, '');
      text(message, '');
    },
  };
}

// A completed step: its message, figures and warnings (each with what to do).
export function stepSummary(summary, labels = FIGURE_LABEL) {
  if (!summary) return null;
  const figures = (summary.figures || []).map((f) => figure(labels[f.name] || f.description || f.name, num(f.value, 3), f.unit,
    { 'data-figure': f.name, title: f.description || '' }));
  return h('div', { class: 'step-result', 'data-result': summary.step },
    h('p', { class: 'ok-note' }, '✓ ', summary.message || `${summary.step} captured`),
    figures.length ? h('div', { class: 'figures' }, figures) : null,
    (summary.warnings || []).map((w) => h('div', { class: 'step-warning', role: 'note', 'data-warning': w.code },
      h('p', {}, h('strong', {}, '⚠ Warning: '), w.message),
      w.hint ? h('p', {}, h('strong', {}, 'What to do: '), w.hint) : null,
      h('p', { class: 'error-code' }, `(${w.code})`))));
}

// A step's error ({code, message, hint} from an event, or an RpcError) as an error box.
export function stepError(err) {
  if (!err) return null;
  return errorBox({ errorName: err.errorName || err.code || '', message: err.message, hint: err.hint });
}

// ---- Pictures

const svg = (tag, attrs = {}, ...children) => h(`svg:${tag}`, attrs, ...children);
const deg2rad = Math.PI / 180;

function arrowHead(x, y, angleRad, size = 9, cls = 'pic-arrowhead') {
  // A triangle whose tip is at (x, y), pointing along angleRad (SVG angles: clockwise).
  const tx = Math.cos(angleRad), ty = Math.sin(angleRad);
  const bx = x - tx * size, by = y - ty * size;
  const nx = -ty * size * 0.55, ny = tx * size * 0.55;
  return svg('polygon', { class: cls, points: `${x},${y} ${bx + nx},${by + ny} ${bx - nx},${by - ny}` });
}

function clockwiseArc(cx, cy, r, fromDeg, toDeg, cls) {
  const p = (d) => [cx + r * Math.cos(d * deg2rad), cy + r * Math.sin(d * deg2rad)];
  const [x0, y0] = p(fromDeg);
  const [x1, y1] = p(toDeg);
  const large = toDeg - fromDeg > 180 ? 1 : 0;
  // The tangent of a clockwise circle at angle d points along d + 90°.
  return [svg('path', { class: cls, d: `M ${x0.toFixed(1)} ${y0.toFixed(1)} A ${r} ${r} 0 ${large} 1 ${x1.toFixed(1)} ${y1.toFixed(1)}` }),
    arrowHead(x1, y1, (toDeg + 90) * deg2rad, 12, 'pic-arrowhead turn')];
}

// The device seen looking along +axis, the axis into the page, the other two axes, and the
// clockwise turn around it.
export function turnPicture(axis) {
  const x = AXES[axis];
  const view = VIEW[axis];
  const W = 240, H = 200, cx = 120, cy = 104;
  const k = 110 / CASE_MM[0];
  const w = CASE_MM[view.right[0]] * k, hgt = CASE_MM[view.up[0]] * k;
  const axisArrow = ([a, sign], dirX, dirY) => {
    const len = 54;
    const ex = cx + dirX * sign * len, ey = cy + dirY * sign * len;
    const lx = cx + dirX * sign * (len + 14), ly = cy + dirY * sign * (len + 14);
    return [svg('line', { class: 'pic-axis', x1: cx, y1: cy, x2: ex, y2: ey }),
      arrowHead(ex, ey, Math.atan2(dirY * sign, dirX * sign), 8, 'pic-arrowhead axis'),
      svg('text', { class: 'pic-label', x: lx, y: ly + 4, 'text-anchor': 'middle' }, `+${AXES[a]}`)];
  };
  const right = AXES[view.right[0]], up = AXES[view.up[0]];
  const desc = `The device seen looking along its +${x} axis, which points away from you into the page. +${up} points up and +${right} points ${view.right[1] > 0 ? 'right' : 'left'}. The arrow shows the turn: clockwise, one full circle.`;
  return svg('svg', { class: 'turn-picture', viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': desc },
    svg('rect', { class: 'pic-case', x: cx - w / 2, y: cy - hgt / 2, width: w, height: hgt, rx: 6 }),
    axisArrow(view.right, 1, 0),
    axisArrow(view.up, 0, -1),
    // The axis into the page: the tail of an arrow (a circle with a cross).
    svg('circle', { class: 'pic-into', cx, cy, r: 9 }),
    svg('line', { class: 'pic-into-x', x1: cx - 6, y1: cy - 6, x2: cx + 6, y2: cy + 6 }),
    svg('line', { class: 'pic-into-x', x1: cx - 6, y1: cy + 6, x2: cx + 6, y2: cy - 6 }),
    clockwiseArc(cx, cy, 84, -70, 215, 'pic-turn'),
    svg('text', { class: 'pic-label strong', x: 8, y: 18 }, `+${x} into the page`),
    svg('text', { class: 'pic-label', x: W - 8, y: 18, 'text-anchor': 'end' }, 'clockwise ↻'));
}

function stationaryPicture() {
  return svg('svg', { class: 'turn-picture', viewBox: '0 0 240 200', role: 'img', 'aria-label': 'The device lying on a steady table, nobody touching it.' },
    svg('line', { class: 'pic-table', x1: 20, y1: 140, x2: 220, y2: 140 }),
    svg('line', { class: 'pic-table-leg', x1: 40, y1: 140, x2: 40, y2: 190 }),
    svg('line', { class: 'pic-table-leg', x1: 200, y1: 140, x2: 200, y2: 190 }),
    svg('rect', { class: 'pic-case', x: 65, y: 110, width: 110, height: 30, rx: 6 }),
    svg('text', { class: 'pic-label strong', x: 120, y: 70, 'text-anchor': 'middle' }, 'hands off: 5 s'),
    svg('text', { class: 'pic-label', x: 120, y: 92, 'text-anchor': 'middle' }, 'on a steady surface'));
}

function posesPicture() {
  const box = (x, y, angle) => svg('rect', { class: 'pic-case', x: x - 30, y: y - 9, width: 60, height: 18, rx: 4, transform: `rotate(${angle} ${x} ${y})` });
  return svg('svg', { class: 'turn-picture', viewBox: '0 0 240 200', role: 'img', 'aria-label': 'The device held still in one attitude, turned to another and held still again, several times.' },
    box(45, 150, 0), box(120, 70, -50), box(195, 150, 35),
    clockwiseArc(82, 110, 34, 160, 250, 'pic-turn'),
    clockwiseArc(158, 110, 34, -70, 20, 'pic-turn'),
    svg('text', { class: 'pic-label strong', x: 120, y: 190, 'text-anchor': 'middle' }, 'hold 2 s · turn · hold 2 s …'));
}

// ---- The live dial of a turn

const DIAL_R = 80;
const DIAL_C = 2 * Math.PI * DIAL_R;

class Dial {
  constructor(axis) {
    this.axis = axis;
    this.view = VIEW[axis];
    this.target = 0; // latest turn_deg
    this.shown = 0; // the needle, easing towards target
    this.rot = [0, 0, 0];
    const ticks = [];
    for (let d = 0; d < 360; d += 30) {
      const r0 = d % 90 === 0 ? 62 : 66;
      const a = (d - 90) * deg2rad;
      ticks.push(svg('line', { class: 'dial-tick', x1: 100 + r0 * Math.cos(a), y1: 100 + r0 * Math.sin(a), x2: 100 + 70 * Math.cos(a), y2: 100 + 70 * Math.sin(a) }));
    }
    const mark = (d, label) => {
      const a = (d - 90) * deg2rad;
      return [svg('line', { class: 'dial-mark', x1: 100 + 72 * Math.cos(a), y1: 100 + 72 * Math.sin(a), x2: 100 + 94 * Math.cos(a), y2: 100 + 94 * Math.sin(a) }),
        svg('text', { class: 'dial-mark-label', x: 100 + 54 * Math.cos(a), y: 100 + 54 * Math.sin(a) + 4, 'text-anchor': 'middle' }, label)];
    };
    this.arc = svg('circle', { class: 'dial-arc', cx: 100, cy: 100, r: DIAL_R, 'stroke-dasharray': `0 ${DIAL_C}` });
    this.lap2 = svg('circle', { class: 'dial-lap2', cx: 100, cy: 100, r: DIAL_R, 'stroke-dasharray': `0 ${DIAL_C}` });
    this.arcs = svg('g', { transform: 'rotate(-90 100 100)' }, this.arc, this.lap2);
    // A pointer on the ring (the centre holds the readout).
    this.needle = svg('g', { class: 'dial-needle' },
      svg('line', { x1: 100, y1: 34, x2: 100, y2: 2 }), svg('polygon', { points: '100,34 93,22 107,22' }));
    this.svg = svg('svg', { class: 'dial', viewBox: '0 0 200 200', 'aria-hidden': 'true' },
      svg('circle', { class: 'dial-track', cx: 100, cy: 100, r: DIAL_R }),
      ticks, this.arcs, mark(TURN_MIN_DEG, `${TURN_MIN_DEG}`), mark(0, '0 / 360'), this.needle);
    this.readout = h('output', { class: 'dial-readout', 'data-turn': '0', 'aria-label': `Angle turned about ${AXES[axis]}` }, '0°');
    this.sense = h('span', { class: 'dial-sense' });
    this.el = h('div', { class: 'dial-box' }, this.svg, h('div', { class: 'dial-center' }, this.readout, this.sense));

    // Off the axis: the rotation about the two other axes, seen in the picture's plane.
    this.dot = svg('circle', { class: 'offaxis-dot', cx: 50, cy: 50, r: 5 });
    const [ra, rs] = this.view.right, [ua, us] = this.view.up;
    this.offSvg = svg('svg', { class: 'offaxis', viewBox: '-16 -16 132 132', 'aria-hidden': 'true' },
      svg('circle', { class: 'offaxis-ring', cx: 50, cy: 50, r: 44 }),
      svg('circle', { class: 'offaxis-ring ok', cx: 50, cy: 50, r: 15 }),
      svg('line', { class: 'offaxis-cross', x1: 4, y1: 50, x2: 96, y2: 50 }),
      svg('line', { class: 'offaxis-cross', x1: 50, y1: 4, x2: 50, y2: 96 }),
      svg('text', { class: 'pic-label small', x: rs > 0 ? 114 : -14, y: 54, 'text-anchor': rs > 0 ? 'end' : 'start' }, `+${AXES[ra]}`),
      svg('text', { class: 'pic-label small', x: 50, y: us > 0 ? -5 : 113, 'text-anchor': 'middle' }, `+${AXES[ua]}`),
      svg('text', { class: 'pic-label small', x: 114, y: 113, 'text-anchor': 'end' }, '30°'),
      this.dot);
    this.offText = h('p', { class: 'offaxis-text' });
    this.offWarn = h('p', { class: 'warn-note', hidden: true });
    this.offEl = h('div', { class: 'offaxis-box' },
      h('p', { class: 'figure-label' }, 'Rotation off the turn axis'), this.offSvg, this.offText, this.offWarn);
    this.reset();
  }

  reset() {
    this.target = 0;
    this.shown = 0;
    this.rot = [0, 0, 0];
    this.draw();
    text(this.offText, `about the other axes: none yet`);
    this.offWarn.hidden = true;
    this.el.dataset.sense = 'none';
  }

  // From a stepProgress (or the final summary): the angle about the axis and the rotation.
  set(turnDeg, rotationDeg) {
    if (typeof turnDeg === 'number' && Number.isFinite(turnDeg)) this.target = turnDeg;
    if (Array.isArray(rotationDeg) && rotationDeg.length === 3) this.rot = rotationDeg;
    // Text only changes when the event changed it.
    const ra = this.view.right[0], ua = this.view.up[0];
    const about = (a) => `${this.rot[a] >= 0 ? '+' : '−'}${Math.abs(this.rot[a]).toFixed(1)}°`;
    const along = Math.abs(this.rot[this.axis]);
    const off = Math.hypot(this.rot[ra], this.rot[ua]);
    const tilt = along + off > 20 ? Math.atan2(off, along) / deg2rad : null;
    text(this.offText, `about ${AXES[ra]}: ${about(ra)}, about ${AXES[ua]}: ${about(ua)}${tilt !== null ? ` (turn axis ${tilt.toFixed(0)}° off ${AXES[this.axis]})` : ''}`);
    const tooFar = tilt !== null && tilt > TURN_AXIS_LIMIT_DEG * 0.6;
    this.offWarn.hidden = !tooFar;
    if (tooFar) text(this.offWarn, `⚠ The device is turning partly about another axis: keep the ${AXES[this.axis]} axis steady (a turn more than ${TURN_AXIS_LIMIT_DEG}° off the axis is refused).`);
    const sense = this.target < -20 ? 'anticlockwise' : this.target > 20 ? 'clockwise' : 'none';
    if (this.el.dataset.sense !== sense) {
      this.el.dataset.sense = sense;
      text(this.sense, sense === 'anticlockwise' ? 'anticlockwise: turn the other way' : sense === 'clockwise' ? 'clockwise' : '');
    }
  }

  // One animation frame; returns whether it needs more.
  frame() {
    const d = this.target - this.shown;
    this.shown = Math.abs(d) < 0.3 ? this.target : this.shown + d * 0.3;
    this.draw();
    return this.shown !== this.target;
  }

  draw() {
    const a = this.shown;
    const m = Math.abs(a);
    const lap1 = Math.min(m, 360), lap2 = Math.max(0, Math.min(m - 360, 360));
    this.arc.setAttribute('stroke-dasharray', `${(lap1 / 360 * DIAL_C).toFixed(2)} ${DIAL_C.toFixed(2)}`);
    this.lap2.setAttribute('stroke-dasharray', `${(lap2 / 360 * DIAL_C).toFixed(2)} ${DIAL_C.toFixed(2)}`);
    // Anticlockwise: the arcs mirrored about the vertical through the centre.
    this.arcs.setAttribute('transform', a < 0 ? 'matrix(-1 0 0 1 200 0) rotate(-90 100 100)' : 'rotate(-90 100 100)');
    this.needle.setAttribute('transform', `rotate(${a.toFixed(2)} 100 100)`);
    const state = a < -20 ? 'wrong' : m > TURN_MAX_DEG ? 'over' : m >= TURN_MIN_DEG ? 'full' : 'turning';
    if (this.svg.dataset.state !== state) this.svg.setAttribute('data-state', state);
    // The readout shows the latest reported angle (the needle eases towards it).
    const shownText = `${Math.round(this.target)}°`;
    if (this.readout.textContent !== shownText) {
      this.readout.textContent = shownText;
      this.readout.dataset.turn = String(Math.round(this.target));
    }
    const dx = Math.max(-40, Math.min(40, this.view.right[1] * this.rot[this.view.right[0]] * (44 / 30)));
    const dy = Math.max(-40, Math.min(40, this.view.up[1] * this.rot[this.view.up[0]] * (44 / 30)));
    this.dot.setAttribute('cx', (50 + dx).toFixed(1));
    this.dot.setAttribute('cy', (50 - dy).toFixed(1));
  }
}

// ---- The procedure

// Between steps, the run's stillness as the daemon judges it (calibration.status motion),
// polled every 1.5 s while the page is visible (no event says when it changes). Returns stop().
// The outcome events every procedure view treats alike (a step completed or failed, the run
// aborted). `view`: {steps, completed(step, summary), failed(step, error), app, outcome,
// activeStep(), afterAbort()}. Returns false for other events.
export function stepOutcomeEvent(e, view) {
  switch (e.type) {
    case 'stepCompleted':
      if (!view.steps[e.step]) return true;
      view.completed(e.step, e.summary);
      view.app.announce(`${view.steps[e.step].title} done: ${e.summary?.message || ''}`);
      return true;
    case 'stepFailed':
      if (!view.steps[e.step]) return true;
      view.failed(e.step, e.error);
      view.app.announce(`${view.steps[e.step].title} failed: ${e.error?.message || ''}`);
      return true;
    case 'runAborted': {
      const active = view.activeStep();
      if (active) view.failed(active, e.error || { code: 'runAborted', message: 'the run was aborted' });
      if (e.error) view.outcome.error({ errorName: e.error.code, message: e.error.message, hint: e.error.hint });
      view.afterAbort();
      return true;
    }
    default:
      return false;
  }
}

export function pollRunStillness(ctx, { isIdle, runId, onStill }) {
  let timer = null;
  let stopped = false;
  async function poll() {
    timer = null;
    if (stopped) return;
    if (ctx.run() && isIdle() && document.visibilityState === 'visible') {
      try {
        const s = await ctx.app.rpc.call('calibration.status', { device: ctx.device, sensor: ctx.sensor });
        if (!stopped && isIdle() && s.run === runId()) onStill(s.motion ? s.motion.still : null);
      } catch {
        /* the run went away: the next update says so */
      }
    }
    if (!stopped) timer = setTimeout(poll, 1500);
  }
  timer = setTimeout(poll, 500);
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}

export function mount(root, ctx) {
  const { app, device, sensor } = ctx;
  let runId = null;
  let active = null; // the step in progress
  let activeAt = 0; // when an event last said so (ms)
  let selected = 'stationary';
  let motionStill = null; // the run's stillness between steps (calibration.status motion)
  let disposed = false;
  const results = new Map(); // step -> summary of its latest capture
  const failures = new Map(); // step -> error of its latest attempt
  const panels = new Map();
  const liveNote = h('p', { class: 'note', id: `${sensor}-steps-note` });
  const nowStill = stillIndicator();
  const nowBox = h('span', { class: 'now-still' }, h('span', { class: 'figure-label' }, 'The device now: '), nowStill.el);

  // Navigation between the steps: a button per step with its state in words.
  const nav = h('ol', { class: 'motion-steps', 'aria-label': 'Gyroscope steps' });
  const navButtons = new Map();
  for (const [step, info] of Object.entries(STEPS)) {
    const state = h('span', { class: 'step-state' });
    const b = h('button', { type: 'button', class: 'step-button', 'data-step': step, 'aria-pressed': 'false', 'aria-controls': `panel-${sensor}-${step}` },
      h('span', { class: 'step-title' }, info.title), ' ', h('span', { class: 'step-name' }, step), state);
    b.addEventListener('click', () => select(step, true));
    navButtons.set(step, { b, state });
    nav.append(h('li', {}, b));
  }

  for (const [step, info] of Object.entries(STEPS)) panels.set(step, buildPanel(step, info));
  root.append(h('div', { class: 'motion' }, nav,
    h('div', { class: 'motion-status' }, nowBox, liveNote),
    [...panels.values()].map((p) => p.el)));

  function buildPanel(step, info) {
    const p = { step, info };
    p.outcome = new Outcome();
    p.begin = h('button', { type: 'button', class: 'primary', 'data-action': 'begin-step' }, info.kind === 'turn' ? `Begin ${info.title.toLowerCase()}` : `Begin ${step}`);
    p.end = info.kind === 'static' ? null : h('button', { type: 'button', 'data-action': 'end-step' }, info.kind === 'turn' ? 'End turn' : 'End multi-pose');
    p.begin.addEventListener('click', () => runAction(p.begin, p.outcome, async () => {
      failures.delete(step);
      renderResult(p);
      const r = await ctx.beginStep(step);
      markActive(step);
      if (r?.instruction) text(p.instruction, `Now: ${r.instruction}.`);
      refreshButtons();
      return r;
    }, { busyText: 'Beginning…' }));
    p.end?.addEventListener('click', () => runAction(p.end, p.outcome, async () => {
      try {
        const r = await ctx.endStep(step);
        if (r?.summary) completed(step, r.summary);
        return r;
      } catch (e) {
        // The step failed: shown at the step (the stepFailed event says the same).
        if (e.errorName && !['deviceBusy', 'runNotFound', 'deviceNotFound', 'stepOutOfOrder'].includes(e.errorName)) {
          failed(step, { code: e.errorName, message: e.message, hint: e.hint });
          return undefined;
        }
        throw e;
      }
    }, { busyText: 'Ending…' }));
    p.still = stillIndicator();
    p.progress = progressLine(`progress-${sensor}-${step}`, `${info.title}: progress`);
    p.instruction = h('p', { class: 'step-now' });
    p.result = h('div', { class: 'step-outcome', 'aria-live': 'polite' });
    p.next = h('p', { class: 'step-next' });
    const picture = info.kind === 'turn' ? turnPicture(info.axis) : info.kind === 'static' ? stationaryPicture() : posesPicture();
    let live;
    if (info.kind === 'turn') {
      p.dial = new Dial(info.axis);
      live = h('div', { class: 'turn-live' }, h('div', { class: 'dial-wrap' }, h('p', { class: 'figure-label' }, `Angle turned about ${AXES[info.axis]} (target 360°)`), p.dial.el), p.dial.offEl);
    } else if (info.kind === 'poses') {
      p.poseCount = h('output', { class: 'pose-count', 'data-poses': '0' }, '0');
      p.pips = h('div', { class: 'pose-pips', 'aria-hidden': 'true' });
      for (let i = 0; i < POSE_TARGET; i++) p.pips.append(h('span', { class: i < POSE_MINIMUM ? 'pip min' : 'pip' }));
      live = h('div', { class: 'poses-live' },
        h('p', {}, h('span', { class: 'figure-label' }, 'Poses held '), p.poseCount, h('span', { class: 'note' }, ` of ${POSE_TARGET} (at least ${POSE_MINIMUM})`)), p.pips);
    } else {
      p.stillFor = h('output', { class: 'still-for' }, '');
      live = h('div', { class: 'static-live' }, h('p', {}, h('span', { class: 'figure-label' }, 'Captured still '), p.stillFor));
    }
    p.el = h('section', { class: 'step-panel', id: `panel-${sensor}-${step}`, 'data-step': step, 'aria-labelledby': `title-${sensor}-${step}`, hidden: true },
      h('h3', { id: `title-${sensor}-${step}` }, `${info.title} `, h('span', { class: 'step-name' }, `(${step})`),
        step === 'multi-pose' ? h('span', { class: 'badge optional' }, 'optional, best method') : h('span', { class: 'badge required' }, 'required')),
      h('p', { class: 'step-what' }, `Measures ${info.what}.`),
      h('div', { class: 'step-body' },
        h('div', { class: 'step-picture' }, picture),
        h('div', { class: 'step-text' },
          h('p', { class: 'step-words' }, info.words), p.instruction,
          h('div', { class: 'actions' }, p.begin, p.end),
          p.still.el, p.progress.el),
        h('div', { class: 'step-live' }, live)),
      p.outcome.el, p.result, p.next);
    return p;
  }

  function select(step, focus = false) {
    selected = step;
    for (const [s, { b }] of navButtons) b.setAttribute('aria-pressed', String(s === step));
    for (const [s, p] of panels) p.el.hidden = s !== step;
    if (focus) panels.get(step).begin.focus({ preventScroll: true });
  }

  function markActive(step) {
    if (active && active !== step) panels.get(active)?.dial?.reset();
    if (active !== step) {
      const p = panels.get(step);
      p.dial?.reset();
      p.progress.clear();
      if (p.poseCount) setPoses(p, 0);
      if (p.stillFor) text(p.stillFor, '');
    }
    active = step;
    activeAt = Date.now();
    failures.delete(step);
    select(step);
    renderNav();
    renderResult(panels.get(step));
    refreshButtons();
  }

  function completed(step, summary) {
    results.set(step, summary);
    failures.delete(step);
    if (active === step) active = null;
    const p = panels.get(step);
    if (p.dial) {
      const turn = summary.figures?.find((f) => f.name === 'turn_deg');
      if (turn) p.dial.set(turn.value);
      requestFrame();
    }
    if (p.poseCount) {
      const poses = summary.figures?.find((f) => f.name === 'poses');
      if (poses) setPoses(p, poses.value);
    }
    p.progress.set(1, summary.message);
    text(p.instruction, '');
    renderResult(p);
    renderNav();
    refreshButtons();
  }

  function failed(step, error) {
    failures.set(step, error);
    if (active === step) active = null;
    const p = panels.get(step);
    text(p.instruction, '');
    text(p.progress.message, `The ${STEPS[step].kind === 'turn' ? 'turn' : 'step'} was refused: why, and what to do, below.`);
    renderResult(p);
    renderNav();
    refreshButtons();
  }

  function renderResult(p) {
    const err = failures.get(p.step);
    const summary = results.get(p.step);
    replace(p.result,
      err ? stepError(err) : null,
      summary && !err ? stepSummary(summary) : null,
      summary && err ? h('p', { class: 'note' }, 'The earlier capture of this step is kept.') : null);
  }

  // After a step: where to go next (the next required step still to do).
  function renderNext(p) {
    const run = ctx.run();
    const show = run && active === null && (results.has(p.step) || failures.has(p.step));
    const next = show && !failures.has(p.step) ? nextPending(p.step) : null;
    const key = !show ? '' : next || (run.pending_steps?.length ? '' : 'all');
    if (p.next.dataset.key === key) return;
    p.next.dataset.key = key;
    replace(p.next,
      next ? h('button', { type: 'button', class: 'link', 'data-action': 'next-step', onclick: () => select(next, true) }, `Next: ${STEPS[next].title} (${next}) →`)
        : key === 'all' ? h('span', { class: 'ok-note' }, '✓ Every required step is done: solve the run below, or add multi-pose for the best method.') : null);
  }

  function nextPending(after) {
    const run = ctx.run();
    const pending = run?.pending_steps || [];
    const order = Object.keys(STEPS);
    const i = order.indexOf(after);
    return [...order.slice(i + 1), ...order.slice(0, i)].find((s) => pending.includes(s)) || null;
  }

  function renderNav() {
    const run = ctx.run();
    const required = new Set(run?.required_steps || ['stationary', 'rotate-x', 'rotate-y', 'rotate-z']);
    for (const [step, { b, state }] of navButtons) {
      const look = active === step ? ['●', 'in progress', 'active']
        : failures.has(step) ? ['✕', results.has(step) ? 'failed, earlier capture kept' : 'failed', 'failed']
          : results.has(step) ? ['✓', 'done', 'done']
            : required.has(step) ? ['○', 'to do', 'todo'] : ['○', 'optional', 'optional'];
      b.dataset.state = look[2];
      text(state, ` ${look[0]} ${look[1]}`);
      const p = panels.get(step);
      p.still.el.hidden = active !== step;
      p.progress.el.hidden = !(active === step || results.has(step) || failures.has(step));
      renderNext(p);
    }
  }

  function refreshButtons() {
    const run = ctx.run();
    const connected = currentDevice() && ['connected', 'streaming'].includes(currentDevice().state);
    const other = app.heldByOther(currentDevice());
    const can = Boolean(run) && connected && !other;
    for (const [step, p] of panels) {
      p.begin.disabled = !can || (active !== null && active !== step) || active === step;
      if (p.end) {
        p.end.hidden = active !== step;
        p.end.disabled = !can || active !== step;
      }
    }
    nowBox.hidden = !run || active !== null;
    text(liveNote, !run ? 'Start calibration above to begin the steps.'
      : !connected ? 'The device is not connected: the steps wait for it.'
        : other ? 'Another client holds this device: you can watch its steps.'
          : active ? `${STEPS[active]?.title || active} is in progress.`
            : 'Choose a step; steps may be done in any order and repeated.');
  }

  let devicesRef = null;
  function currentDevice() {
    return devicesRef?.get(device) || null;
  }

  function setPoses(p, poses) {
    const n = Math.max(0, Math.round(poses || 0));
    text(p.poseCount, String(n));
    p.poseCount.dataset.poses = String(n);
    [...p.pips.children].forEach((pip, i) => pip.classList.toggle('on', i < n));
  }

  // ---- Live values

  let frameRequested = false;
  function requestFrame() {
    if (frameRequested || disposed) return;
    frameRequested = true;
    requestAnimationFrame(() => {
      frameRequested = false;
      let more = false;
      for (const p of panels.values()) if (p.dial) more = p.dial.frame() || more;
      if (more) requestFrame();
    });
  }

  let announcedQuarter = 0;
  function progress(e) {
    const p = panels.get(e.step);
    if (!p) return;
    if (active !== e.step) markActive(e.step);
    activeAt = Date.now();
    p.still.set(e.still);
    nowStill.set(e.still);
    p.progress.set(e.fraction, e.message);
    const live = e.live || {};
    if (p.dial && (typeof live.turn_deg === 'number' || live.rotation_deg)) {
      p.dial.set(live.turn_deg, live.rotation_deg);
      requestFrame();
      const q = Math.floor(Math.abs(live.turn_deg || 0) / 90);
      if (q > announcedQuarter && q <= 4) {
        announcedQuarter = q;
        app.announce(`${e.step}: ${q * 90}° turned${live.turn_deg < 0 ? ', anticlockwise' : ''}`);
      }
    }
    if (p.poseCount && typeof live.poses === 'number') setPoses(p, live.poses);
    if (p.stillFor) text(p.stillFor, typeof live.still_s === 'number' ? `${live.still_s.toFixed(1)} s of 5 s` : e.still ? 'starting…' : 'waiting for stillness');
  }

  const outcomeView = {
    steps: STEPS, completed, failed, app, outcome: ctx.outcome,
    activeStep: () => active,
    afterAbort: () => {
      active = null;
      refreshButtons();
    },
  };
  function onRunEvent(e) {
    if (disposed || (runId && e.run && e.run !== runId && e.type !== 'runStarted')) return;
    switch (e.type) {
      case 'runStarted':
        reset(e.run);
        break;
      case 'stepStarted':
        if (!STEPS[e.step]) return;
        announcedQuarter = 0;
        markActive(e.step);
        if (e.instruction) text(panels.get(e.step).instruction, `Now: ${e.instruction}.`);
        app.announce(`${STEPS[e.step].title} began: ${e.instruction || ''}`);
        refreshButtons();
        break;
      case 'stepProgress':
        progress(e);
        break;
      default:
        stepOutcomeEvent(e, outcomeView);
        break;
    }
  }

  function reset(newRunId) {
    runId = newRunId;
    active = null;
    results.clear();
    failures.clear();
    for (const p of panels.values()) {
      p.dial?.reset();
      p.progress.clear();
      p.outcome.clear();
      text(p.instruction, '');
      renderResult(p);
    }
  }

  // The run's status: completed steps (after a reload too), the step in progress.
  function syncRun() {
    const run = ctx.run();
    if (!run) {
      if (runId) reset(null);
    } else {
      if (run.run !== runId) reset(run.run);
      const latest = new Map();
      for (const s of run.completed_steps || []) latest.set(s.step, s);
      for (const [step, s] of latest) {
        if (!STEPS[step]) continue;
        const had = results.get(step);
        if (!had || had.t_end_s !== s.t_end_s) {
          results.set(step, s);
          renderResult(panels.get(step));
        }
      }
      if (run.active_step && STEPS[run.active_step.step]) {
        const a = run.active_step;
        if (active !== a.step) {
          markActive(a.step);
          if (a.instruction) text(panels.get(a.step).instruction, `Now: ${a.instruction}.`);
          if (a.live) progress({ step: a.step, fraction: a.fraction, message: a.message, live: a.live, still: run.motion?.still });
        }
      } else if (active && Date.now() - activeAt > 3000) {
        // No event said the step ended (a reconnection, say): the status is the truth.
        active = null;
      }
      if (!active) motionStill = run.motion ? run.motion.still : motionStill;
    }
    renderNav();
    refreshButtons();
    if (!active) nowStill.set(motionStill);
  }

  // Between steps the stillness indicator follows calibration.status (motion), polled gently.
  const stopPoll = pollRunStillness(ctx, {
    isIdle: () => !disposed && !active,
    runId: () => runId,
    onStill: (still) => {
      motionStill = still;
      nowStill.set(still);
    },
  });

  select(selected);
  renderNav();
  refreshButtons();

  return {
    update(s, keys) {
      devicesRef = s.devices;
      if (keys.has('runs') || keys.has('devices')) syncRun();
    },
    onRunEvent,
    unmount() {
      disposed = true;
      stopPoll();
    },
  };
}
