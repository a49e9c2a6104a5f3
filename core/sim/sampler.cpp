#include "core/sim/sampler.hpp"

namespace shimmercal::sim {

void ImuSampler::skip(MotionModel& motion) {
  const double t_next = double(index_ + 1) * (1.0 / rate_hz_);
  motion.advance(t_next - motion.state().t_s);
  ++index_;
}

calibration::ImuSample ImuSampler::next(MotionModel& motion, const ImuModel& model, Rng& rng) {
  skip(motion);
  calibration::ImuSample sample;
  sample.t_s = motion.state().t_s;
  for (SensorKind s : sensors::kAllSensorKinds)
    if (model.has(s)) sample.of(s) = model.sense(s, motion.state(), rng);
  return sample;
}

}  // namespace shimmercal::sim
