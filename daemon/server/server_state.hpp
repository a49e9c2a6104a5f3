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

#include "daemon/server/server.hpp"

namespace shimmercal::server {

// What the server asks of a session; both post onto the session's strand.
class SessionControl {
 public:
  virtual ~SessionControl() = default;
  virtual void drain() = 0;
  virtual void force_close() = 0;
};

struct ServerMetrics {
  explicit ServerMetrics(MetricsRegistry& m);
  MetricsRegistry& registry;
  Counter& connections_total;
  Counter& rejected_connection_limit;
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

  // Session registry, for drain and close_all.
  void add_session(uint64_t id, std::weak_ptr<SessionControl> s);
  void remove_session(uint64_t id);
  std::vector<std::shared_ptr<SessionControl>> sessions() const;
  // Runs `done` when the registry is (or becomes) empty.
  void when_empty(std::function<void()> done);

  bool token_required() const { return !options.token.empty(); }
  bool token_matches(std::string_view t) const { return token_required() && token_equal(t, options.token); }
  // rateLimited, with the wait the client should make (HTTP sends it as Retry-After too).
  Error rate_limit_error(int retry_after_s) const;
  Error shutting_down_error() const;
  // Retry-After of a 503 while draining: a restart takes about this long.
  static constexpr int kDrainRetryAfterS = 5;

 private:
  mutable std::mutex mutex_;
  std::map<uint64_t, std::weak_ptr<SessionControl>> sessions_;
  std::function<void()> on_empty_;
};

}  // namespace shimmercal::server
