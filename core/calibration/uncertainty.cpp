#include "core/calibration/uncertainty.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>

namespace shimmercal::calibration {

ParameterVector pack(const CalibrationParameters& p) {
  ParameterVector v;
  v.segment<3>(0) = p.offset;
  v.segment<3>(3) = p.sensitivity;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) v[6 + 3 * i + j] = p.alignment(i, j);
  return v;
}

CalibrationParameters unpack(const ParameterVector& v) {
  CalibrationParameters p;
  p.offset = v.segment<3>(0);
  p.sensitivity = v.segment<3>(3);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) p.alignment(i, j) = v[6 + 3 * i + j];
  return p;
}

ParameterUncertainty uncertainty_from(const ParameterCovariance& cov) {
  ParameterUncertainty u;
  auto sd = [&cov](int i) { return std::sqrt(std::max(0.0, cov(i, i))); };
  for (int i = 0; i < 3; ++i) {
    u.offset_sd[i] = sd(i);
    u.sensitivity_sd[i] = sd(3 + i);
    for (int j = 0; j < 3; ++j) u.alignment_sd(i, j) = sd(6 + 3 * i + j);
  }
  return u;
}

std::vector<Vec3> fibonacci_sphere(int n) {
  std::vector<Vec3> out;
  out.reserve(std::size_t(std::max(n, 0)));
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    out.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  return out;
}

Eigen::Matrix<double, 3, 15> calibrated_value_jacobian(const CalibrationParameters& p, const Vec3& x) {
  // c = M̂⁻¹ (M x + b - b̂) with M = K R; at δp = 0: δc = -M⁻¹ (δK R x + K δR x + δb).
  const Mat3 minv = p.gain_matrix().inverse();
  const Vec3 rx = p.alignment * x;
  Eigen::Matrix<double, 3, 15> j;
  j.block<3, 3>(0, 0) = -minv;
  for (int i = 0; i < 3; ++i) {
    j.col(3 + i) = -minv.col(i) * rx[i];
    for (int k = 0; k < 3; ++k) j.col(6 + 3 * i + k) = -minv.col(i) * (p.sensitivity[i] * x[k]);
  }
  return j;
}

CalibratedValueCovariance::CalibratedValueCovariance(const CalibrationParameters& p, const ParameterCovariance& cov)
    : p_(p), cov_(cov), gain_inverse_(p.gain_matrix().inverse()) {}

Mat3 CalibratedValueCovariance::at(const Vec3& x) const {
  // Row i of S: 1 at δb_i, (R x)_i at δK_i, K_i x_k at δR_ik (columns in pack() order).
  const Vec3 rx = p_.alignment * x;
  std::array<std::array<int, 5>, 3> col;
  std::array<std::array<double, 5>, 3> w;
  for (int i = 0; i < 3; ++i) {
    const double k = p_.sensitivity[i];
    col[i] = {i, 3 + i, 6 + 3 * i, 7 + 3 * i, 8 + 3 * i};
    w[i] = {1.0, rx[i], k * x[0], k * x[1], k * x[2]};
  }
  Mat3 q;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j <= i; ++j) {
      double sum = 0;
      for (int a = 0; a < 5; ++a) {
        double row = 0;
        for (int b = 0; b < 5; ++b) row += cov_(col[i][a], col[j][b]) * w[j][b];
        sum += w[i][a] * row;
      }
      q(i, j) = q(j, i) = sum;
    }
  return gain_inverse_ * q * gain_inverse_.transpose();
}

PredictedVectorErrors predict_vector_errors(const CalibrationParameters& p, const ParameterCovariance& cov,
                                            double magnitude, std::span<const Vec3> unit_directions) {
  double norm_sq = 0, dir_sq = 0;
  const CalibratedValueCovariance value_cov(p, cov);
  for (const Vec3& d : unit_directions) {
    const Mat3 cc = value_cov.at(d * magnitude);
    const double radial = d.dot(cc * d);
    norm_sq += radial / (magnitude * magnitude);
    dir_sq += std::max(0.0, cc.trace() - radial) / (magnitude * magnitude);
  }
  const double n = std::max<double>(1.0, double(unit_directions.size()));
  PredictedVectorErrors e;
  e.norm_rms_pct = std::sqrt(std::max(0.0, norm_sq / n)) * 100.0;
  e.direction_rms_deg = std::sqrt(std::max(0.0, dir_sq / n)) * kDegPerRad;
  return e;
}

PredictedGyroErrors predict_gyro_errors(const CalibrationParameters& p, const ParameterCovariance& cov) {
  // Scale and axis errors are properties of the gain matrix; the offset's error is a rate
  // error of its own, so it is left out (as sim::gyro_errors does).
  ParameterCovariance gains = cov;
  gains.topRows<3>().setZero();
  gains.leftCols<3>().setZero();
  const Vec3 axes[] = {Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
  const auto e = predict_vector_errors(p, gains, 1.0, axes);
  return {e.norm_rms_pct, e.direction_rms_deg};
}

double predict_heading_error_deg(const CalibrationParameters& p, const ParameterCovariance& cov, double field,
                                 double dip_deg) {
  // Attitudes: every lattice direction as "up" in the case frame, four headings each. The
  // heading error is the calibrated field's error along east over the horizontal field.
  const double cos_dip = std::max(0.05, std::cos(dip_deg * kRadPerDeg));
  const double sin_dip = std::sin(dip_deg * kRadPerDeg);
  double sum = 0;
  int n = 0;
  const CalibratedValueCovariance value_cov(p, cov);
  for (const Vec3& up : fibonacci_sphere(64)) {
    const Vec3 ref = std::abs(up.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
    const Vec3 e1 = up.cross(ref).normalized();
    const Vec3 e2 = up.cross(e1);
    for (int k = 0; k < 4; ++k) {
      const double a = kPi / 2 * k;
      const Vec3 north = std::cos(a) * e1 + std::sin(a) * e2;
      const Vec3 east = north.cross(up);
      const Vec3 x = (north * cos_dip - up * sin_dip) * field;
      sum += east.dot(value_cov.at(x) * east) / (field * cos_dip * field * cos_dip);
      ++n;
    }
  }
  return std::sqrt(std::max(0.0, sum / std::max(n, 1))) * kDegPerRad;
}

}  // namespace shimmercal::calibration
