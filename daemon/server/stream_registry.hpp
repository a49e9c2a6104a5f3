#pragma once
// The live streams that exist right now, keyed by (device, kind): what stream.subscribe
// can attach to. Publishers register a stream when it starts (a device begins streaming,
// the test source is enabled) and publish its batches to api::stream_topic(device, kind)
// on the hub. Thread-safe.
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "api/subscription_methods.hpp"

namespace shimmercal::server {

class StreamRegistry final : public api::StreamService {
 public:
  struct Source {
    double rate_hz = 0;
    std::vector<api::StreamChannel> channels;
  };

  void add(const std::string& device, const std::string& kind, Source source);
  void remove(const std::string& device, const std::string& kind);
  void remove_device(const std::string& device);

  Result<api::StreamInfo> find_stream(const std::string& device, const std::string& kind,
                                      std::optional<double> rate_hz) const override;

 private:
  mutable std::mutex mutex_;
  std::map<std::pair<std::string, std::string>, Source> sources_;
};

}  // namespace shimmercal::server
