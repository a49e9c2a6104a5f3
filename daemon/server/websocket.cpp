// The WebSocket session: JSON-RPC over text frames, notifications, the two-class send
// queue, authentication on the first message, and closing (1008 for a client that cannot
// keep up or does not authenticate, 1001 when the daemon drains). Everything runs on the
// session's strand; the hub and asynchronous handlers reach it only by posting there.
#include <fmt/format.h>

#include "daemon/server/beast.hpp"
#include "daemon/server/gathering_socket.hpp"
#include "daemon/server/token_bucket.hpp"

namespace shimmercal::server {
namespace {

class WsSession final : public std::enable_shared_from_this<WsSession>,
                        public api::ClientSession,
                        public api::NotificationChannel,
                        public NotificationHub::Subscriber,
                        public SessionControl {
 public:
  WsSession(Socket&& socket, Peer peer, std::shared_ptr<ServerState> state, bool authenticated)
      : peer_(std::move(peer)),
        state_(std::move(state)),
        ws_(std::move(socket), state_->metrics.ws_gathered_writes),
        id_(state_->next_client_id++),
        queue_(state_->options.send_queue),
        auth_timer_(ws_.get_executor()),
        close_timer_(ws_.get_executor()),
        bucket_(state_->options.rate_limit_per_s, state_->options.rate_limit_burst),
        authenticated_(authenticated) {
    ++state_->websocket_clients;
  }

  ~WsSession() override {
    state_->hub.remove_client(id_);
    --state_->websocket_clients;
    state_->remove_session(id_);
  }

  void run(Request req, bool echo_subprotocol) {
    // Counted toward the connection limits, never evicted for them.
    state_->add_websocket_session(id_, peer_, weak_from_this());
    // Idle and handshake timeouts with keep-alive pings; the tcp_stream's own expiry is
    // not involved because the session owns the raw socket.
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(state_->options.rpc.max_message_bytes);
    ws_.set_option(websocket::stream_base::decorator(
        [server = state_->options.server_header, echo_subprotocol](websocket::response_type& res) {
          res.set(http::field::server, server);
          if (echo_subprotocol) res.set(http::field::sec_websocket_protocol, kSubprotocol);
        }));
    ws_.text(true);
    net::dispatch(ws_.get_executor(), [self = shared_from_this(), req = std::move(req)]() mutable {
      self->ws_.async_accept(req, beast::bind_front_handler(&WsSession::on_accept, self));
    });
  }

  // ---- api::ClientSession ----
  uint64_t client_id() const override { return id_; }
  api::Transport transport() const override { return api::Transport::WebSocket; }
  std::string peer() const override { return peer_.text; }
  bool authenticated() const override { return authenticated_; }
  void set_authenticated() override { authenticated_ = true; }
  Result<void> admit_call() override {
    if (draining_) return state_->shutting_down_error();
    if (!bucket_.try_take()) {
      state_->metrics.rate_limited.inc();
      return state_->rate_limit_error(bucket_.retry_after_s());
    }
    return {};
  }
  api::NotificationChannel* notifications() override { return this; }

  // ---- api::NotificationChannel ----
  Result<std::string> subscribe(const std::string& topic, api::DeliveryClass delivery) override {
    const std::size_t max = state_->options.max_subscriptions;
    if (state_->hub.subscription_count(id_) >= max) {
      return make_error("tooManySubscriptions", fmt::format("this connection already holds {} subscriptions", max),
                        "unsubscribe from one you no longer need");
    }
    std::string id = "s" + std::to_string(next_subscription_++);
    state_->hub.add(id_, id, topic, delivery, weak_from_this());
    return id;
  }
  void activate(const std::string& subscription) override { state_->hub.activate(id_, subscription); }
  bool unsubscribe(const std::string& subscription, api::DeliveryClass delivery) override {
    if (!state_->hub.remove(id_, subscription, delivery)) return false;
    if (delivery == api::DeliveryClass::LiveData) {
      net::post(ws_.get_executor(), [self = shared_from_this(), subscription] { self->queue_.drop_live(subscription); });
    }
    return true;
  }

  // ---- NotificationHub::Subscriber ----
  void deliver(const std::string& subscription, api::DeliveryClass delivery, NotificationHub::Message message) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), subscription, delivery, message = std::move(message)]() mutable {
      if (delivery == api::DeliveryClass::Event) self->enqueue_control(std::move(message));
      else self->enqueue_live(subscription, std::move(message));
    });
  }

  // ---- SessionControl ----
  void drain() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      self->draining_ = true;
      self->maybe_finish_drain();
    });
  }
  void force_close() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] { self->teardown(); });
  }

 private:
  void on_accept(beast::error_code ec) {
    if (ec) {
      state_->log->debug("websocket handshake with {} failed: {}", peer_.text, ec.message());
      return;
    }
    state_->log->debug("websocket client {} connected from {}", id_, peer_.text);
    accepted_ = true;
    if (!authenticated_) {
      auth_timer_.expires_after(state_->options.auth_timeout);
      auth_timer_.async_wait([self = shared_from_this()](beast::error_code wait_ec) {
        if (wait_ec || self->authenticated_) return;
        self->state_->metrics.ws_auth_closes.inc();
        self->begin_close(websocket::close_code::policy_error, "authentication timeout: call auth.login first", true);
      });
    }
    if (draining_) maybe_finish_drain();
    do_read();
  }

  void do_read() {
    reading_ = true;
    ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    reading_ = false;
    if (ec) {
      // Beast answers a client's close frame itself and closes with 1009 on an oversize
      // message; either way the connection is over.
      if (ec == websocket::error::message_too_big) {
        state_->metrics.refused_too_large.inc();
        state_->log->info("websocket client {}: message over {} bytes, closed (1009)", id_,
                          state_->options.rpc.max_message_bytes);
      }
      end();
      return;
    }
    std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    if (!close_decided_) handle_message(std::move(text));
    // Back-pressure: with max_in_flight requests awaiting replies, stop reading until one
    // completes. While closing, keep reading: the close handshake needs it.
    if (close_decided_ || in_flight_ < state_->options.max_in_flight) do_read();
  }

  void handle_message(std::string text) {
    const bool first = !got_message_;
    got_message_ = true;
    ++in_flight_;
    state_->dispatcher.handle(text, shared_from_this(), [self = shared_from_this(), first](api::Reply r) {
      if (self->state_->stopped) return;
      net::post(self->ws_.get_executor(),
                [self, first, r = std::move(r)]() mutable { self->on_reply(std::move(r), first); });
    });
  }

  void on_reply(api::Reply r, bool first) {
    --in_flight_;
    if (!r.text.empty()) enqueue_control(std::make_shared<const std::string>(std::move(r.text)));
    // Now that the reply is queued ahead of them, subscriptions may start delivering.
    for (auto& hook : r.after_queued) hook();
    if (first && !authenticated_) {
      // The first message had to authenticate: the reply (unauthorized) goes out, then 1008.
      state_->metrics.ws_auth_closes.inc();
      begin_close(websocket::close_code::policy_error, "authentication required: call auth.login first", false);
    }
    if (!reading_ && !ended_ && !close_started_) do_read();
    maybe_finish_drain();
  }

  void enqueue_control(NotificationHub::Message message) {
    if (close_decided_ || ended_) return;
    if (!queue_.push_control(std::move(message))) {
      // Responses and events are never dropped; a client that lets them pile up is closed.
      state_->metrics.ws_slow_closes.inc();
      state_->log->warn("websocket client {} ({}) is too slow: {} messages / {} bytes unsent; closing (1008)", id_, peer_.text,
                        queue_.control_count(), queue_.control_bytes());
      begin_close(websocket::close_code::policy_error, "client is too slow", true);
      return;
    }
    write_next();
  }

  void enqueue_live(const std::string& subscription, NotificationHub::Message message) {
    if (close_decided_ || ended_) return;
    if (queue_.push_live(subscription, std::move(message))) state_->metrics.ws_live_coalesced.inc();
    write_next();
  }

  void write_next() {
    if (writing_ || close_started_ || ended_) return;
    auto next = queue_.pop();
    if (!next) {
      ws_.next_layer().set_more_follows(false);
      if (close_decided_) start_close();
      return;
    }
    writing_ = std::move(next->message);
    writing_live_ = next->live;
    // Messages queued together leave in one socket write (gathering_socket.hpp), a batch at
    // a time (send_queue.hpp).
    ws_.next_layer().set_more_follows(next->batch_continues);
    ws_.async_write(net::buffer(*writing_), beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_.reset();
    if (ec) {
      teardown();
      return;
    }
    (writing_live_ ? state_->metrics.ws_sent_live : state_->metrics.ws_sent_control).inc();
    write_next();
    maybe_finish_drain();
  }

  // Decides to close. `discard` drops what is queued (a slow client); otherwise the queue
  // is flushed first (drain). The close frame follows the write in flight, if any; a
  // client that reads nothing at all is cut off after slow_close_timeout.
  void begin_close(websocket::close_code code, std::string reason, bool discard) {
    if (close_decided_ || ended_) return;
    close_decided_ = true;
    close_reason_ = websocket::close_reason(code, reason);
    if (discard) queue_.clear();
    close_timer_.expires_after(state_->options.slow_close_timeout);
    close_timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec && !self->ended_) {
        self->state_->log->info("websocket client {} did not complete the close in time; dropping it", self->id_);
        self->teardown();
      }
    });
    write_next();
  }

  void start_close() {
    if (close_started_ || ended_) return;
    close_started_ = true;
    auth_timer_.cancel();
    ws_.async_close(close_reason_, [self = shared_from_this()](beast::error_code) {
      // The pending read completes once the client's close frame arrives.
    });
    if (!reading_) do_read();
  }

  void maybe_finish_drain() {
    if (!draining_ || !accepted_ || close_decided_ || in_flight_ > 0) return;
    begin_close(websocket::close_code::going_away, "the daemon is shutting down", false);
  }

  void teardown() {
    if (ended_) return;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).close(ec);
  }

  void end() {
    ended_ = true;
    auth_timer_.cancel();
    close_timer_.cancel();
    state_->hub.remove_client(id_);
  }

  Peer peer_;
  std::shared_ptr<ServerState> state_;
  websocket::stream<GatheringSocket> ws_;
  uint64_t id_;
  beast::flat_buffer buffer_;
  SendQueue queue_;
  NotificationHub::Message writing_;  // the message being written, kept alive until done
  bool writing_live_ = false;
  net::steady_timer auth_timer_;
  net::steady_timer close_timer_;
  TokenBucket bucket_;
  std::atomic<bool> authenticated_;
  std::atomic<uint64_t> next_subscription_{1};
  websocket::close_reason close_reason_;
  std::size_t in_flight_ = 0;
  bool accepted_ = false;  // the handshake completed; closing needs it
  bool got_message_ = false;
  bool reading_ = false;
  bool draining_ = false;
  bool close_decided_ = false;
  bool close_started_ = false;
  bool ended_ = false;
};

}  // namespace

void start_websocket_session(std::shared_ptr<ServerState> state, Socket socket, Peer peer, Request request,
                             bool authenticated, bool echo_subprotocol) {
  std::make_shared<WsSession>(std::move(socket), std::move(peer), std::move(state), authenticated)
      ->run(std::move(request), echo_subprotocol);
}

}  // namespace shimmercal::server
