// MagSphereProcedure fed a simulated device sample by sample: a tumble ends by itself at the
// coverage target and solves to the truth; a yaw-only rotation is refused; overflow readings
// are rejected and reported; missing regions are put in words; the same at 51.2 and 1024 Hz.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstdio>

#include "core/calibration/coverage.hpp"
#include "core/calibration/errors.hpp"
#include "core/procedure/sphere_step.hpp"
#include "core/sim/metrics.hpp"
#include "tests/unit/monte_carlo.hpp"
#include "tests/unit/procedure_test_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using sensors::Hardware;
using testing::completed;
using testing::describe;
using testing::failed;
using testing::SimSession;

SimSession mag_session(double rate_hz, uint64_t seed, ProcedureOptions o = {}) {
  SimSession s(sim::make_shimmer3_model(seed), Hardware::Shimmer3, SensorKind::Mag, rate_hz, seed + 100, o);
  s.place(s.rng().rotation());
  return s;
}

std::optional<Event> tumble(SimSession& s, double max_s = 90.0) {
  s.begin("rotate-xyz");
  s.motion().tumble(max_s, s.rng().next(), 90.0);
  return s.run_until_step_ends(max_s);
}

TEST(MagSphereProcedure, ATumbleEndsAtTheCoverageTargetWithLiveCoverage) {
  SimSession s = mag_session(51.2, 31);
  const auto end = tumble(s);
  ASSERT_TRUE(completed(end)) << describe(end);
  const auto& sum = completed(end)->summary;
  EXPECT_GE(sum.figure("coverage_pct")->value, 70.0);
  EXPECT_GE(sum.t_end_s - sum.t_begin_s, 10.0);
  EXPECT_LT(sum.t_end_s - sum.t_begin_s, 60.0);
  for (int p = 0; p < 6; ++p)
    EXPECT_LE(sum.figure(fmt::format("pole_gap_{}_deg", calibration::pole_name(p)))->value, 30.0);
  ASSERT_NE(sum.figure("dip_deg"), nullptr);
  EXPECT_NEAR(sum.figure("dip_deg")->value, s.model().environment().dip_deg, 4.0);  // datasheet-level
  EXPECT_TRUE(sum.warnings.empty()) << sum.warnings[0].message;

  // Live: coverage grows, missing regions shrink to none, the map has 100 regions.
  const auto progress = s.all<StepProgress>();
  ASSERT_GT(progress.size(), 50u);
  double first = -1, last = 0;
  bool named_gap = false;
  for (const auto* p : progress) {
    if (!p->live.coverage_pct) continue;
    if (first < 0) first = *p->live.coverage_pct;
    last = *p->live.coverage_pct;
    EXPECT_EQ(p->live.coverage_bins.size(), 100u);
    named_gap |= !p->live.missing_regions.empty();
    EXPECT_LT(*p->live.fit_error_pct, 5.0);
  }
  EXPECT_LT(first, 40.0);
  EXPECT_GE(last, 50.0);  // the summary has the final map
  EXPECT_TRUE(named_gap);
}

