// The SQLite calibration history on real files in a temporary directory: round trips of the
// shipped sample recordings, paging and filters, re-solving side by side, schema versions,
// damaged files kept aside, a writer killed mid-stream, and a reader while another writes.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "api/history_methods.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"
#include "daemon/storage/history_store.hpp"
#include "tests/unit/api_test_support.hpp"

namespace shimmercal::storage {
namespace {

using calibration::CalibrationRun;
using calibration::Method;
using nlohmann::json;
namespace fs = std::filesystem;

const fs::path kData = SHIMMERCAL_TEST_DATA_DIR;

CalibrationRun load_run(const std::string& name) {
  std::ifstream in(kData / ("sample-" + name + ".jsonl"));
  auto run = formats::read_recording(in);
  if (!run) throw std::runtime_error(run.error().message);
  return *run;
}

// An entry as the calibration service makes one: the run solved with the Shimmer method.
api::HistoryEntry entry_for(const CalibrationRun& run, std::string device_id = {}, std::string created_at = {}) {
  api::HistoryEntry e;
  e.run = run;
  if (!device_id.empty()) e.run.device.id = device_id;
  e.device_name = "bench shimmer";
  e.client = "127.0.0.1:40000";
  e.method = "shimmer";
  auto sol = calibration::solve(e.run, Method::Shimmer);
  e.solution = sol ? formats::solution_to_json(*sol) : json{{"method", "shimmer"}, {"error", formats::error_to_json(sol.error())}};
  e.created_at = std::move(created_at);
  return e;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class HistoryStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "shimmercal-history-XXXXXX").string();
    ASSERT_NE(::mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    path_ = history_path(dir_.string());
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::unique_ptr<HistoryStore> open_store(std::vector<std::string>* notices = nullptr, HistoryOpenOptions o = {}) {
    auto s = HistoryStore::open(path_, o, notices);
    EXPECT_TRUE(s.ok()) << (s.ok() ? "" : s.error().message);
    return s.ok() ? std::move(*s) : nullptr;
  }

  fs::path dir_;
  std::string path_;
};

TEST_F(HistoryStoreTest, RecordGetRoundTripKeepsTheRecordingExactly) {
  const CalibrationRun run = load_run("lnaccel");
  auto store = open_store();
  ASSERT_TRUE(store);
  EXPECT_TRUE(store->persistent());
  EXPECT_EQ(store->schema_version(), kHistorySchemaVersion);
  const auto entry = entry_for(run, {}, "2026-12-01T10:00:00.000Z");
  auto id = store->record(entry);
  ASSERT_TRUE(id.ok()) << id.error().message;
  EXPECT_GT(*id, 0);

  auto got = store->get(*id, true);
  ASSERT_TRUE(got.ok()) << got.error().message;
  const auto& s = got->summary;
  EXPECT_EQ(s.id, *id);
  EXPECT_EQ(s.created_at, "2026-12-01T10:00:00.000Z");
  EXPECT_EQ(s.device_id, run.device.id);
  EXPECT_EQ(s.device_name, "bench shimmer");
  EXPECT_EQ(s.hardware, "Shimmer3");
  EXPECT_EQ(s.firmware, run.device.firmware);
  EXPECT_EQ(s.sensor, "lnAccel");
  ASSERT_TRUE(s.range_code.has_value());
  EXPECT_EQ(*s.range_code, int(*run.device.range_of(run.sensor)));
  EXPECT_EQ(s.range, "2");
  EXPECT_EQ(s.range_label, "±2 g");
  EXPECT_DOUBLE_EQ(s.rate_hz, run.device.rate_hz);
  EXPECT_EQ(s.method, "shimmer");
  EXPECT_EQ(s.client, "127.0.0.1:40000");
  ASSERT_EQ(s.steps.size(), run.steps.size());
  EXPECT_EQ(s.steps[0]["step"], run.steps[0].step);
  EXPECT_EQ(s.steps[0]["samples"], run.steps[0].of(run.sensor).size());
  EXPECT_FALSE(s.quality["figures"].empty());
  EXPECT_EQ(got->chips["lnAccel"], "KXRB5-2042");
  EXPECT_EQ(got->solution, entry.solution);
  EXPECT_EQ(got->recording_format, "shimmercal-recording/1");
  ASSERT_TRUE(got->recording.has_value());
  EXPECT_EQ(*got->recording, formats::write_recording(run));
  EXPECT_EQ(got->recording_bytes, got->recording->size());
  auto back = formats::read_recording(*got->recording);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(formats::write_recording(*back), formats::write_recording(run));

  auto light = store->get(*id, false);
  ASSERT_TRUE(light.ok());
  EXPECT_FALSE(light->recording.has_value());
  EXPECT_EQ(light->recording_bytes, got->recording_bytes);

  // And after closing and reopening the file.
  store.reset();
  store = open_store();
  auto again = store->get(*id, true);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again->recording, *got->recording);
  const json j = api::history_record_to_json(*again);
  EXPECT_EQ(j["device"]["id"], run.device.id);
  EXPECT_EQ(j["range"]["label"], "±2 g");
  EXPECT_EQ(j["warnings"], entry.solution["warnings"]);
}

TEST_F(HistoryStoreTest, CreatedAtDefaultsToNow) {
  auto store = open_store();
  auto id = store->record(entry_for(load_run("gyro")));
  ASSERT_TRUE(id.ok());
  auto got = store->get(*id, false);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->summary.created_at.size(), std::string("2026-12-01T10:00:00.000Z").size());
  EXPECT_EQ(got->summary.created_at.back(), 'Z');
}

