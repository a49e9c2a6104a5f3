// The lab bridge (lab_bridge.hpp): daemon state -> lab topics, and JSON-RPC over MQTT 5.
#include "daemon/mqtt/lab_bridge.hpp"

#include <fmt/format.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <map>
#include <mutex>
#include <set>

#include "api/calibration_methods.hpp"
#include "api/device_methods.hpp"
#include "api/errors.hpp"
#include "api/jsonrpc.hpp"
#include "core/sensors/sensors.hpp"
#include <spdlog/spdlog.h>
#include "daemon/server/token_bucket.hpp"

namespace shimmercal::mqtt {

namespace net = boost::asio;
using error_code = boost::system::error_code;
using nlohmann::json;

namespace {

// The hub's client id of the bridge's own subscriptions; the server numbers its connections
// from 1 upwards, so the top of the range is never one of theirs.
constexpr uint64_t kHubClientId = ~uint64_t(0);
// MQTT RPC sessions get client ids from here on (leases name them; never a server connection's).
constexpr uint64_t kFirstSessionId = uint64_t(1) << 62;

// The result of a notification as the hub wraps it ({"jsonrpc":"2.0","method":M,"params":
// {"subscription":S,"result":R}}, api::make_subscription_notification), cut out as text so a
// data batch is not parsed again.
std::string_view result_of(const std::string& notification) {
  constexpr std::string_view key = R"(,"result":)";
  const auto at = notification.find(key);
  if (at == std::string::npos || notification.size() < at + key.size() + 2) return {};
  return std::string_view(notification).substr(at + key.size(), notification.size() - at - key.size() - 2);
}

// One requester (a response topic) as the dispatcher sees it: authenticated by the token of
// each request, with its own rate budget, no push channel (events and data are topics here).
class MqttSession final : public api::ClientSession {
 public:
  MqttSession(uint64_t id, std::string peer, double rate, double burst)
      : id_(id), peer_(std::move(peer)), bucket_(rate, burst) {}
  uint64_t client_id() const override { return id_; }
  // Request/response without notifications: what the dispatcher and the methods treat as HTTP.
  api::Transport transport() const override { return api::Transport::Http; }
  std::string peer() const override { return peer_; }
  bool authenticated() const override { return true; }  // the token was checked per request
  void set_authenticated() override {}
  Result<void> admit_call() override {
    if (bucket_.try_take()) return {};
    return make_error("rateLimited", fmt::format("more than {} calls a second from {}", bucket_.rate_per_s(), peer_),
                      fmt::format("wait {} s, or slow down", bucket_.retry_after_s()));
  }
  api::NotificationChannel* notifications() override { return nullptr; }

 private:
  uint64_t id_;
  std::string peer_;
  server::TokenBucket bucket_;
};

}  // namespace

struct LabBridge::Impl : std::enable_shared_from_this<Impl> {
  // The hub hands notifications over with its lock held: post them onto the bridge's strand.
  class Tap final : public server::NotificationHub::Subscriber {
   public:
    explicit Tap(std::weak_ptr<Impl> impl) : impl_(std::move(impl)) {}
    void deliver(const std::string& subscription, api::DeliveryClass, server::NotificationHub::Message m) override {
      auto impl = impl_.lock();
      if (!impl) return;
      if (subscription == "events") {
        net::post(impl->strand, [impl, m = std::move(m)] { impl->on_event(*m); });
      } else {
        // Data: straight to the link (which posts onto its own strand), no detour.
        const auto it = impl->data_topics.find(subscription);
        if (it != impl->data_topics.end()) impl->link.publish(it->second, std::string(result_of(*m)), MessageClass::Data);
      }
    }

   private:
    std::weak_ptr<Impl> impl_;
  };

  struct Session {
    std::shared_ptr<MqttSession> session;
    std::chrono::steady_clock::time_point last_call;
  };

