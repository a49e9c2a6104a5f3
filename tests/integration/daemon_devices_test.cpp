// The real shimmercald with emulated Shimmers, driven over loopback HTTP and WebSocket:
// every firmware flavour connected over pseudo-terminals (--simulate, in-process) and over
// TCP and a pty of a separate shimmer-sim process; parameters read and decoded; ranges
// configured; streams at 51.2..1024 Hz without loss on nine devices in parallel, each with
// its own subscriber; link faults injected through the emulator's control port; and the
// errors of bad requests, with the daemon still serving after each test.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <thread>

#include "control_client.hpp"
#include "daemon_process.hpp"
#include "rpc_client.hpp"
#include "sim_process.hpp"

namespace shimmercal::testing {
namespace {

// The daemon's default stream_batch_ms; it paces a streaming device's reads on the same interval.
constexpr double kBatchMs = 25;
constexpr double kReadIntervalMs = 25;

// An emulated device's clock (32768 Hz ticks) at a CLOCK_MONOTONIC time, from the emulator's `list`.
struct DeviceClock {
  uint64_t ticks = 0;
  int64_t steady_ns = 0;
};

int64_t steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// What one subscriber saw of a stream.
struct StreamTally {
  std::string device;
  double rate_hz = 0;
  std::size_t batches = 0;
  std::size_t samples = 0;
  // A batch that follows the previous one (seq + 1) but does not start where it ended: samples
  // lost between the device and the publisher.
  std::size_t discontinuities = 0;
  // Batches replaced by newer ones for a client that read too slowly (the server's
  // latest-wins policy for live data; seq shows the gap). Not a loss of device data.
  std::size_t coalesced = 0;
  std::size_t seq_not_increasing = 0;
  uint64_t lost = 0;
  std::vector<double> batch_ms;           // samples / rate of each batch but the first
  std::vector<double> newest_latency_ms;  // emulator writing a batch's newest sample -> receipt
  std::size_t columns = 0;
  std::vector<std::string> units;
  std::string error;
};

class Devices : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    daemon_ = new DaemonProcess({"--simulate", "8", "--simulate-control-port", "0", "--log-level", "info",
                                 "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    control_port_ = daemon_->emulator_control_port();
    ASSERT_NE(control_port_, 0) << daemon_->log();
    // A separate emulator process: device 0 (LogAndStream 1.x) over TCP, device 1 (Shimmer2r) over its pty.
    sim_ = new SimProcess({"--devices", "2", "--profile", "shimmer3-ls1", "--profile", "shimmer2r-bts12", "--pty",
                           "--tcp-base-port", "0", "--seed", "5"});
    ASSERT_TRUE(sim_->running());
    for (int i = 0; i < 2; ++i) {
      const json line = json::parse(sim_->read_line(), nullptr, false);
      ASSERT_TRUE(line.is_object()) << "shimmer-sim did not list its devices";
      if (i == 0) ext_tcp_uri_ = "tcp://127.0.0.1:" + std::to_string(line["tcpPort"].get<int>());
      else ext_pty_uri_ = "tty://" + line["pty"].get<std::string>();
    }
    ASSERT_TRUE(json::parse(sim_->read_line(), nullptr, false).value("ready", false));
    ctl_ = new WsClient();
    ASSERT_FALSE(ctl_->connect(daemon_->port()).ec);
  }
  static void TearDownTestSuite() {
    delete ctl_;
    delete sim_;
    delete daemon_;
    ctl_ = nullptr;
    sim_ = nullptr;
    daemon_ = nullptr;
  }
  void TearDown() override {
    ASSERT_FALSE(daemon_->wait_exit(0ms)) << daemon_->log();
    const HttpReply r = rpc_post(daemon_->port(), WsClient::request(99, "server.info"));
    ASSERT_EQ(r.status, 200u) << daemon_->log();
    ASSERT_TRUE(r.json_body()["result"].is_object()) << r.body;
    if (HasFailure()) std::cerr << daemon_->log().substr(daemon_->log().size() > 20000 ? daemon_->log().size() - 20000 : 0);
  }

  // A call on the shared control connection (it holds the leases of what it changes).
  static json call(const std::string& method, json params = json::object(), std::chrono::milliseconds timeout = 20s) {
    return ctl_->call(WsClient::request(++next_id_, method, std::move(params)), timeout);
  }
  static json ok(const std::string& method, json params = json::object()) {
    const json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump();
    return r.value("result", json());
  }
  // Several calls at once on the control connection; results in order.
  static std::vector<json> call_all(const std::vector<std::pair<std::string, json>>& calls,
                                    std::chrono::milliseconds timeout = 30s) {
    std::vector<int> ids;
    for (const auto& [m, p] : calls) {
      ids.push_back(++next_id_);
      EXPECT_TRUE(ctl_->send(WsClient::request(ids.back(), m, p)));
    }
    std::vector<json> out;
    for (int id : ids) out.push_back(ctl_->wait_response(id, timeout));
    return out;
  }
  static std::string add(const std::string& uri) { return ok("devices.add", {{"uri", uri}}).value("id", ""); }
  static json error_of(const json& response) { return response.value("error", json()); }

  // Subscribes on its own connection and reads `seconds` of the stream.
  // With `clock`, also the latency of each batch's newest sample.
  static StreamTally watch(const std::string& device, double seconds, const std::string& kind = "raw",
                           std::optional<double> display_rate_hz = std::nullopt,
                           std::optional<DeviceClock> clock = std::nullopt) {
    StreamTally t;
    t.device = device;
    WsClient ws;
    if (ws.connect(daemon_->port()).ec) {
      t.error = "no connection";
      return t;
    }
    json params = {{"device", device}, {"kind", kind}};
    if (display_rate_hz) params["rate_hz"] = *display_rate_hz;
    const json sub = ws.call(WsClient::request(1, "stream.subscribe", params));
    if (!sub.contains("result")) {
      t.error = sub.dump();
      return t;
    }
    t.rate_hz = sub["result"]["rate_hz"].get<double>();
    std::optional<double> expected_t0;
    uint64_t last_seq = 0;
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    std::vector<json> pending = std::move(ws.notifications);
    std::optional<int64_t> received_ns;  // of the frame in `pending` (none for those read with the reply)
    while (true) {
      for (const auto& n : pending) {
        const json& r = n["params"]["result"];
        const double t0 = r["t0"].get<double>();
        const std::size_t count = r["samples"].size();
        const uint64_t seq = r["seq"].get<uint64_t>();
        if (last_seq != 0 && seq <= last_seq) ++t.seq_not_increasing;
        if (t.batches > 0) t.batch_ms.push_back(1000.0 * double(count) / t.rate_hz);
        if (clock && received_ns && count > 0) {
          // Device ticks modulo 2^24 (LogAndStream's 3-byte timestamps), as the connection's
          // unwrapping may differ from the emulator's clock by whole wraps.
          const auto newest = uint64_t(std::llround((t0 + double(count - 1) / t.rate_hz) * 32768.0));
          int64_t delta = int64_t((newest - clock->ticks) & 0xFFFFFF);
          if (delta >= (1 << 23)) delta -= (1 << 24);
          const int64_t written_ns = clock->steady_ns + delta * 1'000'000'000 / 32768;
          t.newest_latency_ms.push_back(double(*received_ns - written_ns) / 1e6);
        }
        if (last_seq != 0 && seq > last_seq + 1) t.coalesced += seq - last_seq - 1;
        else if (expected_t0 && std::fabs(t0 - *expected_t0) > 0.5 / t.rate_hz) ++t.discontinuities;
        last_seq = seq;
        expected_t0 = t0 + double(count) / t.rate_hz;
        ++t.batches;
        t.samples += count;
        t.lost += r.value("lost", 0u);
        t.columns = r["channels"].size();
        t.units = r["units"].get<std::vector<std::string>>();
      }
      pending.clear();
      if (std::chrono::steady_clock::now() >= end) break;
      const auto f = ws.read(1s);
      if (f.kind == WsFrame::Timeout) continue;
      if (f.kind != WsFrame::Message) {
        t.error = "connection ended";
        break;
      }
      received_ns = steady_now_ns();
      pending.push_back(json::parse(f.text));
    }
    ws.close();
    return t;
  }

  // Notifications on `ws` until `pred` holds for one (kept in `seen`), or the timeout.
  static bool wait_event(WsClient& ws, const std::function<bool(const json&)>& pred, std::chrono::milliseconds timeout,
                         std::vector<json>* seen = nullptr) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    auto check = [&](const json& n) {
      if (seen) seen->push_back(n);
      return n.value("method", "") == "event" && pred(n["params"]["result"]);
    };
    for (const auto& n : ws.notifications)
      if (check(n)) return true;
    ws.notifications.clear();
    while (std::chrono::steady_clock::now() < end) {
      const auto f = ws.read(std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()));
      if (f.kind != WsFrame::Message) return false;
      if (check(json::parse(f.text))) return true;
    }
    return false;
  }

