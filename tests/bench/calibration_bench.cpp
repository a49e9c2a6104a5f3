// Calibration throughput and solver times (figures in docs/performance.md).
//   apply: calibrated 3-axis samples per second, batch paths (target >= 50 M/s on one core)
//   closed forms: Ferraris, gyro W Θ^-1, min/max sphere (target <= 5 us, without averaging)
//   whole Shimmer solvers on a run, including the averaging/integration of the samples
//   recording write/read of a 30 s magnetometer run
//   the stored parameters' joint choice per sensor (target < 2 ms, the whole solve's budget)
#include <benchmark/benchmark.h>

#include <vector>

#include "core/calibration/shimmer.hpp"
#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/sim/procedures.hpp"

namespace {

using namespace shimmercal;
using calibration::CalibrationParameters;
using calibration::Calibrator;
using sensors::SensorKind;

CalibrationParameters example_parameters() {
  CalibrationParameters p;
  p.offset = Vec3(2047, 2010, 2100);
  p.sensitivity = Vec3(83.5, 82.1, 84.0);
  p.alignment << 0.02, -1, 0.01, -1, 0.015, -0.01, 0.01, 0.03, -1;
  for (int i = 0; i < 3; ++i) p.alignment.row(i).normalize();
  return p;
}

std::vector<Raw3> raw_samples(std::size_t n) {
  sim::Rng rng(1);
  std::vector<Raw3> raw(n);
  for (auto& r : raw)
    for (auto& v : r) v = int32_t(rng.uniform(0, 4096));
  return raw;
}

void BM_ApplyRaw3(benchmark::State& state) {
  const auto cal = *Calibrator::create(example_parameters());
  const auto raw = raw_samples(std::size_t(state.range(0)));
  std::vector<Vec3> out(raw.size());
  for (auto _ : state) {
    cal.apply(raw, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * state.range(0));
}
BENCHMARK(BM_ApplyRaw3)->Arg(1024)->Arg(65536);

void BM_ApplyInterleaved(benchmark::State& state) {
  const auto cal = *Calibrator::create(example_parameters());
  const auto raw = raw_samples(std::size_t(state.range(0)));
  std::vector<double> in;
  for (const auto& r : raw) in.insert(in.end(), {double(r[0]), double(r[1]), double(r[2])});
  std::vector<double> out(in.size());
  for (auto _ : state) {
    cal.apply_interleaved(in, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * state.range(0));
}
BENCHMARK(BM_ApplyInterleaved)->Arg(1024)->Arg(65536);

void BM_ApplySingle(benchmark::State& state) {
  const auto cal = *Calibrator::create(example_parameters());
  const auto raw = raw_samples(1024);
  for (auto _ : state) {
    Vec3 acc = Vec3::Zero();
    for (const auto& r : raw) acc += cal.apply(r);
    benchmark::DoNotOptimize(acc);
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * 1024);
}
BENCHMARK(BM_ApplySingle);

void BM_FerrarisClosedForm(benchmark::State& state) {
  const auto p = example_parameters();
  std::array<Vec3, 6> means;
  for (std::size_t i = 0; i < 6; ++i)
    means[i] = p.gain_matrix() * (calibration::face_up_vector(calibration::kAllFaces[i]) * 9.81) + p.offset;
  for (auto _ : state) {
    auto r = calibration::ferraris_from_face_means(means, 9.81);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_FerrarisClosedForm);

void BM_GyroClosedForm(benchmark::State& state) {
  const auto p = example_parameters();
  const Mat3 w = p.gain_matrix() * calibration::shimmer_turns_deg();
  for (auto _ : state) {
    auto r = calibration::gyro_from_integrals(p.offset, w, calibration::shimmer_turns_deg());
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_GyroClosedForm);

void BM_MinMaxSphere(benchmark::State& state) {
  const auto raw = raw_samples(1536);  // a 30 s rotation at 51.2 Hz
  for (auto _ : state) {
    auto s = calibration::min_max_sphere(raw);
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(int64_t(state.iterations()) * 1536);
}
BENCHMARK(BM_MinMaxSphere);

calibration::CalibrationRun procedure_run(SensorKind sensor) {
  return sim::shimmer_procedure(sim::make_shimmer3_model(1), sensors::Hardware::Shimmer3, sensor, 2).take_run();
}

// Whole run: per-step averaging / integration, checks, closed form and quality figures.
void BM_SolveShimmerRun(benchmark::State& state) {
  const auto sensor = static_cast<SensorKind>(state.range(0));
  const auto run = procedure_run(sensor);
  state.SetLabel(std::string(sensors::sensor_api_name(sensor)));
  for (auto _ : state) {
    auto r = calibration::solve(run, calibration::Method::Shimmer);
    if (!r) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_SolveShimmerRun)
    ->Arg(int(SensorKind::LnAccel))
    ->Arg(int(SensorKind::Gyro))
    ->Arg(int(SensorKind::Mag))
    ->Unit(benchmark::kMicrosecond);

void BM_WriteRecording(benchmark::State& state) {
  const auto run = procedure_run(SensorKind::Mag);
  std::size_t bytes = 0;
  for (auto _ : state) {
    const std::string text = formats::write_recording(run);
    bytes = text.size();
    benchmark::DoNotOptimize(text.data());
  }
  state.SetBytesProcessed(int64_t(state.iterations() * bytes));
}
BENCHMARK(BM_WriteRecording)->Unit(benchmark::kMillisecond);

void BM_ReadRecording(benchmark::State& state) {
  const std::string text = formats::write_recording(procedure_run(SensorKind::Mag));
  for (auto _ : state) {
    auto r = formats::read_recording(text);
    benchmark::DoNotOptimize(r);
  }
  state.SetBytesProcessed(int64_t(state.iterations() * text.size()));
}
BENCHMARK(BM_ReadRecording)->Unit(benchmark::kMillisecond);

// The joint choice of the device's integers (protocol::choose_device_representation) for the
// emulator's true parameters of each sensor: the finest lattice is the gyroscope at 250 deg/s
// (131 counts per deg/s in hundredths). Argument: sensor, and the gyroscope's range code.
void BM_ChooseDeviceRepresentation(benchmark::State& state) {
  const auto sensor = static_cast<SensorKind>(state.range(0));
  sim::ImuModel model = sim::make_shimmer3_model(1);
  if (sensor == SensorKind::Gyro) (void)model.set_range(sensor, uint8_t(state.range(1)));
  const CalibrationParameters truth = *model.truth(sensor);
  const double magnitude = protocol::typical_magnitude(sensor, "local");
  state.SetLabel(std::string(sensors::sensor_api_name(sensor)));
  for (auto _ : state) {
    auto r = protocol::choose_device_representation(truth, sensor, sensors::Hardware::Shimmer3, magnitude);
    if (!r) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_ChooseDeviceRepresentation)
    ->Args({int(SensorKind::LnAccel), 0})
    ->Args({int(SensorKind::WrAccel), 0})
    ->Args({int(SensorKind::Gyro), 0})
    ->Args({int(SensorKind::Gyro), 1})
    ->Args({int(SensorKind::Mag), 0})
    ->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
