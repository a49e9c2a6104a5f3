// daemon_load: the real shimmercald with N emulated Shimmers (a separate shimmer-sim process,
// real-time pacing, one loopback TCP link each, so the daemon's CPU is its own) streaming at R Hz, and M WebSocket clients each subscribed to the raw
// stream of every device. Prints packets/s the daemon decoded, its CPU (share of one core)
// and RSS, the end-to-end latency p50/p99/max from the emulator writing a sample to a client
// receiving the frame that carries it, and drops (lost packets, coalesced batches).
//
//   daemon_load [--devices N] [--rate HZ] [--subscribers M] [--seconds S] [--batch-ms B]
//               [--io-threads T] [--daemon PATH]
//
// --daemon runs another shimmercald binary (A/B comparisons of builds) with this program.
//
// CPU: the daemon's CLOCK_PROCESS_CPUTIME_ID over the window (all threads, exact), printed
// with two cross-checks over the same window: utime + stime of /proc/<pid>/stat and the sum
// of the threads' schedstat run times, with the threads that started or ended meanwhile.
//
// Latency: the emulator's `list` reports each device's 32768 Hz clock together with the
// host's CLOCK_MONOTONIC at that value; a batch's t0 (device clock of its first sample)
// maps onto CLOCK_MONOTONIC, and the client compares it with steady_clock (the same clock
// on Linux) on receipt. The first sample of a batch is the oldest, so this includes the
// batching delay.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cinttypes>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "../integration/daemon_process.hpp"
#include "../integration/process_figures.hpp"
#include "../integration/rpc_client.hpp"
#include "../integration/sim_process.hpp"

namespace {

using namespace shimmercal::testing;

struct Options {
  int devices = 32;
  double rate_hz = 512;
  int subscribers = 4;
  double seconds = 10;
  int batch_ms = 25;
  int io_threads = 0;  // 0: the daemon's default
  std::string daemon_binary;  // empty: this build's shimmercald
};

bool parse(int argc, char** argv, Options& o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return false;
    const std::string v = argv[++i];
    if (a == "--devices") o.devices = std::stoi(v);
    else if (a == "--rate") o.rate_hz = std::stod(v);
    else if (a == "--subscribers") o.subscribers = std::stoi(v);
    else if (a == "--seconds") o.seconds = std::stod(v);
    else if (a == "--batch-ms") o.batch_ms = std::stoi(v);
    else if (a == "--io-threads") o.io_threads = std::stoi(v);
    else if (a == "--daemon") o.daemon_binary = v;
    else return false;
  }
  return o.devices >= 1 && o.devices <= 64 && o.subscribers >= 1 && o.seconds > 0;
}

// The same two other ways, to check the figure: utime + stime of /proc/<pid>/stat (tick
// samples the kernel scales to the precise total), and the run time of each living thread
// (/proc/<pid>/task/<tid>/schedstat, nanoseconds), by thread id.
double stat_cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close = text.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(text.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / double(::sysconf(_SC_CLK_TCK));
}

std::map<std::string, double> thread_cpu_seconds(pid_t pid) {
  std::map<std::string, double> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream in(e.path() / "schedstat");
    double ns = 0;
    if (in >> ns) out[e.path().filename().string()] = ns / 1e9;
  }
  return out;
}

int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

struct ClockMap {
  uint64_t ticks = 0;
  int64_t steady_ns = 0;
};

struct SubscriberTally {
  std::vector<double> latency_ms;
  uint64_t batches = 0, samples = 0, coalesced = 0, lost = 0;
  std::string error;
};

std::string fmt_percent(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f", v);
  return text;
}

