// The Shimmer accelerometer solver (Ferraris six-face closed form) against synthetic runs
// with known truth: exact with perfect faces, degrading as calibration.md §7.2 predicts
// with placement error, and refusing every degenerate run with its code.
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

using sensors::Hardware;

CalibrationParameters skewed_parameters() {
  CalibrationParameters p;
  p.offset = Vec3(2047, 2010, 2100);
  p.sensitivity = Vec3(83.5, 82.1, 84.0);
  p.alignment << 0.02, -1, 0.01, -1, 0.015, -0.01, 0.01, 0.03, -1;
  for (int i = 0; i < 3; ++i) p.alignment.row(i).normalize();
  return p;
}

std::array<Vec3, 6> exact_face_means(const CalibrationParameters& p, double g) {
  std::array<Vec3, 6> m;
  for (std::size_t i = 0; i < 6; ++i) m[i] = p.gain_matrix() * (face_up_vector(kAllFaces[i]) * g) + p.offset;
  return m;
}

struct AccelRun {
  CalibrationRun run;
  CalibrationParameters truth;
};

AccelRun six_faces(uint64_t seed, double placement_sd_deg, SensorKind sensor = SensorKind::LnAccel) {
  sim::ProcedureOptions o;
  o.placement_sd_deg = placement_sd_deg;
  auto b = sim::shimmer_procedure(sim::make_shimmer3_model(seed), Hardware::Shimmer3, sensor, seed + 1000, o);
  return {b.take_run(), *b.model().truth(sensor)};
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(Ferraris, ClosedFormIsExactOnNoiseFreeFaces) {
  const auto truth = skewed_parameters();
  auto p = ferraris_from_face_means(exact_face_means(truth, 9.81), 9.81);
  ASSERT_TRUE(p.ok()) << p.error().message;
  EXPECT_LT((p->offset - truth.offset).norm(), 1e-9);
  EXPECT_LT((p->sensitivity - truth.sensitivity).norm(), 1e-9);
  EXPECT_LT((p->alignment - truth.alignment).norm(), 1e-12);
}

TEST(Ferraris, RefusesNonFiniteAndDegenerateMeans) {
  auto means = exact_face_means(skewed_parameters(), 9.81);
  auto nan_means = means;
  nan_means[3].y() = std::numeric_limits<double>::quiet_NaN();
  auto r = ferraris_from_face_means(nan_means, 9.81);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kNonFinite);

  auto flat = means;  // the z faces repeat the x faces: no third direction
  flat[4] = means[0];
  flat[5] = means[1];
  r = ferraris_from_face_means(flat, 9.81);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kSingularMatrix);

  r = ferraris_from_face_means(means, 0.0);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kInvalidParameters);
}

TEST(Ferraris, GainSeparationByRowNorms) {
  Mat3 g;
  g << 0, -83, 0, -82, 1, 0, 0, 0, -84;
  auto p = parameters_from_gain(g, Vec3(1, 2, 3));
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR(p->sensitivity.x(), 83.0, 1e-12);
  EXPECT_NEAR(p->sensitivity.y(), std::hypot(82.0, 1.0), 1e-12);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(p->alignment.row(i).norm(), 1.0, 1e-12);
  EXPECT_LT((p->gain_matrix() - g).norm(), 1e-9);

  g.row(1).setZero();
  auto bad = parameters_from_gain(g, Vec3::Zero());
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, codes::kSingularMatrix);
}

TEST(ShimmerAccel, PerfectPlacementRecoversTheTruthToTheNoiseFloor) {
  for (SensorKind sensor : {SensorKind::LnAccel, SensorKind::WrAccel}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      const auto [run, truth] = six_faces(seed, 0.0, sensor);
      auto sol = solve(run, Method::Shimmer);
      ASSERT_TRUE(sol.ok()) << sol.error().message;
      EXPECT_TRUE(sol->warnings.empty());
      sim::Rng rng(seed);
      const auto e = sim::vector_errors(sol->parameters, truth, 9.81, 1000, rng);
      EXPECT_LE(e.norm_pct.rms, 0.03) << sensors::sensor_api_name(sensor) << " seed " << seed;
      EXPECT_LE(e.norm_pct.max, 0.08) << sensors::sensor_api_name(sensor) << " seed " << seed;
      EXPECT_LE(e.direction_deg.rms, 0.05);
      // The run's own faces agree: every face within the noise floor.
      EXPECT_LT(sol->figure("norm_error_max_pct")->value, 0.03);
    }
  }
}

