#pragma once
// The angle of a turn about a fixed axis measured by the magnetometer (best gyroscope solver,
// docs/calibration.md "Gyroscope"): during a turn about the vertical gravity stays fixed in
// the sensor frame, but the horizontal part of the field turns with the device.
//
// The readings of the still window before the turn, the turn and the still window after it
// lie on a circle in the plane perpendicular to the turn axis (a plane fitted to them, so no
// frame of another sensor is needed). Through a known magnetometer calibration the circle's
// centre is where the axis meets that plane; without one (or when the calibration does not fit
// the turn) an ellipse is fitted to the turn's readings in the datasheet frame: its centre is
// the hard-iron offset in the plane, its shape the gains' spread. Mapping it to the unit
// circle (a similarity of the true field's circle, so angles are the field's) gives the
// heading of every reading; unwrapped from the mean before to the mean after, it is the turn's
// angle. Its SD comes from the windows' noise about the circle and the fit residuals.
//
// A disturbed field (|m| or the dip changing during the turn beyond the noise: radius or
// distance from the plane off the fitted circle) is reported, never measured through.
#include <optional>
#include <string>

#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"

namespace shimmercal::calibration {

// Sample time ranges of one turn: still before, the turn itself, still after.
struct TurnWindows {
  double before_begin_s = 0, before_end_s = 0;
  double after_begin_s = 0, after_end_s = 0;
};

struct TurnHeading {
  double angle_deg = 0;  // rotation between the still windows about the turn axis, unwrapped, ≥ 0
  double sd_deg = 0;     // its standard deviation (noise of the windows' headings and the circle fit)
  bool from_calibration = false;  // through the given calibration (else the circle fitted to the turn)
  double radius_residual_rms_pct = 0;  // readings' distance from the circle, % of its radius
  double axial_residual_rms_pct = 0;   // readings' distance from its plane, % of its radius
  double noise_pct = 0;                // the still windows' noise, % of the radius (per reading)
  double horizontal_field_counts = 0;  // the circle's radius in datasheet counts (about)
  // Set when the field changed during the turn: what changed, for the warning.
  std::optional<std::string> disturbance;
};

// nullopt when the magnetometer did not stream enough readings in the windows (fewer than 10
// in a still window or 30 during the turn) or the readings do not outline a turn.
std::optional<TurnHeading> measure_turn_heading(const SensorSeries& mag, const TurnWindows& windows,
                                                const CalibrationParameters& datasheet,
                                                const std::optional<CalibrationParameters>& calibration,
                                                const sensors::SampleLimits& limits);

}  // namespace shimmercal::calibration
