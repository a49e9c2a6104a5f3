// Shimmer-compatible gyroscope solver: the offset from the stationary step and K R from
// the three integrated full turns, with checks on each turn's axis, direction and angle.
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

constexpr std::string_view kTurnSteps[] = {"rotate-x", "rotate-y", "rotate-z"};
constexpr const char* kAxisNames = "xyz";

}  // namespace

Result<void> check_shimmer_turn(int axis, const Vec3& rotation_deg) {
  const std::string_view step = kTurnSteps[axis];
  const Vec3 e = Vec3::Unit(axis);
  const double off_axis = angle_between_deg(rotation_deg, e);
  if (off_axis > 180.0 - kMaxTurnAxisErrorDeg)
    return make_error(codes::kWrongTurnAxis,
                      fmt::format("{} was turned anticlockwise (the rotation points along -{})", step, kAxisNames[axis]),
                      fmt::format("turn clockwise looking along +{} (the +{} axis points into the clock face) and "
                                  "repeat {}",
                                  kAxisNames[axis], kAxisNames[axis], step));
  if (off_axis > kMaxTurnAxisErrorDeg) {
    int main = 0;
    rotation_deg.cwiseAbs().maxCoeff(&main);
    return make_error(codes::kWrongTurnAxis,
                      fmt::format("{} turned mostly about {} ({:.0f} deg away from {})", step, kAxisNames[main],
                                  off_axis, kAxisNames[axis]),
                      fmt::format("turn about the {} axis and repeat {}", kAxisNames[axis], step));
  }
  const double angle = rotation_deg.norm();
  if (angle < kMinShimmerTurnDeg)
    return make_error(codes::kInsufficientRotation,
                      fmt::format("{} turned only {:.0f} deg; a full turn of 360 deg is needed", step, angle),
                      fmt::format("turn one full turn about {} until the device is back where it started, then end "
                                  "the step",
                                  kAxisNames[axis]));
  if (angle > kMaxShimmerTurnDeg)
    return make_error(codes::kExcessiveRotation,
                      fmt::format("{} turned {:.0f} deg; exactly one full turn of 360 deg is needed", step, angle),
                      "turn once, and end the step when the device is back where it started");
  return {};
}

Result<Solution> solve_shimmer_gyro(const CalibrationRun& run, const SolveContext& /*ctx*/) {
  const SensorKind sensor = SensorKind::Gyro;
  if (run.sensor != sensor)
    return make_error(codes::kUnsupportedSensor,
                      fmt::format("the turn solver calibrates the gyroscope, not the {}",
                                  sensors::sensor_display_name(run.sensor)));
  Solution sol;
  sol.sensor = sensor;
  sol.method = Method::Shimmer;
  sol.output_unit = "deg/s";
  const auto ds = datasheet_for(run.device, sensor);
  if (!ds) sol.warnings.push_back(datasheet_unknown_warning(run.device, sensor));
  const sensors::SampleLimits* limits = ds ? &ds->limits : nullptr;

  const StepCapture* still = run.latest("stationary");
  if (!still)
    return make_error(codes::kMissingStep, "the gyroscope stationary step was not captured",
                      "place the device on a still surface and run the stationary step");
  std::vector<std::string_view> missing;
  std::array<const StepCapture*, 3> turns{};
  for (int a = 0; a < 3; ++a) {
    turns[static_cast<std::size_t>(a)] = run.latest(kTurnSteps[a]);
    if (!turns[static_cast<std::size_t>(a)]) missing.push_back(kTurnSteps[a]);
  }
  if (!missing.empty()) {
    std::string names;
    for (auto n : missing) names += (names.empty() ? "" : ", ") + std::string(n);
    return make_error(codes::kMissingTurn, fmt::format("turn{} {} not captured: {}", missing.size() > 1 ? "s" : "",
                                                       missing.size() > 1 ? "were" : "was", names),
                      "do one full clockwise turn about each of x, y and z (looking along the positive axis)");
  }

  const SensorSeries& still_series = still->of(sensor);
  auto offset = still_mean(still_series, "stationary", sensor, limits);
  if (!offset) return offset.error();

  Mat3 integrals;
  for (int a = 0; a < 3; ++a) {
    auto w = integrate_counts(turns[static_cast<std::size_t>(a)]->of(sensor), *offset, kTurnSteps[a], sensor, limits);
    if (!w) return w.error();
    integrals.col(a) = *w;
  }

  // Turn checks and figures with the datasheet gain: what the device measured before this
  // calibration (the new parameters reproduce 360 deg exactly, by construction).
  std::optional<Calibrator> datasheet;
  if (ds)
    if (auto c = Calibrator::create(ds->defaults()); c.ok()) datasheet = *c;
  if (datasheet) {
    for (int a = 0; a < 3; ++a)
      if (auto r = check_shimmer_turn(a, datasheet->inverse_gain() * integrals.col(a)); !r) return r.error();
  }

  auto params = gyro_from_integrals(*offset, integrals, shimmer_turns_deg());
  if (!params) return params.error();
  auto cal = Calibrator::create(*params);
  if (!cal) return cal.error();
  sol.parameters = *params;

  if (datasheet) {
    for (int a = 0; a < 3; ++a) {
      const Vec3 rot = datasheet->inverse_gain() * integrals.col(a);
      const double along = rot[a];
      const double across = Vec3(rot - along * Vec3::Unit(a)).norm();
      sol.add_figure(fmt::format("turn_{}_angle_deg", kAxisNames[a]), rot.norm(), "deg",
                     fmt::format("angle of {} measured with the datasheet parameters", kTurnSteps[a]));
      sol.add_figure(fmt::format("turn_{}_cross_axis_pct", kAxisNames[a]), across / std::abs(along) * 100.0, "%",
                     fmt::format("rotation of {} seen on the other two axes with the datasheet parameters, in % of "
                                 "the turn",
                                 kTurnSteps[a]));
    }
  }
  // Spread of the stationary samples in deg/s: large values mean the device was not still.
  Vec3 var = Vec3::Zero();
  for (const auto& r : still_series.raw) var += (to_vec3(r) - *offset).cwiseAbs2();
  const Vec3 sd_dps = (var / double(still_series.size())).cwiseSqrt().cwiseQuotient(params->sensitivity);
  sol.add_figure("stationary_noise_dps", sd_dps.maxCoeff(), "deg/s",
                 "standard deviation of the stationary samples (largest axis)");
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
