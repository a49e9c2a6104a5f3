// Cost of the guided procedures per sample (docs/performance.md, section "Procedures"): what a
// daemon pays to run one calibration step on one device's stream. The samples are made once
// (a simulated Shimmer3 at 1024 Hz); each iteration runs a fresh procedure over all of them.
#include <benchmark/benchmark.h>

#include <vector>

#include "core/procedure/procedures.hpp"
#include "core/sim/sampler.hpp"
#include "core/sim/scenario.hpp"

namespace shimmercal::procedure {
namespace {

constexpr double kRateHz = 1024.0;

struct Stream {
  calibration::DeviceInfo device;
  std::vector<calibration::ImuSample> samples;
};

// `still_s` at rest, then `motion` (queued on the model), sampled for `seconds` in total.
template <class Motion>
Stream make_stream(double seconds, Motion motion) {
  const sim::ImuModel model = sim::make_shimmer3_model(5);
  Stream s{sim::device_info_for(model, sensors::Hardware::Shimmer3, kRateHz), {}};
  sim::MotionModel m;
  sim::Rng rng(6);
  sim::ImuSampler sampler(kRateHz);
  motion(m);
  const auto n = static_cast<std::size_t>(seconds * kRateHz);
  s.samples.reserve(n);
  for (std::size_t i = 0; i < n; ++i) s.samples.push_back(sampler.next(m, model, rng));
  return s;
}

// Runs a fresh procedure over the stream: begin `step`, feed every sample, end the step if it
// has not ended by itself.
void run(benchmark::State& st, const Stream& stream, SensorKind sensor, const char* step,
         const ProcedureOptions& options = {}) {
  std::size_t events = 0;
  for (auto _ : st) {
    auto p = make_procedure(sensor, stream.device, options);
    (void)(*p)->begin_step(step);
    for (const auto& s : stream.samples) (*p)->feed(s);
    if ((*p)->active_step()) (void)(*p)->end_step(step);
    events += (*p)->take_events().size();
    benchmark::DoNotOptimize(events);
  }
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(stream.samples.size()));
}

// A face step: stillness detection, face judgement, capture (the device stays still, so the
// step completes after 2.5 s and the rest of the 10 s is the detector alone).
void BM_FaceStep(benchmark::State& st) {
  static const Stream stream = make_stream(10.0, [](sim::MotionModel& m) { m.hold(10.0); });
  run(st, stream, SensorKind::LnAccel, "z+");
}
BENCHMARK(BM_FaceStep)->Unit(benchmark::kMillisecond);

// A gyroscope turn: 1 s still, a 4 s turn about x, 2 s still (auto-ends).
void BM_TurnStep(benchmark::State& st) {
  static const Stream stream = make_stream(7.0, [](sim::MotionModel& m) {
    m.hold(1.0);
    m.turn(Vec3::UnitX(), 360.0, 4.0);
  });
  run(st, stream, SensorKind::Gyro, "rotate-x");
}
BENCHMARK(BM_TurnStep)->Unit(benchmark::kMillisecond);

// The magnetometer rotation: 30 s tumble with live sphere fits and coverage every 0.5 s (with
// auto-end off, so every sample is processed).
void BM_SphereStep(benchmark::State& st) {
  static const Stream stream = make_stream(30.0, [](sim::MotionModel& m) { m.tumble(30.0, 7, 90.0); });
  ProcedureOptions o;
  o.auto_end = false;
  run(st, stream, SensorKind::Mag, "rotate-xyz", o);
}
BENCHMARK(BM_SphereStep)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace shimmercal::procedure

BENCHMARK_MAIN();
