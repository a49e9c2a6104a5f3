// The one Beast translation unit of the command line (rpc_client.hpp).
#include "cli/rpc_client.hpp"

#include <fmt/format.h>

#include <sys/un.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <optional>
#include <vector>

namespace shimmercal::cli {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
// TCP and the Unix socket through one stream type, so the HTTP exchange is compiled once.
using stream_protocol = net::generic::stream_protocol;
using nlohmann::json;

struct Url {
  std::string unix_path;  // unix:PATH; then host and port are unused
  std::string host;  // without brackets
  std::string port;
  std::string target;
  std::string host_header;  // as the URL wrote it: "127.0.0.1:8750", "[::1]:8750"
};

Result<Url> parse_url(const std::string& url) {
  const auto bad = [&](const std::string& why) {
    return make_error("invalidUrl", fmt::format("\"{}\" is not a daemon address: {}", url, why),
                      "give it as http://HOST:PORT, e.g. http://127.0.0.1:8750 (TLS is not supported), or as "
                      "unix:PATH for the daemon's Unix socket");
  };
  constexpr std::string_view unix_scheme = "unix:";
  if (url.rfind(unix_scheme, 0) == 0) {
    Url u;
    u.unix_path = url.substr(unix_scheme.size());
    if (u.unix_path.empty()) return bad("no socket path after unix:");
    if (u.unix_path.size() >= sizeof(sockaddr_un{}.sun_path)) return bad("the socket path is too long");
    u.target = "/rpc";
    u.host_header = "localhost";  // the daemon checks only that one is sent on its Unix socket
    return u;
  }
  constexpr std::string_view scheme = "http://";
  if (url.rfind(scheme, 0) != 0) return bad("it must start with http:// or unix:");
  std::string rest = url.substr(scheme.size());
  Url u;
  const auto slash = rest.find('/');
  u.target = slash == std::string::npos ? std::string() : rest.substr(slash);
  rest = rest.substr(0, slash);
  if (u.target.empty() || u.target == "/") u.target = "/rpc";
  u.host_header = rest;
  if (!rest.empty() && rest.front() == '[') {  // [IPv6]:PORT
    const auto close = rest.find(']');
    if (close == std::string::npos) return bad("an IPv6 address needs its closing ]");
    u.host = rest.substr(1, close - 1);
    rest = rest.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return bad("only :PORT may follow the address");
    u.port = rest.empty() ? "80" : rest.substr(1);
  } else {
    const auto colon = rest.rfind(':');
    u.host = rest.substr(0, colon);
    u.port = colon == std::string::npos ? "80" : rest.substr(colon + 1);
  }
  if (u.host.empty()) return bad("no host");
  if (u.port.empty() || u.port.find_first_not_of("0123456789") != std::string::npos) return bad("the port is not a number");
  return u;
}

Error unreachable(const std::string& url, const std::string& what, const beast::error_code& ec) {
  return make_error("daemonUnreachable", fmt::format("shimmercald at {}: {} failed: {}", url, what, ec.message()),
                    ec == net::error::access_denied
                        ? "the socket's permissions keep this user out: ask for membership of the daemon's group"
                        : "is shimmercald running there? give its address with --url http://HOST:PORT or unix:PATH");
}

}  // namespace

Result<json> call_daemon(const DaemonEndpoint& daemon, const std::string& method, const json& params,
                         std::chrono::milliseconds timeout) {
  auto url = parse_url(daemon.url);
  if (!url) return url.error();
  net::io_context ioc;
  beast::basic_stream<stream_protocol> stream(ioc);
  std::vector<stream_protocol::endpoint> endpoints;
  if (!url->unix_path.empty()) {
    endpoints.emplace_back(net::local::stream_protocol::endpoint(url->unix_path));
  } else {
    tcp::resolver resolver(ioc);
    beast::error_code ec;
    const auto resolved = resolver.resolve(url->host, url->port, ec);
    if (ec) return unreachable(daemon.url, "resolving " + url->host, ec);
    for (const auto& r : resolved) endpoints.emplace_back(r.endpoint());
  }

  // Each step asynchronous on this thread's io_context, so that the stream's expiry bounds it.
  std::optional<beast::error_code> done;
  const auto run = [&](const char* what) -> Result<void> {
    ioc.restart();
    ioc.run();
    if (!done) return unreachable(daemon.url, what, net::error::timed_out);
    if (*done) return unreachable(daemon.url, what, *done);
    done.reset();
    return {};
  };
  stream.expires_after(timeout);
  stream.async_connect(endpoints, [&](beast::error_code e, const stream_protocol::endpoint&) { done = e; });
  if (auto r = run("connecting"); !r) return r.error();

  http::request<http::string_body> req{http::verb::post, url->target, 11};
  req.set(http::field::host, url->host_header);
  req.set(http::field::content_type, "application/json");
  req.set(http::field::user_agent, "shimmercal");
  if (!daemon.token.empty()) req.set(http::field::authorization, "Bearer " + daemon.token);
  req.keep_alive(false);
  req.body() = json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}}.dump();
  req.prepare_payload();
  http::async_write(stream, req, [&](beast::error_code e, std::size_t) { done = e; });
  if (auto r = run("sending the request"); !r) return r.error();

  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(256u << 20);  // an exported history file may be large
  http::async_read(stream, buffer, parser, [&](beast::error_code e, std::size_t) { done = e; });
  if (auto r = run("reading the reply"); !r) return r.error();
  const auto& res = parser.get();

  // The daemon answers JSON-RPC errors in the body also with 401, 403, 429 and 503.
  const json reply = json::parse(res.body(), nullptr, false);
  if (reply.is_object() && reply.contains("error") && reply["error"].is_object()) {
    const json& e = reply["error"];
    const json data = e.value("data", json::object());
    std::string code = data.is_object() ? data.value("code", "") : "";
    if (code.empty()) code = fmt::format("rpc{}", e.value("code", 0));
    std::string hint = data.is_object() ? data.value("hint", "") : "";
    if (code == "methodNotFound") {
      hint = fmt::format("this shimmercald has no {}; it needs a newer shimmercald", method);
    }
    return make_error(std::move(code), e.value("message", "the daemon refused the call"), std::move(hint));
  }
  if (!reply.is_object() || !reply.contains("result")) {
    return make_error("invalidResponse",
                      fmt::format("{} answered HTTP {} without a JSON-RPC reply", daemon.url, res.result_int()),
                      "is --url the address of shimmercald?");
  }
  return reply["result"];
}

}  // namespace shimmercal::cli
