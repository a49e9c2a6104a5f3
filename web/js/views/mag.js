// The magnetometer procedure (mounted by sensor.js, whose header has the contract): the
// rotation through every orientation (rotate-xyz) with a live 3D view of the readings on the
// sphere, the covered and missing regions marked, an arrow towards the nearest missing region
// (and the daemon's words for what is missing), the coverage, field-length spread and fit
// figures live; then the optional static poses of the best method.
//
// - The coverage marks come from stepProgress.live.coverage_bins, the readings per region of
//   the daemon's equal-area grid. The grid here follows core/calibration/coverage.{hpp,cpp}
//   (SphereCoverage::bin_of): 10 bands of equal height in z times 10 sectors of longitude
//   atan2(y, x) + pi, bin = band * 10 + sector, over the field direction in the case frame
//   (core/calibration/field_sphere: the datasheet gains and alignment, centre and radius fitted).
// - The points are the raw magnetometer counts from streams.js (decimated to about 50 Hz),
//   put in the same case frame with the chip's datasheet parameters (params.get source
//   defaults) and turned into directions by a running least-squares sphere fit, the model of
//   the daemon's live fit (so they fall in the daemon's regions): preallocated buffers and a
//   draw range; when the fit moves, the directions are computed again in place.
// - The 3D view needs WebGL (three.js); without it the view says so, and the 2D map of the same
//   grid (an SVG, also there for screen readers and keyboards) shows the coverage and the target.
import * as THREE from '../../vendor/three/three.module.js';
import { h, replace, text } from '../dom.js';
import { num } from '../format.js';
import { Outcome, runAction, figure } from '../components.js';
import * as streams from '../streams.js';
import { stillIndicator, progressLine, stepSummary, stepError, FIGURE_LABEL, pollRunStillness, stepOutcomeEvent } from './gyro.js';

// SphereCoverage (core/calibration/coverage.hpp).
const BANDS = 10;
const SECTORS = 10;
const BINS = BANDS * SECTORS;
// Targets of docs/calibrating.md ("Magnetometer"); the API reports the coverage target only
// through the step's fraction (coverage / target), which is used when known.
const COVERAGE_TARGET_PCT = 70;
const POLE_GAP_TARGET_DEG = 12;
const POLES = ['+x', '−x', '+y', '−y', '+z', '−z'];
const POLE_DIR = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];

const STREAM_RATE_HZ = 50;
const CAPACITY = 9000; // readings kept for the view: three minutes at 50 Hz

const STEPS = {
  'rotate-xyz': {
    title: 'Rotation through every orientation',
    words: 'Stay a metre or more from metal, magnets and power cables. Press Begin rotation, then turn the device slowly through every orientation: on each side, upside down, pointing up and down. The sphere fills as you go; the arrow and the list below name what is still missing. The step ends by itself once the sphere is covered (at least 10 s), or press End rotation.',
  },
  pose: {
    title: 'Extra poses',
    words: 'Best method, after the rotation: hold the device still in a few different attitudes (resting against a book, a box corner, ...). Press Begin pose for each: it waits until the device is still and captures 2 s. Eight poses bring the heading error below 0.1°.',
  },
};

// The rotation's summary figures: the closest approach to each axis direction, by name.
const MAG_LABELS = { ...FIGURE_LABEL };
for (const p of ['+x', '-x', '+y', '-y', '+z', '-z']) MAG_LABELS[`pole_gap_${p}_deg`] = `Closest to ${p.replace('-', '−')}`;

export function binOf(u) {
  const band = Math.min(BANDS - 1, Math.max(0, Math.floor((u[2] + 1) * 0.5 * BANDS)));
  const lon = Math.atan2(u[1], u[0]) + Math.PI;
  const sector = Math.min(SECTORS - 1, Math.max(0, Math.floor(lon / (2 * Math.PI) * SECTORS)));
  return band * SECTORS + sector;
}

function binCentre(b) {
  const band = Math.floor(b / SECTORS), sector = b % SECTORS;
  const z = -1 + (band + 0.5) * 2 / BANDS;
  const lon = -Math.PI + (sector + 0.5) * 2 * Math.PI / SECTORS;
  const r = Math.sqrt(1 - z * z);
  return [r * Math.cos(lon), r * Math.sin(lon), z];
}

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const angleDeg = (a, b) => Math.acos(Math.max(-1, Math.min(1, dot(a, b)))) * 180 / Math.PI;

// The missing regions in words belong to the axis directions whose closest approach is
// beyond the target (core/procedure/sphere_step.cpp, missing()): the k largest gaps, listed in
// pole order +x -x +y -y +z -z.
function missingPoles(live) {
  const words = live?.missing_regions || [];
  const gaps = live?.pole_gap_deg;
  if (!words.length || !Array.isArray(gaps) || gaps.length !== 6) return [];
  const poles = [0, 1, 2, 3, 4, 5].sort((a, b) => gaps[b] - gaps[a]).slice(0, words.length).sort((a, b) => a - b);
  return poles.map((p, i) => ({ pole: p, words: words[i], dir: POLE_DIR[p], gap: gaps[p] }));
}

// Level of a grid region by its readings: 0 missing, 1 a single reading, 2 covered, 3 dense.
const level = (n) => (n <= 0 ? 0 : n === 1 ? 1 : n < 10 ? 2 : 3);
const LEVEL_WORD = ['missing', 'one reading', 'covered', 'well covered'];
const LEVEL_COLOUR = [0xf4c4b6, 0xf6dd8c, 0x9ed3ad, 0x3f9a5f];

// ---- A running sphere fit: |p|^2 = 2 c.p + d, least squares over every reading (O(1) each).

class SphereFit {
  constructor() {
    this.S = new Float64Array(16);
    this.t = new Float64Array(4);
    this.min = new Float64Array(3);
    this.max = new Float64Array(3);
    this.A = new Float64Array(20);
    this.row = new Float64Array(4);
    this.reset();
  }
  reset() {
    this.S.fill(0);
    this.t.fill(0);
    this.n = 0;
    this.min.fill(Infinity);
    this.max.fill(-Infinity);
    this.centre = [0, 0, 0];
    this.radius = 0;
    this.fitted = false;
    this.sumNorm = 0;
  }
  add(x, y, z) {
    const row = this.row;
    row[0] = x;
    row[1] = y;
    row[2] = z;
    row[3] = 1;
    const w = x * x + y * y + z * z;
    for (let i = 0; i < 4; i++) {
      this.t[i] += row[i] * w;
      for (let j = 0; j < 4; j++) this.S[i * 4 + j] += row[i] * row[j];
    }
    this.n++;
    this.sumNorm += Math.sqrt(w);
    if (x < this.min[0]) this.min[0] = x;
    if (y < this.min[1]) this.min[1] = y;
    if (z < this.min[2]) this.min[2] = z;
    if (x > this.max[0]) this.max[0] = x;
    if (y > this.max[1]) this.max[1] = y;
    if (z > this.max[2]) this.max[2] = z;
  }
  // Solves the 4x4 normal equations (Gauss-Jordan, partial pivoting) into centre and radius;
  // before the readings span a sphere, the datasheet offset (zero) and the mean length.
  solve() {
    this.fitted = false;
    const meanNorm = this.n ? this.sumNorm / this.n : 0;
    this.centre = [0, 0, 0];
    this.radius = meanNorm || 1;
    if (this.n < 50) return;
    const A = this.A;
    for (let i = 0; i < 4; i++) {
      for (let j = 0; j < 4; j++) A[i * 5 + j] = this.S[i * 4 + j];
      A[i * 5 + 4] = this.t[i];
    }
    for (let c = 0; c < 4; c++) {
      let p = c;
      for (let r = c + 1; r < 4; r++) if (Math.abs(A[r * 5 + c]) > Math.abs(A[p * 5 + c])) p = r;
      if (Math.abs(A[p * 5 + c]) < 1e-12 * (Math.abs(A[0]) + 1e-300)) return;
      if (p !== c) for (let k = 0; k < 5; k++) [A[c * 5 + k], A[p * 5 + k]] = [A[p * 5 + k], A[c * 5 + k]];
      for (let r = 0; r < 4; r++) {
        if (r === c) continue;
        const f = A[r * 5 + c] / A[c * 5 + c];
        if (f !== 0) for (let k = c; k < 5; k++) A[r * 5 + k] -= f * A[c * 5 + k];
      }
    }
    const beta = [0, 1, 2, 3].map((i) => A[i * 5 + 4] / A[i * 5 + i]);
    const c = [beta[0] / 2, beta[1] / 2, beta[2] / 2];
    const r2 = beta[3] + dot(c, c);
    if (!(r2 > 0) || !beta.every(Number.isFinite)) return;
    const r = Math.sqrt(r2);
    // Trusted once the readings reach across a good part of the sphere on two axes at least.
    const spans = [0, 1, 2].map((i) => (this.max[i] - this.min[i]) / r).sort((a, b) => b - a);
    if (spans[1] < 0.7 || r > 20 * (meanNorm + 1e-9)) return;
    this.centre = c;
    this.radius = r;
    this.fitted = true;
  }
  direction(x, y, z, out) {
    const dx = x - this.centre[0], dy = y - this.centre[1], dz = z - this.centre[2];
    const n = Math.hypot(dx, dy, dz) || 1;
    out[0] = dx / n;
    out[1] = dy / n;
    out[2] = dz / n;
    return out;
  }
}

