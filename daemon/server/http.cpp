// The listeners (TCP, the Unix socket, sockets passed by systemd), the HTTP session (routes,
// access checks, JSON-RPC over POST, static files, upgrade to WebSocket) and the Server
// facade. Shape after Beast's chat-multi example: one strand per connection, every handler
// bound to shared_from_this(), one read or write in flight per stream.
#include <fmt/format.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <boost/asio/local/stream_protocol.hpp>
#include <cerrno>
#include <cstring>

#include "api/jsonrpc.hpp"
#include "daemon/server/beast.hpp"
#include "daemon/server/token_bucket.hpp"

namespace shimmercal::server {
namespace {

using Response = http::response<http::string_body>;

// The dashboard loads only from its own origin; its scripts talk only to the daemon.
constexpr const char* kContentSecurityPolicy =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

constexpr std::size_t kHeaderLimitBytes = 16 * 1024;
// The read that ends a connection's idle time: whatever part of the next request it brings.
constexpr std::size_t kFirstReadBytes = 4096;

bool is_http_parse_error(const beast::error_code& ec) {
  return ec.category() == http::make_error_code(http::error::bad_target).category();
}

std::string_view path_of(std::string_view target) { return target.substr(0, target.find('?')); }

bool starts_with_icase(std::string_view s, std::string_view prefix) {
  if (s.size() < prefix.size()) return false;
  for (std::size_t i = 0; i < prefix.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(s[i])) != std::tolower(static_cast<unsigned char>(prefix[i]))) {
      return false;
    }
  }
  return true;
}

// ---- HttpSession --------------------------------------------------------------------

