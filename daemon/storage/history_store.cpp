#include "daemon/storage/history_store.hpp"

#include <fmt/format.h>
#include <sqlite3.h>

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <string_view>

#include "core/calibration/captures.hpp"
#include "core/formats/recording.hpp"
#include "daemon/server/iso_time.hpp"

namespace shimmercal::storage {
namespace {

using nlohmann::json;

// Migrations: entry i takes user_version i to i + 1. Never edit a released entry; append.
// The summary columns come first and the large ones last, so history.list reads rows
// without walking the solution text.
constexpr std::string_view kMigrations[] = {
    R"sql(
CREATE TABLE runs (
  id           INTEGER PRIMARY KEY AUTOINCREMENT,
  created_at   TEXT    NOT NULL,
  device_id    TEXT    NOT NULL,
  device_name  TEXT    NOT NULL,
  hardware     TEXT    NOT NULL,
  firmware     TEXT    NOT NULL,
  sensor       TEXT    NOT NULL,
  range_code   INTEGER,
  range_name   TEXT,
  range_label  TEXT,
  rate_hz      REAL    NOT NULL,
  method       TEXT    NOT NULL,
  client       TEXT    NOT NULL,
  quality      TEXT    NOT NULL,
  steps        TEXT    NOT NULL,
  chips        TEXT    NOT NULL,
  solution     TEXT    NOT NULL
);
CREATE INDEX runs_by_device ON runs(device_id, id);
CREATE INDEX runs_by_sensor ON runs(sensor, id);
CREATE TABLE run_recordings (
  run_id       INTEGER PRIMARY KEY REFERENCES runs(id) ON DELETE CASCADE,
  format       TEXT    NOT NULL,
  recording    TEXT    NOT NULL
);
)sql",
};
static_assert(std::size(kMigrations) == kHistorySchemaVersion);

// A prepared statement, finalised on destruction.
class Statement {
 public:
  Statement() = default;
  explicit Statement(sqlite3_stmt* s) : s_(s) {}
  ~Statement() { sqlite3_finalize(s_); }
  Statement(Statement&& o) noexcept : s_(o.s_) { o.s_ = nullptr; }
  Statement& operator=(Statement&& o) noexcept {
    std::swap(s_, o.s_);
    return *this;
  }
  sqlite3_stmt* get() const { return s_; }

  void bind(int i, std::string_view v) const { sqlite3_bind_text(s_, i, v.data(), int(v.size()), SQLITE_TRANSIENT); }
  void bind(int i, int64_t v) const { sqlite3_bind_int64(s_, i, v); }
  void bind(int i, double v) const { sqlite3_bind_double(s_, i, v); }
  void bind_null(int i) const { sqlite3_bind_null(s_, i); }
  int step() const { return sqlite3_step(s_); }
  // Ready for the next use, parameters cleared (so a stale binding cannot leak into it).
  void reset() const {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  std::string text(int col) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, col));
    return p ? std::string(p, std::size_t(sqlite3_column_bytes(s_, col))) : std::string();
  }
  bool is_null(int col) const { return sqlite3_column_type(s_, col) == SQLITE_NULL; }
  int64_t int64(int col) const { return sqlite3_column_int64(s_, col); }
  double real(int col) const { return sqlite3_column_double(s_, col); }

 private:
  sqlite3_stmt* s_ = nullptr;
};

// Resets a statement when leaving a scope, whatever the path.
struct ResetOnExit {
  const Statement& s;
  ~ResetOnExit() { s.reset(); }
};

std::string now_iso() { return server::iso8601_utc(std::chrono::system_clock::now()); }

// "20261213T222200Z": for file names.
std::string compact_utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  return fmt::format("{:04}{:02}{:02}T{:02}{:02}{:02}Z", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour,
                     tm.tm_min, tm.tm_sec);
}

Error db_error(sqlite3* db, const std::string& path, const char* what) {
  const int code = db ? sqlite3_extended_errcode(db) : SQLITE_ERROR;
  const char* msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(code);
  std::string hint = "check the state directory (free space, permissions)";
  if ((code & 0xff) == SQLITE_FULL) hint = "the disk holding the state directory is full; free some space";
  else if ((code & 0xff) == SQLITE_READONLY || (code & 0xff) == SQLITE_PERM || (code & 0xff) == SQLITE_CANTOPEN)
    hint = "the daemon's user must be able to write the state directory and the file";
  else if ((code & 0xff) == SQLITE_BUSY)
    hint = "another program holds a write lock on the history; close it (a long-running sqlite3 shell?)";
  return make_error("historyUnavailable", fmt::format("history {}: {} failed: {}", path, what, msg), hint);
}

