// Every method's result against its schema in the OpenRPC document, on the real shimmercald
// with emulated devices (--simulate, --simulate-fast) over one WebSocket on loopback: a lab
// session in the order a script makes it (devices, connect, configure, stream, a calibration
// of the low-noise accelerometer and a gyroscope turn, parameters and their files, the
// history, the server). The document's schemas are read back into api::Schema, so the check
// is the one validator the daemon applies to parameters. A method of the table that the
// session never called successfully fails the test, so a new method comes with its call.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <thread>

#include "api/schema.hpp"
#include "calibration_script.hpp"
#include "control_client.hpp"
#include "daemon_process.hpp"
#include "rpc_client.hpp"

namespace shimmercal::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

// "result.sensors[0].origin" -> "/sensors/0/origin" (the validator names paths so; result
// keys hold no dots or brackets).
std::string json_pointer(const std::string& path) {
  std::string out;
  for (std::size_t i = std::string("result").size(); i < path.size(); ++i) {
    const char c = path[i];
    if (c == '.' || c == '[') out += '/';
    else if (c != ']') out += c;
  }
  return out.empty() ? "/" : out;
}

class ResultSchemas : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--simulate", "1", "--simulate-profiles", "shimmer3-ls016", "--simulate-fast", "--simulate-control-port", "0",
        "--test-source", "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    control_port_ = daemon_->emulator_control_port();
    ASSERT_NE(control_port_, 0) << daemon_->log();
    control_ = std::make_unique<ControlClient>(control_port_);
    ASSERT_FALSE(ws_.connect(daemon_->port()).ec);
    const HttpReply doc = http_request(daemon_->port(), http::verb::get, "/openrpc.json");
    ASSERT_EQ(doc.status, 200u);
    const json document = doc.json_body();  // a local: the loop must not run over a temporary's member
    ASSERT_TRUE(document.contains("methods")) << doc.body.substr(0, 400);
    for (const json& m : document["methods"]) {
      auto schema = api::Schema::from_json_schema(m["result"]["schema"]);
      ASSERT_TRUE(schema) << m["name"] << ": " << schema.error().message;
      schemas_.emplace(m["name"].get<std::string>(), std::move(*schema));
    }
  }
  void TearDown() override {
    if (HasFailure() && daemon_) std::cerr << daemon_->log().substr(daemon_->log().size() > 8000 ? daemon_->log().size() - 8000 : 0);
  }

  // One call; a result is checked against the method's schema and the method counted as covered.
  json call(const std::string& method, json params) {
    const json r = ws_.call(WsClient::request(++id_, method, std::move(params)), 150s);
    if (r.contains("result")) check(method, r["result"]);
    return r;
  }
  json ok(const std::string& method, json params) {
    const json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump().substr(0, 600);
    return r.value("result", json{});
  }
  void check(const std::string& method, const json& result) {
    const auto it = schemas_.find(method);
    ASSERT_NE(it, schemas_.end()) << method << " is not in /openrpc.json";
    std::string bad_path;
    const auto v = it->second.validate(result, "result", &bad_path);
    EXPECT_TRUE(v) << method << ": the result does not match its schema at " << json_pointer(bad_path) << " ("
                   << (v ? "" : v.error().message) << "); result: " << result.dump().substr(0, 1500);
    covered_.insert(method);
  }
  json control(const std::string& line) { return control_->command(line, 120s); }
  CalibrationScript script() {
    return {[this](const std::string& m, const json& p) { return call(m, p); },
            [this](const std::string& line) { return control(line); }, "sim-1", 0};
  }

  uint16_t control_port_ = 0;
  std::unique_ptr<DaemonProcess> daemon_;
  std::unique_ptr<ControlClient> control_;
  WsClient ws_;
  int id_ = 0;
  std::map<std::string, api::Schema> schemas_;
  std::set<std::string> covered_;
};

