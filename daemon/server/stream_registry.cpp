#include "daemon/server/stream_registry.hpp"

#include <fmt/format.h>

#include <cmath>

namespace shimmercal::server {

void StreamRegistry::add(const std::string& device, const std::string& kind, Source source) {
  std::lock_guard lock(mutex_);
  sources_[{device, kind}] = std::move(source);
}

void StreamRegistry::remove(const std::string& device, const std::string& kind) {
  std::lock_guard lock(mutex_);
  sources_.erase({device, kind});
}

void StreamRegistry::remove_device(const std::string& device) {
  std::lock_guard lock(mutex_);
  for (auto it = sources_.lower_bound({device, std::string()}); it != sources_.end() && it->first.first == device;) {
    it = sources_.erase(it);
  }
}

Result<api::StreamInfo> StreamRegistry::find_stream(const std::string& device, const std::string& kind,
                                                    std::optional<double> rate_hz) const {
  std::lock_guard lock(mutex_);
  const auto it = sources_.find({device, kind});
  if (it == sources_.end()) {
    const auto any = sources_.lower_bound({device, std::string()});
    if (any == sources_.end() || any->first.first != device) {
      return make_error("deviceNotFound", fmt::format("no device \"{}\" is streaming", device),
                        "devices.list shows the devices; start streaming with device.startStreaming");
    }
    return make_error("streamNotAvailable", fmt::format("device \"{}\" has no {} stream", device, kind),
                      "subscribe to a kind the device offers");
  }
  const Source& s = it->second;
  // One rate per stream for now: a different rate would need decimation, which no
  // publisher offers yet, and silently sending another rate would mislead.
  if (rate_hz && std::fabs(*rate_hz - s.rate_hz) > 1e-6 * s.rate_hz) {
    return make_error("unsupportedRate",
                      fmt::format("the {} stream of \"{}\" runs at {} Hz; other rates are not available", kind, device,
                                  s.rate_hz),
                      "leave rate_hz out to get the device rate");
  }
  return api::StreamInfo{api::stream_topic(device, kind), s.rate_hz, s.channels};
}

}  // namespace shimmercal::server
