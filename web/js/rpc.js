// The dashboard's one link to the daemon: JSON-RPC 2.0 over the WebSocket /ws.
//
// - call(method, params) returns a promise of the result; a JSON-RPC error rejects with an
//   RpcError carrying the API's stable name (error.data.code), message, hint and field.
// - subscribe(method, params, onResult) keeps a subscription (events.subscribe,
//   stream.subscribe) across reconnections: after the socket comes back it is made again and
//   notifications reach the same handler.
// - The socket reconnects by itself with exponential backoff (0.5 s doubling to 10 s, with
//   jitter) and reports its status through the 'status' event.
// - A token (when the daemon requires one) travels as the documented subprotocol pair
//   `shimmercal.v1`, `bearer.TOKEN`, never in the URL.

export class RpcError extends Error {
  constructor({ code = 0, message = 'error', data = {} } = {}) {
    super(message);
    this.code = code;
    this.name_ = (data && data.code) || 'error';
    this.hint = (data && data.hint) || '';
    this.field = (data && data.field) || '';
    this.data = data || {};
  }
  // The stable error name (deviceBusy, wrongFace, ...).
  get errorName() {
    return this.name_;
  }
}

const BACKOFF_MIN_MS = 500;
const BACKOFF_MAX_MS = 10000;

export class RpcClient extends EventTarget {
  constructor({ url, token = null, defaultTimeoutMs = 30000 } = {}) {
    super();
    this.url = url;
    this.token = token;
    this.defaultTimeoutMs = defaultTimeoutMs;
    this.ws = null;
    this.nextId = 1;
    this.pending = new Map(); // id -> {resolve, reject, timer, method}
    this.subscriptions = new Set(); // persistent subscription records
    this.bySubId = new Map(); // daemon's subscription id -> record
    this.status = { status: 'connecting', attempt: 0, retry_in_s: 0, message: '' };
    this.stopped = false;
    this.retryTimer = null;
  }

  start() {
    this.stopped = false;
    this.open();
  }

  setToken(token) {
    this.token = token || null;
    this.stopped = false;
    this.reconnectNow();
  }

