#pragma once
// The closed forms of the Shimmer 9DoF Calibration application (user manual Appendix III
// and IV), free of any run bookkeeping so the procedures and the best-estimate solvers can
// call them directly. The run-level solvers are in core/calibration/solver.hpp.
#include <array>
#include <cstddef>
#include <span>

#include "core/calibration/parameters.hpp"
#include "core/util/error.hpp"
#include "core/util/math.hpp"

namespace shimmercal::calibration {

// Splits a gain matrix G = K R into the diagonal sensitivity K (row norms, so every row of
// R is a unit vector: manual eq. 10-11 and 18-19) and R, with the given offset. Refuses a
// non-finite or singular G.
Result<CalibrationParameters> parameters_from_gain(const Mat3& gain, const Vec3& offset);

// Accelerometer, Ferraris six-face closed form (manual eq. 12-19). `face_means` are the raw
// means in Face order (x+, x-, y+, y-, z+, z-); face x+ has case +x up, so the sensor then
// reads +g on it (gravity vector taken to point up). b = mean over the faces of
// (Y+ + Y-) / 2 per sensor axis, K R = (Y+ - Y-) / (2 g).
Result<CalibrationParameters> ferraris_from_face_means(const std::array<Vec3, 6>& face_means,
                                                       double gravity_mps2 = kStandardGravity);

// Gyroscope (manual eq. 5-11): K R = W Θ^-1. Column j of `integrated_counts_s` is the
// integral of (u - offset) over rotation j in counts * s; column j of `rotation_deg` is the
// rotation vector of that turn in the case frame in degrees (a right-handed turn, i.e.
// clockwise looking along the axis: the manual's direction). The Shimmer procedure has
// Θ = 360 I (see shimmer_turns_deg).
Result<CalibrationParameters> gyro_from_integrals(const Vec3& offset_counts, const Mat3& integrated_counts_s,
                                                  const Mat3& rotation_deg);
inline Mat3 shimmer_turns_deg() { return Mat3::Identity() * 360.0; }

// One Shimmer turn (axis 0..2 = rotate-x|y|z) measured with datasheet parameters, as its
// rotation vector in degrees: refused unless it is one clockwise turn about its own axis.
// Datasheet sensitivities are good to a few %, so a turn outside 300..420 deg was not 360 deg
// (insufficientRotation, excessiveRotation); a rotation vector further than 45 deg from the
// axis was about another axis, or anticlockwise (wrongTurnAxis, naming which).
inline constexpr double kMinShimmerTurnDeg = 300.0;
inline constexpr double kMaxShimmerTurnDeg = 420.0;
inline constexpr double kMaxTurnAxisErrorDeg = 45.0;
Result<void> check_shimmer_turn(int axis, const Vec3& rotation_deg);

// Magnetometer, the application's sphere method (manual Appendix IV): per axis the centre
// (max + min) / 2 is the offset and the half range (max - min) / 2 the sensitivity, in
// counts per local field unit, so a calibrated field has magnitude about 1.
struct MinMaxSphere {
  Vec3 min = Vec3::Zero();
  Vec3 max = Vec3::Zero();
  Vec3 offset() const { return (max + min) / 2.0; }
  Vec3 half_range() const { return (max - min) / 2.0; }
};
// The extremes of `raw` (which must not be empty; leave overflow samples out first).
MinMaxSphere min_max_sphere(std::span<const Raw3> raw);

// How far a sphere rotation explored each axis: the half-ranges of the extremes in field units
// (over the datasheet sensitivities, when known; the chips' axes differ, e.g. the LSM303DLHC
// z). A rotation mostly about one axis leaves that axis' extremes unseen, and a sphere fitted
// to such a ring is undetermined along it: the Shimmer solver refuses below kMinSpanRatio,
// and the procedure's magnetometer rotation neither ends by itself nor completes below it.
inline constexpr double kMinSpanRatio = 0.5;
struct ExploredSpans {
  Vec3 span = Vec3::Zero();
  int weakest = 0, largest = 0;  // axis indices
  // span[weakest] / span[largest]; 0 when nothing was explored.
  double ratio() const { return span[largest] > 0 ? span[weakest] / span[largest] : 0.0; }
};
ExploredSpans explored_spans(const MinMaxSphere& extremes, const Vec3* datasheet_sensitivity);

// Alignment of a sensor that is fixed on the board relative to a reference sensor. With
// datasheet alignments T0 (target) and A0 (reference) the board fixes P = T0 A0^-1, and a
// calibrated reference alignment A gives the target's alignment P A (rows renormalised).
// Shimmer3: magnetometer and wide-range accelerometer share the LSM303 die, P = I;
// Shimmer2r: P = -I (manual Fig. 7-9: accel diag(-1,-1,1) gives mag diag(1,1,-1)).
Mat3 alignment_transfer(const Mat3& target_datasheet, const Mat3& reference_datasheet);
Mat3 transferred_alignment(const Mat3& transfer, const Mat3& reference_alignment);

// Error of calibrated magnitudes against an expected magnitude (1 for a magnetometer in
// local units), over the samples: RMS and largest |error| in % of the expected magnitude,
// and the application's accuracy figure, the sum of squared errors of the magnitude
// (manual §7.6) in squared units of the expected magnitude.
struct MagnitudeErrors {
  double rms_pct = 0;
  double max_pct = 0;
  double sum_squared = 0;
  std::size_t samples = 0;
};
MagnitudeErrors magnitude_errors(const Calibrator& calibrator, std::span<const Raw3> raw, double expected = 1.0);

}  // namespace shimmercal::calibration
