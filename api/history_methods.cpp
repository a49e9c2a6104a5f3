#include "api/history_methods.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>

#include "api/device_methods.hpp"
#include "api/result_schemas.hpp"
#include "core/calibration/drift.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"
#include "core/protocol/device_uri.hpp"
#include "core/util/file_name.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;

constexpr int kMaxListLimit = 1000;

Schema summary_schema(std::vector<Field> extra = {}) {
  std::vector<Field> fields = {
      required_field("id", Schema::integer().describe("the entry's id (history.get, history.resolve)")),
      required_field("created_at", Schema::string().describe("when the run was solved, ISO 8601 UTC")),
      required_field("device", Schema::object({
                                   required_field("id", Schema::string()),
                                   required_field("name", Schema::string()),
                                   required_field("hardware", Schema::string()),
                                   required_field("firmware", Schema::string()),
                               })),
      required_field("sensor", Schema::string()),
      required_field("range", Schema::object({
                                  optional_field("code", Schema::integer().describe("the chip's range code")),
                                  optional_field("name", Schema::string().describe("full scale as the API names ranges: \"2\", \"1.3\"")),
                                  optional_field("label", Schema::string().describe("for people: \"±2 g\"")),
                              }).describe("empty when the recording lacks the chip or the range")),
      required_field("rate_hz", Schema::number()),
      required_field("method", Schema::string().describe("the method of the stored solution")),
      required_field("client", Schema::string().describe("who ran it")),
      required_field("quality", Schema::object({
                                    required_field("figures", Schema::array(Schema::object({
                                                                  required_field("name", Schema::string()),
                                                                  required_field("value", Schema::number()),
                                                                  required_field("unit", Schema::string()),
                                                              }))),
                                    required_field("warnings", Schema::array(Schema::string())
                                                                   .describe("warning codes of the stored solution")),
                                    optional_field("error", Schema::string().describe("the error code, when the "
                                                                                      "stored result is an error")),
                                })),
      required_field("steps", Schema::array(Schema::object({
                                  required_field("step", Schema::string()),
                                  required_field("samples", Schema::integer()),
                              })).describe("the steps in the order done, with the calibrated sensor's sample count")),
  };
  for (auto& f : extra) fields.push_back(std::move(f));
  return Schema::object(std::move(fields));
}

// The newest face run of the same device recorded before `id`: its faces calibrate the
// accelerometer that gives a magnetometer run its alignment.
std::vector<calibration::CalibrationRun> related_face_runs(const HistoryService& history, int64_t id,
                                                           const calibration::CalibrationRun& run,
                                                           std::vector<std::string>& notes) {
  std::vector<calibration::CalibrationRun> related;
  if (run.sensor != sensors::SensorKind::Mag) return related;
  HistoryQuery q;
  q.device = run.device.id;
  q.before = id;
  q.limit = 100;
  auto page = history.list(q);
  if (!page) return related;
  for (const auto& e : page->entries) {
    if (e.sensor != "lnAccel" && e.sensor != "wrAccel") continue;
    auto rec = history.get(e.id, true);
    if (!rec || !rec->recording) continue;
    auto parsed = formats::read_recording(*rec->recording);
    if (!parsed || !parsed->latest("x+")) continue;
    notes.push_back(fmt::format("alignment reference: the faces of history entry {} ({})", e.id, e.created_at));
    related.push_back(std::move(*parsed));
    break;
  }
  return related;
}

// How many earlier entries the search for a previous calibration looks at: enough for years
// of a device's calibrations, bounded so that a history.get stays a few queries.
constexpr int kPreviousCalibrationScan = 200;

struct PreviousCalibration {
  HistorySummary summary;
  calibration::CalibrationParameters parameters;
};