  static json get(const std::string& device) { return ok("device.get", {{"device", device}}); }

  static DaemonProcess* daemon_;
  static SimProcess* sim_;
  static WsClient* ctl_;
  static uint16_t control_port_;
  static std::string ext_tcp_uri_, ext_pty_uri_;
  static int next_id_;
};
DaemonProcess* Devices::daemon_ = nullptr;
SimProcess* Devices::sim_ = nullptr;
WsClient* Devices::ctl_ = nullptr;
uint16_t Devices::control_port_ = 0;
std::string Devices::ext_tcp_uri_, Devices::ext_pty_uri_;
int Devices::next_id_ = 100;

// The calibration entry of a sensor at its current range.
const json* find_calibration(const json& snapshot, const std::string& sensor) {
  for (const auto& c : snapshot["calibration"])
    if (c["sensor"] == sensor && c["range"]["code"] == snapshot["ranges"][sensor]["code"]) return &c;
  return nullptr;
}

TEST_F(Devices, ListsEmulatedDevicesAddsOthersAndScans) {
  const json list = ok("devices.list");
  ASSERT_EQ(list["devices"].size(), 8u) << list.dump();
  for (int i = 0; i < 8; ++i) {
    const json& d = list["devices"][std::size_t(i)];
    EXPECT_EQ(d["id"], "sim-" + std::to_string(i + 1));
    EXPECT_EQ(d["state"], "disconnected");
    EXPECT_TRUE(d["ephemeral"].get<bool>());
    EXPECT_EQ(d["uri"].get<std::string>().rfind("tty://", 0), 0u) << d.dump();
  }
  EXPECT_FALSE(list["registry"]["path"].get<std::string>().empty());
  const std::string id = add(ext_tcp_uri_);
  EXPECT_EQ(id, ext_tcp_uri_);
  EXPECT_EQ(add(ext_tcp_uri_), id) << "adding twice returns the same record";
  EXPECT_EQ(ok("devices.list")["devices"].size(), 9u);
  EXPECT_TRUE(ok("devices.remove", {{"device", id}})["removed"].get<bool>());
  EXPECT_EQ(ok("devices.list")["devices"].size(), 8u);
  const json scan = ok("devices.scan");
  EXPECT_TRUE(scan["ports"].is_array()) << scan.dump();
  EXPECT_TRUE(scan.contains("bluez_available"));
}