class HttpSession final : public std::enable_shared_from_this<HttpSession>,
                          public api::ClientSession,
                          public SessionControl {
 public:
  // `id`: the connection's entry in the registry, made when the listener admitted it.
  HttpSession(Socket&& socket, Peer peer, uint64_t id, std::shared_ptr<ServerState> state)
      : stream_(std::move(socket)),
        state_(std::move(state)),
        id_(id),
        peer_(std::move(peer)),
        bucket_(state_->options.rate_limit_per_s, state_->options.rate_limit_burst) {
    ++state_->http_clients;
  }
  ~HttpSession() override {
    --state_->http_clients;
    state_->remove_session(id_);
  }

  void run() {
    state_->attach_session(id_, weak_from_this());
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

  // api::ClientSession
  uint64_t client_id() const override { return id_; }
  api::Transport transport() const override { return api::Transport::Http; }
  std::string peer() const override { return peer_.text; }
  bool authenticated() const override { return authenticated_; }
  void set_authenticated() override { authenticated_ = true; }
  // Every call of the request is admitted or refused here; a request whose every call was
  // refused is answered 429 (rate limit) or 503 (draining) with Retry-After (finish_rpc).
  Result<void> admit_call() override {
    if (state_->draining) {
      refusal_ = {http::status::service_unavailable, ServerState::kDrainRetryAfterS};
      return state_->shutting_down_error();
    }
    if (!bucket_.try_take()) {
      state_->metrics.rate_limited.inc();
      refusal_ = {http::status::too_many_requests, bucket_.retry_after_s()};
      return state_->rate_limit_error(refusal_.retry_after_s);
    }
    ++admitted_;
    return {};
  }
  api::NotificationChannel* notifications() override { return nullptr; }

  // SessionControl
  void drain() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      // Idle between requests: end now. Busy: the response goes out with
      // "Connection: close" and the session ends after writing it.
      if (!self->busy_ && !self->upgraded_) self->stream_.cancel();
    });
  }
  // Also how an idle connection is evicted at a connection limit (the client sees its
  // keep-alive connection closed, as after an idle timeout).
  void force_close() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      if (!self->upgraded_) self->stream_.socket().close(ec);
    });
  }

 private:
  // Between requests the connection is idle, and may be evicted at a connection limit, until
  // the first byte of its next request arrives.
  void do_read() {
    if (state_->draining) return do_close();
    if (buffer_.size() > 0) return read_request();  // a pipelined request is already here
    if (!state_->connection_idle(id_)) return close_now();  // evicted meanwhile
    stream_.expires_after(state_->options.http_timeout);
    stream_.async_read_some(buffer_.prepare(kFirstReadBytes),
                            beast::bind_front_handler(&HttpSession::on_first_bytes, shared_from_this()));
  }

  void on_first_bytes(beast::error_code ec, std::size_t n) {
    if (ec == net::error::eof) return do_close();
    if (ec) return;  // timeout, reset, evicted, cancelled by drain: the connection is over
    buffer_.commit(n);
    // Evicted just before these bytes came: the client retries on a new connection, as it
    // would after a keep-alive timeout.
    if (!state_->connection_busy(id_)) return close_now();
    read_request();
  }

  void read_request() {
    parser_.emplace();
    parser_->body_limit(state_->options.rpc.max_message_bytes);
    parser_->header_limit(kHeaderLimitBytes);
    stream_.expires_after(state_->options.http_timeout);
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) return do_close();
    if (ec == http::error::body_limit) {
      state_->metrics.refused_too_large.inc();
      route_ = "rpc";
      return send_rpc_error(
          http::status::payload_too_large, 11,
          api::rpc_error("messageTooLarge",
                         fmt::format("the request body exceeds {} bytes", state_->options.rpc.max_message_bytes),
                         "split the batch or send smaller parameters"),
          /*close=*/true);
    }
    if (ec == http::error::header_limit) {
      route_ = "other";
      return send(plain(11, false, http::status::request_header_fields_too_large, "request headers too large\n"), true);
    }
    if (ec && is_http_parse_error(ec)) {
      route_ = "other";
      return send(plain(11, false, http::status::bad_request, "malformed HTTP request\n"), true);
    }
    if (ec) return;  // timeout, reset, cancelled by drain: the connection is over
    busy_ = true;
    handle(parser_->release());
  }

  void handle(Request req) {
    const std::string_view path = path_of(req.target());
    route_ = path == "/rpc" ? "rpc"
             : path == "/ws" ? "ws"
             : path == "/openrpc.json" ? "openrpc"
             : path == "/healthz" ? "healthz"
             : path == "/metrics" ? "metrics"
                                  : "static";
    // DNS rebinding: a hostile name that resolves to us still carries its own Host. The Unix
    // socket has no name to rebind; any Host will do there, but one must be sent.
    if (peer_.unix_socket ? req[http::field::host].empty() : !state_->policy->host_allowed(req[http::field::host])) {
      state_->metrics.refused_host.inc();
      return send(plain(req, http::status::forbidden,
                        peer_.unix_socket ? "send a Host header (any name will do on the Unix socket)\n"
                                          : "the Host header names this daemon in a way it does not accept; add the "
                                            "name to allowed_hosts in the daemon's configuration\n"));
    }
    if (path == "/ws") return handle_upgrade(std::move(req));
    if (path == "/rpc") return handle_rpc(std::move(req));
    const bool get = req.method() == http::verb::get || req.method() == http::verb::head;
    if (!get) {
      Response res = plain(req, http::status::method_not_allowed, "only GET and HEAD here\n");
      res.set(http::field::allow, "GET, HEAD");
      return send(std::move(res));
    }
    if (path == "/healthz") {
      const bool draining = state_->draining;
      Response res = with_body(req, draining ? http::status::service_unavailable : http::status::ok,
                               "application/json", draining ? R"({"status":"draining"})" "\n" : R"({"status":"ok"})" "\n");
      if (draining) res.set(http::field::retry_after, std::to_string(ServerState::kDrainRetryAfterS));
      return send(std::move(res));
    }
    if (path == "/openrpc.json") return send(with_body(req, http::status::ok, "application/json", state_->openrpc_json));
    if (path == "/metrics") {
      if (!token_ok(req)) return send(unauthorized(req, false));
      return send(with_body(req, http::status::ok, "text/plain; version=0.0.4; charset=utf-8",
                            state_->metrics.registry.render()));
    }
    const StaticFile* file = state_->files.find(req.target());
    if (!file) return send(plain(req, http::status::not_found, "not found\n"));  // never echo the target
    if (req[http::field::if_none_match] == file->etag) {
      Response res = with_body(req, http::status::not_modified, file->mime, "");
      res.set(http::field::etag, file->etag);
      res.body().clear();
      res.erase(http::field::content_length);
      return send(std::move(res));
    }
    Response res = with_body(req, http::status::ok, file->mime, file->content);
    res.set(http::field::etag, file->etag);
    res.set(http::field::cache_control, "no-cache");
    if (file->mime.rfind("text/html", 0) == 0) res.set("Content-Security-Policy", kContentSecurityPolicy);
    send(std::move(res));
  }

  bool token_ok(const Request& req) const {
    if (!state_->token_required(peer_)) return true;
    const auto token = bearer_token(req[http::field::authorization]);
    return token && state_->token_matches(*token);
  }

  bool origin_ok(const Request& req) const {
    const auto origin = req[http::field::origin];
    if (origin.empty()) return true;  // not a browser
    // A browser behind a proxy on the Unix socket: its page must come from the Host it asked for.
    if (peer_.unix_socket) return state_->policy->origin_allowed_for_host(origin, req[http::field::host]);
    return state_->policy->origin_allowed(origin);
  }

  void handle_rpc(Request req) {
    if (req.method() != http::verb::post) {
      Response res = rpc_error_response(req.version(), req.keep_alive(), http::status::method_not_allowed,
                                        api::rpc_error("invalidRequest", "JSON-RPC goes in the body of a POST",
                                                       "POST /rpc with Content-Type: application/json"));
      res.set(http::field::allow, "POST");
      return send(std::move(res));
    }
    if (!origin_ok(req)) {
      state_->metrics.refused_origin.inc();
      return send_rpc_error(http::status::forbidden, req.version(),
                            api::rpc_error("unauthorized",
                                           fmt::format("requests from the page at {} are not allowed",
                                                       std::string_view(req[http::field::origin])),
                                           "open the dashboard from this daemon, or add the origin to allowed_origins"));
    }
    if (!token_ok(req)) return send(unauthorized(req, true));
    // A cross-site form can post text/plain without a preflight; it cannot post JSON.
    if (!starts_with_icase(req[http::field::content_type], "application/json")) {
      return send_rpc_error(http::status::unsupported_media_type, req.version(),
                            api::rpc_error("invalidRequest", "the body must be sent as Content-Type: application/json",
                                           "add the header Content-Type: application/json"));
    }
    authenticated_ = true;
    const unsigned version = req.version();
    const bool keep_alive = req.keep_alive();
    const std::string body = std::move(req.body());
    admitted_ = 0;
    refusal_ = {};
    state_->dispatcher.handle(body, shared_from_this(), [self = shared_from_this(), version, keep_alive](api::Reply r) {
      if (self->state_->stopped) return;
      net::post(self->stream_.get_executor(), [self, version, keep_alive, r = std::move(r)]() mutable {
        self->finish_rpc(std::move(r), version, keep_alive);
      });
    });
  }

  void finish_rpc(api::Reply r, unsigned version, bool keep_alive) {
    // "204 No Content" for input made only of notifications: nothing is owed.
    const bool nothing_owed = r.text.empty();
    Response res = nothing_owed ? plain(version, keep_alive, http::status::no_content, "")
                                : body_response(version, keep_alive, http::status::ok, "application/json",
                                                std::move(r.text));
    if (nothing_owed) {
      res.erase(http::field::content_type);
      res.erase(http::field::content_length);
    } else if (admitted_ == 0 && refusal_.retry_after_s > 0) {
      // Nothing was admitted: say so the way HTTP clients and proxies understand (curl
      // --retry, urllib, requests' Retry) and keep the JSON-RPC error body.
      res.result(refusal_.status);
      res.set(http::field::retry_after, std::to_string(refusal_.retry_after_s));
    }
    for (auto& hook : r.after_queued) hook();
    send(std::move(res));
  }

  void handle_upgrade(Request req) {
    if (!websocket::is_upgrade(req)) {
      Response res = plain(req, http::status::upgrade_required, "/ws speaks WebSocket; connect with a WebSocket client\n");
      res.set(http::field::upgrade, "websocket");
      return send(std::move(res));
    }
    // Cross-site WebSocket hijacking: browsers always send Origin on a handshake.
    if (!origin_ok(req)) {
      state_->metrics.refused_origin.inc();
      return send(plain(req, http::status::forbidden,
                        "WebSocket connections from this page's origin are not allowed; add it to "
                        "allowed_origins in the daemon's configuration\n"));
    }
    const OfferedSubprotocols offered = parse_subprotocols(req[http::field::sec_websocket_protocol]);
    if (offered.any && !offered.api) {
      return send(plain(req, http::status::bad_request,
                        fmt::format("offer the subprotocol {} (and {}TOKEN to authenticate)\n", kSubprotocol,
                                    kBearerSubprotocolPrefix)));
    }
    bool authenticated = !state_->token_required(peer_);
    if (offered.token && !peer_.unix_socket) {  // over the Unix socket a token is not needed, nor judged
      if (!state_->token_matches(*offered.token)) {
        state_->metrics.refused_token.inc();
        return send(plain(req, http::status::unauthorized, "the token offered in Sec-WebSocket-Protocol is wrong\n"));
      }
      authenticated = true;
    }
    state_->metrics.http_request(route_, 101).inc();
    upgraded_ = true;
    busy_ = false;
    start_websocket_session(state_, stream_.release_socket(), peer_, std::move(req), authenticated, offered.api);
  }

  // ---- responses ----

  Response body_response(unsigned version, bool keep_alive, http::status status, std::string_view type,
                         std::string body) const {
    Response res{status, version};
    res.set(http::field::server, state_->options.server_header);
    res.set(http::field::content_type, type);
    res.set("X-Content-Type-Options", "nosniff");
    res.set("Referrer-Policy", "no-referrer");
    res.set(http::field::cache_control, "no-store");
    res.keep_alive(keep_alive && !state_->draining);
    res.body() = std::move(body);
    res.prepare_payload();
    return res;
  }

  Response with_body(const Request& req, http::status status, std::string_view type, std::string body) const {
    Response res = body_response(req.version(), req.keep_alive(), status, type, std::move(body));
    if (req.method() == http::verb::head) {
      const auto length = res.body().size();
      res.body().clear();
      res.content_length(length);  // HEAD: the length of what GET would send
    }
    return res;
  }

  Response plain(const Request& req, http::status status, std::string text) const {
    return with_body(req, status, "text/plain; charset=utf-8", std::move(text));
  }
  Response plain(unsigned version, bool keep_alive, http::status status, std::string text) const {
    return body_response(version, keep_alive, status, "text/plain; charset=utf-8", std::move(text));
  }

  Response rpc_error_response(unsigned version, bool keep_alive, http::status status, const api::RpcError& e) const {
    return body_response(version, keep_alive, status, "application/json",
                         api::to_text(api::make_error_response(nullptr, e)));
  }

  void send_rpc_error(http::status status, unsigned version, const api::RpcError& e, bool close = false) {
    send(rpc_error_response(version, !close, status, e), close);
  }

  Response unauthorized(const Request& req, bool json_body) {
    state_->metrics.refused_token.inc();
    const std::string message = req[http::field::authorization].empty() ? "this daemon requires a token"
                                                                        : "the token is wrong";
    Response res = json_body
                       ? rpc_error_response(req.version(), req.keep_alive(), http::status::unauthorized,
                                            api::rpc_error("unauthorized", message,
                                                           "send the header Authorization: Bearer TOKEN"))
                       : plain(req, http::status::unauthorized, message + "; send Authorization: Bearer TOKEN\n");
    res.set(http::field::www_authenticate, "Bearer realm=\"shimmercal\"");
    return res;
  }

  void send(Response res, bool close = false) {
    state_->metrics.http_request(route_, res.result_int()).inc();
    if (close) res.keep_alive(false);
    auto message = std::make_shared<Response>(std::move(res));
    // The connection's last response: its leases end now, before the client can read it and
    // call again on a new connection (the session itself lives until the write completes).
    if (message->need_eof()) end_leases();
    stream_.expires_after(state_->options.http_timeout);
    http::async_write(stream_, *message, [self = shared_from_this(), message](beast::error_code ec, std::size_t) {
      self->on_write(ec, message->need_eof());
    });
  }

  void on_write(beast::error_code ec, bool close) {
    busy_ = false;
    if (ec) return;
    if (close || state_->draining) return do_close();
    do_read();
  }

  void do_close() {
    beast::error_code ec;
    stream_.socket().shutdown(Socket::shutdown_send, ec);
  }

  void close_now() {
    beast::error_code ec;
    stream_.socket().close(ec);
  }

  Stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<ServerState> state_;
  uint64_t id_;
  Peer peer_;
  TokenBucket bucket_;
  std::atomic<bool> authenticated_{false};
  // The calls of the request being answered: admitted, and the last refusal (HTTP status and
  // Retry-After; retry_after_s 0 when none). One request at a time, on the session's strand.
  struct Refusal {
    http::status status = http::status::ok;
    int retry_after_s = 0;
  };
  int admitted_ = 0;
  Refusal refusal_;
  bool busy_ = false;      // a request is being answered
  bool upgraded_ = false;  // the socket went to a WebSocket session
  std::string_view route_ = "other";
};

