#pragma once
// The schemas of the pieces several results share (a device snapshot, parameters, a range,
// a solution, a run's status, an error object), so every method's result schema is built
// from one description of each and the OpenRPC document says the same thing everywhere.
#include <string>

#include "api/schema.hpp"

namespace shimmercal::api {

// {code, message, hint?}: an error or a warning carried inside a result.
Schema error_object_schema(std::string description = {});
// [{code, message, hint}]
Schema warnings_schema(std::string description = {});
// {code, full_scale?, unit?, label?}: a range of a chip (full scale and label when the chip
// is known).
Schema range_schema();
// {offset [3], sensitivity [3], alignment 3x3} in the manual's units (params and results).
Schema parameters_schema();
// {offset, sensitivity, alignment}: the unit of each parameter, in words.
Schema parameter_units_schema();
// [{name, value, unit, description}]
Schema quality_figures_schema();
// What storing parameters on the device costs (protocol::StorageError).
Schema as_stored_schema();
// A solution (formats::solution_to_json).
Schema solution_schema();
// A solution, or {method, error} when that method could not solve the run; notes either way.
Schema method_outcome_schema();
// The change against the previous calibration; null when there is none.
Schema drift_schema();
// A set the device holds, as read (device.get calibration, params.writeToDevice stored).
Schema stored_calibration_schema();
// device.get: the whole state of a device (api::snapshot_json).
Schema device_snapshot_schema();
// params.get and params.set: {device, source, sensors: [entry...]}.
Schema parameters_document_schema();
// A completed step's summary (formats::step_summary_to_json).
Schema step_summary_schema();
// calibration.start and calibration.status: a run.
Schema run_status_schema();
// calibration.beginStep and calibration.endStep.
Schema step_result_schema();
// calibration.solve.
Schema solve_result_schema();

}  // namespace shimmercal::api
