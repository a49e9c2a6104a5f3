#include "core/calibration/still_intervals.hpp"

#include "core/calibration/captures.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace shimmercal::calibration {

void StillnessDetector::Sums::add(const std::array<int64_t, 6>& v, int sign) {
  for (std::size_t i = 0; i < 6; ++i) {
    s[i] += sign * v[i];
    s2[i] += sign * v[i] * v[i];
  }
  n += sign;
}

double StillnessDetector::Sums::variance(int axis) const {
  if (n < 2) return 0.0;
  const auto a = std::size_t(axis);
  // n Σx² - (Σx)² is exact in 64 bits for windows of up to ~10^5 samples of 16-bit data
  // taken relative to the first sample.
  const int64_t num = n * s2[a] - s[a] * s[a];
  return double(num) / (double(n) * double(n - 1));
}

StillnessDetector::StillnessDetector(StillnessConfig config, std::optional<NoiseLevels> noise)
    : config_(config), noise_(std::move(noise)) {
  if (noise_) state_ = State::Moving;
}

StillnessDetector StillnessDetector::with_prior(const NoiseLevels& prior, StillnessConfig config) {
  StillnessDetector d(config, prior);
  d.refine_prior_ = true;
  return d;
}

void StillnessDetector::reset() {
  window_.clear();
  window_sums_ = {};
  learn_sums_ = {};
  started_ = false;
  window_complete_ = false;
  quiet_ = false;
  ratio_ = 0;
  state_ = noise_ ? State::Moving : State::Learning;
}

StillnessDetector::State StillnessDetector::feed(double t_s, const Raw3& accel, const Raw3* gyro) {
  if (!started_) {
    started_ = true;
    use_gyro_ = gyro != nullptr;
    t_first_s_ = t_s;
    for (std::size_t i = 0; i < 3; ++i) {
      reference_[i] = accel[i];
      reference_[3 + i] = gyro ? (*gyro)[i] : 0;
    }
  }
  Sample s{t_s, {}};
  for (std::size_t i = 0; i < 3; ++i) {
    s.v[i] = int64_t(accel[i]) - reference_[i];
    s.v[3 + i] = (use_gyro_ && gyro) ? int64_t((*gyro)[i]) - reference_[3 + i] : 0;
  }
  window_.push_back(s);
  window_sums_.add(s.v, +1);
  // The window holds the samples of the last window_s seconds; once a sample has left it,
  // the window spans its full length.
  while (!window_.empty() && window_.front().t_s <= t_s - config_.window_s) {
    window_sums_.add(window_.front().v, -1);
    window_.pop_front();
    window_complete_ = true;
  }

  if (state_ == State::Learning) {
    learn_sums_.add(s.v, +1);
    if (t_s - t_first_s_ >= config_.learn_s && learn_sums_.n >= 2) {
      noise_ = measured(learn_sums_);
      measured_ = true;
      state_ = State::Moving;
    }
  }
  if (state_ != State::Learning) evaluate();
  if (refine_prior_ && !measured_) refine_prior(s);
  return state_;
}

NoiseLevels StillnessDetector::measured(const Sums& sums) const {
  NoiseLevels n;
  for (int i = 0; i < 3; ++i) n.accel[i] = sums.variance(i);
  if (use_gyro_) {
    Vec3 g;
    for (int i = 0; i < 3; ++i) g[i] = sums.variance(3 + i);
    n.gyro = g;
  }
  return n;
}

void StillnessDetector::refine_prior(const Sample& s) {
  if (state_ != State::Still) {
    learn_sums_ = {};
    return;
  }
  if (learn_sums_.n == 0) still_since_s_ = s.t_s;
  learn_sums_.add(s.v, +1);
  if (s.t_s - still_since_s_ < config_.learn_s || learn_sums_.n < 2) return;
  // Between the floor (quantisation is no motion) and the prior (an upper bound at rest: a
  // still period noisier than that was slow motion the prior's thresholds let through).
  const NoiseLevels m = measured(learn_sums_);
  const double floor = config_.noise_floor_counts2;
  for (int i = 0; i < 3; ++i) noise_->accel[i] = std::clamp(m.accel[i], floor, noise_->accel[i]);
  if (noise_->gyro && m.gyro)
    for (int i = 0; i < 3; ++i) (*noise_->gyro)[i] = std::clamp((*m.gyro)[i], floor, (*noise_->gyro)[i]);
  measured_ = true;
  learn_sums_ = {};
}

void StillnessDetector::evaluate() {
  const double floor = config_.noise_floor_counts2;
  auto sensor_ratio = [&](int first, const Vec3& noise) {
    double w = 0, n = 0;
    for (int i = 0; i < 3; ++i) {
      w += window_sums_.variance(first + i);
      n += std::max(noise[i], floor);
    }
    return w / n;
  };
  ratio_ = sensor_ratio(0, noise_->accel);
  if (use_gyro_ && noise_->gyro) ratio_ = std::max(ratio_, sensor_ratio(3, *noise_->gyro));
  quiet_ = window_complete_ && ratio_ < config_.quiet_factor;
  if (quiet_) state_ = State::Still;
  else if (ratio_ > config_.moving_factor) state_ = State::Moving;
}

