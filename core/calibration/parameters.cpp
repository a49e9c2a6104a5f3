#include "core/calibration/parameters.hpp"

#include <Eigen/LU>
#include <cassert>
#include <fmt/format.h>

namespace shimmercal::calibration {

CalibrationParameters from_gain_matrix(const Mat3& gain, const Vec3& offset) {
  CalibrationParameters p;
  p.offset = offset;
  for (int i = 0; i < 3; ++i) {
    p.sensitivity[i] = gain.row(i).norm();
    p.alignment.row(i) = p.sensitivity[i] > 0 ? Eigen::RowVector3d(gain.row(i) / p.sensitivity[i]) : gain.row(i);
  }
  return p;
}

Result<void> validate(const CalibrationParameters& p) {
  if (!p.offset.allFinite() || !p.sensitivity.allFinite() || !p.alignment.allFinite())
    return make_error("nonFinite", "the parameters contain a non-finite number (NaN or infinity)",
                      "repeat the calibration, or enter the parameters again");
  for (int i = 0; i < 3; ++i)
    if (!(std::abs(p.sensitivity[i]) > 1e-9))
      return make_error("invalidParameters",
                        fmt::format("sensitivity of axis {} is zero", "xyz"[i]),
                        "every axis needs a non-zero sensitivity (counts per unit)");
  const double det = p.alignment.determinant();
  if (!(std::abs(det) > 1e-6))
    return make_error("singularMatrix",
                      fmt::format("the alignment matrix is singular (determinant {:.3g})", det),
                      "each row must be a distinct direction; the default is the identity");
  return {};
}

Result<Calibrator> Calibrator::create(const CalibrationParameters& p) {
  if (auto v = validate(p); !v) return v.error();
  const Mat3 inv = p.gain_matrix().inverse();
  if (!inv.allFinite())
    return make_error("singularMatrix", "the gain matrix K R cannot be inverted", "check the parameters");
  return Calibrator(inv, p.offset);
}

void Calibrator::apply(std::span<const Raw3> raw, std::span<Vec3> out) const {
  assert(raw.size() == out.size());
  // Plain scalar loop over a fixed 3x3: the compiler keeps the matrix in registers.
  const double m00 = inverse_(0, 0), m01 = inverse_(0, 1), m02 = inverse_(0, 2);
  const double m10 = inverse_(1, 0), m11 = inverse_(1, 1), m12 = inverse_(1, 2);
  const double m20 = inverse_(2, 0), m21 = inverse_(2, 1), m22 = inverse_(2, 2);
  const double b0 = offset_[0], b1 = offset_[1], b2 = offset_[2];
  const std::size_t n = raw.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double x = raw[i][0] - b0, y = raw[i][1] - b1, z = raw[i][2] - b2;
    out[i] = Vec3(m00 * x + m01 * y + m02 * z, m10 * x + m11 * y + m12 * z, m20 * x + m21 * y + m22 * z);
  }
}

void Calibrator::apply_interleaved(std::span<const double> raw_xyz, std::span<double> out_xyz) const {
  assert(raw_xyz.size() == out_xyz.size() && raw_xyz.size() % 3 == 0);
  const double m00 = inverse_(0, 0), m01 = inverse_(0, 1), m02 = inverse_(0, 2);
  const double m10 = inverse_(1, 0), m11 = inverse_(1, 1), m12 = inverse_(1, 2);
  const double m20 = inverse_(2, 0), m21 = inverse_(2, 1), m22 = inverse_(2, 2);
  const double b0 = offset_[0], b1 = offset_[1], b2 = offset_[2];
  const std::size_t n = raw_xyz.size() / 3;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = raw_xyz[3 * i] - b0, y = raw_xyz[3 * i + 1] - b1, z = raw_xyz[3 * i + 2] - b2;
    out_xyz[3 * i] = m00 * x + m01 * y + m02 * z;
    out_xyz[3 * i + 1] = m10 * x + m11 * y + m12 * z;
    out_xyz[3 * i + 2] = m20 * x + m21 * y + m22 * z;
  }
}

}  // namespace shimmercal::calibration
