// Best-estimate gyroscope: the turn about the vertical measured by the magnetometer (issue 14,
// part 1). Seeded Monte-Carlo on the manual's procedure as the emulator plays it (stationary,
// then rotate-x and rotate-y about horizontal axes with z up, rotate-z flat on the table),
// every turn ending 2 deg short of or past where it began, 0.5 deg axis tilt (the error model
// of the other best targets, calibration.md §7.1).
#include <gtest/gtest.h>

#include <cstdio>

#include "core/calibration/best.hpp"
#include "core/calibration/solver.hpp"
#include "core/calibration/turn_heading.hpp"
#include "core/protocol/device_representation.hpp"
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

constexpr double kClosureDeg = 2.0;
constexpr double kTiltSdDeg = 0.5;

struct Trial {
  ImuModel model;
  CalibrationRun run;
  double true_turn_deg[3] = {360, 360, 360};
};

// `yaw_deg`: where the case's x axis points at the start (random when not given).
Trial table_turns(sensors::Hardware hw, uint64_t seed, std::optional<double> yaw_deg = std::nullopt) {
  Trial t{hw == sensors::Hardware::Shimmer3 ? sim::make_shimmer3_model(seed) : sim::make_shimmer2r_model(seed), {}, {}};
  ScenarioBuilder b(t.model, sim::device_info_for(t.model, hw, 51.2), SensorKind::Gyro, seed * 7 + 1);
  const double yaw = b.rng().uniform(0, 360);
  b.reposition(sim::face_up_attitude(Face::ZPlus, yaw_deg.value_or(yaw)));
  b.stationary(5.0);
  for (int axis = 0; axis < 3; ++axis) {
    t.true_turn_deg[axis] = 360.0 + (b.rng().uniform() < 0.5 ? -kClosureDeg : kClosureDeg);
    b.turn(axis, 4.0, kTiltSdDeg, 0.0, 1.0, t.true_turn_deg[axis]);
  }
  t.run = b.take_run();
  return t;
}

CalibrationRun without_mag(CalibrationRun run) {
  for (auto& s : run.steps) s.of(SensorKind::Mag) = SensorSeries{};
  return run;
}

// Per-axis scale error in % (calibration.md: the gain of a turn about each case axis).
Vec3 scale_errors_pct(const CalibrationParameters& est, const CalibrationParameters& truth) {
  const Mat3 e = est.gain_matrix().inverse() * truth.gain_matrix();
  Vec3 out;
  for (int i = 0; i < 3; ++i) out[i] = std::abs(e.col(i).norm() - 1.0) * 100.0;
  return out;
}

bool has_warning(const Solution& s, const std::string& code) {
  return std::any_of(s.warnings.begin(), s.warnings.end(), [&code](const Warning& w) { return w.code == code; });
}

enum class MagCase { Calibrated, Uncalibrated, None };

SolveContext context_for(const Trial& t, sensors::Hardware hw, MagCase c) {
  SolveContext ctx;
  const SensorKind ref = *alignment_reference_sensor(hw);
  ctx.alignment_reference = *t.model.truth(ref);
  if (hw == sensors::Hardware::Shimmer3) ctx.other_accel = *t.model.truth(SensorKind::LnAccel);
  if (c == MagCase::Calibrated) ctx.magnetometer = *t.model.truth(SensorKind::Mag);
  return ctx;
}

struct PerAxis {
  std::array<std::vector<double>, 3> err;
  std::vector<double> z_closure_sd;
  int refused = 0, with_source = 0;
  double rms(int k) const {
    double s = 0;
    for (double e : err[k]) s += e * e;
    return std::sqrt(s / double(std::max<std::size_t>(err[k].size(), 1)));
  }
};

PerAxis monte_carlo(sensors::Hardware hw, MagCase c, uint64_t seed0, int trials) {
  PerAxis out;
  for (int i = 0; i < trials; ++i) {
    const Trial t = table_turns(hw, seed0 + uint64_t(i));
    const CalibrationRun run = c == MagCase::None ? without_mag(t.run) : t.run;
    const auto sol = solve(run, Method::Best, context_for(t, hw, c));
    if (!sol) {
      ++out.refused;
      continue;
    }
    const Vec3 e = scale_errors_pct(sol->parameters, *t.model.truth(SensorKind::Gyro));
    for (int k = 0; k < 3; ++k) out.err[k].push_back(e[k]);
    if (sol->figure("closure_source_rotate-z")->value == 2.0) ++out.with_source;
    out.z_closure_sd.push_back(sol->figure("closure_rotate-z_sd_deg")->value);
  }
  return out;
}

void print(const char* hw, const char* what, const PerAxis& m) {
  std::printf("[best gyro mag] %s, %s, 2 deg closures, %zu trials: scale error RMS x %.4f %%, y %.4f %%, z %.4f %% "
              "(p95 z %.4f %%); magnetometer closure on %d; closure SD of z (median) %.3f deg\n",
              hw, what, m.err[2].size(), m.rms(0), m.rms(1), m.rms(2), percentile(m.err[2], 95), m.with_source,
              median(m.z_closure_sd));
}

