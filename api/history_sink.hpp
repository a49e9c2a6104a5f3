#pragma once
// The seam between the calibration service and the history: every solved run is handed to a
// HistorySink, which keeps it (the daemon's implementation is an SQLite file in the state
// directory). The run is kept whole (its raw samples), so any past calibration can be
// re-solved later with either method.
#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "core/calibration/run.hpp"
#include "core/util/error.hpp"

namespace shimmercal::api {

struct HistoryEntry {
  std::string device_name;              // the registry's name, may be empty
  std::string client;                   // who ran it: the client's peer address or id
  std::string method;                   // "shimmer" or "best"
  calibration::CalibrationRun run;      // device info, sensor, range, every step's samples
  nlohmann::json solution;              // as calibration.solve returned it
  std::string created_at;               // ISO 8601 UTC, when it was solved
};

class HistorySink {
 public:
  virtual ~HistorySink() = default;
  // Keeps the entry durably before returning; the id is the entry's `history.get` id.
  virtual Result<int64_t> record(const HistoryEntry& entry) = 0;
};

}  // namespace shimmercal::api