TEST_F(HistoryStoreTest, ListIsNewestFirstWithPagingAndFilters) {
  auto store = open_store();
  const CalibrationRun gyro = load_run("gyro");
  const CalibrationRun accel = load_run("lnaccel");
  std::vector<int64_t> ids;
  for (int i = 0; i < 7; ++i) {
    const bool a = i % 2 == 0;
    auto id = store->record(entry_for(a ? accel : gyro, a ? "AA:AA" : "BB:BB"));
    ASSERT_TRUE(id.ok()) << id.error().message;
    ids.push_back(*id);
  }
  api::HistoryQuery q;
  q.limit = 3;
  auto p1 = store->list(q);
  ASSERT_TRUE(p1.ok());
  ASSERT_EQ(p1->entries.size(), 3u);
  EXPECT_EQ(p1->entries[0].id, ids[6]);
  EXPECT_EQ(p1->entries[2].id, ids[4]);
  ASSERT_TRUE(p1->next_before.has_value());
  q.before = *p1->next_before;
  auto p2 = store->list(q);
  ASSERT_EQ(p2->entries.size(), 3u);
  EXPECT_EQ(p2->entries[0].id, ids[3]);
  q.before = *p2->next_before;
  auto p3 = store->list(q);
  ASSERT_EQ(p3->entries.size(), 1u);
  EXPECT_EQ(p3->entries[0].id, ids[0]);
  EXPECT_FALSE(p3->next_before.has_value());

  // Exactly a page left: no next page announced.
  q.before = ids[3];
  auto exact = store->list(q);
  EXPECT_EQ(exact->entries.size(), 3u);
  EXPECT_FALSE(exact->next_before.has_value());

  api::HistoryQuery by_device;
  by_device.device = "BB:BB";
  auto d = store->list(by_device);
  ASSERT_EQ(d->entries.size(), 3u);
  for (const auto& e : d->entries) {
    EXPECT_EQ(e.device_id, "BB:BB");
    EXPECT_EQ(e.sensor, "gyro");
  }
  api::HistoryQuery by_sensor;
  by_sensor.sensor = "lnAccel";
  by_sensor.device = "AA:AA";
  EXPECT_EQ(store->list(by_sensor)->entries.size(), 4u);
  by_sensor.device = "BB:BB";
  EXPECT_TRUE(store->list(by_sensor)->entries.empty());
  api::HistoryQuery nobody;
  nobody.device = "CC:CC";
  EXPECT_TRUE(store->list(nobody)->entries.empty());
}