// Four devices, each: an auto-ended tumble, 8 static poses, both methods against the truth.
// Prints the figures docs/calibration.md §10 quotes.
TEST(MagSphereProcedure, ProcedureRunsMeetTheBestEstimateTargets) {
  for (uint64_t seed : {31u, 41u, 51u, 61u}) {
    SimSession s = mag_session(51.2, seed);
    const auto end = tumble(s);
    ASSERT_TRUE(completed(end)) << describe(end);
    const auto& sum = completed(end)->summary;
    s.motion().clear();  // the hand stops tumbling
    for (int i = 0; i < 8; ++i) {
      s.place(s.rng().rotation());
      const auto pose = s.static_step("pose");
      ASSERT_TRUE(completed(pose)) << describe(pose);
    }
    calibration::SolveContext ctx;
    ctx.alignment_reference = *s.model().truth(SensorKind::WrAccel);
    auto shimmer = s.proc().solve(calibration::Method::Shimmer, ctx);
    auto best = s.proc().solve(calibration::Method::Best, ctx);
    ASSERT_TRUE(shimmer.ok()) << shimmer.error().message;
    ASSERT_TRUE(best.ok()) << best.error().message;
    const auto truth = *s.model().truth(SensorKind::Mag);
    const auto& env = s.model().environment();
    sim::Rng rng(5);
    const double shimmer_norm = sim::vector_errors(shimmer->parameters, truth, 0.49, 300, rng, true).norm_pct.rms;
    const double shimmer_heading = sim::heading_errors(shimmer->parameters, truth, env, 300, rng).rms;
    const double best_norm = sim::vector_errors(best->parameters, truth, 0.49, 300, rng, true).norm_pct.rms;
    const double best_heading = sim::heading_errors(best->parameters, truth, env, 300, rng).rms;
    std::printf("seed %2u: rotation %.1f s, %.0f %% covered, dip %.1f deg | shimmer |m| %.2f %% heading %.2f deg | "
                "best |m| %.3f %% heading %.3f deg\n",
                unsigned(seed), sum.t_end_s - sum.t_begin_s, sum.figure("coverage_pct")->value,
                sum.figure("dip_deg")->value, shimmer_norm, shimmer_heading, best_norm, best_heading);
    EXPECT_LT(shimmer_norm, 5.0) << seed;           // as ShimmerMag's tumble tests
    EXPECT_LT(best_norm, 0.1) << seed;              // the best-estimate targets (calibration.md §0)
    EXPECT_LT(best_heading, 0.2) << seed;
    EXPECT_NEAR(sum.figure("dip_deg")->value, env.dip_deg, 2.0) << seed;
  }
}

// Solves an auto-ended rotation with both methods (the accelerometer's true alignment as the
// Shimmer method's reference); |m| RMS errors in %, -1 when a method refused.
std::pair<double, double> solve_rotation(SimSession& s) {
  calibration::SolveContext ctx;
  ctx.alignment_reference = *s.model().truth(SensorKind::WrAccel);
  const auto truth = *s.model().truth(SensorKind::Mag);
  sim::Rng rng(5);
  auto error_of = [&](calibration::Method m) {
    auto sol = s.proc().solve(m, ctx);
    return sol.ok() ? sim::vector_errors(sol->parameters, truth, 0.49, 300, rng, true).norm_pct.rms : -1.0;
  };
  return {error_of(calibration::Method::Shimmer), error_of(calibration::Method::Best)};
}

