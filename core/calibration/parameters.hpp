#pragma once
// CalibrationParameters: the Shimmer sensor model. Raw readings u relate to the physical
// vector x (case frame) by u = K R x + b; the calibrated value is c = R^-1 K^-1 (u - b).
//   offset b       raw ADC counts, per axis
//   sensitivity K  diagonal, counts per unit (m/s^2, deg/s, gauss or local field unit)
//   alignment R    3x3, row i = sensor axis i expressed in the case frame
#include <span>

#include "core/util/error.hpp"
#include "core/util/math.hpp"

namespace shimmercal::calibration {

struct CalibrationParameters {
  Vec3 offset = Vec3::Zero();
  Vec3 sensitivity = Vec3::Ones();
  Mat3 alignment = Mat3::Identity();

  Mat3 gain_matrix() const { return sensitivity.asDiagonal() * alignment; }  // K R
  bool operator==(const CalibrationParameters& o) const {
    return offset == o.offset && sensitivity == o.sensitivity && alignment == o.alignment;
  }
};

// The Shimmer form of a gain matrix M = K R: K = the row norms, R = the rows normalised
// (manual Appendix III, Equations 10-11).
CalibrationParameters from_gain_matrix(const Mat3& gain, const Vec3& offset);

// Checks that the parameters can calibrate anything: finite, non-zero sensitivities and an
// invertible alignment. The error says which part is wrong.
Result<void> validate(const CalibrationParameters& p);

// Applies c = R^-1 K^-1 (u - b) with the inverse computed once at construction.
class Calibrator {
 public:
  static Result<Calibrator> create(const CalibrationParameters& p);

  Vec3 apply(const Vec3& raw) const { return inverse_ * (raw - offset_); }
  Vec3 apply(const Raw3& raw) const { return apply(to_vec3(raw)); }
  // Batch form: out[i] = apply(raw[i]); out.size() must equal raw.size().
  void apply(std::span<const Raw3> raw, std::span<Vec3> out) const;
  // Same, for interleaved xyz doubles (n samples = 3n values), in place allowed.
  void apply_interleaved(std::span<const double> raw_xyz, std::span<double> out_xyz) const;

  const Mat3& inverse_gain() const { return inverse_; }
  const Vec3& offset() const { return offset_; }

 private:
  Calibrator(const Mat3& inverse, const Vec3& offset) : inverse_(inverse), offset_(offset) {}
  Mat3 inverse_;
  Vec3 offset_;
};

}  // namespace shimmercal::calibration
