// shimmercal-soak: the real shimmercald under faults for a given time (docs/reliability.md,
// "Soak"). It starts the daemon with emulated Shimmers streaming (--simulate, the emulator's
// control port) and meanwhile:
//  - WebSocket clients read every device's stream: normal ones, slow ones (reading with
//    delays) and one that never reads after subscribing (to the streams and the events);
//  - calibrations run several at a time, cycling through devices and sensors, the emulator
//    making the motions; each must end solved or with a specific error, never stuck;
//  - faults hit a subset of the devices through the emulator's control channel (link drops,
//    lost and corrupt bytes, stalls, a device that stops answering, lost, refused and slow
//    replies while it reconnects), and clients misbehave (abrupt closes, resets, half
//    requests, a client that stops reading and sending without closing).
// At the end it stops the daemon with SIGTERM and reads the history file offline. It prints
// one line per criterion (PASS or FAIL and the figure) and exits 1 when any failed.
//
//   shimmercal-soak [--daemon PATH] [--duration-s S] [--devices N] [--faulted N]
//                   [--rate-hz R] [--calibrations N] [--seed S] [--stuck-s S]
//                   [--drain-timeout-ms MS] [--daemon-log FILE] [--keep-solved-runs]
//
// Everything runs on loopback; every wait is bounded, so the program ends by itself.
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "../integration/control_client.hpp"
#include "../integration/daemon_process.hpp"
#include "../integration/process_figures.hpp"
#include "../integration/rpc_client.hpp"
#include "daemon/storage/history_store.hpp"

namespace {

using namespace shimmercal::testing;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string daemon;  // empty: this build's shimmercald
  double duration_s = 600;
  int devices = 16;
  int faulted = 6;  // the last ones
  double rate_hz = 512;
  int calibrations = 4;  // at a time
  uint64_t seed = 1;
  double stuck_s = 90;  // a calibration with no reply or motion for this long is stuck
  int drain_timeout_ms = 10000;
  std::string daemon_log;  // a copy of the daemon's output
  bool keep_solved_runs = false;  // no calibration.abort after a solve (measures what they hold)
};

bool parse(int argc, char** argv, Options& o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--keep-solved-runs") {
      o.keep_solved_runs = true;
      continue;
    }
    if (i + 1 >= argc) return false;
    const std::string v = argv[++i];
    if (a == "--daemon") o.daemon = v;
    else if (a == "--duration-s") o.duration_s = std::stod(v);
    else if (a == "--devices") o.devices = std::stoi(v);
    else if (a == "--faulted") o.faulted = std::stoi(v);
    else if (a == "--rate-hz") o.rate_hz = std::stod(v);
    else if (a == "--calibrations") o.calibrations = std::stoi(v);
    else if (a == "--seed") o.seed = std::stoull(v);
    else if (a == "--stuck-s") o.stuck_s = std::stod(v);
    else if (a == "--drain-timeout-ms") o.drain_timeout_ms = std::stoi(v);
    else if (a == "--daemon-log") o.daemon_log = v;
    else return false;
  }
  return o.duration_s >= 20 && o.devices >= 2 && o.devices <= 64 && o.faulted >= 1 && o.faulted < o.devices &&
         o.calibrations >= 1 && o.calibrations <= o.devices && o.rate_hz > 0 && o.stuck_s > 0;
}

int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}
double since_s(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Sleeps up to `seconds`, returning early (false) once `stop` is set.
bool sleep_unless(const std::atomic<bool>& stop, double seconds) {
  const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  while (Clock::now() < end) {
    if (stop) return false;
    std::this_thread::sleep_for(std::min<Clock::duration>(100ms, end - Clock::now()));
  }
  return !stop;
}

std::string reply_code(const json& response) {
  if (!response.is_object()) return "noReply";
  if (response.contains("result")) return "ok";
  return response.contains("error") ? response["error"]["data"].value("code", "unknown") : "unknown";
}

// ---- Live data --------------------------------------------------------------------------

// One stream as one client saw it, from the batches' seq, t0 and sample counts: samples the
// daemon skipped (coalesced for a slow client: seq jumps) and gaps in device time that seq
// does not explain (samples lost before the client: the link, the parser, the publisher).
struct StreamTally {
  double rate_hz = 0;
  uint64_t batches = 0, samples = 0, lost = 0;
  uint64_t coalesced_batches = 0, coalesced_samples = 0;
  uint64_t gaps = 0;
  int64_t gap_samples = 0;
  std::optional<double> first_t0, next_t0;
  uint64_t last_seq = 0;
  int64_t first_rx_ns = 0, last_rx_ns = 0;

  void add(double t0, std::size_t count, uint64_t seq, uint64_t lost_in_batch, int64_t rx_ns) {
    if (!first_t0) {
      first_t0 = t0;
      first_rx_ns = rx_ns;
    } else if (last_seq != 0 && seq > last_seq + 1) {
      coalesced_batches += seq - last_seq - 1;
      coalesced_samples += uint64_t(std::max(0.0, std::round((t0 - *next_t0) * rate_hz)));
    } else if (std::fabs(t0 - *next_t0) > 0.5 / rate_hz) {
      ++gaps;
      gap_samples += int64_t(std::round((t0 - *next_t0) * rate_hz));
    }
    last_seq = seq;
    next_t0 = t0 + double(count) / rate_hz;
    last_rx_ns = rx_ns;
    ++batches;
    samples += count;
    lost += lost_in_batch;
  }
  // Samples the device time covered, and those the wall-clock time of reception would.
  double covered() const { return first_t0 ? (*next_t0 - *first_t0) * rate_hz : 0; }
  double expected_by_wall() const { return double(last_rx_ns - first_rx_ns) / 1e9 * rate_hz; }
};

struct Reader {
  enum class Pace { Normal, SlowSteady, SlowBursts };
  Reader() = default;
  Reader(std::string n, std::string k, Pace p = Pace::Normal) : name(std::move(n)), kind(std::move(k)), pace(p) {}
  std::string name;
  std::string kind;  // raw or calibrated
  Pace pace = Pace::Normal;
  std::vector<StreamTally> streams;  // by device index
  uint64_t frames = 0;
  std::string ended;  // how the connection ended
  unsigned close_code = 0;
  bool ended_before_drain = false;
  std::string error;
};

// ---- What the threads share -------------------------------------------------------------

struct Device {
  int index = 0;
  std::string id;       // sim-1 ...
  std::string profile;  // the emulator's
  bool faulted = false;
  std::vector<std::string> sensors;
};

struct RunRecord {
  std::string device, sensor, outcome, detail;
  bool faulted = false;
  double seconds = 0;
};

struct FaultEpisode {
  std::string device, fault;
  bool recovered = false;
  double recovery_s = 0;  // from the fault's end to streaming again
};

struct Shared {
  Options o;
  uint16_t port = 0, control_port = 0;
  Clock::time_point t0 = Clock::now();
  std::vector<Device> devices;
  std::unique_ptr<std::atomic<int64_t>[]> last_rx_ns;  // per device: the newest batch any normal reader got

  std::atomic<bool> stop_faults{false}, stop_runs{false}, stop_clients{false}, draining{false};
  std::atomic<bool> readers_give_up{false};  // failsafe: the daemon is gone
  std::atomic<int> readers_ended{0};

  std::mutex m;
  std::vector<RunRecord> runs;
  std::set<int64_t> committed;  // history ids calibration.solve replied with
  std::vector<FaultEpisode> episodes;
  std::vector<int> cycle;  // device indices in calibration order: unfaulted and faulted alternating
  std::set<int> busy_devices;  // held by a calibration worker
  uint64_t next_pair = 0;
  std::vector<std::string> stuck;  // what got stuck, with how long
  int client_faults = 0, client_fault_refusals = 0;
  std::string half_open_result, never_reader_result;
  std::optional<double> first_slow_close_s;  // when /metrics first counted a slow-client close

  std::string device_id(int i) const { return devices[std::size_t(i)].id; }
  int device_index(const std::string& id) const {
    // "sim-N" -> N - 1
    return id.rfind("sim-", 0) == 0 ? std::stoi(id.substr(4)) - 1 : -1;
  }
};

// A metric's value in the Prometheus text of /metrics (the sum over its label sets).
double metric(const std::string& text, const std::string& name) {
  double sum = 0;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(name, 0) != 0 || line.size() <= name.size()) continue;
    const char next = line[name.size()];
    if (next != ' ' && next != '{') continue;
    sum += std::stod(line.substr(line.rfind(' ') + 1));
  }
  return sum;
}