  reconnectNow() {
    clearTimeout(this.retryTimer);
    this.status.attempt = 0;
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = null;
      ws.close();
      this.failPending('the connection to the daemon was reopened');
    }
    this.open();
  }

  setStatus(patch) {
    Object.assign(this.status, patch);
    this.dispatchEvent(new CustomEvent('status', { detail: { ...this.status } }));
  }

  open() {
    if (this.stopped) return;
    const protocols = this.token ? ['shimmercal.v1', `bearer.${this.token}`] : ['shimmercal.v1'];
    let ws;
    try {
      ws = new WebSocket(this.url, protocols);
    } catch (e) {
      this.scheduleRetry(String(e.message || e));
      return;
    }
    this.ws = ws;
    this.opened = false;
    this.setStatus({ status: this.status.attempt > 0 ? 'reconnecting' : 'connecting', message: '' });
    ws.onopen = () => {
      this.opened = true;
      this.onOpen();
    };
    ws.onmessage = (m) => this.onMessage(m.data);
    ws.onclose = (ev) => this.onClose(ev);
  }

  async onOpen() {
    // The first call tells whether this connection is authenticated (a daemon that requires a
    // token answers unauthorized and closes with 1008).
    let info;
    try {
      info = await this.call('server.info', {}, { timeoutMs: 10000 });
    } catch (e) {
      if (e instanceof RpcError && e.errorName === 'unauthorized') {
        this.stopped = true;
        this.setStatus({
          status: 'signin',
          message: this.token ? 'the daemon refused this token' : 'this daemon requires a token',
        });
      }
      return;
    }
    this.status.attempt = 0;
    this.setStatus({ status: 'open', retry_in_s: 0, message: '' });
    this.dispatchEvent(new CustomEvent('open', { detail: info }));
    for (const sub of this.subscriptions) this.makeSubscription(sub);
  }

  onClose(ev) {
    if (this.ws && this.ws.onclose === null) return;
    this.ws = null;
    this.bySubId.clear();
    for (const sub of this.subscriptions) sub.id = null;
    this.failPending('the connection to the daemon was lost');
    if (this.stopped) return;
    if (!this.opened && this.token) {
      // A daemon that refuses the token refuses the upgrade (401), which a page cannot see:
      // if the daemon is up, the token was the reason.
      this.tokenRefused().then((refused) => {
        if (!refused) return this.scheduleRetry('');
        this.stopped = true;
        this.setStatus({ status: 'signin', message: 'the daemon refused this token' });
      });
      return;
    }
    const why = ev.code === 1008 && ev.reason ? ev.reason : ev.code === 1001 ? 'the daemon is restarting' : '';
    this.scheduleRetry(why);
  }

  async tokenRefused() {
    try {
      const r = await fetch(this.url.replace(/^ws(s?):/, 'http$1:').replace(/\/ws$/, '/healthz'), { cache: 'no-store' });
      return r.ok;
    } catch {
      return false;
    }
  }

  scheduleRetry(message) {
    const attempt = this.status.attempt + 1;
    const base = Math.min(BACKOFF_MAX_MS, BACKOFF_MIN_MS * 2 ** (attempt - 1));
    const delay = base * (0.75 + Math.random() * 0.5);
    this.status.attempt = attempt;
    this.setStatus({ status: 'reconnecting', retry_in_s: Math.round(delay / 100) / 10, message });
    clearTimeout(this.retryTimer);
    this.retryTimer = setTimeout(() => this.open(), delay);
  }

  failPending(message) {
    for (const [id, p] of this.pending) {
      clearTimeout(p.timer);
      p.reject(new RpcError({ message, data: { code: 'connectionLost', hint: 'wait until the dashboard has reconnected, then try again' } }));
      this.pending.delete(id);
    }
  }

  onMessage(data) {
    let msg;
    try {
      msg = JSON.parse(data);
    } catch {
      console.error('the daemon sent a message that is not JSON');
      return;
    }
    for (const m of Array.isArray(msg) ? msg : [msg]) {
      if (m.id !== undefined && m.id !== null && (m.result !== undefined || m.error !== undefined)) {
        const p = this.pending.get(m.id);
        if (!p) continue;
        this.pending.delete(m.id);
        clearTimeout(p.timer);
        if (m.error) p.reject(new RpcError(m.error));
        else p.resolve(m.result);
      } else if (m.method && m.params) {
        const sub = this.bySubId.get(m.params.subscription);
        if (sub) sub.onResult(m.params.result, m.method);
      }
    }
  }

  call(method, params = {}, { timeoutMs } = {}) {
    return new Promise((resolve, reject) => {
      if (!this.ws || this.ws.readyState !== WebSocket.OPEN) {
        reject(new RpcError({
          message: 'not connected to the daemon',
          data: { code: 'connectionLost', hint: 'wait until the dashboard has reconnected, then try again' },
        }));
        return;
      }
      const id = this.nextId++;
      const ms = timeoutMs ?? this.defaultTimeoutMs;
      const timer = setTimeout(() => {
        this.pending.delete(id);
        reject(new RpcError({ message: `${method} got no reply within ${Math.round(ms / 1000)} s`, data: { code: 'callTimeout', hint: 'the daemon may be busy; try again' } }));
      }, ms);
      this.pending.set(id, { resolve, reject, timer, method });
      this.ws.send(JSON.stringify({ jsonrpc: '2.0', id, method, params }));
    });
  }

  // A subscription that survives reconnections. onResult(result, method) gets each
  // notification's result; onReady(reply) (optional) each subscribe reply.
  subscribe(method, params, onResult, { onReady, onError } = {}) {
    const sub = { method, params, onResult, onReady, onError, id: null, closed: false };
    this.subscriptions.add(sub);
    if (this.status.status === 'open') this.makeSubscription(sub);
    return {
      close: () => {
        sub.closed = true;
        this.subscriptions.delete(sub);
        if (sub.id) {
          this.bySubId.delete(sub.id);
          const unsubscribe = method === 'events.subscribe' ? 'events.unsubscribe' : 'stream.unsubscribe';
          this.call(unsubscribe, { subscription: sub.id }).catch(() => {});
        }
      },
    };
  }

  async makeSubscription(sub) {
    try {
      const reply = await this.call(sub.method, sub.params);
      if (sub.closed) {
        const unsubscribe = sub.method === 'events.subscribe' ? 'events.unsubscribe' : 'stream.unsubscribe';
        this.call(unsubscribe, { subscription: reply.subscription }).catch(() => {});
        return;
      }
      sub.id = reply.subscription;
      this.bySubId.set(sub.id, sub);
      if (sub.onReady) sub.onReady(reply);
    } catch (e) {
      if (sub.onError) sub.onError(e);
      else console.warn(`${sub.method} failed: ${e.message}`);
    }
  }
}