TEST_F(Devices, ConnectsEveryFlavourOverPtyAndTcpAndDecodesParameters) {
  const std::string tcp = add(ext_tcp_uri_), pty = add(ext_pty_uri_);
  const std::vector<std::string> ids = {"sim-1", "sim-2", "sim-3", "sim-4", tcp, pty};
  std::vector<std::pair<std::string, json>> connects;
  for (const auto& id : ids) connects.push_back({"device.connect", {{"device", id}}});
  const auto replies = call_all(connects);
  std::map<std::string, json> s;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    ASSERT_TRUE(replies[i].contains("result")) << ids[i] << ": " << replies[i].dump();
    s[ids[i]] = replies[i]["result"];
    EXPECT_EQ(s[ids[i]]["state"], "connected") << ids[i];
    EXPECT_FALSE(s[ids[i]]["calibration"].empty()) << ids[i];
    EXPECT_GT(s[ids[i]]["rate_hz"].get<double>(), 0) << ids[i];
    EXPECT_EQ(s[ids[i]]["lease"]["peer"].get<std::string>().rfind("127.0.0.1:", 0), 0u) << ids[i];
  }
  // Shimmer3, new IMU chips, LogAndStream 0.16 with 1-byte CRC and the calibration dump.
  EXPECT_EQ(s["sim-1"]["hardware"], "Shimmer3");
  EXPECT_EQ(s["sim-1"]["firmware"], "LogAndStream 0.16.0");
  EXPECT_EQ(s["sim-1"]["crc"], "oneByte");
  EXPECT_EQ(s["sim-1"]["chips"]["lnAccel"], "KXTC9-2050");
  EXPECT_TRUE(s["sim-1"]["calibration_per_range"].get<bool>());
  // Shimmer3 old IMU on BtStream 0.7: no CRC, one slot per sensor.
  EXPECT_EQ(s["sim-2"]["firmware"], "BtStream 0.7.0");
  EXPECT_EQ(s["sim-2"]["crc"], "off");
  EXPECT_EQ(s["sim-2"]["chips"]["lnAccel"], "KXRB5-2042");
  EXPECT_FALSE(s["sim-2"]["calibration_per_range"].get<bool>());
  EXPECT_EQ(s["sim-3"]["hardware"], "Shimmer2r");
  EXPECT_EQ(s[pty]["hardware"], "Shimmer2r");
  EXPECT_EQ(s["sim-4"]["firmware"], "LogAndStream 1.1.2");
  EXPECT_EQ(s[tcp]["firmware"], "LogAndStream 1.1.2");
  EXPECT_NE(s[tcp]["link"].get<std::string>().find("127.0.0.1:"), std::string::npos) << s[tcp]["link"];

  // Stored parameters in the manual's units: LogAndStream writes 6550 on the wire for
  // ±500 deg/s, 65.5 counts per deg/s.
  EXPECT_EQ(s["sim-1"]["ranges"]["gyro"]["full_scale"], 500);
  const json* gyro = find_calibration(s["sim-1"], "gyro");
  ASSERT_NE(gyro, nullptr);
  EXPECT_EQ((*gyro)["source"], "stored");
  EXPECT_NEAR((*gyro)["parameters"]["sensitivity"][0].get<double>(), 65.5, 1e-9);
  // {device, source, sensors: [...]} for every query, as for source app; parameters with their
  // units.
  const json all = ok("params.get", {{"device", "sim-1"}});
  EXPECT_EQ(all["source"], "device");
  EXPECT_EQ(all["sensors"].size(), 4u) << all.dump();
  // One sensor: the same document with that sensor's entry only.
  const json one = ok("params.get", {{"device", "sim-1"}, {"sensor", "gyro"}});
  EXPECT_EQ(one["device"], "sim-1");
  EXPECT_EQ(one["source"], "device");
  ASSERT_EQ(one["sensors"].size(), 1u) << one.dump();
  const json& p = one["sensors"][0];
  EXPECT_EQ(p, all["sensors"][2]) << p.dump();  // lnAccel, wrAccel, gyro, mag
  EXPECT_EQ(p["origin"], "stored");
  EXPECT_EQ(p["parameters"], (*gyro)["parameters"]);
  EXPECT_EQ(p["parameters"]["alignment"].size(), 3u);
  EXPECT_EQ(p["units"]["sensitivity"], "counts per deg/s") << p.dump();
  EXPECT_EQ(p["units"]["offset"], "counts");
  // BtStream starts blank: the datasheet defaults are in effect and say so.
  const json blank = ok("params.get", {{"device", "sim-2"}, {"sensor", "gyro"}});
  EXPECT_EQ(blank["source"], "device");
  EXPECT_EQ(blank["sensors"][0]["origin"], "datasheet");
  const json d = ok("params.get", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"source", "defaults"}});
  EXPECT_EQ(d["source"], "defaults");
  EXPECT_EQ(d["sensors"][0]["origin"], "datasheet");
  EXPECT_GT(d["sensors"][0]["parameters"]["sensitivity"][0].get<double>(), 0);
  EXPECT_EQ(d["sensors"][0]["units"]["sensitivity"], "counts per m/s^2");
  // "accel" is the low-noise accelerometer in every method.
  EXPECT_EQ(ok("params.get", {{"device", "sim-1"}, {"sensor", "accel"}})["sensors"][0]["sensor"], "lnAccel");
  // Another range than the current one, from the dump.
  const json wr = ok("params.get", {{"device", "sim-1"}, {"sensor", "wrAccel"}, {"range", 16}})["sensors"][0];
  EXPECT_EQ(wr["range"]["full_scale"], 16);
  EXPECT_EQ(wr["range"]["unit"], "g");
  const json re = ok("params.readFromDevice", {{"device", "sim-1"}});
  EXPECT_EQ(re["calibration"], s["sim-1"]["calibration"]);
}

