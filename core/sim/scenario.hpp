#pragma once
// Synthetic calibration runs with known truth: a simulated device (ImuModel) moved by a
// MotionModel and sampled at the streaming rate, with every step captured the way the
// procedures capture it. Used by solver tests, Monte-Carlo acceptance tests, benchmarks
// and the sample recordings. The truth stays in the model; solvers only see the run.
#include <string>

#include "core/calibration/run.hpp"
#include "core/sim/imu_model.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/sampler.hpp"

namespace shimmercal::sim {

class ScenarioBuilder {
 public:
  ScenarioBuilder(ImuModel model, calibration::DeviceInfo device, SensorKind sensor, uint64_t seed,
                  double rate_hz = 51.2);

  // Static accelerometer face: move there (placement error: a tilt of N(0, sd) deg about a
  // random horizontal axis, and a random yaw), settle, capture `seconds` as step "x+" etc.
  void face(calibration::Face f, double placement_sd_deg = 0.0, double seconds = 3.0);
  // Static capture at an attitude, as step `step` (default "pose").
  void pose(const Mat3& world_from_case, double seconds = 3.0, const std::string& step = "pose");
  // Static capture at a random attitude.
  void random_pose(double seconds = 3.0, const std::string& step = "pose");
  // Gyro "stationary" step where the device is now.
  void stationary(double seconds = 5.0);
  // Gyro turn step "rotate-x|y|z": still margin, a turn of 360 deg + N(0, closure_sd) about
  // the case axis tilted by N(0, tilt_sd) deg, still margin; everything captured.
  void turn(int axis, double turn_s = 4.0, double tilt_sd_deg = 0.0, double closure_sd_deg = 0.0,
            double margin_s = 1.0, double angle_deg = 360.0);
  // Magnetometer free rotation "rotate-xyz" (or another step name), captured.
  void tumble(double seconds = 30.0, const std::string& step = "rotate-xyz", double rate_dps = 90.0);
  // Tilt-limited free rotation (MotionModel::sway), captured like tumble().
  void sway(double seconds, double max_tilt_deg, const std::string& step = "rotate-xyz", double yaw_rate_dps = 90.0);
  // Alternating static poses and turns of 90-180 deg about random axes, captured as one
  // continuous step (gravity-referenced gyro calibration).
  void turns_between_poses(int turns, double static_s = 2.5, double turn_s = 1.5,
                           const std::string& step = "multi-pose");
  // Move without capturing (the user repositions the device between steps).
  void reposition(const Mat3& world_from_case, double seconds = 1.5);
  void wait(double seconds);

  const calibration::CalibrationRun& run() const { return run_; }
  calibration::CalibrationRun take_run() { return std::move(run_); }
  const ImuModel& model() const { return model_; }
  ImuModel& model() { return model_; }
  MotionModel& motion() { return motion_; }
  Rng& rng() { return rng_; }

 private:
  // Advance the motion to `until_s` sampling at the rate; capture into `into` if given.
  void run_for(double seconds, calibration::StepCapture* into);
  calibration::StepCapture& begin_step(const std::string& step);

  ImuModel model_;
  MotionModel motion_;
  Rng rng_;
  ImuSampler sampler_;
  calibration::CalibrationRun run_;
};

// Device metadata matching a model (hardware, chips, current ranges).
calibration::DeviceInfo device_info_for(const ImuModel& model, sensors::Hardware hw, double rate_hz,
                                        std::string id = "00:06:66:00:00:01");

}  // namespace shimmercal::sim