// ---- The 3D view

function webgl2Context(canvas) {
  try {
    return canvas.getContext('webgl2', { antialias: true, alpha: false, preserveDrawingBuffer: true }) || null;
  } catch {
    return null;
  }
}

function labelSprite(label, colour) {
  const c = document.createElement('canvas');
  c.width = 64;
  c.height = 32;
  const g = c.getContext('2d');
  g.font = 'bold 22px system-ui, sans-serif';
  g.textAlign = 'center';
  g.textBaseline = 'middle';
  g.lineWidth = 4;
  g.strokeStyle = '#ffffff';
  g.strokeText(label, 32, 16);
  g.fillStyle = colour;
  g.fillText(label, 32, 16);
  const tex = new THREE.CanvasTexture(c);
  tex.colorSpace = THREE.SRGBColorSpace;
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: tex, transparent: true }));
  sprite.scale.set(0.34, 0.17, 1);
  return sprite;
}

const ARC_POINTS = 40;

class SphereView {
  constructor(container, { onChange } = {}) {
    this.container = container;
    this.onChange = onChange;
    this.azimuth = 35 * Math.PI / 180;
    this.elevation = 22 * Math.PI / 180;
    this.dirty = true;
    this.ok = false;
    this.canvas = h('canvas', { class: 'sphere-canvas', 'aria-hidden': 'true' });
    const gl = webgl2Context(this.canvas);
    if (!gl) return;
    try {
      this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, context: gl, antialias: true });
    } catch {
      return;
    }
    this.ok = true;
    container.append(this.canvas);
    this.renderer.setClearColor(0xf8fafc, 1);
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(34, 2, 0.1, 50);
    this.camera.up.set(0, 0, 1);

    // The coverage grid: each region a patch of its own vertices, coloured by its readings.
    const LON_STEPS = 4, Z_STEPS = 3;
    const perBin = LON_STEPS * Z_STEPS * 6;
    this.vertsPerBin = perBin;
    const pos = new Float32Array(BINS * perBin * 3);
    this.gridColour = new Float32Array(BINS * perBin * 3);
    const R = 0.96;
    const at = (z, lon) => {
      const r = Math.sqrt(Math.max(0, 1 - z * z));
      return [R * r * Math.cos(lon), R * r * Math.sin(lon), R * z];
    };
    let k = 0;
    for (let b = 0; b < BINS; b++) {
      const band = Math.floor(b / SECTORS), sector = b % SECTORS;
      const z0 = -1 + band * 2 / BANDS, z1 = z0 + 2 / BANDS;
      const l0 = -Math.PI + sector * 2 * Math.PI / SECTORS, l1 = l0 + 2 * Math.PI / SECTORS;
      for (let i = 0; i < LON_STEPS; i++) {
        for (let j = 0; j < Z_STEPS; j++) {
          const la = l0 + (l1 - l0) * i / LON_STEPS, lb = l0 + (l1 - l0) * (i + 1) / LON_STEPS;
          const za = z0 + (z1 - z0) * j / Z_STEPS, zb = z0 + (z1 - z0) * (j + 1) / Z_STEPS;
          for (const [z, l] of [[za, la], [za, lb], [zb, lb], [za, la], [zb, lb], [zb, la]]) {
            pos.set(at(z, l), k);
            k += 3;
          }
        }
      }
    }
    const grid = new THREE.BufferGeometry();
    grid.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    this.gridColourAttr = new THREE.BufferAttribute(this.gridColour, 3);
    grid.setAttribute('color', this.gridColourAttr);
    this.gridMesh = new THREE.Mesh(grid, new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.FrontSide }));
    this.scene.add(this.gridMesh);
    this.setBins(null);

    // The grid's lines: band boundaries (circles of equal z) and sector boundaries (meridians).
    const lines = [];
    const RL = 0.965;
    for (let band = 1; band < BANDS; band++) {
      const z = -1 + band * 2 / BANDS, r = Math.sqrt(1 - z * z);
      for (let i = 0; i < 64; i++) {
        const a = i / 64 * 2 * Math.PI, b = (i + 1) / 64 * 2 * Math.PI;
        lines.push(RL * r * Math.cos(a), RL * r * Math.sin(a), RL * z, RL * r * Math.cos(b), RL * r * Math.sin(b), RL * z);
      }
    }
    for (let s = 0; s < SECTORS; s++) {
      const l = -Math.PI + s * 2 * Math.PI / SECTORS;
      for (let i = 0; i < 32; i++) {
        const za = -1 + i * 2 / 32, zb = -1 + (i + 1) * 2 / 32;
        const ra = Math.sqrt(1 - za * za), rb = Math.sqrt(1 - zb * zb);
        lines.push(RL * ra * Math.cos(l), RL * ra * Math.sin(l), RL * za, RL * rb * Math.cos(l), RL * rb * Math.sin(l), RL * zb);
      }
    }
    const lineGeom = new THREE.BufferGeometry();
    lineGeom.setAttribute('position', new THREE.Float32BufferAttribute(lines, 3));
    this.scene.add(new THREE.LineSegments(lineGeom, new THREE.LineBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.85 })));

    // The case axes with their labels.
    const axisColour = [0xc0392b, 0x1e8449, 0x1f5fa8];
    for (let a = 0; a < 3; a++) {
      const e = [0, 0, 0];
      e[a] = 1.25;
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute([0, 0, 0, ...e], 3));
      this.scene.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color: axisColour[a] })));
      const css = `#${axisColour[a].toString(16).padStart(6, '0')}`;
      const plus = labelSprite(`+${'xyz'[a]}`, css);
      plus.position.set(...e.map((v) => v * 1.12));
      // (−axis labels sit as far out on the other side.)
      const minus = labelSprite(`−${'xyz'[a]}`, css);
      minus.position.set(...e.map((v) => -v * 1.12));
      this.scene.add(plus, minus);
    }

    // The readings as field directions on the unit sphere (above the grid, whatever the
    // field-length spread): a preallocated buffer drawn up to its count.
    this.positions = new Float32Array(CAPACITY * 3);
    this.pointsGeom = new THREE.BufferGeometry();
    this.pointsAttr = new THREE.BufferAttribute(this.positions, 3);
    this.pointsAttr.setUsage(THREE.DynamicDrawUsage);
    this.pointsGeom.setAttribute('position', this.pointsAttr);
    this.pointsGeom.setDrawRange(0, 0);
    this.points = new THREE.Points(this.pointsGeom, new THREE.PointsMaterial({ color: 0x0d2340, size: 4, sizeAttenuation: false }));
    this.points.frustumCulled = false;
    this.scene.add(this.points);

    // Where the field points now, and the arrow from there to the target region.
    this.current = new THREE.Mesh(new THREE.SphereGeometry(0.05, 16, 12), new THREE.MeshBasicMaterial({ color: 0xe67e00 }));
    this.current.visible = false;
    this.scene.add(this.current);
    this.arcPositions = new Float32Array(ARC_POINTS * 3);
    const arcGeom = new THREE.BufferGeometry();
    this.arcAttr = new THREE.BufferAttribute(this.arcPositions, 3);
    arcGeom.setAttribute('position', this.arcAttr);
    this.arc = new THREE.Line(arcGeom, new THREE.LineBasicMaterial({ color: 0xb0006a, linewidth: 2 }));
    this.arc.frustumCulled = false;
    this.arc.visible = false;
    // WebGL draws lines one pixel wide: the same points as dots make the arc visible.
    this.arcDots = new THREE.Points(arcGeom, new THREE.PointsMaterial({ color: 0xb0006a, size: 5, sizeAttenuation: false }));
    this.arcDots.frustumCulled = false;
    this.arcDots.visible = false;
    this.head = new THREE.Mesh(new THREE.ConeGeometry(0.06, 0.16, 16), new THREE.MeshBasicMaterial({ color: 0xb0006a }));
    this.head.visible = false;
    this.ring = new THREE.Mesh(new THREE.RingGeometry(0.09, 0.13, 32), new THREE.MeshBasicMaterial({ color: 0xb0006a, side: THREE.DoubleSide }));
    this.ring.visible = false;
    this.scene.add(this.arc, this.arcDots, this.head, this.ring);

    this.tmpA = new THREE.Vector3();
    this.tmpB = new THREE.Vector3();
    this.tmpC = new THREE.Vector3();
    this.yAxis = new THREE.Vector3(0, 1, 0);
    this.zAxis = new THREE.Vector3(0, 0, 1);

    this.canvas.addEventListener('webglcontextlost', (ev) => {
      ev.preventDefault();
      this.ok = false;
      this.onChange?.('lost');
    });
    this.resize = new ResizeObserver(() => this.fit());
    this.resize.observe(container);
    this.fit();
  }

  fit() {
    if (!this.ok) return;
    const w = Math.max(200, Math.floor(this.container.clientWidth));
    const hgt = Math.max(220, Math.floor(this.canvas.clientHeight || 360));
    if (w === this.w && hgt === this.h) return;
    this.w = w;
    this.h = hgt;
    this.renderer.setSize(w, hgt, false);
    this.camera.aspect = w / hgt;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  setBins(bins) {
    if (!this.ok) return;
    const colour = new THREE.Color();
    for (let b = 0; b < BINS; b++) {
      colour.setHex(LEVEL_COLOUR[level(bins ? bins[b] || 0 : 0)]);
      if (!bins) colour.setHex(0xe4e8ee);
      for (let v = 0; v < this.vertsPerBin; v++) {
        const i = (b * this.vertsPerBin + v) * 3;
        this.gridColour[i] = colour.r;
        this.gridColour[i + 1] = colour.g;
        this.gridColour[i + 2] = colour.b;
      }
    }
    this.gridColourAttr.needsUpdate = true;
    this.dirty = true;
  }

  // The readings changed: their count, and the range of `positions` to upload (all when the
  // fit moved every point).
  setPoints(count, uploadFrom, uploadCount) {
    if (!this.ok) return;
    this.pointsGeom.setDrawRange(0, count);
    if (uploadCount > 0) {
      this.pointsAttr.clearUpdateRanges();
      this.pointsAttr.addUpdateRange(uploadFrom * 3, uploadCount * 3);
      this.pointsAttr.needsUpdate = true;
    }
    this.dirty = true;
  }

  setCurrent(u) {
    if (!this.ok) return;
    this.current.visible = Boolean(u);
    if (u) this.current.position.set(u[0] * 1.02, u[1] * 1.02, u[2] * 1.02);
    this.dirty = true;
  }

  // The arrow along the great circle from `from` (may be null) to `to` (null: none).
  setArrow(from, to) {
    if (!this.ok) return;
    this.ring.visible = Boolean(to);
    if (!to) {
      this.arc.visible = false;
      this.arcDots.visible = false;
      this.head.visible = false;
      this.dirty = true;
      return;
    }
    this.tmpA.set(...to);
    this.ring.position.copy(this.tmpA).multiplyScalar(1.012);
    this.ring.quaternion.setFromUnitVectors(this.zAxis, this.tmpA);
    const angle = from ? Math.acos(Math.max(-1, Math.min(1, dot(from, to)))) : 0;
    if (!from || angle < 6 * Math.PI / 180 || angle > Math.PI - 1e-3) {
      this.arc.visible = false;
      this.arcDots.visible = false;
      this.head.visible = false;
      this.dirty = true;
      return;
    }
    const R = 1.07;
    const sin = Math.sin(angle);
    for (let i = 0; i < ARC_POINTS; i++) {
      // Slerp, stopping short of the target by the arrow head.
      const t = (i / (ARC_POINTS - 1)) * Math.max(0, 1 - 0.1 / angle);
      const a = Math.sin((1 - t) * angle) / sin, b = Math.sin(t * angle) / sin;
      for (let c = 0; c < 3; c++) this.arcPositions[i * 3 + c] = R * (a * from[c] + b * to[c]);
    }
    this.arcAttr.needsUpdate = true;
    this.arc.visible = true;
    this.arcDots.visible = true;
    const n = ARC_POINTS - 1;
    this.tmpB.set(this.arcPositions[n * 3], this.arcPositions[n * 3 + 1], this.arcPositions[n * 3 + 2]);
    this.tmpA.set(to[0] * R, to[1] * R, to[2] * R);
    const dir = this.tmpC.copy(this.tmpA).sub(this.tmpB).normalize();
    this.head.position.copy(this.tmpB).add(this.tmpA).multiplyScalar(0.5);
    this.head.quaternion.setFromUnitVectors(this.yAxis, dir);
    this.head.visible = true;
    this.dirty = true;
  }

  turn(dAzimuth, dElevation) {
    this.azimuth += dAzimuth;
    this.elevation = Math.max(-1.45, Math.min(1.45, this.elevation + dElevation));
    this.dirty = true;
  }

  look(azimuth, elevation) {
    this.azimuth = azimuth;
    this.elevation = Math.max(-1.45, Math.min(1.45, elevation));
    this.dirty = true;
  }

  render() {
    if (!this.ok || !this.dirty) return;
    this.dirty = false;
    const d = 4.4;
    const ce = Math.cos(this.elevation);
    this.camera.position.set(d * ce * Math.cos(this.azimuth), d * ce * Math.sin(this.azimuth), d * Math.sin(this.elevation));
    this.camera.lookAt(0, 0, 0);
    this.renderer.render(this.scene, this.camera);
  }

  dispose() {
    this.resize?.disconnect();
    if (!this.renderer) return;
    this.scene.traverse((o) => {
      o.geometry?.dispose();
      if (o.material) {
        o.material.map?.dispose();
        o.material.dispose();
      }
    });
    this.renderer.dispose();
  }
}