  Impl(net::io_context& io, Link& l, api::DeviceService& d, api::CalibrationService& c, api::StreamService& st,
       server::NotificationHub& h, const api::Dispatcher& disp, server::MetricsRegistry& m, BridgeOptions o)
      : strand(net::make_strand(io)),
        device_timer(strand),
        sweep_timer(strand),
        link(l),
        devices(d),
        calibration(c),
        streams(st),
        hub(h),
        dispatcher(disp),
        metrics(m),
        options(std::move(o)),
        log(spdlog::default_logger()->clone("mqtt")) {
    for (const auto& s : options.data) {
      data_topics.emplace("data/" + s.device, options.topics.data(s.device));
    }
  }

  server::Counter& rpc_counter(const std::string& outcome) {
    return metrics.counter("shimmercal_mqtt_rpc_requests_total",
                           "JSON-RPC requests received over MQTT, by outcome (dispatched, unauthorized: no or a "
                           "wrong token, noResponseTopic: nowhere to answer)",
                           {{"outcome", outcome}});
  }

  void start() {
    tap = std::make_shared<Tap>(weak_from_this());
    hub.add(kHubClientId, "events", api::events_topic(""), api::DeliveryClass::Event, tap);
    hub.activate(kHubClientId, "events");
    link.on_message([self = shared_from_this()](const Message& m) {
      // On the link's strand; the bridge's state lives on its own.
      net::post(self->strand, [self, m] { self->on_message(m); });
    });
    link.on_connected([self = shared_from_this()] { net::post(self->strand, [self] { self->republish(); }); });
    // Our own retained device topics come back once per connection: any that is no longer a
    // device (removed while the daemon was away) is cleared.
    link.subscribe(options.topics.devices_filter(), true);
    if (options.rpc) link.subscribe(options.topics.rpc(), false);
    if (options.directory) {
      // Every host's retained state, ours included (no_local off), for lab.hosts.
      options.directory->enable(options.topics.prefix);
      link.subscribe(options.topics.prefix + "/+/status", false);
      link.subscribe(options.topics.prefix + "/+/devices/+", false);
    }
    else log->warn("MQTT RPC is off: no token is configured (set token_file); only the lab topics are published");
    net::post(strand, [self = shared_from_this()] {
      self->attach_data_streams();
      self->arm_sweep();
    });
    link.start();
  }

  void stop(std::chrono::milliseconds flush, std::function<void()> done) {
    net::post(strand, [self = shared_from_this(), flush, done = std::move(done)]() mutable {
      self->stopping = true;
      self->device_timer.cancel();
      self->sweep_timer.cancel();
      self->hub.remove_client(kHubClientId);
      self->link.publish(self->options.topics.status(), lab::status_payload(self->options.status, false, "stopped").dump(),
                         MessageClass::Retained);
      self->link.stop(flush, std::move(done));
    });
  }

  // ---- state to topics ------------------------------------------------------------------

  void republish() {
    if (stopping) return;
    link.publish(options.topics.status(), lab::status_payload(options.status, true, "").dump(), MessageClass::Retained);
    for (const auto& snap : devices.list()) dirty.insert(snap.record.id);
    flush_devices();
    for (const auto& [topic, payload] : solutions) link.publish(topic, payload, MessageClass::Retained);
  }

  void on_event(const std::string& notification) {
    if (stopping) return;
    const std::string_view result = result_of(notification);
    link.publish(options.topics.events(), std::string(result), MessageClass::Control);
    const json event = json::parse(result, nullptr, false);
    if (!event.is_object()) return;
    const std::string device = event.value("device", "");
    if (device.empty()) return;
    const std::string type = event.value("type", "");
    if (type == "deviceRemoved") {
      progress.erase(device);
      dirty.erase(device);
      link.publish(options.topics.device(device), "", MessageClass::Retained);
      return;
    }
    progress[device].apply(event);
    if (type == "appParameters") publish_solution(device, event);
    if (type == "deviceState" && event.value("state", "") == "streaming") attach_data_stream(device);
    dirty.insert(device);
    if (!device_timer_armed) {
      device_timer_armed = true;
      device_timer.expires_after(options.device_coalesce);
      device_timer.async_wait([self = shared_from_this()](const error_code& e) {
        self->device_timer_armed = false;
        if (!e) self->flush_devices();
      });
    }
  }