std::optional<NoiseLevels> datasheet_noise(const DeviceInfo& device, SensorKind primary,
                                           std::optional<SensorKind> secondary) {
  auto variance = [&device](SensorKind sensor) -> std::optional<Vec3> {
    const auto ds = datasheet_for(device, sensor);
    if (!ds || !ds->table->rest_noise_sd) return std::nullopt;
    const Vec3 sd_counts = ds->defaults().sensitivity * *ds->table->rest_noise_sd;
    return Vec3(sd_counts.cwiseAbs2());
  };
  const auto a = variance(primary);
  if (!a) return std::nullopt;
  NoiseLevels n{*a, std::nullopt};
  if (secondary) {
    n.gyro = variance(*secondary);
    if (!n.gyro) return std::nullopt;
  }
  return n;
}

NoiseLevels noise_of(const SensorSeries& accel, const SensorSeries* gyro, std::size_t begin, std::size_t end) {
  auto var = [begin, end](const SensorSeries& s) {
    Vec3 mean = Vec3::Zero(), m2 = Vec3::Zero();
    const std::size_t e = std::min(end, s.size());
    if (e <= begin + 1) return Vec3(Vec3::Zero());
    for (std::size_t i = begin; i < e; ++i) mean += to_vec3(s.raw[i]);
    mean /= double(e - begin);
    for (std::size_t i = begin; i < e; ++i) m2 += (to_vec3(s.raw[i]) - mean).cwiseAbs2();
    return Vec3(m2 / double(e - begin - 1));
  };
  NoiseLevels n;
  n.accel = var(accel);
  if (gyro && gyro->size() == accel.size()) n.gyro = var(*gyro);
  return n;
}

std::optional<NoiseLevels> quietest_noise(const SensorSeries& accel, const SensorSeries* gyro, double duration_s) {
  const bool with_gyro = gyro && gyro->size() == accel.size();
  const SensorSeries& probe = with_gyro ? *gyro : accel;
  const std::size_t n = probe.size();
  if (n < 3 || probe.t_s.back() - probe.t_s.front() < duration_s) return std::nullopt;
  // Sliding window of duration_s over the probe sensor with running sums (relative to the
  // first sample for precision); keep the start of the quietest window.
  const Vec3 ref = to_vec3(probe.raw[0]);
  Vec3 s = Vec3::Zero(), s2 = Vec3::Zero();
  std::size_t lo = 0, best_lo = 0, best_hi = 0;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t hi = 0; hi < n; ++hi) {
    const Vec3 v = to_vec3(probe.raw[hi]) - ref;
    s += v;
    s2 += v.cwiseAbs2();
    while (probe.t_s[hi] - probe.t_s[lo] > duration_s) {
      const Vec3 w = to_vec3(probe.raw[lo]) - ref;
      s -= w;
      s2 -= w.cwiseAbs2();
      ++lo;
    }
    const double cnt = double(hi - lo + 1);
    if (probe.t_s[hi] - probe.t_s[lo] < duration_s * 0.95 || cnt < 3) continue;
    const double total = (s2 - s.cwiseAbs2() / cnt).sum() / (cnt - 1);
    if (total < best) {
      best = total;
      best_lo = lo;
      best_hi = hi + 1;
    }
  }
  if (!std::isfinite(best)) return std::nullopt;
  return noise_of(accel, with_gyro ? gyro : nullptr, best_lo, best_hi);
}

std::vector<StillInterval> segment_still_intervals(const SensorSeries& accel, const SensorSeries* gyro,
                                                   const SegmentationConfig& config,
                                                   std::optional<NoiseLevels> noise) {
  std::vector<StillInterval> out;
  const std::size_t n = accel.size();
  if (n < 2) return out;
  const bool with_gyro = gyro && gyro->size() == n;
  if (!noise) noise = quietest_noise(accel, with_gyro ? gyro : nullptr, config.detector.learn_s);
  if (!noise) return out;
  if (!with_gyro) noise->gyro.reset();

  StillnessDetector det(config.detector, noise);
  // Union of the quiet windows as sample runs [run_begin, run_end).
  std::vector<std::pair<std::size_t, std::size_t>> runs;
  for (std::size_t i = 0; i < n; ++i) {
    det.feed(accel.t_s[i], accel.raw[i], with_gyro ? &gyro->raw[i] : nullptr);
    if (!det.window_quiet()) continue;
    const std::size_t first = i + 1 - det.window_samples();
    // Overlapping windows join; merely adjacent ones do not (no quiet window spans the change).
    if (!runs.empty() && first < runs.back().second) runs.back().second = i + 1;
    else runs.emplace_back(first, i + 1);
  }
  for (const auto& [b, e] : runs) {
    const double t0 = accel.t_s[b] + config.guard_s;
    const double t1 = accel.t_s[e - 1] - config.guard_s;
    std::size_t bi = b, ei = e;
    while (bi < ei && accel.t_s[bi] < t0) ++bi;
    while (ei > bi && accel.t_s[ei - 1] > t1) --ei;
    if (ei <= bi + 1) continue;
    StillInterval iv{bi, ei, accel.t_s[bi], accel.t_s[ei - 1]};
    if (iv.duration_s() + 1e-9 < config.min_duration_s) continue;
    out.push_back(iv);
  }
  return out;
}

}  // namespace shimmercal::calibration
