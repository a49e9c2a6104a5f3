#pragma once
// The HTTP + WebSocket server on one port per listen address (Boost.Beast):
//   GET /            the dashboard, from the static allow-list
//   POST /rpc        JSON-RPC 2.0 over HTTP (bearer token when one is configured)
//   GET /ws          JSON-RPC 2.0 over WebSocket, with notifications
//   GET /openrpc.json, GET /healthz, GET /metrics
// Every connection runs on its own strand of the io_context. Beast and Asio stay inside
// http.cpp and websocket.cpp; this header is free of them.
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "api/dispatcher.hpp"
#include "api/jsonrpc.hpp"
#include "daemon/server/access.hpp"
#include "daemon/server/metrics.hpp"
#include "daemon/server/notification_hub.hpp"
#include "daemon/server/send_queue.hpp"
#include "daemon/server/static_files.hpp"

namespace boost::asio {
class io_context;
}

namespace shimmercal::server {

struct ServerOptions {
  std::vector<ListenAddress> listen;
  // False when `listen` holds the defaults (127.0.0.1 and ::1): an address that cannot be
  // bound there (no IPv6) is a warning as long as another one works.
  bool listen_explicit = false;
  std::string token;  // empty: no token; then every address must be loopback
  std::vector<std::string> allowed_hosts;
  std::vector<std::string> allowed_origins;
  api::Limits rpc;
  int max_connections = 64;
  double rate_limit_per_s = 50;
  double rate_limit_burst = 100;
  SendQueue::Limits send_queue;
  std::size_t max_subscriptions = 64;     // per connection
  std::size_t max_in_flight = 32;         // requests per connection awaiting their reply
  std::chrono::milliseconds auth_timeout{10000};
  std::chrono::milliseconds http_timeout{30000};       // reading or writing one HTTP message
  std::chrono::milliseconds slow_close_timeout{5000};  // a closing client that reads nothing
  std::string server_header = "shimmercald";
};

struct ClientCounts {
  int websocket = 0;
  int http = 0;
};

class Server {
 public:
  Server(boost::asio::io_context& io, ServerOptions options, const api::Dispatcher& dispatcher, NotificationHub& hub,
         MetricsRegistry& metrics, StaticFiles files, std::string openrpc_json);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Checks the security rules (no token -> loopback only), binds every address and starts
  // accepting. The error names the address and what to do.
  Result<void> start();
  std::vector<ListenAddress> bound() const;

  // Stops accepting; each session finishes its in-flight requests, flushes its queue and
  // closes (WebSocket 1001 "going away"). `done` runs (on the io_context) once all ended.
  void drain(std::function<void()> done);
  // Closes every connection now (after a drain that took too long).
  void close_all();
  // After the io_context stopped: replies that complete from now on are discarded.
  void stopped();

  ClientCounts clients() const;
  bool token_required() const;
  bool token_matches(std::string_view token) const;
  const ServerOptions& options() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace shimmercal::server
