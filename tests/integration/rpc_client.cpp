// The Beast side of the test clients (rpc_client.hpp): each operation runs asynchronously on
// the client's own io_context for at most its timeout.
#include "rpc_client.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <array>
#include <cctype>
#include <optional>

namespace shimmercal::testing {
namespace {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
// TCP and Unix-socket clients share one stream type (one set of Beast instantiations).
using stream_protocol = net::generic::stream_protocol;
using Stream = beast::basic_stream<stream_protocol>;

// Runs one asynchronous operation for at most `timeout`; on timeout the stream is
// cancelled and timed_out returned.
template <class Stream, class Start>
error_code run_for(net::io_context& ioc, Stream& lowest, Start start, std::chrono::milliseconds timeout) {
  std::optional<error_code> result;
  start([&](error_code ec) { result = ec; });
  ioc.restart();
  ioc.run_for(timeout);
  if (result) return *result;
  lowest.cancel();
  ioc.restart();
  ioc.run_for(1s);
  return net::error::timed_out;
}

stream_protocol::endpoint endpoint_of(const Endpoint& to) {
  if (!to.unix_path.empty()) return net::local::stream_protocol::endpoint(to.unix_path);
  return tcp::endpoint(net::ip::make_address("127.0.0.1"), to.port);
}

// Opens (unless already open) and connects; a source address is bound first.
error_code connect_to(net::io_context& ioc, Stream& stream, const Endpoint& to, std::chrono::milliseconds timeout) {
  const auto endpoint = endpoint_of(to);
  error_code ec;
  if (!stream.socket().is_open()) stream.socket().open(endpoint.protocol(), ec);
  if (ec) return ec;
  if (!to.source_address.empty()) {
    stream.socket().bind(tcp::endpoint(net::ip::make_address(to.source_address), 0), ec);
    if (ec) return ec;
  }
  ec = run_for(ioc, stream, [&](auto done) {
    stream.async_connect(endpoint, [done](error_code e) { done(e); });
  }, timeout);
  if (!ec && to.unix_path.empty()) stream.socket().set_option(tcp::no_delay(true), ec);
  return ec;
}

}  // namespace

HttpReply http_request(const Endpoint& to, http::verb verb, const std::string& target, const std::string& body,
                       const Headers& headers, std::chrono::milliseconds timeout) {
  net::io_context ioc;
  Stream stream(ioc);
  HttpReply reply;
  reply.ec = connect_to(ioc, stream, to, timeout);
  if (reply.ec) return reply;
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, to.host_header());
  for (const auto& [k, v] : headers) req.set(k, v);
  req.body() = body;
  if (!body.empty() || verb == http::verb::post) req.prepare_payload();
  reply.ec = run_for(ioc, stream, [&](auto done) {
    http::async_write(stream, req, [done](error_code ec, std::size_t) { done(ec); });
  }, timeout);
  if (reply.ec) return reply;
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64u << 20);
  if (verb == http::verb::head) parser.skip(true);
  reply.ec = run_for(ioc, stream, [&](auto done) {
    http::async_read(stream, buffer, parser, [done](error_code ec, std::size_t) { done(ec); });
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

std::string raw_exchange(const Endpoint& to, const std::string& bytes, std::chrono::milliseconds timeout) {
  net::io_context ioc;
  Stream stream(ioc);
  if (connect_to(ioc, stream, to, timeout)) return {};
  run_for(ioc, stream, [&](auto done) {
    net::async_write(stream, net::buffer(bytes), [done](error_code ec, std::size_t) { done(ec); });
  }, timeout);
  std::string out;
  char buf[4096];
  while (true) {
    std::size_t got = 0;
    const auto ec = run_for(ioc, stream, [&](auto done) {
      stream.async_read_some(net::buffer(buf), [done, &got](error_code e, std::size_t n) {
        got = n;
        done(e);
      });
    }, timeout);
    out.append(buf, got);
    if (ec) break;
  }
  return out;
}

struct WsClient::Impl {
  net::io_context ioc;
  websocket::stream<Stream> ws{ioc};
  Stream& lowest() { return beast::get_lowest_layer(ws); }
};

WsClient::WsClient() : impl_(std::make_unique<Impl>()) {}
WsClient::~WsClient() = default;

WsHandshake WsClient::connect(const Endpoint& to, const Options& o, std::chrono::milliseconds timeout) {
  Handshake h;
  auto& stream = impl_->lowest();
  if (o.receive_buffer_bytes > 0) {
    stream.socket().open(endpoint_of(to).protocol());
    stream.socket().set_option(net::socket_base::receive_buffer_size(o.receive_buffer_bytes));
  }
  h.ec = connect_to(impl_->ioc, stream, to, timeout);
  if (h.ec) return h;
  impl_->ws.set_option(websocket::stream_base::decorator([o](websocket::request_type& req) {
    if (!o.origin.empty()) req.set(http::field::origin, o.origin);
    if (!o.subprotocols.empty()) req.set(http::field::sec_websocket_protocol, o.subprotocols);
  }));
  impl_->ws.read_message_max(64u << 20);
  websocket::response_type res;
  const std::string host = o.host.empty() ? to.host_header() : o.host;
  h.ec = run_for(impl_->ioc, stream, [&](auto done) {
    impl_->ws.async_handshake(res, host, "/ws", [done](error_code ec) { done(ec); });
  }, timeout);
  h.status = res.result_int();
  h.subprotocol = std::string(res[http::field::sec_websocket_protocol]);
  stream.expires_never();
  return h;
}

bool WsClient::send_text(const std::string& text, std::chrono::milliseconds timeout) {
  impl_->ws.text(true);
  return !run_for(impl_->ioc, impl_->lowest(), [&](auto done) {
    impl_->ws.async_write(net::buffer(text), [done](error_code ec, std::size_t) { done(ec); });
  }, timeout);
}

WsFrame WsClient::read(std::chrono::milliseconds timeout) {
  Frame f;
  beast::flat_buffer buffer;
  f.ec = run_for(impl_->ioc, impl_->lowest(), [&](auto done) {
    impl_->ws.async_read(buffer, [done](error_code ec, std::size_t) { done(ec); });
  }, timeout);
  if (!f.ec) {
    f.kind = Frame::Message;
    f.text = beast::buffers_to_string(buffer.data());
  } else if (f.ec == websocket::error::closed) {
    f.kind = Frame::Closed;
    f.close_code = impl_->ws.reason().code;
    f.close_reason = std::string(impl_->ws.reason().reason.c_str());
  } else if (f.ec == net::error::timed_out) {
    f.kind = Frame::Timeout;
  }
  return f;
}

json WsClient::call(const json& request, std::chrono::milliseconds timeout) {
  if (!send(request)) return nullptr;
  return wait_response(request.at("id"), timeout);
}

json WsClient::wait_response(const json& id, std::chrono::milliseconds timeout) {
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

WsClient::RawDrain WsClient::drain_raw(std::chrono::milliseconds max) {
  RawDrain d;
  auto& stream = impl_->lowest();
  std::array<char, 65536> buf{};
  const auto deadline = std::chrono::steady_clock::now() + max;
  while (std::chrono::steady_clock::now() < deadline) {
    std::size_t got = 0;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    const error_code ec = run_for(impl_->ioc, stream, [&](auto done) {
      stream.async_read_some(net::buffer(buf), [done, &got](error_code e, std::size_t n) {
        got = n;
        done(e);
      });
    }, std::max(left, 1ms));
    d.bytes += got;
    if (ec == net::error::timed_out) break;
    if (ec) {
      d.closed = true;
      d.ec = ec;
      break;
    }
  }
  return d;
}

void WsClient::close() {
  run_for(impl_->ioc, impl_->lowest(), [&](auto done) {
    impl_->ws.async_close(websocket::close_code::normal, [done](error_code ec) { done(ec); });
  }, 2s);
}

}  // namespace shimmercal::testing
