#pragma once
// Boost.Beast / Asio includes and namespace aliases for the server's two Beast translation
// units (http.cpp, websocket.cpp). Nothing else includes this header, which keeps Beast's
// template instantiations, and their compile time, in those two files.
#include <boost/asio/dispatch.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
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
// Sessions hold TCP and Unix-socket connections alike as a generic stream socket, so each
// Beast template is instantiated once for both.
using stream_protocol = net::generic::stream_protocol;
using Socket = stream_protocol::socket;
using Stream = beast::basic_stream<stream_protocol>;

using Request = http::request<http::string_body>;

// Takes over an upgraded connection (websocket.cpp). `authenticated`: a valid token came
// with the handshake, or none is required; `echo_subprotocol`: the client offered ours.
void start_websocket_session(std::shared_ptr<ServerState> state, Socket socket, Peer peer, Request request,
                             bool authenticated, bool echo_subprotocol);

}  // namespace shimmercal::server