// ---- Stream readers ---------------------------------------------------------------------

void read_stream(Shared& s, Reader& r, bool normal);

void run_reader(Shared& s, Reader& r, bool normal) {
  read_stream(s, r, normal);
  ++s.readers_ended;
}

void read_stream(Shared& s, Reader& r, bool normal) {
  WsClient ws;
  if (ws.connect(s.port).ec) {
    r.error = "connect failed";
    return;
  }
  std::map<std::string, int> index_of;  // subscription -> device index
  r.streams.resize(s.devices.size());
  for (const auto& d : s.devices) {
    const json sub = ws.call(WsClient::request(d.index + 1, "stream.subscribe", {{"device", d.id}, {"kind", r.kind}}));
    if (reply_code(sub) != "ok") {
      r.error = d.id + ": stream.subscribe -> " + sub.dump().substr(0, 200);
      return;
    }
    index_of[sub["result"]["subscription"].get<std::string>()] = d.index;
    r.streams[std::size_t(d.index)].rate_hz = sub["result"]["rate_hz"].get<double>();
  }
  const auto take = [&](const json& n, int64_t rx_ns) {
    if (!n.is_object() || n.value("method", "") != "stream.data") return;
    const auto it = index_of.find(n["params"].value("subscription", ""));
    if (it == index_of.end()) return;
    const json& b = n["params"]["result"];
    r.streams[std::size_t(it->second)].add(b["t0"].get<double>(), b["samples"].size(), b["seq"].get<uint64_t>(),
                                           b.value("lost", uint64_t(0)), rx_ns);
    if (normal) {
      auto& last = s.last_rx_ns[std::size_t(it->second)];
      if (rx_ns > last) last = rx_ns;
    }
  };
  for (const auto& n : ws.notifications) take(n, steady_ns());
  ws.notifications.clear();
  while (!s.readers_give_up) {
    // A long bound: a read that times out is cancelled, and Beast ends a WebSocket whose read
    // was cancelled; 16 streaming devices send a frame every few milliseconds.
    const WsFrame f = ws.read(30s);
    if (f.kind == WsFrame::Timeout) {
      r.error = "no frame for 30 s";
      r.ended_before_drain = !s.draining;
      return;
    }
    if (f.kind != WsFrame::Message) {
      r.ended = f.kind == WsFrame::Closed ? "closed " + std::to_string(f.close_code) + " " + f.close_reason
                                          : "cut: " + f.ec.message();
      r.close_code = f.close_code;
      r.ended_before_drain = !s.draining;
      return;
    }
    ++r.frames;
    take(json::parse(f.text, nullptr, false), steady_ns());
    if (r.pace == Reader::Pace::SlowSteady) std::this_thread::sleep_for(20ms);
    if (r.pace == Reader::Pace::SlowBursts && r.frames % 200 == 0) std::this_thread::sleep_for(2s);
  }
  r.ended = "still reading its backlog when the daemon had gone";
}

// What a client that stopped reading finally finds: the bytes the daemon had sent, then
// either the end of the connection (the daemon closed it) or bytes that keep coming.
std::string final_read(WsClient& ws) {
  const WsClient::RawDrain d = ws.drain_raw(5s);
  const std::string got = std::to_string(d.bytes / 1024) + " KiB";
  return d.closed ? "closed by the daemon (" + d.ec.message() + " after " + got + ")"
                  : "open (still receiving after " + got + ")";
}

// ---- Calibrations -----------------------------------------------------------------------

// One calibration client: its own WebSocket (its own leases) and emulator control
// connection. The calibration_script.hpp helpers are GoogleTest assertions; here a failed
// step is an outcome to count, not a test failure, so the waits return what they saw.
class Calibrator {
 public:
  Calibrator(Shared& s, int worker) : s_(s), worker_(worker), control_(s.control_port) {
    connected_ = !ws_.connect(s_.port).ec;
  }
  bool connected() const { return connected_; }

  // One run of the cycle after another until the soak ends.
  void loop() {
    while (!s_.stop_runs) {
      const auto pair = next_pair();
      if (!pair) {
        std::this_thread::sleep_for(200ms);
        continue;
      }
      one(pair->first, pair->second);
      std::lock_guard lock(s_.m);
      s_.busy_devices.erase(pair->first);
    }
  }

  // One run, counted with the others.
  void one(int device, const std::string& sensor) {
    const Device& d = s_.devices[std::size_t(device)];
    const auto started = Clock::now();
    std::string detail;
    const std::string outcome = connected() ? run(d, sensor, detail) : "noConnection";
    std::lock_guard lock(s_.m);
    s_.runs.push_back({d.id, sensor, outcome, detail, d.faulted, since_s(started)});
  }

  // The time of the last reply or emulator answer, for the stuck watch.
  int64_t last_progress_ns() const { return progress_ns_; }
  std::string doing() const {
    std::lock_guard lock(doing_m_);
    return doing_;
  }

 private:
  // The next (device, sensor) of the cycle whose device no other worker holds.
  std::optional<std::pair<int, std::string>> next_pair() {
    progressed();
    std::lock_guard lock(s_.m);
    const std::size_t n = s_.devices.size();
    for (std::size_t tries = 0; tries < n; ++tries) {
      const uint64_t k = s_.next_pair++;
      const Device& d = s_.devices[std::size_t(s_.cycle[k % n])];
      if (s_.busy_devices.count(d.index)) continue;
      s_.busy_devices.insert(d.index);
      return std::pair{d.index, d.sensors[(k / n + std::size_t(d.index)) % d.sensors.size()]};
    }
    return std::nullopt;
  }