// ---- connections over the limit ------------------------------------------------------

// Answers 503 with Retry-After and closes gracefully (reading until the client closes,
// bounded in time), so the client sees the status instead of a reset: beyond the connection
// limit, and for every new connection while the daemon drains (the listener stays open until
// the process ends, so a restarting daemon tells clients when to come back).
class RejectedConnection : public std::enable_shared_from_this<RejectedConnection> {
 public:
  enum class Why { ConnectionLimit, Draining };
  RejectedConnection(Socket&& s, Why why) : stream_(std::move(s)), why_(why) {}
  void run() {
    stream_.expires_after(std::chrono::seconds(2));
    const std::string_view response = why_ == Why::Draining ? kDraining : kTooMany;
    net::async_write(stream_, net::buffer(response), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return;
      beast::error_code ignored;
      self->stream_.socket().shutdown(Socket::shutdown_send, ignored);
      self->drain_input();
    });
  }

 private:
  void drain_input() {
    stream_.async_read_some(net::buffer(sink_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (!ec) self->drain_input();
    });
  }
  static constexpr std::string_view kTooMany =
      "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\nRetry-After: 5\r\n"
      "Connection: close\r\nContent-Length: 52\r\n\r\ntoo many connections; close one and try again later\n";
  // The JSON-RPC error a call would get (shuttingDown, -32003); Retry-After as kDrainRetryAfterS.
  static constexpr std::string_view kDrainingBody =
      R"j({"jsonrpc":"2.0","id":null,"error":{"code":-32003,"message":"the daemon is shutting down and takes no )j"
      R"j(new requests","data":{"code":"shuttingDown","hint":"reconnect once it is back (retry after 5 s)"}}})j"
      "\n";
  static constexpr std::string_view kDraining =
      "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: 5\r\n"
      "Connection: close\r\nContent-Length: 202\r\n\r\n"
      R"j({"jsonrpc":"2.0","id":null,"error":{"code":-32003,"message":"the daemon is shutting down and takes no )j"
      R"j(new requests","data":{"code":"shuttingDown","hint":"reconnect once it is back (retry after 5 s)"}}})j"
      "\n";
  static_assert(kDrainingBody.size() == 202, "Content-Length of kDraining");
  Stream stream_;
  Why why_;
  std::array<char, 1024> sink_{};
};

