// Best-estimate gyroscope: seeded Monte-Carlo acceptance on the Shimmer3 setup of
// calibration.md §7.1 (65.5 LSB/(deg/s), 1 deg misalignment and non-orthogonality, bias
// ±3 deg/s, 0.05 deg/s noise): table turns with closure error, turns between static poses,
// warm-up drift.
#include <gtest/gtest.h>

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

struct GyroSetup {
  double closure_sd_deg = 2.0;
  double tilt_sd_deg = 0.5;
  int extra_turns = 0;
  double drift_dps_per_s = 0.0;
};

struct GyroTrial {
  Result<Solution> solution = make_error("notRun", "");
  CalibrationParameters truth;
  sim::GyroErrors errors;
  double offset_error_dps = 0;
};

GyroTrial gyro_trial(uint64_t seed, const GyroSetup& setup) {
  ImuModel model = sim::make_shimmer3_model(seed);
  if (setup.drift_dps_per_s != 0) {
    auto s = *model.sensor(SensorKind::Gyro);
    s.error.offset_drift_units_per_s = Vec3::Constant(setup.drift_dps_per_s);
    model.set_sensor(SensorKind::Gyro, s.chip, s.range_code, s.error);
  }
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro,
                    seed * 11 + 3);
  b.reposition(sim::face_up_attitude(Face::ZPlus, 30.0));
  b.stationary(5.0);
  // Table turns about a horizontal axis, as on the manual's wedge: x and y with z up, z with x up.
  b.turn(0, 4.0, setup.tilt_sd_deg, setup.closure_sd_deg);
  b.turn(1, 4.0, setup.tilt_sd_deg, setup.closure_sd_deg);
  b.reposition(sim::face_up_attitude(Face::XPlus, 10.0));
  b.turn(2, 4.0, setup.tilt_sd_deg, setup.closure_sd_deg);
  if (setup.extra_turns > 0) b.turns_between_poses(setup.extra_turns);
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  GyroTrial t;
  t.truth = *model.truth(SensorKind::Gyro);  // gains and axes (the offset drifts)
  t.solution = solve_best(b.run(), ctx);
  if (t.solution) {
    sim::Rng rng(seed + 5);
    t.errors = sim::gyro_errors(t.solution->parameters, t.truth, 200, rng);
    const auto& g = b.run().steps.back().of(SensorKind::Gyro);
    const auto end_truth = *model.truth(SensorKind::Gyro, g.t_s.back());
    t.offset_error_dps = ((t.solution->parameters.offset - end_truth.offset).array() /
                          end_truth.sensitivity.array()).matrix().norm();
  }
  return t;
}

bool has_warning(const Solution& s, const std::string& code) {
  return std::any_of(s.warnings.begin(), s.warnings.end(), [&code](const Warning& w) { return w.code == code; });
}

struct GyroMonteCarlo {
  double scale_rms = 0, scale_p95 = 0, axis_rms = 0;
  double predicted_scale = 0, predicted_axis = 0;
  Vec3 gain_mc_sd, gain_predicted_sd;
  double offset_error_dps = 0;  // RMS over trials of |offset - true offset at the end of the run|
  int refused = 0;
};

GyroMonteCarlo gyro_monte_carlo(const GyroSetup& setup, uint64_t seed0) {
  constexpr int kTrials = 100;
  GyroMonteCarlo mc;
  std::vector<double> sr, ar, ps, pa, oe;
  std::array<std::vector<double>, 3> ge, gs;
  for (int i = 0; i < kTrials; ++i) {
    const auto t = gyro_trial(seed0 + uint64_t(i), setup);
    if (!t.solution) {
      ++mc.refused;
      continue;
    }
    const Solution& s = *t.solution;
    sr.push_back(t.errors.scale_rms_pct);
    ar.push_back(t.errors.axis_rms_deg);
    ps.push_back(s.figure("predicted_scale_error_rms_pct")->value);
    pa.push_back(s.figure("predicted_axis_error_rms_deg")->value);
    oe.push_back(t.offset_error_dps);
    for (int k = 0; k < 3; ++k) {
      ge[k].push_back(s.parameters.sensitivity[k] / t.truth.sensitivity[k] - 1.0);
      gs[k].push_back(s.uncertainty->sensitivity_sd[k] / s.parameters.sensitivity[k]);
    }
  }
  mc.scale_rms = median(sr);
  mc.scale_p95 = percentile(sr, 95);
  mc.axis_rms = median(ar);
  mc.predicted_scale = median(ps);
  mc.predicted_axis = median(pa);
  mc.offset_error_dps = testing::sample_sd(oe);
  for (int k = 0; k < 3; ++k) {
    mc.gain_mc_sd[k] = testing::sample_sd(ge[k]);
    mc.gain_predicted_sd[k] = median(gs[k]);
  }
  return mc;
}