  void set_doing(std::string what) {
    std::lock_guard lock(doing_m_);
    doing_ = std::move(what);
  }
  void progressed() { progress_ns_ = steady_ns(); }

  json call(const std::string& method, json params, std::chrono::seconds timeout = 60s) {
    set_doing(method + " " + params.dump().substr(0, 120));
    json r = ws_.call(WsClient::request(++next_id_, method, std::move(params)), timeout);
    progressed();
    if (!r.is_object()) {
      std::lock_guard lock(s_.m);
      s_.stuck.push_back(method + ": no reply within " + std::to_string(timeout.count()) + " s (worker " +
                         std::to_string(worker_) + ")");
    }
    return r;
  }
  json control(const std::string& line, std::chrono::seconds timeout = 10s) {
    set_doing("emulator: " + line);
    json r = control_.command(line, timeout);
    progressed();
    return r;
  }

  // Waits until the run's stillness detector has seen the device still for 1.5 s (what a
  // static step right after a motion needs), at most 30 s.
  void wait_still(const Device& d, const std::string& sensor) {
    const auto end = Clock::now() + 30s;
    while (Clock::now() < end && !s_.stop_runs) {
      const json st = call("calibration.status", {{"device", d.id}, {"sensor", sensor}});
      if (reply_code(st) != "ok") return;
      const json& r = st["result"];
      const json& m = r["motion"];
      if (m.value("judged", false) && m.value("still", false) && m.contains("still_since_s") &&
          r["device_time_s"].get<double>() - m["still_since_s"].get<double>() >= 1.5)
        return;
      std::this_thread::sleep_for(200ms);
    }
  }

  // How a rotation that ended by itself (or was ended) came out: completed, or the code of
  // its stepFailed event.
  std::string rotation_outcome(const Device& d, const std::string& sensor, const std::string& step, double bound_s) {
    const auto end = Clock::now() + std::chrono::duration<double>(bound_s);
    json st;
    while (Clock::now() < end) {
      st = call("calibration.status", {{"device", d.id}, {"sensor", sensor}});
      if (reply_code(st) != "ok") return reply_code(st);
      if (!st["result"].contains("active_step")) break;
      if (s_.stop_runs) return "abandoned";
      std::this_thread::sleep_for(250ms);
    }
    if (st.is_object() && st["result"].contains("active_step")) {
      // Not ended by itself within the motion: end it, which judges what was captured.
      const json ended = call("calibration.endStep", {{"device", d.id}, {"sensor", sensor}, {"step", step}});
      if (reply_code(ended) != "ok") return reply_code(ended);
      st = call("calibration.status", {{"device", d.id}, {"sensor", sensor}});
    }
    const json& done = st["result"]["completed_steps"];
    if (!done.empty() && done.back().value("step", "") == step) return "ok";
    for (const auto& n : ws_.notifications) {
      const json& e = n["params"]["result"];
      if (e.value("type", "") == "stepFailed" && e.value("step", "") == step && e.value("device", d.id) == d.id)
        return e["error"].value("code", "unknown");
    }
    return "rotationNotRecorded";
  }

  // One step of the procedure, with the motion it needs. "ok" or the error code.
  std::string step(const Device& d, const std::string& sensor, const std::string& name) {
    const std::string D = std::to_string(d.index);
    ws_.notifications.clear();
    if (name.size() == 2 && (name[1] == '+' || name[1] == '-')) {
      control("face " + D + " " + name);
      control("wait-idle " + D, 30s);
      const json r = call("calibration.beginStep",
                          {{"device", d.id}, {"sensor", sensor}, {"step", "face"}, {"faces", json::array({name})}, {"timeout_s", 30}});
      return reply_code(r);
    }
    if (name == "stationary") {
      control("face " + D + " z+");
      control("wait-idle " + D, 30s);
      wait_still(d, sensor);
      return reply_code(call("calibration.beginStep", {{"device", d.id}, {"sensor", sensor}, {"step", name}, {"timeout_s", 30}}));
    }
    if (name == "rotate-x" || name == "rotate-y" || name == "rotate-z") {
      const std::string begun = reply_code(call("calibration.beginStep", {{"device", d.id}, {"sensor", sensor}, {"step", name}}));
      if (begun != "ok") return begun;
      control("turn " + D + " " + name.substr(7) + " 360 4");
      control("wait-idle " + D, 30s);
      return rotation_outcome(d, sensor, name, 20);
    }
    if (name == "rotate-xyz") {
      const std::string begun = reply_code(call("calibration.beginStep", {{"device", d.id}, {"sensor", sensor}, {"step", name}}));
      if (begun != "ok") return begun;
      control("tumble " + D + " 40 120");
      const std::string outcome = rotation_outcome(d, sensor, name, 50);
      control("wait-idle " + D, 60s);  // the rest of the tumble, before the next motion
      return outcome;
    }
    return "soakCannotDrive:" + name;
  }

  std::string run(const Device& d, const std::string& sensor, std::string& detail) {
    const json sub = call("events.subscribe", {{"device", d.id}});
    const std::string subscription = sub.is_object() ? sub["result"].value("subscription", "") : "";
    // Every run ends with calibration.abort, solved or not, as a script that is done does: the
    // solutions are in the history, and a solved run left in the daemon (as the dashboard
    // leaves it) holds its samples until the next run of that device and sensor, memory that
    // would hide a leak in the RSS figure (docs/reliability.md, "Soak"; --keep-solved-runs
    // leaves them).
    const auto finish = [&](std::string outcome) {
      if (outcome != "solved" || !s_.o.keep_solved_runs) call("calibration.abort", {{"device", d.id}, {"sensor", sensor}});
      if (!subscription.empty()) call("events.unsubscribe", {{"subscription", subscription}});
      call("device.release", {{"device", d.id}});
      ws_.notifications.clear();
      return outcome;
    };
    const json started = call("calibration.start", {{"device", d.id}, {"sensor", sensor}});
    if (reply_code(started) != "ok") return finish(reply_code(started));
    for (const auto& name : started["result"]["required_steps"]) {
      if (s_.stop_runs) return finish("abandoned");
      const std::string r = step(d, sensor, name.get<std::string>());
      if (r != "ok") {
        detail = name.get<std::string>();
        return finish(r);
      }
    }
    std::string outcome;
    for (const std::string method : {"best", "shimmer"}) {
      const json solved = call("calibration.solve", {{"device", d.id}, {"sensor", sensor}, {"method", method}});
      if (reply_code(solved) == "ok" && solved["result"].contains("history_id")) {
        std::lock_guard lock(s_.m);
        s_.committed.insert(solved["result"]["history_id"].get<int64_t>());
      }
      // The Shimmer method is the outcome (best may refuse what it cannot estimate well).
      if (method == "shimmer") outcome = reply_code(solved) == "ok" ? "solved" : reply_code(solved);
    }
    detail = "solve";
    return finish(outcome);
  }

