// Shimmer-compatible accelerometer solver: the six face means through the Ferraris closed
// form, with the checks the application lacked (missing, duplicate and wrong faces,
// saturation) and per-face quality.
#include <cmath>
#include <fmt/format.h>
#include <string>
#include <vector>

#include "core/calibration/captures.hpp"
#include "core/calibration/errors.hpp"
#include "core/calibration/quality.hpp"
#include "core/calibration/shimmer.hpp"
#include "core/calibration/solver.hpp"

namespace shimmercal::calibration {
namespace {

// Two faces closer than this fraction of the largest face-to-face distance (about 20 deg
// apart on the gravity sphere) are taken to be the same orientation.
constexpr double kDuplicateFaceFraction = 0.35;

std::string join_names(const std::vector<std::string_view>& names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i) out += (i + 1 == names.size()) ? " and " : ", ";
    out += names[i];
  }
  return out;
}

// Datasheet-free: the six means lie on an ellipsoid about the offset, so two distinct
// faces are at least ~sqrt(2) radii apart and a repeated orientation is far closer.
Result<void> check_duplicate_faces(const std::array<Vec3, 6>& means) {
  double largest = 0;
  for (std::size_t i = 0; i < 6; ++i)
    for (std::size_t j = i + 1; j < 6; ++j) largest = std::max(largest, (means[i] - means[j]).norm());
  for (std::size_t i = 0; i < 6; ++i)
    for (std::size_t j = i + 1; j < 6; ++j) {
      const double d = (means[i] - means[j]).norm();
      if (d < kDuplicateFaceFraction * largest)
        return make_error(codes::kDuplicateFace,
                          fmt::format("faces {} and {} were captured in the same orientation (their means are "
                                      "{:.1f} counts apart, opposite faces {:.1f})",
                                      face_name(kAllFaces[i]), face_name(kAllFaces[j]), d, largest),
                          fmt::format("turn the device so the named axis points up, then repeat face {} or {}",
                                      face_name(kAllFaces[i]), face_name(kAllFaces[j])));
    }
  return {};
}

Result<void> check_face_axes(const std::array<Vec3, 6>& means, const Calibrator& datasheet) {
  for (std::size_t i = 0; i < 6; ++i) {
    const Face f = kAllFaces[i];
    const Vec3 c = datasheet.apply(means[i]);
    const double err = angle_between_deg(c, face_up_vector(f));
    if (err <= kFaceAxisToleranceDeg) continue;
    const Face seen = closest_face(c);
    return make_error(codes::kWrongFaceAxis,
                      fmt::format("the {} capture has {} up, not {} (gravity is {:.0f} deg from the {} axis)",
                                  face_name(f), face_name(seen), face_name(f), err, face_name(f)),
                      fmt::format("place the device with {} pointing up and repeat face {}", face_name(f), face_name(f)));
  }
  return {};
}

}  // namespace

Result<Solution> solve_shimmer_accel(const CalibrationRun& run, const SolveContext& ctx) {
  const SensorKind sensor = run.sensor;
  if (sensor != SensorKind::LnAccel && sensor != SensorKind::WrAccel)
    return make_error(codes::kUnsupportedSensor,
                      fmt::format("the six-face solver calibrates accelerometers, not the {}", sensors::sensor_display_name(sensor)));
  Solution sol;
  sol.sensor = sensor;
  sol.method = Method::Shimmer;
  sol.output_unit = "m/s^2";
  const auto ds = datasheet_for(run.device, sensor);
  if (!ds) sol.warnings.push_back(datasheet_unknown_warning(run.device, sensor));

  std::array<const StepCapture*, 6> caps{};
  std::vector<std::string_view> missing;
  for (std::size_t i = 0; i < 6; ++i) {
    caps[i] = run.latest(face_name(kAllFaces[i]));
    if (!caps[i]) missing.push_back(face_name(kAllFaces[i]));
  }
  if (!missing.empty())
    return make_error(codes::kMissingFace,
                      fmt::format("face{} {} {} not captured", missing.size() > 1 ? "s" : "", join_names(missing),
                                  missing.size() > 1 ? "were" : "was"),
                      "capture all six faces (x+ means +x points up); the order does not matter");

  std::array<Vec3, 6> means;
  for (std::size_t i = 0; i < 6; ++i) {
    auto m = still_mean(caps[i]->of(sensor), face_name(kAllFaces[i]), sensor, ds ? &ds->limits : nullptr);
    if (!m) return m.error();
    means[i] = *m;
  }
  if (auto r = check_duplicate_faces(means); !r) return r.error();
  if (ds) {
    auto datasheet = Calibrator::create(ds->defaults());
    if (datasheet.ok())
      if (auto r = check_face_axes(means, *datasheet); !r) return r.error();
  }

  const double g = ctx.gravity_mps2;
  auto params = ferraris_from_face_means(means, g);
  if (!params) return params.error();
  auto cal = Calibrator::create(*params);
  if (!cal) return cal.error();
  sol.parameters = *params;

  double sum_sq = 0, worst = 0, worst_dir = 0;
  for (std::size_t i = 0; i < 6; ++i) {
    const Face f = kAllFaces[i];
    const Vec3 c = cal->apply(means[i]);
    const double err = (c.norm() - g) / g * 100.0;
    sum_sq += err * err;
    worst = std::max(worst, std::abs(err));
    worst_dir = std::max(worst_dir, angle_between_deg(c, face_up_vector(f)));
    sol.add_figure(fmt::format("face_{}_norm_error_pct", face_name(f)), err, "%",
                   fmt::format("calibrated |g| error on face {}, in % of g", face_name(f)));
  }
  sol.add_figure("norm_error_rms_pct", std::sqrt(sum_sq / 6.0), "%", "calibrated |g| error, RMS over the six faces");
  sol.add_figure("norm_error_max_pct", worst, "%", "largest calibrated |g| error of a face");
  sol.add_figure("face_direction_error_max_deg", worst_dir, "deg",
                 "largest angle between a face's calibrated gravity and its axis");
  sol.add_figure("alignment_nonorthogonality_deg", alignment_nonorthogonality_deg(params->alignment), "deg",
                 "largest deviation from 90 deg between two calibrated sensor axes");
  if (ds)
    sol.add_figure("sensitivity_vs_datasheet_pct",
                   max_relative_difference_pct(params->sensitivity, ds->defaults().sensitivity), "%",
                   fmt::format("largest difference of a sensitivity from the datasheet ({} {})",
                               sensors::chip_name(ds->chip), ds->range_label()));
  return sol;
}

}  // namespace shimmercal::calibration