void print(const char* what, const GyroMonteCarlo& m) {
  std::printf("[best gyro] %s, 100 trials: scale error RMS %.4f %% (p95 %.4f %%), axis RMS %.4f deg; predicted "
              "scale %.4f %%, axis %.4f deg; offset error at the end %.4f deg/s RMS\n",
              what, m.scale_rms, m.scale_p95, m.axis_rms, m.predicted_scale, m.predicted_axis, m.offset_error_dps);
}

TEST(BestGyro, TableTurnsWithClosureErrorAreCorrectedFromGravity) {
  const auto m = gyro_monte_carlo(GyroSetup{}, 5000);
  print("3 table turns, 2 deg closure, 0.5 deg tilt", m);
  EXPECT_EQ(m.refused, 0);
  EXPECT_LE(m.scale_rms, 0.15);  // anchor: the Shimmer closed form, 0.51 %
}

TEST(BestGyro, HandHeldTurnsToo) {
  // calibration.md §7.1 hand-held: 3 deg axis tilt, 5 deg closure (anchor: 1.3 % scale).
  GyroSetup s;
  s.tilt_sd_deg = 3.0;
  s.closure_sd_deg = 5.0;
  const auto m = gyro_monte_carlo(s, 5500);
  print("3 hand-held turns, 5 deg closure, 3 deg tilt", m);
  EXPECT_EQ(m.refused, 0);
  // The closure is measured; what remains is second order in the axis tilt (about tilt², here
  // 0.3 %), which no 360 deg turn can reveal.
  EXPECT_LE(m.scale_rms, 0.3);
}

const GyroMonteCarlo& multi_pose() {
  static const GyroMonteCarlo m = [] {
    GyroSetup s;
    s.extra_turns = 24;
    return gyro_monte_carlo(s, 6000);
  }();
  return m;
}

TEST(BestGyro, TurnsBetweenStaticPosesMeasureScaleAndAxes) {
  const auto& m = multi_pose();
  print("3 table turns + 24 turns between poses", m);
  EXPECT_EQ(m.refused, 0);
  EXPECT_LE(m.scale_rms, 0.05);
  EXPECT_LE(m.axis_rms, 0.1);
}

TEST(BestGyro, WarmUpDriftDoesNotDegradeTheFit) {
  GyroSetup s;
  s.extra_turns = 24;
  s.drift_dps_per_s = 0.005;
  const auto m = gyro_monte_carlo(s, 6000);
  print("24 turns between poses, 0.005 deg/s/s drift", m);
  EXPECT_EQ(m.refused, 0);
  EXPECT_LE(m.scale_rms, 0.05);
  EXPECT_LE(m.axis_rms, 0.1);
  EXPECT_LE(m.offset_error_dps, 0.02);  // the offset is the one at the end of the run
}

TEST(BestGyro, PredictedStandardDeviationsMatchMonteCarlo) {
  const auto& m = multi_pose();
  for (int k = 0; k < 3; ++k) {
    std::printf("[best gyro] axis %c: gain SD predicted %.5f %%, Monte-Carlo %.5f %%\n", "xyz"[k],
                100 * m.gain_predicted_sd[k], 100 * m.gain_mc_sd[k]);
    EXPECT_LT(m.gain_predicted_sd[k] / m.gain_mc_sd[k], 1.5);
    EXPECT_GT(m.gain_predicted_sd[k] / m.gain_mc_sd[k], 1 / 1.5);
  }
  EXPECT_LT(m.predicted_scale / m.scale_rms, 2.0);
  EXPECT_GT(m.predicted_scale / m.scale_rms, 0.67);
  EXPECT_LT(m.predicted_axis / m.axis_rms, 2.0);
  EXPECT_GT(m.predicted_axis / m.axis_rms, 0.67);
}