// calibration.md draws each face's placement error as a rotation vector with 1 sigma per
// component, a tilt of sqrt(2) sigma RMS; ScenarioBuilder::face's sd is the RMS tilt itself.
constexpr double kStudyTiltPerDeg = 1.41421356237;

TEST(ShimmerAccel, OneDegreePlacementDegradesAsPredicted) {
  // calibration.md §7.2: Ferraris with 1 deg face placement error gives a median norm RMS
  // of 0.95 % g and a direction RMS of 0.94 deg (perfect faces: 0.008 % g). First order in
  // the tilt: about 0.95 % g per degree.
  std::vector<double> norm_rms, dir_rms;
  for (uint64_t trial = 0; trial < 120; ++trial) {
    const auto [run, truth] = six_faces(100 + trial, 1.0 * kStudyTiltPerDeg);
    auto sol = solve(run, Method::Shimmer);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    sim::Rng rng(trial);
    const auto e = sim::vector_errors(sol->parameters, truth, 9.81, 300, rng);
    norm_rms.push_back(e.norm_pct.rms);
    dir_rms.push_back(e.direction_deg.rms);
  }
  RecordProperty("median_norm_rms_pct", std::to_string(median(norm_rms)));
  RecordProperty("median_direction_rms_deg", std::to_string(median(dir_rms)));
  EXPECT_GT(median(norm_rms), 0.8);
  EXPECT_LT(median(norm_rms), 1.1);
  EXPECT_GT(median(dir_rms), 0.8);
  EXPECT_LT(median(dir_rms), 1.1);
}

TEST(ShimmerAccel, FacesInAnyOrderAndRedoneFacesReplaceOldOnes) {
  const auto [clean, truth] = six_faces(7, 0.0);
  auto reference = solve(clean, Method::Shimmer);
  ASSERT_TRUE(reference.ok());

  CalibrationRun shuffled = clean;
  std::reverse(shuffled.steps.begin(), shuffled.steps.end());
  // A first, wrong attempt at x+ (captured with z- up), done before the good one.
  StepCapture wrong = *clean.latest("z-");
  wrong.step = "x+";
  shuffled.steps.insert(shuffled.steps.begin(), wrong);
  auto sol = solve(shuffled, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_EQ(sol->parameters, reference->parameters);

  // Re-done after the good one, the wrong capture wins and is refused.
  shuffled.steps.push_back(wrong);
  auto refused = solve(shuffled, Method::Shimmer);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().code, codes::kDuplicateFace);
}

TEST(ShimmerAccel, QualityFiguresPerFace) {
  const auto [run, truth] = six_faces(11, 1.0);
  auto sol = solve(run, Method::Shimmer);
  ASSERT_TRUE(sol.ok());
  EXPECT_EQ(sol->output_unit, "m/s^2");
  for (Face f : kAllFaces) {
    const auto* q = sol->figure("face_" + std::string(face_name(f)) + "_norm_error_pct");
    ASSERT_NE(q, nullptr) << face_name(f);
    EXPECT_EQ(q->unit, "%");
  }
  ASSERT_NE(sol->figure("norm_error_rms_pct"), nullptr);
  ASSERT_NE(sol->figure("sensitivity_vs_datasheet_pct"), nullptr);
  // With placement error the faces no longer agree: the per-face figure shows it.
  EXPECT_GT(sol->figure("norm_error_max_pct")->value, 0.05);
  EXPECT_LT(sol->figure("sensitivity_vs_datasheet_pct")->value, 10.0);
}

