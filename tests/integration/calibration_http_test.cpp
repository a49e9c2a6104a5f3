// Guided calibration through the real shimmercald over plain HTTP (one connection per call,
// as a curl script or a lab robot does it), with an emulated Shimmer3 moved through the
// daemon's emulator control port: the six faces of the low-noise accelerometer, solved with
// both methods and compared with the emulator's ground truth; the app parameters written to
// the device with read-back; and the run's errors over HTTP (a foreign client, a wrong face).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "control_client.hpp"
#include "core/formats/solution_json.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/random.hpp"
#include "daemon_process.hpp"
#include "rpc_client.hpp"

namespace shimmercal::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

class CalibrationOverHttp : public ::testing::Test {
 protected:
  void SetUp() override {
    control_port_ = free_loopback_port();
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--simulate", "1", "--simulate-profiles", "shimmer3-ls016", "--simulate-fast", "--simulate-control-port",
        std::to_string(control_port_), "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    control_ = std::make_unique<ControlClient>(control_port_);
  }
  void TearDown() override {
    if (HasFailure()) std::cerr << daemon_->log().substr(daemon_->log().size() > 20000 ? daemon_->log().size() - 20000 : 0);
  }

  // One JSON-RPC call over its own HTTP connection, as a loopback curl script does.
  // A lease ends with its connection, and the daemon learns of a closed HTTP connection only
  // when it reads its end: a call on a new connection may come first and find the device
  // still held by the previous one (deviceBusy naming it) for a moment. Scripts that make one
  // connection per call retry such a deviceBusy briefly, as this does (docs/calibrating.md).
  json call(const std::string& method, json params) {
    HttpReply r;
    for (int attempt = 0;; ++attempt) {
      r = rpc_post(daemon_->port(), json{{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}},
                   {{"Connection", "close"}});
      const json body = r.json_body();
      const bool busy = body.is_object() && body.contains("error") && body["error"]["data"].value("code", "") == "deviceBusy";
      if (!busy || attempt == 20) break;
      std::this_thread::sleep_for(50ms);
    }
    EXPECT_EQ(r.status, 200u) << method << ": " << r.ec.message() << " " << r.body.substr(0, 300)
                              << (daemon_->wait_exit(0ms) ? " (the daemon exited)" : "");
    return r.json_body();
  }
  json ok(const std::string& method, json params) {
    json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump().substr(0, 600);
    return r.value("result", json{});
  }
  json control(const std::string& line) { return control_->command(line); }

  // Moves the emulated device and waits until the run's own stillness detector has seen the
  // motion and 1.5 s of stillness after it (the stream lags the emulator under --simulate-fast).
  void move_to(const std::string& sensor, const std::string& command) {
    json s;
    auto deadline = std::chrono::steady_clock::now() + 30s;
    do {
      s = ok("calibration.status", {{"device", "sim-1"}, {"sensor", sensor}});
      if (s["motion"].value("still", false)) break;
      std::this_thread::sleep_for(20ms);
    } while (std::chrono::steady_clock::now() < deadline);
    const double t0 = s.value("device_time_s", 0.0);
    const json before = control("truth 0");
    control(command);
    control("wait-idle 0");
    if (control("truth 0")["worldFromCase"] == before["worldFromCase"]) return;
    deadline = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < deadline) {
      s = ok("calibration.status", {{"device", "sim-1"}, {"sensor", sensor}});
      const json& m = s["motion"];
      const bool moved = m.contains("last_moved_s") && m["last_moved_s"].get<double>() > t0;
      const bool settled = m.value("still", false) && m.contains("still_since_s") &&
                           s["device_time_s"].get<double>() - m["still_since_s"].get<double>() >= 1.5;
      if (moved && settled) return;
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "the run did not see '" << command << "' end: " << s.dump().substr(0, 400);
  }

  uint16_t control_port_ = 0;
  std::unique_ptr<DaemonProcess> daemon_;
  std::unique_ptr<ControlClient> control_;
  int id_ = 0;
};