TEST_F(Devices, ConfiguresRangesByFullScaleOrCodeAndNamesTheAllowedOnes) {
  // Shimmer3 old IMU (LSM303DLHC, MPU9150): every range is settable.
  ASSERT_EQ(ok("device.connect", {{"device", "sim-2"}})["state"], "connected");
  json s = ok("device.configure", {{"device", "sim-2"},
                                    {"rate_hz", 256},
                                    {"accel", {{"option", "wideRange"}, {"range", 8}}},
                                    {"gyro", {{"range", 1000}}},
                                    {"mag", {{"range_code", 1}}}});
  EXPECT_NEAR(s["rate_hz"].get<double>(), 256, 0.5);
  EXPECT_EQ(s["accel_option"], "wideRange");
  EXPECT_EQ(s["ranges"]["wrAccel"]["full_scale"], 8);
  EXPECT_EQ(s["ranges"]["gyro"]["full_scale"], 1000);
  EXPECT_EQ(s["ranges"]["mag"]["code"], 1);
  // What the device reports afterwards agrees.
  s = get("sim-2");
  EXPECT_EQ(s["ranges"]["gyro"]["full_scale"], 1000);
  const json bad = error_of(call("device.configure", {{"device", "sim-2"}, {"gyro", {{"range", 300}}}}));
  EXPECT_EQ(bad["data"]["code"], "invalidRange") << bad.dump();
  EXPECT_NE(bad["data"].value("hint", "").find("2000"), std::string::npos) << bad.dump();
  // The wide-range accelerometer by name, whatever the option selects: the option and the
  // low-noise accelerometer stay as they were.
  s = ok("device.configure", {{"device", "sim-2"}, {"accel", {{"option", "lowNoise"}}}, {"wrAccel", {{"range", 4}}}});
  EXPECT_EQ(s["accel_option"], "lowNoise");
  EXPECT_EQ(s["ranges"]["wrAccel"]["full_scale"], 4);
  EXPECT_EQ(s["ranges"]["lnAccel"]["full_scale"], 2);
  const json twice = error_of(call("device.configure", {{"device", "sim-2"},
                                                          {"accel", {{"option", "wideRange"}, {"range", 8}}},
                                                          {"wrAccel", {{"range", 16}}}}));
  EXPECT_EQ(twice["data"]["code"], "invalidParams") << twice.dump();
  EXPECT_EQ(get("sim-2")["ranges"]["wrAccel"]["full_scale"], 4) << "a refused call changes nothing";
  // The new IMU's magnetometer has one range: another one is refused, naming it.
  ASSERT_EQ(ok("device.connect", {{"device", "sim-1"}})["state"], "connected");
  const json fixed = error_of(call("device.configure", {{"device", "sim-1"}, {"mag", {{"range_code", 1}}}}));
  EXPECT_EQ(fixed["data"]["code"], "invalidRange") << fixed.dump();
  EXPECT_NE(fixed["data"].value("hint", "").find("49.152"), std::string::npos) << fixed.dump();
  // Shimmer2r has one accelerometer: the wide-range option is refused with what to do.
  ASSERT_EQ(ok("device.connect", {{"device", "sim-3"}})["state"], "connected");
  const json wide = error_of(call("device.configure", {{"device", "sim-3"}, {"accel", {{"option", "wideRange"}}}}));
  EXPECT_EQ(wide["data"]["code"], "sensorNotAvailable") << wide.dump();
  EXPECT_FALSE(wide["data"].value("hint", "").empty()) << wide.dump();
  const json no_wide = error_of(call("device.configure", {{"device", "sim-3"}, {"wrAccel", {{"range", 8}}}}));
  EXPECT_EQ(no_wide["data"]["code"], "sensorNotAvailable") << no_wide.dump();
  const json s2 = ok("device.configure", {{"device", "sim-3"}, {"accel", {{"range", 6}}}, {"rate_hz", 51.2}});
  EXPECT_EQ(s2["ranges"]["lnAccel"]["full_scale"], 6);
}