// ---- Listener -----------------------------------------------------------------------

// Who connected, from the accepted socket: the IP address (the per-client limit's key) or,
// over the Unix socket, the process's credentials (for logs and lease holders).
Peer peer_of(Socket& socket, bool unix_socket) {
  Peer p;
  p.unix_socket = unix_socket;
  if (unix_socket) {
    ucred cred{};
    socklen_t len = sizeof cred;
    p.text = ::getsockopt(socket.native_handle(), SOL_SOCKET, SO_PEERCRED, &cred, &len) == 0
                 ? fmt::format("unix socket (uid {}, pid {})", cred.uid, cred.pid)
                 : std::string("unix socket");
    return p;
  }
  beast::error_code ec;
  const auto ep = socket.remote_endpoint(ec);
  const auto address = ec ? std::nullopt : inet_address(ep.data());
  if (!address) {
    p.text = "?";
    return p;
  }
  p.address = address->host;
  p.text = address->to_string();
  return p;
}

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  using Acceptor = net::basic_socket_acceptor<stream_protocol>;

  Listener(net::io_context& io, std::shared_ptr<ServerState> state, bool unix_socket)
      : io_(io),
        acceptor_(net::make_strand(io)),
        retry_(acceptor_.get_executor()),
        state_(std::move(state)),
        unix_socket_(unix_socket) {}

  Result<ListenAddress> open(const ListenAddress& address) {
    beast::error_code ec;
    const auto ip = net::ip::make_address(address.host, ec);
    if (ec) return make_error("listenFailed", fmt::format("{} is not an IP address", address.host));
    const stream_protocol::endpoint endpoint(tcp::endpoint(ip, address.port));
    const auto failed = [&](std::string_view step) {
      return make_error("listenFailed", fmt::format("cannot listen on {} ({}: {})", address.to_string(), step, ec.message()),
                        ec == net::error::address_in_use ? "another program uses that port; choose another with --listen"
                                                         : "check the address with `ip addr`, or choose another with --listen");
    };
    acceptor_.open(endpoint.protocol(), ec);
    if (ec) return failed("open");
    acceptor_.set_option(net::socket_base::reuse_address(true), ec);
    if (ec) return failed("reuse_address");
    if (ip.is_v6()) {
      acceptor_.set_option(net::ip::v6_only(true), ec);  // [::] must not also claim IPv4
      if (ec) return failed("v6_only");
    }
    acceptor_.bind(endpoint, ec);
    if (ec) return failed("bind");
    acceptor_.listen(net::socket_base::max_listen_connections, ec);
    if (ec) return failed("listen");
    const auto local = acceptor_.local_endpoint(ec);
    if (ec) return failed("local_endpoint");
    const auto bound = inet_address(local.data());
    return ListenAddress{address.host, bound ? bound->port : address.port};
  }

  // Creates the Unix socket at `path` with `mode`. A socket file nobody accepts on any more
  // (a daemon that was killed) is replaced; anything else at the path is left alone.
  Result<void> open_unix(const std::string& path, unsigned mode) {
    const auto failed = [&](std::string what, std::string hint) {
      return make_error("listenFailed", fmt::format("unix_socket {}: {}", path, what), std::move(hint));
    };
    if (path.empty() || path.front() != '/') return failed("not an absolute path", "give the socket's full path");
    if (path.size() >= sizeof(sockaddr_un{}.sun_path)) {
      return failed(fmt::format("{} bytes long; a Unix socket's path has at most {}", path.size(),
                                sizeof(sockaddr_un{}.sun_path) - 1),
                    "choose a shorter path (e.g. under /run)");
    }
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0) {
      if (!S_ISSOCK(st.st_mode)) {
        return failed("the path exists and is not a socket; shimmercald replaces only a stale socket there",
                      "remove or rename what is there, or choose another unix_socket");
      }
      if (auto in_use = socket_in_use(path); !in_use) {
        return failed(in_use.error().message, "check the socket's permissions, or choose another unix_socket");
      } else if (*in_use) {
        return failed("another program accepts connections on it (another shimmercald?)",
                      "stop that program, or choose another unix_socket");
      }
      if (::unlink(path.c_str()) != 0) {
        return failed(fmt::format("cannot remove the stale socket: {}", std::strerror(errno)),
                      "check the permissions of its directory");
      }
      state_->log->info("removed the stale socket file {}", path);
    } else if (errno != ENOENT) {
      return failed(std::strerror(errno), "check the path and the permissions of its directories");
    }
    beast::error_code ec;
    acceptor_.open(stream_protocol(AF_UNIX, 0), ec);
    if (ec) return failed(fmt::format("socket: {}", ec.message()), "");
    // bind() creates the file with the process's umask applied: with the umask set to the
    // complement of the mode for that one call, the file never grants more than the mode,
    // not even for the moment before the chmod. Only the daemon's start-up runs now.
    const mode_t previous = ::umask(static_cast<mode_t>(~mode & 0777));
    acceptor_.bind(stream_protocol::endpoint(net::local::stream_protocol::endpoint(path)), ec);
    ::umask(previous);
    if (ec) {
      return failed(fmt::format("bind: {}", ec.message()),
                    "check that the directory exists and is writable by the daemon (RuntimeDirectory= under systemd)");
    }
    if (::chmod(path.c_str(), static_cast<mode_t>(mode)) != 0 || ::lstat(path.c_str(), &st) != 0) {
      const std::string why = std::strerror(errno);
      ::unlink(path.c_str());
      return failed(fmt::format("chmod {:04o}: {}", mode, why), "");
    }
    created_ = CreatedFile{path, st.st_dev, st.st_ino};
    acceptor_.listen(net::socket_base::max_listen_connections, ec);
    if (ec) return failed(fmt::format("listen: {}", ec.message()), "");
    return {};
  }

  // A socket systemd passed, already bound and listening.
  Result<void> adopt(const PassedListener& passed) {
    beast::error_code ec;
    const int family = passed.unix_socket ? AF_UNIX : passed.address.host.find(':') != std::string::npos ? AF_INET6 : AF_INET;
    acceptor_.assign(stream_protocol(family, passed.unix_socket ? 0 : IPPROTO_TCP), passed.fd, ec);
    if (ec) {
      return make_error("listenFailed",
                        fmt::format("cannot use the socket systemd passed as file descriptor {}: {}", passed.fd,
                                    ec.message()),
                        "check the daemon's .socket unit (ListenStream=)");
    }
    return {};
  }

  // The socket file this listener created goes with the daemon, unless another one has been
  // created at the path since (a new daemon's).
  void remove_created_file() {
    if (!created_) return;
    struct stat st {};
    if (::lstat(created_->path.c_str(), &st) == 0 && st.st_dev == created_->dev && st.st_ino == created_->ino) {
      ::unlink(created_->path.c_str());
    }
    created_.reset();
  }

  void run() { net::dispatch(acceptor_.get_executor(), beast::bind_front_handler(&Listener::do_accept, shared_from_this())); }

  void stop() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
      self->retry_.cancel();
    });
  }

 private:
  struct CreatedFile {
    std::string path;
    dev_t dev;
    ino_t ino;
  };

  // Whether a process accepts connections on the socket file at `path`.
  static Result<bool> socket_in_use(const std::string& path) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) return make_error("listenFailed", fmt::format("socket: {}", std::strerror(errno)));
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
    const int rc = ::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a);
    const int error = errno;
    ::close(fd);
    if (rc == 0) return true;
    if (error == ECONNREFUSED || error == ENOENT) return false;
    return make_error("listenFailed", fmt::format("cannot tell whether the socket is in use: {}", std::strerror(error)));
  }

  void do_accept() {
    // Each connection gets its own strand: its handlers never run concurrently.
    acceptor_.async_accept(net::make_strand(io_), beast::bind_front_handler(&Listener::on_accept, shared_from_this()));
  }

  void on_accept(beast::error_code ec, Socket socket) {
    if (!acceptor_.is_open() || ec == net::error::operation_aborted) return;
    if (ec) {
      // Out of file descriptors and the like: log, pause, retry; never spin.
      state_->log->warn("accept failed: {}; retrying in 100 ms", ec.message());
      retry_.expires_after(std::chrono::milliseconds(100));
      retry_.async_wait([self = shared_from_this()](beast::error_code wait_ec) {
        if (!wait_ec) self->do_accept();
      });
      return;
    }
    if (!state_->draining) {
      state_->metrics.connections_total.inc();
      if (!unix_socket_) {
        // Every write is a whole message (a response, a frame); Nagle's algorithm would only
        // hold the next one back until the peer's delayed ACK, 40 ms per pipelined reply.
        beast::error_code nodelay_ec;
        socket.set_option(tcp::no_delay(true), nodelay_ec);
      }
      Peer peer = peer_of(socket, unix_socket_);
      const uint64_t id = state_->next_client_id++;
      if (state_->admit(id, peer)) {
        std::make_shared<HttpSession>(std::move(socket), std::move(peer), id, state_)->run();
      } else {
        std::make_shared<RejectedConnection>(std::move(socket), RejectedConnection::Why::ConnectionLimit)->run();
      }
    } else {
      std::make_shared<RejectedConnection>(std::move(socket), RejectedConnection::Why::Draining)->run();
    }
    do_accept();
  }

  net::io_context& io_;
  Acceptor acceptor_;
  net::steady_timer retry_;
  std::shared_ptr<ServerState> state_;
  bool unix_socket_;
  std::optional<CreatedFile> created_;
};

}  // namespace

