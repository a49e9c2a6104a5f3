// The Asio-driven libmosquitto client (mqtt_link.hpp). Everything that touches the mosquitto
// handle runs on one strand, except mosquitto_connect_async, which runs on the blocking worker
// while the strand leaves the handle alone (state Connecting).
#include "daemon/mqtt/mqtt_link.hpp"

#include <fmt/format.h>
#include <mosquitto.h>
#include <mqtt_protocol.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <deque>
#include <map>
#include <mutex>
#include <random>

#include <spdlog/spdlog.h>

namespace shimmercal::mqtt {

namespace net = boost::asio;
using error_code = boost::system::error_code;

namespace {

// The socket's send buffer: what the kernel holds for a broker that stops reading. Small, so
// that the bound on unwritten messages (not the kernel) decides what waits and what is dropped.
constexpr int kSendBufferBytes = 64 * 1024;
// Reads of one wake-up before the strand lets other handlers run.
constexpr int kMaxReadsPerWakeup = 256;
constexpr const char* kDroppedHelp =
    "MQTT messages dropped, by reason (queueFull: the broker does not take them as fast as they come; "
    "disconnected: no broker; connectionLost: unwritten when the link broke)";

void init_library() {
  static std::once_flag once;
  std::call_once(once, [] { mosquitto_lib_init(); });
}

std::string mosq_error(int rc) {
  if (rc == MOSQ_ERR_ERRNO) return std::strerror(errno);
  return mosquitto_strerror(rc);
}

}  // namespace

struct Link::Impl : std::enable_shared_from_this<Impl> {
  enum class State { Idle, Connecting, AwaitingConnack, Connected, Stopping, Stopped };

  Impl(net::io_context& io, LinkOptions o, api::BlockingRunner runner, server::MetricsRegistry& m)
      : strand(net::make_strand(io)),
        descriptor(strand),
        misc_timer(strand),
        retry_timer(strand),
        connack_timer(strand),
        options(std::move(o)),
        connect_runner(std::move(runner)),
        log(spdlog::default_logger()->clone("mqtt")),
        connects(m.counter("shimmercal_mqtt_connects_total", "accepted connections to the MQTT broker")),
        written(m.counter("shimmercal_mqtt_written_total", "MQTT messages written to the broker's socket")),
        dropped_full(m.counter("shimmercal_mqtt_dropped_total", kDroppedHelp, {{"reason", "queueFull"}})),
        dropped_down(m.counter("shimmercal_mqtt_dropped_total", kDroppedHelp, {{"reason", "disconnected"}})),
        dropped_lost(m.counter("shimmercal_mqtt_dropped_total", kDroppedHelp, {{"reason", "connectionLost"}})),
        coalesced(m.counter("shimmercal_mqtt_retained_coalesced_total",
                            "retained MQTT state replaced by a newer value before it was written")) {
    init_library();
    m.gauge_callback("shimmercal_mqtt_connected", "1 while connected to the MQTT broker",
                     [g = gauges] { return g->connected.load() ? 1.0 : 0.0; });
    m.gauge_callback("shimmercal_mqtt_unwritten", "MQTT messages queued and not yet written to the broker's socket",
                     [g = gauges] { return double(g->unwritten.load()); });
    backoff = options.backoff_min;
  }

  ~Impl() {
    if (mosq) mosquitto_destroy(mosq);
  }

  // ---- set-up -----------------------------------------------------------------------

