#pragma once
// The magnetometer rotation (rotate-xyz): everything from begin to end is captured. Live, every
// refit_interval_s of device time, a sphere with the datasheet shape is fitted to the readings
// (calibration::fit_field_sphere) and their field directions fill the equal-area coverage map;
// the regions still missing are put in words ("x axis pointing down", "upside down"), using
// the dip measured against the accelerometer when it streams. Overflow readings (-4096) are
// left out and reported ("increase the magnetometer range"). The step ends by endStep, or by
// itself after min_rotation_s once the coverage target is met and every axis was explored
// (calibration::explored_spans, the Shimmer solver's own check, with a margin), so a rotation
// that ends by itself is one both solvers accept; a rotation that covers less than
// coverage_minimum_pct or explores an axis less than kMinSpanRatio as far as another (e.g.
// turning on a table) is refused with poorCoverage.
#include <array>
#include <memory>
#include <optional>
#include <string>

#include "core/procedure/procedure.hpp"

namespace shimmercal::procedure {

std::unique_ptr<StepRunner> make_sphere_step();

// What to do to fill the gap at a case-axis pole (0..5 = +x -x +y -y +z -z) of the field
// directions, in words: with a steep field (|dip| >= 45 deg) "x axis pointing down" for +x,
// "upside down (z axis pointing down)" for +z, with a shallow field "x axis pointing to
// magnetic north", without a dip "x axis along the magnetic field".
std::string describe_pole_gap(int pole, std::optional<double> dip_deg);

}  // namespace shimmercal::procedure
