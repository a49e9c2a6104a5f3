#include "core/formats/procedure_json.hpp"

#include <nlohmann/json.hpp>

#include "core/formats/solution_json.hpp"

namespace shimmercal::formats {

using nlohmann::json;

json live_values_to_json(const procedure::LiveValues& v) {
  json out = json::object();
  if (v.face_up) out["face_up"] = *v.face_up;
  if (v.tilt_deg) out["tilt_deg"] = *v.tilt_deg;
  if (v.still_s) out["still_s"] = *v.still_s;
  if (v.rotation_deg) out["rotation_deg"] = {v.rotation_deg->x(), v.rotation_deg->y(), v.rotation_deg->z()};
  if (v.turn_deg) out["turn_deg"] = *v.turn_deg;
  if (v.poses) out["poses"] = *v.poses;
  if (v.coverage_pct) out["coverage_pct"] = *v.coverage_pct;
  if (!v.coverage_bins.empty()) out["coverage_bins"] = v.coverage_bins;
  if (v.pole_gap_deg) out["pole_gap_deg"] = *v.pole_gap_deg;
  if (v.coverage_pct) out["missing_regions"] = v.missing_regions;
  if (v.fit_error_pct) out["fit_error_pct"] = *v.fit_error_pct;
  if (v.overflow_samples) out["overflow_samples"] = *v.overflow_samples;
  return out;
}

json step_summary_to_json(const procedure::StepSummary& s) {
  json j{{"step", s.step},         {"t_begin_s", s.t_begin_s},
         {"t_end_s", s.t_end_s},   {"samples", s.samples},
         {"message", s.message},   {"figures", figures_to_json(s.figures)},
         {"warnings", warnings_to_json(s.warnings)}};
  if (s.requested) j["requested"] = *s.requested;
  return j;
}

json event_to_json(const procedure::Event& event) {
  struct ToJson {
    json operator()(const procedure::StepStarted& e) const {
      return {{"step", e.step}, {"t_s", e.t_s}, {"instruction", e.instruction}};
    }
    json operator()(const procedure::StepProgress& e) const {
      return {{"step", e.step},       {"t_s", e.t_s},         {"fraction", e.fraction},
              {"still", e.still},     {"message", e.message}, {"live", live_values_to_json(e.live)}};
    }
    json operator()(const procedure::StepCompleted& e) const {
      json j = {{"step", e.summary.step}, {"summary", step_summary_to_json(e.summary)}};
      if (e.summary.requested) j["requested"] = *e.summary.requested;
      return j;
    }
    json operator()(const procedure::StepFailed& e) const {
      return {{"step", e.step}, {"t_s", e.t_s}, {"error", error_to_json(e.error)}};
    }
    json operator()(const procedure::SolutionReady& e) const { return {{"solution", solution_to_json(e.solution)}}; }
  };
  json out = std::visit(ToJson{}, event);
  out["type"] = std::string(procedure::event_name(event));
  return out;
}

}  // namespace shimmercal::formats