TEST_F(HistoryStoreTest, ResolveGivesBothMethodsAsADirectSolve) {
  auto store = open_store();
  const CalibrationRun gyro = load_run("gyro");
  const auto entry = entry_for(gyro);
  auto id = store->record(entry);
  ASSERT_TRUE(id.ok());
  auto r = api::resolve_history_entry(*store, *id, "both");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ((*r)["id"], *id);
  EXPECT_EQ((*r)["stored"], entry.solution);
  const Method both[] = {Method::Shimmer, Method::Best};
  const json direct = formats::side_by_side_to_json(gyro, calibration::solve_side_by_side(gyro, both));
  EXPECT_EQ((*r)["solutions"], direct["solutions"]);
  EXPECT_EQ((*r)["device"], direct["device"]);
  ASSERT_EQ((*r)["solutions"].size(), 2u);
  EXPECT_EQ((*r)["solutions"][0]["method"], "shimmer");
  EXPECT_EQ((*r)["solutions"][1]["method"], "best");
  EXPECT_EQ((*r)["solutions"][0], entry.solution);  // the stored run re-solves to what was stored

  auto only_best = api::resolve_history_entry(*store, *id, "best");
  ASSERT_TRUE(only_best.ok());
  ASSERT_EQ((*only_best)["solutions"].size(), 1u);
  EXPECT_EQ((*only_best)["solutions"][0], direct["solutions"][1]);
}

TEST_F(HistoryStoreTest, MagnetometerResolveTakesAlignmentFromAnEarlierFaceRun) {
  auto store = open_store();
  const CalibrationRun accel = load_run("wraccel");
  const CalibrationRun mag = load_run("mag");
  ASSERT_EQ(accel.device.id, mag.device.id);
  ASSERT_TRUE(store->record(entry_for(load_run("gyro"))).ok());
  const auto accel_id = store->record(entry_for(accel));
  ASSERT_TRUE(accel_id.ok());
  const auto mag_id = store->record(entry_for(mag));
  ASSERT_TRUE(mag_id.ok());
  auto r = api::resolve_history_entry(*store, *mag_id, "both");
  ASSERT_TRUE(r.ok()) << r.error().message;
  const Method both[] = {Method::Shimmer, Method::Best};
  const std::vector<CalibrationRun> related = {accel};
  auto direct = formats::side_by_side_to_json(mag, calibration::solve_side_by_side(mag, both, related));
  ASSERT_EQ((*r)["solutions"].size(), 2u);
  for (int i = 0; i < 2; ++i) {
    json got = (*r)["solutions"][i];
    ASSERT_TRUE(got.contains("notes")) << got.dump();
    EXPECT_NE(got["notes"][0].get<std::string>().find("history entry " + std::to_string(*accel_id)), std::string::npos);
    got["notes"].erase(0);
    if (got["notes"].empty()) got.erase("notes");
    EXPECT_EQ(got, direct["solutions"][i]);
  }
}

TEST_F(HistoryStoreTest, UnknownIdIsHistoryNotFound) {
  auto store = open_store();
  auto g = store->get(42, true);
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.error().code, "historyNotFound");
  EXPECT_NE(g.error().message.find("42"), std::string::npos);
  auto r = api::resolve_history_entry(*store, 42, "both");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "historyNotFound");
}

TEST_F(HistoryStoreTest, IncompleteEntriesAreRefusedAndNothingIsWritten) {
  auto store = open_store();
  auto e = entry_for(load_run("gyro"));
  e.method = "fastest";
  auto r = store->record(e);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "invalidHistoryEntry");
  e.method = "best";
  e.solution = nullptr;
  EXPECT_EQ(store->record(e).error().code, "invalidHistoryEntry");
  EXPECT_TRUE(store->list({})->entries.empty());
}