TEST(BestGyro, ATurnAboutTheVerticalCannotBeCorrectedAndSaysSo) {
  ImuModel model = sim::make_shimmer3_model(71);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.reposition(sim::face_up_attitude(Face::ZPlus));
  b.stationary(5.0);
  b.turn(0, 4.0, 0.5, 2.0);
  b.turn(1, 4.0, 0.5, 2.0);
  b.turn(2, 4.0, 0.5, 2.0);  // flat on the table: z is vertical
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  // Without the magnetometer (best_gyro_mag_test.cpp has the turn measured by it).
  CalibrationRun run = b.take_run();
  for (auto& step : run.steps) step.of(SensorKind::Mag) = SensorSeries{};
  auto sol = solve_best(run, ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(has_warning(*sol, "closureUnobservable"));
  EXPECT_TRUE(has_warning(*sol, "turnAxisAssumed"));
  // The z scale rests on the 2 deg closure prior: the prediction says about 0.5 %.
  EXPECT_GT(sol->uncertainty->sensitivity_sd[2] / sol->parameters.sensitivity[2], 0.003);
}

TEST(BestGyro, ATurnTheWrongWayIsRefused) {
  ImuModel model = sim::make_shimmer3_model(72);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.stationary(5.0);
  b.turn(0);
  b.turn(1, 4.0, 0.0, 0.0, 1.0, -360.0);  // anticlockwise
  b.turn(2);
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, "turnMismatch");
  EXPECT_NE(sol.error().message.find("rotate-y"), std::string::npos);
}

TEST(BestGyro, TooFastATurnSaturatesAndIsRefused) {
  ImuModel model = sim::make_shimmer3_model(73);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.stationary(5.0);
  b.turn(0, 0.8);  // peak 900 deg/s on a ±500 deg/s range
  b.turn(1);
  b.turn(2);
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, "gyroSaturated");
  EXPECT_NE(sol.error().hint.find("slowly"), std::string::npos);
}

TEST(BestGyro, NoStillMomentIsRefused) {
  ImuModel model = sim::make_shimmer3_model(74);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.tumble(20.0, "rotate-x");
  auto sol = solve_best(b.run());
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, "noStillInterval");
}

TEST(BestGyro, DatasheetGravityIsWarnedAbout) {
  ImuModel model = sim::make_shimmer3_model(75);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.stationary(5.0);
  b.turns_between_poses(16);
  auto sol = solve_best(b.run());
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(has_warning(*sol, "accelUncalibrated"));
  // The accelerometer was fitted to the run's own 17 still poses: scale is as good as with a
  // calibrated one, the axes follow the accelerometer's datasheet orientation.
  EXPECT_NE(std::find_if(sol->warnings.begin(), sol->warnings.end(),
                         [](const Warning& w) { return w.message.find("this run") != std::string::npos; }),
            sol->warnings.end());
  sim::Rng rng(1);
  const auto e = sim::gyro_errors(sol->parameters, *model.truth(SensorKind::Gyro), 100, rng);
  EXPECT_LT(e.scale_rms_pct, 0.05);
  // With too few poses for that, the datasheet calibration is used and the prediction is honest.
  ScenarioBuilder few(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 4);
  few.stationary(5.0);
  few.turns_between_poses(8);
  auto sol2 = solve_best(few.run());
  ASSERT_TRUE(sol2.ok()) << sol2.error().message;
  EXPECT_TRUE(has_warning(*sol2, "accelUncalibrated"));
  const auto e2 = sim::gyro_errors(sol2->parameters, *model.truth(SensorKind::Gyro), 100, rng);
  std::printf("[best gyro] datasheet gravity, 8 turns: scale error %.3f %%, predicted %.3f %%\n", e2.scale_rms_pct,
              sol2->figure("predicted_scale_error_rms_pct")->value);
  EXPECT_GT(sol2->figure("predicted_scale_error_rms_pct")->value, 0.5 * e2.scale_rms_pct);
}