TEST_F(Devices, NineDevicesStreamWithoutLossEachWithItsOwnSubscriber) {
  const std::string tcp = add(ext_tcp_uri_);
  const std::vector<std::pair<std::string, double>> plan = {
      {"sim-1", 1024}, {"sim-2", 512},  {"sim-3", 256},  {"sim-4", 51.2}, {"sim-5", 512},
      {"sim-6", 1024}, {"sim-7", 51.2}, {"sim-8", 1024}, {tcp, 256}};
  std::vector<std::pair<std::string, json>> calls;
  for (const auto& [id, rate] : plan) calls.push_back({"device.connect", {{"device", id}}});
  for (const auto& r : call_all(calls)) ASSERT_TRUE(r.contains("result")) << r.dump();
  calls.clear();
  for (const auto& [id, rate] : plan) calls.push_back({"device.configure", {{"device", id}, {"rate_hz", rate}}});
  for (const auto& r : call_all(calls)) ASSERT_TRUE(r.contains("result")) << r.dump();
  calls.clear();
  for (const auto& [id, rate] : plan) calls.push_back({"device.startStreaming", {{"device", id}}});
  for (const auto& r : call_all(calls)) {
    ASSERT_TRUE(r.contains("result")) << r.dump();
    EXPECT_EQ(r["result"]["state"], "streaming");
  }
  // The in-process emulator's device clocks, for the latency of the batches.
  std::map<std::string, DeviceClock> clocks;
  {
    ControlClient control(control_port_);
    const json list = control.command("list");
    ASSERT_TRUE(list.is_object() && list["devices"].is_array()) << list.dump();
    for (const auto& d : list["devices"]) {
      // LogAndStream timestamps are the device clock (BtStream's count from the stream's start).
      if (d.value("firmware", "").find("LogAndStream") == std::string::npos) continue;
      clocks["sim-" + std::to_string(d["device"].get<int>() + 1)] =
          DeviceClock{d["clock_ticks"].get<uint64_t>(), d["clock_steady_ns"].get<int64_t>()};
    }
  }
  constexpr double kSeconds = 10;
  std::vector<StreamTally> tallies(plan.size());
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < plan.size(); ++i) {
    const auto c = clocks.find(plan[i].first);
    const auto clock = c == clocks.end() ? std::nullopt : std::optional<DeviceClock>(c->second);
    threads.emplace_back(
        [&, i, clock] { tallies[i] = watch(plan[i].first, kSeconds, i % 2 ? "calibrated" : "raw", std::nullopt, clock); });
  }
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < plan.size(); ++i) {
    const auto& t = tallies[i];
    const double rate = plan[i].second;
    EXPECT_TRUE(t.error.empty()) << t.device << ": " << t.error;
    EXPECT_NEAR(t.rate_hz, rate, rate * 0.01) << t.device;
    // Within the window: at least 90 % of the nominal count (the window starts after the subscribe).
    EXPECT_GE(double(t.samples), 0.9 * rate * kSeconds) << t.device;
    EXPECT_EQ(t.discontinuities, 0u) << t.device;
    EXPECT_EQ(t.lost, 0u) << t.device;
    if (t.coalesced) std::cerr << t.device << ": " << t.coalesced << " batches coalesced (slow reader)\n";
    // 20..100 ms per notification.
    if (t.batches > 0) {
      EXPECT_LE(double(t.samples) / double(t.batches), std::max(1.0, rate * 0.1)) << t.device;
    }
    // Batches end with a paced read: none longer than stream_batch_ms + one read interval,
    // typically within half an interval of stream_batch_ms; seq only increases.
    EXPECT_EQ(t.seq_not_increasing, 0u) << t.device;
    for (const double ms : t.batch_ms) ASSERT_LE(ms, kBatchMs + kReadIntervalMs + 1e-9) << t.device;
    if (!t.batch_ms.empty()) {
      EXPECT_NEAR(median(t.batch_ms), kBatchMs, kReadIntervalMs / 2) << t.device;
    }
    // Not late: a batch goes out with the read that completes it, so its newest sample is
    // typically a few ms old; a batch held back for one more read would be a read interval
    // older. From 256 Hz: the parser holds each packet until the next one begins (a period),
    // which at low rates is the next read.
    if (clocks.count(t.device) && rate >= 256) {
      ASSERT_FALSE(t.newest_latency_ms.empty()) << t.device;
      EXPECT_LT(median(t.newest_latency_ms), kReadIntervalMs) << t.device;
    }
    EXPECT_EQ(t.columns % 3, 0u);
    if (i % 2 == 1 && !t.units.empty()) {
      EXPECT_NE(t.units.front(), "counts") << t.device;
    }
    const json c = get(t.device)["counters"];
    EXPECT_EQ(c["lost_packets"], 0) << t.device << " " << c.dump();
    EXPECT_EQ(c["gaps"], 0) << t.device << " " << c.dump();
    EXPECT_EQ(c["crc_errors"], 0) << t.device;
  }
  calls.clear();
  for (const auto& [id, rate] : plan) calls.push_back({"device.stopStreaming", {{"device", id}}});
  for (const auto& r : call_all(calls)) EXPECT_EQ(r["result"]["state"], "connected") << r.dump();
}

