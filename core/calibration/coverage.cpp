#include "core/calibration/coverage.hpp"

#include <algorithm>
#include <cmath>

namespace shimmercal::calibration {

SphereCoverage::SphereCoverage() {
  pole_cos_.fill(-2.0);
  pole_gap_deg_.fill(180.0);
}

int SphereCoverage::bin_of(const Vec3& u) {
  const int band = std::clamp(int(std::floor((u.z() + 1.0) * 0.5 * kBands)), 0, kBands - 1);
  const double lon = std::atan2(u.y(), u.x()) + kPi;  // 0 .. 2 pi
  const int sector = std::clamp(int(std::floor(lon / (2 * kPi) * kSectors)), 0, kSectors - 1);
  return band * kSectors + sector;
}

void SphereCoverage::add(const Vec3& direction) {
  const double len = direction.norm();
  if (!(len > 0) || !std::isfinite(len)) return;
  const Vec3 u = direction / len;
  ++counts_[std::size_t(bin_of(u))];
  ++samples_;
  for (int p = 0; p < 6; ++p) {
    const double c = (p % 2 == 0 ? 1.0 : -1.0) * u[p / 2];
    if (c > pole_cos_[std::size_t(p)]) {
      pole_cos_[std::size_t(p)] = c;
      pole_gap_deg_[std::size_t(p)] = std::acos(std::clamp(c, -1.0, 1.0)) * kDegPerRad;
    }
  }
}

double SphereCoverage::covered_pct() const {
  const auto covered = std::count_if(counts_.begin(), counts_.end(), [](int c) { return c > 0; });
  return 100.0 * double(covered) / kBins;
}

double SphereCoverage::gap_score() const {
  double s = 0;
  for (int c : counts_) s += c == 0 ? 1.0 : (c == 1 ? 0.2 : 0.0);
  return s * 100.0 / kBins;
}

std::string pole_name(int pole) {
  static const char* kNames[] = {"+x", "-x", "+y", "-y", "+z", "-z"};
  return (pole >= 0 && pole < 6) ? kNames[pole] : "?";
}

}  // namespace shimmercal::calibration