// The search of PreviousCalibrationQuery (history_methods.hpp), newest entries first.
Result<std::optional<PreviousCalibration>> find_previous_calibration(const HistoryService& history,
                                                                     const PreviousCalibrationQuery& q) {
  // The compared calibration's own recording, read only when an entry has as many bytes.
  std::optional<std::size_t> own_bytes;
  std::optional<std::string> own_text;
  const auto own_size = [&]() -> Result<std::size_t> {
    if (!own_bytes) {
      if (q.recording) {
        own_bytes = q.recording->size();
      } else if (q.recording_entry) {
        auto r = history.get(*q.recording_entry, false);
        if (!r) return r.error();
        own_bytes = r->recording_bytes;
      } else {
        own_bytes = 0;
      }
    }
    return *own_bytes;
  };
  const auto same_recording = [&](int64_t id) -> Result<bool> {
    if (!own_text) {
      if (q.recording) {
        own_text = *q.recording;
      } else {
        auto r = history.get(*q.recording_entry, true);
        if (!r) return r.error();
        own_text = r->recording.value_or("");
      }
    }
    auto other = history.get(id, true);
    if (!other) return other.error();
    return other->recording.value_or("") == *own_text;
  };

  HistoryQuery list;
  list.device = q.device_id;
  list.sensor = q.sensor;
  list.before = q.before;
  list.limit = 50;
  std::optional<PreviousCalibration> newest_of_any_method;
  int examined = 0;
  while (examined < kPreviousCalibrationScan) {
    auto page = history.list(list);
    if (!page) return page.error();
    for (const auto& e : page->entries) {
      if (++examined > kPreviousCalibrationScan) break;
      if (e.range_code != q.range_code || (e.quality.is_object() && e.quality.contains("error"))) continue;
      if (newest_of_any_method && e.method != q.method) continue;  // only the same method can still win
      auto record = history.get(e.id, false);
      if (!record) return record.error();
      auto solution = formats::solution_from_json(record->solution);
      if (!solution || solution->output_unit != q.output_unit) continue;
      if (q.recording || q.recording_entry) {
        auto bytes = own_size();
        if (!bytes) return bytes.error();
        if (record->recording_bytes == *bytes && *bytes > 0) {
          auto same = same_recording(e.id);
          if (!same) return same.error();
          if (*same) continue;
        }
      }
      PreviousCalibration found{e, solution->parameters};
      if (e.method == q.method) return std::optional<PreviousCalibration>(std::move(found));
      newest_of_any_method = std::move(found);
    }
    if (!page->next_before) break;
    list.before = page->next_before;
  }
  return newest_of_any_method;
}

std::optional<sensors::Chip> chip_named(const json& chips, sensors::SensorKind sensor) {
  const std::string key(sensors::sensor_api_name(sensor));
  if (!chips.is_object() || !chips.contains(key) || !chips[key].is_string()) return std::nullopt;
  return sensors::parse_chip(chips[key].get<std::string>());
}

Error corrupt_entry(int64_t id, const std::string& what) {
  return make_error("historyCorrupt", fmt::format("history entry {}: {}", id, what),
                    "the entry's metadata is still available through history.get; re-solve its run with "
                    "history.resolve");
}

// "2026-03-01T12:34:56.789Z" -> "20260301T123456Z".
std::string compact_time(std::string_view iso) {
  std::string out;
  for (const char c : iso.substr(0, std::min<std::size_t>(iso.size(), 19)))
    if (c != '-' && c != ':') out += c;
  return out.empty() ? out : out + "Z";
}

// "±2 g" -> "2g", "±500 deg/s" -> "500dps", "±1.3 Ga" -> "1.3Ga".
std::string compact_range(std::string_view label) {
  std::string out;
  for (std::size_t i = 0; i < label.size(); ++i) {
    if (label.substr(i, 5) == "deg/s") {
      out += "dps";
      i += 4;
    } else if (std::isalnum(static_cast<unsigned char>(label[i])) || label[i] == '.') {
      out += label[i];
    }
  }
  return out;
}

}  // namespace

json history_summary_to_json(const HistorySummary& s) {
  json range = json::object();
  if (s.range_code) range["code"] = *s.range_code;
  if (!s.range.empty()) range["name"] = s.range;
  if (!s.range_label.empty()) range["label"] = s.range_label;
  return json{{"id", s.id},
              {"created_at", s.created_at},
              {"device", {{"id", s.device_id}, {"name", s.device_name}, {"hardware", s.hardware}, {"firmware", s.firmware}}},
              {"sensor", s.sensor},
              {"range", std::move(range)},
              {"rate_hz", s.rate_hz},
              {"method", s.method},
              {"client", s.client},
              {"quality", s.quality},
              {"steps", s.steps}};
}

json history_record_to_json(const HistoryRecord& r) {
  json out = history_summary_to_json(r.summary);
  out["chips"] = r.chips;
  out["solution"] = r.solution;
  out["warnings"] = r.solution.is_object() && r.solution.contains("warnings") ? r.solution["warnings"] : json::array();
  out["recording_format"] = r.recording_format;
  out["recording_bytes"] = r.recording_bytes;
  if (r.recording) out["recording"] = *r.recording;
  return out;
}

