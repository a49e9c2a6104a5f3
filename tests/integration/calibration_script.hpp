#pragma once
// A scripted calibration of one emulated device through the calibration.* methods, as a lab
// script does it: move the device (emulator control channel), begin the step, wait for the
// run to say it ended, solve, and compare with the emulator's ground truth (`truth`). Shared
// by the in-process calibration tests and the ones against the real shimmercald; how a call
// travels (dispatcher, HTTP, WebSocket) is the caller's.
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>

#include "core/formats/solution_json.hpp"
#include "core/sim/metrics.hpp"
#include "run_motion.hpp"

namespace shimmercal::testing {

struct Accuracy {
  // accelerometer: |g| RMS % (over orientations of 1 g); magnetometer: |m| RMS %; gyroscope:
  // scale RMS %; -1: not solved
  double shimmer = -1, best = -1;
  std::string best_error;  // the best method's error code and message when it refused
  // "At least as good": within 5 % of the Shimmer figure plus a floor for figures at the
  // noise level (where both are a few thousandths of a percent apart by chance).
  bool best_at_least_as_good(double floor_pct) const { return best >= 0 && best <= shimmer * 1.05 + floor_pct; }
};

// The best method at least as good as the Shimmer method, every sensor. On six exact faces the
// accelerometers' best is the Ferraris solution to first order (tests/unit BestAccel
// SixExactFaces...: RMS over seeds within 1 %, every seed within 5 % + 0.002 %); with a face
// run's stills added (wrAccel after lnAccel) it is a different estimate, better on average
// (0.0068 against 0.0081 % of g over 100 seeds) and within 1.5 times of Shimmer in each of 300
// (docs/calibration.md "Six exact faces"). The floor is the noise level of a six-face figure.
inline void expect_best_at_least_as_good(const std::string& sensor, const Accuracy& a, double floor_pct) {
  EXPECT_TRUE(a.best_error.empty()) << sensor << ": " << a.best_error;
  EXPECT_TRUE(a.best_at_least_as_good(floor_pct)) << sensor << ": best " << a.best << " % vs Shimmer " << a.shimmer;
}

class CalibrationScript {
 public:
  // One call; the whole response ({result} or {error}).
  using Call = std::function<nlohmann::json(const std::string& method, const nlohmann::json& params)>;

  CalibrationScript(Call call, RunMotion::Control control, std::string device, int index)
      : call_(std::move(call)), control_(std::move(control)), device_(std::move(device)), index_(index) {}

  const std::string& device() const { return device_; }
  std::string index() const { return std::to_string(index_); }

  nlohmann::json call(const std::string& method, nlohmann::json params) const {
    params["device"] = device_;
    return call_(method, params);
  }
  nlohmann::json ok(const std::string& method, nlohmann::json params) const {
    const nlohmann::json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump().substr(0, 600);
    return r.value("result", nlohmann::json{});
  }
  static std::string error_code(const nlohmann::json& r) {
    return r.contains("error") ? r["error"]["data"].value("code", "") : std::string("none");
  }
  nlohmann::json control(const std::string& line) const { return control_(line); }
  nlohmann::json status(const std::string& sensor) const { return ok("calibration.status", {{"sensor", sensor}}); }
  static std::string last_completed(const nlohmann::json& status) {
    const auto& c = status["completed_steps"];
    return c.empty() ? std::string() : c.back()["step"].get<std::string>();
  }