  Result<void> create() {
    mosq = mosquitto_new(options.client_id.c_str(), true, this);
    if (!mosq) return make_error("mqttUnavailable", "cannot create the MQTT client", "out of memory?");
    mosquitto_int_option(mosq, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V5);
    mosquitto_int_option(mosq, MOSQ_OPT_TCP_NODELAY, 1);
    if (!options.username.empty()) {
      mosquitto_username_pw_set(mosq, options.username.c_str(),
                                options.password.empty() ? nullptr : options.password.c_str());
    }
    if (options.url.tls) {
      if (const int rc = mosquitto_tls_set(mosq, options.ca_file.c_str(), nullptr, nullptr, nullptr, nullptr);
          rc != MOSQ_ERR_SUCCESS) {
        return make_error("invalidConfig", fmt::format("mqtt_ca_file {}: {}", options.ca_file, mosq_error(rc)),
                          "give a readable PEM file of the CA that signed the broker's certificate");
      }
    }
    if (!options.will_topic.empty()) {
      mosquitto_will_set_v5(mosq, options.will_topic.c_str(), int(options.will_payload.size()),
                            options.will_payload.data(), 1, true, nullptr);
    }
    // libmosquitto's own words (OpenSSL's reason for a refused certificate among them); from
    // the worker during a connect, else from the strand.
    mosquitto_log_callback_set(mosq, [](mosquitto*, void* self, int level, const char* text) {
      auto& l = *static_cast<Impl*>(self)->log;
      if (level & (MOSQ_LOG_ERR | MOSQ_LOG_WARNING)) l.warn("libmosquitto: {}", text);
      else l.debug("libmosquitto: {}", text);
    });
    mosquitto_connect_v5_callback_set(mosq, [](mosquitto*, void* self, int rc, int, const mosquitto_property*) {
      auto* impl = static_cast<Impl*>(self);
      ++impl->callback_depth;
      impl->on_connack(rc);
      --impl->callback_depth;
    });
    mosquitto_publish_v5_callback_set(mosq, [](mosquitto*, void* self, int, int, const mosquitto_property*) {
      auto* impl = static_cast<Impl*>(self);
      ++impl->callback_depth;
      impl->on_written();
      --impl->callback_depth;
    });
    mosquitto_message_v5_callback_set(
        mosq, [](mosquitto*, void* self, const mosquitto_message* m, const mosquitto_property* props) {
          auto* impl = static_cast<Impl*>(self);
          ++impl->callback_depth;
          impl->on_incoming(m, props);
          --impl->callback_depth;
        });
    return {};
  }

  // ---- connecting ---------------------------------------------------------------------

  void connect() {
    if (state == State::Stopping || state == State::Stopped) return;
    state = State::Connecting;
    auto job = [self = shared_from_this()] {
      // Blocking: the DNS lookup of a name (a numeric address returns at once). The TCP
      // connect is non-blocking; CONNECT is queued and written once the socket is writable.
      const int rc = mosquitto_connect_async(self->mosq, self->options.url.host.c_str(), self->options.url.port,
                                             self->options.keepalive_s);
      const int err = errno;
      net::post(self->strand, [self, rc, err] { self->connect_started(rc, err); });
    };
    if (connect_runner) connect_runner(std::move(job));
    else job();
  }

  void connect_started(int rc, int err) {
    if (state == State::Stopping || state == State::Stopped) {
      stop_now();
      return;
    }
    if (rc != MOSQ_ERR_SUCCESS) {
      errno = err;
      const std::string what = rc == MOSQ_ERR_TLS ? std::string(" (is mqtt_ca_file the CA that signed the broker's "
                                                                "certificate, and the URL's host in that certificate?)")
                                                  : std::string();
      give_up_connection(fmt::format("connecting to {} failed: {}{}", options.url.to_string(), mosq_error(rc), what));
      return;
    }
    const int fd = mosquitto_socket(mosq);
    if (fd < 0) {
      give_up_connection("connecting: libmosquitto has no socket");
      return;
    }
    ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &kSendBufferBytes, sizeof kSendBufferBytes);
    // A duplicate of libmosquitto's descriptor: libmosquitto closes its own when the link
    // breaks, ours stays registered with the reactor until we close it, so a reused number
    // can never be confused with this socket.
    error_code ec;
    descriptor.assign(::dup(fd), ec);
    if (ec) {
      give_up_connection("connecting: " + ec.message());
      return;
    }
    state = State::AwaitingConnack;
    connack_timer.expires_after(options.connack_timeout);
    connack_timer.async_wait([self = shared_from_this(), generation = generation](const error_code& e) {
      if (e || generation != self->generation || self->state != State::AwaitingConnack) return;
      self->give_up_connection(fmt::format("no CONNACK from {} within {} ms", self->options.url.to_string(),
                                           self->options.connack_timeout.count()));
    });
    after_io();
    arm_misc();
  }

