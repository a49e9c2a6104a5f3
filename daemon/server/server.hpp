#pragma once
// The HTTP + WebSocket server on one port per listen address, and on a Unix socket when one
// is configured or passed by systemd (Boost.Beast):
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

// A listening socket passed by systemd (socket activation, sd_listen_fds), classified by
// its address family: TCP (AF_INET, AF_INET6) or a Unix socket (AF_UNIX).
struct PassedListener {
  int fd = -1;
  bool unix_socket = false;
  ListenAddress address;  // TCP: the address it is bound to
  std::string path;       // Unix: the socket's path ("@name" for an abstract one)
};

struct ServerOptions {
  std::vector<ListenAddress> listen;
  // False when `listen` holds the defaults (127.0.0.1 and ::1): an address that cannot be
  // bound there (no IPv6) is a warning as long as another one works.
  bool listen_explicit = false;
  // A Unix socket the server creates (empty: none): a stale socket file at the path is
  // replaced, anything else there is an error; the file gets `unix_socket_mode` and is
  // removed when the server goes.
  std::string unix_socket;
  unsigned unix_socket_mode = 0660;
  // Sockets systemd passed: when there are any, they are served instead of `listen` and
  // `unix_socket` (and belong to systemd: their files are left alone).
  std::vector<PassedListener> passed;
  std::string token;  // empty: no token; then every TCP address must be loopback
  std::vector<std::string> allowed_hosts;
  std::vector<std::string> allowed_origins;
  api::Limits rpc;
  int max_connections = 64;
  int max_connections_per_client = 16;  // per client IP address; Unix-socket clients count toward the total only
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

  // Checks the security rules (no token -> loopback only), binds every address (or adopts
  // the passed sockets) and starts accepting. The error names the address and what to do.
  Result<void> start();
  std::vector<ListenAddress> bound() const;
  std::vector<std::string> unix_sockets() const;  // paths served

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
