// GyroProcedure fed a simulated device sample by sample: stationary and the three turns end
// by themselves and solve to the truth; half turns, anticlockwise turns and too few poses
// are refused with their codes; the closure error is measured from the accelerometer; the
// same at 51.2 and 1024 Hz.
#include <gtest/gtest.h>

#include "core/calibration/errors.hpp"
#include "core/sim/metrics.hpp"
#include "tests/unit/procedure_test_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using calibration::Face;
using sensors::Hardware;
using testing::completed;
using testing::describe;
using testing::failed;
using testing::SimSession;

SimSession gyro_session(double rate_hz, uint64_t seed, ProcedureOptions o = {}) {
  SimSession s(sim::make_shimmer3_model(seed), Hardware::Shimmer3, SensorKind::Gyro, rate_hz, seed + 100, o);
  s.place(Face::ZPlus);
  return s;
}

// Still for a second, a turn of `angle_deg` about case axis `axis` in 4 s, then still: the
// step's outcome (auto-end, or endStep after 3 s still when it does not end by itself).
std::optional<Event> turn(SimSession& s, int axis, double angle_deg, const Vec3& tilt_axis = Vec3::Zero()) {
  const std::string step = std::string("rotate-") + "xyz"[axis];
  s.begin(step);
  s.run(1.0);
  Vec3 a = Vec3::Unit(axis);
  if (tilt_axis.norm() > 0) a = (a + tilt_axis).normalized();
  s.motion().turn(a, angle_deg, 4.0);
  if (auto end = s.run_until_step_ends(8.0)) return end;
  return s.end(step);
}

TEST(GyroProcedure, StationaryAndThreeTurnsEndByThemselvesAndSolveToTheTruth) {
  SimSession s = gyro_session(51.2, 21);
  const auto still = s.static_step("stationary");
  ASSERT_TRUE(completed(still)) << describe(still);
  EXPECT_NEAR(completed(still)->summary.t_end_s - completed(still)->summary.t_begin_s, 5.0, 0.05);
  for (int axis = 0; axis < 3; ++axis) {
    if (axis == 2) s.place(Face::XPlus);  // z turned on its side, as on the manual's wedge
    const auto end = turn(s, axis, 360.0);
    ASSERT_TRUE(completed(end)) << "xyz"[axis] << ": " << describe(end);
    const auto& sum = completed(end)->summary;
    EXPECT_NEAR(sum.figure("turn_deg")->value, 360.0, 12.0);  // datasheet gain: a few %
    EXPECT_GE(sum.figure("still_before_s")->value, 0.9);     // the still second before the turn
    EXPECT_GE(sum.figure("still_after_s")->value, 0.9);      // ended by itself after 1 s still
    EXPECT_LT(sum.figure("still_after_s")->value, 1.1);
    ASSERT_NE(sum.figure("closure_deg"), nullptr) << sum.message;  // horizontal axis: measurable
    EXPECT_LT(sum.figure("closure_deg")->value, 0.3);
    EXPECT_TRUE(sum.warnings.empty()) << sum.warnings[0].message;
  }
  // Live angle: rising through the turn towards 360 deg.
  double last = 0;
  for (const auto* p : s.all<StepProgress>())
    if (p->step == "rotate-x" && p->live.turn_deg) last = std::max(last, *p->live.turn_deg);
  EXPECT_GT(last, 340.0);
  EXPECT_TRUE(s.proc().pending_steps().empty());

  const auto truth = *s.model().truth(SensorKind::Gyro);
  auto shimmer = s.proc().solve(calibration::Method::Shimmer);
  ASSERT_TRUE(shimmer.ok()) << shimmer.error().message;
  sim::Rng rng(1);
  auto e = sim::gyro_errors(shimmer->parameters, truth, 500, rng);
  EXPECT_LT(e.scale_rms_pct, 0.05);  // perfect turns (ShimmerGyro.PerfectTurnsRecoverTheTruth: 0.02)
  EXPECT_LT(e.axis_rms_deg, 0.05);

  calibration::SolveContext ctx;
  ctx.alignment_reference = *s.model().truth(SensorKind::WrAccel);
  auto best = s.proc().solve(calibration::Method::Best, ctx);
  ASSERT_TRUE(best.ok()) << best.error().message;
  e = sim::gyro_errors(best->parameters, truth, 500, rng);
  EXPECT_LT(e.scale_rms_pct, 0.05);
  EXPECT_LT(e.axis_rms_deg, 0.1);
}