TEST(BestGyroMag, CalibratedMagnetometerMeasuresTheVerticalTurn) {
  const auto m = monte_carlo(sensors::Hardware::Shimmer3, MagCase::Calibrated, 14000, 100);
  print("Shimmer3", "calibrated magnetometer", m);
  EXPECT_EQ(m.refused, 0);
  EXPECT_EQ(m.with_source, 100);
  for (int k = 0; k < 3; ++k) EXPECT_LE(m.rms(k), 0.1) << "axis " << k;
}

TEST(BestGyroMag, UncalibratedMagnetometerMeasuresTheVerticalTurnFromTheTurnItself) {
  const auto m = monte_carlo(sensors::Hardware::Shimmer3, MagCase::Uncalibrated, 14000, 100);
  print("Shimmer3", "uncalibrated magnetometer (circle from the turn)", m);
  EXPECT_EQ(m.refused, 0);
  EXPECT_EQ(m.with_source, 100);
  for (int k = 0; k < 3; ++k) EXPECT_LE(m.rms(k), 0.15) << "axis " << k;
}

TEST(BestGyroMag, WithoutAMagnetometerTheVerticalTurnKeepsItsClosure) {
  const auto none = monte_carlo(sensors::Hardware::Shimmer3, MagCase::None, 14000, 100);
  print("Shimmer3", "no magnetometer", none);
  EXPECT_EQ(none.refused, 0);
  EXPECT_EQ(none.with_source, 0);
  // Today's figure: the z closure stays in the scale (2 deg / 360 = 0.56 %), x and y are measured.
  EXPECT_GT(none.rms(2), 0.4);
  EXPECT_LE(none.rms(0), 0.1);
  EXPECT_LE(none.rms(1), 0.1);
}

TEST(BestGyroMag, Shimmer2rMagnetometerMountedRotatedToo) {
  for (MagCase c : {MagCase::Calibrated, MagCase::Uncalibrated}) {
    const auto m = monte_carlo(sensors::Hardware::Shimmer2r, c, 15000, 30);
    print("Shimmer2r", c == MagCase::Calibrated ? "calibrated magnetometer" : "uncalibrated magnetometer", m);
    EXPECT_EQ(m.refused, 0);
    EXPECT_EQ(m.with_source, 30);
    EXPECT_LE(m.rms(2), c == MagCase::Calibrated ? 0.1 : 0.15);
  }
}

TEST(BestGyroMag, TheMeasuredAngleAndItsUncertaintyAgreeWithTheTruth) {
  std::vector<double> z;
  for (int i = 0; i < 40; ++i) {
    const Trial t = table_turns(sensors::Hardware::Shimmer3, 16000 + uint64_t(i));
    for (MagCase c : {MagCase::Calibrated, MagCase::Uncalibrated}) {
      const auto sol = solve(t.run, Method::Best, context_for(t, sensors::Hardware::Shimmer3, c));
      ASSERT_TRUE(sol.ok()) << sol.error().message;
      const double measured = sol->figure("mag_turn_rotate-z_deg")->value;
      // The SD of the magnetometer's angle is in the description; the combined one is a figure.
      const double sd = sol->figure("closure_rotate-z_sd_deg")->value;
      z.push_back((measured - t.true_turn_deg[2]) / sd);
      EXPECT_LT(std::abs(measured - t.true_turn_deg[2]), 0.5) << "trial " << i;
      EXPECT_FALSE(has_warning(*sol, "closureUnobservable"));
      EXPECT_FALSE(has_warning(*sol, "magneticFieldDisturbed"));
    }
  }
  const double spread = testing::sample_sd(z);
  std::printf("[best gyro mag] magnetometer angle error / stated SD: SD %.2f over %zu turns\n", spread, z.size());
  // The stated SD neither hides the error nor buries the measurement (the tilt of the axis and
  // sample timing add a little the noise model does not have).
  EXPECT_LT(spread, 2.0);
  EXPECT_GT(spread, 0.4);
}

