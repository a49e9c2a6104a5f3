// solve_best handles every sensor of every hardware, and related runs work together: the
// accelerometer run feeds the gyroscope's gravity and the magnetometer's alignment.
#include <gtest/gtest.h>

#include "core/calibration/best.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/scenario.hpp"

namespace shimmercal::calibration {
namespace {

using sim::ScenarioBuilder;

TEST(SolveBest, AShimmer2rSessionCalibratesEverySensor) {
  sim::ImuModel model = sim::make_shimmer2r_model(7);
  const auto info = sim::device_info_for(model, sensors::Hardware::Shimmer2r, 51.2);
  ScenarioBuilder acc(model, info, SensorKind::LnAccel, 1);
  for (Face f : kAllFaces) acc.face(f, 0.5);
  for (int i = 0; i < 12; ++i) acc.random_pose();
  ScenarioBuilder gyr(model, info, SensorKind::Gyro, 2);
  gyr.stationary(5.0);
  gyr.turns_between_poses(16);
  ScenarioBuilder mag(model, info, SensorKind::Mag, 3);
  mag.tumble(30.0);
  for (int i = 0; i < 12; ++i) mag.random_pose();
  const CalibrationRun acc_run = acc.take_run(), gyr_run = gyr.take_run(), mag_run = mag.take_run();

  BestContext ctx;
  ctx.related_runs = {&acc_run, &gyr_run, &mag_run};
  sim::Rng rng(4);

  auto a = solve_best(acc_run, ctx);
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_EQ(a->method, Method::Best);
  EXPECT_EQ(a->sensor, SensorKind::LnAccel);
  EXPECT_GE(a->figure("related_pose_count")->value, 17.0 + 12.0);
  EXPECT_LT(sim::vector_errors(a->parameters, *model.truth(SensorKind::LnAccel), kStandardGravity, 500, rng)
                .norm_pct.rms,
            0.05);

  ctx.accel = a->parameters;  // as the dispatch will pass it once the accelerometer is done
  auto g = solve_best(gyr_run, ctx);
  ASSERT_TRUE(g.ok()) << g.error().message;
  EXPECT_EQ(g->output_unit, "deg/s");
  EXPECT_LT(sim::gyro_errors(g->parameters, *model.truth(SensorKind::Gyro), 100, rng).scale_rms_pct, 0.1);

  auto m = solve_best(mag_run, ctx);
  ASSERT_TRUE(m.ok()) << m.error().message;
  EXPECT_EQ(m->output_unit, "local");
  EXPECT_GE(m->figure("alignment_pose_count")->value, 12.0);
  EXPECT_LT(sim::vector_errors(m->parameters, *model.truth(SensorKind::Mag), 0.49, 500, rng, true).norm_pct.rms, 0.2);
}

TEST(SolveBest, EveryResultIsFiniteAndEveryFailureExplained) {
  // Runs with nothing useful in them: refused with a code, message and hint, never NaN.
  sim::ImuModel model = sim::make_shimmer3_model(8);
  const auto info = sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2);
  for (SensorKind s : sensors::kAllSensorKinds) {
    ScenarioBuilder b(model, info, s, 5);
    b.stationary(2.0);
    auto sol = solve_best(b.run());
    ASSERT_FALSE(sol.ok()) << sensors::sensor_api_name(s);
    EXPECT_FALSE(sol.error().code.empty());
    EXPECT_FALSE(sol.error().message.empty());
    EXPECT_FALSE(sol.error().hint.empty()) << sol.error().code;
  }
}

}  // namespace
}  // namespace shimmercal::calibration
