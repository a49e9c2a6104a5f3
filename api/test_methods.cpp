#include "api/test_methods.hpp"

namespace shimmercal::api {

void register_test_methods(MethodTable& table, TestService& test) {
  const auto count = [] { return Schema::integer().minimum(1).maximum(100000); };
  const auto interval = [] { return Schema::integer().minimum(0).maximum(10000).describe("pause between items"); };
  table.add(MethodSpec{
      .name = "test.emitEvents",
      .summary = "Publishes `count` events of type `testEvent` (device `test`, `seq` from 1); replies when done.",
      .description = "Only with --test-source.",
      .params = Schema::object({
          required_field("count", count()),
          optional_field("interval_ms", interval(), 0),
          optional_field("payload_bytes", Schema::integer().minimum(0).maximum(65536).describe("padding per event"), 0),
      }),
      .result = Schema::object({required_field("emitted", Schema::integer())}),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&test](const nlohmann::json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            test.emit_events(p["count"].get<int>(), p["interval_ms"].get<int>(), p["payload_bytes"].get<int>(),
                             [respond](int n) { respond.result({{"emitted", n}}); });
          },
  });
  table.add(MethodSpec{
      .name = "test.emitData",
      .summary = "Publishes `count` live batches on stream (`test`, `raw`), `seq` from 1; replies when done.",
      .description = "Only with --test-source.",
      .params = Schema::object({
          required_field("count", count()),
          optional_field("interval_ms", interval(), 0),
          optional_field("samples_per_batch", Schema::integer().minimum(1).maximum(1000), 10),
      }),
      .result = Schema::object({required_field("emitted", Schema::integer())}),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&test](const nlohmann::json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            test.emit_data(p["count"].get<int>(), p["interval_ms"].get<int>(), p["samples_per_batch"].get<int>(),
                           [respond](int n) { respond.result({{"emitted", n}}); });
          },
  });
  table.add(MethodSpec{
      .name = "test.delay",
      .summary = "Replies after `ms` milliseconds (an asynchronous handler, like a device connect).",
      .description = "Only with --test-source.",
      .params = Schema::object({required_field("ms", Schema::integer().minimum(0).maximum(60000))}),
      .result = Schema::object({required_field("delayed_ms", Schema::integer())}),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&test](const nlohmann::json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            const int ms = p["ms"].get<int>();
            test.delay(ms, [respond, ms] { respond.result({{"delayed_ms", ms}}); });
          },
  });
}

}  // namespace shimmercal::api
