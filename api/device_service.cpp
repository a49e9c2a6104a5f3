#include "api/device_service.hpp"

#include <fmt/format.h>

namespace shimmercal::api {

Result<void> check_device_id(std::string_view id) {
  if (id.empty()) return make_error("invalidUri", "a device id must not be empty");
  if (id.size() > kMaxDeviceIdLength)
    return make_error("invalidUri",
                      fmt::format("the device id would be {} characters long; ids are at most {}", id.size(),
                                  kMaxDeviceIdLength),
                      "name the device by a shorter path, e.g. a symlink under /dev/serial/by-id/ or a udev "
                      "alias, or by its Bluetooth address (bt://ADDRESS)");
  for (const char c : id)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7F)
      return make_error("invalidUri", "a device id must not contain control characters");
  return {};
}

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
