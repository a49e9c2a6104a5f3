#include "api/client.hpp"

namespace shimmercal::api {

std::string events_topic(std::string_view device) {
  return device.empty() ? std::string("events") : "events/" + std::string(device);
}

std::string stream_topic(std::string_view device, std::string_view kind) {
  return "stream/" + std::string(device) + "/" + std::string(kind);
}

}  // namespace shimmercal::api
