// lab_load: what the lab's MQTT link costs (docs/lab.md, docs/performance.md).
//
//   ./build/tests/bench/lab_load [--devices N] [--seconds S] [--calls C]
//
// 1. Publish cost: the real shimmercald with N emulated Shimmer3 streaming at 512 Hz in real
//    time (--simulate, in-process), run three times: without MQTT, with MQTT (status, devices,
//    events), and with every device's calibrated samples published at 512 Hz (mqtt_data). The
//    daemon's CPU (CLOCK_PROCESS_CPUTIME_ID) over S seconds; the emulator's share is the same in
//    the three runs, so the differences are the MQTT cost. Also the messages written and dropped.
// 2. RPC latency: C calls of server.info to that daemon through the broker (MQTT 5 request /
//    response, one client connection) and C over HTTP (one connection per call), median, p90,
//    p99 and max.
// A private Mosquitto on a loopback port (tests/integration/mosquitto_process.hpp).
#include <sys/stat.h>
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "../integration/daemon_process.hpp"
#include "../integration/mosquitto_process.hpp"
#include "../integration/rpc_client.hpp"
#include "cli/mqtt_client.hpp"

using namespace shimmercal::testing;
using nlohmann::json;

namespace {

const std::string kToken = "lab-load-token-0123456789";

double cpu_seconds(pid_t pid) {
  clockid_t clock{};
  timespec ts{};
  if (::clock_getcpuclockid(pid, &clock) != 0 || ::clock_gettime(clock, &ts) != 0) return 0;
  return double(ts.tv_sec) + double(ts.tv_nsec) / 1e9;
}

double metric(const std::string& text, const std::string& series) {
  const auto at = text.find("\n" + series + " ");
  return at == std::string::npos ? 0 : std::stod(text.substr(at + series.size() + 2));
}

std::string metrics_of(const DaemonProcess& d) {
  return http_request(d.port(), http::verb::get, "/metrics", "", {{"Authorization", "Bearer " + kToken}}).body;
}

bool call_ok(const DaemonProcess& d, const std::string& method, const json& params) {
  const HttpReply r = rpc_post(d.port(), json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}},
                               {{"Authorization", "Bearer " + kToken}});
  return r.json_body().contains("result");
}

void print_latency(const char* what, std::vector<double> ms) {
  std::sort(ms.begin(), ms.end());
  const auto q = [&](double p) { return ms[std::min(ms.size() - 1, std::size_t(p * double(ms.size())))]; };
  std::printf("%-28s n=%zu median %.2f ms  p90 %.2f  p99 %.2f  max %.2f\n", what, ms.size(), q(0.5), q(0.9), q(0.99),
              ms.back());
}

}  // namespace

int main(int argc, char** argv) {
  int devices = 4, calls = 300;
  double seconds = 10;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--devices") devices = std::stoi(argv[i + 1]);
    else if (a == "--seconds") seconds = std::stod(argv[i + 1]);
    else if (a == "--calls") calls = std::stoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "usage: lab_load [--devices N] [--seconds S] [--calls C]\n");
      return 2;
    }
  }
  if (!MosquittoProcess::available()) {
    std::fprintf(stderr, "lab_load: mosquitto is not installed (scripts/setup installs it)\n");
    return 1;
  }
  MosquittoProcess broker({}, {});
  if (!broker.start()) {
    std::fprintf(stderr, "lab_load: the broker did not start:\n%s\n", broker.log().c_str());
    return 1;
  }
  const std::string token_file = (broker.dir() / "token").string();
  std::ofstream(token_file) << kToken << "\n";
  ::chmod(token_file.c_str(), 0600);

  std::string data;
  for (int i = 1; i <= devices; ++i) data += (data.empty() ? "" : ",") + ("sim-" + std::to_string(i) + "@512");

  struct Mode {
    const char* name;
    bool mqtt;
    bool data;
  };
  double base_cpu = -1;
  std::printf("%d devices at 512 Hz, %.0f s per run\n", devices, seconds);
  for (const Mode mode : {Mode{"no MQTT", false, false}, Mode{"MQTT, no data", true, false}, Mode{"MQTT + data 512 Hz", true, true}}) {
    std::vector<std::string> args = {"--simulate", std::to_string(devices), "--simulate-profiles", "shimmer3-ls016",
                                     "--token-file", token_file, "--host-name", "load", "--rate-limit-per-s", "100000",
                                     "--rate-limit-burst", "100000"};
    if (mode.mqtt) {
      args.insert(args.end(), {"--mqtt-url", broker.url()});
      if (mode.data) args.insert(args.end(), {"--mqtt-data", data});
    }
    DaemonProcess d(args);
    if (!d.start()) {
      std::fprintf(stderr, "lab_load: the daemon did not start:\n%s\n", d.log().c_str());
      return 1;
    }
    for (int i = 1; i <= devices; ++i) {
      const std::string id = "sim-" + std::to_string(i);
      if (!call_ok(d, "device.connect", {{"device", id}}) || !call_ok(d, "device.configure", {{"device", id}, {"rate_hz", 512}}) ||
          !call_ok(d, "device.startStreaming", {{"device", id}})) {
        std::fprintf(stderr, "lab_load: %s did not start streaming\n%s\n", id.c_str(), d.log().c_str());
        return 1;
      }
    }
    std::this_thread::sleep_for(std::chrono::seconds(2));
    const std::string m0 = metrics_of(d);
    const double cpu0 = cpu_seconds(d.pid());
    const auto t0 = std::chrono::steady_clock::now();
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    const double cpu1 = cpu_seconds(d.pid());
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string m1 = metrics_of(d);
    const double cpu_pct = 100.0 * (cpu1 - cpu0) / wall;
    if (base_cpu < 0) base_cpu = cpu_pct;
    const double written = metric(m1, "shimmercal_mqtt_written_total") - metric(m0, "shimmercal_mqtt_written_total");
    const double dropped = metric(m1, R"(shimmercal_mqtt_dropped_total{reason="queueFull"})") -
                           metric(m0, R"(shimmercal_mqtt_dropped_total{reason="queueFull"})");
    std::printf("%-20s daemon CPU %5.1f %% of a core (%+.2f %% per device vs no MQTT); MQTT messages %.0f/s, "
                "dropped %.0f\n",
                mode.name, cpu_pct, (cpu_pct - base_cpu) / devices, written / wall, dropped);

    if (mode.mqtt && !mode.data) {
      auto options = shimmercal::cli::broker_options(broker.url(), std::nullopt, std::nullopt);
      auto client = shimmercal::cli::BrokerClient::connect(*options);
      if (!client) {
        std::fprintf(stderr, "lab_load: %s\n", client.error().message.c_str());
        return 1;
      }
      std::vector<double> mqtt_ms, http_ms;
      (void)(*client)->call("shimmercal", "load", "server.info", json::object(), kToken, std::chrono::seconds(5));  // warm-up
      for (int i = 0; i < calls; ++i) {
        auto t = std::chrono::steady_clock::now();
        auto r = (*client)->call("shimmercal", "load", "server.info", json::object(), kToken, std::chrono::seconds(5));
        if (!r || !r->contains("result")) {
          std::fprintf(stderr, "lab_load: an MQTT call failed: %s\n", r ? r->dump().c_str() : r.error().message.c_str());
          return 1;
        }
        mqtt_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count());
        t = std::chrono::steady_clock::now();
        if (!call_ok(d, "server.info", json::object())) return 1;
        http_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count());
      }
      print_latency("RPC through the broker", mqtt_ms);
      print_latency("RPC over HTTP (for scale)", http_ms);
    }
  }
  return 0;
}
