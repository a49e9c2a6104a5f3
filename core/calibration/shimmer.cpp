#include "core/calibration/shimmer.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/errors.hpp"

namespace shimmercal::calibration {
namespace {

// Rows of an alignment whose determinant is below this are treated as coplanar: the
// sensor could not tell some direction from a mix of the others.
constexpr double kMinAlignmentDeterminant = 0.05;

}  // namespace

Result<CalibrationParameters> parameters_from_gain(const Mat3& gain, const Vec3& offset) {
  if (!gain.allFinite() || !offset.allFinite())
    return make_error(codes::kNonFinite, "the gain matrix or the offset contains a non-finite number",
                      "the captured data is damaged; repeat the calibration");
  CalibrationParameters p;
  p.offset = offset;
  for (int i = 0; i < 3; ++i) {
    const double k = gain.row(i).norm();
    if (!(k > 1e-9))
      return make_error(codes::kSingularMatrix,
                        fmt::format("sensor axis {} shows no response to any of the steps", "xyz"[i]),
                        "check that the sensor is enabled and repeat every step");
    p.sensitivity[i] = k;
    p.alignment.row(i) = gain.row(i) / k;
  }
  const double det = p.alignment.determinant();
  if (!(std::abs(det) >= kMinAlignmentDeterminant))
    return make_error(codes::kSingularMatrix,
                      fmt::format("the steps do not span three directions (alignment determinant {:.3g})", det),
                      "each step must put a different axis up or turn about a different axis");
  return p;
}

Result<CalibrationParameters> ferraris_from_face_means(const std::array<Vec3, 6>& face_means, double gravity_mps2) {
  if (!(gravity_mps2 > 0) || !std::isfinite(gravity_mps2))
    return make_error(codes::kInvalidParameters, fmt::format("gravity must be positive, not {}", gravity_mps2),
                      "use the local gravity in m/s^2 (9.81 by default)");
  for (const auto& m : face_means)
    if (!m.allFinite())
      return make_error(codes::kNonFinite, "a face mean contains a non-finite number", "repeat that face");
  Mat3 up, down;  // columns: the x, y, z faces (manual Y_a+ and Y_a-)
  for (int j = 0; j < 3; ++j) {
    up.col(j) = face_means[static_cast<std::size_t>(2 * j)];
    down.col(j) = face_means[static_cast<std::size_t>(2 * j + 1)];
  }
  // Eq. 14-15: B = (Y+ + Y-) / 2; each row should hold one offset three times, so its
  // mean is the offset of that sensor axis.
  const Vec3 offset = ((up + down) / 2.0).rowwise().mean();
  // Eq. 16-17: K R = (Y+ - Y-) / (2 g).
  const Mat3 gain = (up - down) / (2.0 * gravity_mps2);
  return parameters_from_gain(gain, offset);
}

Result<CalibrationParameters> gyro_from_integrals(const Vec3& offset_counts, const Mat3& integrated_counts_s,
                                                  const Mat3& rotation_deg) {
  if (!rotation_deg.allFinite() || !integrated_counts_s.allFinite())
    return make_error(codes::kNonFinite, "the turn integrals contain a non-finite number",
                      "the captured data is damaged; repeat the turns");
  const Eigen::FullPivLU<Mat3> lu(rotation_deg);
  if (!lu.isInvertible())
    return make_error(codes::kSingularMatrix, "the turns do not span three axes",
                      "turn about x, y and z, one full turn each");
  // Eq. 9: K R = W Θ^-1.
  return parameters_from_gain(integrated_counts_s * lu.inverse(), offset_counts);
}

MinMaxSphere min_max_sphere(std::span<const Raw3> raw) {
  MinMaxSphere s;
  if (raw.empty()) return s;
  s.min = s.max = to_vec3(raw[0]);
  for (const auto& r : raw) {
    const Vec3 v = to_vec3(r);
    s.min = s.min.cwiseMin(v);
    s.max = s.max.cwiseMax(v);
  }
  return s;
}

ExploredSpans explored_spans(const MinMaxSphere& extremes, const Vec3* datasheet_sensitivity) {
  ExploredSpans e;
  const Vec3 half = extremes.half_range();
  e.span = datasheet_sensitivity ? Vec3(half.cwiseQuotient(*datasheet_sensitivity)) : half;
  e.span.minCoeff(&e.weakest);
  e.span.maxCoeff(&e.largest);
  return e;
}

Mat3 alignment_transfer(const Mat3& target_datasheet, const Mat3& reference_datasheet) {
  return target_datasheet * reference_datasheet.inverse();
}

Mat3 transferred_alignment(const Mat3& transfer, const Mat3& reference_alignment) {
  Mat3 a = transfer * reference_alignment;
  for (int i = 0; i < 3; ++i) {
    const double n = a.row(i).norm();
    if (n > 0) a.row(i) /= n;
  }
  return a;
}

MagnitudeErrors magnitude_errors(const Calibrator& calibrator, std::span<const Raw3> raw, double expected) {
  MagnitudeErrors e;
  double sum_sq_rel = 0;
  for (const auto& r : raw) {
    const double err = calibrator.apply(r).norm() - expected;
    e.sum_squared += err * err;
    const double rel = err / expected;
    sum_sq_rel += rel * rel;
    e.max_pct = std::max(e.max_pct, std::abs(rel) * 100.0);
  }
  e.samples = raw.size();
  e.rms_pct = raw.empty() ? 0.0 : std::sqrt(sum_sq_rel / double(raw.size())) * 100.0;
  return e;
}

}  // namespace shimmercal::calibration
