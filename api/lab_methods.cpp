#include "api/lab_methods.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;

// LabView::to_json() flattened for a client: the status fields on the host, and the devices of
// an offline host as `unreachable` (their last state kept), as `shimmercal lab` prints them.
json listing(const json& view) {
  json hosts = json::array();
  for (const json& h : view.value("hosts", json::array())) {
    const json status = h.value("status", json());
    const bool online = h.value("online", false);
    json host = {{"host", h.value("host", "")}, {"online", online}, {"known", status.is_object()}};
    if (status.is_object()) {
      for (const char* key : {"version", "api_version", "dashboard_url", "started_at", "reason"}) {
        if (status.contains(key) && status[key].is_string()) host[key] = status[key];
      }
    }
    json devices = json::array();
    for (json d : h.value("devices", json::array())) {
      if (!d.contains("id") || !d["id"].is_string()) continue;  // not a device payload of ours
      if (!d.contains("state") || !d["state"].is_string()) d["state"] = "unknown";
      if (!online) {
        d["last_state"] = d["state"];
        d["state"] = "unreachable";
      }
      d["reachable"] = online;
      if (!d.contains("calibration_progress") || !d["calibration_progress"].is_object())
        d["calibration_progress"] = json::object();
      devices.push_back(std::move(d));
    }
    host["devices"] = std::move(devices);
    hosts.push_back(std::move(host));
  }
  return hosts;
}

}  // namespace

void register_lab_methods(MethodTable& table, const LabService& lab) {
  // Remote hosts may run another version: only what the listing needs is required, the rest of
  // each device payload passes through.
  Schema device = Schema::object({
                      required_field("id", Schema::string()),
                      required_field("state", Schema::string().describe("`unreachable` when its host is offline")),
                      optional_field("last_state", Schema::string().describe("the state its offline host last published")),
                      required_field("reachable", Schema::boolean().describe("its host is online")),
                      optional_field("hardware", Schema::any()),
                      optional_field("firmware", Schema::any()),
                      required_field("calibration_progress",
                                     Schema::map(Schema::object({}).allow_other_fields())
                                         .describe("by sensor: {run, state, step, fraction, completed_steps, ...}")),
                  }).allow_other_fields();
  table.add(MethodSpec{
      .name = "lab.hosts",
      .summary = "Every host of the lab and its devices, from the retained topics of the daemon's MQTT broker.",
      .description =
          "Read-only. Kept up to date from the subscriptions PREFIX/+/status and PREFIX/+/devices/+ (this daemon "
          "included); poll it to follow changes. Without `mqtt_url` the result is `{enabled: false, hosts: []}`.",
      .params = Schema::object({}),
      .result = Schema::object({
          required_field("enabled", Schema::boolean().describe("the daemon is configured with an mqtt_url")),
          required_field(
              "hosts",
              Schema::array(
                  Schema::object({
                      required_field("host", Schema::string()),
                      required_field("online", Schema::boolean().describe("its retained status says online")),
                      required_field("known", Schema::boolean().describe("its status has been seen")),
                      optional_field("version", Schema::string()),
                      optional_field("api_version", Schema::string()),
                      optional_field("dashboard_url", Schema::string()),
                      optional_field("started_at", Schema::string()),
                      optional_field("reason", Schema::string().describe("why it is offline")),
                      required_field("devices", Schema::array(device)),
                  }))
                  .describe("sorted by host name")),
      }),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&lab](const json&, const std::shared_ptr<ClientSession>&, Responder respond) {
            const auto view = lab.hosts();
            if (!view) return respond.result({{"enabled", false}, {"hosts", json::array()}});
            respond.result({{"enabled", true}, {"hosts", listing(*view)}});
          },
  });
}

}  // namespace shimmercal::api