// ---- The 2D map of the grid (equal-area: longitude across, z up), always shown.

function coverageMap(id) {
  const W = 360, H = 180, cw = W / SECTORS, ch = H / BANDS;
  const svg = (tag, attrs = {}, ...children) => h(`svg:${tag}`, attrs, ...children);
  const cells = [];
  const hatchId = `hatch-${id}`;
  const group = svg('g', {});
  for (let b = 0; b < BINS; b++) {
    const band = Math.floor(b / SECTORS), sector = b % SECTORS;
    const cell = svg('rect', { class: 'bin', 'data-level': 'none', x: sector * cw, y: H - (band + 1) * ch, width: cw, height: ch });
    cells.push(cell);
    group.append(cell);
  }
  const xOf = (lon) => (lon + Math.PI) / (2 * Math.PI) * W;
  const yOf = (z) => (1 - z) / 2 * H;
  const poleMarks = POLES.map((name, p) => {
    const d = POLE_DIR[p];
    const lon = p === 1 ? Math.PI : Math.atan2(d[1], d[0]);
    const x = p === 4 || p === 5 ? W / 2 : xOf(lon);
    const y = yOf(d[2]);
    const mark = svg('g', { class: 'pole-mark', 'data-pole': name },
      svg('circle', { cx: Math.min(W - 4, Math.max(4, x)), cy: Math.min(H - 4, Math.max(4, y)), r: 4 }),
      svg('text', { x: Math.min(W - 14, Math.max(14, x)), y: p === 4 ? 14 : p === 5 ? H - 8 : y - 8, 'text-anchor': 'middle' }, name));
    return mark;
  });
  // -x sits on both edges of the map (longitude ±180°).
  const minusXLeft = svg('g', { class: 'pole-mark', 'data-pole': '−x' }, svg('circle', { cx: 4, cy: H / 2, r: 4 }), svg('text', { x: 14, y: H / 2 - 8, 'text-anchor': 'middle' }, '−x'));
  const target = svg('circle', { class: 'map-target', cx: -20, cy: -20, r: 9 });
  const current = svg('circle', { class: 'map-current', cx: -20, cy: -20, r: 5 });
  const el = svg('svg', { class: 'coverage-map', viewBox: `-6 -6 ${W + 12} ${H + 12}`, role: 'img', 'aria-label': 'Map of the sphere of field directions: no readings yet.' },
    svg('defs', {}, svg('pattern', { id: hatchId, width: 6, height: 6, patternUnits: 'userSpaceOnUse', patternTransform: 'rotate(45)' },
      svg('rect', { class: 'hatch-bg', width: 6, height: 6 }), svg('line', { class: 'hatch-line', x1: 0, y1: 0, x2: 0, y2: 6 }))),
    group,
    svg('rect', { class: 'map-frame', x: 0, y: 0, width: W, height: H }),
    svg('line', { class: 'map-equator', x1: 0, y1: H / 2, x2: W, y2: H / 2 }),
    poleMarks, minusXLeft, target, current);
  return {
    el,
    setBins(bins) {
      for (let b = 0; b < BINS; b++) {
        const lv = bins ? String(level(bins[b] || 0)) : 'none';
        const cell = cells[b];
        if (cell.dataset.level !== lv) {
          cell.dataset.level = lv;
          if (lv === '0') cell.setAttribute('fill', `url(#${hatchId})`);
          else cell.removeAttribute('fill');
        }
      }
    },
    setPoles(missing) {
      const set = new Set(missing.map((m) => POLES[m.pole]));
      for (const m of [...poleMarks, minusXLeft]) m.classList.toggle('missing', set.has(m.dataset.pole));
    },
    place(circle, u) {
      if (!u) {
        circle.setAttribute('cx', '-20');
        circle.setAttribute('cy', '-20');
        return;
      }
      circle.setAttribute('cx', xOf(Math.atan2(u[1], u[0])).toFixed(1));
      circle.setAttribute('cy', yOf(u[2]).toFixed(1));
    },
    target,
    current,
  };
}

