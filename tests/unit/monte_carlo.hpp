#pragma once
// Summary statistics for the seeded Monte-Carlo acceptance tests (calibration.md conventions:
// "RMS" = median over trials of a per-trial RMS, "p95-max" = 95th percentile over trials of
// the per-trial worst case).
#include <algorithm>
#include <cmath>
#include <vector>

namespace shimmercal::testing {

inline double percentile(std::vector<double> v, double pct) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = pct / 100.0 * double(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - double(lo));
}
inline double median(const std::vector<double>& v) { return percentile(v, 50.0); }
inline double sample_sd(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  double m = 0;
  for (double x : v) m += x;
  m /= double(v.size());
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size() - 1));
}
inline double mean(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m += x;
  return v.empty() ? 0.0 : m / double(v.size());
}

}  // namespace shimmercal::testing