TEST_F(CalibrationOverHttp, SixFacesSolvedWrittenAndCheckedAgainstTheTruth) {
  ASSERT_EQ(ok("device.connect", {{"device", "sim-1"}})["state"], "connected");
  ASSERT_EQ(ok("device.startStreaming", {{"device", "sim-1"}})["state"], "streaming");
  ASSERT_TRUE(ok("calibration.start", {{"device", "sim-1"}, {"sensor", "lnAccel"}}).is_object());

  // A wrong face: the device lies z+ up while x+ is asked for; the error names the face up.
  move_to("lnAccel", "face 0 z+");
  json wrong = call("calibration.beginStep", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"step", "x+"}, {"timeout_s", 30}});
  ASSERT_TRUE(wrong.contains("error")) << wrong.dump();
  EXPECT_EQ(wrong["error"]["data"]["code"], "wrongFace") << wrong.dump();
  EXPECT_NE(wrong["error"]["message"].get<std::string>().find("z+"), std::string::npos) << wrong.dump();

  // The faces in a shuffled order, one re-done; each beginStep returns when its step ends.
  for (const std::string f : {"z+", "x-", "y+", "x+", "z-", "y-", "x-"}) {
    move_to("lnAccel", "face 0 " + f);
    const json step =
        ok("calibration.beginStep", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"step", f}, {"timeout_s", 60}});
    EXPECT_TRUE(step.value("completed", false)) << f << ": " << step.dump().substr(0, 400);
  }

  const json truth = control("truth 0");
  calibration::CalibrationParameters true_params;
  bool have_truth = false;
  for (const auto& r : truth["sensors"]["lnAccel"]["ranges"]) {
    if (r["code"] != 0) continue;
    auto p = formats::parameters_from_json({{"offset", r["offset"]}, {"sensitivity", r["sensitivity"]},
                                            {"alignment", r["alignment"]}});
    ASSERT_TRUE(p);
    true_params = *p;
    have_truth = true;
  }
  ASSERT_TRUE(have_truth) << truth.dump().substr(0, 400);

  sim::Rng rng(11);
  for (const std::string method : {"best", "shimmer"}) {
    const json r = ok("calibration.solve", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"method", method}});
    ASSERT_TRUE(r.contains("solution")) << r.dump().substr(0, 400);
    EXPECT_EQ(r["solution"].dump().find("null"), std::string::npos) << r["solution"].dump();
    auto est = formats::parameters_from_json(r["solution"]["parameters"]);
    ASSERT_TRUE(est);
    const double err = sim::vector_errors(*est, true_params, 1.0, 200, rng, false).norm_pct.rms;
    // calibration.md: faces placed exactly, the Shimmer method is at the noise floor (<< 0.3 %).
    EXPECT_LT(err, 0.3) << method;
  }

  // The last solve (shimmer) is the app's; it differs from the device until written.
  json app = ok("params.get", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"source", "app"}});
  ASSERT_EQ(app["sensors"].size(), 1u) << app.dump();
  EXPECT_EQ(app["sensors"][0]["origin"], "shimmer") << app.dump();
  EXPECT_TRUE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();
  const json written = ok("params.writeToDevice", {{"device", "sim-1"}, {"sensors", {"lnAccel"}}});
  EXPECT_EQ(written["written"].size(), 1u) << written.dump();
  app = ok("params.get", {{"device", "sim-1"}, {"sensor", "lnAccel"}, {"source", "app"}});
  EXPECT_FALSE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();

  // Both solves are in the history, re-solvable side by side.
  const json history = ok("history.list", {{"device", "sim-1"}});
  ASSERT_GE(history["entries"].size(), 2u) << history.dump().substr(0, 400);
  const json resolved = ok("history.resolve", {{"id", history["entries"][0]["id"]}, {"method", "both"}});
  EXPECT_TRUE(resolved.is_object()) << resolved.dump().substr(0, 400);
}

}  // namespace
}  // namespace shimmercal::testing
