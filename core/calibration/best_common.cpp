#include "core/calibration/best_common.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/best_accel.hpp"

namespace shimmercal::calibration::best {

RangeStats stats_of(const SensorSeries& s, std::size_t begin, std::size_t end) {
  RangeStats r;
  end = std::min(end, s.size());
  if (end <= begin) return r;
  r.n = end - begin;
  r.t_begin_s = s.t_s[begin];
  r.t_end_s = s.t_s[end - 1];
  for (std::size_t i = begin; i < end; ++i) r.mean += to_vec3(s.raw[i]);
  r.mean /= double(r.n);
  if (r.n > 1) {
    for (std::size_t i = begin; i < end; ++i) r.variance += (to_vec3(s.raw[i]) - r.mean).cwiseAbs2();
    r.variance /= double(r.n - 1);
  }
  return r;
}

bool is_static_step(const std::string& step) {
  return parse_face(step).has_value() || step == "pose" || step == "stationary";
}

SegmentationConfig segmentation_config() { return SegmentationConfig{}; }

std::optional<NoiseLevels> static_step_noise(const CalibrationRun& run, SensorKind accel) {
  std::vector<Vec3> acc, gyr;
  for (const auto& step : run.steps) {
    if (!is_static_step(step.step)) continue;
    const auto& a = step.of(accel);
    if (a.size() < 10) continue;
    const auto& g = step.of(SensorKind::Gyro);
    const NoiseLevels n = noise_of(a, g.size() == a.size() ? &g : nullptr, 0, a.size());
    acc.push_back(n.accel);
    if (n.gyro) gyr.push_back(*n.gyro);
  }
  if (acc.empty()) return std::nullopt;
  auto median = [](std::vector<Vec3> v) {
    Vec3 m;
    for (int k = 0; k < 3; ++k) {
      std::vector<double> c;
      for (const auto& x : v) c.push_back(x[k]);
      std::nth_element(c.begin(), c.begin() + long(c.size() / 2), c.end());
      m[k] = c[c.size() / 2];
    }
    return m;
  };
  NoiseLevels n;
  n.accel = median(acc);
  if (gyr.size() == acc.size()) n.gyro = median(gyr);
  return n;
}

namespace {

// Noise learnt from the quietest stretch of a capture that never stops is motion, not noise:
// accept it only when it is plausible for a sensor at rest.
constexpr double kMaxAccelNoise_mps2 = 0.1;
constexpr double kMaxGyroNoise_dps = 0.5;

bool plausible_rest_noise(const DeviceInfo& device, SensorKind accel, const NoiseLevels& n) {
  auto ok = [&device](SensorKind s, const Vec3& var, double max_sd) {
    const auto p = datasheet(device, s);
    if (!p) return true;
    for (int i = 0; i < 3; ++i)
      if (std::sqrt(var[i]) / std::abs(p->sensitivity[i]) > max_sd) return false;
    return true;
  };
  return ok(accel, n.accel, kMaxAccelNoise_mps2) && (!n.gyro || ok(SensorKind::Gyro, *n.gyro, kMaxGyroNoise_dps));
}

}  // namespace

std::vector<StillPose> still_poses(const CalibrationRun& run, SensorKind accel, const std::optional<NoiseLevels>& noise,
                                   std::vector<Warning>& warnings) {
  std::vector<StillPose> out;
  const SegmentationConfig cfg = segmentation_config();
  int pose_index = 0;
  for (const auto& step : run.steps) {
    const auto face = parse_face(step.step);
    if (face && run.latest(step.step) != &step) continue;  // a re-done face replaces the earlier one
    const auto& a = step.of(accel);
    if (a.size() < 2) continue;
    const auto& g = step.of(SensorKind::Gyro);
    const SensorSeries* gyro = g.size() == a.size() ? &g : nullptr;
    std::optional<NoiseLevels> step_noise = noise;
    if (step_noise && !gyro) step_noise->gyro.reset();
    const std::string label = face ? step.step
                              : step.step == "pose" ? fmt::format("pose {}", ++pose_index)
                                                    : step.step;
    if (is_static_step(step.step)) {
      // Whole capture, unless its variance says the device moved.
      bool moved = false;
      if (step_noise) {
        const NoiseLevels v = noise_of(a, gyro, 0, a.size());
        auto ratio = [&cfg](const Vec3& var, const Vec3& ref) {
          const double floor = cfg.detector.noise_floor_counts2;
          return var.sum() / (ref.cwiseMax(Vec3::Constant(floor))).sum();
        };
        moved = ratio(v.accel, step_noise->accel) > cfg.detector.moving_factor ||
                (v.gyro && step_noise->gyro && ratio(*v.gyro, *step_noise->gyro) > cfg.detector.moving_factor);
      }
      if (!moved) {
        out.push_back({&step, StillInterval{0, a.size(), a.t_s.front(), a.t_s.back()}, face, label});
        continue;
      }
      const auto ivs = segment_still_intervals(a, gyro, cfg, step_noise);
      const auto longest = std::max_element(ivs.begin(), ivs.end(), [](const auto& x, const auto& y) {
        return x.size() < y.size();
      });
      if (longest == ivs.end()) {
        warnings.push_back(warning("deviceMoved", fmt::format("the device moved during step {}; it was not used", label),
                                   fmt::format("redo {} and hold the device still until the step ends", label)));
        continue;
      }
      warnings.push_back(warning("deviceMoved",
                                 fmt::format("the device moved during step {}; its still {:.1f} s were used", label,
                                             longest->duration_s()),
                                 fmt::format("redo {} and hold the device still until the step ends", label)));
      out.push_back({&step, *longest, face, label});
      continue;
    }
    if (!step_noise) {
      step_noise = quietest_noise(a, gyro, cfg.detector.learn_s);
      if (!step_noise || !plausible_rest_noise(run.device, accel, *step_noise)) continue;  // never still
    }
    for (const auto& iv : segment_still_intervals(a, gyro, cfg, step_noise))
      out.push_back({&step, iv, std::nullopt, fmt::format("{} at {:.1f} s", step.step, iv.t_begin_s)});
  }
  return out;
}

std::optional<CalibrationParameters> datasheet(const DeviceInfo& device, SensorKind sensor) {
  const auto chip = device.chips.of(sensor);
  if (!chip) return std::nullopt;
  const sensors::SensorChip* table = sensors::find_sensor_chip(sensor, *chip);
  if (!table) return std::nullopt;
  const uint8_t code = device.range_of(sensor).value_or(table->default_code);
  return sensors::default_parameters(sensor, *chip, code);
}

std::optional<AccelReference> accel_reference(const CalibrationRun& run, const BestContext& ctx,
                                              std::vector<Warning>& warnings) {
  auto streams = [&run](SensorKind s) {
    std::size_t n = 0;
    for (const auto& st : run.steps) n += st.of(s).size();
    return n > 0;
  };
  if (ctx.accel && streams(ctx.accel_sensor) && validate(*ctx.accel))
    return AccelReference{ctx.accel_sensor, *ctx.accel, "context"};
  // An accelerometer run of the same device, solved here.
  // An accelerometer run of the same device, solved here: for its own accelerometer, or for
  // the other one when only that streams in this run (a face run records both).
  for (const CalibrationRun* rel : ctx.related_runs) {
    if (!rel || (rel->sensor != SensorKind::LnAccel && rel->sensor != SensorKind::WrAccel)) continue;
    const SensorKind other = rel->sensor == SensorKind::LnAccel ? SensorKind::WrAccel : SensorKind::LnAccel;
    for (SensorKind s : {rel->sensor, other}) {
      if (!streams(s)) continue;
      CalibrationRun acc = *rel;
      acc.sensor = s;
      BestContext sub;
      sub.gravity_mps2 = ctx.gravity_mps2;
      auto sol = solve_best_accel(acc, sub);
      if (sol) return AccelReference{s, sol->parameters, "related run"};
    }
  }
  // The run's own still poses, when there are enough to fit the intrinsics (the axes then
  // stay the datasheet's, which only rotates the reference frame).
  if (run.sensor != SensorKind::LnAccel && run.sensor != SensorKind::WrAccel) {
    for (SensorKind s : {SensorKind::LnAccel, SensorKind::WrAccel}) {
      if (!streams(s)) continue;
      CalibrationRun self = run;
      self.sensor = s;
      BestContext sub;
      sub.gravity_mps2 = ctx.gravity_mps2;
      auto sol = solve_best_accel(self, sub);
      if (!sol || sol->figure("model_parameters")->value < 9) continue;
      warnings.push_back(warning(
          "accelUncalibrated",
          fmt::format("gravity directions come from the {} fitted to this run's {:.0f} still poses; its axes are "
                      "the datasheet's (typically within 1-2 deg of the case)",
                      sensors::sensor_display_name(s), sol->figure("pose_count")->value),
          "calibrate the accelerometer with its six faces first and solve again, so the axes match the case"));
      return AccelReference{s, sol->parameters, "this run"};
    }
  }
  for (SensorKind s : {SensorKind::LnAccel, SensorKind::WrAccel}) {
    if (!streams(s)) continue;
    auto p = datasheet(run.device, s);
    if (!p) continue;
    warnings.push_back(warning(
        "accelUncalibrated",
        fmt::format("gravity directions come from the {} with its datasheet calibration",
                    sensors::sensor_display_name(s)),
        "calibrate the accelerometer first and solve again: its gain and axis errors (about 2 % and 1 deg) "
        "then no longer limit this calibration"));
    return AccelReference{s, *p, "datasheet"};
  }
  return std::nullopt;
}

Warning warning(std::string code, std::string message, std::string hint) {
  return Warning{std::move(code), std::move(message), std::move(hint)};
}

Mat3 orthogonal_factor(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

Mat3 weighted_kabsch(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const std::vector<double>& w,
                     double det_sign) {
  Mat3 h = Mat3::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) h += w[i] * a[i] * b[i].transpose();
  Eigen::JacobiSVD<Mat3> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 u = svd.matrixU(), v = svd.matrixV();
  Mat3 d = Mat3::Identity();
  const double s = (v * u.transpose()).determinant();
  d(2, 2) = (s * det_sign) < 0 ? -1.0 : 1.0;
  return v * d * u.transpose();
}

Mat3 skew(const Vec3& v) {
  Mat3 s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

double chi_square_bound(double dof, double z) {
  const double h = 2.0 / (9.0 * dof);
  return dof * std::pow(1.0 - h + z * std::sqrt(h), 3);
}

}  // namespace shimmercal::calibration::best