TEST(ShimmerAccel, RefusesMissingFace) {
  auto [run, truth] = six_faces(3, 0.0);
  std::erase_if(run.steps, [](const StepCapture& s) { return s.step == "z-" || s.step == "y+"; });
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kMissingFace);
  EXPECT_NE(r.error().message.find("y+ and z-"), std::string::npos) << r.error().message;
}

TEST(ShimmerAccel, RefusesDuplicateFace) {
  auto [run, truth] = six_faces(4, 0.0);
  StepCapture dup = *run.latest("x+");
  dup.step = "y+";
  run.steps.push_back(dup);
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kDuplicateFace);
  EXPECT_NE(r.error().message.find("x+ and y+"), std::string::npos) << r.error().message;
}

TEST(ShimmerAccel, RefusesWrongFaceAxis) {
  auto [run, truth] = six_faces(5, 0.0);
  // x+ and x- swapped: no two faces coincide, but both have the other side up.
  StepCapture xp = *run.latest("x+"), xm = *run.latest("x-");
  xp.step = "x-";
  xm.step = "x+";
  run.steps.push_back(xp);
  run.steps.push_back(xm);
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kWrongFaceAxis);
  EXPECT_NE(r.error().message.find("x+ capture has x- up"), std::string::npos) << r.error().message;
}

TEST(ShimmerAccel, RefusesSaturatedFace) {
  auto [run, truth] = six_faces(6, 0.0);
  for (auto& s : run.steps)
    if (s.step == "y-") s.of(SensorKind::LnAccel).raw[10][2] = 4095;  // 12-bit ADC full scale
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kSaturated);
  EXPECT_NE(r.error().message.find("y-"), std::string::npos);
}

TEST(ShimmerAccel, RefusesTooFewSamples) {
  auto [run, truth] = six_faces(8, 0.0);
  for (auto& s : run.steps)
    if (s.step == "z+") {
      auto& series = s.of(SensorKind::LnAccel);
      series.raw.resize(4);
      series.t_s.resize(4);
    }
  auto r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kInsufficientData);
}

TEST(ShimmerAccel, RefusesSensorsItDoesNotCalibrate) {
  auto [run, truth] = six_faces(9, 0.0);
  run.sensor = SensorKind::Gyro;
  auto r = solve_shimmer_accel(run);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnsupportedSensor);

  // A Shimmer2r has no wide-range accelerometer.
  run.sensor = SensorKind::WrAccel;
  run.device.hardware = Hardware::Shimmer2r;
  r = solve(run, Method::Shimmer);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnsupportedSensor);
}

TEST(ShimmerAccel, UnknownChipSolvesWithAWarning) {
  auto [run, truth] = six_faces(10, 0.0);
  run.device.chips = {};
  auto sol = solve(run, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  ASSERT_EQ(sol->warnings.size(), 1u);
  EXPECT_EQ(sol->warnings[0].code, codes::kDatasheetUnknown);
  EXPECT_EQ(sol->figure("sensitivity_vs_datasheet_pct"), nullptr);
}

TEST(ShimmerAccel, UsesTheContextGravity) {
  const auto truth = skewed_parameters();
  const auto means = exact_face_means(truth, 9.80665);
  auto p = ferraris_from_face_means(means, 9.80665);
  ASSERT_TRUE(p.ok());
  EXPECT_LT((p->sensitivity - truth.sensitivity).norm(), 1e-9);
  auto off = ferraris_from_face_means(means, 9.81);
  ASSERT_TRUE(off.ok());
  EXPECT_NEAR(off->sensitivity.x() / truth.sensitivity.x(), 9.80665 / 9.81, 1e-12);
}

TEST(MethodDispatch, BestGoesToTheBestEstimateSolver) {
  const auto [run, truth] = six_faces(12, 0.0);
  auto r = solve(run, Method::Best);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->method, Method::Best);
  EXPECT_EQ(r->sensor, run.sensor);
}

}  // namespace
}  // namespace shimmercal::calibration
