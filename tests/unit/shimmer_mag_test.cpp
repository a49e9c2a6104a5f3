// The Shimmer magnetometer solver (min/max sphere, alignment from the accelerometer)
// against synthetic tumbles with known truth: ~2 % norm RMS on a full tumble
// (calibration.md §7.2), the board alignment rule of the manual, overflow handling and
// every refusal with its code.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "core/calibration/errors.hpp"
#include "core/calibration/shimmer.hpp"
#include "core/calibration/solver.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/procedures.hpp"

namespace shimmercal::calibration {
namespace {

TEST(ExploredSpans, ComparesTheAxesInFieldUnits) {
  const MinMaxSphere ring{Vec3(-400, -400, -40), Vec3(400, 400, 40)};  // a turn about z
  auto e = explored_spans(ring, nullptr);
  EXPECT_EQ(e.weakest, 2);
  EXPECT_EQ(e.largest, 0);
  EXPECT_NEAR(e.ratio(), 0.1, 1e-12);
  const Vec3 gains(1100, 1100, 110);  // a z gain ten times smaller: evenly explored after all
  e = explored_spans(ring, &gains);
  EXPECT_NEAR(e.ratio(), 1.0, 1e-12);
  EXPECT_EQ(explored_spans(MinMaxSphere{}, nullptr).ratio(), 0.0);
}

using sensors::Chip;
using sensors::Hardware;

struct MagRun {
  CalibrationRun run;
  sim::ImuModel model;
};

MagRun tumble(uint64_t seed, bool new_imu = false) {
  auto b = sim::shimmer_procedure(sim::make_shimmer3_model(seed, new_imu), Hardware::Shimmer3, SensorKind::Mag,
                                  seed + 31);
  return {b.take_run(), b.model()};
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

Mat3 datasheet_alignment(SensorKind s, Chip c) { return sensors::find_sensor_chip(s, c)->ranges.front().defaults.alignment; }

TEST(MinMaxSphere, CentreAndHalfRangePerAxis) {
  const std::vector<Raw3> raw = {{100, 5, -7}, {-40, 25, 3}, {30, -15, 13}, {10, 9, 0}};
  const auto s = min_max_sphere(raw);
  EXPECT_EQ(s.offset(), Vec3(30, 5, 3));
  EXPECT_EQ(s.half_range(), Vec3(70, 20, 10));
}

TEST(MagAlignment, BoardTransferFollowsTheManual) {
  // Shimmer3: the magnetometer shares the wide-range accelerometer's die.
  for (Chip c : {Chip::LSM303DLHC, Chip::LSM303AHTR}) {
    const Mat3 p = alignment_transfer(datasheet_alignment(SensorKind::Mag, c), datasheet_alignment(SensorKind::WrAccel, c));
    EXPECT_LT((p - Mat3::Identity()).norm(), 1e-12) << sensors::chip_name(c);
  }
  // Shimmer2r, manual Fig. 7-9: Ra = diag(-1,-1,1) goes with Rm = diag(1,1,-1).
  const Mat3 p = alignment_transfer(datasheet_alignment(SensorKind::Mag, Chip::HMC5883L),
                                    datasheet_alignment(SensorKind::LnAccel, Chip::MMA7361));
  EXPECT_LT((p + Mat3::Identity()).norm(), 1e-12);
  const Mat3 ra = Vec3(-1, -1, 1).asDiagonal();
  const Mat3 rm = Vec3(1, 1, -1).asDiagonal();
  EXPECT_LT((transferred_alignment(p, ra) - rm).norm(), 1e-12);
  // A calibrated (slightly skewed) reference keeps unit rows.
  Mat3 skew = ra;
  skew(0, 1) = 0.02;
  skew.row(0).normalize();
  const Mat3 t = transferred_alignment(p, skew);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(t.row(i).norm(), 1.0, 1e-12);
}

TEST(ShimmerMag, FullTumbleGivesAboutTwoPercentNormError) {
  // calibration.md §7.2: min/max on a 30 s full-sphere hand rotation, 2 LSB noise: median
  // norm RMS 1.87 %, heading RMS 3.6 deg with the accelerometer alignment copied.
  std::vector<double> norm, heading;
  for (uint64_t trial = 0; trial < 40; ++trial) {
    const auto [run, model] = tumble(300 + trial);
    SolveContext ctx;
    ctx.alignment_reference = *model.truth(SensorKind::WrAccel);
    auto sol = solve(run, Method::Shimmer, ctx);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    const auto truth = *model.truth(SensorKind::Mag);
    sim::Rng rng(trial);
    norm.push_back(sim::vector_errors(sol->parameters, truth, 0.49, 300, rng, true).norm_pct.rms);
    heading.push_back(sim::heading_errors(sol->parameters, truth, model.environment(), 300, rng).rms);
  }
  RecordProperty("median_norm_rms_pct", std::to_string(median(norm)));
  RecordProperty("median_heading_rms_deg", std::to_string(median(heading)));
  EXPECT_GT(median(norm), 1.0);
  EXPECT_LT(median(norm), 3.0);
  EXPECT_GT(median(heading), 1.5);
  EXPECT_LT(median(heading), 6.0);
}

TEST(ShimmerMag, ParametersInLocalUnitsAndQualityFigures) {
  const auto [run, model] = tumble(3);
  auto sol = solve(run, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_EQ(sol->output_unit, "local");
  const auto truth = *model.truth(SensorKind::Mag);
  // Offset close to the true hard iron (a few counts: the extremes are noisy and missed).
  EXPECT_LT((sol->parameters.offset - truth.offset).cwiseAbs().maxCoeff(), 25.0);
  // Sensitivity = counts per local unit = about |B| times counts per gauss.
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sol->parameters.sensitivity[i] / (truth.sensitivity[i] * 0.49), 1.0, 0.08);
  EXPECT_NEAR(sol->figure("local_unit_gauss")->value, 0.49, 0.03);
  const double rms = sol->figure("norm_error_rms_pct")->value;
  const double sse = sol->figure("accuracy_sse")->value;
  const double n = sol->figure("samples_used")->value;
  EXPECT_EQ(n, double(run.latest("rotate-xyz")->of(SensorKind::Mag).size()));
  EXPECT_NEAR(sse, n * (rms / 100) * (rms / 100), 1e-9 * sse);  // same residuals, two summaries
  EXPECT_GT(rms, 0.3);
  EXPECT_LT(rms, 5.0);
  EXPECT_GE(sol->figure("norm_error_max_pct")->value, rms);
}

TEST(ShimmerMag, AlignmentFromTheReferenceAccelerometer) {
  const auto [run, model] = tumble(4);
  SolveContext ctx;
  CalibrationParameters wr = *model.truth(SensorKind::WrAccel);
  ctx.alignment_reference = wr;
  auto sol = solve(run, Method::Shimmer, ctx);
  ASSERT_TRUE(sol.ok());
  EXPECT_LT((sol->parameters.alignment - wr.alignment).norm(), 1e-12);  // Shimmer3: Rm = Ra(wrAccel)
  for (const auto& w : sol->warnings) EXPECT_NE(w.code, codes::kAlignmentFromDatasheet);

  auto plain = solve(run, Method::Shimmer);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->parameters.alignment, datasheet_alignment(SensorKind::Mag, Chip::LSM303DLHC));
  ASSERT_EQ(plain->warnings.size(), 1u);
  EXPECT_EQ(plain->warnings[0].code, codes::kAlignmentFromDatasheet);
  EXPECT_EQ(plain->parameters.offset, sol->parameters.offset);  // alignment only
}

TEST(ShimmerMag, Shimmer2rUsesTheRotatedAccelerometerAlignment) {
  auto b = sim::shimmer_procedure(sim::make_shimmer2r_model(5), Hardware::Shimmer2r, SensorKind::Mag, 5);
  SolveContext ctx;
  ctx.alignment_reference = *b.model().truth(SensorKind::LnAccel);
  auto sol = solve(b.run(), Method::Shimmer, ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_LT((sol->parameters.alignment + ctx.alignment_reference->alignment).norm(), 1e-12);  // Rm = -Ra
  EXPECT_EQ(alignment_reference_sensor(Hardware::Shimmer2r), SensorKind::LnAccel);
  EXPECT_EQ(alignment_reference_sensor(Hardware::Shimmer3), SensorKind::WrAccel);
}

TEST(ShimmerMag, NewImuChips) {
  const auto [run, model] = tumble(6, true);
  ASSERT_EQ(run.device.chips.mag, Chip::LSM303AHTR);
  auto sol = solve(run, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  sim::Rng rng(6);
  EXPECT_LT(sim::vector_errors(sol->parameters, *model.truth(SensorKind::Mag), 0.49, 300, rng, true).norm_pct.rms, 5.0);
}

TEST(ShimmerMag, OverflowSamplesAreLeftOutAndReported) {
  const auto [run, model] = tumble(7);
  auto clean = solve(run, Method::Shimmer);
  ASSERT_TRUE(clean.ok());
  CalibrationRun spoiled = run;
  auto& raw = spoiled.steps.back().of(SensorKind::Mag).raw;
  for (std::size_t i = 100; i < raw.size(); i += 97) raw[i][i % 3] = -4096;  // manual §7.6
  auto sol = solve(spoiled, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  const auto it = std::find_if(sol->warnings.begin(), sol->warnings.end(),
                               [](const Warning& w) { return w.code == codes::kMagOverflow; });
  ASSERT_NE(it, sol->warnings.end());
  EXPECT_NE(it->hint.find("increase the magnetometer range"), std::string::npos);
  const double overflowed = sol->figure("samples_overflowed")->value;
  EXPECT_EQ(overflowed, double((raw.size() - 100 + 96) / 97));
  EXPECT_EQ(sol->figure("samples_used")->value, double(raw.size()) - overflowed);
  // -4096 never reaches the extremes: the result stays within a few counts of the clean one.
  EXPECT_LT((sol->parameters.offset - clean->parameters.offset).cwiseAbs().maxCoeff(), 10.0);
}

TEST(ShimmerMag, RefusesRotationAboutOneAxis) {
  auto b = sim::shimmer_procedure(sim::make_shimmer3_model(8), Hardware::Shimmer3, SensorKind::Gyro, 8);
  b.turn(2, 8.0, 0, 0, 1.0, 720.0);  // two turns on a table: z never points sideways
  CalibrationRun run = b.take_run();
  run.sensor = SensorKind::Mag;
  run.steps.back().step = "rotate-xyz";
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kInsufficientRotation);
  EXPECT_NE(r.error().message.find("z axis"), std::string::npos) << r.error().message;
}

TEST(ShimmerMag, RefusesMissingOrTooShortRotation) {
  auto [run, model] = tumble(9);
  CalibrationRun none = run;
  none.steps.clear();
  auto r = solve(none, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kMissingStep);

  auto& series = run.steps.back().of(SensorKind::Mag);
  series.raw.resize(30);
  series.t_s.resize(30);
  r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kInsufficientData);
}

TEST(ShimmerMag, NonFiniteReferenceAlignmentNeverLeavesANaN) {
  const auto [run, model] = tumble(11);
  SolveContext ctx;
  ctx.alignment_reference = *model.truth(SensorKind::WrAccel);
  ctx.alignment_reference->alignment(1, 2) = std::numeric_limits<double>::quiet_NaN();
  auto r = solve(run, Method::Shimmer, ctx);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kNonFinite);
}

TEST(ShimmerMag, RefusesOtherSensors) {
  auto [run, model] = tumble(10);
  run.sensor = SensorKind::Gyro;
  auto r = solve_shimmer_mag(run);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnsupportedSensor);
}

TEST(MagnitudeErrors, SumOfSquaresAndRms) {
  CalibrationParameters p;  // identity: calibrated = raw
  auto cal = Calibrator::create(p);
  ASSERT_TRUE(cal.ok());
  const std::vector<Raw3> raw = {{2, 0, 0}, {0, 0, 2}, {0, 3, 4}};
  const auto e = magnitude_errors(*cal, raw, 2.0);
  EXPECT_DOUBLE_EQ(e.sum_squared, 9.0);                        // 0 + 0 + (5 - 2)^2
  EXPECT_DOUBLE_EQ(e.rms_pct, std::sqrt(1.5 * 1.5 / 3) * 100);  // relative errors 0, 0, 1.5
  EXPECT_DOUBLE_EQ(e.max_pct, 150.0);
}

}  // namespace
}  // namespace shimmercal::calibration