TEST(GyroProcedure, AHalfTurnIsRefusedAsInsufficientRotation) {
  SimSession s = gyro_session(51.2, 22);
  const auto end = turn(s, 1, 180.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kInsufficientRotation);
  EXPECT_NE(failed(end)->error.message.find("rotate-y turned only 1"), std::string::npos) << failed(end)->error.message;
  EXPECT_NE(failed(end)->error.hint.find("one full turn"), std::string::npos);
  EXPECT_TRUE(s.proc().run().steps.empty());
  // Solving without the turns is refused, never answered with NaN.
  auto sol = s.proc().solve(calibration::Method::Shimmer);
  ASSERT_FALSE(sol.ok());
  EXPECT_EQ(sol.error().code, codes::kMissingStep);
}

// A turn begun as the first thing of a run (no samples yet, no stationary step), with the
// device held still for a while before it turns: the still time gives the offset, so a large
// gyroscope offset does not add to the angle (it once did: the new detector's first,
// unjudged samples counted as the turn's start, and the offset was integrated for the whole
// wait, so a half turn could end by itself as a full one).
TEST(GyroProcedure, AStillWaitBeforeTheTurnGivesTheOffset) {
  SimSession s(sim::make_shimmer3_model(24), Hardware::Shimmer3, SensorKind::Gyro, 51.2, 124);
  s.tamper = [](calibration::ImuSample& x) {
    if (auto& g = x.of(SensorKind::Gyro)) (*g)[0] += 300;  // about 4.6 deg/s at 500 deg/s
  };
  s.begin("rotate-x");
  s.run(20.0);
  s.motion().turn(Vec3::UnitX(), 180.0, 3.0);
  EXPECT_FALSE(s.run_until_step_ends(6.0).has_value()) << "a half turn ended by itself";
  const auto live = s.proc().active_status();
  ASSERT_TRUE(live && live->live.turn_deg);
  EXPECT_NEAR(*live->live.turn_deg, 180.0, 8.0);  // datasheet gain: a few %
  const auto end = s.end("rotate-x");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kInsufficientRotation);
}

TEST(GyroProcedure, AnticlockwiseAndWrongAxisTurnsAreRefused) {
  SimSession s = gyro_session(51.2, 23);
  auto end = turn(s, 0, -360.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kWrongTurnAxis);
  EXPECT_NE(failed(end)->error.message.find("anticlockwise"), std::string::npos);
  // rotate-x while turning about y.
  s.begin("rotate-x");
  s.run(1.0);
  s.motion().turn(Vec3::UnitY(), 360.0, 4.0);
  end = s.run_until_step_ends(8.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kWrongTurnAxis);
  EXPECT_NE(failed(end)->error.message.find("mostly about y"), std::string::npos) << failed(end)->error.message;
}

TEST(GyroProcedure, ClosureErrorIsMeasuredFromTheAccelerometer) {
  SimSession s = gyro_session(51.2, 24);
  const auto end = turn(s, 0, 365.0);  // stops 5 deg past its start
  ASSERT_TRUE(completed(end)) << describe(end);
  const auto& sum = completed(end)->summary;
  ASSERT_NE(sum.figure("closure_deg"), nullptr);
  EXPECT_NEAR(sum.figure("closure_deg")->value, 5.0, 0.5);
  ASSERT_EQ(sum.warnings.size(), 1u);
  EXPECT_EQ(sum.warnings[0].code, codes::kClosureError);
}

TEST(GyroProcedure, ATurnAboutTheVerticalHasNoMeasurableClosure) {
  SimSession s = gyro_session(51.2, 30);
  const auto end = turn(s, 2, 360.0);  // z up, turned about z
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.figure("closure_deg"), nullptr);
  EXPECT_NE(completed(end)->summary.message.find("closure not measurable"), std::string::npos)
      << completed(end)->summary.message;
  ASSERT_EQ(completed(end)->summary.warnings.size(), 1u);
  EXPECT_EQ(completed(end)->summary.warnings[0].code, codes::kClosureUnobservable);
}