// Runs statements without results.
int exec(sqlite3* db, const char* sql) { return sqlite3_exec(db, sql, nullptr, nullptr, nullptr); }

// A single integer from a pragma or query; the SQLite result code in `rc`.
int64_t query_int(sqlite3* db, const char* sql, int& rc) {
  sqlite3_stmt* raw = nullptr;
  rc = sqlite3_prepare_v2(db, sql, -1, &raw, nullptr);
  Statement s(raw);
  if (rc != SQLITE_OK) return 0;
  rc = s.step();
  if (rc == SQLITE_ROW) {
    rc = SQLITE_OK;
    return s.int64(0);
  }
  return 0;
}

std::string query_text(sqlite3* db, const char* sql, int& rc) {
  sqlite3_stmt* raw = nullptr;
  rc = sqlite3_prepare_v2(db, sql, -1, &raw, nullptr);
  Statement s(raw);
  if (rc != SQLITE_OK) return {};
  rc = s.step();
  if (rc == SQLITE_ROW) {
    rc = SQLITE_OK;
    return s.text(0);
  }
  return {};
}

bool is_corruption(int rc) {
  const int primary = rc & 0xff;
  return primary == SQLITE_NOTADB || primary == SQLITE_CORRUPT;
}

// Moves a damaged database (and its journal files, so the copy stays consistent) aside.
Result<std::string> keep_aside(const std::string& path) {
  std::string target = path + ".corrupt-" + compact_utc_now();
  for (int n = 2; std::filesystem::exists(target); ++n) target = path + ".corrupt-" + compact_utc_now() + "-" + std::to_string(n);
  std::error_code ec;
  std::filesystem::rename(path, target, ec);
  if (ec) {
    return make_error("historyUnavailable",
                      fmt::format("history {} is damaged and cannot be moved aside: {}", path, ec.message()),
                      "move the file away by hand; shimmercald then starts a new history");
  }
  for (const char* suffix : {"-wal", "-shm"}) {
    if (std::filesystem::exists(path + suffix)) std::filesystem::rename(path + suffix, target + suffix, ec);
  }
  return target;
}

struct Opened {
  sqlite3* db = nullptr;
  int version = 0;
  bool corrupt = false;  // the file is damaged; db is closed
  std::string corrupt_detail;
};

Result<Opened> open_checked(const std::string& path, const HistoryOpenOptions& o) {
  const int flags = (o.read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_NOMUTEX;
  sqlite3* db = nullptr;
  int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    Error e = db_error(db, path, "open");
    sqlite3_close_v2(db);
    if (o.read_only) e.hint = "is the path right? shimmercald creates the file at its first start";
    return e;
  }
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, o.busy_timeout_ms);
  Opened out;
  out.db = db;
  // The first read of the header tells a database from anything else.
  out.version = int(query_int(db, "PRAGMA user_version", rc));
  if (rc == SQLITE_OK && o.check_integrity && !o.read_only && path != ":memory:") {
    const std::string check = query_text(db, "PRAGMA quick_check", rc);
    if (rc == SQLITE_OK && check != "ok") {
      out.corrupt = true;
      out.corrupt_detail = check;
    }
  }
  if (is_corruption(rc)) {
    out.corrupt = true;
    out.corrupt_detail = sqlite3_errmsg(db);
  } else if (rc != SQLITE_OK) {
    Error e = db_error(db, path, "reading the schema version");
    sqlite3_close_v2(db);
    return e;
  }
  if (out.corrupt) {
    sqlite3_close_v2(db);
    out.db = nullptr;
  }
  return out;
}

json quality_summary(const json& solution) {
  json figures = json::array();
  json warnings = json::array();
  json out = json::object();
  if (solution.is_object()) {
    if (auto q = solution.find("quality"); q != solution.end() && q->is_array()) {
      for (const auto& f : *q) {
        if (f.is_object() && f.contains("name") && f.contains("value"))
          figures.push_back({{"name", f["name"]}, {"value", f["value"]}, {"unit", f.value("unit", "")}});
      }
    }
    if (auto w = solution.find("warnings"); w != solution.end() && w->is_array()) {
      for (const auto& x : *w)
        if (x.is_object() && x.contains("code")) warnings.push_back(x["code"]);
    }
    if (auto e = solution.find("error"); e != solution.end() && e->is_object() && e->contains("code"))
      out["error"] = (*e)["code"];
  }
  out["figures"] = std::move(figures);
  out["warnings"] = std::move(warnings);
  return out;
}