double percentile(std::vector<double>& v, double p) {
  if (v.empty()) return 0;
  const std::size_t k = std::min(v.size() - 1, std::size_t(p * double(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
  return v[k];
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!parse(argc, argv, o)) {
    std::fprintf(stderr, "usage: daemon_load [--devices N] [--rate HZ] [--subscribers M] [--seconds S] [--batch-ms B] [--io-threads T] [--daemon PATH]\n");
    return 2;
  }
  SimProcess sim({"--devices", std::to_string(o.devices), "--profile", "shimmer3-ls016", "--tcp-base-port", "0",
                  "--seed", "3"});
  std::vector<std::string> uris;
  for (int d = 0; d < o.devices; ++d) {
    const json line = json::parse(sim.read_line(), nullptr, false);
    if (!line.is_object()) {
      std::fprintf(stderr, "shimmer-sim did not start\n");
      return 1;
    }
    uris.push_back("tcp://127.0.0.1:" + std::to_string(line["tcpPort"].get<int>()));
  }
  sim.read_line();  // ready
  std::vector<std::string> daemon_args{"--stream-batch-ms", std::to_string(o.batch_ms), "--log-level", "warn",
                                       "--max-connections", "1000", "--rate-limit-per-s", "100000",
                                       "--rate-limit-burst", "100000", "--send-queue-messages", "4096"};
  if (o.io_threads > 0) daemon_args.insert(daemon_args.end(), {"--io-threads", std::to_string(o.io_threads)});
  // Every subscriber (and the control client) connects from 127.0.0.1, and WebSockets are
  // never evicted: beyond 16 they need the per-client limit raised. Only then, so that an A/B
  // run against a daemon older than the key still starts.
  if (o.subscribers + 1 > 16) daemon_args.insert(daemon_args.end(), {"--max-connections-per-client", "1000"});
  DaemonProcess daemon(daemon_args);
  if (!o.daemon_binary.empty()) daemon.set_binary(o.daemon_binary);
  if (!daemon.start()) {
    std::fprintf(stderr, "shimmercald did not start:\n%s\n", daemon.log().c_str());
    return 1;
  }
  WsClient ctl;
  if (ctl.connect(daemon.port()).ec) return 1;
  int id = 0;
  std::vector<std::string> devices;  // ids, by emulator index
  for (const auto& uri : uris) {
    const json r = ctl.call(WsClient::request(++id, "devices.add", {{"uri", uri}}));
    if (!r.contains("result")) return 1;
    devices.push_back(r["result"]["id"].get<std::string>());
  }
  const auto all = [&](const std::string& method, const std::function<json(const std::string&)>& params) {
    std::vector<int> ids;
    for (const auto& dev : devices) {
      ids.push_back(++id);
      ctl.send(WsClient::request(id, method, params(dev)));
    }
    for (int i : ids) {
      const json r = ctl.wait_response(i, 60s);
      if (!r.contains("result")) {
        std::fprintf(stderr, "%s failed: %s\n", method.c_str(), r.dump().c_str());
        std::exit(1);
      }
    }
  };
  all("device.connect", [](const std::string& d) { return json{{"device", d}}; });
  all("device.configure", [&](const std::string& d) { return json{{"device", d}, {"rate_hz", o.rate_hz}}; });
  all("device.startStreaming", [](const std::string& d) { return json{{"device", d}}; });

  // Device clock -> CLOCK_MONOTONIC, per device.
  const json list = sim.command("list");
  std::map<std::string, ClockMap> clocks;
  for (const auto& d : list["devices"]) {
    clocks[devices.at(std::size_t(d["device"].get<int>()))] =
        ClockMap{d["clock_ticks"].get<uint64_t>(), d["clock_steady_ns"].get<int64_t>()};
  }
  if (clocks.size() != std::size_t(o.devices)) {
    std::fprintf(stderr, "the emulator's list has no clocks: %s\n", list.dump().c_str());
    return 1;
  }

  std::vector<SubscriberTally> tallies(std::size_t(o.subscribers));
  std::atomic<bool> measuring{false}, done{false};
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int s = 0; s < o.subscribers; ++s) {
    threads.emplace_back([&, s] {
      SubscriberTally& t = tallies[std::size_t(s)];
      WsClient ws;
      if (ws.connect(daemon.port()).ec) {
        t.error = "connect failed";
        ++ready;
        return;
      }
      std::map<std::string, std::string> device_of;  // subscription -> device
      int sub_id = 0;
      for (const auto& dev : devices) {
        const json r = ws.call(WsClient::request(++sub_id, "stream.subscribe", {{"device", dev}, {"kind", "raw"}}));
        if (!r.contains("result")) {
          t.error = r.dump();
          break;
        }
        device_of[r["result"]["subscription"].get<std::string>()] = dev;
      }
      ++ready;
      std::map<std::string, uint64_t> last_seq;
      const auto take = [&](const std::string& text) {
        const int64_t now = steady_ns();
        if (!measuring) return;
        const json n = json::parse(text, nullptr, false);
        if (!n.is_object() || n.value("method", "") != "stream.data") return;
        const json& r = n["params"]["result"];
        const std::string& dev = r["device"].get_ref<const std::string&>();
        const auto c = clocks.find(dev);
        if (c == clocks.end()) return;
        // t0 in device ticks; the connection's unwrapping may differ from the emulator's
        // clock by whole 2^24 wraps, so compare modulo 2^24.
        const auto t0_ticks = uint64_t(std::llround(r["t0"].get<double>() * 32768.0));
        int64_t delta = int64_t((t0_ticks - c->second.ticks) & 0xFFFFFF);
        if (delta >= (1 << 23)) delta -= (1 << 24);
        const int64_t sent_ns = c->second.steady_ns + delta * 1'000'000'000 / 32768;
        t.latency_ms.push_back(double(now - sent_ns) / 1e6);
        const uint64_t seq = r["seq"].get<uint64_t>();
        auto& last = last_seq[dev];
        if (last != 0 && seq > last + 1) t.coalesced += seq - last - 1;
        last = seq;
        ++t.batches;
        t.samples += r["samples"].size();
        t.lost += r.value("lost", 0u);
      };
      while (!done) {
        const auto f = ws.read(500ms);
        if (f.kind == WsFrame::Timeout) continue;
        if (f.kind != WsFrame::Message) {
          t.error = "connection ended (close code " + std::to_string(f.close_code) + ")";
          break;
        }
        take(f.text);
      }
      ws.close();
    });
  }
  while (ready < o.subscribers) std::this_thread::sleep_for(10ms);
  std::this_thread::sleep_for(1s);  // settle

  const auto packets = [&] {
    uint64_t total = 0, lost = 0;
    const json r = ctl.call(WsClient::request(++id, "devices.list"), 20s);
    for (const auto& d : r["result"]["devices"]) {
      total += d["counters"]["packets"].get<uint64_t>();
      lost += d["counters"]["lost_packets"].get<uint64_t>();
    }
    return std::pair{total, lost};
  };
  const auto [packets0, lost0] = packets();
  const double cpu0 = cpu_seconds(daemon.pid()), stat0 = stat_cpu_seconds(daemon.pid());
  const auto threads0 = thread_cpu_seconds(daemon.pid());
  const auto t0 = std::chrono::steady_clock::now();
  measuring = true;
  std::this_thread::sleep_for(std::chrono::duration<double>(o.seconds));
  measuring = false;
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu1 = cpu_seconds(daemon.pid()), stat1 = stat_cpu_seconds(daemon.pid());
  const auto threads1 = thread_cpu_seconds(daemon.pid());
  const long rss = rss_kib(daemon.pid());
  // The counters reach snapshots from the housekeeping tick: the packet rate is taken over
  // a window long enough for that not to matter.
  const auto [packets1, lost1] = packets();
  done = true;
  for (auto& t : threads) t.join();

  std::vector<double> latency;
  uint64_t batches = 0, samples = 0, coalesced = 0, lost_in_batches = 0;
  for (const auto& t : tallies) {
    if (!t.error.empty()) std::fprintf(stderr, "subscriber: %s\n", t.error.c_str());
    latency.insert(latency.end(), t.latency_ms.begin(), t.latency_ms.end());
    batches += t.batches;
    samples += t.samples;
    coalesced += t.coalesced;
    lost_in_batches += t.lost;
  }
  std::vector<double> sorted = latency;
  const double p50 = percentile(sorted, 0.50), p99 = percentile(sorted, 0.99);
  const double max = sorted.empty() ? 0 : *std::max_element(sorted.begin(), sorted.end());
  std::printf("daemon_load: %d devices x %g Hz, %d subscribers (each on every device), %g s, batch %d ms\n", o.devices,
              o.rate_hz, o.subscribers, o.seconds, o.batch_ms);
  std::printf("  packets decoded   %.0f /s (nominal %.0f /s)\n", double(packets1 - packets0) / wall,
              o.devices * o.rate_hz);
  std::printf("  daemon CPU        %.1f %% of one core\n", 100.0 * (cpu1 - cpu0) / wall);
  {
    double threads_sum = 0;
    std::string per_thread;
    int started = 0, ended = 0;
    for (const auto& [tid, s1] : threads1) {
      const auto before = threads0.find(tid);
      if (before == threads0.end()) {
        ++started;
        continue;
      }
      threads_sum += s1 - before->second;
      per_thread += (per_thread.empty() ? "" : " + ") + fmt_percent(100.0 * (s1 - before->second) / wall);
    }
    for (const auto& [tid, s0] : threads0) ended += threads1.count(tid) ? 0 : 1;
    std::printf("    cross-checks    /proc stat %.1f %%, threads' schedstat %.1f %% (%s; %d started, %d ended)\n",
                100.0 * (stat1 - stat0) / wall, 100.0 * threads_sum / wall, per_thread.c_str(), started, ended);
  }
  std::printf("  daemon RSS        %.1f MiB\n", double(rss) / 1024.0);
  std::printf("  notifications     %.0f /s received, %.0f samples/s\n", double(batches) / wall, double(samples) / wall);
  std::printf("  latency (oldest sample of a batch, emulator write -> client receive)  p50 %.1f ms  p99 %.1f ms  max %.1f ms\n",
              p50, p99, max);
  std::printf("  drops             lost packets %" PRIu64 ", lost in batches %" PRIu64 ", coalesced batches %" PRIu64 "\n",
              lost1 - lost0, lost_in_batches, coalesced);
  return 0;
}
