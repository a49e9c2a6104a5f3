#pragma once
// history.list, history.get, history.export and history.resolve: past calibration runs, kept
// whole (raw samples included) by a HistorySink, read back through the HistoryService the
// daemon implements (an SQLite file; api/ knows nothing of SQLite), and each solution's drift
// against the previous calibration.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "api/dispatcher.hpp"
#include "core/calibration/solution.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/util/error.hpp"

namespace shimmercal::api {

struct HistoryQuery {
  std::optional<std::string> device;  // device id, exactly
  std::optional<std::string> sensor;  // API sensor name ("lnAccel", ...)
  std::optional<int64_t> before;      // only entries with a smaller id (paging)
  int limit = 50;
};

// A stored run without its samples.
struct HistorySummary {
  int64_t id = 0;
  std::string created_at;  // ISO 8601 UTC
  std::string device_id;
  std::string device_name;
  std::string hardware;
  std::string firmware;
  std::string sensor;                 // API name
  std::optional<int> range_code;      // the chip's code, when known
  std::string range;                  // full scale as the API names ranges ("2", "1.3"); empty when unknown
  std::string range_label;            // "±2 g"; empty when unknown
  double rate_hz = 0;
  std::string method;                 // "shimmer" or "best"
  std::string client;
  nlohmann::json quality;             // {figures: [{name, value, unit}], warnings: [code], error?}
  nlohmann::json steps;               // [{step, samples}] (samples of the calibrated sensor)
};

struct HistoryPage {
  std::vector<HistorySummary> entries;  // newest first
  std::optional<int64_t> next_before;   // pass as `before` for the next page; empty on the last page
};

struct HistoryRecord {
  HistorySummary summary;
  nlohmann::json chips;     // {sensor: chip name}
  nlohmann::json solution;  // as calibration.solve returned it
  std::string recording_format;
  std::size_t recording_bytes = 0;
  std::optional<std::string> recording;  // the run recording text, when asked for
};

class HistoryService {
 public:
  virtual ~HistoryService() = default;
  virtual Result<HistoryPage> list(const HistoryQuery& query) const = 0;
  // historyNotFound when no entry has that id.
  virtual Result<HistoryRecord> get(int64_t id, bool with_recording) const = 0;
  // False when the history lives in memory only (no state directory).
  virtual bool persistent() const = 0;
};


// JSON forms shared by the methods (and by `shimmercal history`).
nlohmann::json history_summary_to_json(const HistorySummary& s);
nlohmann::json history_record_to_json(const HistoryRecord& r);
// history.get: history_record_to_json with `drift` against the entry's previous calibration
// (null when there is none; `drift_error` when it could not be looked up).
nlohmann::json history_entry_to_json(const HistoryService& history, const HistoryRecord& r);

// What identifies a calibration's predecessor in the history (docs/formats.md, "Drift"): the
// newest earlier entry of the same device id, sensor and range (an unknown range matches only
// an unknown one) whose stored solution has parameters in the same output unit and comes
// from another recording (solving one run again is no new calibration); among those the
// newest of the same method when there is one, else the newest of any method.
struct PreviousCalibrationQuery {
  std::string device_id;
  std::string sensor;              // API name
  std::optional<int> range_code;
  std::string method;              // preferred: "shimmer" or "best"
  std::string output_unit;
  std::optional<int64_t> before;   // only entries older than this id; none: every entry
  // The recording of the calibration being compared (entries with the same text are the same
  // run): its text, or the id of the entry that holds it.
  const std::string* recording = nullptr;
  std::optional<int64_t> recording_entry;
};
// {previous: {history_id, solved_at, method}, offset, sensitivity_percent, alignment_deg,
//  exceeds_uncertainty} (core/calibration/drift.hpp, formats::drift_to_json), or null when
// the history holds no previous calibration.
Result<nlohmann::json> drift_against_previous(const HistoryService& history, const calibration::Solution& solution,
                                              const PreviousCalibrationQuery& query);

// history.export: the entry's recording as the history keeps it and its solution as a
// parameter file, with file names from the device, sensor, range, date and id:
// {id, recording: {filename, text}, ini: {filename, text} | null, ini_error?}. `ini` is null
// (and `ini_error` says why) when the stored result is an error or the chip or range is unknown.
Result<nlohmann::json> export_history_entry(const HistoryService& history, int64_t id);
// The parameter file of an entry: [device] from what the entry knows (id, name, hardware,
// firmware, chips) and one set from its stored solution with its provenance (solved_at,
// method, history_id, quality). Error historyCorrupt when the stored solution cannot be read,
// parameterSourceUnavailable when it is an error, invalidRange when the chip or range is unknown.
Result<formats::ParameterFile> history_parameter_file(const HistoryRecord& r);
// "sim-1_lnAccel_2g_20260301T123456Z_h42": the stem of the entry's exported files.
std::string history_file_stem(const HistorySummary& s);
// Re-solves a stored run with the methods of `method` ("shimmer", "best" or "both"),
// side by side with the stored solution. A magnetometer run gets its alignment reference
// from the newest earlier accelerometer face run of the same device in the history.
Result<nlohmann::json> resolve_history_entry(const HistoryService& history, int64_t id, const std::string& method);

// Reads and re-solves take milliseconds and touch the disk: they run through `run`
// (BlockingRunner, api/dispatcher.hpp).
void register_history_methods(MethodTable& table, const HistoryService& history, BlockingRunner run = {});

}  // namespace shimmercal::api