// Exact 360 deg turns about the case axes: nothing for gravity to correct, so the best method
// must do at least as well as the Shimmer method, with the accelerometer uncalibrated
// (datasheet) or calibrated (given through SolveContext), on both hardware generations, with z
// turned on its side and flat on the table (about the vertical, as the emulator's procedure does).
TEST(BestGyro, ExactTurnsAreAtLeastAsGoodAsTheShimmerMethod) {
  constexpr int kCleanTrials = 15;
  for (sensors::Hardware hw : {sensors::Hardware::Shimmer3, sensors::Hardware::Shimmer2r}) {
    for (bool calibrated : {false, true}) {
      for (bool z_flat : {false, true}) {
        std::vector<double> best, shimmer;
        for (int i = 0; i < kCleanTrials; ++i) {
          const uint64_t seed = 8000 + uint64_t(i);
          ImuModel model = hw == sensors::Hardware::Shimmer3 ? sim::make_shimmer3_model(seed)
                                                             : sim::make_shimmer2r_model(seed);
          ScenarioBuilder b(model, sim::device_info_for(model, hw, 51.2), SensorKind::Gyro, seed * 5 + 2);
          b.reposition(sim::face_up_attitude(Face::ZPlus, 30.0));
          b.stationary(5.0);
          b.turn(0);
          b.turn(1);
          if (!z_flat) b.reposition(sim::face_up_attitude(Face::XPlus, 10.0));
          b.turn(2);
          SolveContext ctx;
          if (calibrated) {
            const SensorKind ref = *alignment_reference_sensor(hw);
            ctx.alignment_reference = *model.truth(ref);
            if (hw == sensors::Hardware::Shimmer3) ctx.other_accel = *model.truth(SensorKind::LnAccel);
          }
          const auto sb = solve(b.run(), Method::Best, ctx);
          const auto ss = solve(b.run(), Method::Shimmer, ctx);
          ASSERT_TRUE(sb.ok()) << sb.error().message;
          ASSERT_TRUE(ss.ok()) << ss.error().message;
          EXPECT_EQ(has_warning(*sb, "accelUncalibrated"), !calibrated);
          const auto truth = *model.truth(SensorKind::Gyro);
          sim::Rng r1(seed), r2(seed);
          best.push_back(sim::gyro_errors(sb->parameters, truth, 200, r1).scale_rms_pct);
          shimmer.push_back(sim::gyro_errors(ss->parameters, truth, 200, r2).scale_rms_pct);
          // Per run the two differ by the noise of their bias estimates (Shimmer2r: about 0.02 %);
          // a correction that is not there (the fault this guards against cost 0.17 %) is larger.
          EXPECT_LE(best.back(), shimmer.back() + 0.05) << "trial " << i;
        }
        std::printf("[best gyro] %s, exact turns, z %s, accelerometer %s, %d trials: scale error RMS best %.4f %%, "
                    "Shimmer %.4f %%\n",
                    std::string(sensors::hardware_name(hw)).c_str(), z_flat ? "flat" : "on its side",
                    calibrated ? "calibrated" : "datasheet", kCleanTrials, median(best), median(shimmer));
        EXPECT_LE(median(best), 1.02 * median(shimmer) + 0.001);
      }
    }
  }
}

TEST(BestGyro, TheCalibratedAccelerometerThatStreamsIsUsed) {
  ImuModel model = sim::make_shimmer3_model(76);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 3);
  b.stationary(5.0);
  b.turns_between_poses(8);
  CalibrationRun run = b.take_run();
  for (auto& step : run.steps) step.of(SensorKind::WrAccel) = SensorSeries{};  // only lnAccel streams
  // The alignment reference (wrAccel) alone is of no use here: datasheet gravity, with a warning.
  SolveContext only_reference;
  only_reference.alignment_reference = *model.truth(SensorKind::WrAccel);
  auto sol = solve(run, Method::Best, only_reference);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(has_warning(*sol, "accelUncalibrated"));
  // With the streaming accelerometer's parameters, gravity is calibrated.
  SolveContext both = only_reference;
  both.other_accel = *model.truth(SensorKind::LnAccel);
  sol = solve(run, Method::Best, both);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_FALSE(has_warning(*sol, "accelUncalibrated"));
  // A related face run of the other accelerometer calibrates the one that streams.
  ScenarioBuilder faces(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::WrAccel, 4);
  for (Face f : kAllFaces) faces.face(f);
  const CalibrationRun face_run = faces.take_run();
  SolveContext related;
  related.related_runs = {&face_run};
  sol = solve(run, Method::Best, related);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_FALSE(has_warning(*sol, "accelUncalibrated"));
}

}  // namespace
}  // namespace shimmercal::calibration
