#pragma once
// State shared by the listener and every session (private to daemon/server). Sessions
// hold a shared_ptr to it, so it outlives the last of them.
#include <spdlog/spdlog.h>

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>

#include "daemon/server/connection_table.hpp"
#include "daemon/server/server.hpp"

namespace shimmercal::server {

// Who is at the other end of a connection, as the listener saw it at accept.
struct Peer {
  // Over the Unix socket the file's permissions decided who may connect: no token, and the
  // Host header is not checked against the names of this host (there are none).
  bool unix_socket = false;
  std::string address;  // the client's IP address ("127.0.0.1", "::1"); empty over the Unix socket
  std::string text;     // for logs and lease holders: "127.0.0.1:53412", "unix socket (uid 1000, pid 4242)"
};

struct ServerMetrics {
  explicit ServerMetrics(MetricsRegistry& m);
  MetricsRegistry& registry;
  Counter& connections_total;
  Counter& refused_connection_total;       // max_connections reached, nothing idle to close
  Counter& refused_connection_per_client;  // max_connections_per_client reached, nothing idle to close
  Counter& evicted_for_total;
  Counter& evicted_for_per_client;
  Counter& refused_host;
  Counter& refused_origin;
  Counter& refused_token;
  Counter& refused_too_large;
  Counter& ws_sent_control;
  Counter& ws_sent_live;
  Counter& ws_live_coalesced;
  Counter& ws_gathered_writes;
  Counter& ws_slow_closes;
  Counter& ws_auth_closes;
  Counter& rate_limited;
  Counter& http_request(std::string_view route, unsigned status);
};

struct ServerState {
  ServerState(ServerOptions o, const api::Dispatcher& d, NotificationHub& h, MetricsRegistry& m, StaticFiles f,
              std::string openrpc);

  ServerOptions options;
  const api::Dispatcher& dispatcher;
  NotificationHub& hub;
  ServerMetrics metrics;
  StaticFiles files;
  std::string openrpc_json;
  std::optional<AccessPolicy> policy;  // set by start(), once the ports are known
  std::shared_ptr<spdlog::logger> log;

  std::atomic<uint64_t> next_client_id{1};
  std::atomic<int> websocket_clients{0};
  std::atomic<int> http_clients{0};
  std::atomic<bool> draining{false};
  std::atomic<bool> stopped{false};

  // The connection registry (connection_table.hpp), for the limits, drain and close_all. A
  // new connection is admitted (perhaps in place of an idle one, which this closes) or not.
  bool admit(uint64_t id, const Peer& peer);
  void attach_session(uint64_t id, std::weak_ptr<SessionControl> s);
  void add_websocket_session(uint64_t id, const Peer& peer, std::weak_ptr<SessionControl> s);
  // False once the connection was evicted: the session closes.
  bool connection_idle(uint64_t id);
  bool connection_busy(uint64_t id);
  void remove_session(uint64_t id);
  std::vector<std::shared_ptr<SessionControl>> sessions() const;
  // Runs `done` when the registry is (or becomes) empty.
  void when_empty(std::function<void()> done);

  bool token_required() const { return !options.token.empty(); }
  // A Unix-socket client needs none: the socket file's permissions admitted it.
  bool token_required(const Peer& p) const { return token_required() && !p.unix_socket; }
  bool token_matches(std::string_view t) const { return token_required() && token_equal(t, options.token); }
  // rateLimited, with the wait the client should make (HTTP sends it as Retry-After too).
  Error rate_limit_error(int retry_after_s) const;
  Error shutting_down_error() const;
  // Retry-After of a 503 while draining: a restart takes about this long.
  static constexpr int kDrainRetryAfterS = 5;

 private:
  mutable std::mutex mutex_;
  ConnectionTable connections_;
  std::function<void()> on_empty_;
};

}  // namespace shimmercal::server
