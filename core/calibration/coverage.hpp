#pragma once
// How well a set of directions covers the sphere: the data-distribution check of sphere
// calibrations (a low fit residual says nothing about coverage, calibration.md §4).
//
// The grid has 100 equal-area bins: 10 bands of equal height in z (Archimedes: equal height
// means equal area) times 10 sectors of longitude. Pole gaps are the smallest angle between
// any direction and each of the six axis directions ±x, ±y, ±z.
#include <array>
#include <string>
#include <vector>

#include "core/util/math.hpp"

namespace shimmercal::calibration {

class SphereCoverage {
 public:
  static constexpr int kBands = 10;
  static constexpr int kSectors = 10;
  static constexpr int kBins = kBands * kSectors;

  SphereCoverage();
  void add(const Vec3& direction);  // any length > 0; zero or non-finite vectors are ignored

  static int bin_of(const Vec3& unit);
  int count(int bin) const { return counts_[std::size_t(bin)]; }
  std::size_t samples() const { return samples_; }
  // Fraction of bins holding at least one direction, in %.
  double covered_pct() const;
  // Empty bins + 0.2 x bins with a single direction (0 = perfect, 100 = nothing): the score of
  // calibration.md §7 on this grid.
  double gap_score() const;
  // Smallest angle (deg) between the directions and +x, -x, +y, -y, +z, -z (180 when empty).
  const std::array<double, 6>& pole_gap_deg() const { return pole_gap_deg_; }

 private:
  std::array<int, kBins> counts_{};
  std::array<double, 6> pole_cos_{};  // largest cosine to each pole seen so far
  std::array<double, 6> pole_gap_deg_{};
  std::size_t samples_ = 0;
};

// "+x", "-x", ... for pole index 0..5.
std::string pole_name(int pole);

}  // namespace shimmercal::calibration
