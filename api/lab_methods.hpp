#pragma once
// lab.hosts: the lab as this daemon sees it on its MQTT broker (docs/lab.md), and the service
// the daemon implements for it.
#include <nlohmann/json.hpp>
#include <optional>

#include "api/dispatcher.hpp"

namespace shimmercal::api {

class LabService {
 public:
  virtual ~LabService() = default;
  // lab::LabView::to_json() of the retained status and device topics; nullopt when the daemon
  // has no mqtt_url.
  virtual std::optional<nlohmann::json> hosts() const = 0;
};

void register_lab_methods(MethodTable& table, const LabService& lab);

}  // namespace shimmercal::api
