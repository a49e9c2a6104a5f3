// Best-estimate solver timings (docs/performance.md, section "Best-estimate calibration").
// The fits run on synthetic Shimmer3 data (calibration.md §7.1); each benchmark times only
// the solver, the data is made once per benchmark.
#include <benchmark/benchmark.h>

#include "core/calibration/best.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/sim/scenario.hpp"

namespace shimmercal::calibration {
namespace {

using sim::ImuModel;
using sim::ScenarioBuilder;

// N magnetometer readings in random directions (2 LSB noise, soft iron, 670/600 LSB/Ga).
std::vector<Vec3> mag_points(int n) {
  ImuModel model = sim::make_shimmer3_model(3);
  (void)model.set_range(SensorKind::Mag, 3);
  sim::Rng rng(4);
  std::vector<Vec3> pts;
  sim::MotionState state;
  for (int i = 0; i < n; ++i) {
    state.world_from_case = rng.rotation();
    pts.push_back(to_vec3(*model.sense(SensorKind::Mag, state, rng)));
  }
  return pts;
}

// The magnetometer fit itself: Li-Griffiths algebraic start and geometric LM refinement.
void BM_MagEllipsoidFit(benchmark::State& st) {
  const auto pts = mag_points(int(st.range(0)));
  for (auto _ : st) {
    auto alg = fit_ellipsoid_algebraic(pts);
    auto fit = refine_ellipsoid(pts, *alg, EllipsoidModel::Full);
    benchmark::DoNotOptimize(fit);
  }
  st.SetLabel("algebraic + LM, N readings");
}
BENCHMARK(BM_MagEllipsoidFit)->Arg(1500)->Arg(10000)->Unit(benchmark::kMillisecond);

void BM_MagAlgebraicOnly(benchmark::State& st) {
  const auto pts = mag_points(int(st.range(0)));
  for (auto _ : st) benchmark::DoNotOptimize(fit_ellipsoid_algebraic(pts));
}
BENCHMARK(BM_MagAlgebraicOnly)->Arg(1500)->Arg(10000)->Unit(benchmark::kMillisecond);

// The whole magnetometer solver on a 30 s tumble (1536 readings) + 24 static poses.
void BM_SolveBestMag(benchmark::State& st) {
  ImuModel model = sim::make_shimmer3_model(5);
  (void)model.set_range(SensorKind::Mag, 3);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 6);
  b.tumble(30.0);
  for (int i = 0; i < int(st.range(0)); ++i) b.random_pose();
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  for (auto _ : st) benchmark::DoNotOptimize(solve_best(b.run(), ctx));
  st.SetLabel("tumble 30 s + static poses");
}
BENCHMARK(BM_SolveBestMag)->Arg(0)->Arg(24)->Unit(benchmark::kMillisecond);

// The accelerometer multi-pose fit on the 24 pose means (6 faces + 18 poses).
void BM_SolveBestAccel(benchmark::State& st) {
  ImuModel model = sim::make_shimmer3_model(7);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::LnAccel, 8);
  for (Face f : kAllFaces) b.face(f, 1.0);
  for (int i = 0; i < 18; ++i) b.random_pose();
  for (auto _ : st) benchmark::DoNotOptimize(solve_best(b.run()));
  st.SetLabel("24 static poses, 154 samples each");
}
BENCHMARK(BM_SolveBestAccel)->Unit(benchmark::kMillisecond);

// The gyroscope: 3 Shimmer turns + N turns between static poses.
void BM_SolveBestGyro(benchmark::State& st) {
  ImuModel model = sim::make_shimmer3_model(9);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 10);
  b.stationary(5.0);
  for (int axis = 0; axis < 3; ++axis) b.turn(axis, 4.0, 0.5, 2.0);
  if (st.range(0) > 0) b.turns_between_poses(int(st.range(0)));
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  for (auto _ : st) benchmark::DoNotOptimize(solve_best(b.run(), ctx));
  st.SetLabel("stationary + 3 turns + N turns between poses");
}
BENCHMARK(BM_SolveBestGyro)->Arg(0)->Arg(24)->Unit(benchmark::kMillisecond);

// The manual's procedure as the emulator plays it (rotate-z flat on the table, about the
// vertical), 2 deg closures: the vertical turn measured by the magnetometer. Arg 0: without the
// magnetometer (today's solve), 1: circle fitted to the turn, 2: through the magnetometer's
// calibration.
void BM_SolveBestGyroVerticalTurn(benchmark::State& st) {
  ImuModel model = sim::make_shimmer3_model(13);
  ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Gyro, 14);
  b.reposition(sim::face_up_attitude(Face::ZPlus, 30.0));
  b.stationary(5.0);
  for (int axis = 0; axis < 3; ++axis) b.turn(axis, 4.0, 0.5, 0.0, 1.0, axis == 1 ? 358.0 : 362.0);
  CalibrationRun run = b.take_run();
  if (st.range(0) == 0)
    for (auto& step : run.steps) step.of(SensorKind::Mag) = SensorSeries{};
  BestContext ctx;
  ctx.accel = *model.truth(SensorKind::LnAccel);
  if (st.range(0) == 2) ctx.mag = *model.truth(SensorKind::Mag);
  for (auto _ : st) benchmark::DoNotOptimize(solve_best(run, ctx));
  st.SetLabel(st.range(0) == 0 ? "no magnetometer" : st.range(0) == 1 ? "magnetometer, circle from the turn"
                                                                       : "magnetometer calibrated");
}
BENCHMARK(BM_SolveBestGyroVerticalTurn)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

// What a Monte-Carlo trial spends on making its data (for sizing the acceptance tests).
void BM_ScenarioMagTumble(benchmark::State& st) {
  ImuModel model = sim::make_shimmer3_model(11);
  for (auto _ : st) {
    ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 12);
    b.tumble(30.0);
    benchmark::DoNotOptimize(b.run());
  }
}
BENCHMARK(BM_ScenarioMagTumble)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace shimmercal::calibration

BENCHMARK_MAIN();
