#include "core/sim/scenario.hpp"

#include <cmath>

namespace shimmercal::sim {

using calibration::Face;
using calibration::StepCapture;

ScenarioBuilder::ScenarioBuilder(ImuModel model, calibration::DeviceInfo device, SensorKind sensor,
                                 uint64_t seed, double rate_hz)
    : model_(std::move(model)), rng_(seed), sampler_(rate_hz) {
  run_.device = std::move(device);
  run_.device.rate_hz = rate_hz;
  run_.sensor = sensor;
}

StepCapture& ScenarioBuilder::begin_step(const std::string& step) {
  run_.steps.push_back(StepCapture{});
  run_.steps.back().step = step;
  return run_.steps.back();
}

void ScenarioBuilder::run_for(double seconds, StepCapture* into) {
  const auto n = static_cast<uint64_t>(std::llround(seconds * sampler_.rate_hz()));
  for (uint64_t i = 0; i < n; ++i) {
    if (into)
      into->push(sampler_.next(motion_, model_, rng_));
    else
      sampler_.skip(motion_);
  }
}

void ScenarioBuilder::wait(double seconds) { run_for(seconds, nullptr); }

void ScenarioBuilder::reposition(const Mat3& world_from_case, double seconds) {
  motion_.move_to(world_from_case, seconds);
  run_for(seconds + 0.5, nullptr);  // arrive, then let it settle
}

void ScenarioBuilder::face(Face f, double placement_sd_deg, double seconds) {
  Mat3 target = face_up_attitude(f, rng_.uniform(0, 360));
  if (placement_sd_deg > 0) {
    const double a = rng_.uniform(0, 2 * kPi);
    const Vec3 horizontal(std::cos(a), std::sin(a), 0);
    target = Eigen::AngleAxisd(rng_.normal(placement_sd_deg) * kRadPerDeg, horizontal).toRotationMatrix() * target;
  }
  reposition(target);
  StepCapture& step = begin_step(std::string(calibration::face_name(f)));
  run_for(seconds, &step);
}

void ScenarioBuilder::pose(const Mat3& world_from_case, double seconds, const std::string& step) {
  reposition(world_from_case);
  StepCapture& cap = begin_step(step);
  run_for(seconds, &cap);
}

void ScenarioBuilder::random_pose(double seconds, const std::string& step) { pose(rng_.rotation(), seconds, step); }

void ScenarioBuilder::stationary(double seconds) {
  StepCapture& cap = begin_step("stationary");
  run_for(seconds, &cap);
}

void ScenarioBuilder::turn(int axis, double turn_s, double tilt_sd_deg, double closure_sd_deg, double margin_s,
                           double angle_deg) {
  Vec3 a = Vec3::Zero();
  a[axis] = 1.0;
  if (tilt_sd_deg > 0) {
    Vec3 perp = a.cross(rng_.unit_vector());
    if (perp.norm() > 1e-9) a = Eigen::AngleAxisd(rng_.normal(tilt_sd_deg) * kRadPerDeg, perp.normalized()) * a;
  }
  const double angle = angle_deg + (closure_sd_deg > 0 ? rng_.normal(closure_sd_deg) : 0.0);
  const char* names[] = {"rotate-x", "rotate-y", "rotate-z"};
  StepCapture& cap = begin_step(names[axis]);
  run_for(margin_s, &cap);
  motion_.turn(a, angle, turn_s);
  run_for(turn_s + margin_s, &cap);
}

void ScenarioBuilder::tumble(double seconds, const std::string& step, double rate_dps) {
  StepCapture& cap = begin_step(step);
  motion_.tumble(seconds, rng_.next(), rate_dps);
  run_for(seconds, &cap);
}

void ScenarioBuilder::sway(double seconds, double max_tilt_deg, const std::string& step, double yaw_rate_dps) {
  StepCapture& cap = begin_step(step);
  motion_.sway(seconds, rng_.next(), max_tilt_deg, yaw_rate_dps);
  run_for(seconds, &cap);
}

void ScenarioBuilder::turns_between_poses(int turns, double static_s, double turn_s, const std::string& step) {
  StepCapture& cap = begin_step(step);
  run_for(static_s, &cap);
  for (int i = 0; i < turns; ++i) {
    const Vec3 axis = rng_.unit_vector();
    const double angle = rng_.uniform(90, 180) * (rng_.uniform() < 0.5 ? -1 : 1);
    motion_.turn(axis, angle, turn_s);
    run_for(turn_s + static_s, &cap);
  }
}

calibration::DeviceInfo device_info_for(const ImuModel& model, sensors::Hardware hw, double rate_hz,
                                        std::string id) {
  calibration::DeviceInfo info;
  info.id = std::move(id);
  info.hardware = hw;
  info.firmware = hw == sensors::Hardware::Shimmer3 ? "LogAndStream 0.16.0" : "BtStream 1.2.0";
  info.rate_hz = rate_hz;
  for (SensorKind s : sensors::kAllSensorKinds) {
    const auto& sensor = model.sensor(s);
    if (!sensor) continue;
    switch (s) {
      case SensorKind::LnAccel: info.chips.ln_accel = sensor->chip; break;
      case SensorKind::WrAccel: info.chips.wr_accel = sensor->chip; break;
      case SensorKind::Gyro: info.chips.gyro = sensor->chip; break;
      case SensorKind::Mag: info.chips.mag = sensor->chip; break;
    }
    info.range_code[static_cast<std::size_t>(s)] = sensor->range_code;
  }
  return info;
}

}  // namespace shimmercal::sim