// ---- Server -------------------------------------------------------------------------

struct Server::Impl {
  Impl(net::io_context& io_context, std::shared_ptr<ServerState> s) : io(io_context), state(std::move(s)) {}
  net::io_context& io;
  std::shared_ptr<ServerState> state;
  std::vector<std::shared_ptr<Listener>> listeners;
  std::vector<ListenAddress> bound;
  std::vector<std::string> unix_sockets;
};

Server::Server(net::io_context& io, ServerOptions options, const api::Dispatcher& dispatcher, NotificationHub& hub,
               MetricsRegistry& metrics, StaticFiles files, std::string openrpc_json)
    : impl_(std::make_shared<Impl>(io, std::make_shared<ServerState>(std::move(options), dispatcher, hub, metrics,
                                                                       std::move(files), std::move(openrpc_json)))) {
  auto state = impl_->state;
  metrics.gauge_callback("shimmercal_connections", "open connections, by transport",
                         [state] { return double(state->http_clients.load()); }, {{"transport", "http"}});
  metrics.gauge_callback("shimmercal_connections", "open connections, by transport",
                         [state] { return double(state->websocket_clients.load()); }, {{"transport", "websocket"}});
}

Server::~Server() {
  for (auto& l : impl_->listeners) l->remove_created_file();
}