json steps_summary(const calibration::CalibrationRun& run) {
  json steps = json::array();
  for (const auto& s : run.steps) steps.push_back({{"step", s.step}, {"samples", s.of(run.sensor).size()}});
  return steps;
}

json chips_json(const sensors::ChipSet& chips) {
  json out = json::object();
  for (auto s : sensors::kAllSensorKinds)
    if (auto c = chips.of(s)) out[std::string(sensors::sensor_api_name(s))] = std::string(sensors::chip_name(*c));
  return out;
}

json parse_json_column(const std::string& text) {
  json j = json::parse(text, nullptr, false);
  return j.is_discarded() ? json() : j;
}

constexpr const char* kSummaryColumns =
    "id, created_at, device_id, device_name, hardware, firmware, sensor, range_code, range_name, range_label, "
    "rate_hz, method, client, quality, steps";

api::HistorySummary read_summary(const Statement& s) {
  api::HistorySummary e;
  e.id = s.int64(0);
  e.created_at = s.text(1);
  e.device_id = s.text(2);
  e.device_name = s.text(3);
  e.hardware = s.text(4);
  e.firmware = s.text(5);
  e.sensor = s.text(6);
  if (!s.is_null(7)) e.range_code = int(s.int64(7));
  e.range = s.text(8);
  e.range_label = s.text(9);
  e.rate_hz = s.real(10);
  e.method = s.text(11);
  e.client = s.text(12);
  e.quality = parse_json_column(s.text(13));
  e.steps = parse_json_column(s.text(14));
  return e;
}

}  // namespace

struct HistoryStore::Statements {
  Statement begin, commit, rollback, insert_run, insert_recording, list, get, get_recording;
};

std::string history_path(const std::string& state_dir) {
  return (std::filesystem::path(state_dir) / kHistoryFileName).string();
}

std::string state_dir_from_environment() {
  const char* env = std::getenv("STATE_DIRECTORY");
  if (!env) return {};
  const std::string dirs = env;
  return dirs.substr(0, dirs.find(':'));
}

Result<std::unique_ptr<HistoryStore>> HistoryStore::open(const std::string& path, const HistoryOpenOptions& options,
                                                         std::vector<std::string>* notices) {
  auto opened = open_checked(path, options);
  if (!opened) return opened.error();
  if (opened->corrupt) {
    if (options.read_only) {
      return make_error("historyCorrupt", fmt::format("history {} is damaged: {}", path, opened->corrupt_detail),
                        "shimmercald keeps a damaged file aside and starts a new one when it next starts");
    }
    auto aside = keep_aside(path);
    if (!aside) return aside.error();
    if (notices) {
      notices->push_back(fmt::format("history {} was damaged ({}); kept it as {} and started a new history", path,
                                     opened->corrupt_detail, *aside));
    }
    opened = open_checked(path, options);
    if (!opened) return opened.error();
    if (opened->corrupt) return make_error("historyUnavailable", fmt::format("history {}: a new file is damaged at once", path));
  }
  sqlite3* db = opened->db;
  if (opened->version > kHistorySchemaVersion) {
    sqlite3_close_v2(db);
    return make_error("historyTooNew",
                      fmt::format("history {} has schema version {}; this shimmercald knows versions up to {}", path,
                                  opened->version, kHistorySchemaVersion),
                      "run the newer shimmercald that wrote it, or point --state-dir elsewhere; the file is left as it is");
  }
  std::unique_ptr<HistoryStore> store(new HistoryStore(path, db, options.read_only));
  store->schema_version_ = opened->version;
  if (!options.read_only) {
    // WAL: readers (the CLI, a backup) never block the daemon's writes. FULL: a committed run
    // survives power loss too (NORMAL may lose the last commits then); runs are written once a
    // minute at most, so the extra fsync costs nothing that matters.
    int rc = SQLITE_OK;
    const std::string mode = query_text(db, "PRAGMA journal_mode=WAL", rc);
    if (rc != SQLITE_OK) return store->sqlite_error("setting the WAL journal");
    if (mode != "wal" && store->persistent()) {
      return make_error("historyUnavailable", fmt::format("history {}: the WAL journal is not available ({})", path, mode),
                        "put the state directory on a local file system");
    }
    if (exec(db, "PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON") != SQLITE_OK)
      return store->sqlite_error("setting durability");
    // Migrations in one exclusive transaction: two daemons starting at once cannot both apply them.
    if (exec(db, "BEGIN IMMEDIATE") != SQLITE_OK) return store->sqlite_error("starting the schema update");
    int version = int(query_int(db, "PRAGMA user_version", rc));
    for (; rc == SQLITE_OK && version < kHistorySchemaVersion; ++version) {
      if (exec(db, std::string(kMigrations[version]).c_str()) != SQLITE_OK ||
          exec(db, fmt::format("PRAGMA user_version={}", version + 1).c_str()) != SQLITE_OK) {
        Error e = store->sqlite_error("updating the schema");
        exec(db, "ROLLBACK");
        return e;
      }
    }
    if (exec(db, "COMMIT") != SQLITE_OK) {
      Error e = store->sqlite_error("committing the schema update");
      exec(db, "ROLLBACK");
      return e;
    }
    store->schema_version_ = version;
  } else {
    if (exec(db, "PRAGMA query_only=ON") != SQLITE_OK) return store->sqlite_error("opening read-only");
    if (opened->version < kHistorySchemaVersion) {
      return make_error("historyUnavailable",
                        fmt::format("history {} has schema version {}, not {}", path, opened->version, kHistorySchemaVersion),
                        "start shimmercald once with this state directory; it updates the file");
    }
  }
  if (auto p = store->prepare(); !p) return p.error();
  return store;
}

