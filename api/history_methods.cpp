#include "api/history_methods.hpp"

#include <fmt/format.h>

#include "api/device_methods.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"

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

Schema solution_schema() {
  return Schema::object({}).allow_other_fields().describe(
      "a solution {method, sensor, output_unit, parameters, quality, warnings, uncertainty?} or "
      "{method, error} (docs/formats.md)");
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
                     "`shimmercal-recording/1` file, docs/formats.md), which `shimmercal solve` reads as it is.",
      .params = Schema::object({
          required_field("id", Schema::integer().minimum(1)),
          optional_field("samples", Schema::boolean().describe("include the run recording"), json(false)),
      }),
      .result = summary_schema({
          required_field("chips", Schema::map(Schema::string()).describe("chip per sensor")),
          required_field("solution", solution_schema()),
          required_field("warnings", Schema::array(Schema::any()).describe("the stored solution's warnings")),
          required_field("recording_format", Schema::string()),
          required_field("recording_bytes", Schema::integer()),
          optional_field("recording", Schema::string().describe("only with samples: true")),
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
              return history_record_to_json(*r);
            });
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
          required_field("device", Schema::object({}).allow_other_fields().describe(
                                       "{id, hardware, firmware, rate_hz, chip?, range?}")),
          required_field("stored", solution_schema().describe("the solution kept when the run was solved")),
          required_field("solutions", Schema::array(solution_schema()).describe("one per method, in order")),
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
