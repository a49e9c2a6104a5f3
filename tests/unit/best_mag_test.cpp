// Best-estimate magnetometer: seeded Monte-Carlo acceptance on the Shimmer3 setup of
// calibration.md §7.1 (670/670/600 LSB/Ga, 2 LSB noise, |B| = 0.49 Ga, dip 67 deg), poor
// coverage recognised, uncertainty checked against Monte-Carlo.
#include <gtest/gtest.h>

#include <cstdio>

#include "core/calibration/best.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/scenario.hpp"
#include "tests/unit/monte_carlo.hpp"

namespace shimmercal::calibration {
namespace {

using sim::ImuModel;
using sim::ScenarioBuilder;
using testing::median;
using testing::percentile;

enum class Rotation { FullSphere, Tilt45, Yaw20 };

struct MagTrial {
  Result<Solution> solution = make_error("notRun", "");
  CalibrationParameters truth;
  sim::VectorErrors errors;
  sim::ErrorStats heading;
};

MagTrial mag_trial(uint64_t seed, Rotation rotation, int poses) {
  ImuModel model = sim::make_shimmer3_model(seed);
  EXPECT_TRUE(model.set_range(SensorKind::Mag, 3).ok());  // ±2.5 Ga: 670/670/600 LSB/Ga
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag,
                    seed * 13 + 5);
  switch (rotation) {
    case Rotation::FullSphere: b.tumble(30.0); break;
    case Rotation::Tilt45: b.sway(30.0, 45.0); break;
    case Rotation::Yaw20: b.sway(30.0, 20.0); break;
  }
  for (int i = 0; i < poses; ++i) b.random_pose(3.0);
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);  // isolates the magnetometer (calibration.md §7.3)
  ctx.accel_sensor = SensorKind::LnAccel;
  MagTrial t;
  t.truth = *model.truth(SensorKind::Mag);
  t.solution = solve_best(b.run(), ctx);
  if (t.solution) {
    sim::Rng rng(seed + 77);
    const auto& env = model.environment();
    t.errors = sim::vector_errors(t.solution->parameters, t.truth, env.field_gauss, 600, rng, true);
    t.heading = sim::heading_errors(t.solution->parameters, t.truth, env, 600, rng);
  }
  return t;
}

bool has_warning(const Solution& s, const std::string& code) {
  return std::any_of(s.warnings.begin(), s.warnings.end(), [&code](const Warning& w) { return w.code == code; });
}

struct MagMonteCarlo {
  double norm_rms = 0, norm_p95max = 0, heading_rms = 0, heading_p95max = 0;
  double predicted_norm = 0, predicted_heading = 0;
  Vec3 offset_mc_sd, offset_predicted_sd;
  Vec3 gain_mc_sd, gain_predicted_sd;
  int refused = 0;
};

MagMonteCarlo full_sphere_monte_carlo() {
  constexpr int kTrials = 100;
  MagMonteCarlo mc;
  std::vector<double> nr, nm, hr, hm, pn, ph;
  std::array<std::vector<double>, 3> oe, os, ge, gs;
  for (int i = 0; i < kTrials; ++i) {
    const auto t = mag_trial(4000 + uint64_t(i), Rotation::FullSphere, 24);
    if (!t.solution) {
      ++mc.refused;
      continue;
    }
    const Solution& s = *t.solution;
    nr.push_back(t.errors.norm_pct.rms);
    nm.push_back(t.errors.norm_pct.max);
    hr.push_back(t.heading.rms);
    hm.push_back(t.heading.max);
    pn.push_back(s.figure("predicted_norm_error_rms_pct")->value);
    ph.push_back(s.figure("predicted_heading_error_rms_deg")->value);
    // Local units: the gains are counts per local field (0.49 Ga).
    for (int k = 0; k < 3; ++k) {
      oe[k].push_back(s.parameters.offset[k] - t.truth.offset[k]);
      os[k].push_back(s.uncertainty->offset_sd[k]);
      ge[k].push_back(s.parameters.sensitivity[k] / (t.truth.sensitivity[k] * 0.49) - 1.0);
      gs[k].push_back(s.uncertainty->sensitivity_sd[k] / s.parameters.sensitivity[k]);
    }
  }
  mc.norm_rms = median(nr);
  mc.norm_p95max = percentile(nm, 95);
  mc.heading_rms = median(hr);
  mc.heading_p95max = percentile(hm, 95);
  mc.predicted_norm = median(pn);
  mc.predicted_heading = median(ph);
  for (int k = 0; k < 3; ++k) {
    mc.offset_mc_sd[k] = testing::sample_sd(oe[k]);
    mc.offset_predicted_sd[k] = median(os[k]);
    mc.gain_mc_sd[k] = testing::sample_sd(ge[k]);
    mc.gain_predicted_sd[k] = median(gs[k]);
  }
  return mc;
}

