#pragma once
// JSON forms of the guided procedures' events and step summaries (core/procedure/events.hpp):
// the payload of the API's `event` notifications and of calibration.status, and what the
// history keeps of each step. Units are in the names (t_s, fraction 0..1, *_deg, *_pct).
//
//   stepStarted    {type, step, t_s, instruction}
//   stepProgress   {type, step, t_s, fraction, still, message, live: {...}}
//   stepCompleted  {type, step, summary: {step, t_begin_s, t_end_s, samples, message,
//                                         figures: [...], warnings: [...]}}
//   stepFailed     {type, step, t_s, error: {code, message, hint}}
//   solutionReady  {type, solution: {...}}          (formats::solution_to_json)
//
// `live` holds only what the step reports: face_up, tilt_deg, still_s, rotation_deg [x,y,z],
// turn_deg, poses, coverage_pct, coverage_bins [100], pole_gap_deg [+x,-x,+y,-y,+z,-z],
// missing_regions [text], fit_error_pct, overflow_samples.
#include <nlohmann/json_fwd.hpp>

#include "core/procedure/events.hpp"

namespace shimmercal::formats {

nlohmann::json event_to_json(const procedure::Event& event);
nlohmann::json live_values_to_json(const procedure::LiveValues& live);
nlohmann::json step_summary_to_json(const procedure::StepSummary& summary);

}  // namespace shimmercal::formats
