#pragma once
// The calibration history: one SQLite file (`<state>/history.sqlite`) holding every solved
// run with its recording (the raw samples), its solution, quality, and who ran it.
// Durable on return from record(): WAL journal with synchronous=FULL, one transaction per
// run. Schema in docs/formats.md ("Calibration history"); migrations by PRAGMA user_version.
//
// Thread-safe: one connection behind a mutex (calls are serialised; every call is short).
// Other processes may read the file at the same time (WAL), e.g. `shimmercal history`.
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "api/history_methods.hpp"
#include "api/history_sink.hpp"

struct sqlite3;

namespace shimmercal::storage {

inline constexpr const char* kHistoryFileName = "history.sqlite";
// The schema this build writes; files with a larger user_version are refused.
inline constexpr int kHistorySchemaVersion = 1;

struct HistoryOpenOptions {
  bool read_only = false;   // no migrations, no writes; a corrupt file is reported, not moved
  int busy_timeout_ms = 5000;
  bool check_integrity = true;  // PRAGMA quick_check at open (read-write opens)
};

class HistoryStore final : public api::HistorySink, public api::HistoryService {
 public:
  // Opens (creating when missing) the history at `path`; ":memory:" keeps it in memory.
  // A file that is not a database or fails the integrity check is renamed to
  // `<path>.corrupt-<UTC time>` (with its -wal and -shm) and a fresh one is started; what
  // happened is added to `notices`. A file of a newer schema is refused (historyTooNew)
  // and left untouched.
  static Result<std::unique_ptr<HistoryStore>> open(const std::string& path, const HistoryOpenOptions& options,
                                                    std::vector<std::string>* notices = nullptr);
  static Result<std::unique_ptr<HistoryStore>> open(const std::string& path) { return open(path, {}, nullptr); }
  ~HistoryStore() override;
  HistoryStore(const HistoryStore&) = delete;
  HistoryStore& operator=(const HistoryStore&) = delete;

  // api::HistorySink: keeps the entry (its recording, solution and quality summary) in one
  // transaction; the returned id is durable. created_at defaults to now.
  Result<int64_t> record(const api::HistoryEntry& entry) override;

  // api::HistoryService
  Result<api::HistoryPage> list(const api::HistoryQuery& query) const override;
  Result<api::HistoryRecord> get(int64_t id, bool with_recording) const override;
  bool persistent() const override { return path_ != ":memory:"; }

  const std::string& path() const { return path_; }
  int schema_version() const { return schema_version_; }

 private:
  struct Statements;
  HistoryStore(std::string path, sqlite3* db, bool read_only);
  Result<void> prepare();
  Error sqlite_error(const char* what) const;

  std::string path_;
  sqlite3* db_ = nullptr;
  bool read_only_ = false;
  int schema_version_ = 0;
  std::unique_ptr<Statements> statements_;
  mutable std::mutex mutex_;
};

// `<state_dir>/history.sqlite`.
std::string history_path(const std::string& state_dir);

// The state directory shimmercald takes when none is configured: the first path of systemd's
// $STATE_DIRECTORY (StateDirectory=, possibly several, colon-separated); empty when unset.
// The daemon and the command line find the history the same way.
std::string state_dir_from_environment();

}  // namespace shimmercal::storage