TEST_F(Devices, LinkDropPublishesReconnectingAndStreamingResumes) {
  WsClient events;
  ASSERT_FALSE(events.connect(daemon_->port()).ec);
  ASSERT_TRUE(events.call(WsClient::request(1, "events.subscribe", {{"device", "sim-1"}})).contains("result"));
  ASSERT_EQ(ok("device.connect", {{"device", "sim-1"}})["state"], "connected");
  ok("device.configure", {{"device", "sim-1"}, {"rate_hz", 256}});
  ASSERT_EQ(ok("device.startStreaming", {{"device", "sim-1"}})["state"], "streaming");
  ControlClient control(control_port_);
  ASSERT_TRUE(control.command("fault 0 drop").value("ok", false));
  std::vector<json> seen;
  ASSERT_TRUE(wait_event(events, [](const json& e) { return e["type"] == "deviceState" && e["state"] == "reconnecting"; },
                         10s, &seen));
  const json& lost = seen.back()["params"]["result"];
  EXPECT_FALSE(lost["reason"].get<std::string>().empty()) << lost.dump();
  EXPECT_EQ(lost["previous"], "streaming");
  EXPECT_TRUE(lost.contains("time"));
  ASSERT_TRUE(wait_event(events, [](const json& e) { return e["type"] == "deviceState" && e["state"] == "streaming"; },
                         20s))
      << "streaming did not resume";
  const StreamTally t = watch("sim-1", 1.5);
  EXPECT_TRUE(t.error.empty()) << t.error;
  EXPECT_GT(t.samples, 200u);
  EXPECT_GE(get("sim-1")["counters"]["reconnects"].get<int>(), 1);
}

TEST_F(Devices, CorruptBytesAreCountedAndTheStreamContinues) {
  ASSERT_EQ(ok("device.connect", {{"device", "sim-1"}})["crc"], "oneByte");
  ok("device.configure", {{"device", "sim-1"}, {"rate_hz", 512}});
  ASSERT_EQ(ok("device.startStreaming", {{"device", "sim-1"}})["state"], "streaming");
  ControlClient control(control_port_);
  ASSERT_TRUE(control.command("fault 0 corrupt 0.001").value("ok", false));
  std::this_thread::sleep_for(2s);
  ASSERT_TRUE(control.command("fault 0 clear").value("ok", false));
  // The counters reach snapshots from the housekeeping tick.
  json c;
  for (int i = 0; i < 30; ++i) {
    c = get("sim-1")["counters"];
    if (c["crc_errors"].get<int>() + c["garbage_bytes"].get<int>() > 0) break;
    std::this_thread::sleep_for(200ms);
  }
  EXPECT_GT(c["crc_errors"].get<int>() + c["garbage_bytes"].get<int>(), 0) << c.dump();
  EXPECT_EQ(get("sim-1")["state"], "streaming");
  const StreamTally t = watch("sim-1", 1.0);
  EXPECT_GT(t.samples, 400u) << t.error;
  EXPECT_EQ(t.discontinuities, 0u);
  // A display rate: every 5th sample of 512 Hz is the first rate at or above 100 Hz.
  const StreamTally slow = watch("sim-1", 2.0, "calibrated", 100);
  EXPECT_TRUE(slow.error.empty()) << slow.error;
  EXPECT_DOUBLE_EQ(slow.rate_hz, 102.4);
  EXPECT_NEAR(double(slow.samples), 2.0 * 102.4, 25);
  EXPECT_EQ(slow.discontinuities, 0u);
  EXPECT_EQ(error_of(call("stream.subscribe", {{"device", "sim-1"}, {"kind", "raw"}, {"rate_hz", 1024}}))["data"]["code"],
            "unsupportedRate");
}