// The auto-end rule accepts only rotations both methods calibrate well. Over many seeded
// tumbles (devices, start attitudes and hand speeds differ), every rotation that ended by
// itself solves within the Shimmer method's tumble figure (calibration.md: 1.9 % |m| RMS on a
// full tumble) and the best method's target, and most tumbles do end by themselves. With the
// earlier rule (the field within 30 deg of every axis) some of the same tumbles end where the
// Shimmer method's extremes are still far from the axes: the check has teeth.
TEST(MagSphereProcedure, WhatEndsByItselfIsGoodForBothMethods) {
  constexpr int kTumbles = 30;
  auto tumbles = [](double pole_gap_target_deg, std::vector<double>& shimmer, std::vector<double>& best,
                    std::vector<double>& durations) {
    int ended = 0;
    for (uint64_t seed = 1; seed <= kTumbles; ++seed) {
      ProcedureOptions o;
      o.pole_gap_target_deg = pole_gap_target_deg;
      const double rate_dps = seed % 3 == 0 ? 45.0 : seed % 3 == 1 ? 90.0 : 150.0;
      SimSession s(sim::make_shimmer3_model(1000 + seed), Hardware::Shimmer3, SensorKind::Mag, 51.2, 2000 + seed, o);
      s.place(s.rng().rotation());
      s.begin("rotate-xyz");
      s.motion().tumble(120.0, s.rng().next(), rate_dps);
      const auto end = s.run_until_step_ends(120.0);
      if (!completed(end)) continue;  // still turning after 2 min: the user ends it (not judged here)
      ++ended;
      durations.push_back(completed(end)->summary.t_end_s - completed(end)->summary.t_begin_s);
      const auto [e_shimmer, e_best] = solve_rotation(s);
      shimmer.push_back(e_shimmer);
      best.push_back(e_best);
      EXPECT_GE(e_shimmer, 0) << "seed " << seed;
      EXPECT_GE(e_best, 0) << "seed " << seed;
    }
    return ended;
  };
  std::vector<double> shimmer, best, durations;
  const int ended = tumbles(ProcedureOptions{}.pole_gap_target_deg, shimmer, best, durations);
  EXPECT_GE(ended, kTumbles * 8 / 10) << "the rule should be reachable by a tumble within 2 min";
  ASSERT_FALSE(shimmer.empty());
  for (std::size_t i = 0; i < shimmer.size(); ++i) {
    EXPECT_LT(shimmer[i], 3.0) << "tumble " << i;
    EXPECT_LT(best[i], 0.1) << "tumble " << i;
  }
  std::printf("%d of %d tumbles ended by themselves after %.0f s (median, max %.0f); |m| RMS Shimmer median %.2f %% "
              "max %.2f %%, best max %.3f %%\n",
              ended, kTumbles, shimmercal::testing::median(durations),
              *std::max_element(durations.begin(), durations.end()), shimmercal::testing::median(shimmer),
              *std::max_element(shimmer.begin(), shimmer.end()), *std::max_element(best.begin(), best.end()));

  std::vector<double> old_shimmer, old_best, old_durations;
  tumbles(30.0, old_shimmer, old_best, old_durations);
  ASSERT_FALSE(old_shimmer.empty());
  EXPECT_GT(*std::max_element(old_shimmer.begin(), old_shimmer.end()), 3.0);
}

TEST(MagSphereProcedure, AYawOnlyRotationIsRefused) {
  SimSession s = mag_session(51.2, 32);
  s.place(Eigen::Matrix3d::Identity());
  s.begin("rotate-xyz");
  s.motion().sway(40.0, 5, 10.0);  // turning on a table
  EXPECT_FALSE(s.run_until_step_ends(40.0).has_value());  // never reaches the target
  const auto end = s.end("rotate-xyz");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kPoorCoverage);
  EXPECT_NE(failed(end)->error.message.find("upside down"), std::string::npos) << failed(end)->error.message;
  EXPECT_TRUE(s.proc().run().steps.empty());
  for (auto method : {calibration::Method::Shimmer, calibration::Method::Best}) {
    auto sol = s.proc().solve(method);
    ASSERT_FALSE(sol.ok());
    EXPECT_FALSE(sol.error().code.empty());
  }
}

// A device at rest never ends the rotation by itself, and ending it is refused: a sphere fitted
// to the noise of one attitude "covers" the whole map, so the map alone cannot tell.
TEST(MagSphereProcedure, ADeviceAtRestDoesNotCompleteTheRotation) {
  SimSession s = mag_session(51.2, 37);
  s.begin("rotate-xyz");
  EXPECT_FALSE(s.run_until_step_ends(40.0).has_value()) << "a still device ended the rotation";
  const auto live = s.proc().active_status();
  ASSERT_TRUE(live.has_value());
  EXPECT_EQ(live->message, "turn the device: the magnetometer readings have hardly changed yet");
  const auto end = s.end("rotate-xyz");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kPoorCoverage);
  EXPECT_NE(failed(end)->error.message.find("did not turn"), std::string::npos) << failed(end)->error.message;
}

