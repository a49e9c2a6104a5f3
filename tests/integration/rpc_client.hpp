#pragma once
// Minimal Beast clients for the integration tests: HTTP requests and a WebSocket client,
// real sockets on loopback, every operation bounded by a timeout (run asynchronously on
// the client's own io_context for at most that long).
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace shimmercal::testing {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using namespace std::chrono_literals;

// Runs one asynchronous operation for at most `timeout`; on timeout the stream is
// cancelled and timed_out returned.
template <class Stream, class Start>
beast::error_code run_for(net::io_context& ioc, Stream& lowest, Start start, std::chrono::milliseconds timeout) {
  std::optional<beast::error_code> result;
  start([&](beast::error_code ec) { result = ec; });
  ioc.restart();
  ioc.run_for(timeout);
  if (result) return *result;
  lowest.cancel();
  ioc.restart();
  ioc.run_for(1s);
  return net::error::timed_out;
}

struct HttpReply {
  beast::error_code ec;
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

inline HttpReply http_request(uint16_t port, http::verb verb, const std::string& target, const std::string& body = {},
                              const Headers& headers = {}, std::chrono::milliseconds timeout = 10s) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  HttpReply reply;
  reply.ec = run_for(ioc, stream, [&](auto done) {
    stream.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port), [done](beast::error_code ec) { done(ec); });
  }, timeout);
  if (reply.ec) return reply;
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  for (const auto& [k, v] : headers) req.set(k, v);
  req.body() = body;
  if (!body.empty() || verb == http::verb::post) req.prepare_payload();
  reply.ec = run_for(ioc, stream, [&](auto done) {
    http::async_write(stream, req, [done](beast::error_code ec, std::size_t) { done(ec); });
  }, timeout);
  if (reply.ec) return reply;
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64u << 20);
  if (verb == http::verb::head) parser.skip(true);
  reply.ec = run_for(ioc, stream, [&](auto done) {
    http::async_read(stream, buffer, parser, [done](beast::error_code ec, std::size_t) { done(ec); });
  }, timeout);
  if (reply.ec) return reply;
  auto res = parser.release();
  reply.status = res.result_int();
  reply.body = res.body();
  for (const auto& f : res) {
    std::string name(f.name_string());
    for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    reply.headers[name] = std::string(f.value());
  }
  return reply;
}

// POST /rpc with a body given as text (malformed input) or as JSON.
inline HttpReply rpc_post_text(uint16_t port, const std::string& body, Headers headers = {}) {
  headers.emplace_back("Content-Type", "application/json");
  return http_request(port, http::verb::post, "/rpc", body, headers);
}
inline HttpReply rpc_post(uint16_t port, const json& body, Headers headers = {}) {
  return rpc_post_text(port, body.dump(), std::move(headers));
}

// Sends raw bytes, half-closes, and returns whatever the server answered until it closed.
inline std::string raw_exchange(uint16_t port, const std::string& bytes, std::chrono::milliseconds timeout = 5s) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  if (run_for(ioc, stream, [&](auto done) {
        stream.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port), [done](beast::error_code ec) { done(ec); });
      }, timeout)) {
    return {};
  }
  run_for(ioc, stream, [&](auto done) {
    net::async_write(stream, net::buffer(bytes), [done](beast::error_code ec, std::size_t) { done(ec); });
  }, timeout);
  std::string out;
  char buf[4096];
  while (true) {
    std::size_t got = 0;
    const auto ec = run_for(ioc, stream, [&](auto done) {
      stream.async_read_some(net::buffer(buf), [done, &got](beast::error_code e, std::size_t n) {
        got = n;
        done(e);
      });
    }, timeout);
    out.append(buf, got);
    if (ec) break;
  }
  return out;
}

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
  beast::error_code ec;
  unsigned status = 0;
  std::string subprotocol;
};

struct WsFrame {
  enum Kind { Message, Closed, Timeout, Error } kind = Error;
  std::string text;
  unsigned close_code = 0;
  std::string close_reason;
  beast::error_code ec;
};

class WsClient {
 public:
  using Options = WsOptions;
  using Handshake = WsHandshake;
  using Frame = WsFrame;

  WsClient() : ws_(ioc_) {}