TEST_F(Devices, MissingAckNackAndWriteVerifyMismatchAreClearErrors) {
  const auto replies = call_all({{"device.connect", {{"device", "sim-1"}}},
                                 {"device.connect", {{"device", "sim-2"}}},
                                 {"device.connect", {{"device", "sim-4"}}}});
  for (const auto& r : replies) ASSERT_TRUE(r.contains("result")) << r.dump();
  ControlClient control(control_port_);
  // Missing ACK: deviceTimeout with what to do.
  ASSERT_TRUE(control.command("fault 1 omit-ack").value("ok", false));
  json e = error_of(call("device.configure", {{"device", "sim-2"}, {"rate_hz", 102.4}}));
  EXPECT_EQ(e["data"]["code"], "deviceTimeout") << e.dump();
  EXPECT_EQ(e["code"], -32014);
  EXPECT_FALSE(e["data"].value("hint", "").empty());
  // NACK: deviceRefused naming the command.
  ASSERT_TRUE(control.command("fault 3 nack").value("ok", false));
  e = error_of(call("device.configure", {{"device", "sim-4"}, {"rate_hz", 102.4}}));
  EXPECT_EQ(e["data"]["code"], "deviceRefused") << e.dump();
  EXPECT_NE(e["message"].get<std::string>().find("NACK"), std::string::npos);
  // The devices still work afterwards.
  EXPECT_NEAR(ok("device.configure", {{"device", "sim-4"}, {"rate_hz", 102.4}})["rate_hz"].get<double>(), 102.4, 0.1);
  // Write-verify: the device stores something else than was written.
  json params = ok("params.get", {{"device", "sim-1"}, {"sensor", "gyro"}})["sensors"][0]["parameters"];
  params["offset"][0] = params["offset"][0].get<double>() + 5;
  ASSERT_TRUE(control.command("fault 0 bad-write").value("ok", false));
  e = error_of(call("params.writeToDevice", {{"device", "sim-1"}, {"sensor", "gyro"}, {"parameters", params}}));
  EXPECT_EQ(e["data"]["code"], "writeVerifyFailed") << e.dump();
  EXPECT_EQ(e["code"], -32072);
  // Without the fault the same write verifies.
  const json w = ok("params.writeToDevice", {{"device", "sim-1"}, {"sensor", "gyro"}, {"parameters", params}});
  EXPECT_EQ(w["stored"]["parameters"]["offset"][0], params["offset"][0]) << w.dump();
  EXPECT_EQ(w["stored"]["source"], "stored");
}

// devices.add checks what it can at once (the id rule, the path exists and is a character
// device) and warns about the rest; whatever it registers can be read and removed.
TEST_F(Devices, AddChecksWhatItCanAtOnceAndEveryAddedDeviceCanBeRemoved) {
  const auto dir = make_temp_dir("add");
  const std::string fifo = (dir / "fifo").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const struct {
    std::string uri, code, text;
  } refused[] = {
      {"/etc/passwd", "notASerialPort", "/etc/passwd is a regular file, not a serial port or terminal"},
      {"/proc/self/mem", "notASerialPort", "is a regular file"},
      {fifo, "notASerialPort", "is a named pipe (FIFO)"},
      {dir.string(), "notASerialPort", "is a directory"},
      {"/dev/ttyUSB-shimmercal-missing", "noSuchDevice", "/dev/ttyUSB-shimmercal-missing does not exist"},
      {"/dev/" + std::string(300, 'x'), "invalidUri", "ids are at most 256"},
      {"../../etc/passwd", "invalidUri", "'../../etc/passwd' is a relative path"},
  };
  for (const auto& c : refused) {
    const json e = error_of(call("devices.add", {{"uri", c.uri}}));
    EXPECT_EQ(e["data"].value("code", ""), c.code) << c.uri << " -> " << e.dump();
    EXPECT_NE(e.value("message", "").find(c.text), std::string::npos) << e.dump();
    EXPECT_FALSE(e["data"].value("hint", "").empty()) << e.dump();
  }
  const json added = ok("devices.add", {{"uri", "/dev/null"}});
  ASSERT_TRUE(added.contains("warnings")) << added.dump();
  ASSERT_GE(added["warnings"].size(), 1u) << added.dump();
  EXPECT_EQ(added["warnings"][0]["code"], "notASerialPort") << added.dump();
  const json connect = error_of(call("device.connect", {{"device", added["id"]}}));
  EXPECT_EQ(connect["data"]["code"], "notASerialPort") << connect.dump();
  EXPECT_EQ(connect["data"].value("hint", "").find("tty://"), std::string::npos) << connect.dump();
  EXPECT_TRUE(ok("devices.remove", {{"device", added["id"]}})["removed"].get<bool>());
  std::filesystem::remove_all(dir);
}