Result<json> drift_against_previous(const HistoryService& history, const calibration::Solution& solution,
                                    const PreviousCalibrationQuery& query) {
  auto previous = find_previous_calibration(history, query);
  if (!previous) return previous.error();
  if (!*previous) return json(nullptr);
  json out = formats::drift_to_json(calibration::solution_drift(solution, (*previous)->parameters));
  const HistorySummary& p = (*previous)->summary;
  out["previous"] = {{"history_id", p.id}, {"solved_at", p.created_at}, {"method", p.method}};
  return out;
}

json history_entry_to_json(const HistoryService& history, const HistoryRecord& r) {
  json out = history_record_to_json(r);
  out["drift"] = nullptr;
  auto solution = formats::solution_from_json(r.solution);
  if (!solution) return out;  // an error, or unreadable: nothing to compare
  PreviousCalibrationQuery q;
  q.device_id = r.summary.device_id;
  q.sensor = r.summary.sensor;
  q.range_code = r.summary.range_code;
  q.method = r.summary.method;
  q.output_unit = solution->output_unit;
  q.before = r.summary.id;
  q.recording = r.recording ? &*r.recording : nullptr;
  q.recording_entry = r.summary.id;
  auto drift = drift_against_previous(history, *solution, q);
  if (drift) out["drift"] = std::move(*drift);
  else out["drift_error"] = formats::error_to_json(drift.error());
  return out;
}

std::string history_file_stem(const HistorySummary& s) {
  std::string stem = file_safe(s.device_id) + "_" + file_safe(s.sensor);
  if (const std::string range = compact_range(s.range_label); !range.empty()) stem += "_" + file_safe(range);
  if (const std::string when = compact_time(s.created_at); !when.empty()) stem += "_" + file_safe(when);
  return stem + "_h" + std::to_string(s.id);
}

Result<formats::ParameterFile> history_parameter_file(const HistoryRecord& r) {
  const HistorySummary& s = r.summary;
  if (r.solution.is_object() && r.solution.contains("error")) {
    return make_error("parameterSourceUnavailable",
                      fmt::format("history entry {} holds no parameters: its solve failed ({})", s.id,
                                  r.solution["error"].value("code", "error")),
                      "solve the run again with history.resolve, or export another entry (history.list)");
  }
  auto solution = formats::solution_from_json(r.solution);
  if (!solution) return corrupt_entry(s.id, "the stored solution cannot be read: " + solution.error().message);
  const auto hardware = sensors::parse_hardware(s.hardware);
  if (!hardware) return corrupt_entry(s.id, fmt::format("unknown hardware \"{}\"", s.hardware));
  formats::ParameterFile file;
  file.device.hardware = *hardware;
  file.device.firmware = s.firmware;
  file.device.name = s.device_name;
  // The device id is the Bluetooth address when the device has one, else its URI (or a name
  // of the daemon's own, such as an emulated device's).
  if (auto address = protocol::parse_bt_address(s.device_id)) {
    file.device.address = address->to_string();
  } else if (auto uri = protocol::parse_device_uri(s.device_id)) {
    file.device.uri = protocol::to_string(*uri);
  } else if (file.device.name.empty()) {
    file.device.name = s.device_id;
  }
  file.device.chips.ln_accel = chip_named(r.chips, sensors::SensorKind::LnAccel);
  file.device.chips.wr_accel = chip_named(r.chips, sensors::SensorKind::WrAccel);
  file.device.chips.gyro = chip_named(r.chips, sensors::SensorKind::Gyro);
  file.device.chips.mag = chip_named(r.chips, sensors::SensorKind::Mag);

  const auto chip = file.device.chips.of(solution->sensor);
  const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(solution->sensor, *chip) : nullptr;
  const sensors::RangeSpec* range = table && s.range_code ? table->find_code(uint8_t(*s.range_code)) : nullptr;
  if (!range) {
    return make_error("invalidRange",
                      fmt::format("history entry {} does not name the chip and range of its {}, which a parameter "
                                  "file needs for its section",
                                  s.id, sensors::sensor_display_name(solution->sensor)),
                      "its recording lacks the device's chips or ranges; the parameters are in history.get's "
                      "solution (params.set takes them)");
  }
  file.sets.push_back(formats::parameter_set_from_solution(*solution, *range, s.created_at, s.id));
  return file;
}

