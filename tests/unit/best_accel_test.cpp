// Best-estimate accelerometer: seeded Monte-Carlo acceptance on the Shimmer3 setup of
// calibration.md §7.1, uncertainty against Monte-Carlo, the six-face fallback, refusals.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/calibration/best.hpp"
#include "core/calibration/solver.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/scenario.hpp"
#include "tests/unit/monte_carlo.hpp"

namespace shimmercal::calibration {
namespace {

using sim::ImuModel;
using sim::ScenarioBuilder;
using testing::median;
using testing::percentile;
using testing::sample_sd;

constexpr int kTrials = 100;

ScenarioBuilder builder(const ImuModel& model, SensorKind sensor, uint64_t seed) {
  return ScenarioBuilder(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), sensor, seed);
}

struct AccelTrial {
  Result<Solution> solution = make_error("notRun", "");
  CalibrationParameters truth;
  sim::VectorErrors errors;
};

AccelTrial accel_trial(uint64_t seed, double placement_sd_deg, int extra_poses,
                       SensorKind sensor = SensorKind::LnAccel) {
  ImuModel model = sim::make_shimmer3_model(seed);
  ScenarioBuilder b = builder(model, sensor, seed * 7 + 1);
  for (Face f : kAllFaces) b.face(f, placement_sd_deg);
  for (int i = 0; i < extra_poses; ++i) b.random_pose();
  AccelTrial t;
  t.truth = *model.truth(sensor);
  t.solution = solve_best(b.run());
  if (t.solution) {
    sim::Rng rng(seed + 99);
    t.errors = sim::vector_errors(t.solution->parameters, t.truth, kStandardGravity, 1000, rng);
  }
  return t;
}

struct MonteCarlo {
  double norm_rms = 0, norm_p95max = 0, dir_rms = 0, dir_p95max = 0;
  Vec3 offset_mc_sd, offset_predicted_sd;  // counts
  Vec3 gain_mc_sd, gain_predicted_sd;      // relative
  double predicted_norm_rms = 0;
  int refused = 0;
};

MonteCarlo accel_monte_carlo(double placement_sd_deg, int extra_poses, uint64_t seed0) {
  std::vector<double> nr, nm, dr, dm, pn;
  std::array<std::vector<double>, 3> off_err, off_sd, gain_err, gain_sd;
  MonteCarlo mc;
  for (int i = 0; i < kTrials; ++i) {
    const auto t = accel_trial(seed0 + uint64_t(i), placement_sd_deg, extra_poses);
    if (!t.solution) {
      ++mc.refused;
      continue;
    }
    const Solution& s = *t.solution;
    nr.push_back(t.errors.norm_pct.rms);
    nm.push_back(t.errors.norm_pct.max);
    dr.push_back(t.errors.direction_deg.rms);
    dm.push_back(t.errors.direction_deg.max);
    pn.push_back(s.figure("predicted_norm_error_rms_pct")->value);
    for (int k = 0; k < 3; ++k) {
      off_err[k].push_back(s.parameters.offset[k] - t.truth.offset[k]);
      off_sd[k].push_back(s.uncertainty->offset_sd[k]);
      gain_err[k].push_back(s.parameters.sensitivity[k] / t.truth.sensitivity[k] - 1.0);
      gain_sd[k].push_back(s.uncertainty->sensitivity_sd[k] / s.parameters.sensitivity[k]);
    }
  }
  mc.norm_rms = median(nr);
  mc.norm_p95max = percentile(nm, 95);
  mc.dir_rms = median(dr);
  mc.dir_p95max = percentile(dm, 95);
  mc.predicted_norm_rms = median(pn);
  for (int k = 0; k < 3; ++k) {
    mc.offset_mc_sd[k] = sample_sd(off_err[k]);
    mc.offset_predicted_sd[k] = median(off_sd[k]);
    mc.gain_mc_sd[k] = sample_sd(gain_err[k]);
    mc.gain_predicted_sd[k] = median(gain_sd[k]);
  }
  return mc;
}

const MonteCarlo& one_degree() {
  static const MonteCarlo mc = accel_monte_carlo(1.0, 18, 1000);
  return mc;
}

TEST(BestAccel, OneDegreePlacementWith18ExtraPosesBeatsTheTargets) {
  const auto& s = one_degree();
  std::printf("[best accel] 1 deg placement, 6 faces + 18 poses, %d trials: |g| error RMS %.4f %% (p95 max %.4f %%), "
              "direction RMS %.3f deg (p95 max %.3f deg); predicted |g| RMS %.4f %%\n",
              kTrials, s.norm_rms, s.norm_p95max, s.dir_rms, s.dir_p95max, s.predicted_norm_rms);
  EXPECT_EQ(s.refused, 0);
  EXPECT_LE(s.norm_rms, 0.02);
  EXPECT_LE(s.norm_p95max, 0.05);
  EXPECT_LE(s.dir_rms, 0.7);
}

TEST(BestAccel, QuarterDegreePlacementGivesDirectionWithin0p3Deg) {
  const auto s = accel_monte_carlo(0.25, 18, 2000);
  std::printf("[best accel] 0.25 deg placement, 24 poses, %d trials: |g| error RMS %.4f %% (p95 max %.4f %%), "
              "direction RMS %.3f deg (p95 max %.3f deg)\n",
              kTrials, s.norm_rms, s.norm_p95max, s.dir_rms, s.dir_p95max);
  EXPECT_EQ(s.refused, 0);
  EXPECT_LE(s.norm_rms, 0.02);
  EXPECT_LE(s.norm_p95max, 0.05);
  EXPECT_LE(s.dir_rms, 0.3);
}

TEST(BestAccel, PredictedStandardDeviationsMatchMonteCarlo) {
  const auto& s = one_degree();
  for (int k = 0; k < 3; ++k) {
    std::printf("[best accel] axis %c: offset SD predicted %.4f LSB, Monte-Carlo %.4f LSB; gain SD predicted "
                "%.5f %%, Monte-Carlo %.5f %%\n",
                "xyz"[k], s.offset_predicted_sd[k], s.offset_mc_sd[k], 100 * s.gain_predicted_sd[k],
                100 * s.gain_mc_sd[k]);
    EXPECT_LT(s.offset_predicted_sd[k] / s.offset_mc_sd[k], 1.5);
    EXPECT_GT(s.offset_predicted_sd[k] / s.offset_mc_sd[k], 1 / 1.5);
    EXPECT_LT(s.gain_predicted_sd[k] / s.gain_mc_sd[k], 1.5);
    EXPECT_GT(s.gain_predicted_sd[k] / s.gain_mc_sd[k], 1 / 1.5);
  }
  // The predicted |g| error is an expectation; the median realised one sits a little below.
  EXPECT_LT(s.predicted_norm_rms / s.norm_rms, 2.0);
  EXPECT_GT(s.predicted_norm_rms / s.norm_rms, 0.67);
}

TEST(BestAccel, SixFacesOnlyFallBackGracefullyAndBeatTheShimmerMethod) {
  // Anchors: the Shimmer closed form on the same faces, calibration.md §7.2 (0.24 % at
  // 0.25 deg placement, 0.95 % at 1 deg).
  for (const auto& [placement, anchor] : {std::pair{0.25, 0.24}, std::pair{1.0, 0.95}}) {
    std::vector<double> err, pred;
    for (int i = 0; i < 40; ++i) {
      const auto t = accel_trial(3000 + uint64_t(i), placement, 0);
      ASSERT_TRUE(t.solution.ok()) << t.solution.error().message;
      const Solution& s = *t.solution;
      EXPECT_EQ(s.figure("model_parameters")->value, 12.0);
      EXPECT_TRUE(
          std::any_of(s.warnings.begin(), s.warnings.end(), [](const Warning& w) { return w.code == "fewPoses"; }));
      EXPECT_TRUE(s.parameters.alignment.allFinite() && s.uncertainty->sensitivity_sd.allFinite());
      err.push_back(t.errors.norm_pct.rms);
      pred.push_back(s.figure("predicted_norm_error_rms_pct")->value);
    }
    std::printf("[best accel] 6 faces only, %.2f deg placement, 40 trials: |g| error RMS %.3f %% (Shimmer anchor "
                "%.2f %%), predicted %.3f %%\n",
                placement, median(err), anchor, median(pred));
    EXPECT_LT(median(err), anchor);
    EXPECT_LT(median(pred) / median(err), 2.0);
    EXPECT_GT(median(pred) / median(err), 0.5);
  }
}

// Every accelerometer of both hardware generations, for the six-exact-face comparisons.
struct AccelCase {
  const char* name;
  sensors::Hardware hardware;
  SensorKind sensor;
};
constexpr AccelCase kEveryAccelerometer[] = {{"Shimmer3 lnAccel", sensors::Hardware::Shimmer3, SensorKind::LnAccel},
                                             {"Shimmer3 wrAccel", sensors::Hardware::Shimmer3, SensorKind::WrAccel},
                                             {"Shimmer2r lnAccel", sensors::Hardware::Shimmer2r, SensorKind::LnAccel}};

ImuModel model_of(const AccelCase& c, uint64_t seed) {
  return c.hardware == sensors::Hardware::Shimmer3 ? sim::make_shimmer3_model(seed) : sim::make_shimmer2r_model(seed);
}

// Faces placed exactly and nothing else: the least-squares estimate given the known faces is the
// Ferraris solution, so the best method must do at least as well as the Shimmer method, on
// every accelerometer of both hardware generations.
TEST(BestAccel, PerfectlyPlacedSixFacesAreAtLeastAsGoodAsTheShimmerMethod) {
  constexpr int kCleanTrials = 20;
  for (const AccelCase& c : kEveryAccelerometer) {
    std::vector<double> best, shimmer;
    for (int i = 0; i < kCleanTrials; ++i) {
      const uint64_t seed = 7000 + uint64_t(i);
      ImuModel model = model_of(c, seed);
      ScenarioBuilder b(model, sim::device_info_for(model, c.hardware, 51.2), c.sensor, seed * 3 + 1);
      for (Face f : kAllFaces) b.face(f, 0.0);
      const auto truth = *model.truth(c.sensor);
      const auto sb = solve(b.run(), Method::Best);
      const auto ss = solve(b.run(), Method::Shimmer);
      ASSERT_TRUE(sb.ok()) << c.name << ": " << sb.error().message;
      ASSERT_TRUE(ss.ok()) << c.name << ": " << ss.error().message;
      EXPECT_EQ(sb->figure("model_parameters")->value, 12.0);
      sim::Rng r1(seed), r2(seed);
      best.push_back(sim::vector_errors(sb->parameters, truth, kStandardGravity, 500, r1).norm_pct.rms);
      shimmer.push_back(sim::vector_errors(ss->parameters, truth, kStandardGravity, 500, r2).norm_pct.rms);
      EXPECT_LE(best.back(), 1.05 * shimmer.back() + 0.002) << c.name << ", trial " << i;
    }
    std::printf("[best accel] %s, 6 faces placed exactly, %d trials: |g| error RMS best %.4f %%, Shimmer %.4f %%\n",
                c.name, kCleanTrials, median(best), median(shimmer));
    EXPECT_LE(median(best), median(shimmer) * 1.02 + 0.001) << c.name;
  }
}

// The end-to-end outlier (docs/calibration.md, "Six exact faces"): six faces placed exactly and
// captured as the procedures capture them (2 s windows at 51.2 Hz) with the emulator's noise
// model, many seeds. Both methods average the same six means, and with the same noise on every
// face the fit with the faces known is the Ferraris solution to first order, so best must not
// be worse beyond what remains: the per-axis noise pooled over the faces (known to ±6 % from
// 6 x 103 samples) and the fit's second-order terms, under 5.5 % over 300 trials per
// accelerometer (measured). Margin: 5 % plus 0.002 % of g for figures near zero. Measured at
// |g| and at 1 m/s², where offset errors count ten times as much (the end-to-end figure).
// Before the fix, 1 solve in 50 read a placement from noise (worst 2.5 times the Shimmer
// error) and the faces' own scatter weighted them (p95 1.15 times).
TEST(BestAccel, SixExactFacesAsCapturedAreNeverWorseThanTheShimmerMethod) {
  constexpr int kSeeds = 60;
  for (const AccelCase& c : kEveryAccelerometer) {
    for (const double magnitude_mps2 : {kStandardGravity, 1.0}) {
      std::vector<double> ratio;
      double best_ss = 0, shimmer_ss = 0;
      for (int i = 0; i < kSeeds; ++i) {
        const uint64_t seed = 9000 + uint64_t(i);
        ImuModel model = model_of(c, seed);
        ScenarioBuilder b(model, sim::device_info_for(model, c.hardware, 51.2), c.sensor, seed * 5 + 3);
        for (Face f : kAllFaces) b.face(f, 0.0, 2.0);
        const auto truth = *model.truth(c.sensor);
        const auto sb = solve(b.run(), Method::Best);
        const auto ss = solve(b.run(), Method::Shimmer);
        ASSERT_TRUE(sb.ok()) << c.name << ": " << sb.error().message;
        ASSERT_TRUE(ss.ok()) << c.name << ": " << ss.error().message;
        sim::Rng r1(seed), r2(seed);  // the same test directions for both
        const double best = sim::vector_errors(sb->parameters, truth, magnitude_mps2, 300, r1).norm_pct.rms;
        const double shimmer = sim::vector_errors(ss->parameters, truth, magnitude_mps2, 300, r2).norm_pct.rms;
        EXPECT_LE(best, 1.05 * shimmer + 0.002) << c.name << " at " << magnitude_mps2 << " m/s^2, seed " << seed;
        ratio.push_back(best / shimmer);
        best_ss += best * best;
        shimmer_ss += shimmer * shimmer;
      }
      std::printf("[best accel] %s, 6 exact faces of 2 s, %d seeds, at %.2f m/s^2: |g| error RMS best %.4f %%, "
                  "Shimmer %.4f %%; best/Shimmer median %.3f, max %.3f\n",
                  c.name, kSeeds, magnitude_mps2, std::sqrt(best_ss / kSeeds), std::sqrt(shimmer_ss / kSeeds),
                  median(ratio), *std::max_element(ratio.begin(), ratio.end()));
      EXPECT_LE(best_ss, shimmer_ss * 1.01 * 1.01) << c.name;
    }
  }
}

// The wide-range accelerometer's faces with the low-noise run's faces offered as related poses
// (a face run records both accelerometers, as end to end): twelve poses in six directions
// leave the ellipsoid's cross terms free. They once chose the 9-parameter fit, which went
// degrees wrong and refused 1 solve in 100 with faceMismatch; now never refused, and better
// than without the related poses on average (the extra radial equations).
TEST(BestAccel, AFaceRunOfTheOtherAccelerometerAddsPosesWithoutMisfitting) {
  constexpr int kSeeds = 100;
  double with_ss = 0, without_ss = 0;
  for (int i = 0; i < kSeeds; ++i) {
    const uint64_t seed = 60000 + uint64_t(i);
    ImuModel model = sim::make_shimmer3_model(seed);
    ScenarioBuilder ln = builder(model, SensorKind::LnAccel, seed * 3 + 1);
    ScenarioBuilder wr = builder(model, SensorKind::WrAccel, seed * 3 + 2);
    for (Face f : kAllFaces) ln.face(f, 0.0, 2.0), wr.face(f, 0.0, 2.0);
    const CalibrationRun ln_run = ln.take_run();
    SolveContext ctx;
    ctx.related_runs = {&ln_run};
    const auto with = solve(wr.run(), Method::Best, ctx);
    const auto without = solve(wr.run(), Method::Best);
    ASSERT_TRUE(with.ok()) << "seed " << seed << ": " << with.error().message;
    ASSERT_TRUE(without.ok()) << "seed " << seed << ": " << without.error().message;
    EXPECT_EQ(with->figure("related_pose_count")->value, 6.0);
    const auto truth = *model.truth(SensorKind::WrAccel);
    sim::Rng r1(seed), r2(seed);
    with_ss += std::pow(sim::vector_errors(with->parameters, truth, kStandardGravity, 300, r1).norm_pct.rms, 2);
    without_ss += std::pow(sim::vector_errors(without->parameters, truth, kStandardGravity, 300, r2).norm_pct.rms, 2);
  }
  std::printf("[best accel] wrAccel 6 exact faces, %d seeds: |g| error RMS %.4f %% with the lnAccel run's 6 stills, "
              "%.4f %% without\n",
              kSeeds, std::sqrt(with_ss / kSeeds), std::sqrt(without_ss / kSeeds));
  EXPECT_LT(with_ss, without_ss);
}

TEST(BestAccel, StillIntervalsOfARelatedGyroRunAddPoses) {
  ImuModel model = sim::make_shimmer3_model(41);
  ScenarioBuilder acc = builder(model, SensorKind::LnAccel, 1);
  for (Face f : kAllFaces) acc.face(f, 1.0);
  ScenarioBuilder gyr = builder(model, SensorKind::Gyro, 2);
  gyr.stationary(5.0);
  gyr.turns_between_poses(12);
  const CalibrationRun gyro_run = gyr.take_run();
  BestContext ctx;
  ctx.related_runs = {&gyro_run};
  auto sol = solve_best(acc.run(), ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_GE(sol->figure("related_pose_count")->value, 13.0);
  EXPECT_EQ(sol->figure("model_parameters")->value, 12.0);  // six faces: the fit with the faces known, over all poses
  sim::Rng rng(3);
  const auto e = sim::vector_errors(sol->parameters, *model.truth(SensorKind::LnAccel), kStandardGravity, 1000, rng);
  EXPECT_LT(e.norm_pct.rms, 0.03);
}

TEST(BestAccel, WideRangeAccelerometerToo) {
  const auto t = accel_trial(77, 1.0, 18, SensorKind::WrAccel);
  ASSERT_TRUE(t.solution.ok()) << t.solution.error().message;
  EXPECT_LT(t.errors.norm_pct.rms, 0.05);
  EXPECT_EQ(t.solution->output_unit, "m/s^2");
}

TEST(BestAccel, AFaceCapturedUpsideDownIsRefusedByName) {
  ImuModel model = sim::make_shimmer3_model(5);
  ScenarioBuilder b = builder(model, SensorKind::LnAccel, 6);
  for (Face f : kAllFaces) {
    if (f == Face::YPlus) b.pose(sim::face_up_attitude(Face::YMinus, 20.0), 3.0, "y+");  // the user's mistake
    else b.face(f, 0.5);
  }
  for (int i = 0; i < 8; ++i) b.random_pose();
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, "faceMismatch");
  EXPECT_NE(sol.error().message.find("y+"), std::string::npos) << sol.error().message;
  EXPECT_NE(sol.error().message.find("y- up"), std::string::npos) << sol.error().message;
}

TEST(BestAccel, TooFewPosesAreRefused) {
  ImuModel model = sim::make_shimmer3_model(6);
  ScenarioBuilder b = builder(model, SensorKind::LnAccel, 6);
  b.face(Face::XPlus);
  b.face(Face::YPlus);
  b.face(Face::ZPlus);
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, "tooFewPoses");
  EXPECT_FALSE(sol.error().hint.empty());
  CalibrationRun empty;
  empty.device = b.run().device;
  EXPECT_EQ(solve_best(empty).error().code, "tooFewPoses");
}