  Handshake connect(uint16_t port, const Options& o = Options(), std::chrono::milliseconds timeout = 5s) {
    Handshake h;
    auto& stream = beast::get_lowest_layer(ws_);
    if (o.receive_buffer_bytes > 0) {
      stream.socket().open(tcp::v4());
      stream.socket().set_option(net::socket_base::receive_buffer_size(o.receive_buffer_bytes));
    }
    h.ec = run_for(ioc_, stream, [&](auto done) {
      stream.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port), [done](beast::error_code ec) { done(ec); });
    }, timeout);
    if (h.ec) return h;
    stream.socket().set_option(tcp::no_delay(true));
    ws_.set_option(websocket::stream_base::decorator([o](websocket::request_type& req) {
      if (!o.origin.empty()) req.set(http::field::origin, o.origin);
      if (!o.subprotocols.empty()) req.set(http::field::sec_websocket_protocol, o.subprotocols);
    }));
    ws_.read_message_max(64u << 20);
    websocket::response_type res;
    const std::string host = o.host.empty() ? "127.0.0.1:" + std::to_string(port) : o.host;
    h.ec = run_for(ioc_, stream, [&](auto done) {
      ws_.async_handshake(res, host, "/ws", [done](beast::error_code ec) { done(ec); });
    }, timeout);
    h.status = res.result_int();
    h.subprotocol = std::string(res[http::field::sec_websocket_protocol]);
    stream.expires_never();
    return h;
  }

  bool send_text(const std::string& text, std::chrono::milliseconds timeout = 5s) {
    ws_.text(true);
    return !run_for(ioc_, beast::get_lowest_layer(ws_), [&](auto done) {
      ws_.async_write(net::buffer(text), [done](beast::error_code ec, std::size_t) { done(ec); });
    }, timeout);
  }
  bool send(const json& j) { return send_text(j.dump()); }

  Frame read(std::chrono::milliseconds timeout = 5s) {
    Frame f;
    beast::flat_buffer buffer;
    f.ec = run_for(ioc_, beast::get_lowest_layer(ws_), [&](auto done) {
      ws_.async_read(buffer, [done](beast::error_code ec, std::size_t) { done(ec); });
    }, timeout);
    if (!f.ec) {
      f.kind = Frame::Message;
      f.text = beast::buffers_to_string(buffer.data());
    } else if (f.ec == websocket::error::closed) {
      f.kind = Frame::Closed;
      f.close_code = ws_.reason().code;
      f.close_reason = std::string(ws_.reason().reason.c_str());
    } else if (f.ec == net::error::timed_out) {
      f.kind = Frame::Timeout;
    }
    return f;
  }

  // Sends `request` and returns the response with its id; notifications that arrive
  // meanwhile are appended to `notifications`, in order. Null on timeout or close.
  json call(const json& request, std::chrono::milliseconds timeout = 10s) {
    if (!send(request)) return nullptr;
    return wait_response(request.at("id"), timeout);
  }
  json wait_response(const json& id, std::chrono::milliseconds timeout = 10s) {
    for (auto it = others.begin(); it != others.end(); ++it) {
      if (it->is_object() && it->value("id", json()) == id) {
        json found = std::move(*it);
        others.erase(it);
        return found;
      }
    }
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      Frame f = read(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()));
      if (f.kind != Frame::Message) {
        last_frame = f;
        return nullptr;
      }
      json j = json::parse(f.text);
      if (j.is_object() && j.contains("method")) notifications.push_back(std::move(j));
      else if (j.is_object() && j.value("id", json()) == id) return j;
      else others.push_back(std::move(j));
    }
    return nullptr;
  }

  static json request(int id, const std::string& method, json params = json::object()) {
    return {{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", std::move(params)}};
  }

  void close() {
    run_for(ioc_, beast::get_lowest_layer(ws_), [&](auto done) {
      ws_.async_close(websocket::close_code::normal, [done](beast::error_code ec) { done(ec); });
    }, 2s);
  }

  std::vector<json> notifications;
  std::vector<json> others;  // responses to other ids, parse results of batches
  Frame last_frame;

 private:
  net::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_;
};

}  // namespace shimmercal::testing
