#pragma once
// The lab bridge: maps the daemon's state onto the lab's MQTT topics (core/lab/lab_topics.hpp,
// docs/lab.md) through one mqtt::Link, and answers JSON-RPC requests that arrive on
// PREFIX/HOST/rpc through the daemon's own Dispatcher (the same method table and limits as HTTP).
//
// - status (retained) on every connection; the Link's last will turns it offline.
// - devices/ID (retained): the devices.list entry and the calibration progress, republished
//   (coalesced) after the device's events; an empty retained message when a device goes.
// - events: every `event` the hub publishes on its "events" topic, taken from the hub as a
//   subscriber, so it is what a WebSocket client receives.
// - solutions/ID/SENSOR (retained): each solved calibration's application parameters.
// - data/ID: optional, decimated, through the hub's stream topics like stream.subscribe.
// - PREFIX/+/status and PREFIX/+/devices/+ of every host into a LabDirectory (lab.hosts).
// - rpc: requests need a response topic and, as a `token` user property, the daemon's token;
//   without a token configured the daemon does not subscribe to rpc at all.
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "api/calibration_service.hpp"
#include "api/device_service.hpp"
#include "api/dispatcher.hpp"
#include "api/lab_methods.hpp"
#include "api/subscription_methods.hpp"
#include "core/lab/lab_topics.hpp"
#include "daemon/mqtt/mqtt_link.hpp"
#include "daemon/server/metrics.hpp"
#include "daemon/server/notification_hub.hpp"

namespace boost::asio {
class io_context;
}

namespace shimmercal::mqtt {

// The lab listing lab.hosts answers with: the retained status and device topics of every host,
// fed by the bridge on its strand, read by RPC handlers on any thread.
class LabDirectory final : public api::LabService {
 public:
  void enable(std::string prefix) {
    std::lock_guard lock(mutex_);
    view_ = lab::LabView(std::move(prefix));
    enabled_ = true;
  }
  bool add(std::string_view topic, std::string_view payload) {
    std::lock_guard lock(mutex_);
    return view_.add(topic, payload);
  }
  std::optional<nlohmann::json> hosts() const override {
    std::lock_guard lock(mutex_);
    if (!enabled_) return std::nullopt;
    return view_.to_json();
  }

 private:
  mutable std::mutex mutex_;
  bool enabled_ = false;
  lab::LabView view_;
};

struct DataStream {
  std::string device;
  double rate_hz = 0;
};

struct BridgeOptions {
  lab::Topics topics;
  lab::StatusInfo status;
  // Empty: MQTT RPC is refused (not subscribed). Compared in constant time by the caller's.
  std::function<bool(std::string_view token)> token_matches;
  bool rpc = false;
  double rate_limit_per_s = 50;
  double rate_limit_burst = 100;
  std::vector<DataStream> data;
  // Device payloads are republished at most this often per device (progress events come at
  // up to 10 Hz per run).
  std::chrono::milliseconds device_coalesce{250};
  // An RPC requester (one response topic) keeps its session, and with it its leases, while it
  // calls at least this often.
  std::chrono::milliseconds session_idle{60000};
  // Null: the other hosts' topics are not subscribed to.
  LabDirectory* directory = nullptr;
};

class LabBridge {
 public:
  LabBridge(boost::asio::io_context& io, Link& link, api::DeviceService& devices, api::CalibrationService& calibration,
            api::StreamService& streams, server::NotificationHub& hub, const api::Dispatcher& dispatcher,
            server::MetricsRegistry& metrics, BridgeOptions options);
  ~LabBridge();
  LabBridge(const LabBridge&) = delete;
  LabBridge& operator=(const LabBridge&) = delete;

  void start();
  // Publishes status offline ("stopped"), stops the link (flushing for at most `flush`), then
  // runs `done` on the event loop.
  void stop(std::chrono::milliseconds flush, std::function<void()> done);

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace shimmercal::mqtt