Result<json> export_history_entry(const HistoryService& history, int64_t id) {
  auto record = history.get(id, true);
  if (!record) return record.error();
  if (!record->recording || record->recording->empty()) {
    return make_error("historyCorrupt", fmt::format("history entry {} has no stored recording", id),
                      "the entry's metadata and solution are still available through history.get");
  }
  const std::string stem = history_file_stem(record->summary);
  json out = {{"id", id}, {"recording", {{"filename", stem + ".jsonl"}, {"text", *record->recording}}}};
  auto file = history_parameter_file(*record);
  if (file) {
    out["ini"] = {{"filename", stem + ".ini"}, {"text", formats::write_parameter_file(*file)}};
  } else {
    out["ini"] = nullptr;
    out["ini_error"] = formats::error_to_json(file.error());
  }
  return out;
}

Result<json> resolve_history_entry(const HistoryService& history, int64_t id, const std::string& method) {
  std::vector<calibration::Method> methods;
  if (method == "both") methods = {calibration::Method::Shimmer, calibration::Method::Best};
  else if (auto m = calibration::parse_method(method)) methods = {*m};
  else return make_error("invalidParams", fmt::format("unknown method \"{}\"", method), "shimmer, best or both");

  auto record = history.get(id, true);
  if (!record) return record.error();
  auto run = formats::read_recording(record->recording.value_or(""));
  if (!run) {
    return make_error("historyCorrupt",
                      fmt::format("the recording of history entry {} cannot be read: {}", id, run.error().message),
                      "the entry's metadata and stored solution are still available through history.get");
  }
  std::vector<std::string> notes;
  const auto related = related_face_runs(history, id, *run, notes);
  auto outcomes = calibration::solve_side_by_side(*run, methods, related);
  for (auto& o : outcomes) o.notes.insert(o.notes.begin(), notes.begin(), notes.end());
  json out = formats::side_by_side_to_json(*run, outcomes);
  out["id"] = id;
  out["created_at"] = record->summary.created_at;
  out["stored"] = record->solution;
  return out;
}