TEST_F(Devices, BadRequestsGetNamedErrorsAndTheDaemonKeepsServing) {
  // sim-5 must be disconnected for the notConnected case; an earlier test of the suite may
  // have connected it (the suite shares one daemon).
  ok("device.disconnect", {{"device", "sim-5"}});
  struct Case {
    std::string method;
    json params;
    int code;
    std::string name;
    std::string field;
  };
  const std::vector<Case> cases = {
      {"device.get", {{"device", 5}}, -32602, "invalidParams", "params.device"},
      {"device.get", json::object(), -32602, "invalidParams", "params.device"},
      {"device.configure", {{"device", "sim-1"}, {"rate_hz", "fast"}}, -32602, "invalidParams", "params.rate_hz"},
      {"device.configure", {{"device", "sim-1"}, {"accel", {{"range", 2}, {"range_code", 0}}}}, -32602, "invalidParams",
       "params.accel.range_code"},
      {"device.configure", {{"device", "sim-1"}, {"accel", {{"option", "medium"}}}}, -32602, "invalidParams",
       "params.accel.option"},
      {"params.get", {{"device", "sim-1"}, {"sensor", "thermometer"}}, -32602, "invalidParams", "params.sensor"},
      {"params.writeToDevice",
       {{"device", "sim-1"}, {"sensor", "gyro"}, {"parameters", {{"offset", {1, 2}}, {"sensitivity", {1, 1, 1}},
                                                                  {"alignment", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}}}},
       -32602, "invalidParams", "params.parameters.offset"},
      {"device.get", {{"device", "no-such-device"}}, -32010, "deviceNotFound", ""},
      {"device.connect", {{"device", "no-such-device"}}, -32010, "deviceNotFound", ""},
      {"device.configure", {{"device", "sim-5"}, {"rate_hz", 51.2}}, -32012, "notConnected", ""},
      {"devices.add", {{"uri", "gopher://x"}}, -32016, "invalidUri", ""},
  };
  for (const auto& c : cases) {
    const json e = error_of(call(c.method, c.params));
    EXPECT_EQ(e.value("code", 0), c.code) << c.method << " " << c.params.dump() << " -> " << e.dump();
    EXPECT_EQ(e["data"]["code"], c.name) << c.method << " " << c.params.dump();
    if (!c.field.empty()) {
      EXPECT_EQ(e["data"].value("field", ""), c.field) << e.dump();
    }
  }
  // Not streaming: stop, and subscribe.
  ASSERT_EQ(ok("device.connect", {{"device", "sim-5"}})["state"], "connected");
  EXPECT_EQ(error_of(call("device.stopStreaming", {{"device", "sim-5"}}))["data"]["code"], "notStreaming");
  const json sub = error_of(call("stream.subscribe", {{"device", "sim-5"}, {"kind", "raw"}}));
  EXPECT_EQ(sub["data"]["code"], "notStreaming") << sub.dump();
  // Nothing calibrated yet: the application's column shows what the device holds, the same.
  const json app = ok("params.get", {{"device", "sim-5"}, {"sensor", "gyro"}, {"source", "app"}});
  ASSERT_EQ(app["sensors"].size(), 1u) << app.dump();
  EXPECT_EQ(app["sensors"][0]["origin"], "device") << app.dump();
  EXPECT_FALSE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();
  // Without a sensor, writeToDevice writes the application's parameters: none yet, all skipped.
  const json none = ok("params.writeToDevice", {{"device", "sim-5"}});
  EXPECT_TRUE(none["written"].empty()) << none.dump();
  // Wrong lease: another client may read but not change; after release it may.
  WsClient other;
  ASSERT_FALSE(other.connect(daemon_->port()).ec);
  const json busy = other.call(WsClient::request(1, "device.configure", {{"device", "sim-5"}, {"rate_hz", 51.2}}));
  EXPECT_EQ(busy["error"]["data"]["code"], "deviceBusy") << busy.dump();
  EXPECT_NE(busy["error"]["message"].get<std::string>().find("127.0.0.1:"), std::string::npos) << busy.dump();
  EXPECT_TRUE(other.call(WsClient::request(2, "device.get", {{"device", "sim-5"}})).contains("result"));
  const json not_holder = other.call(WsClient::request(3, "device.release", {{"device", "sim-5"}}));
  EXPECT_EQ(not_holder["error"]["data"]["code"], "deviceBusy");
  EXPECT_TRUE(ok("device.release", {{"device", "sim-5"}})["released"].get<bool>());
  const json now = other.call(WsClient::request(4, "device.configure", {{"device", "sim-5"}, {"rate_hz", 51.2}}));
  EXPECT_TRUE(now.contains("result")) << now.dump();
  // Over HTTP too, and the daemon answers afterwards (TearDown checks server.info).
  const HttpReply r = rpc_post(daemon_->port(), WsClient::request(7, "device.get", {{"device", 1.5}}));
  EXPECT_EQ(r.json_body()["error"]["code"], -32602);
}

}  // namespace
}  // namespace shimmercal::testing
