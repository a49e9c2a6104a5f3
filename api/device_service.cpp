#include "api/device_service.hpp"

namespace shimmercal::api {

std::string_view device_state_name(DeviceState s) {
  switch (s) {
    case DeviceState::Disconnected: return "disconnected";
    case DeviceState::Connecting: return "connecting";
    case DeviceState::Connected: return "connected";
    case DeviceState::Streaming: return "streaming";
    case DeviceState::Reconnecting: return "reconnecting";
  }
  return "unknown";
}

std::string_view accel_option_name(AccelOption o) { return o == AccelOption::WideRange ? "wideRange" : "lowNoise"; }

std::optional<AccelOption> parse_accel_option(std::string_view name) {
  if (name == "lowNoise") return AccelOption::LowNoise;
  if (name == "wideRange") return AccelOption::WideRange;
  return std::nullopt;
}

std::string_view device_event_name(DeviceEventType t) {
  switch (t) {
    case DeviceEventType::Added: return "deviceAdded";
    case DeviceEventType::Removed: return "deviceRemoved";
    case DeviceEventType::State: return "deviceState";
    case DeviceEventType::Configured: return "deviceConfigured";
    case DeviceEventType::Parameters: return "deviceParameters";
    case DeviceEventType::Counters: return "deviceCounters";
    case DeviceEventType::Lease: return "deviceLease";
  }
  return "deviceEvent";
}

}  // namespace shimmercal::api
