#pragma once
// The calibration as the device will hold it. The calibration block (calibration_block.hpp)
// stores whole counts of offset and sensitivity (hundredths of a count per deg/s for the
// gyroscope) and alignment entries in hundredths between -1.28 and 1.27. Rounding each number
// alone costs up to 0.5 % of scale on an accelerometer of 83 counts per m/s^2 (the alignment's
// 0.01 step is 0.83 counts of K R). The host applies c = R^-1 K^-1 (u - b), so only the
// product K R and b matter, and a row of R need not be a unit vector: its length can be traded
// against its sensitivity. choose_device_representation searches those lattice points jointly
// for the stored parameters whose calibrated output is closest to the solved parameters' over
// every direction of the physical quantity (docs/calibration.md, "Parameters as the device
// stores them").
//
// The write path (params.writeToDevice) and the comparison of application and device values
// (params.get differs_from_device) both go through as_stored_on_device, so they always agree.
#include <optional>
#include <span>
#include <string_view>

#include "core/calibration/parameters.hpp"
#include "core/calibration/solution.hpp"
#include "core/sensors/sensors.hpp"
#include "core/util/error.hpp"

namespace shimmercal::protocol {

using calibration::CalibrationParameters;

// The size of what the sensor typically measures, in its calibrated unit: the magnitude of the
// vectors over whose directions a storage error is judged. Gravity (9.81 m/s^2) for
// accelerometers; for a magnetometer the local field (1 in unit "local", 0.5 in "Ga", a
// typical Earth field); 100 deg/s for a gyroscope (a brisk hand turn: the offset's rounding,
// at most 0.5 count, then weighs 0.01 % or less).
double typical_magnitude(sensors::SensorKind sensor, std::string_view output_unit);

// How far the calibrated output of stored parameters is from that of the solved ones, for
// vectors x of the typical magnitude in every direction (2000 Fibonacci directions), in % of
// |x| (and degrees). Raw readings are those the solved parameters predict for x.
struct StorageError {
  double error_rms_pct = 0;        // |c_stored - c_solved| / |x|, RMS over directions
  double error_max_pct = 0;        // its maximum
  double norm_error_rms_pct = 0;   // (|c_stored| - |c_solved|) / |x|: the |g| (|m|, rate) error
  double norm_error_max_pct = 0;   // its largest magnitude
  double direction_error_rms_deg = 0;  // angle between c_stored and c_solved, RMS
};
StorageError storage_error(const CalibrationParameters& solved, const CalibrationParameters& stored,
                           double magnitude);

// The search's bounds. Defaults keep a solve well under a millisecond per sensor
// (docs/performance.md); the format's floor in the tests uses a wider search.
struct RepresentationSearch {
  // Alignment row lengths tried: from this up to the int8 field's 1.27 / 1.28. Longer rows
  // give finer alignment steps relative to the row; shorter ones only add candidates.
  double min_row_length = 0.6;
  // Per sensor axis, the best (sensitivity, alignment row) pairs carried into the joint search.
  int candidates_per_row = 6;
  // Weight of the direction part of the error against its magnitude part in the objective:
  // a stored error that tilts the frame by 0.1 % of |x| (0.06 deg) is far below any
  // solution's direction uncertainty, while the same fraction of |g| is 10 times a good
  // solution's |g| error.
  double direction_weight = 0.25;
};

struct DeviceRepresentation {
  CalibrationParameters parameters;  // exactly what the device will hold (encode and decode)
  StorageError error;                // of `parameters` against the solved ones
};

// The stored parameters for `solved` (see the top of this file). Never worse than rounding each
// number alone, and exactly `solved` when that is representable. Errors as
// encode_calibration_block (parameterOutOfRange, invalidParameters, nonFinite).
Result<DeviceRepresentation> choose_device_representation(const CalibrationParameters& solved,
                                                          sensors::SensorKind sensor, sensors::Hardware hw,
                                                          double magnitude, const RepresentationSearch& search = {});

// The parameters as the device will hold them when `p` is written: the chooser's result.
Result<CalibrationParameters> as_stored_on_device(const CalibrationParameters& p, sensors::SensorKind sensor,
                                                  sensors::Hardware hw, std::string_view output_unit);

// Quality figures of storing a solution (as_stored_error_rms_pct, ...): appended to `quality`.
void add_storage_figures(std::vector<calibration::QualityFigure>& quality, const StorageError& e,
                         sensors::SensorKind sensor);

// The warning `storageCostsAccuracy` when storing costs more than the solution's own predicted
// error (its predicted_* figures in `solution_quality`), or, without those, more than a fixed
// bound (|g| 0.2 %, rate 0.3 %, |m| 0.5 % RMS; docs/calibration.md section 11).
std::optional<calibration::Warning> storage_cost_warning(sensors::SensorKind sensor, const StorageError& e,
                                                         std::span<const calibration::QualityFigure> solution_quality);

// Everything a solve reports about storing its parameters: the figures and, when it applies,
// the warning (or `notStorable` when the device cannot hold them at all). Used by
// calibration::solve for every solution.
void report_storage(calibration::Solution& s, sensors::Hardware hw);

}  // namespace shimmercal::protocol
