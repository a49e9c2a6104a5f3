#pragma once
// A token bucket: `rate_per_s` tokens a second, at most `burst` saved up. One per client
// connection limits its request rate (rateLimited). Thread-safe; time is passed in.
#include <chrono>
#include <cmath>
#include <algorithm>
#include <mutex>

namespace shimmercal::server {

class TokenBucket {
 public:
  using Clock = std::chrono::steady_clock;
  TokenBucket(double rate_per_s, double burst, Clock::time_point now = Clock::now())
      : rate_per_s_(rate_per_s), burst_(burst), tokens_(burst), last_(now) {}

  // Takes one token; false when none is left.
  bool try_take(Clock::time_point now = Clock::now()) {
    std::lock_guard lock(mutex_);
    const double elapsed_s = std::chrono::duration<double>(now - last_).count();
    if (elapsed_s > 0) {
      tokens_ = std::min(burst_, tokens_ + elapsed_s * rate_per_s_);
      last_ = now;
    }
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

  // Whole seconds until the next token (at least 1): an HTTP Retry-After.
  int retry_after_s(Clock::time_point now = Clock::now()) {
    std::lock_guard lock(mutex_);
    const double elapsed_s = std::chrono::duration<double>(now - last_).count();
    const double tokens = std::min(burst_, tokens_ + std::max(0.0, elapsed_s) * rate_per_s_);
    if (tokens >= 1.0 || rate_per_s_ <= 0) return 1;
    return std::max(1, static_cast<int>(std::ceil((1.0 - tokens) / rate_per_s_)));
  }

  double rate_per_s() const { return rate_per_s_; }
  double burst() const { return burst_; }

 private:
  std::mutex mutex_;
  double rate_per_s_;
  double burst_;
  double tokens_;
  Clock::time_point last_;
};

}  // namespace shimmercal::server