  void on_connack(int rc) {
    connack_timer.cancel();
    if (rc != 0) {
      // Refused (bad credentials, not authorised): retried with backoff, as the broker's
      // configuration may be fixed meanwhile.
      refused_reason = fmt::format("the broker refused the connection: {}", mosquitto_reason_string(rc));
      return;  // the broker closes the connection; the read sees it
    }
    state = State::Connected;
    gauges->connected = true;
    connects.inc();
    backoff = options.backoff_min;
    log->info("connected to {} as {}", options.url.to_string(), options.client_id);
    for (const auto& [filter, no_local] : subscriptions) {
      mosquitto_subscribe_v5(mosq, nullptr, filter.c_str(), 1, no_local ? MQTT_SUB_OPT_NO_LOCAL : 0, nullptr);
    }
    if (connected_handler) connected_handler();
    pump();
  }

  // The connection is gone (or never came): drop what was unwritten, retry after a backoff.
  void give_up_connection(const std::string& why) {
    ++generation;
    const bool was_connected = state == State::Connected;
    gauges->connected = false;
    connack_timer.cancel();
    error_code ec;
    descriptor.close(ec);
    reading = writing = false;
    dropped_lost.inc(unwritten);
    unwritten = 0;
    for (auto& [topic, payload] : retained_sent) retained_pending.try_emplace(topic, std::move(payload));
    retained_sent.clear();
    control.clear();
    update_unwritten_total();
    if (state == State::Stopping || state == State::Stopped) {
      stop_now();
      return;
    }
    const std::string reason = refused_reason.empty() ? why : refused_reason;
    refused_reason.clear();
    if (was_connected) log->warn("lost the broker {}: {}; reconnecting", options.url.to_string(), reason);
    else log->warn("{}; retrying in {} ms", reason, backoff.count());
    state = State::Idle;
    // Jitter spreads the reconnections of a lab's daemons after a broker restart.
    std::uniform_int_distribution<long> jitter(0, backoff.count() / 4);
    retry_timer.expires_after(backoff + std::chrono::milliseconds(jitter(rng)));
    backoff = std::min(options.backoff_max, backoff * 2);
    retry_timer.async_wait([self = shared_from_this()](const error_code& e) {
      if (!e) self->connect();
    });
  }

  // ---- the event loop's side of libmosquitto --------------------------------------------

