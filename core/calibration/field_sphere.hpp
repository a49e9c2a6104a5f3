#pragma once
// Where the field pointed during a sphere rotation, before the sensor is calibrated: the
// datasheet gains fix the shape of the sphere the readings lie on, so a linear fit of its
// centre and radius (fit_sphere_with_shape, robust on any data) turns each reading into a
// field direction in the case frame. The coverage map of those directions is the data check
// of every sphere calibration (the best solver's model choice, the procedure's live map).
#include <span>

#include "core/calibration/coverage.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/calibration/parameters.hpp"
#include "core/util/error.hpp"

namespace shimmercal::calibration {

struct FieldSphere {
  // |shape (u - center)| = 1, shape = the symmetric factor of the datasheet (K R)^-1 over the
  // fitted radius.
  Ellipsoid ellipsoid;
  // The orthogonal factor of the datasheet (K R)^-1: from the ellipsoid's frame to the case.
  Mat3 to_case = Mat3::Identity();

  Vec3 direction(const Vec3& raw) const { return to_case * ellipsoid.apply(raw); }
};

// Error "degenerateData" for fewer than 4 readings or coplanar readings (see
// fit_sphere_with_shape).
Result<FieldSphere> fit_field_sphere(std::span<const Vec3> raw, const CalibrationParameters& datasheet);

// The coverage map of the readings' field directions.
SphereCoverage field_coverage(std::span<const Vec3> raw, const FieldSphere& sphere);

}  // namespace shimmercal::calibration