  void flush_devices() {
    for (const auto& id : dirty) {
      auto snap = devices.get(id);
      if (!snap) {
        link.publish(options.topics.device(id), "", MessageClass::Retained);
        continue;
      }
      json payload = lab::device_payload(options.topics.host, api::snapshot_json(*snap), progress[id]);
      link.publish(options.topics.device(id), api::to_text(payload), MessageClass::Retained);
    }
    dirty.clear();
  }

  // A solve sets the application parameters of (sensor, range); their JSON (with the quality
  // figures and the history id) is the solution's payload.
  void publish_solution(const std::string& device, const json& event) {
    const std::string origin = event.value("origin", "");
    if (origin != "shimmer" && origin != "best") return;
    const std::string sensor = event.value("sensor", "");
    const int range_code = event.value("range_code", -1);
    for (const auto& a : calibration.app_parameters(device)) {
      if (sensors::sensor_api_name(a.sensor) != sensor || a.range_code != range_code) continue;
      json payload = api::app_parameters_json(a);
      payload["host"] = options.topics.host;
      payload["device"] = device;
      const std::string topic = options.topics.solution(device, sensor);
      std::string text = api::to_text(payload);
      solutions[topic] = text;
      link.publish(topic, std::move(text), MessageClass::Retained);
      return;
    }
  }

  void attach_data_streams() {
    for (const auto& s : options.data) attach_data_stream(s.device);
  }

  // The decimated calibrated stream of a configured device, as stream.subscribe gets it; a
  // hub subscription survives stop/start and reconnects, so once is enough.
  void attach_data_stream(const std::string& device) {
    for (const auto& s : options.data) {
      if (s.device != device || attached_data.count(device)) continue;
      auto info = streams.find_stream(device, "calibrated", s.rate_hz);
      if (!info) {
        if (info.error().code != "notStreaming")
          log->warn("mqtt_data {}@{}: {} ({})", device, s.rate_hz, info.error().message, info.error().hint);
        return;  // again when it streams
      }
      const std::string subscription = "data/" + device;
      hub.add(kHubClientId, subscription, info->topic, api::DeliveryClass::LiveData, tap);
      hub.activate(kHubClientId, subscription);
      attached_data.insert(device);
      log->info("publishing {} ({} Hz) on {}", info->topic, info->rate_hz, options.topics.data(device));
    }
  }

  // ---- messages ---------------------------------------------------------------------

  void on_message(const Message& m) {
    if (stopping) return;
    if (m.topic == options.topics.rpc()) return on_request(m);
    if (options.directory) options.directory->add(m.topic, m.payload);
    const auto t = lab::parse_topic(options.topics.prefix, m.topic);
    if (t && t->kind == lab::ParsedTopic::Kind::Device && t->host == options.topics.host && m.retained &&
        !m.payload.empty() && !devices.get(t->device)) {
      log->info("clearing {}: no such device here any more", m.topic);
      link.publish(m.topic, "", MessageClass::Retained);
    }
  }