TEST(MagSphereProcedure, OverflowReadingsAreRejectedAndReported) {
  SimSession s = mag_session(51.2, 33);
  std::size_t spoiled = 0, seen = 0;
  s.tamper = [&](calibration::ImuSample& x) {
    if (auto& m = x.of(SensorKind::Mag); m && ++seen % 10 == 0) {
      (*m)[seen % 3] = -4096;  // manual §7.6: an overflowing axis reads -4096
      ++spoiled;
    }
  };
  s.begin("rotate-xyz");
  const std::size_t before = spoiled;
  s.motion().tumble(90.0, 7, 90.0);
  const auto end = s.run_until_step_ends(90.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  const auto& sum = completed(end)->summary;
  EXPECT_EQ(sum.figure("overflow_samples")->value, double(spoiled - before));
  ASSERT_FALSE(sum.warnings.empty());
  EXPECT_EQ(sum.warnings[0].code, codes::kMagOverflow);
  EXPECT_NE(sum.warnings[0].hint.find("increase the magnetometer range"), std::string::npos);
  bool told = false;
  for (const auto* p : s.all<StepProgress>())
    told |= p->message == "magnetometer readings overflow: increase the magnetometer range";
  EXPECT_TRUE(told);
  // The overflow readings stay in the capture (raw data); the solvers leave them out too.
  auto sol = s.proc().solve(calibration::Method::Best);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_TRUE(sol->parameters.offset.allFinite());
}

TEST(MagSphereProcedure, AFieldBeyondTheRangeFailsWithMagOverflow) {
  SimSession s = mag_session(51.2, 34);
  s.tamper = [](calibration::ImuSample& x) {
    if (auto& m = x.of(SensorKind::Mag)) (*m)[2] = -4096;
  };
  s.begin("rotate-xyz");
  s.motion().tumble(20.0, 8, 90.0);
  s.run(20.0);
  const auto end = s.end("rotate-xyz");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kMagOverflow);
  EXPECT_NE(failed(end)->error.hint.find("increase the magnetometer range"), std::string::npos);
}

TEST(MagSphereProcedure, EndsAtTheTargetAt51And1024Hz) {
  std::vector<double> durations;
  for (double rate : {51.2, 1024.0}) {
    SimSession s = mag_session(rate, 35);
    const auto end = tumble(s);
    ASSERT_TRUE(completed(end)) << rate << ": " << describe(end);
    durations.push_back(completed(end)->summary.t_end_s - completed(end)->summary.t_begin_s);
  }
  // Same motion, same map: the target is met at nearly the same device time (within a few
  // seconds: the 12 deg pole-gap bound depends on which sample comes nearest each axis).
  EXPECT_NEAR(durations[0], durations[1], 3.0);
}

TEST(MagSphereProcedure, PosesNeedStillness) {
  SimSession s = mag_session(51.2, 36);
  s.begin("pose");
  s.motion().tumble(40.0, 9, 60.0);
  ProcedureOptions defaults;
  const auto end = s.run_until_step_ends(defaults.settle_timeout_s + 5.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kDeviceMoved);
}

TEST(DescribePoleGap, WordsFollowTheField) {
  EXPECT_EQ(describe_pole_gap(0, 67.0), "x axis pointing down");
  EXPECT_EQ(describe_pole_gap(1, 67.0), "x axis pointing up");
  EXPECT_EQ(describe_pole_gap(4, 67.0), "upside down (z axis pointing down)");
  EXPECT_EQ(describe_pole_gap(5, 67.0), "z axis pointing up");
  EXPECT_EQ(describe_pole_gap(2, -60.0), "y axis pointing up");  // southern hemisphere
  EXPECT_EQ(describe_pole_gap(2, 10.0), "y axis pointing to magnetic north");
  EXPECT_EQ(describe_pole_gap(3, std::nullopt), "y axis against the magnetic field");
}

}  // namespace
}  // namespace shimmercal::procedure