TEST_F(HistoryStoreTest, ANewerSchemaIsRefusedAndLeftUntouched) {
  {
    auto store = open_store();
    ASSERT_TRUE(store->record(entry_for(load_run("gyro"))).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version=7", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  const std::string before = read_bytes(path_);
  auto s = HistoryStore::open(path_);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, "historyTooNew");
  EXPECT_NE(s.error().message.find("version 7"), std::string::npos) << s.error().message;
  EXPECT_NE(s.error().message.find(path_), std::string::npos);
  EXPECT_FALSE(s.error().hint.empty());
  EXPECT_EQ(read_bytes(path_), before);
  for (const auto& f : fs::directory_iterator(dir_))
    EXPECT_EQ(f.path().filename().string().find(".corrupt-"), std::string::npos);
}

TEST_F(HistoryStoreTest, ADamagedFileIsKeptAsideAndAFreshOneStarted) {
  std::string garbage;
  for (int i = 0; i < 200; ++i) garbage += "this is not an SQLite database. ";
  { std::ofstream(path_, std::ios::binary) << garbage; }

  // Read-only opens report it and move nothing.
  HistoryOpenOptions ro;
  ro.read_only = true;
  auto r = HistoryStore::open(path_, ro);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "historyCorrupt");
  EXPECT_EQ(read_bytes(path_), garbage);

  std::vector<std::string> notices;
  auto store = open_store(&notices);
  ASSERT_TRUE(store);
  ASSERT_EQ(notices.size(), 1u);
  EXPECT_NE(notices[0].find(path_), std::string::npos);
  std::vector<fs::path> aside;
  for (const auto& f : fs::directory_iterator(dir_))
    if (f.path().filename().string().rfind("history.sqlite.corrupt-", 0) == 0) aside.push_back(f.path());
  ASSERT_EQ(aside.size(), 1u);
  EXPECT_NE(notices[0].find(aside[0].string()), std::string::npos) << notices[0];
  EXPECT_EQ(read_bytes(aside[0]), garbage);  // kept byte for byte
  EXPECT_TRUE(store->list({})->entries.empty());
  EXPECT_TRUE(store->record(entry_for(load_run("gyro"))).ok());
}

TEST_F(HistoryStoreTest, EntriesSurviveAWriterKilledMidStream) {
  const auto entry = entry_for(load_run("gyro"));
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(pipe_fds[0]);
    auto s = HistoryStore::open(path_);
    if (!s) ::_exit(3);
    for (int i = 0; i < 10000; ++i) {
      auto id = (*s)->record(entry);
      if (!id) ::_exit(4);
      const int64_t v = *id;
      if (::write(pipe_fds[1], &v, sizeof v) != ssize_t(sizeof v)) ::_exit(5);
    }
    ::_exit(0);
  }
  ::close(pipe_fds[1]);
  std::vector<int64_t> confirmed;
  while (confirmed.size() < 8) {
    int64_t v = 0;
    ASSERT_EQ(::read(pipe_fds[0], &v, sizeof v), ssize_t(sizeof v));
    confirmed.push_back(v);
  }
  ::kill(child, SIGKILL);  // somewhere in the middle of the next writes
  int status = 0;
  ::waitpid(child, &status, 0);
  ::close(pipe_fds[0]);
  ASSERT_TRUE(WIFSIGNALED(status));

  std::vector<std::string> notices;
  auto store = open_store(&notices);
  ASSERT_TRUE(store);
  EXPECT_TRUE(notices.empty()) << notices[0];  // quick_check passed: not damaged
  for (int64_t id : confirmed) {
    auto got = store->get(id, true);
    ASSERT_TRUE(got.ok()) << "entry " << id << " was confirmed but is gone";
    EXPECT_EQ(*got->recording, formats::write_recording(entry.run));
    EXPECT_EQ(got->solution, entry.solution);
  }
  // Nothing half-written: every entry that exists is complete.
  api::HistoryQuery all;
  all.limit = 1000;
  const auto everything = store->list(all);
  ASSERT_TRUE(everything.ok());
  for (const auto& e : everything->entries) EXPECT_TRUE(store->get(e.id, true).ok());
}

TEST_F(HistoryStoreTest, ASecondOpenSeesWhatAnUnclosedHandleCommitted) {
  auto first = open_store();
  auto id = first->record(entry_for(load_run("gyro")));
  ASSERT_TRUE(id.ok());
  // `first` stays open (its WAL not checkpointed), as after a crash of the process holding it.
  HistoryOpenOptions ro;
  ro.read_only = true;
  auto second = open_store(nullptr, ro);
  ASSERT_TRUE(second);
  EXPECT_TRUE(second->get(*id, true).ok());
  auto w = second->record(entry_for(load_run("gyro")));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.error().code, "historyUnavailable");
}