TEST_F(ResultSchemas, EveryMethodsResultMatchesItsSchema) {
  const auto started = std::chrono::steady_clock::now();
  const std::string dev = "sim-1";
  const json device = {{"device", dev}};

  ok("auth.login", {{"token", "no token is configured"}});
  ok("server.info", json::object());
  ok("devices.scan", json::object());
  const json added = ok("devices.add", {{"uri", "tcp://127.0.0.1:9"}, {"name", "nobody listens"}});
  ok("devices.list", json::object());
  ok("device.get", device);  // before the first connect: identity only
  ok("device.connect", device);
  ok("device.get", device);
  ok("device.configure", {{"device", dev}, {"accel", {{"option", "lowNoise"}}}});
  ok("device.startStreaming", device);
  const json events = ok("events.subscribe", device);
  const json stream = ok("stream.subscribe", {{"device", dev}, {"kind", "calibrated"}});
  ok("stream.unsubscribe", {{"subscription", stream.value("subscription", "")}});
  ok("test.emitEvents", {{"count", 1}});
  ok("test.emitData", {{"count", 1}});
  ok("test.delay", {{"ms", 1}});

  // Parameters of every source, one sensor and all.
  ok("params.get", device);
  ok("params.get", {{"device", dev}, {"sensor", "gyro"}});
  ok("params.get", {{"device", dev}, {"sensor", "lnAccel"}, {"source", "defaults"}});
  ok("params.get", {{"device", dev}, {"source", "app"}});
  ok("params.readFromDevice", device);

  // The low-noise accelerometer: six faces, both methods, written with read-back.
  const CalibrationScript s = script();
  ok("calibration.start", {{"device", dev}, {"sensor", "lnAccel"}});
  ok("calibration.status", {{"device", dev}, {"sensor", "lnAccel"}});
  s.accel_faces("lnAccel");
  ok("calibration.solve", {{"device", dev}, {"sensor", "lnAccel"}, {"method", "shimmer"}});
  ok("calibration.solve", {{"device", dev}, {"sensor", "lnAccel"}, {"method", "best"}});
  ok("calibration.status", {{"device", dev}, {"sensor", "lnAccel"}});  // with its solutions
  ok("params.get", {{"device", dev}, {"sensor", "lnAccel"}, {"source", "app"}});
  ok("params.writeToDevice", {{"device", dev}, {"sensors", {"lnAccel"}}});

  // A gyroscope turn ended by hand: begun, turned a full circle, ended while the device is
  // still being handled. A turn also ends by itself once the device has been still for a
  // second after it, and under --simulate-fast that second of device time may pass within
  // milliseconds of the emulator's wait-idle; so the turn is followed by a wobble about
  // another axis (back and forth, no net rotation, far longer than the test needs) that keeps
  // the run's detector seeing motion, and the step is ended once the run has seen the turn.
  ok("calibration.start", {{"device", dev}, {"sensor", "gyro"}});
  s.motion("gyro").move("face 0 z+");
  ok("calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "stationary"}});
  ok("calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  // The turn and the wobble in one write on a channel of their own (its other replies are
  // never read), so the whole motion is queued before the turn can end, however fast the
  // device's time runs.
  ControlClient motion_channel(control_port_);
  std::string motion = "turn 0 x 360 4";
  for (int i = 0; i < 10; ++i) motion += "\nturn 0 y 30 3\nturn 0 -y 30 3";  // 60 s of device time
  const json turn = motion_channel.command(motion);
  ASSERT_TRUE(turn.is_object() && turn.value("ok", false)) << turn.dump();
  // The turn is over once the run has seen most of a circle about x and the angle stays put
  // from one batch of samples to the next (the wobble is about y).
  json turning;
  double last_time_s = -1, last_turn_deg = 0;
  for (const auto deadline = std::chrono::steady_clock::now() + 30s; std::chrono::steady_clock::now() < deadline;) {
    turning = ok("calibration.status", {{"device", dev}, {"sensor", "gyro"}});
    if (!turning.contains("active_step")) break;
    const double t_s = turning.value("device_time_s", 0.0);
    const double turn_deg = turning["active_step"].value("live", json::object()).value("turn_deg", 0.0);
    if (t_s != last_time_s) {
      if (turn_deg >= 300 && std::abs(turn_deg - last_turn_deg) < 1.0) break;
      last_time_s = t_s;
      last_turn_deg = turn_deg;
    }
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_TRUE(turning.contains("active_step")) << "rotate-x ended by itself: " << turning.dump().substr(0, 600);
  const json ended = ok("calibration.endStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  EXPECT_TRUE(ended.value("completed", false)) << ended.dump().substr(0, 600);
  ok("calibration.abort", {{"device", dev}, {"sensor", "gyro"}});

  // Explicit parameters, manual entry, parameter files.
  const json gyro = ok("params.get", {{"device", dev}, {"sensor", "gyro"}})["sensors"][0];
  ok("params.writeToDevice", {{"device", dev}, {"sensor", "gyro"}, {"parameters", gyro["parameters"]}});
  ok("params.set", {{"device", dev}, {"sensor", "gyro"}, {"parameters", gyro["parameters"]}});
  const json file = ok("params.exportIni", device);
  ok("params.importIni", {{"device", dev}, {"text", file.value("text", "")}});
  ok("params.resetDevice", device);

  // The history the solves made.
  const json list = ok("history.list", json::object());
  ASSERT_FALSE(list["entries"].empty()) << list.dump().substr(0, 400);
  const auto id = list["entries"][0]["id"];
  ok("history.get", {{"id", id}, {"samples", true}});
  ok("history.export", {{"id", id}});
  ok("history.resolve", {{"id", id}});
  // No mqtt_url here: the disabled form (LabOverMqtt checks the enabled one against it too).
  EXPECT_EQ(ok("lab.hosts", json::object()), json({{"enabled", false}, {"hosts", json::array()}}));

  ok("events.unsubscribe", {{"subscription", events.value("subscription", "")}});
  ok("device.stopStreaming", device);
  ok("device.disconnect", device);
  ok("device.release", device);
  ok("devices.remove", {{"device", added.value("id", "")}});

  std::vector<std::string> missing;
  for (const auto& [name, schema] : schemas_)
    if (!covered_.contains(name)) missing.push_back(name);
  EXPECT_TRUE(missing.empty()) << "methods of the table this session never called successfully: "
                               << ::testing::PrintToString(missing);
  EXPECT_LT(std::chrono::steady_clock::now() - started, 60s);
}

}  // namespace
}  // namespace shimmercal::testing
