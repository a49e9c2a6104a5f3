#pragma once
// Stillness detection for continuous captures.
//
// StillnessDetector is a streaming classifier fed one sample at a time (device time, raw
// accelerometer and optionally raw gyroscope counts). It keeps the samples of the last
// `window_s` seconds and compares their per-axis variance, summed over the axes, with the
// noise variance of the same sensor:
//   ratio = max over sensors of  sum_axes var_window / sum_axes var_noise
// The window is "quiet" when it spans its full length and ratio < quiet_factor. The state
// turns Still on a quiet window and back to Moving only when ratio > moving_factor, so it
// does not flicker near the threshold (hysteresis). The noise is given, or learnt from the
// first `learn_s` seconds (which must then be still), or starts from a prior (datasheet
// noise, datasheet_noise()) and is replaced by the noise measured over the first `learn_s`
// seconds the detector judges still (with_prior). Windows are in seconds, so any sample
// rate behaves the same; sums are kept in integers, so results are exact and deterministic
// however long the stream runs.
//
// segment_still_intervals() runs the detector over a recorded capture and returns the still
// stretches: the union of all quiet windows, trimmed by a guard at both ends (the detector
// reacts a few samples after motion starts) and without stretches shorter than a minimum.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include "core/calibration/run.hpp"
#include "core/util/math.hpp"

namespace shimmercal::calibration {

// Per-axis sample variance at rest, counts².
struct NoiseLevels {
  Vec3 accel = Vec3::Zero();
  std::optional<Vec3> gyro;
};

struct StillnessConfig {
  double window_s = 0.5;              // variance window
  double learn_s = 1.0;               // noise learnt from the first learn_s seconds (if not given)
  double quiet_factor = 2.5;          // window variance below this many times the noise: quiet
  double moving_factor = 5.0;         // above this many times the noise: moving
  double noise_floor_counts2 = 0.25;  // per axis, so quantisation alone never reads as motion
};

class StillnessDetector {
 public:
  enum class State : uint8_t { Learning, Moving, Still };

  explicit StillnessDetector(StillnessConfig config = {}, std::optional<NoiseLevels> noise = std::nullopt);
  // Starts from `prior` (an upper bound of the noise at rest, e.g. datasheet_noise()) and
  // replaces it, once, by the noise measured over the first learn_s seconds of Still state,
  // kept between the noise floor and the prior.
  static StillnessDetector with_prior(const NoiseLevels& prior, StillnessConfig config = {});

  // One sample; `gyro` may be null, but must then be null for every sample (the first sample
  // decides whether the gyroscope takes part). Timestamps must not decrease.
  State feed(double t_s, const Raw3& accel, const Raw3* gyro = nullptr);
  void reset();  // forget the samples (a given noise is kept, a learnt one too)

  State state() const { return state_; }
  bool still() const { return state_ == State::Still; }
  bool window_quiet() const { return quiet_; }
  // True once a full window has been judged. Before, a detector with a given noise (or a
  // prior) reads Moving only because it has not seen enough yet, not because it saw motion.
  bool judged() const { return window_complete_ && state_ != State::Learning; }
  double ratio() const { return ratio_; }                  // test statistic of the last window
  std::size_t window_samples() const { return window_.size(); }
  double window_begin_s() const { return window_.empty() ? 0.0 : window_.front().t_s; }
  const std::optional<NoiseLevels>& noise() const { return noise_; }
  // True once the noise in use was measured on this stream (learnt from the start, or the
  // prior replaced); false while a given noise or the prior is in use.
  bool noise_measured() const { return measured_; }
  const StillnessConfig& config() const { return config_; }

 private:
  struct Sample {
    double t_s;
    std::array<int64_t, 6> v;  // accel xyz, gyro xyz, relative to the first sample
  };
  struct Sums {
    std::array<int64_t, 6> s{}, s2{};
    int64_t n = 0;
    void add(const std::array<int64_t, 6>& v, int sign);
    double variance(int axis) const;
  };
  void evaluate();
  void refine_prior(const Sample& s);
  NoiseLevels measured(const Sums& sums) const;

  StillnessConfig config_;
  std::optional<NoiseLevels> noise_;
  State state_ = State::Learning;
  bool use_gyro_ = false;
  bool started_ = false;
  bool window_complete_ = false;
  bool quiet_ = false;
  bool refine_prior_ = false;  // with_prior: the first still period replaces the noise
  bool measured_ = false;
  double still_since_s_ = 0;
  double ratio_ = 0;
  double t_first_s_ = 0;
  std::array<int64_t, 6> reference_{};
  std::deque<Sample> window_;
  Sums window_sums_, learn_sums_;  // learn_sums_: the learning period, or the still period (prior)
};

// A still stretch of one capture: samples [begin, end) and their device times.
struct StillInterval {
  std::size_t begin = 0, end = 0;
  double t_begin_s = 0, t_end_s = 0;
  std::size_t size() const { return end - begin; }
  double duration_s() const { return t_end_s - t_begin_s; }
};

struct SegmentationConfig {
  StillnessConfig detector;
  double guard_s = 0.1;         // trimmed from both ends of each stretch
  double min_duration_s = 0.5;  // shorter stretches (after trimming) are dropped
};

// Noise variances (counts², per axis) from the datasheet rest-noise bounds
// (sensors::SensorChip::rest_noise_sd) of `primary` and, when given, `secondary` (e.g. an
// accelerometer and the gyroscope) at their recorded ranges: the prior of
// StillnessDetector::with_prior. nullopt when a chip, range or bound is unknown.
std::optional<NoiseLevels> datasheet_noise(const DeviceInfo& device, SensorKind primary,
                                           std::optional<SensorKind> secondary = std::nullopt);

// Per-axis sample variance of samples [begin, end) (zero when fewer than two).
NoiseLevels noise_of(const SensorSeries& accel, const SensorSeries* gyro, std::size_t begin, std::size_t end);

// Noise of the quietest `duration_s` stretch of a capture (by the gyroscope when present, it
// sees motion first, else the accelerometer); nullopt when the capture is shorter.
std::optional<NoiseLevels> quietest_noise(const SensorSeries& accel, const SensorSeries* gyro, double duration_s);

// Still stretches of a capture. `gyro` is used when it has as many samples as `accel`. The
// noise is `noise` when given, else that of the quietest `detector.learn_s` stretch.
std::vector<StillInterval> segment_still_intervals(const SensorSeries& accel, const SensorSeries* gyro,
                                                   const SegmentationConfig& config = {},
                                                   std::optional<NoiseLevels> noise = std::nullopt);

}  // namespace shimmercal::calibration