TEST(GyroProcedure, WithoutAutoEndATurnWaitsForEndStep) {
  ProcedureOptions o;
  o.auto_end = false;
  SimSession s = gyro_session(51.2, 25, o);
  s.begin("rotate-z");
  s.run(1.0);
  s.motion().turn(Vec3::UnitZ(), 360.0, 4.0);
  EXPECT_FALSE(s.run_until_step_ends(10.0).has_value());
  EXPECT_EQ(s.proc().active_status()->message, "end the step when the device is back where it started");
  const auto end = s.end("rotate-z");
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_GT(completed(end)->summary.figure("still_after_s")->value, 5.0);
}

TEST(GyroProcedure, TurnsBehaveTheSameAt51And1024Hz) {
  std::vector<double> angles;
  std::vector<std::string> outcomes;
  for (double rate : {51.2, 1024.0}) {
    SimSession s = gyro_session(rate, 26);
    ASSERT_TRUE(completed(s.static_step("stationary")));
    auto end = turn(s, 0, 360.0);
    ASSERT_TRUE(completed(end)) << rate << ": " << describe(end);
    angles.push_back(completed(end)->summary.figure("turn_deg")->value);
    end = turn(s, 1, 180.0);
    outcomes.push_back(failed(end) ? failed(end)->error.code : describe(end));
  }
  EXPECT_NEAR(angles[0], angles[1], 0.5);
  EXPECT_EQ(outcomes[0], codes::kInsufficientRotation);
  EXPECT_EQ(outcomes[0], outcomes[1]);
}

TEST(GyroProcedure, MultiPoseEndsAfterItsPosesAndFeedsTheBestEstimate) {
  SimSession s = gyro_session(51.2, 27);
  ASSERT_TRUE(completed(s.static_step("stationary")));
  s.begin("multi-pose");
  std::optional<Event> end;
  for (int i = 0; i < 40 && !end; ++i) {
    end = s.run_until_step_ends(2.5);
    if (end) break;
    const double angle = s.rng().uniform(90, 180) * (s.rng().uniform() < 0.5 ? -1 : 1);
    s.motion().turn(s.rng().unit_vector(), angle, 1.5);
    end = s.run_until_step_ends(1.5);
  }
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.figure("poses")->value, 12.0);
  int last_poses = 0;
  for (const auto* p : s.all<StepProgress>())
    if (p->live.poses) last_poses = std::max(last_poses, *p->live.poses);
  EXPECT_EQ(last_poses, 11);  // the twelfth ends the step

  calibration::SolveContext ctx;
  ctx.alignment_reference = *s.model().truth(SensorKind::WrAccel);
  auto best = s.proc().solve(calibration::Method::Best, ctx);
  ASSERT_TRUE(best.ok()) << best.error().message;
  sim::Rng rng(2);
  const auto e = sim::gyro_errors(best->parameters, *s.model().truth(SensorKind::Gyro), 500, rng);
  EXPECT_LT(e.scale_rms_pct, 0.05);  // gravity-referenced: far below the Shimmer turns' 0.5 %
  EXPECT_LT(e.axis_rms_deg, 0.1);
}

TEST(GyroProcedure, MultiPoseWithTooFewPosesIsRefused) {
  SimSession s = gyro_session(51.2, 28);
  s.begin("multi-pose");
  s.run(2.5);
  s.motion().turn(Vec3::UnitX(), 120.0, 1.5);
  s.run(4.0);
  const auto end = s.end("multi-pose");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kTooFewPoses);
  EXPECT_NE(failed(end)->error.message.find("held 2 poses"), std::string::npos) << failed(end)->error.message;
}

TEST(GyroProcedure, Shimmer2rAnalogGyroscope) {
  SimSession s(sim::make_shimmer2r_model(29), Hardware::Shimmer2r, SensorKind::Gyro, 51.2, 129);
  s.place(Face::ZPlus);
  ASSERT_TRUE(completed(s.static_step("stationary")));
  for (int axis = 0; axis < 3; ++axis) {
    const auto end = turn(s, axis, 360.0);
    ASSERT_TRUE(completed(end)) << "xyz"[axis] << ": " << describe(end);
  }
  auto sol = s.proc().solve(calibration::Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  sim::Rng rng(3);
  EXPECT_LT(sim::gyro_errors(sol->parameters, *s.model().truth(SensorKind::Gyro), 500, rng).scale_rms_pct, 0.2);
}

}  // namespace
}  // namespace shimmercal::procedure
