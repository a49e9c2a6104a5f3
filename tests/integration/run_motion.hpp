#pragma once
// Moving an emulated device during a calibration run and waiting until the run has seen it:
// shared by the in-process calibration tests and the ones against the real shimmercald.
//
// The emulator runs ahead of the daemon under --fast pacing (by what the pty buffers hold), and
// its clock has another origin than the stream's timestamps, so "the motion has ended" takes
// two signals: the emulator's own `wait-idle D` (its queued motion is done) and the run's
// stillness detector (calibration.status motion, device time) seeing the device move after the
// command and then stay still for kStillAfterS. The second is only sound for motions without
// still moments in the middle: a steady `turn` about a horizontal axis, a face or a pose. A
// `tumble` has moments the detector rightly calls still, so its end cannot be told this way;
// tests that need motion throughout a step use a long turn instead.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

namespace shimmercal::testing {

class RunMotion {
 public:
  // `status`: calibration.status of the run (the result document); `control`: one emulator
  // control line and its reply (a `wait-idle` may take as long as the motion).
  using Status = std::function<nlohmann::json()>;
  using Control = std::function<nlohmann::json(const std::string&)>;
  static constexpr double kStillAfterS = 1.5;

  RunMotion(Status status, Control control, int device)
      : status_(std::move(status)), control_(std::move(control)), device_(std::to_string(device)) {}

  // Sends `command` (a motion of this device, e.g. "face 0 x+") once the run sees the device
  // still (a run that has just started has no samples and a detector still learning; motion it
  // saw before does not count), and returns the run's device time then.
  double begin(const std::string& command) const {
    nlohmann::json s;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    do {
      s = status_();
      if (s.is_object() && s["motion"].value("still", false)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    } while (std::chrono::steady_clock::now() < deadline);
    EXPECT_TRUE(s.is_object() && s["motion"].value("still", false))
        << "the device was not still before '" << command << "': " << s.dump().substr(0, 300);
    const nlohmann::json r = control_(command);
    EXPECT_TRUE(r.is_object() && r.value("ok", false)) << command << " -> " << r.dump();
    return s.is_object() ? s.value("device_time_s", 0.0) : 0.0;
  }

  // Waits until the run has seen the device move after device time t0.
  void await_start(double t0, const std::string& what) const { await(t0, false, what); }

  // Waits until the emulator's queued motion is done and the run has seen it end.
  void await_end(double t0, const std::string& what) const {
    const nlohmann::json idle = control_("wait-idle " + device_);
    EXPECT_TRUE(idle.is_object() && idle.value("idle", false)) << "wait-idle " << device_ << " -> " << idle.dump();
    await(t0, true, what);
  }

  // A motion and its end. A command that does not move the device (the face it is already
  // on) returns once the emulator is idle.
  void move(const std::string& command) const {
    const nlohmann::json before = control_("truth " + device_);
    const double t0 = begin(command);
    const nlohmann::json idle = control_("wait-idle " + device_);
    EXPECT_TRUE(idle.is_object() && idle.value("idle", false)) << "wait-idle " << device_ << " -> " << idle.dump();
    if (same_attitude(before, control_("truth " + device_))) return;
    await(t0, true, command);
  }

  static bool same_attitude(const nlohmann::json& truth_a, const nlohmann::json& truth_b) {
    if (!truth_a.contains("worldFromCase") || !truth_b.contains("worldFromCase")) return false;
    const auto a = truth_a["worldFromCase"].get<std::vector<std::vector<double>>>();
    const auto b = truth_b["worldFromCase"].get<std::vector<std::vector<double>>>();
    double d = 0;
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) d = std::max(d, std::abs(a[i][j] - b[i][j]));
    return d < 1e-6;
  }

 private:
  void await(double t0, bool ended, const std::string& what) const {
    nlohmann::json s;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(90);
    while (std::chrono::steady_clock::now() < deadline) {
      s = status_();
      if (s.is_object() && s.contains("motion")) {
        const nlohmann::json& m = s["motion"];
        const bool moved = m.contains("last_moved_s") && m["last_moved_s"].get<double>() > t0;
        const bool settled = m.value("still", false) && m.contains("still_since_s") &&
                             s["device_time_s"].get<double>() - m["still_since_s"].get<double>() >= kStillAfterS;
        if (moved && (!ended || settled)) return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << "the run did not see '" << what << "' " << (ended ? "end" : "start") << " within 90 s: "
                  << s.dump().substr(0, 400);
  }

  Status status_;
  Control control_;
  std::string device_;
};

}  // namespace shimmercal::testing
