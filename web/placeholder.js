// Placeholder page: one server.info call over POST /rpc, shown as it comes back. The
// dashboard (its own issue) replaces this file.
const state = document.getElementById('state');
const info = document.getElementById('info');

async function call(method, params = {}) {
  const response = await fetch('rpc', {
    method: 'POST',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ jsonrpc: '2.0', id: 1, method, params }),
  });
  if (response.status === 401) throw new Error('this daemon requires a token; the placeholder page cannot send one');
  const reply = await response.json();
  if (reply.error) {
    const hint = reply.error.data && reply.error.data.hint ? ` (${reply.error.data.hint})` : '';
    throw new Error(`${reply.error.message}${hint}`);
  }
  return reply.result;
}

call('server.info')
  .then((result) => {
    state.textContent = `shimmercald ${result.version}, up ${Math.round(result.uptime_s)} s, listening on ${result.listening.join(', ')}`;
    info.textContent = JSON.stringify(result, null, 2);
    info.hidden = false;
  })
  .catch((error) => {
    state.textContent = `server.info failed: ${error.message}`;
  });
