#include "core/calibration/field_sphere.hpp"

#include "core/calibration/best_common.hpp"

namespace shimmercal::calibration {

Result<FieldSphere> fit_field_sphere(std::span<const Vec3> raw, const CalibrationParameters& datasheet) {
  const Mat3 inverse_gain = datasheet.gain_matrix().inverse();
  FieldSphere out;
  out.to_case = best::orthogonal_factor(inverse_gain);
  auto sphere = fit_sphere_with_shape(raw, out.to_case.transpose() * inverse_gain);
  if (!sphere) return sphere.error();
  out.ellipsoid = *sphere;
  return out;
}

SphereCoverage field_coverage(std::span<const Vec3> raw, const FieldSphere& sphere) {
  SphereCoverage coverage;
  for (const Vec3& u : raw) coverage.add(sphere.direction(u));
  return coverage;
}

}  // namespace shimmercal::calibration