TEST(BestAccel, PosesAllAlikeAreRefusedWithoutNaN) {
  ImuModel model = sim::make_shimmer3_model(8);
  ScenarioBuilder b = builder(model, SensorKind::LnAccel, 8);
  for (int i = 0; i < 14; ++i) b.pose(sim::face_up_attitude(Face::ZPlus, 10.0 * i));  // yaw only: one direction
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_TRUE(sol.error().code == "posesClustered" || sol.error().code == "poorAccuracy") << sol.error().code;
}

TEST(BestAccel, MovingDuringAFaceIsReportedAndTheStillPartUsed) {
  ImuModel model = sim::make_shimmer3_model(9);
  ScenarioBuilder b = builder(model, SensorKind::LnAccel, 9);
  for (Face f : kAllFaces) b.face(f, 0.5);
  for (int i = 0; i < 10; ++i) b.random_pose();
  CalibrationRun run = b.take_run();
  // The device is nudged during the last second of x+: replace those samples with a pose's.
  StepCapture& xp = run.steps[0];
  const StepCapture& other = run.steps[8];
  for (SensorKind s : {SensorKind::LnAccel, SensorKind::Gyro})
    for (std::size_t i = 100; i < xp.of(s).size(); ++i) xp.of(s).raw[i] = other.of(s).raw[i];
  auto sol = solve_best(run);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(std::any_of(sol->warnings.begin(), sol->warnings.end(),
                          [](const Warning& w) { return w.code == "deviceMoved" && w.message.find("x+") != std::string::npos; }));
  sim::Rng rng(1);
  EXPECT_LT(sim::vector_errors(sol->parameters, *model.truth(SensorKind::LnAccel), kStandardGravity, 500, rng)
                .norm_pct.rms,
            0.05);
}

}  // namespace
}  // namespace shimmercal::calibration