HistoryStore::HistoryStore(std::string path, sqlite3* db, bool read_only)
    : path_(std::move(path)), db_(db), read_only_(read_only) {}

HistoryStore::~HistoryStore() {
  statements_.reset();  // statements before the connection
  // The last connection to close checkpoints the WAL into the main file.
  sqlite3_close_v2(db_);
}

Error HistoryStore::sqlite_error(const char* what) const { return db_error(db_, path_, what); }

Result<void> HistoryStore::prepare() {
  auto st = std::make_unique<Statements>();
  auto prep = [this](Statement& s, const std::string& sql) -> bool {
    sqlite3_stmt* raw = nullptr;
    if (sqlite3_prepare_v3(db_, sql.c_str(), -1, SQLITE_PREPARE_PERSISTENT, &raw, nullptr) != SQLITE_OK) return false;
    s = Statement(raw);
    return true;
  };
  const bool ok =
      prep(st->begin, "BEGIN IMMEDIATE") && prep(st->commit, "COMMIT") && prep(st->rollback, "ROLLBACK") &&
      prep(st->list, fmt::format("SELECT {} FROM runs WHERE (?1 IS NULL OR device_id = ?1) AND (?2 IS NULL OR sensor = ?2)"
                                 " AND (?3 IS NULL OR id < ?3) ORDER BY id DESC LIMIT ?4",
                                 kSummaryColumns)) &&
      prep(st->get, fmt::format("SELECT {}, chips, solution FROM runs WHERE id = ?1", kSummaryColumns)) &&
      prep(st->get_recording, "SELECT format, length(recording), CASE WHEN ?2 THEN recording END FROM run_recordings "
                              "WHERE run_id = ?1") &&
      (read_only_ ||
       (prep(st->insert_run,
             "INSERT INTO runs (created_at, device_id, device_name, hardware, firmware, sensor, range_code, "
             "range_name, range_label, rate_hz, method, client, quality, steps, chips, solution) "
             "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)") &&
        prep(st->insert_recording, "INSERT INTO run_recordings (run_id, format, recording) VALUES (?1, ?2, ?3)")));
  if (!ok) return sqlite_error("preparing statements");
  statements_ = std::move(st);
  return {};
}