TEST_F(HistoryStoreTest, AReaderIsNeverBlockedByAWriter) {
  auto writer = open_store();
  HistoryOpenOptions ro;
  ro.read_only = true;
  ro.busy_timeout_ms = 0;  // WAL readers must not need to wait at all
  auto reader = open_store(nullptr, ro);
  ASSERT_TRUE(writer && reader);
  const auto entry = entry_for(load_run("mag"));
  constexpr int kWrites = 15;
  std::atomic<bool> done{false};
  std::atomic<int> write_errors{0};
  std::thread t([&] {
    for (int i = 0; i < kWrites; ++i)
      if (!writer->record(entry)) ++write_errors;
    done = true;
  });
  std::size_t last = 0;
  int reads = 0;
  api::HistoryQuery all;
  all.limit = 1000;
  while (!done || reads == 0) {
    auto page = reader->list(all);
    ASSERT_TRUE(page.ok()) << page.error().message;
    EXPECT_GE(page->entries.size(), last);
    last = page->entries.size();
    if (!page->entries.empty()) {
      EXPECT_TRUE(reader->get(page->entries.front().id, true).ok());
    }
    ++reads;
  }
  t.join();
  EXPECT_EQ(write_errors.load(), 0);
  EXPECT_EQ(reader->list(all)->entries.size(), std::size_t(kWrites));
  EXPECT_GT(reads, 1);
}

TEST_F(HistoryStoreTest, InMemoryHistoryWorksButIsNotPersistent) {
  auto s = HistoryStore::open(":memory:");
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE((*s)->persistent());
  auto id = (*s)->record(entry_for(load_run("gyro")));
  ASSERT_TRUE(id.ok());
  EXPECT_TRUE((*s)->get(*id, false).ok());
}

TEST_F(HistoryStoreTest, MethodsThroughTheDispatcher) {
  auto store = open_store();
  auto id = store->record(entry_for(load_run("gyro"), "AA:AA"));
  ASSERT_TRUE(id.ok());
  api::MethodTable table;
  api::register_history_methods(table, *store);
  api::Dispatcher d(table, api::Limits{});
  auto client = std::make_shared<api::testing::MemoryClient>();
  auto call = [&](const std::string& method, json params) {
    return api::testing::run_json(
        d, json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", std::move(params)}}.dump(), client);
  };
  json list = call("history.list", {{"device", "AA:AA"}});
  ASSERT_TRUE(list.contains("result")) << list.dump();
  EXPECT_EQ(list["result"]["entries"].size(), 1u);
  EXPECT_EQ(list["result"]["persistent"], true);
  EXPECT_FALSE(list["result"].contains("next_before"));
  EXPECT_FALSE(list["result"]["entries"][0].contains("recording"));

  json get = call("history.get", {{"id", *id}, {"samples", true}});
  ASSERT_TRUE(get.contains("result")) << get.dump();
  EXPECT_EQ(get["result"]["recording"], *store->get(*id, true)->recording);
  EXPECT_FALSE(call("history.get", {{"id", *id}})["result"].contains("recording"));

  json missing = call("history.get", {{"id", 999}});
  EXPECT_EQ(missing["error"]["code"], -32074);
  EXPECT_EQ(missing["error"]["data"]["code"], "historyNotFound");

  json bad = call("history.list", {{"limit", 0}});
  EXPECT_EQ(bad["error"]["code"], -32602);
  EXPECT_EQ(bad["error"]["data"]["field"], "params.limit");
  json bad_method = call("history.resolve", {{"id", *id}, {"method", "fastest"}});
  EXPECT_EQ(bad_method["error"]["code"], -32602);
  EXPECT_EQ(bad_method["error"]["data"]["field"], "params.method");

  json resolved = call("history.resolve", {{"id", *id}});
  ASSERT_TRUE(resolved.contains("result")) << resolved.dump();
  EXPECT_EQ(resolved["result"]["solutions"].size(), 2u);  // both by default

  // Every result follows the schema the documents publish.
  for (const auto& [method, reply] : {std::pair{"history.list", list}, std::pair{"history.get", get},
                                      std::pair{"history.resolve", resolved}}) {
    auto checked = table.find(method)->result.validate(reply["result"], "result");
    EXPECT_TRUE(checked.ok()) << method << ": " << (checked.ok() ? "" : checked.error().message);
  }
}

}  // namespace
}  // namespace shimmercal::storage
