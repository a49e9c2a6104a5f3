// Live samples for the views that draw them (plots, the gyroscope dial, the sphere, the
// face indicator). One stream.subscribe per (device, kind, rate) however many views use it;
// batches go straight into a preallocated ring buffer per channel and to the listeners,
// never through the store. Subscriptions survive reconnection (rpc.subscribe).
import { rpc } from './app.js';

const streams = new Map(); // key -> Stream

class Ring {
  constructor(capacity) {
    this.capacity = capacity;
    this.data = new Float64Array(capacity);
    this.start = 0;
    this.length = 0;
  }
  push(x) {
    const i = (this.start + this.length) % this.capacity;
    this.data[i] = x;
    if (this.length < this.capacity) this.length++;
    else this.start = (this.start + 1) % this.capacity;
  }
  // Copies the buffer oldest first into `out` (preallocated, capacity long); returns the count.
  copyTo(out) {
    const n = this.length;
    const first = Math.min(n, this.capacity - this.start);
    out.set(this.data.subarray(this.start, this.start + first), 0);
    if (n > first) out.set(this.data.subarray(0, n - first), first);
    return n;
  }
  last() {
    return this.length ? this.data[(this.start + this.length - 1) % this.capacity] : NaN;
  }
  clear() {
    this.start = 0;
    this.length = 0;
  }
}

class Stream {
  constructor(device, kind, rateHz, windowS) {
    this.device = device;
    this.kind = kind;
    this.requestedRateHz = rateHz;
    this.windowS = windowS;
    this.users = 0;
    this.listeners = new Set();
    this.readyListeners = new Set();
    this.channels = [];
    this.units = [];
    this.rateHz = 0;
    this.time = null;
    this.rings = [];
    this.batches = 0;
    this.samples = 0;
    this.lastSeq = null;
    this.gaps = 0;
    this.error = null;
    const params = { device, kind };
    if (rateHz) params.rate_hz = rateHz;
    this.sub = rpc.subscribe('stream.subscribe', params, (r) => this.onBatch(r), {
      onReady: (reply) => this.onReady(reply),
      onError: (e) => {
        this.error = e;
        for (const fn of this.readyListeners) fn(this);
      },
    });
  }

  onReady(reply) {
    this.error = null;
    this.lastSeq = null;
    this.layout(reply.rate_hz, reply.channels.map((c) => c.name), reply.channels.map((c) => c.unit));
  }

  // (Re)allocates the buffers when the channels or the rate change: the device streams
  // only the sensors enabled now (a calibration run enables what it needs), so a batch may
  // carry other channels than the subscribe reply listed.
  layout(rateHz, names, units) {
    if (this.time && rateHz === this.rateHz && names.join(',') === this.channels.join(',')) return false;
    this.rateHz = rateHz;
    this.channels = names;
    this.units = units;
    const capacity = Math.max(16, Math.ceil(rateHz * this.windowS));
    this.time = new Ring(capacity);
    this.rings = names.map(() => new Ring(capacity));
    for (const fn of this.readyListeners) fn(this);
    return true;
  }

  onBatch(r) {
    this.layout(r.rate_hz, r.channels, r.units);
    if (this.lastSeq !== null && r.seq > this.lastSeq + 1) this.gaps += r.seq - this.lastSeq - 1;
    this.lastSeq = r.seq;
    this.batches++;
    const dt = 1 / r.rate_hz;
    const n = r.samples.length;
    for (let i = 0; i < n; i++) {
      const row = r.samples[i];
      this.time.push(r.t0 + i * dt);
      for (let c = 0; c < this.rings.length; c++) this.rings[c].push(row[c]);
    }
    this.samples += n;
    for (const fn of this.listeners) fn(r, this);
  }

  channel(name) {
    const i = this.channels.indexOf(name);
    return i >= 0 ? this.rings[i] : null;
  }
}

// Opens (or shares) a stream. onBatch(batch, stream) per stream.data; onReady(stream) after
// each subscribe reply (channels and rate known). close() when the view goes.
export function open(device, kind, { rateHz = null, windowS = 10, onBatch = null, onReady = null } = {}) {
  const key = `${device}|${kind}|${rateHz || 'full'}`;
  let s = streams.get(key);
  if (!s) {
    s = new Stream(device, kind, rateHz, windowS);
    streams.set(key, s);
  }
  s.users++;
  if (onBatch) s.listeners.add(onBatch);
  if (onReady) {
    s.readyListeners.add(onReady);
    if (s.time) queueMicrotask(() => onReady(s));
  }
  let closed = false;
  return {
    stream: s,
    close() {
      if (closed) return;
      closed = true;
      if (onBatch) s.listeners.delete(onBatch);
      if (onReady) s.readyListeners.delete(onReady);
      if (--s.users === 0) {
        s.sub.close();
        streams.delete(key);
      }
    },
  };
}
