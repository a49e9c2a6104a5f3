// Shimmer-compatible magnetometer solver: offset and diagonal sensitivity from the extremes
// of the free rotation (manual Appendix IV), alignment taken from the accelerometer that
// shares the board (manual §7.6), and the application's accuracy figure.
#include <cmath>
#include <fmt/format.h>
#include <vector>

#include "core/calibration/captures.hpp"
#include "core/calibration/errors.hpp"
#include "core/calibration/shimmer.hpp"
#include "core/calibration/solver.hpp"

namespace shimmercal::calibration {
namespace {

constexpr std::string_view kRotationStep = "rotate-xyz";
// Fewest accepted samples for the extremes to mean anything (1 s at 51.2 Hz).
constexpr std::size_t kMinMagSamples = 50;

// The fixed board rotation from the reference accelerometer to the magnetometer: from the
// datasheet alignments when both chips are known, else the manual's rule per hardware.
std::optional<Mat3> board_transfer(const DeviceInfo& device, const std::optional<SensorDatasheet>& mag_ds) {
  const auto ref = alignment_reference_sensor(device.hardware);
  if (!ref) return std::nullopt;
  const auto ref_chip = device.chips.of(*ref);
  if (mag_ds && ref_chip)
    if (const auto* table = sensors::find_sensor_chip(*ref, *ref_chip); table && !table->ranges.empty())
      return alignment_transfer(mag_ds->defaults().alignment, table->ranges.front().defaults.alignment);
  if (device.hardware == sensors::Hardware::Shimmer3) return Mat3::Identity();
  return Mat3(-Mat3::Identity());  // Shimmer2/2r, manual Fig. 7-9
}

}  // namespace

Result<Solution> solve_shimmer_mag(const CalibrationRun& run, const SolveContext& ctx) {
  const SensorKind sensor = SensorKind::Mag;
  if (run.sensor != sensor)
    return make_error(codes::kUnsupportedSensor,
                      fmt::format("the sphere solver calibrates the magnetometer, not the {}",
                                  sensors::sensor_display_name(run.sensor)));
  Solution sol;
  sol.sensor = sensor;
  sol.method = Method::Shimmer;
  sol.output_unit = "local";
  const auto ds = datasheet_for(run.device, sensor);
  if (!ds) sol.warnings.push_back(datasheet_unknown_warning(run.device, sensor));

  const StepCapture* step = run.latest(kRotationStep);
  if (!step)
    return make_error(codes::kMissingStep, "the magnetometer rotation (rotate-xyz) was not captured",
                      "run rotate-xyz and turn the device through as many orientations as you can");
  const SensorSeries& series = step->of(sensor);

  // Overflowed or clipped samples carry no field value: leave them out and say so.
  std::vector<Raw3> accepted;
  accepted.reserve(series.size());
  std::size_t rejected = 0;
  for (const auto& r : series.raw) {
    const bool bad = ds && (ds->limits.saturated(r[0]) || ds->limits.saturated(r[1]) || ds->limits.saturated(r[2]));
    if (bad)
      ++rejected;
    else
      accepted.push_back(r);
  }
  if (rejected > 0)
    sol.warnings.push_back(
        {codes::kMagOverflow,
         fmt::format("{} of {} magnetometer samples overflowed and were left out; the extremes of the rotation "
                     "may be missing",
                     rejected, series.size()),
         ds ? fmt::format("increase the magnetometer range (now {}) and repeat the rotation", ds->range_label())
            : std::string("increase the magnetometer range and repeat the rotation")});
  if (accepted.size() < kMinMagSamples)
    return make_error(codes::kInsufficientData,
                      fmt::format("the rotation has {} usable magnetometer samples; at least {} are needed",
                                  accepted.size(), kMinMagSamples),
                      rejected > 0 ? "increase the magnetometer range and repeat the rotation"
                                   : "rotate the device for longer (about 30 s) before ending the step");

  const MinMaxSphere sphere = min_max_sphere(accepted);
  const Vec3 half = sphere.half_range();
  const Vec3 ds_sensitivity = ds ? ds->defaults().sensitivity : Vec3::Ones();
  const ExploredSpans spans = explored_spans(sphere, ds ? &ds_sensitivity : nullptr);
  if (spans.ratio() < kMinSpanRatio)
    return make_error(codes::kInsufficientRotation,
                      fmt::format("the rotation explored the {} axis only {:.0f} % as far as the {} axis",
                                  "xyz"[spans.weakest], spans.ratio() * 100.0, "xyz"[spans.largest]),
                      "tumble the device through every orientation: each face pointing up and down, turning "
                      "about every axis");

  CalibrationParameters p;
  p.offset = sphere.offset();
  p.sensitivity = half;
  const auto transfer = board_transfer(run.device, ds);
  if (ctx.alignment_reference && transfer) {
    p.alignment = transferred_alignment(*transfer, ctx.alignment_reference->alignment);
  } else {
    p.alignment = ds ? ds->defaults().alignment : Mat3::Identity();
    const auto ref = alignment_reference_sensor(run.device.hardware);
    sol.warnings.push_back(
        {codes::kAlignmentFromDatasheet,
         ref ? fmt::format("no calibrated {} alignment was given, so the magnetometer uses its datasheet alignment",
                           sensors::sensor_api_name(*ref))
             : std::string("this hardware has no reference accelerometer, so the magnetometer uses its datasheet "
                           "alignment"),
         ref ? fmt::format("calibrate the {} first; its alignment is then copied (shimmercal solve --with)",
                           sensors::sensor_display_name(*ref))
             : std::string()});
  }
  auto cal = Calibrator::create(p);
  if (!cal) return cal.error();
  sol.parameters = p;

  const MagnitudeErrors err = magnitude_errors(*cal, accepted, 1.0);
  sol.add_figure("norm_error_rms_pct", err.rms_pct, "%",
                 "calibrated |m| error during the rotation, RMS, in % of the local field");
  sol.add_figure("norm_error_max_pct", err.max_pct, "%", "largest calibrated |m| error during the rotation");
  sol.add_figure("accuracy_sse", err.sum_squared, "",
                 "the application's accuracy: sum of squared |m| errors over the rotation (local units)");
  sol.add_figure("samples_used", double(err.samples), "", "magnetometer samples of the rotation used");
  if (rejected > 0) sol.add_figure("samples_overflowed", double(rejected), "", "samples left out (overflow)");
  if (ds)
    sol.add_figure("local_unit_gauss", half.cwiseQuotient(ds->defaults().sensitivity).mean(), "Ga",
                   "the local field unit in gauss, with the datasheet sensitivities");
  return sol;
}

}  // namespace shimmercal::calibration
