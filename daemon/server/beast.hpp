#pragma once
// Boost.Beast / Asio includes and namespace aliases for the server's two Beast translation
// units (http.cpp, websocket.cpp). Nothing else includes this header, which keeps Beast's
// template instantiations, and their compile time, in those two files.
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/v6_only.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "daemon/server/server_state.hpp"

namespace shimmercal::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

using Request = http::request<http::string_body>;

// Takes over an upgraded connection (websocket.cpp). `authenticated`: a valid token came
// with the handshake, or none is required; `echo_subprotocol`: the client offered ours.
void start_websocket_session(std::shared_ptr<ServerState> state, tcp::socket socket, Request request,
                             bool authenticated, bool echo_subprotocol);

inline std::string endpoint_text(const tcp::socket& s) {
  beast::error_code ec;
  const auto ep = s.remote_endpoint(ec);
  if (ec) return "?";
  const std::string host = ep.address().to_string();
  return ep.address().is_v6() ? "[" + host + "]:" + std::to_string(ep.port()) : host + ":" + std::to_string(ep.port());
}

}  // namespace shimmercal::server