  bool readable_now() {
    pollfd p{descriptor.native_handle(), POLLIN, 0};
    if (::poll(&p, 1, 0) > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR))) return true;
    // TLS: records already read from the socket may hold more packets.
    if (options.url.tls) {
      if (auto* ssl = static_cast<SSL*>(mosquitto_ssl_get(mosq)); ssl && SSL_pending(ssl) > 0) return true;
    }
    return false;
  }

  // The descriptor is edge-triggered in Asio's reactor: read until nothing is left before
  // waiting again, and write speculatively before waiting for writability.
  void on_readable() {
    reading = false;
    if (!descriptor.is_open()) return;
    for (int i = 0; i < kMaxReadsPerWakeup; ++i) {
      const int rc = mosquitto_loop_read(mosq, 1);
      if (rc != MOSQ_ERR_SUCCESS) return give_up_connection(lost_text(rc));
      if (!descriptor.is_open() || !readable_now()) break;
    }
    after_io();
  }

  void on_writable() {
    writing = false;
    if (!descriptor.is_open()) return;
    const int rc = mosquitto_loop_write(mosq, 1);
    if (rc != MOSQ_ERR_SUCCESS) return give_up_connection(lost_text(rc));
    after_io();
  }

  std::string lost_text(int rc) const {
    return rc == MOSQ_ERR_CONN_LOST || rc == MOSQ_ERR_NO_CONN ? std::string("the connection closed") : mosq_error(rc);
  }

  // After every call into libmosquitto: write what it wants written, wait for what is next.
  void after_io() {
    if (callback_depth > 0 || !descriptor.is_open()) return;
    // libmosquitto closes its socket itself on some failures (a keep-alive that expired).
    if (mosquitto_socket(mosq) < 0) return give_up_connection("the connection closed");
    if (mosquitto_want_write(mosq) && !writing) {
      const int rc = mosquitto_loop_write(mosq, 1);
      if (rc != MOSQ_ERR_SUCCESS) return give_up_connection(lost_text(rc));
      if (!descriptor.is_open()) return;
      if (mosquitto_want_write(mosq)) {
        writing = true;
        descriptor.async_wait(net::posix::descriptor_base::wait_write,
                              [self = shared_from_this(), g = generation](const error_code& e) {
                                if (e || g != self->generation) return;
                                self->on_writable();
                              });
      }
    }
    if (!reading && descriptor.is_open()) {
      if (readable_now()) {
        // Data waiting already: no new edge will announce it.
        net::post(strand, [self = shared_from_this(), g = generation] {
          if (g == self->generation) self->on_readable();
        });
        reading = true;
        return;
      }
      reading = true;
      descriptor.async_wait(net::posix::descriptor_base::wait_read,
                            [self = shared_from_this(), g = generation](const error_code& e) {
                              if (e || g != self->generation) return;
                              self->on_readable();
                            });
    }
  }

  void arm_misc() {
    misc_timer.expires_after(std::chrono::seconds(1));
    misc_timer.async_wait([self = shared_from_this(), g = generation](const error_code& e) {
      if (e || g != self->generation || !self->descriptor.is_open()) return;
      // Keep-alive: PINGREQ when due, and the link given up when the broker stays silent.
      const int rc = mosquitto_loop_misc(self->mosq);
      if (rc != MOSQ_ERR_SUCCESS) return self->give_up_connection("the broker stopped answering (keep-alive)");
      // A PINGREQ may be waiting; and TLS records may hold packets no edge announced.
      self->after_io();
      self->arm_misc();
    });
  }

  // ---- publishing ---------------------------------------------------------------------

  void update_unwritten_total() {
    gauges->unwritten = unwritten + control.size() + retained_pending.size();
  }

  // One publish handed to libmosquitto (counted until its on_publish).
  bool send(const std::string& topic, const std::string& payload, bool retain, const std::string& correlation) {
    mosquitto_property* props = nullptr;
    if (!correlation.empty()) {
      mosquitto_property_add_binary(&props, MQTT_PROP_CORRELATION_DATA, correlation.data(),
                                    static_cast<uint16_t>(std::min<std::size_t>(correlation.size(), 65535)));
    }
    ++unwritten;  // before the call: on_publish may run inside it
    const int rc = mosquitto_publish_v5(mosq, nullptr, topic.c_str(), int(payload.size()), payload.data(),
                                        retain ? 1 : 0, retain, props);
    mosquitto_property_free_all(&props);
    if (rc != MOSQ_ERR_SUCCESS) {
      --unwritten;
      log->debug("publish to {} failed: {}", topic, mosq_error(rc));
      return false;
    }
    return true;
  }

  void on_written() {
    if (unwritten > 0) --unwritten;
    written.inc();
    // Retained state stays "sent" until the link breaks or it is replaced: a broker restart
    // gets it again through on_connected.
    pump();
  }

  // Moves waiting retained state and control messages into libmosquitto while there is room.
  void pump() {
    if (state != State::Connected) return update_unwritten_total();
    if (pumping) return;  // on_publish of a send() below
    pumping = true;
    while (unwritten < options.max_queued && !retained_pending.empty()) {
      auto node = retained_pending.extract(retained_pending.begin());
      if (!send(node.key(), node.mapped(), true, {})) break;
      retained_sent.insert_or_assign(node.key(), std::move(node.mapped()));
    }
    while (unwritten < options.max_queued && !control.empty()) {
      auto [topic, payload, correlation] = std::move(control.front());
      control.pop_front();
      send(topic, payload, false, correlation);
    }
    pumping = false;
    update_unwritten_total();
    after_io();
  }

  void publish(std::string topic, std::string payload, MessageClass cls, std::string correlation) {
    switch (cls) {
      case MessageClass::Retained: {
        auto [it, inserted] = retained_pending.insert_or_assign(std::move(topic), std::move(payload));
        if (!inserted) coalesced.inc();
        (void)it;
        pump();
        return;
      }
      case MessageClass::Control:
        if (state != State::Connected) return dropped_down.inc();
        if (control.size() + unwritten >= options.max_queued) return dropped_full.inc();
        control.emplace_back(std::move(topic), std::move(payload), std::move(correlation));
        pump();
        return;
      case MessageClass::Data:
        if (state != State::Connected) return dropped_down.inc();
        if (unwritten >= options.max_queued || !control.empty() || !retained_pending.empty()) return dropped_full.inc();
        send(topic, payload, false, {});
        update_unwritten_total();
        after_io();
        return;
    }
  }

  // ---- receiving ----------------------------------------------------------------------

  void on_incoming(const mosquitto_message* m, const mosquitto_property* props) {
    if (!message_handler) return;
    Message msg;
    msg.topic = m->topic;
    if (m->payloadlen > 0) msg.payload.assign(static_cast<const char*>(m->payload), std::size_t(m->payloadlen));
    msg.retained = m->retain;
    for (const mosquitto_property* p = props; p; p = mosquitto_property_next(p)) {
      const int id = mosquitto_property_identifier(p);
      if (id == MQTT_PROP_RESPONSE_TOPIC) {
        char* value = nullptr;
        if (mosquitto_property_read_string(p, MQTT_PROP_RESPONSE_TOPIC, &value, false) && value) {
          msg.response_topic = value;
          std::free(value);
        }
      } else if (id == MQTT_PROP_CORRELATION_DATA) {
        void* value = nullptr;
        uint16_t len = 0;
        if (mosquitto_property_read_binary(p, MQTT_PROP_CORRELATION_DATA, &value, &len, false) && value) {
          msg.correlation_data.assign(static_cast<const char*>(value), len);
          std::free(value);
        }
      } else if (id == MQTT_PROP_USER_PROPERTY) {
        char *name = nullptr, *value = nullptr;
        if (mosquitto_property_read_string_pair(p, MQTT_PROP_USER_PROPERTY, &name, &value, false) && name && value) {
          msg.user_properties.emplace_back(name, value);
        }
        std::free(name);
        std::free(value);
      }
    }
    message_handler(msg);
  }

  // ---- stopping -----------------------------------------------------------------------

  void stop(std::chrono::milliseconds flush_timeout, std::function<void()> done) {
    stop_done = std::move(done);
    const bool connected_now = state == State::Connected;
    retry_timer.cancel();
    if (!connected_now) {
      // Connecting: connect_started() finishes the stop when the worker returns.
      if (state == State::Connecting) state = State::Stopping;
      else stop_now();
      return;
    }
    state = State::Stopping;
    stop_deadline = std::chrono::steady_clock::now() + flush_timeout;
    flush_then_disconnect();
  }

  void flush_then_disconnect() {
    if (descriptor.is_open() && unwritten > 0 && std::chrono::steady_clock::now() < stop_deadline) {
      after_io();
      misc_timer.expires_after(std::chrono::milliseconds(10));
      misc_timer.async_wait([self = shared_from_this()](const error_code& e) {
        if (!e) self->flush_then_disconnect();
      });
      return;
    }
    if (descriptor.is_open()) {
      mosquitto_disconnect_v5(mosq, MQTT_RC_NORMAL_DISCONNECTION, nullptr);
      mosquitto_loop_write(mosq, 1);
    }
    stop_now();
  }

  void stop_now() {
    ++generation;
    state = State::Stopped;
    gauges->connected = false;
    error_code ec;
    descriptor.close(ec);
    misc_timer.cancel();
    retry_timer.cancel();
    connack_timer.cancel();
    if (auto done = std::move(stop_done)) {
      stop_done = nullptr;
      done();
    }
  }

  net::strand<net::io_context::executor_type> strand;
  net::posix::stream_descriptor descriptor;
  net::steady_timer misc_timer, retry_timer, connack_timer;
  LinkOptions options;
  api::BlockingRunner connect_runner;
  std::shared_ptr<spdlog::logger> log;
  server::Counter& connects;
  server::Counter& written;
  server::Counter& dropped_full;
  server::Counter& dropped_down;
  server::Counter& dropped_lost;
  server::Counter& coalesced;

  mosquitto* mosq = nullptr;
  State state = State::Idle;
  uint64_t generation = 0;  // bumped whenever the socket goes; stale handlers ignore themselves
  bool reading = false, writing = false;
  // Read by /metrics from other threads, and possibly after the link is gone.
  struct Gauges {
    std::atomic<bool> connected{false};
    std::atomic<std::size_t> unwritten{0};
  };
  std::shared_ptr<Gauges> gauges = std::make_shared<Gauges>();
  int callback_depth = 0;  // inside a libmosquitto callback: no loop_* calls from there
  bool pumping = false;
  std::size_t unwritten = 0;  // handed to libmosquitto, on_publish not yet seen
  std::map<std::string, std::string> retained_pending;  // topic -> latest payload, not yet handed over
  std::map<std::string, std::string> retained_sent;     // what a reconnection hands over again
  std::deque<std::tuple<std::string, std::string, std::string>> control;  // topic, payload, correlation
  std::vector<std::pair<std::string, bool>> subscriptions;
  std::function<void()> connected_handler;
  std::function<void(const Message&)> message_handler;
  std::chrono::milliseconds backoff;
  std::string refused_reason;
  std::mt19937 rng{std::random_device{}()};
  std::chrono::steady_clock::time_point stop_deadline;
  std::function<void()> stop_done;
};

