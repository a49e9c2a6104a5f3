#include "core/calibration/drift.hpp"

#include <Eigen/SVD>
#include <cmath>

namespace shimmercal::calibration {
namespace {

// A standard deviation the comparison can use: finite and positive. Solvers report a zero
// covariance when theirs was not finite (uncertainty.hpp, propagate), which is "unknown".
bool usable_sd(double sd) { return std::isfinite(sd) && sd > 0; }

Exceeds exceeds(double change, double sd) {
  if (!usable_sd(sd)) return std::nullopt;
  return std::abs(change) > sd;
}

// The orthogonal matrix nearest to `m` (polar decomposition): the solvers' alignments are
// near-orthonormal, not exactly so, and the rotation between two of them needs rotations.
Mat3 nearest_orthogonal(const Mat3& m) {
  const Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

// SD (rad) of the direction of alignment row `row` from the SDs of its elements: the part of
// each element's variance perpendicular to the row (elements taken as independent), whose
// total is the variance of the small angle the row turns through.
double row_direction_sd_rad(const Mat3& alignment, const Mat3& alignment_sd, int row) {
  const Vec3 r = alignment.row(row).transpose().normalized();
  double variance = 0;
  for (int k = 0; k < 3; ++k) {
    const double sd = alignment_sd(row, k);
    if (!std::isfinite(sd) || sd < 0) return std::nan("");
    variance += sd * sd * (1.0 - r[k] * r[k]);
  }
  return std::sqrt(variance);
}

}  // namespace

Exceeds any_exceeds(std::initializer_list<Exceeds> parts) {
  bool unknown = false;
  for (const Exceeds& e : parts) {
    if (e && *e) return true;
    if (!e) unknown = true;
  }
  if (unknown) return std::nullopt;
  return false;
}

Drift parameter_drift(const CalibrationParameters& current, const std::optional<ParameterUncertainty>& uncertainty,
                      const CalibrationParameters& previous, std::string unit) {
  Drift d;
  const ParameterUncertainty* u = uncertainty ? &*uncertainty : nullptr;

  const Vec3 offset_change = current.offset - previous.offset;  // counts
  d.offset.per_axis = offset_change.cwiseQuotient(current.sensitivity);
  d.offset.norm = d.offset.per_axis.norm();
  d.offset.unit = std::move(unit);

  const Vec3 sensitivity_change = current.sensitivity - previous.sensitivity;
  d.sensitivity.per_axis_percent = 100.0 * sensitivity_change.cwiseQuotient(previous.sensitivity);
  d.sensitivity.max_abs_percent = d.sensitivity.per_axis_percent.cwiseAbs().maxCoeff();

  for (int i = 0; i < 3; ++i)
    d.alignment.per_axis_deg[i] =
        angle_between_deg(current.alignment.row(i).transpose(), previous.alignment.row(i).transpose());
  const Mat3 between = nearest_orthogonal(current.alignment) * nearest_orthogonal(previous.alignment).transpose();
  // An improper "rotation" (one alignment mirrored against the other) is no rotation at all:
  // the largest angle says the axes no longer correspond.
  // Through the quaternion (2 atan2(|v|, |w|)): exact near no rotation, where the arc cosine
  // of the trace loses half the digits (1e-6 deg for identical alignments).
  d.alignment.rotation_deg =
      between.determinant() > 0 ? Eigen::AngleAxisd(Eigen::Quaterniond(between)).angle() * kDegPerRad : 180.0;

  if (u) {
    d.offset.exceeds_uncertainty = any_exceeds({exceeds(offset_change[0], u->offset_sd[0]),
                                                exceeds(offset_change[1], u->offset_sd[1]),
                                                exceeds(offset_change[2], u->offset_sd[2])});
    d.sensitivity.exceeds_uncertainty = any_exceeds({exceeds(sensitivity_change[0], u->sensitivity_sd[0]),
                                                     exceeds(sensitivity_change[1], u->sensitivity_sd[1]),
                                                     exceeds(sensitivity_change[2], u->sensitivity_sd[2])});
    Exceeds rows[3];
    for (int i = 0; i < 3; ++i)
      rows[i] = exceeds(d.alignment.per_axis_deg[i],
                        row_direction_sd_rad(current.alignment, u->alignment_sd, i) * kDegPerRad);
    d.alignment.exceeds_uncertainty = any_exceeds({rows[0], rows[1], rows[2]});
  }
  d.exceeds_uncertainty = any_exceeds(
      {d.offset.exceeds_uncertainty, d.sensitivity.exceeds_uncertainty, d.alignment.exceeds_uncertainty});
  return d;
}

Drift solution_drift(const Solution& current, const CalibrationParameters& previous) {
  return parameter_drift(current.parameters, current.uncertainty, previous, current.output_unit);
}

}  // namespace shimmercal::calibration
