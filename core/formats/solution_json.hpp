#pragma once
// JSON forms of calibration parameters, solutions and errors, in the manual's units
// (design.md §5): offset [x, y, z] in counts, sensitivity [x, y, z] in counts per unit,
// alignment [[row 0], [row 1], [row 2]]. One writer for the CLI, the API and the history.
#include <nlohmann/json_fwd.hpp>
#include <vector>

#include "core/calibration/drift.hpp"
#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/calibration/solution.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/util/error.hpp"

namespace shimmercal::formats {

nlohmann::json parameters_to_json(const calibration::CalibrationParameters& p);
// Reads the form above; the error names the field. Values are validated (finite,
// non-zero sensitivities, invertible alignment).
Result<calibration::CalibrationParameters> parameters_from_json(const nlohmann::json& j);

// {method, sensor, output_unit, parameters, quality: [{name, value, unit, description}],
//  uncertainty?, warnings: [{code, message, hint}]}
nlohmann::json solution_to_json(const calibration::Solution& s);
// Reads the form solution_to_json writes (the history keeps solutions in it); the error
// (invalidParameters) names the field. Fields solution_to_json leaves out may be absent
// (quality, warnings, uncertainty); parameter_units is not read.
Result<calibration::Solution> solution_from_json(const nlohmann::json& j);
// {offset: {per_axis, norm, unit, exceeds_uncertainty}, sensitivity_percent: {per_axis,
//  max_abs, exceeds_uncertainty}, alignment_deg: {per_axis, rotation, exceeds_uncertainty},
//  exceeds_uncertainty}; an unknown comparison is null.
nlohmann::json drift_to_json(const calibration::Drift& d);
// {code, message, hint}
nlohmann::json error_to_json(const Error& e);
// [{name, value, unit, description}] and [{code, message, hint}], as in a solution.
nlohmann::json figures_to_json(const std::vector<calibration::QualityFigure>& figures);
nlohmann::json warnings_to_json(const std::vector<calibration::Warning>& warnings);
// {error_rms_pct, error_max_pct, norm_error_rms_pct, norm_error_max_pct, direction_error_rms_deg}:
// what storing parameters on the device costs (the as_stored_* figures of a solution).
nlohmann::json storage_error_to_json(const protocol::StorageError& e);

// {id, hardware, firmware, rate_hz, chip?, range?}: the device and the calibrated sensor's
// chip and range label, when known.
nlohmann::json device_summary_to_json(const calibration::CalibrationRun& run);
// One method's outcome: the solution, or {method, error}; `notes` when there are any.
nlohmann::json outcome_to_json(const calibration::MethodOutcome& outcome);
// {sensor, device, solutions: [outcome...]}: a run solved side by side
// (calibration::solve_side_by_side).
nlohmann::json side_by_side_to_json(const calibration::CalibrationRun& run,
                                    const std::vector<calibration::MethodOutcome>& outcomes);

}  // namespace shimmercal::formats