// The magnetometer's calibration as the device stores it (whole counts, alignment in
// hundredths) still measures the turn through it, every time: the plane's fitted tilt moves
// the centre the calibration implies by up to 1 % of the radius, which is no disturbance (the
// emulator's field along case x at the start, as `face D z+` leaves it, is where this showed).
TEST(BestGyroMag, AStoredMagnetometerCalibrationMeasuresEveryTurnThroughIt) {
  int through = 0;
  const int trials = 100;
  for (int i = 0; i < trials; ++i) {
    const Trial t = table_turns(sensors::Hardware::Shimmer3, 19000 + uint64_t(i), 0.0);
    auto ctx = context_for(t, sensors::Hardware::Shimmer3, MagCase::Calibrated);
    const auto stored =
        protocol::as_stored_on_device(*ctx.magnetometer, SensorKind::Mag, sensors::Hardware::Shimmer3, "Ga");
    ASSERT_TRUE(stored.ok()) << stored.error().message;
    ctx.magnetometer = *stored;
    const auto sol = solve(t.run, Method::Best, ctx);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    if (sol->figure("mag_through_calibration_rotate-z")->value == 1.0) ++through;
    EXPECT_LE(scale_errors_pct(sol->parameters, *t.model.truth(SensorKind::Gyro))[2], 0.15) << "trial " << i;
  }
  std::printf("[best gyro mag] stored magnetometer calibration: the turn measured through it in %d of %d trials\n",
              through, trials);
  EXPECT_EQ(through, trials);
}

// A datasheet "calibration" (offsets zero, hard iron unknown) does not fit the turn: the
// circle is fitted to the turn instead.
TEST(BestGyroMag, ACalibrationThatDoesNotFitTheTurnIsNotUsed) {
  const Trial t = table_turns(sensors::Hardware::Shimmer3, 17001);
  auto ctx = context_for(t, sensors::Hardware::Shimmer3, MagCase::Uncalibrated);
  ctx.magnetometer = *sensors::default_parameters(SensorKind::Mag, *t.run.device.chips.mag,
                                                  *t.run.device.range_of(SensorKind::Mag));
  const auto sol = solve(t.run, Method::Best, ctx);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  EXPECT_NE(sol->figure("closure_rotate-z_deg")->description.find("circle fitted"), std::string::npos);
  EXPECT_LT(scale_errors_pct(sol->parameters, *t.model.truth(SensorKind::Gyro))[2], 0.15);
}

// The field changes during the vertical turn (|m| by 3 %, or its dip by 1.7 deg, over the
// middle of the turn, or a shift that stays): the warning, and the result without the
// magnetometer, exactly.
TEST(BestGyroMag, ADisturbedFieldFallsBackToTheResultWithoutTheMagnetometer) {
  enum class Disturbance { Strength, Dip, Step };
  for (Disturbance d : {Disturbance::Strength, Disturbance::Dip, Disturbance::Step}) {
    for (MagCase c : {MagCase::Calibrated, MagCase::Uncalibrated}) {
      const Trial t = table_turns(sensors::Hardware::Shimmer3, 18000 + uint64_t(d));
      CalibrationRun run = t.run;
      const auto truth = *t.model.truth(SensorKind::Mag);
      const Mat3 gain = truth.gain_matrix();
      for (auto& step : run.steps) {
        if (step.step != "rotate-z") continue;
        auto& m = step.of(SensorKind::Mag);
        const double t0 = m.t_s.front(), t1 = m.t_s.back();
        for (std::size_t i = 0; i < m.size(); ++i) {
          const double f = (m.t_s[i] - t0) / (t1 - t0);
          // Bump over the turn (its middle 4 s of 6), or a ramp that stays through the still after.
          const double bump = d == Disturbance::Step ? std::clamp((f - 0.3) / 0.4, 0.0, 1.0)
                                                     : (f > 1.0 / 6 && f < 5.0 / 6 ? std::sin(kPi * (f - 1.0 / 6) * 1.5) : 0.0);
          const Vec3 u = to_vec3(m.raw[i]);
          Vec3 v = u;
          if (d == Disturbance::Dip)
            v = u + gain * Vec3(0, 0, 0.03 * bump * sim::Environment{}.field_gauss);  // case z is up
          else
            v = truth.offset + (1.0 + 0.03 * bump) * (u - truth.offset);
          for (int k = 0; k < 3; ++k) m.raw[i][k] = int32_t(std::lround(v[k]));
        }
      }
      const auto ctx = context_for(t, sensors::Hardware::Shimmer3, c);
      const auto disturbed = solve(run, Method::Best, ctx);
      const auto no_mag = solve(without_mag(run), Method::Best, ctx);
      ASSERT_TRUE(disturbed.ok()) << disturbed.error().message;
      ASSERT_TRUE(no_mag.ok()) << no_mag.error().message;
      EXPECT_TRUE(has_warning(*disturbed, "magneticFieldDisturbed")) << int(d) << " " << int(c);
      EXPECT_EQ(disturbed->figure("closure_source_rotate-z")->value, 0.0);
      EXPECT_EQ(disturbed->parameters.sensitivity, no_mag->parameters.sensitivity);
      EXPECT_EQ(disturbed->parameters.alignment, no_mag->parameters.alignment);
      EXPECT_EQ(disturbed->parameters.offset, no_mag->parameters.offset);
      for (const auto& w : disturbed->warnings)
        if (w.code == "magneticFieldDisturbed") std::printf("[best gyro mag] %s\n", w.message.c_str());
    }
  }
}

}  // namespace
}  // namespace shimmercal::calibration