  Shared& s_;
  int worker_;
  bool connected_ = false;
  WsClient ws_;
  ControlClient control_;
  int next_id_ = 0;
  std::atomic<int64_t> progress_ns_{steady_ns()};
  mutable std::mutex doing_m_;
  std::string doing_;
};

// ---- Device faults ----------------------------------------------------------------------

struct FaultPlanStep {
  std::string name;
  std::vector<std::string> commands;  // "fault D ..." without "fault D"
  double hold_s = 0;                  // then "fault D clear"
};

std::vector<FaultPlanStep> fault_menu() {
  return {
      {"drop", {"drop"}, 0},
      {"drop, first reply lost", {"drop", "omit-ack"}, 3},
      {"drop, first command refused", {"drop", "nack"}, 3},
      {"drop, replies 1.5 s late", {"drop", "delay-ack 1500"}, 8},
      {"stall 1.5 s", {"stall 1.5"}, 2},
      {"stall 5 s", {"stall 5"}, 5.5},
      {"mute (stops answering)", {"mute *"}, 0},  // * = 4..12 s, held as long
      {"corrupt bytes 0.1 %", {"corrupt 0.001"}, 5},
      {"lost bytes 0.1 %", {"lose 0.001"}, 5},
  };
}

// Faults on one device, one at a time, each followed by the wait until it streams again.
void fault_loop(Shared& s, const Device& d, uint64_t seed) {
  ControlClient control(s.control_port);
  auto ws = std::make_unique<WsClient>();
  ws->connect(s.port);
  std::mt19937_64 rng(seed);
  const auto menu = fault_menu();
  int id = 0;
  const std::string D = std::to_string(d.index);
  std::size_t next = std::size_t(d.index) % menu.size();
  while (sleep_unless(s.stop_faults, std::uniform_real_distribution<double>(4, 10)(rng))) {
    const FaultPlanStep& f = menu[next++ % menu.size()];
    double hold = f.hold_s;
    std::string name = f.name;
    for (std::string c : f.commands) {
      if (c == "mute *") {
        const int mute_s = std::uniform_int_distribution<int>(4, 12)(rng);
        c = "mute " + std::to_string(mute_s);
        hold = mute_s;
        name = "mute " + std::to_string(mute_s) + " s (stops answering)";
      }
      control.command("fault " + D + " " + c);
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(hold));
    control.command("fault " + D + " clear");
    const int64_t cleared_ns = steady_ns();
    const auto cleared = Clock::now();
    FaultEpisode e{d.id, name, false, 0};
    // Back to streaming: the daemon says so and samples arrive again after the fault's end.
    while (since_s(cleared) < 60) {
      const json g = ws->call(WsClient::request(++id, "device.get", {{"device", d.id}}), 30s);
      if (!g.is_object()) {  // no answer in time: that WebSocket is over (see read_stream); a new one
        ws = std::make_unique<WsClient>();
        ws->connect(s.port);
      }
      const bool streaming = reply_code(g) == "ok" && g["result"].value("state", "") == "streaming";
      if (streaming && s.last_rx_ns[std::size_t(d.index)] > cleared_ns + 500'000'000) {
        e.recovered = true;
        e.recovery_s = since_s(cleared);
        break;
      }
      ws->notifications.clear();
      std::this_thread::sleep_for(250ms);
    }
    if (!e.recovered) e.recovery_s = since_s(cleared);
    std::lock_guard lock(s.m);
    s.episodes.push_back(e);
  }
}

// ---- Client faults ----------------------------------------------------------------------