Result<int64_t> HistoryStore::record(const api::HistoryEntry& entry) {
  if (read_only_) return make_error("historyUnavailable", fmt::format("history {} is open read-only", path_));
  if (!entry.solution.is_object())
    return make_error("invalidHistoryEntry", "the run's solution is missing", "record the result calibration.solve returned");
  if (entry.method != "shimmer" && entry.method != "best")
    return make_error("invalidHistoryEntry", fmt::format("unknown method \"{}\" for the history", entry.method),
                      "shimmer or best");
  if (entry.run.device.id.empty())
    return make_error("invalidHistoryEntry", "the run has no device id", "the run must name its device");

  // Everything that can be done outside the lock: the recording is the big part.
  const std::string recording = formats::write_recording(entry.run);
  const std::string solution = entry.solution.dump();
  const std::string quality = quality_summary(entry.solution).dump();
  const std::string steps = steps_summary(entry.run).dump();
  const std::string chips = chips_json(entry.run.device.chips).dump();
  const std::string created = entry.created_at.empty() ? now_iso() : entry.created_at;
  const auto ds = calibration::datasheet_for(entry.run.device, entry.run.sensor);
  const auto code = entry.run.device.range_of(entry.run.sensor);

  std::lock_guard lock(mutex_);
  const Statements& st = *statements_;
  if (st.begin.step() != SQLITE_DONE) {
    st.begin.reset();
    return sqlite_error("starting a transaction");
  }
  st.begin.reset();
  auto fail = [&](const char* what) {
    Error e = sqlite_error(what);
    st.rollback.step();
    st.rollback.reset();
    return e;
  };
  {
    const Statement& s = st.insert_run;
    ResetOnExit r{s};
    s.bind(1, created);
    s.bind(2, entry.run.device.id);
    s.bind(3, entry.device_name);
    s.bind(4, sensors::hardware_name(entry.run.device.hardware));
    s.bind(5, entry.run.device.firmware);
    s.bind(6, sensors::sensor_api_name(entry.run.sensor));
    if (code) s.bind(7, int64_t(*code));
    if (ds) {
      s.bind(8, fmt::format("{}", ds->range->full_scale));
      s.bind(9, ds->range_label());
    }
    s.bind(10, entry.run.device.rate_hz);
    s.bind(11, entry.method);
    s.bind(12, entry.client);
    s.bind(13, quality);
    s.bind(14, steps);
    s.bind(15, chips);
    s.bind(16, solution);
    if (s.step() != SQLITE_DONE) return fail("writing the run");
  }
  const int64_t id = sqlite3_last_insert_rowid(db_);
  {
    const Statement& s = st.insert_recording;
    ResetOnExit r{s};
    s.bind(1, id);
    s.bind(2, formats::kRecordingFormat);
    s.bind(3, recording);
    if (s.step() != SQLITE_DONE) return fail("writing the run's samples");
  }
  if (st.commit.step() != SQLITE_DONE) {
    st.commit.reset();
    return fail("committing the run");
  }
  st.commit.reset();
  return id;
}

Result<api::HistoryPage> HistoryStore::list(const api::HistoryQuery& query) const {
  std::lock_guard lock(mutex_);
  const Statement& s = statements_->list;
  ResetOnExit r{s};
  if (query.device) s.bind(1, *query.device);
  if (query.sensor) s.bind(2, *query.sensor);
  if (query.before) s.bind(3, *query.before);
  const int limit = std::max(query.limit, 1);
  s.bind(4, int64_t(limit) + 1);  // one more tells whether another page follows
  api::HistoryPage page;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) {
    if (int(page.entries.size()) == limit) {
      page.next_before = page.entries.back().id;
      break;
    }
    page.entries.push_back(read_summary(s));
  }
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) return sqlite_error("listing runs");
  return page;
}

Result<api::HistoryRecord> HistoryStore::get(int64_t id, bool with_recording) const {
  std::lock_guard lock(mutex_);
  api::HistoryRecord out;
  {
    const Statement& s = statements_->get;
    ResetOnExit r{s};
    s.bind(1, id);
    const int rc = s.step();
    if (rc == SQLITE_DONE) {
      return make_error("historyNotFound", fmt::format("the history has no entry {}", id),
                        "history.list shows the ids that exist");
    }
    if (rc != SQLITE_ROW) return sqlite_error("reading a run");
    out.summary = read_summary(s);
    out.chips = parse_json_column(s.text(15));
    out.solution = parse_json_column(s.text(16));
  }
  {
    const Statement& s = statements_->get_recording;
    ResetOnExit r{s};
    s.bind(1, id);
    s.bind(2, int64_t(with_recording ? 1 : 0));
    const int rc = s.step();
    if (rc == SQLITE_ROW) {
      out.recording_format = s.text(0);
      out.recording_bytes = std::size_t(s.int64(1));
      if (with_recording) out.recording = s.text(2);
    } else if (rc != SQLITE_DONE) {
      return sqlite_error("reading a run's samples");
    }
  }
  return out;
}

}  // namespace shimmercal::storage
