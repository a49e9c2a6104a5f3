#pragma once
// Minimal clients for the integration tests: HTTP requests and a WebSocket client, real
// sockets on loopback, every operation bounded by a timeout. The Beast code behind them is
// compiled once (rpc_client.cpp, library shimmercal_test_rpc_client), so a test that uses
// them does not instantiate Beast itself.
#include <boost/beast/http/verb.hpp>
#include <boost/system/error_code.hpp>
#include <chrono>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace shimmercal::testing {

namespace http = boost::beast::http;
using error_code = boost::system::error_code;
using nlohmann::json;
using namespace std::chrono_literals;

struct HttpReply {
  error_code ec;
  unsigned status = 0;
  std::string body;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? std::string() : it->second;
  }
  json json_body() const { return json::parse(body, nullptr, false); }
};

using Headers = std::vector<std::pair<std::string, std::string>>;

// Where a client connects: 127.0.0.1:PORT (a port converts to this), optionally from another
// loopback source address, or the daemon's Unix socket.
struct Endpoint {
  Endpoint(uint16_t p) : port(p) {}  // NOLINT(google-explicit-constructor): every test passes a port
  static Endpoint unix_socket(std::string path) {
    Endpoint e(0);
    e.unix_path = std::move(path);
    return e;
  }
  Endpoint from(std::string source) const {
    Endpoint e = *this;
    e.source_address = std::move(source);
    return e;
  }
  std::string host_header() const { return unix_path.empty() ? "127.0.0.1:" + std::to_string(port) : "localhost"; }

  uint16_t port = 0;
  std::string unix_path;       // set: the Unix socket instead of TCP
  std::string source_address;  // TCP: the client socket is bound here first ("127.0.0.2")
};

// One request on a connection of its own.
HttpReply http_request(const Endpoint& to, http::verb verb, const std::string& target, const std::string& body = {},
                       const Headers& headers = {}, std::chrono::milliseconds timeout = 10s);

// POST /rpc with a body given as text (malformed input) or as JSON.
inline HttpReply rpc_post_text(const Endpoint& to, const std::string& body, Headers headers = {},
                               std::chrono::milliseconds timeout = 10s) {
  headers.emplace_back("Content-Type", "application/json");
  return http_request(to, http::verb::post, "/rpc", body, headers, timeout);
}
inline HttpReply rpc_post(const Endpoint& to, const json& body, Headers headers = {},
                          std::chrono::milliseconds timeout = 10s) {
  return rpc_post_text(to, body.dump(), std::move(headers), timeout);
}

// Sends raw bytes, half-closes, and returns whatever the server answered until it closed.
std::string raw_exchange(const Endpoint& to, const std::string& bytes, std::chrono::milliseconds timeout = 5s);

struct WsOptions {
  std::string host;              // Host header; 127.0.0.1:PORT when empty
  std::string origin;            // Origin header, when set
  std::string subprotocols;      // Sec-WebSocket-Protocol, when set
  int receive_buffer_bytes = 0;  // SO_RCVBUF before connecting (a slow reader's small window)

  WsOptions& with_host(std::string h) { host = std::move(h); return *this; }
  WsOptions& with_origin(std::string o) { origin = std::move(o); return *this; }
  WsOptions& with_subprotocols(std::string p) { subprotocols = std::move(p); return *this; }
  WsOptions& with_receive_buffer(int bytes) { receive_buffer_bytes = bytes; return *this; }
};

struct WsHandshake {
  error_code ec;
  unsigned status = 0;
  std::string subprotocol;
};

struct WsFrame {
  enum Kind { Message, Closed, Timeout, Error } kind = Error;
  std::string text;
  unsigned close_code = 0;
  std::string close_reason;
  error_code ec;
};

class WsClient {
 public:
  using Options = WsOptions;
  using Handshake = WsHandshake;
  using Frame = WsFrame;

  WsClient();
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  Handshake connect(const Endpoint& to, const Options& o = Options(), std::chrono::milliseconds timeout = 5s);
  bool send_text(const std::string& text, std::chrono::milliseconds timeout = 5s);
  bool send(const json& j) { return send_text(j.dump()); }
  Frame read(std::chrono::milliseconds timeout = 5s);

  // Sends `request` and returns the response with its id; notifications that arrive
  // meanwhile are appended to `notifications`, in order. Null on timeout or close.
  json call(const json& request, std::chrono::milliseconds timeout = 10s);
  json wait_response(const json& id, std::chrono::milliseconds timeout = 10s);

  static json request(int id, const std::string& method, json params = json::object()) {
    return {{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", std::move(params)}};
  }

  void close();

  // For a client that stopped reading: takes what the server sent as raw bytes, below the
  // WebSocket layer (unusable afterwards), until the server ends the connection (closed) or
  // `max` has passed with the connection still open. Pongs are not answered meanwhile.
  struct RawDrain {
    std::size_t bytes = 0;
    bool closed = false;
    error_code ec;  // how it ended, when closed
  };
  RawDrain drain_raw(std::chrono::milliseconds max = 5s);

  std::vector<json> notifications;
  std::vector<json> others;  // responses to other ids, parse results of batches
  Frame last_frame;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace shimmercal::testing