const MagMonteCarlo& full_sphere() {
  static const MagMonteCarlo mc = full_sphere_monte_carlo();
  return mc;
}

TEST(BestMag, FullSphereTumbleWith24PosesBeatsTheTargets) {
  const auto& s = full_sphere();
  std::printf("[best mag] full-sphere tumble 30 s, 2 LSB, 24 poses, 100 trials: |m| error RMS %.4f %% (p95 max "
              "%.4f %%), heading RMS %.4f deg (p95 max %.4f deg); predicted |m| %.4f %%, heading %.4f deg\n",
              s.norm_rms, s.norm_p95max, s.heading_rms, s.heading_p95max, s.predicted_norm, s.predicted_heading);
  EXPECT_EQ(s.refused, 0);
  EXPECT_LE(s.norm_rms, 0.1);
  EXPECT_LE(s.norm_p95max, 0.3);
  EXPECT_LE(s.heading_rms, 0.2);
  EXPECT_LE(s.heading_p95max, 0.7);
}

TEST(BestMag, PredictedStandardDeviationsMatchMonteCarlo) {
  const auto& s = full_sphere();
  for (int k = 0; k < 3; ++k) {
    std::printf("[best mag] axis %c: offset SD predicted %.3f LSB, Monte-Carlo %.3f LSB; gain SD predicted %.4f %%, "
                "Monte-Carlo %.4f %%\n",
                "xyz"[k], s.offset_predicted_sd[k], s.offset_mc_sd[k], 100 * s.gain_predicted_sd[k],
                100 * s.gain_mc_sd[k]);
    EXPECT_LT(s.offset_predicted_sd[k] / s.offset_mc_sd[k], 1.5);
    EXPECT_GT(s.offset_predicted_sd[k] / s.offset_mc_sd[k], 1 / 1.5);
    EXPECT_LT(s.gain_predicted_sd[k] / s.gain_mc_sd[k], 1.5);
    EXPECT_GT(s.gain_predicted_sd[k] / s.gain_mc_sd[k], 1 / 1.5);
  }
  EXPECT_LT(s.predicted_norm / s.norm_rms, 2.0);
  EXPECT_GT(s.predicted_norm / s.norm_rms, 0.67);
  EXPECT_LT(s.predicted_heading / s.heading_rms, 2.0);
  EXPECT_GT(s.predicted_heading / s.heading_rms, 0.67);
}

TEST(BestMag, TiltLimitedRotationIsNeverConfident) {
  int refused = 0, warned = 0;
  std::vector<double> err, pred;
  for (int i = 0; i < 20; ++i) {
    const auto t = mag_trial(6000 + uint64_t(i), Rotation::Tilt45, 0);
    if (!t.solution) {
      EXPECT_EQ(t.solution.error().code, "poorCoverage");
      EXPECT_NE(t.solution.error().message.find("% of the sphere"), std::string::npos);
      ++refused;
      continue;
    }
    const Solution& s = *t.solution;
    EXPECT_TRUE(has_warning(s, "poorCoverage"));
    EXPECT_LT(s.figure("model_parameters")->value, 9.0);
    EXPECT_GT(s.figure("predicted_norm_error_rms_pct")->value, 1.0);  // and says it is poor
    err.push_back(t.errors.norm_pct.rms);
    pred.push_back(s.figure("predicted_norm_error_rms_pct")->value);
    ++warned;
  }
  std::printf("[best mag] tilt <= 45 deg, 20 trials: %d refused, %d with a poorCoverage warning (|m| error RMS "
              "%.2f %%, predicted %.2f %%)\n",
              refused, warned, median(err), median(pred));
  EXPECT_EQ(refused + warned, 20);
}