Link::Link(net::io_context& io, LinkOptions options, api::BlockingRunner connect_runner,
           server::MetricsRegistry& metrics)
    : impl_(std::make_shared<Impl>(io, std::move(options), std::move(connect_runner), metrics)) {}

Link::~Link() = default;

void Link::on_connected(std::function<void()> handler) {
  net::post(impl_->strand, [impl = impl_, h = std::move(handler)]() mutable { impl->connected_handler = std::move(h); });
}

void Link::on_message(std::function<void(const Message&)> handler) {
  net::post(impl_->strand, [impl = impl_, h = std::move(handler)]() mutable { impl->message_handler = std::move(h); });
}

void Link::start() {
  net::post(impl_->strand, [impl = impl_] {
    if (auto r = impl->create(); !r) {
      impl->log->error("MQTT is off: {} ({})", r.error().message, r.error().hint);
      impl->state = Impl::State::Stopped;
      return;
    }
    impl->connect();
  });
}

void Link::stop(std::chrono::milliseconds flush_timeout, std::function<void()> done) {
  net::post(impl_->strand, [impl = impl_, flush_timeout, done = std::move(done)]() mutable {
    impl->stop(flush_timeout, std::move(done));
  });
}

void Link::publish(std::string topic, std::string payload, MessageClass cls, std::string correlation_data) {
  net::post(impl_->strand, [impl = impl_, topic = std::move(topic), payload = std::move(payload), cls,
                            correlation = std::move(correlation_data)]() mutable {
    if (impl->state == Impl::State::Stopping || impl->state == Impl::State::Stopped) return;
    impl->publish(std::move(topic), std::move(payload), cls, std::move(correlation));
  });
}

void Link::subscribe(std::string filter, bool no_local) {
  net::post(impl_->strand, [impl = impl_, filter = std::move(filter), no_local] {
    impl->subscriptions.emplace_back(filter, no_local);
    if (impl->state == Impl::State::Connected)
      mosquitto_subscribe_v5(impl->mosq, nullptr, filter.c_str(), 1, no_local ? MQTT_SUB_OPT_NO_LOCAL : 0, nullptr);
    impl->after_io();
  });
}

bool Link::connected() const { return impl_->gauges->connected.load(); }

}  // namespace shimmercal::mqtt
