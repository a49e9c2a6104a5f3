#include "api/subscription_methods.hpp"

#include "api/device_methods.hpp"

namespace shimmercal::api {
namespace {

Schema subscription_result() {
  return Schema::object({required_field(
      "subscription", Schema::string().describe("carried as params.subscription by every notification"))});
}

Schema unsubscribe_params() { return Schema::object({required_field("subscription", Schema::string().max_length(64))}); }
Schema unsubscribe_result() { return Schema::object({required_field("unsubscribed", Schema::boolean())}); }

// Subscribes and arranges for the notifications to start right after the reply is queued.
void subscribe(const std::shared_ptr<ClientSession>& client, const std::string& topic, DeliveryClass delivery,
               const Responder& respond, nlohmann::json result) {
  NotificationChannel* channel = client->notifications();
  auto id = channel->subscribe(topic, delivery);
  if (!id) return respond.error(id.error());
  // The hook holds the client, which owns the channel, so the pointer stays valid.
  respond.after_reply([client, sub = *id] { client->notifications()->activate(sub); });
  result["subscription"] = *id;
  respond.result(std::move(result));
}

Handler unsubscribe(DeliveryClass delivery) {
  return [delivery](const nlohmann::json& params, const std::shared_ptr<ClientSession>& client, Responder respond) {
    const auto id = params["subscription"].get<std::string>();
    if (!client->notifications()->unsubscribe(id, delivery)) {
      return respond.error(rpc_error("subscriptionNotFound",
                                     "this connection has no " +
                                         std::string(delivery == DeliveryClass::Event ? "event" : "stream") +
                                         " subscription \"" + id + "\"",
                                     "use the id the subscribe call returned on this same connection"));
    }
    respond.result({{"unsubscribed", true}});
  };
}

}  // namespace

void register_subscription_methods(MethodTable& table, const StreamService& streams) {
  table.add(MethodSpec{
      .name = "events.subscribe",
      .summary = "Pushes `event` notifications: device state, step progress, solutions.",
      .description = "Events are never dropped: a client that cannot read them fast enough is disconnected "
                     "(close code 1008) rather than silently missing one.",
      .params = Schema::object({optional_field(
          "device", device_id_schema().describe("only this device's events"))}),
      .result = subscription_result(),
      .errors = {"tooManySubscriptions"},
      .requires_auth = true,
      .needs_notifications = true,
      .handler =
          [](const nlohmann::json& params, const std::shared_ptr<ClientSession>& client, Responder respond) {
            const std::string device = params.value("device", "");
            subscribe(client, events_topic(device), DeliveryClass::Event, respond, nlohmann::json::object());
          },
  });
  table.add(MethodSpec{
      .name = "events.unsubscribe",
      .summary = "Stops an event subscription of this connection.",
      .description = {},
      .params = unsubscribe_params(),
      .result = unsubscribe_result(),
      .errors = {"subscriptionNotFound"},
      .requires_auth = true,
      .needs_notifications = true,
      .handler = unsubscribe(DeliveryClass::Event),
  });
  table.add(MethodSpec{
      .name = "stream.subscribe",
      .summary = "Pushes `stream.data` notifications: batches of live samples of one device.",
      .description = "Live data is latest-wins: when the client reads slower than batches arrive, an unsent "
                     "batch is replaced by the next one (counted in /metrics as coalesced).",
      .params = Schema::object({
          required_field("device", device_id_schema()),
          required_field("kind", Schema::string().one_of({"raw", "calibrated"}).describe(
                                     "raw ADC counts, or calibrated with the parameters in application")),
          optional_field("rate_hz", Schema::number().exclusive_minimum(0).maximum(2048).describe(
                                        "display rate wanted: every k-th sample, k the largest whole "
                                        "divisor of the device rate that keeps at least this rate; the device rate "
                                        "when absent")),
      }),
      .result = Schema::object({
          required_field("subscription", Schema::string()),
          required_field("device", Schema::string()),
          required_field("kind", Schema::string()),
          required_field("rate_hz", Schema::number()),
          required_field("channels", Schema::array(Schema::object({
                                         required_field("name", Schema::string()),
                                         required_field("unit", Schema::string()),
                                     }))),
      }),
      .errors = {"deviceNotFound", "streamNotAvailable", "unsupportedRate", "tooManySubscriptions"},
      .requires_auth = true,
      .needs_notifications = true,
      .handler =
          [&streams](const nlohmann::json& params, const std::shared_ptr<ClientSession>& client, Responder respond) {
            const auto device = params["device"].get<std::string>();
            const auto kind = params["kind"].get<std::string>();
            std::optional<double> rate;
            if (params.contains("rate_hz")) rate = params["rate_hz"].get<double>();
            auto info = streams.find_stream(device, kind, rate);
            if (!info) return respond.error(info.error());
            nlohmann::json channels = nlohmann::json::array();
            for (const auto& c : info->channels) channels.push_back({{"name", c.name}, {"unit", c.unit}});
            subscribe(client, info->topic, DeliveryClass::LiveData, respond,
                      {{"device", device}, {"kind", kind}, {"rate_hz", info->rate_hz}, {"channels", channels}});
          },
  });
  table.add(MethodSpec{
      .name = "stream.unsubscribe",
      .summary = "Stops a live-data subscription of this connection.",
      .description = {},
      .params = unsubscribe_params(),
      .result = unsubscribe_result(),
      .errors = {"subscriptionNotFound"},
      .requires_auth = true,
      .needs_notifications = true,
      .handler = unsubscribe(DeliveryClass::LiveData),
  });

  table.add_notification(NotificationSpec{
      .method = "event",
      .summary = "Something happened: a device changed state, a step progressed, a solution is ready.",
      .result = Schema::object({
                                   required_field("type", Schema::string().describe("what happened")),
                                   optional_field("device", Schema::string().describe("the device it concerns")),
                                   required_field("time", Schema::string().describe("ISO 8601 UTC")),
                               })
                    .allow_other_fields()
                    .describe("further fields depend on the type"),
  });
  table.add_notification(NotificationSpec{
      .method = "stream.data",
      .summary = "A batch of live samples (20-100 ms of data per notification, not one per sample).",
      .result = Schema::object({
          required_field("device", Schema::string()),
          required_field("kind", Schema::string()),
          required_field("seq", Schema::integer().describe("batch counter of the stream; gaps mean coalesced batches")),
          required_field("t0", Schema::number().describe("time of the first sample, seconds on the device clock")),
          required_field("rate_hz", Schema::number()),
          optional_field("lost", Schema::integer().describe("device packets lost (timestamp gaps) within this batch")),
          required_field("channels", Schema::array(Schema::string())),
          required_field("units", Schema::array(Schema::string())),
          required_field("samples", Schema::array(Schema::array(Schema::number()))
                                        .describe("one row per sample, one column per channel")),
      }),
  });
}

}  // namespace shimmercal::api