TEST(BestMag, YawOnlyRotationIsRefused) {
  for (int i = 0; i < 20; ++i) {
    const auto t = mag_trial(7000 + uint64_t(i), Rotation::Yaw20, 0);
    ASSERT_FALSE(t.solution.ok()) << "trial " << i;
    EXPECT_EQ(t.solution.error().code, "poorCoverage");
    EXPECT_NE(t.solution.error().hint.find("upside down"), std::string::npos);
  }
}

TEST(BestMag, ResidualAloneIsNoQualityFlag) {
  // calibration.md §4: a yaw-only ring fits with a smaller residual than a good sphere.
  auto residual = [](Rotation r) {
    ImuModel model = sim::make_shimmer3_model(11);
    EXPECT_TRUE(model.set_range(SensorKind::Mag, 3).ok());
    ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 12);
    if (r == Rotation::FullSphere) b.tumble(30.0);
    else b.sway(30.0, 20.0);
    std::vector<Vec3> pts;
    for (const auto& raw : b.run().steps[0].of(SensorKind::Mag).raw) pts.push_back(to_vec3(raw));
    auto alg = fit_ellipsoid_algebraic(pts);
    EXPECT_TRUE(alg.ok());
    auto fit = refine_ellipsoid(pts, *alg, EllipsoidModel::Full);
    EXPECT_TRUE(fit.ok());
    return fit ? fit->rms_residual : 0.0;
  };
  const double good = residual(Rotation::FullSphere), yaw = residual(Rotation::Yaw20);
  std::printf("[best mag] ellipsoid RMS residual: full sphere %.3f %%, yaw-only %.3f %%\n", 100 * good, 100 * yaw);
  EXPECT_LT(yaw, good);
}

TEST(BestMag, RelatedAccelerometerFacesGiveTheDipAlignment) {
  ImuModel model = sim::make_shimmer3_model(21);
  ASSERT_TRUE(model.set_range(SensorKind::Mag, 3).ok());
  const auto info = sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2);
  ScenarioBuilder acc(model, info, SensorKind::LnAccel, 1);
  for (Face f : kAllFaces) acc.face(f, 1.0);
  for (int i = 0; i < 6; ++i) acc.random_pose();
  const CalibrationRun accel_run = acc.take_run();
  ScenarioBuilder mag(model, info, SensorKind::Mag, 2);
  mag.tumble(30.0);
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  ctx.related_runs = {&accel_run};
  auto sol = solve_best(mag.run(), ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_EQ(sol->figure("alignment_pose_count")->value, 12.0);
  EXPECT_NEAR(sol->figure("dip_deg")->value, 67.0, 0.2);
  sim::Rng rng(4);
  const auto h = sim::heading_errors(sol->parameters, *model.truth(SensorKind::Mag), model.environment(), 600, rng);
  EXPECT_LT(h.rms, 0.3);
  // Without the context's accelerometer, the accelerometer run is solved for it.
  BestContext only_runs;
  only_runs.related_runs = {&accel_run};
  auto sol2 = solve_best(mag.run(), only_runs);
  ASSERT_TRUE(sol2.ok()) << sol2.error().message;
  EXPECT_FALSE(has_warning(*sol2, "accelUncalibrated"));
  EXPECT_EQ(sol2->figure("alignment_pose_count")->value, 12.0);
}

TEST(BestMag, WithoutStaticPosesTheDatasheetAlignmentIsKeptAndSaid) {
  const auto t = mag_trial(31, Rotation::FullSphere, 0);
  ASSERT_TRUE(t.solution.ok()) << t.solution.error().message;
  EXPECT_TRUE(has_warning(*t.solution, "noDipAlignment"));
  EXPECT_LT(t.errors.norm_pct.rms, 0.1);  // the intrinsic fit does not need the poses
  EXPECT_GT(t.solution->figure("predicted_heading_error_rms_deg")->value, 1.0);
  std::printf("[best mag] no poses: heading RMS %.2f deg, predicted %.2f deg\n", t.heading.rms,
              t.solution->figure("predicted_heading_error_rms_deg")->value);
}