  RunMotion motion(const std::string& sensor) const {
    return {[this, sensor] { return status(sensor); }, control_, index_};
  }
  // A static step after moving the device there (the step waits until it is still).
  nlohmann::json face(const std::string& sensor, const std::string& f) const {
    motion(sensor).move("face " + index() + " " + f);
    return call("calibration.beginStep", {{"sensor", sensor}, {"step", f}});
  }
  // Waits (at most `bound`, then fails unless the bound was given) until no step is in progress.
  nlohmann::json settle(const std::string& sensor, std::optional<std::chrono::seconds> bound = std::nullopt) const {
    nlohmann::json s;
    const auto deadline = std::chrono::steady_clock::now() + bound.value_or(std::chrono::seconds(30));
    while (std::chrono::steady_clock::now() < deadline) {
      s = status(sensor);
      if (!s.contains("active_step")) return s;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (!bound) ADD_FAILURE() << "step still in progress: " << s.dump().substr(0, 400);
    return s;
  }

  void accel_faces(const std::string& sensor) const {
    for (const char* f : {"x+", "x-", "y+", "y-", "z+", "z-"}) {
      const nlohmann::json r = face(sensor, f);
      ASSERT_TRUE(r.contains("result")) << f << ": " << r.dump().substr(0, 600);
      EXPECT_TRUE(r["result"]["completed"].get<bool>());
    }
  }
  // `turn_deg`: how far the emulated hand turns each axis (360: exactly back where it began).
  void gyro_steps(std::array<double, 3> turn_deg = {360, 360, 360}) const {
    motion("gyro").move("face " + index() + " z+");
    const nlohmann::json still = call("calibration.beginStep", {{"sensor", "gyro"}, {"step", "stationary"}});
    ASSERT_TRUE(still.contains("result")) << still.dump().substr(0, 400);
    for (int k = 0; k < 3; ++k) {
      const std::string axis(1, "xyz"[k]);
      const std::string step = "rotate-" + axis;
      ok("calibration.beginStep", {{"sensor", "gyro"}, {"step", step}});
      control("turn " + index() + " " + axis + " " + std::to_string(turn_deg[std::size_t(k)]) + " 4");
      // Ends by itself once still again after the turn.
      EXPECT_EQ(last_completed(settle("gyro")), step);
    }
  }
  // The magnetometer rotation during a tumble, ended by the procedure itself (its acceptance
  // rule: coverage, every axis' both directions within the pole-gap target, spans). The
  // tumble is longer than any rotation needs; the rest of it is waited out afterwards.
  void mag_rotation() const {
    ok("calibration.beginStep", {{"sensor", "mag"}, {"step", "rotate-xyz"}});
    motion("mag").begin("tumble " + index() + " 180");
    const nlohmann::json s = settle("mag", std::chrono::seconds(150));
    EXPECT_FALSE(s.contains("active_step")) << "the rotation did not end by itself: " << s.dump().substr(0, 600);
    EXPECT_EQ(last_completed(s), "rotate-xyz") << s.dump().substr(0, 600);
    control("wait-idle " + index());
  }

  static calibration::CalibrationParameters truth_of(const nlohmann::json& truth, const std::string& sensor,
                                                     int range_code) {
    for (const auto& r : truth["sensors"][sensor]["ranges"]) {
      if (r["code"].get<int>() != range_code) continue;
      auto p = formats::parameters_from_json(
          {{"offset", r["offset"]}, {"sensitivity", r["sensitivity"]}, {"alignment", r["alignment"]}});
      if (p) return *p;
    }
    ADD_FAILURE() << "no truth for " << sensor << " code " << range_code;
    return {};
  }

  // Solves with the Shimmer method (which must succeed), then with best (which may refuse;
  // the error is kept), and measures both against the truth.
  Accuracy solve_both(const std::string& sensor) const {
    const nlohmann::json truth = control("truth " + index());
    Accuracy a;
    for (const std::string method : {"shimmer", "best"}) {
      sim::Rng rng(7);  // the same test directions for both methods
      const nlohmann::json response = call("calibration.solve", {{"sensor", sensor}, {"method", method}});
      if (!response.contains("result")) {
        EXPECT_NE(method, "shimmer") << sensor << ": " << response.dump().substr(0, 600);
        a.best_error = error_code(response) + ": " + response["error"].value("message", "");
        continue;
      }
      const nlohmann::json& r = response["result"];
      EXPECT_EQ(r["solution"].dump().find("null"), std::string::npos) << r["solution"].dump();
      const auto est = formats::parameters_from_json(r["solution"]["parameters"]);
      EXPECT_TRUE(est) << r.dump().substr(0, 400);
      if (!est) continue;
      const auto tru = truth_of(truth, sensor, r["range_code"].get<int>());
      double err = 0;
      if (sensor == "gyro") {
        err = sim::gyro_errors(*est, tru, 200, rng).scale_rms_pct;
      } else {
        const bool local = r["solution"]["output_unit"] == "local";
        // Accelerometers over orientations of gravity (their figures are % of g; at 1 m/s²
        // offset errors would count ten times); a magnetometer at unit field.
        const double magnitude = sensor == "lnAccel" || sensor == "wrAccel" ? kStandardGravity : 1.0;
        err = sim::vector_errors(*est, tru, magnitude, 200, rng, local).norm_pct.rms;
      }
      (method == "shimmer" ? a.shimmer : a.best) = err;
    }
    return a;
  }

  // The whole Shimmer2r procedure (one accelerometer, 12-bit ADC): lnAccel from six faces,
  // the gyroscope's steps, the magnetometer's rotation, each solved both ways and checked
  // against the truth; `label` names the run in the printed figures.
  void shimmer2r_every_sensor(const std::string& label) const {
    EXPECT_EQ(error_code(call("calibration.start", {{"sensor", "wrAccel"}})), "sensorNotAvailable");
    ok("calibration.start", {{"sensor", "lnAccel"}});
    accel_faces("lnAccel");
    const Accuracy accel = solve_both("lnAccel");
    ok("calibration.start", {{"sensor", "gyro"}});
    gyro_steps();
    const Accuracy gyro = solve_both("gyro");
    ok("calibration.start", {{"sensor", "mag"}});
    mag_rotation();
    const Accuracy mag = solve_both("mag");
    std::printf("%s: lnAccel %.4f/%.4f gyro %.4f/%.4f mag %.4f/%.4f %% (Shimmer/best)\n", label.c_str(), accel.shimmer,
                accel.best, gyro.shimmer, gyro.best, mag.shimmer, mag.best);
    EXPECT_LT(accel.shimmer, 0.5);  // 12-bit ADC: coarser than the Shimmer3
    EXPECT_LT(gyro.shimmer, 1.0);
    EXPECT_LT(mag.shimmer, 4.0);
    const std::pair<const char*, const Accuracy*> results[] = {{"lnAccel", &accel}, {"gyro", &gyro}, {"mag", &mag}};
    for (const auto& [name, a] : results) {
      EXPECT_GE(a->shimmer, 0) << name;
      expect_best_at_least_as_good(name, *a, 0.02);  // a floor of 0.02 %: the 12-bit ADC's noise level
    }
  }

 private:
  Call call_;
  RunMotion::Control control_;
  std::string device_;
  int index_;
};

}  // namespace shimmercal::testing