void register_history_methods(MethodTable& table, const HistoryService& history, BlockingRunner run) {
  const std::vector<std::string> sensor_names = {"lnAccel", "wrAccel", "gyro", "mag", "accel"};
  table.add(MethodSpec{
      .name = "history.list",
      .summary = "Past calibration runs, newest first, without their samples.",
      .description = "Pages of at most `limit` entries; pass the returned `next_before` as `before` for the next "
                     "(older) page. `persistent` is false when the daemon has no state directory and keeps the "
                     "history in memory only.",
      .params = Schema::object({
          optional_field("device", device_id_schema().describe("only this device id")),
          optional_field("sensor", Schema::string().one_of(sensor_names).describe("only runs of this sensor")),
          optional_field("limit", Schema::integer().minimum(1).maximum(kMaxListLimit), json(50)),
          optional_field("before", Schema::integer().minimum(1).describe("only entries older than this id")),
      }),
      .result = Schema::object({
          required_field("entries", Schema::array(summary_schema())),
          optional_field("next_before", Schema::integer().describe("absent on the last page")),
          required_field("persistent", Schema::boolean()),
      }),
      .errors = {"historyUnavailable"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&history, run](const json& params, const std::shared_ptr<ClientSession>&, Responder respond) {
            HistoryQuery q;
            if (params.contains("device")) q.device = params["device"].get<std::string>();
            if (params.contains("sensor")) {
              q.sensor = std::string(sensors::sensor_api_name(*sensors::parse_sensor_kind(params["sensor"].get<std::string>())));
            }
            if (params.contains("before")) q.before = params["before"].get<int64_t>();
            q.limit = params["limit"].get<int>();
            run_and_reply(run, std::move(respond), [&history, q]() -> Result<json> {
              auto page = history.list(q);
              if (!page) return page.error();
              json entries = json::array();
              for (const auto& e : page->entries) entries.push_back(history_summary_to_json(e));
              json out{{"entries", std::move(entries)}, {"persistent", history.persistent()}};
              if (page->next_before) out["next_before"] = *page->next_before;
              return out;
            });
          },
  });
  table.add(MethodSpec{
      .name = "history.get",
      .summary = "One past run: metadata, the stored solution with its quality and warnings; the samples on request.",
      .description = "With `samples: true` the result carries the run recording (`recording`, the text of a "
                     "`shimmercal-recording/1` file, docs/formats.md), which `shimmercal solve` reads as it is. "
                     "`drift` compares the stored solution with the previous calibration of the same device, sensor "
                     "and range: the newest earlier entry from another recording with parameters in the same output "
                     "unit, of the same method when there is one, else of any method (docs/formats.md, \"Drift\").",
      .params = Schema::object({
          required_field("id", Schema::integer().minimum(1)),
          optional_field("samples", Schema::boolean().describe("include the run recording"), json(false)),
      }),
      .result = summary_schema({
          required_field("chips", Schema::map(Schema::string()).describe("chip per sensor")),
          required_field("solution", method_outcome_schema().describe("the stored solution, or the error it was")),
          required_field("warnings", warnings_schema("the stored solution's warnings")),
          required_field("recording_format", Schema::string()),
          required_field("recording_bytes", Schema::integer()),
          optional_field("recording", Schema::string().describe("only with samples: true")),
          required_field("drift", drift_schema()),
          optional_field("drift_error", error_object_schema("the previous calibration could not be looked up")),
      }),
      .errors = {"historyNotFound", "historyUnavailable"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&history, run](const json& params, const std::shared_ptr<ClientSession>&, Responder respond) {
            const auto id = params["id"].get<int64_t>();
            const bool samples = params["samples"].get<bool>();
            run_and_reply(run, std::move(respond), [&history, id, samples]() -> Result<json> {
              auto r = history.get(id, samples);
              if (!r) return r.error();
              return history_entry_to_json(history, *r);
            });
          },
  });
  table.add(MethodSpec{
      .name = "history.export",
      .summary = "One past run as files: its recording and its solution as a parameter file (.ini).",
      .description = "`recording.text` is the run recording as the history keeps it (`shimmercal-recording/1`, "
                     "which `shimmercal solve` reads); `ini.text` the stored solution as a parameter file "
                     "(`shimmercal-parameters/1`, docs/formats.md): [device] from what the entry knows (id, name, "
                     "hardware, firmware, chips) and one section for the run's sensor and range with its provenance "
                     "(solved_at, method, history_id, quality). The file names say device, sensor, range, date and "
                     "id (`sim-1_lnAccel_2g_20260301T123456Z_h42.ini`) and are safe as one path component. `ini` is "
                     "null, and `ini_error` says why, when the stored result is an error or the recording lacks the "
                     "chip or range. Text in the reply: nothing is written on the daemon's host.",
      .params = Schema::object({required_field("id", Schema::integer().minimum(1))}),
      .result = Schema::object({
          required_field("id", Schema::integer()),
          required_field("recording", Schema::object({
                                          required_field("filename", Schema::string()),
                                          required_field("text", Schema::string()),
                                      })),
          required_field("ini", Schema::object({
                                    required_field("filename", Schema::string()),
                                    required_field("text", Schema::string()),
                                }).nullable()),
          optional_field("ini_error", error_object_schema("why there is no parameter file")),
      }),
      .errors = {"historyNotFound", "historyCorrupt", "historyUnavailable"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&history, run](const json& params, const std::shared_ptr<ClientSession>&, Responder respond) {
            const auto id = params["id"].get<int64_t>();
            run_and_reply(run, std::move(respond), [&history, id]() { return export_history_entry(history, id); });
          },
  });
  table.add(MethodSpec{
      .name = "history.resolve",
      .summary = "Solves a past run again from its stored samples, side by side with the stored solution.",
      .description = "The same comparison as `shimmercal solve --method both`: `solutions` holds one entry per "
                     "method, a solution or `{method, error}`. A magnetometer run takes its alignment from the "
                     "newest earlier accelerometer face run of the same device in the history (a note says which). "
                     "Nothing is written: the stored entry stays as it was.",
      .params = Schema::object({
          required_field("id", Schema::integer().minimum(1)),
          optional_field("method", Schema::string().one_of({"shimmer", "best", "both"}), json("both")),
      }),
      .result = Schema::object({
          required_field("id", Schema::integer()),
          required_field("created_at", Schema::string()),
          required_field("sensor", Schema::string()),
          required_field("device", Schema::object({
                                       required_field("id", Schema::string()),
                                       required_field("hardware", Schema::string()),
                                       required_field("firmware", Schema::string()),
                                       required_field("rate_hz", Schema::number()),
                                       optional_field("chip", Schema::string()),
                                       optional_field("range", Schema::string().describe("for people: \"±2 g\"")),
                                   })),
          required_field("stored", method_outcome_schema().describe("the solution kept when the run was solved")),
          required_field("solutions", Schema::array(method_outcome_schema()).describe("one per method, in order")),
      }),
      .errors = {"historyNotFound", "historyCorrupt", "historyUnavailable"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&history, run](const json& params, const std::shared_ptr<ClientSession>&, Responder respond) {
            const auto id = params["id"].get<int64_t>();
            const auto method = params["method"].get<std::string>();
            run_and_reply(run, std::move(respond),
                          [&history, id, method]() { return resolve_history_entry(history, id, method); });
          },
  });
}

}  // namespace shimmercal::api
