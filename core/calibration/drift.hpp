#pragma once
// Drift against the previous calibration of the same device, sensor and range: how far the
// parameters moved, in units a lab reads as its repeatability figure, and whether each change
// is larger than the new solution's own uncertainty (docs/formats.md, "Drift").
//
//   offset       (b - b_prev) / K per sensor axis, in the calibrated unit (m/s^2, deg/s, Ga,
//                local), and the norm of that vector
//   sensitivity  100 (K - K_prev) / K_prev per axis, %
//   alignment    per axis the angle between the rows (sensor axis i in the case frame) of the
//                two alignments; `rotation` the angle of the rotation between the two
//                alignments made orthonormal (polar decomposition), degrees
//
// The comparison uses the current solution's standard deviations (1 sd) as they are: a change
// exceeds when it is larger than the sd of that parameter. A missing uncertainty (the Shimmer
// method estimates none) or a zero or non-finite sd makes the answer unknown (nullopt), never
// false.
#include <initializer_list>
#include <optional>
#include <string>

#include "core/calibration/parameters.hpp"
#include "core/calibration/solution.hpp"

namespace shimmercal::calibration {

// Three-valued: true, false, or unknown (an uncertainty the comparison needs is missing).
using Exceeds = std::optional<bool>;

struct OffsetDrift {
  Vec3 per_axis = Vec3::Zero();  // calibrated unit, per sensor axis, signed
  double norm = 0;
  std::string unit;  // the output unit of the current solution
  Exceeds exceeds_uncertainty;
};

struct SensitivityDrift {
  Vec3 per_axis_percent = Vec3::Zero();  // signed: positive when the sensitivity grew
  double max_abs_percent = 0;
  Exceeds exceeds_uncertainty;
};

struct AlignmentDrift {
  Vec3 per_axis_deg = Vec3::Zero();  // angle between corresponding rows, 0..180
  double rotation_deg = 0;           // 180 when the handedness of the alignment changed
  Exceeds exceeds_uncertainty;
};

struct Drift {
  OffsetDrift offset;
  SensitivityDrift sensitivity;
  AlignmentDrift alignment;
  Exceeds exceeds_uncertainty;  // any part exceeds; unknown when none does and one is unknown
};

// `current` (with its uncertainty, when the solver estimated one) against `previous`, both in
// the manual's units for the same sensor, range and output unit `unit`. Both must be valid
// parameters (calibration::validate).
Drift parameter_drift(const CalibrationParameters& current, const std::optional<ParameterUncertainty>& uncertainty,
                      const CalibrationParameters& previous, std::string unit);
// The same for a solution: its parameters, uncertainty and output unit.
Drift solution_drift(const Solution& current, const CalibrationParameters& previous);

// The three-valued "any": true when one is true, else unknown when one is unknown, else false.
Exceeds any_exceeds(std::initializer_list<Exceeds> parts);

}  // namespace shimmercal::calibration
