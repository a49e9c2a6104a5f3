#include "core/formats/solution_json.hpp"
#include "core/formats/parameter_units.hpp"

#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/calibration/captures.hpp"
#include "core/calibration/errors.hpp"

namespace shimmercal::formats {
namespace {

using nlohmann::json;

json vec_json(const Vec3& v) { return json::array({v[0], v[1], v[2]}); }
json mat_json(const Mat3& m) {
  json rows = json::array();
  for (int i = 0; i < 3; ++i) rows.push_back(vec_json(m.row(i).transpose()));
  return rows;
}

Error bad_field(const std::string& what) {
  return make_error(calibration::codes::kInvalidParameters, what,
                    "parameters are {\"offset\": [3 numbers], \"sensitivity\": [3 numbers], \"alignment\": [3 rows "
                    "of 3 numbers]}");
}

Result<Vec3> vec_from(const json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) return bad_field(fmt::format("field \"{}\" is missing", key));
  if (!it->is_array() || it->size() != 3) return bad_field(fmt::format("field \"{}\" must be 3 numbers", key));
  Vec3 v;
  for (std::size_t i = 0; i < 3; ++i) {
    if (!(*it)[i].is_number()) return bad_field(fmt::format("field \"{}\"[{}] must be a number", key, i));
    v[int(i)] = (*it)[i].get<double>();
  }
  return v;
}

}  // namespace

json parameters_to_json(const calibration::CalibrationParameters& p) {
  return json{{"offset", vec_json(p.offset)}, {"sensitivity", vec_json(p.sensitivity)}, {"alignment", mat_json(p.alignment)}};
}

Result<calibration::CalibrationParameters> parameters_from_json(const json& j) {
  if (!j.is_object()) return bad_field("parameters must be a JSON object");
  calibration::CalibrationParameters p;
  auto offset = vec_from(j, "offset");
  if (!offset) return offset.error();
  auto sens = vec_from(j, "sensitivity");
  if (!sens) return sens.error();
  p.offset = *offset;
  p.sensitivity = *sens;
  const auto a = j.find("alignment");
  if (a == j.end()) return bad_field("field \"alignment\" is missing");
  if (!a->is_array() || a->size() != 3) return bad_field("field \"alignment\" must be 3 rows");
  for (std::size_t i = 0; i < 3; ++i) {
    const json& row = (*a)[i];
    if (!row.is_array() || row.size() != 3) return bad_field(fmt::format("field \"alignment\"[{}] must be 3 numbers", i));
    for (std::size_t k = 0; k < 3; ++k) {
      if (!row[k].is_number()) return bad_field(fmt::format("field \"alignment\"[{}][{}] must be a number", i, k));
      p.alignment(int(i), int(k)) = row[k].get<double>();
    }
  }
  if (auto v = calibration::validate(p); !v) return v.error();
  return p;
}

json figures_to_json(const std::vector<calibration::QualityFigure>& figures) {
  json out = json::array();
  for (const auto& q : figures)
    out.push_back({{"name", q.name}, {"value", q.value}, {"unit", q.unit}, {"description", q.description}});
  return out;
}

json warnings_to_json(const std::vector<calibration::Warning>& warnings) {
  json out = json::array();
  for (const auto& w : warnings) out.push_back({{"code", w.code}, {"message", w.message}, {"hint", w.hint}});
  return out;
}

json storage_error_to_json(const protocol::StorageError& e) {
  return {{"error_rms_pct", e.error_rms_pct},
          {"error_max_pct", e.error_max_pct},
          {"norm_error_rms_pct", e.norm_error_rms_pct},
          {"norm_error_max_pct", e.norm_error_max_pct},
          {"direction_error_rms_deg", e.direction_error_rms_deg}};
}

json parameter_units_json(sensors::SensorKind sensor, std::string_view output_unit) {
  std::string per;
  if (output_unit == "local") {
    per = "counts per local unit (the field's magnitude taken as 1)";
  } else if (!output_unit.empty()) {
    per = fmt::format("counts per {}", output_unit);
  } else {
    switch (sensor) {
      case sensors::SensorKind::LnAccel:
      case sensors::SensorKind::WrAccel: per = "counts per m/s^2"; break;
      case sensors::SensorKind::Gyro: per = "counts per deg/s"; break;
      case sensors::SensorKind::Mag: per = "counts per Ga"; break;
    }
  }
  return json{{"offset", "counts"},
              {"sensitivity", per},
              {"alignment", "unitless: row i is sensor axis i in the case frame"}};
}

json solution_to_json(const calibration::Solution& s) {
  json out{{"method", std::string(calibration::method_name(s.method))},
           {"sensor", std::string(sensors::sensor_api_name(s.sensor))},
           {"output_unit", s.output_unit},
           {"parameters", parameters_to_json(s.parameters)},
           {"parameter_units", parameter_units_json(s.sensor, s.output_unit)},
           {"quality", figures_to_json(s.quality)},
           {"warnings", warnings_to_json(s.warnings)}};
  if (s.uncertainty)
    out["uncertainty"] = {{"offset_sd", vec_json(s.uncertainty->offset_sd)},
                          {"sensitivity_sd", vec_json(s.uncertainty->sensitivity_sd)},
                          {"alignment_sd", mat_json(s.uncertainty->alignment_sd)}};
  return out;
}

