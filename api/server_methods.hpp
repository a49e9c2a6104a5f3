#pragma once
// server.info and auth.login, and the service the daemon implements for them.
#include <string>
#include <string_view>
#include <vector>

#include "api/dispatcher.hpp"

namespace shimmercal::api {

struct ServerStatus {
  std::string version;     // of the daemon
  std::string started_at;  // ISO 8601, UTC
  double uptime_s = 0;
  std::vector<std::string> listening;  // "127.0.0.1:8750", "[::1]:8750"
  std::vector<std::string> unix_sockets;  // paths of the Unix sockets served
  int websocket_clients = 0;
  int http_clients = 0;
  int subscriptions = 0;
  bool token_required = false;
  bool test_source = false;
  // Limits a client should respect.
  Limits rpc;
  int max_connections = 0;
  int max_connections_per_client = 0;
  double rate_limit_per_s = 0;
  double rate_limit_burst = 0;
  std::size_t send_queue_messages = 0;
  std::size_t max_subscriptions = 0;
};

class ServerService {
 public:
  virtual ~ServerService() = default;
  virtual ServerStatus status() const = 0;
  virtual bool token_required() const = 0;
  // Constant-time comparison with the configured token.
  virtual bool token_matches(std::string_view token) const = 0;
};

void register_server_methods(MethodTable& table, const ServerService& server);

}  // namespace shimmercal::api