Result<void> Server::start() {
  auto& state = *impl_->state;
  const auto& options = state.options;
  const auto refuse_without_token = [&](const ListenAddress& a) -> Result<void> {
    if (state.token_required() || is_loopback(a)) return {};
    return make_error("tokenRequired",
                      fmt::format("listening on {} would open the daemon to the network without a token", a.to_string()),
                      "set token_file (or token) in the configuration, or listen on 127.0.0.1 / [::1] only");
  };
  if (!options.passed.empty()) {
    // systemd bound them; nothing is accepted before every one has passed the checks.
    for (const auto& p : options.passed) {
      if (!p.unix_socket) {
        if (auto r = refuse_without_token(p.address); !r) return r;
      }
    }
    for (const auto& p : options.passed) {
      auto listener = std::make_shared<Listener>(impl_->io, impl_->state, p.unix_socket);
      if (auto r = listener->adopt(p); !r) return r;
      if (p.unix_socket) impl_->unix_sockets.push_back(p.path);
      else impl_->bound.push_back(p.address);
      impl_->listeners.push_back(std::move(listener));
    }
  } else {
    if (options.listen.empty()) return make_error("invalidConfig", "no listen address", "set listen = 127.0.0.1:8750");
    // Checked before binding, so nothing listens on the network without a token even briefly.
    for (const auto& a : options.listen) {
      if (auto r = refuse_without_token(a); !r) return r;
    }
    std::vector<Error> failures;
    for (const auto& address : options.listen) {
      auto listener = std::make_shared<Listener>(impl_->io, impl_->state, false);
      auto bound = listener->open(address);
      if (!bound) {
        if (options.listen_explicit) return bound.error();
        state.log->warn("{}; continuing without it", bound.error().message);
        failures.push_back(bound.error());
        continue;
      }
      impl_->bound.push_back(*bound);
      impl_->listeners.push_back(std::move(listener));
    }
    if (!options.unix_socket.empty()) {
      auto listener = std::make_shared<Listener>(impl_->io, impl_->state, true);
      if (auto r = listener->open_unix(options.unix_socket, options.unix_socket_mode); !r) return r;
      impl_->unix_sockets.push_back(options.unix_socket);
      impl_->listeners.push_back(std::move(listener));
    }
    if (impl_->listeners.empty()) return failures.front();
  }
  state.policy.emplace(options.allowed_hosts, options.allowed_origins, impl_->bound);
  for (auto& l : impl_->listeners) l->run();
  for (const auto& b : impl_->bound) state.log->info("listening on http://{}/", b.to_string());
  for (const auto& path : impl_->unix_sockets) {
    state.log->info("listening on the Unix socket {}{}", path,
                    options.passed.empty() ? fmt::format(" (mode {:04o})", options.unix_socket_mode) : std::string());
  }
  return {};
}

std::vector<ListenAddress> Server::bound() const { return impl_->bound; }
std::vector<std::string> Server::unix_sockets() const { return impl_->unix_sockets; }

void Server::drain(std::function<void()> done) {
  auto& state = *impl_->state;
  state.draining = true;
  // The listeners stay open: new connections are answered 503 with Retry-After until the
  // process ends.
  for (auto& s : state.sessions()) s->drain();
  // Once the last session has gone, the listeners close too (nothing is left to finish).
  state.when_empty([impl = impl_, done = std::move(done)] {
    for (auto& l : impl->listeners) l->stop();
    net::post(impl->io, done);
  });
}

void Server::close_all() {
  for (auto& s : impl_->state->sessions()) s->force_close();
}

void Server::stopped() { impl_->state->stopped = true; }

ClientCounts Server::clients() const {
  return ClientCounts{impl_->state->websocket_clients.load(), impl_->state->http_clients.load()};
}

bool Server::token_required() const { return impl_->state->token_required(); }
bool Server::token_matches(std::string_view token) const { return impl_->state->token_matches(token); }
const ServerOptions& Server::options() const { return impl_->state->options; }

}  // namespace shimmercal::server