Result<calibration::Solution> solution_from_json(const json& j) {
  if (!j.is_object()) return bad_field("a solution must be a JSON object");
  calibration::Solution s;
  const auto method = calibration::parse_method(j.value("method", ""));
  if (!method) return bad_field(fmt::format("solution field \"method\" must be shimmer or best, not {}", j.value("method", json()).dump()));
  s.method = *method;
  const auto sensor = sensors::parse_sensor_kind(j.value("sensor", ""));
  if (!sensor) return bad_field(fmt::format("solution field \"sensor\" names no sensor: {}", j.value("sensor", json()).dump()));
  s.sensor = *sensor;
  if (j.contains("output_unit") && !j["output_unit"].is_string()) return bad_field("solution field \"output_unit\" must be text");
  s.output_unit = j.value("output_unit", "");
  auto parameters = parameters_from_json(j.value("parameters", json()));
  if (!parameters) return parameters.error();
  s.parameters = *parameters;
  for (const auto& q : j.value("quality", json::array())) {
    if (!q.is_object() || !q.contains("name") || !q["name"].is_string() || !q.contains("value") || !q["value"].is_number())
      return bad_field("solution field \"quality\" must hold {name, value, unit, description} entries");
    s.add_figure(q["name"].get<std::string>(), q["value"].get<double>(), q.value("unit", ""), q.value("description", ""));
  }
  for (const auto& w : j.value("warnings", json::array())) {
    if (!w.is_object() || !w.contains("code") || !w["code"].is_string())
      return bad_field("solution field \"warnings\" must hold {code, message, hint} entries");
    s.warnings.push_back({w["code"].get<std::string>(), w.value("message", ""), w.value("hint", "")});
  }
  if (const auto u = j.find("uncertainty"); u != j.end() && !u->is_null()) {
    auto offset = vec_from(*u, "offset_sd");
    if (!offset) return offset.error();
    auto sensitivity = vec_from(*u, "sensitivity_sd");
    if (!sensitivity) return sensitivity.error();
    calibration::ParameterUncertainty unc{*offset, *sensitivity, Mat3::Zero()};
    const auto a = u->find("alignment_sd");
    if (a == u->end() || !a->is_array() || a->size() != 3) return bad_field("field \"alignment_sd\" must be 3 rows");
    for (std::size_t i = 0; i < 3; ++i) {
      const json& row = (*a)[i];
      if (!row.is_array() || row.size() != 3) return bad_field(fmt::format("field \"alignment_sd\"[{}] must be 3 numbers", i));
      for (std::size_t k = 0; k < 3; ++k) {
        if (!row[k].is_number()) return bad_field(fmt::format("field \"alignment_sd\"[{}][{}] must be a number", i, k));
        unc.alignment_sd(int(i), int(k)) = row[k].get<double>();
      }
    }
    s.uncertainty = unc;
  }
  return s;
}

namespace {

json exceeds_json(const calibration::Exceeds& e) { return e ? json(*e) : json(nullptr); }

}  // namespace

json drift_to_json(const calibration::Drift& d) {
  return json{{"offset",
               {{"per_axis", vec_json(d.offset.per_axis)},
                {"norm", d.offset.norm},
                {"unit", d.offset.unit},
                {"exceeds_uncertainty", exceeds_json(d.offset.exceeds_uncertainty)}}},
              {"sensitivity_percent",
               {{"per_axis", vec_json(d.sensitivity.per_axis_percent)},
                {"max_abs", d.sensitivity.max_abs_percent},
                {"exceeds_uncertainty", exceeds_json(d.sensitivity.exceeds_uncertainty)}}},
              {"alignment_deg",
               {{"per_axis", vec_json(d.alignment.per_axis_deg)},
                {"rotation", d.alignment.rotation_deg},
                {"exceeds_uncertainty", exceeds_json(d.alignment.exceeds_uncertainty)}}},
              {"exceeds_uncertainty", exceeds_json(d.exceeds_uncertainty)}};
}

json error_to_json(const Error& e) { return json{{"code", e.code}, {"message", e.message}, {"hint", e.hint}}; }

json device_summary_to_json(const calibration::CalibrationRun& run) {
  json d{{"id", run.device.id},
         {"hardware", std::string(sensors::hardware_name(run.device.hardware))},
         {"firmware", run.device.firmware},
         {"rate_hz", run.device.rate_hz}};
  if (const auto ds = calibration::datasheet_for(run.device, run.sensor)) {
    d["chip"] = std::string(sensors::chip_name(ds->chip));
    d["range"] = ds->range_label();
  }
  return d;
}

json outcome_to_json(const calibration::MethodOutcome& outcome) {
  json entry = outcome.solution ? solution_to_json(*outcome.solution)
                                : json{{"method", std::string(calibration::method_name(outcome.method))},
                                       {"error", error_to_json(outcome.solution.error())}};
  if (!outcome.notes.empty()) entry["notes"] = outcome.notes;
  return entry;
}

json side_by_side_to_json(const calibration::CalibrationRun& run,
                          const std::vector<calibration::MethodOutcome>& outcomes) {
  json solutions = json::array();
  for (const auto& o : outcomes) solutions.push_back(outcome_to_json(o));
  return json{{"sensor", std::string(sensors::sensor_api_name(run.sensor))},
              {"device", device_summary_to_json(run)},
              {"solutions", std::move(solutions)}};
}

}  // namespace shimmercal::formats
