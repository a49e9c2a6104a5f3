#pragma once
// events.subscribe / events.unsubscribe and stream.subscribe / stream.unsubscribe: the
// push side of the API. The transport's NotificationChannel holds the subscriptions; the
// StreamService (the daemon) says which live streams exist.
#include <optional>
#include <string>
#include <vector>

#include "api/dispatcher.hpp"

namespace shimmercal::api {

struct StreamChannel {
  std::string name;  // "lnAccelX"
  std::string unit;  // "counts", "m/s^2"
};

struct StreamInfo {
  std::string topic;  // where the publisher sends the batches (stream_topic(device, kind))
  double rate_hz = 0;
  std::vector<StreamChannel> channels;
};

class StreamService {
 public:
  virtual ~StreamService() = default;
  // The live stream of (device, kind), or deviceNotFound / streamNotAvailable /
  // unsupportedRate. `rate_hz` is the rate the client asked for, if any.
  virtual Result<StreamInfo> find_stream(const std::string& device, const std::string& kind,
                                         std::optional<double> rate_hz) const = 0;
};

void register_subscription_methods(MethodTable& table, const StreamService& streams);

}  // namespace shimmercal::api
