// Costs of the JSON-RPC layer and of the push path, without sockets: one call through the
// dispatcher (parse, validate, handler, serialise), a full batch, the hub's fan-out of one
// live batch to N subscribers, and the send queue's coalescing.
#include <benchmark/benchmark.h>

#include "api/dispatcher.hpp"
#include "daemon/server/notification_hub.hpp"
#include "daemon/server/send_queue.hpp"

namespace {

using namespace shimmercal;
using nlohmann::json;

struct BenchClient : api::ClientSession {
  uint64_t client_id() const override { return 1; }
  api::Transport transport() const override { return api::Transport::WebSocket; }
  std::string peer() const override { return "bench"; }
  bool authenticated() const override { return true; }
  void set_authenticated() override {}
  Result<void> admit_call() override { return {}; }
  api::NotificationChannel* notifications() override { return nullptr; }
};

api::MethodTable make_table() {
  api::MethodTable t;
  t.add(api::MethodSpec{
      .name = "device.configure",
      .summary = "a method with a realistic parameter schema",
      .description = {},
      .params = api::Schema::object({
          api::required_field("device", api::Schema::string().min_length(1)),
          api::optional_field("rate_hz", api::Schema::number().exclusive_minimum(0).maximum(1024)),
          api::optional_field("gyro", api::Schema::object({api::required_field("range", api::Schema::number())})),
          api::optional_field("kind", api::Schema::string().one_of({"raw", "calibrated"}), "raw"),
      }),
      .result = api::Schema::any(),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [](const json& p, const std::shared_ptr<api::ClientSession>&, api::Responder r) {
            r.result({{"device", p["device"]}, {"rate_hz", p.value("rate_hz", 51.2)}, {"state", "connected"}});
          },
  });
  return t;
}

const std::string kCall =
    R"({"jsonrpc":"2.0","id":17,"method":"device.configure","params":{"device":"00:06:66:AA:BB:CC","rate_hz":102.4,"gyro":{"range":500}}})";

void BM_DispatchOneCall(benchmark::State& state) {
  const auto table = make_table();
  api::Dispatcher d(table, api::Limits{});
  auto client = std::make_shared<BenchClient>();
  std::size_t bytes = 0;
  for (auto _ : state) {
    d.handle(kCall, client, [&](api::Reply r) { bytes += r.text.size(); });
  }
  benchmark::DoNotOptimize(bytes);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_DispatchOneCall);

void BM_DispatchBatch32(benchmark::State& state) {
  const auto table = make_table();
  api::Dispatcher d(table, api::Limits{});
  auto client = std::make_shared<BenchClient>();
  std::string batch = "[";
  for (int i = 0; i < 32; ++i) batch += (i ? "," : "") + kCall;
  batch += "]";
  std::size_t bytes = 0;
  for (auto _ : state) {
    d.handle(batch, client, [&](api::Reply r) { bytes += r.text.size(); });
  }
  benchmark::DoNotOptimize(bytes);
  state.SetItemsProcessed(state.iterations() * 32);
}
BENCHMARK(BM_DispatchBatch32);

struct CountingSubscriber : server::NotificationHub::Subscriber {
  std::size_t bytes = 0;
  void deliver(const std::string&, api::DeliveryClass, server::NotificationHub::Message m) override { bytes += m->size(); }
};

// One 100 ms batch of a 9-channel IMU at 512 Hz (51 samples), fanned out to N subscribers.
void BM_HubPublishLiveBatch(benchmark::State& state) {
  server::NotificationHub hub;
  std::vector<std::shared_ptr<CountingSubscriber>> subs;
  for (int i = 0; i < state.range(0); ++i) {
    subs.push_back(std::make_shared<CountingSubscriber>());
    hub.add(uint64_t(i), "s1", "stream/dev/raw", api::DeliveryClass::LiveData, subs.back());
    hub.activate(uint64_t(i), "s1");
  }
  json samples = json::array();
  for (int k = 0; k < 51; ++k) samples.push_back({2048 + k, 2047, 2050, 1843, 1840, 1845, -120, 33, 410});
  const json batch = {{"device", "dev"}, {"kind", "raw"}, {"seq", 1}, {"t0", 0.0}, {"rate_hz", 512.0},
                      {"channels", {"ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"}},
                      {"units", json::array()}, {"samples", samples}};
  for (auto _ : state) benchmark::DoNotOptimize(hub.publish("stream/dev/raw", batch));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_HubPublishLiveBatch)->Arg(1)->Arg(10)->Arg(100);

void BM_SendQueueCoalesce(benchmark::State& state) {
  server::SendQueue q({256, 8u << 20});
  auto m = std::make_shared<const std::string>(4000, 'x');
  const std::string keys[4] = {"s1", "s2", "s3", "s4"};
  int i = 0;
  for (auto _ : state) {
    q.push_live(keys[i++ & 3], m);
    if ((i & 15) == 0) benchmark::DoNotOptimize(q.pop());
  }
}
BENCHMARK(BM_SendQueueCoalesce);

}  // namespace

BENCHMARK_MAIN();