  void on_request(const Message& m) {
    if (m.response_topic.empty()) {
      rpc_counter("noResponseTopic").inc();
      log->debug("an RPC request without a response topic was ignored");
      return;
    }
    std::optional<std::string> token;
    for (const auto& [name, value] : m.user_properties) {
      if (name == lab::kTokenProperty) token = value;
    }
    if (!token || !options.token_matches || !options.token_matches(*token)) {
      rpc_counter("unauthorized").inc();
      // Answered, so a script learns why; the request itself is never parsed further.
      json id = nullptr;
      if (m.payload.size() <= dispatcher.limits().max_message_bytes &&
          !api::nesting_exceeds(m.payload, dispatcher.limits().max_depth)) {
        const json j = json::parse(m.payload, nullptr, false);
        if (j.is_object() && j.contains("id") && (j["id"].is_string() || j["id"].is_number())) id = j["id"];
      }
      const auto e = api::rpc_error("unauthorized",
                                    token ? "the token of this MQTT request is wrong"
                                          : "this MQTT request carries no token",
                                    fmt::format("send the daemon's token as the MQTT 5 user property \"{}\"",
                                                lab::kTokenProperty));
      link.publish(m.response_topic, api::to_text(api::make_error_response(id, e)), MessageClass::Control,
                   m.correlation_data);
      return;
    }
    rpc_counter("dispatched").inc();
    auto& s = sessions[m.response_topic];
    if (!s.session) {
      s.session = std::make_shared<MqttSession>(next_session_id++, "mqtt:" + m.response_topic,
                                                options.rate_limit_per_s, options.rate_limit_burst);
    }
    s.last_call = std::chrono::steady_clock::now();
    dispatcher.handle(m.payload, s.session,
                      [self = shared_from_this(), topic = m.response_topic, correlation = m.correlation_data](api::Reply r) {
                        if (!r.text.empty())
                          self->link.publish(topic, std::move(r.text), MessageClass::Control, correlation);
                        for (auto& hook : r.after_queued) net::post(self->strand, std::move(hook));
                      });
  }

  // Sessions of requesters that stopped calling end, and their leases with them.
  void arm_sweep() {
    sweep_timer.expires_after(std::chrono::seconds(1));
    sweep_timer.async_wait([self = shared_from_this()](const error_code& e) {
      if (e) return;
      const auto now = std::chrono::steady_clock::now();
      std::erase_if(self->sessions, [&](const auto& kv) { return now - kv.second.last_call > self->options.session_idle; });
      self->arm_sweep();
    });
  }

  net::strand<net::io_context::executor_type> strand;
  net::steady_timer device_timer;
  net::steady_timer sweep_timer;
  Link& link;
  api::DeviceService& devices;
  api::CalibrationService& calibration;
  api::StreamService& streams;
  server::NotificationHub& hub;
  const api::Dispatcher& dispatcher;
  server::MetricsRegistry& metrics;
  BridgeOptions options;
  std::shared_ptr<spdlog::logger> log;
  std::shared_ptr<Tap> tap;

  bool stopping = false;
  bool device_timer_armed = false;
  std::set<std::string> dirty;                              // devices to republish
  std::map<std::string, lab::CalibrationProgress> progress;  // by device
  std::map<std::string, std::string> solutions;             // topic -> payload, republished on connect
  std::map<std::string, std::string> data_topics;           // hub subscription -> MQTT topic (fixed at start)
  std::set<std::string> attached_data;
  std::map<std::string, Session> sessions;  // by response topic
  uint64_t next_session_id = kFirstSessionId;
};

LabBridge::LabBridge(net::io_context& io, Link& link, api::DeviceService& devices, api::CalibrationService& calibration,
                     api::StreamService& streams, server::NotificationHub& hub, const api::Dispatcher& dispatcher,
                     server::MetricsRegistry& metrics, BridgeOptions options)
    : impl_(std::make_shared<Impl>(io, link, devices, calibration, streams, hub, dispatcher, metrics,
                                   std::move(options))) {}

LabBridge::~LabBridge() {
  if (impl_) impl_->hub.remove_client(kHubClientId);
}

void LabBridge::start() { impl_->start(); }

void LabBridge::stop(std::chrono::milliseconds flush, std::function<void()> done) { impl_->stop(flush, std::move(done)); }

}  // namespace shimmercal::mqtt