// ---- The procedure

export function mount(root, ctx) {
  const { app, device, sensor } = ctx;
  let runId = null;
  let active = null;
  let activeAt = 0;
  let selected = 'rotate-xyz';
  let disposed = false;
  let devicesRef = null;
  let lastLive = null; // the latest live values of rotate-xyz
  let motionStill = null;
  const results = new Map(); // step -> latest summary
  const poseCount = { n: 0 };
  const failures = new Map();

  // The frame of the readings: datasheet sensitivity and alignment of the chip.
  let frame = null; // {k: [3], a: [[3]x3]} or null until known
  let frameAsked = false;
  let frameNote = '';

  const nav = h('ol', { class: 'motion-steps', 'aria-label': 'Magnetometer steps' });
  const navButtons = new Map();
  for (const [step, info] of Object.entries(STEPS)) {
    const state = h('span', { class: 'step-state' });
    const b = h('button', { type: 'button', class: 'step-button', 'data-step': step, 'aria-pressed': 'false', 'aria-controls': `panel-${sensor}-${step}` },
      h('span', { class: 'step-title' }, info.title), ' ', h('span', { class: 'step-name' }, step), state);
    b.addEventListener('click', () => select(step, true));
    navButtons.set(step, { b, state });
    nav.append(h('li', {}, b));
  }
  const nowStill = stillIndicator();
  const nowBox = h('span', { class: 'now-still' }, h('span', { class: 'figure-label' }, 'The device now: '), nowStill.el);
  const liveNote = h('p', { class: 'note' });

  // rotate-xyz
  const rot = {};
  rot.outcome = new Outcome();
  rot.begin = h('button', { type: 'button', class: 'primary', 'data-action': 'begin-step' }, 'Begin rotation');
  rot.end = h('button', { type: 'button', 'data-action': 'end-step', hidden: true }, 'End rotation');
  rot.still = stillIndicator();
  rot.progress = progressLine(`progress-${sensor}-rotate-xyz`, 'Sphere covered, of the target');
  rot.instruction = h('p', { class: 'step-now' });
  rot.result = h('div', { class: 'step-outcome', 'aria-live': 'polite' });
  rot.coverage = h('output', { class: 'coverage-pct', 'data-coverage': '' }, '–');
  rot.target = h('span', { class: 'note' }, ` of ${COVERAGE_TARGET_PCT} %`);
  rot.spread = h('output', { class: 'fit-error' }, '–');
  rot.overflow = h('p', { class: 'warn-note', hidden: true });
  rot.readings = h('output', { class: 'readings' }, '0');
  rot.poles = h('output', { class: 'poles-reached' }, '–');
  rot.missingList = h('ul', { class: 'missing-list' });
  rot.arrowWords = h('p', { class: 'arrow-words', 'data-arrow-target': '' });
  rot.poleRows = POLES.map((name) => {
    const gap = h('td', { class: 'num' }, '–');
    const ok = h('td', {}, '–');
    return { tr: h('tr', { 'data-pole': name }, h('th', { scope: 'row' }, `${name} axis`), gap, ok), gap, ok };
  });
  rot.poleTable = h('table', { class: 'pole-table' },
    h('caption', {}, `Closest approach of the field to each axis direction (target ${POLE_GAP_TARGET_DEG}° or less)`),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Direction'), h('th', { scope: 'col' }, 'Closest'), h('th', { scope: 'col' }, 'Reached'))),
    h('tbody', {}, rot.poleRows.map((r) => r.tr)));
  rot.map = coverageMap(`${sensor}-${Math.random().toString(36).slice(2, 8)}`);
  rot.mapBox = h('div', { class: 'map-box' },
    h('h4', {}, 'Map of the sphere'),
    h('p', { class: 'note' }, 'Equal-area map of the daemon’s 100 regions: longitude across (−x at the edges, +x in the middle), z up. Hatched: no reading yet.'),
    rot.map.el);
  rot.viewBox = h('div', { class: 'sphere-box' });
  rot.viewNote = h('p', { class: 'note sphere-note' });
  rot.viewport = h('div', {
    class: 'sphere-viewport', tabindex: '0', role: 'img',
    'aria-label': 'Sphere of the magnetometer readings (3D). Drag, or use the arrow keys, to turn it; Home resets the view.',
  }, rot.viewBox);
  rot.resetView = h('button', { type: 'button', 'data-action': 'reset-view' }, 'Reset view');
  rot.faceArrow = h('button', { type: 'button', 'data-action': 'face-target' }, 'Turn the view to the target');
  rot.follow = h('input', { type: 'checkbox', id: `follow-${sensor}`, checked: true });
  rot.followLabel = h('label', { class: 'check', for: `follow-${sensor}` }, rot.follow, ' Keep the arrow in view while turning');

  rot.begin.addEventListener('click', () => runAction(rot.begin, rot.outcome, async () => {
    failures.delete('rotate-xyz');
    renderResult();
    const r = await ctx.beginStep('rotate-xyz');
    markActive('rotate-xyz');
    if (r?.instruction) text(rot.instruction, `Now: ${r.instruction}.`);
    return r;
  }, { busyText: 'Beginning…' }));
  rot.end.addEventListener('click', () => runAction(rot.end, rot.outcome, async () => {
    try {
      const r = await ctx.endStep('rotate-xyz');
      if (r?.summary) completed('rotate-xyz', r.summary);
      return r;
    } catch (e) {
      if (e.errorName && !['deviceBusy', 'runNotFound', 'deviceNotFound', 'stepOutOfOrder'].includes(e.errorName)) {
        failed('rotate-xyz', { code: e.errorName, message: e.message, hint: e.hint });
        return undefined;
      }
      throw e;
    }
  }, { busyText: 'Ending…' }));

  const rotPanel = h('section', { class: 'step-panel', id: `panel-${sensor}-rotate-xyz`, 'data-step': 'rotate-xyz', 'aria-labelledby': `title-${sensor}-rotate-xyz` },
    h('h3', { id: `title-${sensor}-rotate-xyz` }, `${STEPS['rotate-xyz'].title} `, h('span', { class: 'step-name' }, '(rotate-xyz)'), h('span', { class: 'badge required' }, 'required')),
    h('p', { class: 'step-words' }, STEPS['rotate-xyz'].words), rot.instruction,
    h('div', { class: 'actions' }, rot.begin, rot.end),
    rot.still.el, rot.progress.el, rot.overflow,
    h('div', { class: 'sphere-layout' },
      h('div', { class: 'sphere-main' },
        rot.viewport, rot.viewNote,
        h('div', { class: 'actions' }, rot.resetView, rot.faceArrow, rot.followLabel),
        h('div', { class: 'sphere-legend', 'aria-hidden': 'true' },
          LEVEL_WORD.map((w, i) => h('span', { class: 'legend-item' }, h('span', { class: `swatch level-${i}` }), w)),
          h('span', { class: 'legend-item' }, h('span', { class: 'swatch current' }), 'where the field points now'),
          h('span', { class: 'legend-item' }, h('span', { class: 'swatch target' }), 'the arrow’s target'))),
      h('div', { class: 'sphere-side' },
        h('div', { class: 'figures' },
          h('div', { class: 'figure' }, h('span', { class: 'figure-label' }, 'Sphere covered'), h('span', { class: 'figure-value' }, rot.coverage, rot.target)),
          h('div', { class: 'figure' }, h('span', { class: 'figure-label' }, `Axis directions within ${POLE_GAP_TARGET_DEG}°`), h('span', { class: 'figure-value' }, rot.poles, h('span', { class: 'note' }, ' of 6'))),
          h('div', { class: 'figure' }, h('span', { class: 'figure-label' }, 'Field-length spread (fit RMS)'), h('span', { class: 'figure-value' }, rot.spread)),
          h('div', { class: 'figure' }, h('span', { class: 'figure-label' }, 'Readings shown'), h('span', { class: 'figure-value' }, rot.readings))),
        h('h4', {}, 'Still missing'),
        rot.arrowWords, rot.missingList,
        rot.mapBox, rot.poleTable)),
    rot.outcome.el, rot.result);

  // pose
  const pose = {};
  pose.outcome = new Outcome();
  pose.begin = h('button', { type: 'button', class: 'primary', 'data-action': 'begin-step' }, 'Begin pose');
  pose.still = stillIndicator();
  pose.progress = progressLine(`progress-${sensor}-pose`, 'Pose capture');
  pose.count = h('output', { class: 'pose-count', 'data-poses': '0' }, '0');
  pose.result = h('div', { class: 'step-outcome', 'aria-live': 'polite' });
  pose.begin.addEventListener('click', () => runAction(pose.begin, pose.outcome, async () => {
    failures.delete('pose');
    renderResult();
    const r = await ctx.beginStep('pose');
    markActive('pose');
    return r;
  }, { busyText: 'Beginning…' }));
  const posePanel = h('section', { class: 'step-panel', id: `panel-${sensor}-pose`, 'data-step': 'pose', 'aria-labelledby': `title-${sensor}-pose`, hidden: true },
    h('h3', { id: `title-${sensor}-pose` }, `${STEPS.pose.title} `, h('span', { class: 'step-name' }, '(pose)'), h('span', { class: 'badge optional' }, 'optional, best method')),
    h('p', { class: 'step-words' }, STEPS.pose.words),
    h('p', {}, h('span', { class: 'figure-label' }, 'Poses captured in this run: '), pose.count, h('span', { class: 'note' }, ' (eight or more for the best heading)')),
    h('div', { class: 'actions' }, pose.begin),
    pose.still.el, pose.progress.el, pose.outcome.el, pose.result);

  root.append(h('div', { class: 'motion' }, nav,
    h('div', { class: 'motion-status' }, nowBox, liveNote),
    rotPanel, posePanel));

  // ---- The 3D view, its controls and the readings

  const view = new SphereView(rot.viewBox, {
    onChange: () => {
      text(rot.viewNote, 'The 3D view stopped (the browser lost its WebGL context). The map and figures beside it go on.');
    },
  });
  if (!view.ok) {
    rot.viewport.hidden = true;
    rot.resetView.hidden = true;
    rot.faceArrow.hidden = true;
    rot.followLabel.hidden = true;
    // The map takes the 3D view's place.
    rot.viewport.after(rot.mapBox);
    rot.map.el.classList.add('large');
    text(rot.viewNote, 'This browser cannot show the 3D sphere (WebGL 2 is not available). The map of the sphere, the figures and the list of missing orientations show the same coverage.');
    rot.viewNote.classList.add('warn-note');
  }

  let drag = null;
  rot.viewport.addEventListener('pointerdown', (ev) => {
    drag = { x: ev.clientX, y: ev.clientY, id: ev.pointerId };
    rot.viewport.setPointerCapture(ev.pointerId);
  });
  rot.viewport.addEventListener('pointermove', (ev) => {
    if (!drag || drag.id !== ev.pointerId) return;
    rot.follow.checked = false;
    view.turn(-(ev.clientX - drag.x) * 0.01, (ev.clientY - drag.y) * 0.01);
    drag.x = ev.clientX;
    drag.y = ev.clientY;
    requestFrame();
  });
  const endDrag = (ev) => {
    if (drag && drag.id === ev.pointerId) drag = null;
  };
  rot.viewport.addEventListener('pointerup', endDrag);
  rot.viewport.addEventListener('pointercancel', endDrag);
  rot.viewport.addEventListener('keydown', (ev) => {
    const step = 15 * Math.PI / 180;
    const keys = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
    if (keys[ev.key]) {
      view.turn(...keys[ev.key]);
      rot.follow.checked = false;
    }
    else if (ev.key === 'Home') view.look(35 * Math.PI / 180, 22 * Math.PI / 180);
    else return;
    ev.preventDefault();
    requestFrame();
  });
  rot.resetView.addEventListener('click', () => {
    rot.follow.checked = false;
    view.look(35 * Math.PI / 180, 22 * Math.PI / 180);
    requestFrame();
  });
  rot.faceArrow.addEventListener('click', () => {
    const t = arrowTarget?.dir;
    if (!t) return;
    rot.follow.checked = false;
    view.look(Math.atan2(t[1], t[0]), Math.asin(Math.max(-1, Math.min(1, t[2]))));
    requestFrame();
  });

  const fit = new SphereFit();
  const raw = new Float32Array(CAPACITY * 3); // the readings in the case frame (unscaled)
  const shown = view.ok ? view.positions : new Float32Array(CAPACITY * 3); // their directions
  const shownFit = [0, 0, 0, 0]; // the fit the directions were computed with: centre, radius
  let count = 0; // readings in the buffer (at most CAPACITY)
  let next = 0; // where the next reading goes
  let pendingFrom = 0, pendingCount = 0; // readings not yet uploaded
  const lastReading = new Float64Array(3);
  let lastP = null; // the latest reading in the frame (lastReading once there is one)
  const current = [0, 0, 0];
  let currentDir = null;
  let sub = null;
  let subAt = 0;
  let refitAt = 0;

  function resetReadings() {
    fit.reset();
    count = 0;
    next = 0;
    pendingFrom = 0;
    pendingCount = 0;
    lastP = null;
    currentDir = null;
    view.setPoints(0, 0, 0);
    view.setCurrent(null);
    text(rot.readings, '0');
    requestFrame();
  }

  const dirTmp = [0, 0, 0];
  function directionAt(i) {
    fit.direction(raw[i * 3], raw[i * 3 + 1], raw[i * 3 + 2], dirTmp);
    shown[i * 3] = dirTmp[0];
    shown[i * 3 + 1] = dirTmp[1];
    shown[i * 3 + 2] = dirTmp[2];
  }

  function onBatch(batch, stream) {
    if (!frame) return;
    const ix = stream.channels.indexOf('magX'), iy = stream.channels.indexOf('magY'), iz = stream.channels.indexOf('magZ');
    if (ix < 0 || iy < 0 || iz < 0) return;
    const k = frame.k, a = frame.a;
    for (const row of batch.samples) {
      const sx = row[ix] / k[0], sy = row[iy] / k[1], sz = row[iz] / k[2];
      if (!Number.isFinite(sx + sy + sz)) continue;
      // case = A^T s: the alignment's rows are the sensor axes in the case frame.
      const x = a[0][0] * sx + a[1][0] * sy + a[2][0] * sz;
      const y = a[0][1] * sx + a[1][1] * sy + a[2][1] * sz;
      const z = a[0][2] * sx + a[1][2] * sy + a[2][2] * sz;
      fit.add(x, y, z);
      lastReading[0] = x;
      lastReading[1] = y;
      lastReading[2] = z;
      lastP = lastReading;
      // The points are those of the rotation (between steps only the marker moves).
      if (active !== 'rotate-xyz') continue;
      raw[next * 3] = x;
      raw[next * 3 + 1] = y;
      raw[next * 3 + 2] = z;
      directionAt(next);
      if (pendingCount === 0) pendingFrom = next;
      pendingCount++;
      next = (next + 1) % CAPACITY;
      if (next === 0) {
        // Wrapped: upload everything on the next frame.
        pendingFrom = 0;
        pendingCount = CAPACITY;
      }
      if (count < CAPACITY) count++;
    }
    requestFrame();
  }

  function openStream() {
    const d = devicesRef?.get(device);
    const streaming = d && d.state === 'streaming';
    if (sub && (!streaming || sub.stream.error)) {
      if (sub.stream.error && Date.now() - subAt < 5000) return;
      sub.close();
      sub = null;
    }
    if (!sub && streaming && frame) {
      sub = streams.open(device, 'raw', { rateHz: STREAM_RATE_HZ, onBatch });
      subAt = Date.now();
    }
  }

  async function loadFrame() {
    const d = devicesRef?.get(device);
    if (frameAsked || !d || !['connected', 'streaming'].includes(d.state)) return;
    frameAsked = true;
    try {
      const r = await app.rpc.call('params.get', { device, sensor: 'mag', source: 'defaults' });
      const p = r.sensors?.[0]?.parameters || {};
      const k = (p.sensitivity || []).map(Number);
      const a = p.alignment;
      if (k.length !== 3 || !k.every((x) => x > 0) || !Array.isArray(a) || a.length !== 3) throw new Error('no datasheet values');
      frame = { k, a };
      frameNote = '';
    } catch (e) {
      frame = { k: [1, 1, 1], a: [[1, 0, 0], [0, 1, 0], [0, 0, 1]] };
      frameNote = `The chip's datasheet values are not known (${e.message}), so the readings are drawn in the chip's own axes and may not line up with the regions.`;
    }
    if (disposed) return;
    if (frameNote) text(rot.viewNote, frameNote);
    openStream();
  }

  // ---- Live values of the step, and the target of the arrow

  let arrowTarget = null; // {dir, words, kind}
  let coverageTarget = COVERAGE_TARGET_PCT;
  function chooseTarget() {
    const live = lastLive;
    const u = currentDir;
    if (!live || active !== 'rotate-xyz' && live.final !== 'failed') return null;
    const poles = missingPoles(live);
    const nearest = (list) => list.reduce((best, t) => (!best || (u ? dot(t.dir, u) > dot(best.dir, u) : false) ? t : best), null);
    if (poles.length) {
      const t = nearest(poles);
      return { dir: t.dir, words: t.words, kind: 'pole' };
    }
    const bins = live.coverage_bins;
    if (Array.isArray(bins) && bins.length === BINS) {
      const empty = [];
      for (let b = 0; b < BINS; b++) if (!bins[b]) empty.push({ dir: binCentre(b), b });
      const target = COVERAGE_TARGET_PCT;
      if (empty.length && (live.coverage_pct ?? 100) < target) {
        const t = nearest(empty);
        return { dir: t.dir, words: 'the nearest empty region of the sphere', kind: 'region' };
      }
    }
    return null;
  }

  function showTarget() {
    const t = chooseTarget();
    arrowTarget = t;
    const away = t && currentDir ? ` (${angleDeg(t.dir, currentDir).toFixed(0)}° from where the field points now)` : '';
    const words = !lastLive ? ''
      : t ? `The arrow points to: ${t.words}${away}.`
        : active === 'rotate-xyz' ? 'Nothing missing: keep turning a little longer, or end the rotation.' : '';
    text(rot.arrowWords, words);
    rot.arrowWords.dataset.arrowTarget = t ? t.words : '';
    rot.faceArrow.disabled = !t;
    view.setArrow(currentDir, t ? t.dir : null);
    rot.map.place(rot.map.target, t ? t.dir : null);
  }

  function live(e) {
    const l = e.live || {};
    rot.still.set(e.still);
    nowStill.set(e.still);
    rot.progress.set(e.fraction, e.message);
    if (typeof l.coverage_pct === 'number') {
      // The step's fraction is coverage / target, capped at 1.
      if (e.fraction > 0.02 && e.fraction < 0.999) coverageTarget = Math.round(l.coverage_pct / e.fraction);
      const target = coverageTarget;
      text(rot.coverage, `${Math.round(l.coverage_pct)} %`);
      rot.coverage.dataset.coverage = String(l.coverage_pct);
      text(rot.target, ` of ${target} %`);
    }
    if (typeof l.fit_error_pct === 'number') text(rot.spread, `${num(l.fit_error_pct, 2)} %`);
    rot.overflow.hidden = !(l.overflow_samples > 0);
    if (l.overflow_samples > 0) text(rot.overflow, `⚠ ${l.overflow_samples} readings overflowed and were left out: the field exceeds the range; choose a larger magnetometer range and repeat.`);
    const binsKey = Array.isArray(l.coverage_bins) ? l.coverage_bins.join(',') : '';
    if (binsKey !== rot.binsKey) {
      rot.binsKey = binsKey;
      view.setBins(l.coverage_bins || null);
      rot.map.setBins(l.coverage_bins || null);
      const covered = (l.coverage_bins || []).filter((n) => n > 0).length;
      rot.map.el.setAttribute('aria-label', `Map of the sphere of field directions: ${covered} of ${BINS} regions have readings.`);
    }
    const missingKey = (l.missing_regions || []).join('|');
    if (missingKey !== rot.missingKey || !lastLive) {
      rot.missingKey = missingKey;
      replace(rot.missingList, (l.missing_regions || []).map((w) => h('li', {}, w)));
      if (typeof l.coverage_pct === 'number' && !(l.missing_regions || []).length) {
        replace(rot.missingList, h('li', { class: 'none' }, 'No axis direction is missing.'));
      }
    }
    if (Array.isArray(l.pole_gap_deg) && l.pole_gap_deg.length === 6) {
      text(rot.poles, String(l.pole_gap_deg.filter((g) => g <= POLE_GAP_TARGET_DEG).length));
      l.pole_gap_deg.forEach((g, i) => {
        const r = rot.poleRows[i];
        text(r.gap, `${g.toFixed(0)}°`);
        const ok = g <= POLE_GAP_TARGET_DEG;
        text(r.ok, ok ? '✓ yes' : '✕ not yet');
        r.tr.dataset.reached = String(ok);
      });
    }
    lastLive = l;
    rot.map.setPoles(missingPoles(l));
    showTarget();
    requestFrame();
  }

  // ---- Frames: upload new readings, refit, move the current marker, render

  let frameRequested = false;
  function requestFrame() {
    if (frameRequested || disposed) return;
    frameRequested = true;
    requestAnimationFrame(drawFrame);
  }
  function drawFrame() {
    frameRequested = false;
    if (disposed) return;
    const now = performance.now();
    if (now - refitAt > 250 && fit.n) {
      refitAt = now;
      fit.solve();
      // A fit that moved by more than 0.5 % of the radius moves every direction.
      const moved = Math.hypot(fit.centre[0] - shownFit[0], fit.centre[1] - shownFit[1], fit.centre[2] - shownFit[2]) + Math.abs(fit.radius - shownFit[3]);
      if (count && moved > 0.005 * fit.radius) {
        for (let i = 0; i < count; i++) directionAt(i);
        pendingFrom = 0;
        pendingCount = count;
      }
      shownFit[0] = fit.centre[0];
      shownFit[1] = fit.centre[1];
      shownFit[2] = fit.centre[2];
      shownFit[3] = fit.radius;
    }
    if (pendingCount) {
      if (pendingFrom + pendingCount > CAPACITY) view.setPoints(count, 0, CAPACITY);
      else view.setPoints(count, pendingFrom, pendingCount);
      pendingCount = 0;
      text(rot.readings, String(count));
    }
    if (lastP) {
      currentDir = fit.direction(lastP[0], lastP[1], lastP[2], current);
      view.setCurrent(currentDir);
      rot.map.place(rot.map.current, currentDir);
      if (arrowTarget) {
        view.setArrow(currentDir, arrowTarget.dir);
      }
    }
    // Following: the camera eases towards the middle of the arrow (or the current direction).
    if (rot.follow.checked && active === 'rotate-xyz' && view.ok && (currentDir || arrowTarget)) {
      const a = currentDir || arrowTarget.dir, b = arrowTarget ? arrowTarget.dir : a;
      const mx = a[0] + b[0], my = a[1] + b[1], mz = a[2] + b[2];
      const n = Math.hypot(mx, my, mz);
      if (n > 1e-3) {
        const az = Math.atan2(my, mx), el = Math.asin(Math.max(-1, Math.min(1, mz / n))) * 0.8;
        let dAz = az - view.azimuth;
        dAz = Math.atan2(Math.sin(dAz), Math.cos(dAz));
        const dEl = el - view.elevation;
        if (Math.abs(dAz) + Math.abs(dEl) > 0.01) view.turn(dAz * 0.12, dEl * 0.12);
      }
    }
    view.render();
  }

  // ---- Steps

  function select(step, focus = false) {
    selected = step;
    for (const [s, { b }] of navButtons) b.setAttribute('aria-pressed', String(s === step));
    rotPanel.hidden = step !== 'rotate-xyz';
    posePanel.hidden = step !== 'pose';
    if (step === 'rotate-xyz') {
      view.fit();
      view.dirty = true;
      requestFrame();
    }
    if (focus) (step === 'rotate-xyz' ? rot.begin : pose.begin).focus({ preventScroll: true });
  }

  function markActive(step) {
    if (active !== step && step === 'rotate-xyz') {
      resetReadings();
      lastLive = null;
      rot.binsKey = null;
      view.setBins(null);
      rot.map.setBins(null);
      rot.progress.clear();
      text(rot.coverage, '–');
      text(rot.spread, '–');
      text(rot.poles, '–');
      for (const r of rot.poleRows) {
        text(r.gap, '–');
        text(r.ok, '–');
        delete r.tr.dataset.reached;
      }
      rot.map.setPoles([]);
      replace(rot.missingList);
      showTarget();
    }
    if (active !== step && step === 'pose') pose.progress.clear();
    active = step;
    activeAt = Date.now();
    failures.delete(step);
    select(step);
    renderResult();
    renderNav();
  }

  function completed(step, summary) {
    results.set(step, summary);
    failures.delete(step);
    if (active === step) active = null;
    if (step === 'rotate-xyz') {
      text(rot.instruction, '');
      rot.progress.set(1, summary.message);
      if (lastLive) lastLive = { ...lastLive, final: 'completed' };
      showTarget();
      finalPoles(summary);
    } else pose.progress.set(1, summary.message);
    renderResult();
    renderNav();
  }

  function failed(step, error) {
    failures.set(step, error);
    if (active === step) active = null;
    if (step === 'rotate-xyz') {
      text(rot.instruction, '');
      text(rot.progress.message, 'The rotation was refused: why, and what to do, below.');
      if (lastLive) lastLive = { ...lastLive, final: 'failed' };
      showTarget();
    } else text(pose.progress.message, 'The pose was refused: why, and what to do, below.');
    renderResult();
    renderNav();
  }

  // After the rotation: the closest approaches of its summary (the final fit) replace the live ones.
  function finalPoles(summary) {
    const gaps = POLES.map((_, i) => summary.figures?.find((f) => f.name === `pole_gap_${['+x', '-x', '+y', '-y', '+z', '-z'][i]}_deg`)?.value);
    if (!gaps.every((g) => typeof g === 'number')) return;
    const far = [];
    gaps.forEach((g, i) => {
      const r = rot.poleRows[i];
      text(r.gap, `${g.toFixed(0)}°`);
      const ok = g <= POLE_GAP_TARGET_DEG;
      text(r.ok, ok ? '✓ yes' : '✕ no');
      r.tr.dataset.reached = String(ok);
      if (!ok) far.push(`the ${POLES[i]} axis direction (closest ${g.toFixed(0)}°)`);
    });
    text(rot.poles, String(gaps.filter((g) => g <= POLE_GAP_TARGET_DEG).length));
    const covered = summary.figures?.find((f) => f.name === 'coverage_pct')?.value;
    if (typeof covered === 'number') {
      text(rot.coverage, `${Math.round(covered)} %`);
      rot.coverage.dataset.coverage = String(covered);
    }
    const spread = summary.figures?.find((f) => f.name === 'fit_error_pct')?.value;
    if (typeof spread === 'number') text(rot.spread, `${num(spread, 2)} %`);
    rot.missingKey = null;
    replace(rot.missingList, far.length ? far.map((w) => h('li', {}, w)) : h('li', { class: 'none' }, 'No axis direction is missing.'));
    rot.map.setPoles(far.length ? gaps.map((g, pole) => ({ pole, gap: g })).filter((m) => m.gap > POLE_GAP_TARGET_DEG) : []);
  }

  function renderResult() {
    for (const [step, el] of [['rotate-xyz', rot.result], ['pose', pose.result]]) {
      const err = failures.get(step);
      const summary = results.get(step);
      const key = `${err ? `${err.code}|${err.message}` : ''}#${summary ? summary.t_end_s : ''}`;
      if (el.dataset.key === key) continue;
      el.dataset.key = key;
      replace(el,
        err ? stepError(err) : null,
        summary && !err ? stepSummary(summary, MAG_LABELS) : null,
        summary && err ? h('p', { class: 'note' }, step === 'pose' ? 'The poses captured before are kept.' : 'The earlier rotation of this run is kept.') : null);
    }
  }

  function renderNav() {
    const run = ctx.run();
    const d = devicesRef?.get(device);
    const connected = d && ['connected', 'streaming'].includes(d.state);
    const other = app.heldByOther(d);
    const can = Boolean(run) && connected && !other;
    for (const [step, { b, state }] of navButtons) {
      const done = step === 'pose' ? poseCount.n > 0 : results.has(step);
      const look = active === step ? ['●', 'in progress', 'active']
        : failures.has(step) ? ['✕', done ? 'failed, earlier capture kept' : 'failed', 'failed']
          : done ? ['✓', step === 'pose' ? `${poseCount.n} captured` : 'done', 'done']
            : step === 'rotate-xyz' ? ['○', 'to do', 'todo'] : ['○', 'optional', 'optional'];
      b.dataset.state = look[2];
      text(state, ` ${look[0]} ${look[1]}`);
    }
    rot.begin.disabled = !can || active !== null;
    rot.end.hidden = active !== 'rotate-xyz';
    rot.end.disabled = !can || active !== 'rotate-xyz';
    pose.begin.disabled = !can || active !== null;
    rot.still.el.hidden = active !== 'rotate-xyz';
    pose.still.el.hidden = active !== 'pose';
    rot.progress.el.hidden = !(active === 'rotate-xyz' || results.has('rotate-xyz') || failures.has('rotate-xyz'));
    pose.progress.el.hidden = !(active === 'pose' || poseCount.n > 0 || failures.has('pose'));
    text(pose.count, String(poseCount.n));
    pose.count.dataset.poses = String(poseCount.n);
    nowBox.hidden = !run || active !== null;
    text(liveNote, !run ? 'Start calibration above to begin the steps.'
      : !connected ? 'The device is not connected: the steps wait for it.'
        : other ? 'Another client holds this device: you can watch its steps.'
          : active ? `${STEPS[active].title} is in progress.`
            : results.has('rotate-xyz') ? 'The rotation is done: solve the run below, or add poses for the best method.' : 'Begin with the rotation.');
  }

  function reset(newRunId) {
    runId = newRunId;
    active = null;
    results.clear();
    failures.clear();
    poseCount.n = 0;
    rot.outcome.clear();
    pose.outcome.clear();
    renderResult();
  }

  const outcomeView = {
    steps: STEPS, completed, failed, app, outcome: ctx.outcome,
    activeStep: () => active,
    afterAbort: () => {
      active = null;
      renderNav();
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
        markActive(e.step);
        if (e.step === 'rotate-xyz' && e.instruction) text(rot.instruction, `Now: ${e.instruction}.`);
        app.announce(`${STEPS[e.step].title} began`);
        break;
      case 'stepProgress':
        if (!STEPS[e.step]) return;
        if (active !== e.step) markActive(e.step);
        activeAt = Date.now();
        if (e.step === 'rotate-xyz') {
          const before = rot.missingKey;
          live(e);
          if (before !== undefined && before !== rot.missingKey && (e.live?.missing_regions || []).length) {
            app.announce(`Still missing: ${e.live.missing_regions.join(', ')}`);
          }
        } else {
          pose.still.set(e.still);
          nowStill.set(e.still);
          pose.progress.set(e.fraction, e.message);
        }
        break;
      case 'stepCompleted':
        if (e.step === 'pose') poseCount.n++;
        stepOutcomeEvent(e, outcomeView);
        break;
      default:
        stepOutcomeEvent(e, outcomeView);
        break;
    }
  }

  function syncRun() {
    const run = ctx.run();
    if (!run) {
      if (runId) reset(null);
    } else {
      if (run.run !== runId) reset(run.run);
      const done = run.completed_steps || [];
      const poses = done.filter((s) => s.step === 'pose');
      poseCount.n = poses.length;
      for (const step of Object.keys(STEPS)) {
        const latest = [...done].reverse().find((s) => s.step === step);
        if (latest && results.get(step)?.t_end_s !== latest.t_end_s) results.set(step, latest);
      }
      if (run.active_step && STEPS[run.active_step.step]) {
        const a = run.active_step;
        if (active !== a.step) {
          markActive(a.step);
          if (a.step === 'rotate-xyz' && a.live) live({ step: a.step, fraction: a.fraction, message: a.message, live: a.live, still: run.motion?.still });
        }
      } else if (active && Date.now() - activeAt > 3000) {
        active = null;
      }
      if (!active && run.motion) {
        motionStill = run.motion.still;
        nowStill.set(motionStill);
      }
    }
    renderResult();
    renderNav();
  }

  const stopPoll = pollRunStillness(ctx, {
    isIdle: () => !disposed && !active,
    runId: () => runId,
    onStill: (still) => {
      motionStill = still;
      nowStill.set(still);
    },
  });

  select(selected);
  showTarget();
  renderNav();

  return {
    update(s, keys) {
      devicesRef = s.devices;
      if (keys.has('devices')) {
        const d = s.devices.get(device);
        if (!d || !['connected', 'streaming'].includes(d.state)) frameAsked = frame !== null;
        loadFrame();
        openStream();
      }
      if (keys.has('runs') || keys.has('devices')) syncRun();
    },
    onRunEvent,
    unmount() {
      disposed = true;
      stopPoll();
      sub?.close();
      view.dispose();
    },
  };
}