TEST(BestMag, KnownFieldGivesGauss) {
  ImuModel model = sim::make_shimmer3_model(41);
  ASSERT_TRUE(model.set_range(SensorKind::Mag, 3).ok());
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 3);
  b.tumble(30.0);
  for (int i = 0; i < 12; ++i) b.random_pose();
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  ctx.field_gauss = 0.49;
  auto sol = solve_best(b.run(), ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_EQ(sol->output_unit, "Ga");
  sim::Rng rng(5);
  const auto e = sim::vector_errors(sol->parameters, *model.truth(SensorKind::Mag), 0.49, 500, rng, false);
  EXPECT_LT(e.norm_pct.rms, 0.1);
}

TEST(BestMag, DisturbancesAreFoundAndReported) {
  ImuModel model = sim::make_shimmer3_model(51);
  ASSERT_TRUE(model.set_range(SensorKind::Mag, 3).ok());
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 6);
  b.tumble(30.0);
  for (int i = 0; i < 12; ++i) b.random_pose();
  CalibrationRun run = b.take_run();
  auto& tumble = run.steps[0].of(SensorKind::Mag).raw;
  // A magnet passes by: 5 % of the rotation reads 30 % strong; two readings overflow.
  for (std::size_t i = 200; i < 280; ++i)
    for (auto& v : tumble[i]) v = int32_t(std::lround(v * 1.3));
  tumble[500] = {-4096, 12, 40};
  tumble[501] = {-4096, -4096, -4096};
  // The field drifts during one static pose (a motor starts nearby).
  auto& pose = run.steps[3].of(SensorKind::Mag).raw;
  for (std::size_t i = 0; i < pose.size(); ++i) pose[i][0] += int32_t(i / 8);
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  auto sol = solve_best(run, ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(has_warning(*sol, "fieldOutliers"));
  EXPECT_TRUE(has_warning(*sol, "magOverflow"));
  EXPECT_TRUE(has_warning(*sol, "fieldChanging"));
  EXPECT_EQ(sol->figure("alignment_pose_count")->value, 11.0);
  sim::Rng rng(6);
  const auto e = sim::vector_errors(sol->parameters, *model.truth(SensorKind::Mag), 0.49, 500, rng, true);
  EXPECT_LT(e.norm_pct.rms, 0.1);
}

TEST(BestMag, Shimmer2rMagnetometer) {
  ImuModel model = sim::make_shimmer2r_model(61);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer2r, 51.2), SensorKind::Mag, 7);
  b.tumble(30.0);
  for (int i = 0; i < 12; ++i) b.random_pose();
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  auto sol = solve_best(b.run(), ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  sim::Rng rng(8);
  const auto h = sim::heading_errors(sol->parameters, *model.truth(SensorKind::Mag), model.environment(), 500, rng);
  EXPECT_LT(h.rms, 0.3);
}

TEST(BestMag, AGoodFieldFitWithoutAlignmentWarnsAboutHeadingOnly) {
  // Full-sphere tumble, no static poses: |m| is fine, the rotation to the case is the datasheet's.
  const auto t = mag_trial(91, Rotation::FullSphere, 0);
  ASSERT_TRUE(t.solution.ok()) << t.solution.error().message;
  const Solution& s = *t.solution;
  EXPECT_LT(s.figure("predicted_norm_error_rms_pct")->value, 0.5);
  EXPECT_GT(s.figure("predicted_heading_error_rms_deg")->value, 1.0);
  EXPECT_FALSE(has_warning(s, "poorAccuracy"));
  EXPECT_TRUE(has_warning(s, "poorHeading"));
  EXPECT_TRUE(has_warning(s, "noDipAlignment"));
  const auto w = std::find_if(s.warnings.begin(), s.warnings.end(), [](const Warning& x) { return x.code == "poorHeading"; });
  EXPECT_NE(w->message.find("rotation to the case"), std::string::npos) << w->message;
}

}  // namespace
}  // namespace shimmercal::calibration
