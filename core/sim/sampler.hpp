#pragma once
// Samples a simulated device at its streaming rate: the motion is advanced to each sample
// instant (k / rate exactly, so long runs do not accumulate rounding) and every sensor of the
// model is read. The synthetic runs (ScenarioBuilder) and the procedure tests share it.
#include <cstdint>

#include "core/calibration/run.hpp"
#include "core/sim/imu_model.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/random.hpp"

namespace shimmercal::sim {

class ImuSampler {
 public:
  explicit ImuSampler(double rate_hz) : rate_hz_(rate_hz) {}

  // Advances to the next sample instant and reads every sensor the model has.
  calibration::ImuSample next(MotionModel& motion, const ImuModel& model, Rng& rng);
  // Advances to the next sample instant without reading (no random numbers drawn).
  void skip(MotionModel& motion);

  double rate_hz() const { return rate_hz_; }
  uint64_t samples() const { return index_; }

 private:
  double rate_hz_;
  uint64_t index_ = 0;
};

}  // namespace shimmercal::sim
