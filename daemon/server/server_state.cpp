#include "daemon/server/server_state.hpp"

#include <fmt/format.h>

namespace shimmercal::server {

ServerMetrics::ServerMetrics(MetricsRegistry& m)
    : registry(m),
      connections_total(m.counter("shimmercal_connections_total", "TCP connections accepted")),
      rejected_connection_limit(m.counter("shimmercal_connections_rejected_total",
                                          "connections refused because max_connections were open")),
      refused_host(m.counter("shimmercal_requests_refused_total", "requests refused before dispatch, by reason",
                             {{"reason", "host"}})),
      refused_origin(m.counter("shimmercal_requests_refused_total", "requests refused before dispatch, by reason",
                               {{"reason", "origin"}})),
      refused_token(m.counter("shimmercal_requests_refused_total", "requests refused before dispatch, by reason",
                              {{"reason", "token"}})),
      refused_too_large(m.counter("shimmercal_requests_refused_total", "requests refused before dispatch, by reason",
                                  {{"reason", "size"}})),
      ws_sent_control(m.counter("shimmercal_ws_messages_sent_total", "WebSocket messages written, by class",
                                {{"class", "control"}})),
      ws_sent_live(m.counter("shimmercal_ws_messages_sent_total", "WebSocket messages written, by class",
                             {{"class", "live"}})),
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
      log(spdlog::default_logger()->clone("server")) {}

void ServerState::add_session(uint64_t id, std::weak_ptr<SessionControl> s) {
  std::lock_guard lock(mutex_);
  sessions_[id] = std::move(s);
}

void ServerState::remove_session(uint64_t id) {
  std::function<void()> done;
  {
    std::lock_guard lock(mutex_);
    sessions_.erase(id);
    // After stop, sessions die with the io_context; nothing may be posted to it then.
    if (sessions_.empty() && on_empty_ && !stopped) done = std::exchange(on_empty_, nullptr);
  }
  if (done) done();
}

std::vector<std::shared_ptr<SessionControl>> ServerState::sessions() const {
  std::vector<std::shared_ptr<SessionControl>> out;
  std::lock_guard lock(mutex_);
  for (const auto& [id, weak] : sessions_) {
    if (auto s = weak.lock()) out.push_back(std::move(s));
  }
  return out;
}

void ServerState::when_empty(std::function<void()> done) {
  {
    std::lock_guard lock(mutex_);
    if (!sessions_.empty()) {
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
