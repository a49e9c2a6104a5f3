// End-to-end figures of the real shimmercald on loopback: JSON-RPC round trips over one
// WebSocket (sequential and pipelined), over HTTP, and the delivery of events to many
// WebSocket clients at once. The daemon runs with --test-source and a large send queue so
// that the measurement, not the slow-client policy, bounds the fan-out.
#include <benchmark/benchmark.h>

#include <atomic>
#include <memory>
#include <thread>

#include "../integration/daemon_process.hpp"
#include "../integration/rpc_client.hpp"

namespace {

using namespace shimmercal::testing;

DaemonProcess& daemon_under_test() {
  static std::unique_ptr<DaemonProcess> d = [] {
    auto p = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--test-source", "--log-level", "warn", "--send-queue-messages", "100000", "--rate-limit-per-s", "1000000",
        "--rate-limit-burst", "1000000", "--max-connections", "1000",
        // The fan-out's 50 WebSocket clients all come from 127.0.0.1.
        "--max-connections-per-client", "1000"});
    if (!p->start()) {
      std::fprintf(stderr, "shimmercald did not start:\n%s\n", p->log().c_str());
      std::exit(1);
    }
    return p;
  }();
  return *d;
}

void BM_WebSocketRoundTrip(benchmark::State& state) {
  WsClient c;
  if (c.connect(daemon_under_test().port()).ec) return state.SkipWithError("connect failed");
  int id = 0;
  for (auto _ : state) {
    if (!c.call(WsClient::request(++id, "server.info")).contains("result")) return state.SkipWithError("no reply");
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_WebSocketRoundTrip)->UseRealTime();

void BM_WebSocketPipelined32(benchmark::State& state) {
  WsClient c;
  if (c.connect(daemon_under_test().port()).ec) return state.SkipWithError("connect failed");
  int id = 0;
  for (auto _ : state) {
    const int first = id + 1;
    for (int k = 0; k < 32; ++k) c.send(WsClient::request(++id, "server.info"));
    for (int k = first; k <= id; ++k) {
      if (c.wait_response(k).is_null()) return state.SkipWithError("no reply");
    }
  }
  state.SetItemsProcessed(state.iterations() * 32);
}
BENCHMARK(BM_WebSocketPipelined32)->UseRealTime();

void BM_HttpRequestNewConnection(benchmark::State& state) {
  const auto port = daemon_under_test().port();
  for (auto _ : state) {
    if (rpc_post(port, WsClient::request(1, "server.info")).status != 200) return state.SkipWithError("no reply");
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HttpRequestNewConnection)->UseRealTime();

// `count` events, each delivered to every one of `clients` subscribers; time from the
// emit call until the last client has them all.
void BM_EventFanout(benchmark::State& state) {
  const int clients = int(state.range(0));
  const int count = 1000;
  const auto port = daemon_under_test().port();
  std::vector<std::unique_ptr<WsClient>> subs;
  for (int i = 0; i < clients; ++i) {
    subs.push_back(std::make_unique<WsClient>());
    if (subs.back()->connect(port).ec) return state.SkipWithError("connect failed");
    subs.back()->call(WsClient::request(1, "events.subscribe"));
  }
  WsClient source;
  source.connect(port);
  int id = 0;
  for (auto _ : state) {
    std::atomic<int> complete{0};
    std::vector<std::thread> readers;
    for (auto& s : subs) {
      readers.emplace_back([&s, &complete, count] {
        int got = 0;
        while (got < count) {
          const auto f = s->read(10s);
          if (f.kind != WsFrame::Message) return;
          ++got;
        }
        ++complete;
      });
    }
    source.call(WsClient::request(++id, "test.emitEvents", {{"count", count}}), 60s);
    for (auto& t : readers) t.join();
    if (complete != clients) return state.SkipWithError("a client missed events");
  }
  state.SetItemsProcessed(state.iterations() * count * clients);
  state.counters["clients"] = clients;
}
BENCHMARK(BM_EventFanout)->Arg(1)->Arg(10)->Arg(50)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