int loopback_socket(uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Closes with a reset (SO_LINGER 0) instead of an orderly shutdown.
void close_with_reset(int fd) {
  const linger l{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  ::close(fd);
}

// Misbehaving clients, one after the other, each followed by a check that the daemon
// still serves; and the half-open client, which subscribes, reads for a while, then neither
// reads nor sends again and never closes.
void client_fault_loop(Shared& s) {
  WsClient half_open;
  const bool half_open_up = !half_open.connect(s.port, WsOptions().with_receive_buffer(4096)).ec;
  for (const auto& d : s.devices)
    if (half_open_up) half_open.call(WsClient::request(d.index + 1, "stream.subscribe", {{"device", d.id}, {"kind", "raw"}}));
  for (const auto until = Clock::now() + 3s; half_open_up && Clock::now() < until;) half_open.read(100ms);
  const double half_open_since_s = since_s(s.t0);

  const std::string host = "Host: 127.0.0.1:" + std::to_string(s.port) + "\r\n";
  int k = 0;
  while (sleep_unless(s.stop_clients, 1.0)) {
    switch (k++ % 4) {
      case 0: {  // a WebSocket subscriber that vanishes: its socket closes, no close frame
        auto ws = std::make_unique<WsClient>();
        if (!ws->connect(s.port).ec) {
          ws->call(WsClient::request(1, "stream.subscribe", {{"device", s.device_id(0)}, {"kind", "raw"}}));
          ws->call(WsClient::request(2, "events.subscribe", json::object()));
          ws->read(300ms);
        }
        break;  // destroyed here
      }
      case 1: {  // a WebSocket upgrade cut by a reset halfway through its request
        const int fd = loopback_socket(s.port);
        if (fd < 0) break;
        const std::string half = "GET /ws HTTP/1.1\r\n" + host + "Upgrade: websocket\r\nConnection: Upgrade\r\n";
        ::send(fd, half.data(), half.size(), MSG_NOSIGNAL);
        close_with_reset(fd);
        break;
      }
      case 2: {  // an HTTP request whose body never comes: the client gives up after 0.5 s
        const int fd = loopback_socket(s.port);
        if (fd < 0) break;
        const std::string head = "POST /rpc HTTP/1.1\r\n" + host +
                                 "Content-Type: application/json\r\nContent-Length: 200\r\n\r\n{\"jsonrpc\":\"2.0\",";
        ::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
        std::this_thread::sleep_for(500ms);
        ::close(fd);
        break;
      }
      case 3: {  // a request sent, the connection reset before the reply is read
        const int fd = loopback_socket(s.port);
        if (fd < 0) break;
        const std::string body = R"({"jsonrpc":"2.0","id":1,"method":"devices.list"})";
        const std::string req = "POST /rpc HTTP/1.1\r\n" + host + "Content-Type: application/json\r\nContent-Length: " +
                                std::to_string(body.size()) + "\r\n\r\n" + body;
        ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
        close_with_reset(fd);
        break;
      }
    }
    const HttpReply h = http_request(s.port, http::verb::get, "/healthz", {}, {}, 10s);
    std::lock_guard lock(s.m);
    ++s.client_faults;
    if (h.status != 200) ++s.client_fault_refusals;
  }
  std::string result = half_open_up ? final_read(half_open) : "could not connect";
  std::lock_guard lock(s.m);
  s.half_open_result = result + "; it stopped at " + std::to_string(int(half_open_since_s)) + " s";
}

// ---- History ----------------------------------------------------------------------------

std::set<int64_t> history_ids_over_api(uint16_t port, std::string& error) {
  std::set<int64_t> ids;
  std::optional<int64_t> before;
  for (int page = 0; page < 1000; ++page) {
    json params = {{"limit", 1000}};
    if (before) params["before"] = *before;
    const HttpReply r = rpc_post(port, WsClient::request(1, "history.list", params));
    const json body = r.json_body();
    if (reply_code(body) != "ok") {
      error = r.body.substr(0, 300);
      return ids;
    }
    for (const auto& e : body["result"]["entries"]) ids.insert(e["id"].get<int64_t>());
    if (!body["result"].contains("next_before") || body["result"]["next_before"].is_null()) break;
    before = body["result"]["next_before"].get<int64_t>();
  }
  return ids;
}

// The file as another program finds it after the daemon has gone: every id, and every
// committed run readable with its recording.
std::set<int64_t> history_ids_offline(const std::filesystem::path& file, const std::set<int64_t>& must_read,
                                      std::string& error) {
  std::set<int64_t> ids;
  shimmercal::storage::HistoryOpenOptions options;
  options.read_only = true;
  auto store = shimmercal::storage::HistoryStore::open(file.string(), options);
  if (!store) {
    error = store.error().message;
    return ids;
  }
  shimmercal::api::HistoryQuery q;
  q.limit = 1000;
  while (true) {
    auto page = (*store)->list(q);
    if (!page) {
      error = page.error().message;
      return ids;
    }
    for (const auto& e : page->entries) ids.insert(e.id);
    if (!page->next_before) break;
    q.before = page->next_before;
  }
  for (const int64_t id : must_read) {
    auto rec = (*store)->get(id, true);
    if (!rec || !rec->recording || rec->recording->empty()) {
      error = "history id " + std::to_string(id) + ": " + (rec ? "no recording" : rec.error().message);
      break;
    }
  }
  return ids;
}

// The machine's 1-, 5- and 15-minute load averages (figures depend on what else runs).
std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

// ---- Reporting --------------------------------------------------------------------------

struct Verdicts {
  int passed = 0, failed = 0;
  void line(bool pass, const std::string& criterion, const std::string& what) {
    std::printf("%s  %-44s %s\n", pass ? "PASS" : "FAIL", criterion.c_str(), what.c_str());
    ++(pass ? passed : failed);
  }
};

__attribute__((format(printf, 1, 2))) std::string figure(const char* f, ...) {
  char buf[512];
  va_list args;
  va_start(args, f);
  std::vsnprintf(buf, sizeof buf, f, args);
  va_end(args);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!parse(argc, argv, o)) {
    std::fprintf(stderr,
                 "usage: shimmercal-soak [--daemon PATH] [--duration-s S>=20] [--devices N] [--faulted N] [--rate-hz R]\n"
                 "                       [--calibrations N] [--seed S] [--stuck-s S] [--drain-timeout-ms MS]\n"
                 "                       [--daemon-log FILE] [--keep-solved-runs]\n");
    return 2;
  }
  ::signal(SIGPIPE, SIG_IGN);
  Shared s;
  s.o = o;
  // The RSS baseline: after a warm-up of its own (below) and this much of the soak.
  const double warmup_s = std::min(30.0, o.duration_s / 4);

  // The daemon: emulated devices on ptys and the emulator's control port; the shipped
  // defaults otherwise (rate limits, queues), the drain timeout stated. Every client of the
  // soak comes from 127.0.0.1, about 25 connections at once: above the default per-client
  // limit of 16, which is meant for one lab machine, not for a whole lab on one address.
  DaemonProcess daemon({"--simulate", std::to_string(o.devices), "--simulate-control-port", "0",
                        "--drain-timeout-ms", std::to_string(o.drain_timeout_ms), "--max-connections-per-client", "64",
                        "--log-level", "info"});
  if (!o.daemon.empty()) daemon.set_binary(o.daemon);
  if (!daemon.start(30s) || (s.control_port = daemon.emulator_control_port()) == 0) {
    std::fprintf(stderr, "shimmercald did not start (or named no emulator control port):\n%s\n", daemon.log().c_str());
    return 1;
  }
  s.port = daemon.port();
  std::printf("shimmercal-soak: %d devices x %g Hz (%d faulted), %d calibrations at a time, %g s; RSS baseline "
              "after a warm-up calibration of each sensor and %g s\n",
              o.devices, o.rate_hz, o.faulted, o.calibrations, o.duration_s, warmup_s);
  std::printf("  daemon pid %d on 127.0.0.1:%u, state and log in %s\n", int(daemon.pid()), unsigned(s.port),
              daemon.dir().c_str());
  std::fflush(stdout);

  {
    ControlClient control(s.control_port);
    const json list = control.command("list");
    if (!list.is_object() || !list["devices"].is_array() || list["devices"].size() != std::size_t(o.devices)) {
      std::fprintf(stderr, "the emulator's list: %s\n", list.dump().c_str());
      return 1;
    }
    for (const auto& e : list["devices"]) {
      Device d;
      d.index = e["device"].get<int>();
      d.id = "sim-" + std::to_string(d.index + 1);
      d.profile = e.value("profile", "");
      d.faulted = d.index >= o.devices - o.faulted;
      d.sensors = d.profile.find("shimmer2r") != std::string::npos
                      ? std::vector<std::string>{"lnAccel", "gyro", "mag"}
                      : std::vector<std::string>{"lnAccel", "wrAccel", "gyro", "mag"};
      s.devices.push_back(d);
    }
  }
  s.last_rx_ns = std::make_unique<std::atomic<int64_t>[]>(s.devices.size());
  {
    std::vector<int> unfaulted, faulted;
    for (const auto& d : s.devices) (d.faulted ? faulted : unfaulted).push_back(d.index);
    for (std::size_t i = 0; i < std::max(unfaulted.size(), faulted.size()); ++i) {
      if (i < unfaulted.size()) s.cycle.push_back(unfaulted[i]);
      if (i < faulted.size()) s.cycle.push_back(faulted[i]);
    }
  }

  // Every device connected, at the rate, streaming; then released for the calibrations.
  {
    WsClient setup;
    if (setup.connect(s.port).ec) return 1;
    int id = 0;
    for (const auto& [method, extra] : std::vector<std::pair<std::string, json>>{
             {"device.connect", json::object()}, {"device.configure", {{"rate_hz", o.rate_hz}}},
             {"device.startStreaming", json::object()}, {"device.release", json::object()}}) {
      std::vector<int> ids;
      for (const auto& d : s.devices) {
        json params = extra;
        params["device"] = d.id;
        ids.push_back(++id);
        setup.send(WsClient::request(id, method, params));
      }
      for (std::size_t i = 0; i < ids.size(); ++i) {
        const json r = setup.wait_response(ids[i], 60s);
        if (reply_code(r) != "ok") {
          std::fprintf(stderr, "%s %s: %s\n", method.c_str(), s.devices[i].id.c_str(), r.dump().c_str());
          return 1;
        }
      }
    }
    setup.close();
  }

  // Readers: five normal (three raw, two calibrated), two slow, one that never reads.
  std::vector<Reader> readers(7);
  for (int i = 0; i < 5; ++i) readers[std::size_t(i)] = {"normal-" + std::to_string(i + 1), i < 3 ? "raw" : "calibrated"};
  readers[5] = {"slow-steady (20 ms a frame)", "raw", Reader::Pace::SlowSteady};
  readers[6] = {"slow-bursts (2 s pause per 200 frames)", "raw", Reader::Pace::SlowBursts};
  std::vector<std::thread> reader_threads;
  for (std::size_t i = 0; i < readers.size(); ++i)
    reader_threads.emplace_back([&s, &r = readers[i], normal = i < 5] { run_reader(s, r, normal); });

  std::atomic<bool> never_reader_done{false};
  std::thread never_reader([&] {
    WsClient ws;
    std::string result = "could not connect";
    if (!ws.connect(s.port, WsOptions().with_receive_buffer(4096)).ec) {
      int id = 0;
      for (const auto& d : s.devices)
        ws.call(WsClient::request(++id, "stream.subscribe", {{"device", d.id}, {"kind", "raw"}}));
      ws.call(WsClient::request(++id, "events.subscribe", json::object()));
      while (!s.stop_clients) std::this_thread::sleep_for(100ms);  // never reads
      result = final_read(ws);
    }
    std::lock_guard lock(s.m);
    s.never_reader_result = result;
    never_reader_done = true;
  });

  // Wait until the normal readers see every device.
  {
    const auto until = Clock::now() + 30s;
    while (Clock::now() < until) {
      bool all = true;
      for (std::size_t d = 0; d < s.devices.size(); ++d) all = all && s.last_rx_ns[d] > 0;
      if (all) break;
      std::this_thread::sleep_for(100ms);
    }
  }
  const auto packets_and_losses = [&] {
    std::map<std::string, std::pair<uint64_t, uint64_t>> out;  // device -> (packets, lost)
    const json r = rpc_post(s.port, WsClient::request(1, "devices.list")).json_body();
    if (reply_code(r) != "ok") return out;
    for (const auto& d : r["result"]["devices"])
      out[d["id"].get<std::string>()] = {d["counters"].value("packets", uint64_t(0)),
                                         d["counters"].value("lost_packets", uint64_t(0))};
    return out;
  };
  // Warm-up before the clock starts: one calibration of each sensor at once on unfaulted
  // devices, solved both ways, so that the solvers' and the history's first allocations are
  // behind the RSS baseline.
  std::vector<std::unique_ptr<Calibrator>> calibrators;
  for (int w = 0; w < o.calibrations; ++w) calibrators.push_back(std::make_unique<Calibrator>(s, w));
  {
    const auto warm_start = Clock::now();
    std::vector<std::thread> warm;
    std::size_t worker = 0;
    for (const std::string sensor : {"lnAccel", "wrAccel", "gyro", "mag"}) {
      const auto d = std::find_if(s.devices.begin(), s.devices.end(), [&](const Device& x) {
        return !x.faulted && !s.busy_devices.count(x.index) &&
               std::find(x.sensors.begin(), x.sensors.end(), sensor) != x.sensors.end();
      });
      if (d == s.devices.end() || worker >= calibrators.size()) continue;
      s.busy_devices.insert(d->index);
      warm.emplace_back([c = calibrators[worker++].get(), index = d->index, sensor] { c->one(index, sensor); });
    }
    for (auto& t : warm) t.join();
    s.busy_devices.clear();
    std::printf("  warm-up: %zu calibrations (one of each sensor) in %.0f s\n", warm.size(), since_s(warm_start));
  }
  const auto counters_at_start = packets_and_losses();
  // The descriptors with everything connected and nothing faulted yet: the end is compared
  // with this (the end's connections are these, less those the daemon closed meanwhile).
  const int fds_base = open_fds(daemon.pid());
  s.t0 = Clock::now();
  const double daemon_cpu0 = cpu_seconds(daemon.pid()), soak_cpu0 = cpu_seconds(::getpid());

  std::vector<std::thread> worker_threads;
  for (auto& c : calibrators) worker_threads.emplace_back([c = c.get()] { c->loop(); });
  std::vector<std::thread> fault_threads;
  for (const auto& d : s.devices)
    if (d.faulted) fault_threads.emplace_back([&s, &d, seed = o.seed * 7919 + uint64_t(d.index)] { fault_loop(s, d, seed); });
  std::thread client_faults([&] { client_fault_loop(s); });

  // Watch: RSS, descriptors, slow-client closes, stuck calibrations; a progress line.
  // RSS moves by a few MiB with what runs at the moment (a solve, a recording being
  // written): the figures compared are medians of the 1 s samples over a window after the
  // warm-up and over the same length at the end, while everything still runs.
  std::vector<std::pair<double, long>> rss_samples;
  long rss_warm = 0, rss_max = 0;
  int fds_warm = -1, fds_max = 0;
  std::set<int> reported_stuck;
  const double print_every_s = std::max(10.0, o.duration_s / 20);
  double next_print_s = print_every_s;
  while (since_s(s.t0) < o.duration_s) {
    std::this_thread::sleep_for(1s);
    if (daemon.wait_exit(0ms)) break;
    const double t = since_s(s.t0);
    const long rss = rss_kib(daemon.pid());
    const int fds = open_fds(daemon.pid());
    rss_samples.emplace_back(t, rss);
    if (fds_warm < 0 && t >= warmup_s) fds_warm = fds;
    if (t >= warmup_s) {
      rss_max = std::max(rss_max, rss);
      fds_max = std::max(fds_max, fds);
    }
    for (std::size_t w = 0; w < calibrators.size(); ++w) {
      const double idle_s = double(steady_ns() - calibrators[w]->last_progress_ns()) / 1e9;
      if (idle_s > o.stuck_s && !reported_stuck.count(int(w))) {
        reported_stuck.insert(int(w));
        std::lock_guard lock(s.m);
        s.stuck.push_back(figure("worker %zu: no progress for %.0f s in %s", w, idle_s, calibrators[w]->doing().c_str()));
      } else if (idle_s < o.stuck_s) {
        reported_stuck.erase(int(w));
      }
    }
    if (!s.first_slow_close_s && int(t) % 5 == 0) {
      const HttpReply m = http_request(s.port, http::verb::get, "/metrics");
      if (m.status == 200 && metric(m.body, "shimmercal_ws_slow_client_closes_total") >= 1) s.first_slow_close_s = t;
    }
    if (t >= next_print_s) {
      next_print_s += print_every_s;
      std::lock_guard lock(s.m);
      std::printf("  t=%4.0f s  runs %zu  faults %zu  client faults %d  RSS %.1f MiB  fds %d\n", t, s.runs.size(),
                  s.episodes.size(), s.client_faults, double(rss) / 1024.0, fds);
      std::fflush(stdout);
    }
  }
  const double ran_s = since_s(s.t0);
  const double rss_window_s = std::max(10.0, o.duration_s / 10);
  const auto median_rss = [&](double from_s, double to_s) {
    std::vector<long> v;
    for (const auto& [t, kib] : rss_samples)
      if (t >= from_s && t <= to_s) v.push_back(kib);
    if (v.empty()) return 0L;
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  rss_warm = median_rss(warmup_s, warmup_s + rss_window_s);
  const long rss_late = median_rss(ran_s - rss_window_s, ran_s);
  const double daemon_cpu_pct = 100 * (cpu_seconds(daemon.pid()) - daemon_cpu0) / ran_s;
  const double soak_cpu_pct = 100 * (cpu_seconds(::getpid()) - soak_cpu0) / ran_s;

  // The end: no new faults or runs; every faulted device back; then the figures.
  s.stop_faults = s.stop_runs = s.stop_clients = true;
  for (auto& t : fault_threads) t.join();
  client_faults.join();
  for (auto& t : worker_threads) t.join();
  never_reader.join();
  std::this_thread::sleep_for(2s);
  const bool daemon_alive = !daemon.wait_exit(0ms);
  const long rss_end = rss_kib(daemon.pid());
  const int fds_end = open_fds(daemon.pid());
  const auto counters_at_end = packets_and_losses();
  const HttpReply metrics_end = http_request(s.port, http::verb::get, "/metrics");
  std::string history_error;
  const std::set<int64_t> listed = history_ids_over_api(s.port, history_error);

  // SIGTERM with the readers still connected: the drain closes them (1001).
  s.draining = true;
  const auto term_at = Clock::now();
  daemon.signal(SIGTERM);
  const auto status = daemon.wait_exit(std::chrono::milliseconds(o.drain_timeout_ms) + 20s);
  const double exit_s = since_s(term_at);
  // The slow readers still read what was sent before the close; a little time for that.
  for (const auto until = Clock::now() + 10s; s.readers_ended < int(readers.size()) && Clock::now() < until;)
    std::this_thread::sleep_for(50ms);
  s.readers_give_up = true;
  for (auto& t : reader_threads) t.join();

  std::set<int64_t> must_read = s.committed;
  must_read.insert(listed.begin(), listed.end());
  std::string offline_error;
  const std::set<int64_t> offline =
      history_ids_offline(daemon.dir() / "state" / shimmercal::storage::kHistoryFileName, must_read, offline_error);

  const std::string log = daemon.log();
  if (!o.daemon_log.empty()) std::ofstream(o.daemon_log, std::ios::binary) << log;
  int sanitizer_reports = 0;
  for (const char* marker : {"ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:"}) {
    for (std::size_t at = log.find(marker); at != std::string::npos; at = log.find(marker, at + 1)) ++sanitizer_reports;
  }

  // ---- Figures ----
  std::printf("\nUnfaulted devices (normal readers: worst of %d)\n", 5);
  std::printf("  %-7s %-22s %10s %10s %9s %6s %6s %9s\n", "device", "profile", "received", "expected", "coalesced",
              "gaps", "lost", "daemon-lost");
  bool samples_ok = true;
  std::string worst_samples;
  uint64_t total_received = 0;
  double total_expected = 0;
  for (const auto& d : s.devices) {
    if (d.faulted) continue;
    const StreamTally* worst = nullptr;
    bool ok = true;
    for (int r = 0; r < 5; ++r) {
      const StreamTally& t = readers[std::size_t(r)].streams.at(std::size_t(d.index));
      const double accounted = double(t.samples + t.coalesced_samples);
      // No gap that seq does not explain, no loss the timestamps show, and the device time
      // covered matching the wall-clock time of reception (within 1 %).
      const bool this_ok = t.batches > 0 && t.gaps == 0 && t.lost == 0 &&
                           std::fabs(accounted - t.covered()) <= double(t.coalesced_batches) + 1 &&
                           accounted >= 0.99 * t.expected_by_wall();
      if (!worst || !this_ok || t.samples < worst->samples) worst = &t;
      ok = ok && this_ok;
    }
    const auto a = counters_at_start.find(d.id), b = counters_at_end.find(d.id);
    const uint64_t daemon_lost =
        a != counters_at_start.end() && b != counters_at_end.end() ? b->second.second - a->second.second : 0;
    ok = ok && daemon_lost == 0;
    samples_ok = samples_ok && ok;
    total_received += worst->samples;
    total_expected += worst->expected_by_wall();
    std::printf("  %-7s %-22s %10" PRIu64 " %10.0f %9" PRIu64 " %6" PRIu64 " %6" PRIu64 " %9" PRIu64 "%s\n", d.id.c_str(),
                d.profile.c_str(), worst->samples, worst->expected_by_wall(), worst->coalesced_samples, worst->gaps,
                worst->lost, daemon_lost, ok ? "" : "  <-");
    if (!ok && worst_samples.empty()) worst_samples = d.id;
  }

  std::printf("\nReaders\n");
  bool slow_ok = true, normal_kept = true;
  for (std::size_t i = 0; i < readers.size(); ++i) {
    const Reader& r = readers[i];
    uint64_t coalesced = 0, samples = 0;
    for (const auto& t : r.streams) {
      coalesced += t.coalesced_batches;
      samples += t.samples;
    }
    std::printf("  %-40s %8" PRIu64 " frames %10" PRIu64 " samples %8" PRIu64 " coalesced; %s%s\n", r.name.c_str(), r.frames,
                samples, coalesced, r.ended.c_str(), r.error.empty() ? "" : (" error: " + r.error).c_str());
    const bool kept = r.error.empty() && !r.ended_before_drain;
    if (i < 5) normal_kept = normal_kept && kept;
    else slow_ok = slow_ok && kept && coalesced > 0;
  }

  std::map<std::string, int> by_code, by_code_unfaulted;
  int unspecific = 0, abandoned = 0, solved = 0, unfaulted_runs = 0, unfaulted_solved = 0;
  static const std::set<std::string> kUnspecific = {"unknown", "noReply", "internalError", "applicationError",
                                                    "rotationNotRecorded", "noConnection"};
  std::vector<std::string> examples;
  {
    std::lock_guard lock(s.m);
    for (const auto& r : s.runs) {
      ++by_code[r.outcome];
      if (r.outcome == "abandoned") {
        ++abandoned;
        continue;
      }
      if (r.outcome == "solved") ++solved;
      if (kUnspecific.count(r.outcome) || r.outcome.rfind("soakCannotDrive", 0) == 0) ++unspecific;
      if (!r.faulted) {
        ++unfaulted_runs;
        if (r.outcome == "solved") ++unfaulted_solved;
        else if (examples.size() < 5) examples.push_back(r.device + " " + r.sensor + " at " + r.detail + ": " + r.outcome);
      }
    }
  }
  std::printf("\nCalibrations: %zu runs (%d abandoned at the end)\n", s.runs.size(), abandoned);
  for (const auto& [code, n] : by_code) std::printf("  %-24s %d\n", code.c_str(), n);
  for (const auto& e : examples) std::printf("  unfaulted, not solved: %s\n", e.c_str());

  std::map<std::string, std::pair<int, double>> by_fault;  // name -> (count, worst recovery)
  int unrecovered = 0;
  double worst_recovery = 0;
  for (const auto& e : s.episodes) {
    auto& [n, worst] = by_fault[e.fault.rfind("mute", 0) == 0 ? "mute 4-12 s (stops answering)" : e.fault];
    ++n;
    worst = std::max(worst, e.recovery_s);
    worst_recovery = std::max(worst_recovery, e.recovery_s);
    if (!e.recovered) ++unrecovered;
  }
  std::printf("\nDevice faults: %zu episodes on %d devices (back to streaming: worst time after the fault's end)\n",
              s.episodes.size(), o.faulted);
  for (const auto& [name, v] : by_fault) std::printf("  %-32s %3d  worst %.1f s\n", name.c_str(), v.first, v.second);

  std::printf("\nClients: %d client faults (%d healthz refused after one); half-open: %s; never-reader: %s\n",
              s.client_faults, s.client_fault_refusals, s.half_open_result.c_str(), s.never_reader_result.c_str());
  const double slow_closes = metric(metrics_end.body, "shimmercal_ws_slow_client_closes_total");
  std::printf("  /metrics at the end: slow-client closes %.0f (first seen at %s), coalesced batches %.0f\n", slow_closes,
              s.first_slow_close_s ? figure("%.0f s", *s.first_slow_close_s).c_str() : "-",
              metric(metrics_end.body, "shimmercal_ws_live_coalesced_total"));
  std::printf("  CPU over the soak (share of one core): daemon %.0f %%, this program %.0f %%; load average %s\n",
              daemon_cpu_pct, soak_cpu_pct, load_average().c_str());
  std::printf("  daemon RSS (medians over %.0f s) %.1f MiB after warm-up, %.1f MiB at the end; %.1f MiB once idle, "
              "max %.1f; fds %d before the faults, %d after warm-up, %d once idle (max %d)\n",
              rss_window_s, double(rss_warm) / 1024, double(rss_late) / 1024, double(rss_end) / 1024,
              double(rss_max) / 1024, fds_base, fds_warm, fds_end, fds_max);
  std::printf("  SIGTERM: exit %s after %.2f s; history: %zu committed by solves, %zu listed, %zu in the file\n\n",
              status ? std::to_string(*status).c_str() : "none", exit_s, s.committed.size(), listed.size(), offline.size());

  // ---- Criteria ----
  Verdicts v;
  v.line(daemon_alive && ran_s >= o.duration_s - 2, "daemon ran the whole soak", figure("%.0f s of %.0f s", ran_s, o.duration_s));
  v.line(samples_ok, "no lost samples on unfaulted devices",
         figure("%" PRIu64 " of %.0f expected by wall time%s", total_received, total_expected,
             worst_samples.empty() ? "" : (", first failing " + worst_samples).c_str()));
  v.line(normal_kept, "normal readers kept their connection", "until the drain");
  v.line(slow_ok, "slow readers: live data coalesced, kept open", "latest-wins, as docs/api.md says");
  const bool never_closed = s.never_reader_result.find("closed by the daemon") != std::string::npos && slow_closes >= 1;
  v.line(never_closed, "never-reader closed as too slow (1008)",
         s.first_slow_close_s ? figure("by %.0f s", *s.first_slow_close_s) : std::string("not closed"));
  // Beast's suggested server timeouts (daemon/server/websocket.cpp): a ping after 150 s
  // without a byte from the client, closed 150 s later.
  constexpr double kIdleCloseS = 300;
  const double half_open_silent_s = ran_s - 3;
  if (half_open_silent_s > kIdleCloseS + 20) {
    v.line(s.half_open_result.find("closed by the daemon") == 0, "half-open client closed (idle timeout 300 s)",
           s.half_open_result);
  } else {
    std::printf("n/a   %-44s %s\n", "half-open client closed (idle timeout 300 s)",
                "the run is shorter than the idle timeout");
  }
  v.line(s.client_fault_refusals == 0 && s.client_faults > 0, "daemon serves after every client fault",
         figure("%d faults", s.client_faults));
  v.line(!s.episodes.empty() && unrecovered == 0, "faulted devices back to streaming",
         figure("%zu episodes, %d not back within 60 s, worst %.1f s", s.episodes.size(), unrecovered, worst_recovery));
  v.line(s.stuck.empty(), "no calibration stuck", s.stuck.empty() ? figure("bound %.0f s", o.stuck_s) : s.stuck.front());
  v.line(unspecific == 0 && solved > 0, "calibrations end solved or with a specific code",
         figure("%d solved, %d unspecific of %zu", solved, unspecific, s.runs.size() - std::size_t(abandoned)));
  v.line(unfaulted_runs > 0 && unfaulted_solved == unfaulted_runs, "calibrations on unfaulted devices solved",
         figure("%d of %d", unfaulted_solved, unfaulted_runs));
  const double rss_growth = rss_warm > 0 ? 100.0 * double(rss_late - rss_warm) / double(rss_warm) : 100;
  v.line(rss_warm > 0 && rss_growth < 5, "daemon RSS growth < 5 %",
         figure("%.1f -> %.1f MiB (%+.1f %%)", double(rss_warm) / 1024, double(rss_late) / 1024, rss_growth));
  // At the end the connections of the start are open again (the never-reader's is closed,
  // by the daemon or by the client after its last read); the fault threads' and the
  // half-open client's were made after the start and are closed again.
  const int fds_expected = fds_base;
  v.line(fds_base > 0 && fds_end <= fds_expected, "open descriptors flat",
         figure("%d before the faults, %d at the end", fds_base, fds_end));
  const double drain_s = o.drain_timeout_ms / 1000.0;
  v.line(status && *status == 0 && exit_s <= drain_s + 1, "SIGTERM: exit 0 within the drain timeout",
         figure("%.2f s (timeout %.0f s), status %s", exit_s, drain_s, status ? std::to_string(*status).c_str() : "none"));
  bool history_ok = history_error.empty() && offline_error.empty() && !s.committed.empty();
  for (const int64_t id : must_read) history_ok = history_ok && offline.count(id);
  v.line(history_ok, "history lost no committed run",
         history_error.empty() && offline_error.empty()
             ? figure("%zu committed, %zu listed, all %zu in the file and readable", s.committed.size(), listed.size(),
                   must_read.size())
             : history_error + offline_error);
  v.line(sanitizer_reports == 0, "no sanitizer reports in the daemon's output", figure("%d", sanitizer_reports));
  std::printf("\n%d passed, %d failed\n", v.passed, v.failed);
  return v.failed == 0 ? 0 : 1;
}
