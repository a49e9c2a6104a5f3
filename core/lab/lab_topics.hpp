#pragma once
// The lab's MQTT topics and payloads (docs/lab.md), pure: no broker, no sockets. The daemon's
// bridge (daemon/mqtt) publishes with them, `shimmercal lab` reads with them, so both sides
// agree on every name by construction.
//
//   PREFIX/HOST/status                 retained: version, API version, dashboard URL, online
//   PREFIX/HOST/devices/ID             retained: the devices.list entry and calibration progress
//   PREFIX/HOST/events                 the WebSocket `event` notifications' results
//   PREFIX/HOST/solutions/ID/SENSOR    retained: the latest solved calibration
//   PREFIX/HOST/data/ID                optional live samples, decimated
//   PREFIX/HOST/rpc                    JSON-RPC requests (MQTT 5 request/response)
//   PREFIX/_reply/CLIENT               where `shimmercal lab call` asks for its responses
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/util/error.hpp"

namespace shimmercal::lab {

inline constexpr std::string_view kDefaultTopicPrefix = "shimmercal";
inline constexpr uint16_t kDefaultMqttPort = 1883;
inline constexpr uint16_t kDefaultMqttsPort = 8883;
// The MQTT 5 user property that carries the daemon's token with an RPC request.
inline constexpr std::string_view kTokenProperty = "token";

// mqtt://HOST[:PORT] or mqtts://HOST[:PORT] (TLS). HOST may be a name, an IPv4 address or
// [IPv6]; nothing may follow the port.
struct MqttUrl {
  bool tls = false;
  std::string host;  // without brackets
  uint16_t port = kDefaultMqttPort;
  std::string to_string() const;
};
Result<MqttUrl> parse_mqtt_url(std::string_view url);

// A host name as a topic level: letters, digits, '-' and '.', 1..63 characters, not starting
// with '-' or '.' (RFC 1123 labels and dotted names). Levels starting with '_' are the lab's own
// (PREFIX/_reply/...), never a host.
Result<void> check_host_name(std::string_view host);
// A topic prefix: one or more levels without wildcards, no leading or trailing '/'.
Result<void> check_topic_prefix(std::string_view prefix);

// Device ids may hold '/', '+' or '#' (a URI when no Bluetooth address is known); as a topic
// level they are percent-encoded ('%', '/', '+', '#', and bytes below 0x20).
std::string encode_level(std::string_view text);
std::string decode_level(std::string_view level);

struct Topics {
  std::string prefix;
  std::string host;

  std::string base() const { return prefix + "/" + host; }
  std::string status() const { return base() + "/status"; }
  std::string device(std::string_view id) const { return base() + "/devices/" + encode_level(id); }
  std::string devices_filter() const { return base() + "/devices/+"; }
  std::string events() const { return base() + "/events"; }
  std::string solution(std::string_view id, std::string_view sensor) const {
    return base() + "/solutions/" + encode_level(id) + "/" + std::string(sensor);
  }
  std::string data(std::string_view id) const { return base() + "/data/" + encode_level(id); }
  std::string rpc() const { return base() + "/rpc"; }
};
// Where a lab client (client id `client`) asks for RPC responses.
std::string reply_topic(std::string_view prefix, std::string_view client);

// A topic under PREFIX, taken apart (nullopt for topics of other prefixes or shapes).
struct ParsedTopic {
  enum class Kind { Status, Device, Events, Solution, Data, Rpc } kind = Kind::Status;
  std::string host;
  std::string device;  // decoded; Device, Solution, Data
  std::string sensor;  // Solution
};
std::optional<ParsedTopic> parse_topic(std::string_view prefix, std::string_view topic);

// The retained status of a host.
struct StatusInfo {
  std::string host;
  std::string version;
  std::string api_version;
  std::string dashboard_url;
  std::string started_at;  // ISO 8601 UTC
  bool rpc = false;        // whether the host answers JSON-RPC on PREFIX/HOST/rpc
};
nlohmann::json status_payload(const StatusInfo& s, bool online, std::string_view reason);

// Calibration progress of one device, folded from its events (runStarted, step*, solutionReady,
// appParameters, runAborted), one entry per sensor with a run. What the devices/ID payload
// carries as `calibration_progress`, so a lab listing shows where each device is without
// polling calibration.status.
class CalibrationProgress {
 public:
  // True when the event changed the progress.
  bool apply(const nlohmann::json& event);
  nlohmann::json to_json() const;  // {sensor: {run, state, step, fraction, completed_steps, ...}}
  bool empty() const { return runs_.empty(); }

 private:
  std::map<std::string, nlohmann::json> runs_;
};

// The retained device payload: the devices.list entry with the host and the progress added.
nlohmann::json device_payload(std::string_view host, nlohmann::json entry, const CalibrationProgress& progress);

// What a lab client learnt from the retained topics.
struct LabHost {
  nlohmann::json status;                          // the status payload (null until seen)
  std::map<std::string, nlohmann::json> devices;  // by id
  std::map<std::string, nlohmann::json> solutions;  // by "ID/SENSOR"
  bool online() const { return status.is_object() && status.value("online", false); }
};
class LabView {
 public:
  // One message of the subscription PREFIX/#: retained state is kept, an empty payload clears
  // it. Returns false for messages it has no use for (events, data, rpc, malformed JSON).
  bool add(std::string_view topic, std::string_view payload);
  const std::map<std::string, LabHost>& hosts() const { return hosts_; }
  nlohmann::json to_json() const;  // {hosts: [{host, online, status, devices: [...]}]}

  explicit LabView(std::string prefix = std::string(kDefaultTopicPrefix)) : prefix_(std::move(prefix)) {}

 private:
  std::string prefix_;
  std::map<std::string, LabHost> hosts_;
};

// The table `shimmercal lab` prints: one block per host, one line per device with its state
// (`unreachable` when its host is offline), hardware, firmware, battery, lease holder and
// calibration progress.
std::string lab_table(const LabView& view);

}  // namespace shimmercal::lab
