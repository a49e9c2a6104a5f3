#include "daemon/server/server_state.hpp"

#include <fmt/format.h>

namespace shimmercal::server {
namespace {

// One help text per metric, shared by its labelled counters.
constexpr const char* kRejectedHelp =
    "connections refused (503) at a connection limit with no idle connection to close, by limit";
constexpr const char* kEvictedHelp = "idle connections closed to admit a new one at a connection limit, by limit";
constexpr const char* kRefusedHelp = "requests refused before dispatch, by reason";
constexpr const char* kWsSentHelp = "WebSocket messages written, by class";

}  // namespace

ServerMetrics::ServerMetrics(MetricsRegistry& m)
    : registry(m),
      connections_total(m.counter("shimmercal_connections_total", "TCP connections accepted")),
      refused_connection_total(m.counter("shimmercal_connections_rejected_total", kRejectedHelp, {{"limit", "total"}})),
      refused_connection_per_client(
          m.counter("shimmercal_connections_rejected_total", kRejectedHelp, {{"limit", "per_client"}})),
      evicted_for_total(m.counter("shimmercal_connections_evicted_total", kEvictedHelp, {{"limit", "total"}})),
      evicted_for_per_client(
          m.counter("shimmercal_connections_evicted_total", kEvictedHelp, {{"limit", "per_client"}})),
      refused_host(m.counter("shimmercal_requests_refused_total", kRefusedHelp, {{"reason", "host"}})),
      refused_origin(m.counter("shimmercal_requests_refused_total", kRefusedHelp, {{"reason", "origin"}})),
      refused_token(m.counter("shimmercal_requests_refused_total", kRefusedHelp, {{"reason", "token"}})),
      refused_too_large(m.counter("shimmercal_requests_refused_total", kRefusedHelp, {{"reason", "size"}})),
      ws_sent_control(m.counter("shimmercal_ws_messages_sent_total", kWsSentHelp, {{"class", "control"}})),
      ws_sent_live(m.counter("shimmercal_ws_messages_sent_total", kWsSentHelp, {{"class", "live"}})),
      ws_live_coalesced(m.counter("shimmercal_ws_live_coalesced_total",
                                  "live-data batches replaced by a newer one before a slow client read them")),
      ws_gathered_writes(m.counter("shimmercal_ws_gathered_writes_total",
                                   "socket writes that carried several queued WebSocket messages at once")),
      ws_slow_closes(m.counter("shimmercal_ws_slow_client_closes_total",
                               "WebSocket clients closed (1008) because responses and events piled up")),
      ws_auth_closes(m.counter("shimmercal_ws_auth_closes_total",
                               "WebSocket clients closed (1008) for not authenticating")),
      rate_limited(m.counter("shimmercal_rate_limited_total", "calls refused with rateLimited")) {}

Counter& ServerMetrics::http_request(std::string_view route, unsigned status) {
  return registry.counter("shimmercal_http_requests_total", "HTTP requests answered, by route and status",
                          {{"route", std::string(route)}, {"status", std::to_string(status)}});
}

ServerState::ServerState(ServerOptions o, const api::Dispatcher& d, NotificationHub& h, MetricsRegistry& m,
                         StaticFiles f, std::string openrpc)
    : options(std::move(o)),
      dispatcher(d),
      hub(h),
      metrics(m),
      files(std::move(f)),
      openrpc_json(std::move(openrpc)),
      log(spdlog::default_logger()->clone("server")),
      connections_(ConnectionTable::Limits{options.max_connections, options.max_connections_per_client}) {}

bool ServerState::admit(uint64_t id, const Peer& peer) {
  ConnectionTable::Admission a;
  {
    std::lock_guard lock(mutex_);
    a = connections_.admit(id, peer.address, ConnectionTable::Clock::now());
  }
  const bool per_client = a.limit == ConnectionTable::Limit::PerClient;
  if (!a.admitted) {
    (per_client ? metrics.refused_connection_per_client : metrics.refused_connection_total).inc();
    if (per_client) {
      log->warn("refusing a connection from {}: {} connections from {} are open and none is idle "
                "(max_connections_per_client)",
                peer.text, options.max_connections_per_client, peer.address);
    } else {
      log->warn("refusing a connection from {}: {} connections are open and none is idle (max_connections)", peer.text,
                options.max_connections);
    }
    return false;
  }
  if (a.limit != ConnectionTable::Limit::None) {
    (per_client ? metrics.evicted_for_per_client : metrics.evicted_for_total).inc();
    log->debug("closing an idle connection{} (idle {} ms) to admit {} ({})",
               a.evicted_client.empty() ? std::string() : " of " + a.evicted_client,
               std::chrono::duration_cast<std::chrono::milliseconds>(a.evicted_idle).count(), peer.text,
               per_client ? "max_connections_per_client" : "max_connections");
    if (a.evicted) a.evicted->force_close();
  }
  return true;
}

void ServerState::attach_session(uint64_t id, std::weak_ptr<SessionControl> s) {
  std::lock_guard lock(mutex_);
  connections_.attach(id, std::move(s));
}

void ServerState::add_websocket_session(uint64_t id, const Peer& peer, std::weak_ptr<SessionControl> s) {
  std::lock_guard lock(mutex_);
  connections_.add_busy(id, peer.address, std::move(s));
}

bool ServerState::connection_idle(uint64_t id) {
  std::lock_guard lock(mutex_);
  return connections_.set_idle(id, ConnectionTable::Clock::now());
}

bool ServerState::connection_busy(uint64_t id) {
  std::lock_guard lock(mutex_);
  return connections_.set_busy(id);
}

void ServerState::remove_session(uint64_t id) {
  std::function<void()> done;
  {
    std::lock_guard lock(mutex_);
    connections_.remove(id);
    // After stop, sessions die with the io_context; nothing may be posted to it then.
    if (connections_.empty() && on_empty_ && !stopped) done = std::exchange(on_empty_, nullptr);
  }
  if (done) done();
}

std::vector<std::shared_ptr<SessionControl>> ServerState::sessions() const {
  std::lock_guard lock(mutex_);
  return connections_.sessions();
}

void ServerState::when_empty(std::function<void()> done) {
  {
    std::lock_guard lock(mutex_);
    if (!connections_.empty()) {
      on_empty_ = std::move(done);
      return;
    }
  }
  done();
}

Error ServerState::rate_limit_error(int retry_after_s) const {
  return make_error("rateLimited",
                    fmt::format("too many requests: this connection may make {} calls a second (bursts of {})",
                                options.rate_limit_per_s, options.rate_limit_burst),
                    fmt::format("slow down: retry after {} s (over HTTP the Retry-After header says the same)",
                                retry_after_s));
}

Error ServerState::shutting_down_error() const {
  return make_error("shuttingDown", "the daemon is shutting down and takes no new requests",
                    fmt::format("reconnect once it is back (retry after {} s)", kDrainRetryAfterS));
}

}  // namespace shimmercal::server
