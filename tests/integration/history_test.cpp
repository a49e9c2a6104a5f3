// history.* over HTTP against the real shimmercald: an empty history, unknown ids, and a
// history file seeded through the store before the daemon starts (the calibration service
// that records runs is another part), listed, fetched and re-solved over the API; a file of a
// newer schema stops the start-up with a clear error; the history survives a restart.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <cstdio>
#include <fstream>

#include "api/history_methods.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/calibration/solver.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"
#include "daemon/storage/history_store.hpp"
#include "tests/integration/daemon_process.hpp"
#include "tests/integration/rpc_client.hpp"
#include "../support/shell_command.hpp"

namespace shimmercal::testing {
namespace {

calibration::CalibrationRun load_sample(const std::string& name) {
  std::ifstream in(source_dir() / "tests" / "data" / ("sample-" + name + ".jsonl"));
  auto run = formats::read_recording(in);
  if (!run) throw std::runtime_error(run.error().message);
  return *run;
}

json call(uint16_t port, const std::string& method, json params = json::object()) {
  const HttpReply r = rpc_post(port, {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", std::move(params)}});
  EXPECT_EQ(r.status, 200u) << r.body;
  return r.json_body();
}

std::filesystem::path state_of(const DaemonProcess& d) { return d.dir() / "state"; }

// Writes entries into the daemon's (future) state directory with the store itself.
std::vector<int64_t> seed(const DaemonProcess& d, const std::vector<std::string>& samples) {
  std::filesystem::create_directories(state_of(d));
  auto store = storage::HistoryStore::open(storage::history_path(state_of(d).string()));
  if (!store) throw std::runtime_error(store.error().message);
  std::vector<int64_t> ids;
  for (const auto& name : samples) {
    api::HistoryEntry e;
    e.run = load_sample(name);
    e.method = "shimmer";
    e.client = "seed";
    e.device_name = "bench";
    auto sol = calibration::solve(e.run, calibration::Method::Shimmer);
    if (!sol) throw std::runtime_error(sol.error().message);
    e.solution = formats::solution_to_json(*sol);
    auto id = (*store)->record(e);
    if (!id) throw std::runtime_error(id.error().message);
    ids.push_back(*id);
  }
  return ids;
}

TEST(HistoryOverHttp, EmptyHistoryAndUnknownIds) {
  DaemonProcess d({});
  ASSERT_TRUE(d.start()) << d.log();
  json list = call(d.port(), "history.list");
  ASSERT_TRUE(list.contains("result")) << list.dump();
  EXPECT_TRUE(list["result"]["entries"].empty());
  EXPECT_EQ(list["result"]["persistent"], true);
  EXPECT_TRUE(std::filesystem::exists(state_of(d) / "history.sqlite"));

  for (const char* method : {"history.get", "history.resolve"}) {
    json missing = call(d.port(), method, {{"id", 12345}});
    EXPECT_EQ(missing["error"]["code"], -32074) << missing.dump();
    EXPECT_EQ(missing["error"]["data"]["code"], "historyNotFound");
    EXPECT_NE(missing["error"]["message"].get<std::string>().find("12345"), std::string::npos);
  }
  json bad = call(d.port(), "history.get", {{"id", "seven"}});
  EXPECT_EQ(bad["error"]["code"], -32602);
  EXPECT_EQ(bad["error"]["data"]["field"], "params.id");
}

TEST(HistoryOverHttp, SeededRunsAreListedFetchedAndResolved) {
  DaemonProcess d({});
  const auto ids = seed(d, {"lnaccel", "gyro", "mag"});
  ASSERT_TRUE(d.start()) << d.log();

  json list = call(d.port(), "history.list", {{"limit", 2}});
  ASSERT_TRUE(list.contains("result")) << list.dump();
  ASSERT_EQ(list["result"]["entries"].size(), 2u);
  EXPECT_EQ(list["result"]["entries"][0]["id"], ids[2]);
  EXPECT_EQ(list["result"]["entries"][0]["sensor"], "mag");
  EXPECT_EQ(list["result"]["next_before"], ids[1]);
  json older = call(d.port(), "history.list", {{"limit", 2}, {"before", list["result"]["next_before"]}});
  ASSERT_EQ(older["result"]["entries"].size(), 1u);
  EXPECT_EQ(older["result"]["entries"][0]["id"], ids[0]);
  EXPECT_EQ(call(d.port(), "history.list", {{"sensor", "gyro"}})["result"]["entries"].size(), 1u);
  EXPECT_EQ(call(d.port(), "history.list", {{"device", "nobody"}})["result"]["entries"].size(), 0u);

  const auto gyro = load_sample("gyro");
  json get = call(d.port(), "history.get", {{"id", ids[1]}, {"samples", true}});
  ASSERT_TRUE(get.contains("result")) << get.dump();
  EXPECT_EQ(get["result"]["device"]["id"], gyro.device.id);
  EXPECT_EQ(get["result"]["client"], "seed");
  EXPECT_EQ(get["result"]["recording"], formats::write_recording(gyro));
  EXPECT_EQ(get["result"]["solution"]["method"], "shimmer");

  json resolved = call(d.port(), "history.resolve", {{"id", ids[1]}, {"method", "both"}});
  ASSERT_TRUE(resolved.contains("result")) << resolved.dump();
  const calibration::Method both[] = {calibration::Method::Shimmer, calibration::Method::Best};
  const json direct = formats::side_by_side_to_json(gyro, calibration::solve_side_by_side(gyro, both));
  EXPECT_EQ(resolved["result"]["solutions"], direct["solutions"]);
  EXPECT_EQ(resolved["result"]["stored"], get["result"]["solution"]);

  // The magnetometer run takes its alignment from the accelerometer faces recorded before it.
  json mag = call(d.port(), "history.resolve", {{"id", ids[2]}, {"method", "shimmer"}});
  ASSERT_TRUE(mag.contains("result")) << mag.dump();
  EXPECT_NE(mag["result"]["solutions"][0].dump().find("history entry " + std::to_string(ids[0])), std::string::npos)
      << mag.dump();

  // A restart keeps everything.
  d.signal(SIGTERM);
  ASSERT_EQ(d.wait_exit(std::chrono::seconds(15)), 0) << d.log();
  EXPECT_NE(d.log().find("history closed"), std::string::npos);
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_EQ(call(d.port(), "history.list")["result"]["entries"].size(), 3u);
}

TEST(HistoryOverHttp, ANewerSchemaStopsTheStartWithAClearError) {
  DaemonProcess d({});
  seed(d, {"gyro"});
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((state_of(d) / "history.sqlite").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version=9", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  EXPECT_FALSE(d.start(std::chrono::seconds(10)));
  EXPECT_EQ(d.wait_exit(std::chrono::seconds(5)), 1);
  EXPECT_NE(d.log().find("schema version 9"), std::string::npos) << d.log();
}

TEST(HistoryOverHttp, ExportGivesTheRecordingAndTheParameterFile) {
  DaemonProcess d({});
  const auto ids = seed(d, {"lnaccel", "gyro"});
  ASSERT_TRUE(d.start()) << d.log();
  const json x = call(d.port(), "history.export", {{"id", ids[1]}});
  ASSERT_TRUE(x.contains("result")) << x.dump().substr(0, 400);
  const json& r = x["result"];
  const auto gyro = load_sample("gyro");
  EXPECT_EQ(r["recording"]["text"], formats::write_recording(gyro));
  const std::string name = r["recording"]["filename"].get<std::string>();
  EXPECT_NE(name.find("_gyro_"), std::string::npos) << name;
  EXPECT_NE(name.find("_h" + std::to_string(ids[1]) + ".jsonl"), std::string::npos) << name;
  auto ini = formats::read_parameter_file(r["ini"]["text"].get<std::string>());
  ASSERT_TRUE(ini.ok()) << ini.error().message;
  ASSERT_EQ(ini->file.sets.size(), 1u);
  const json got = call(d.port(), "history.get", {{"id", ids[1]}});
  ASSERT_TRUE(got.contains("result")) << got.dump().substr(0, 300);
  EXPECT_EQ(ini->file.sets[0].parameters, *formats::parameters_from_json(got["result"]["solution"]["parameters"]));
  EXPECT_EQ(ini->file.sets[0].provenance.history_id, ids[1]);
  // Two different sensors: nothing to compare with.
  EXPECT_TRUE(got["result"].contains("drift"));
  EXPECT_TRUE(got["result"]["drift"].is_null());

  const json missing = call(d.port(), "history.export", {{"id", 999}});
  EXPECT_EQ(missing["error"]["data"]["code"], "historyNotFound") << missing.dump();
  EXPECT_FALSE(missing["error"]["data"].value("hint", "").empty());
}

CommandOutput run_cli(const std::string& args, bool with_stderr = false) {
  return run_shell((std::filesystem::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal").string() + " " + args +
                   (with_stderr ? " 2>&1" : " 2>/dev/null"));
}

// `shimmercal history` reads the same file read-only, also while a writer holds it open.
TEST(HistoryCli, ListShowResolveWhileTheFileIsOpenForWriting) {
  DaemonProcess d({});  // only for its temporary directory; not started
  const auto ids = seed(d, {"lnaccel", "gyro"});
  auto writer = storage::HistoryStore::open(storage::history_path(state_of(d).string()));
  ASSERT_TRUE(writer.ok());
  const std::string where = " --state-dir " + state_of(d).string();

  CommandOutput o = run_cli("history list --json" + where);
  ASSERT_EQ(o.status, 0) << o.out;
  json list = json::parse(o.out);
  ASSERT_EQ(list["entries"].size(), 2u);
  EXPECT_EQ(list["entries"][0]["id"], ids[1]);
  o = run_cli("history list" + where);
  EXPECT_EQ(o.status, 0);
  EXPECT_NE(o.out.find("gyro"), std::string::npos);

  o = run_cli("history show " + std::to_string(ids[1]) + " --recording" + where);
  ASSERT_EQ(o.status, 0);
  EXPECT_EQ(o.out, formats::write_recording(load_sample("gyro")));
  o = run_cli("history show " + std::to_string(ids[0]) + where);
  ASSERT_EQ(o.status, 0);
  EXPECT_EQ(json::parse(o.out)["sensor"], "lnAccel");

  o = run_cli("history resolve " + std::to_string(ids[1]) + where);
  ASSERT_EQ(o.status, 0) << o.out;
  const auto gyro = load_sample("gyro");
  const calibration::Method both[] = {calibration::Method::Shimmer, calibration::Method::Best};
  EXPECT_EQ(json::parse(o.out)["solutions"],
            formats::side_by_side_to_json(gyro, calibration::solve_side_by_side(gyro, both))["solutions"]);

  EXPECT_EQ(run_cli("history show 999" + where).status, 1);
  EXPECT_EQ(run_cli("history list --state-dir " + (d.dir() / "nowhere").string()).status, 1);
  EXPECT_EQ(run_cli("history show seven" + where).status, 2);
  EXPECT_EQ(run_cli("history list").status, 2);
}

// `shimmercal params export --history` is the parameter file of history.export, from the
// file read-only, without a daemon.
TEST(HistoryCli, ParamsExportOfAHistoryEntry) {
  DaemonProcess d({});  // only for its temporary directory; not started
  const auto ids = seed(d, {"lnaccel", "mag"});
  const std::string where = " --state-dir " + state_of(d).string();
  auto store = storage::HistoryStore::open(storage::history_path(state_of(d).string()));
  ASSERT_TRUE(store.ok());
  for (const int64_t id : ids) {
    const CommandOutput o = run_cli("params export --history " + std::to_string(id) + where);
    ASSERT_EQ(o.status, 0) << o.out;
    auto exported = api::export_history_entry(**store, id);
    ASSERT_TRUE(exported.ok());
    EXPECT_EQ(o.out, (*exported)["ini"]["text"].get<std::string>());
    auto read = formats::read_parameter_file(o.out);
    ASSERT_TRUE(read.ok()) << read.error().message;
    auto stored = formats::solution_from_json((*store)->get(id, false)->solution);
    ASSERT_TRUE(stored.ok());
    ASSERT_EQ(read->file.sets.size(), 1u);
    EXPECT_EQ(read->file.sets[0].parameters, stored->parameters);  // bit-exact
  }
  const std::filesystem::path out = d.dir() / "entry.ini";
  CommandOutput o = run_cli("params export --history " + std::to_string(ids[0]) + " --db " +
                        storage::history_path(state_of(d).string()) + " --out " + out.string());
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_TRUE(o.out.empty());
  EXPECT_TRUE(formats::read_parameter_file(read_text(out)).ok());
  o = run_cli("params export --history 999" + where, true);
  EXPECT_EQ(o.status, 1);
  EXPECT_NE(o.out.find("no entry 999"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("hint:"), std::string::npos) << o.out;
  // The daemon's state directory from the environment, as shimmercald finds it under systemd.
  EXPECT_EQ(run_cli("params export --history " + std::to_string(ids[0]) + " extra" + where).status, 2);
  const std::string env = "STATE_DIRECTORY=" + state_of(d).string() + " ";
  const std::string cmd = env + (std::filesystem::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal").string() +
                          " params export --history " + std::to_string(ids[0]) + " > /dev/null 2>&1";
  EXPECT_EQ(WEXITSTATUS(std::system(cmd.c_str())), 0);
}

// `shimmercal params` through a running daemon: the CLI's own HTTP client, the token, the
// daemon's errors with their hints.
class ParamsThroughTheDaemon : public ::testing::Test {
 protected:
  void SetUp() override {
    token_dir_ = make_temp_dir("params-token");
    token_file_ = token_dir_ / "token";
    std::ofstream(token_file_) << token_ << "\n";
    ::chmod(token_file_.c_str(), 0600);
    daemon_ = std::make_unique<DaemonProcess>(
        std::vector<std::string>{"--simulate", "1", "--simulate-profiles", "shimmer3-ls016-newimu", "--simulate-fast",
                                 "--token-file", token_file_.string()});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    const json connected = rpc({"device.connect", {{"device", "sim-1"}}});
    ASSERT_TRUE(connected.contains("result")) << connected.dump().substr(0, 400);
  }
  void TearDown() override {
    daemon_.reset();
    std::error_code ec;
    std::filesystem::remove_all(token_dir_, ec);
  }
  json rpc(const std::pair<std::string, json>& call) {
    const HttpReply r = rpc_post(daemon_->port(),
                                 {{"jsonrpc", "2.0"}, {"id", 1}, {"method", call.first}, {"params", call.second}},
                                 {{"Authorization", "Bearer " + token_}});
    return r.json_body();
  }
  std::string url() const { return " --url http://127.0.0.1:" + std::to_string(daemon_->port()); }
  std::string with_token() const { return url() + " --token-file " + token_file_.string(); }
  const std::string token_ = "params-test-token-0123456789";
  std::filesystem::path token_dir_, token_file_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(ParamsThroughTheDaemon, GetGoesThroughTheClientWithTheToken) {
  CommandOutput o = run_cli("params get --device sim-1 --source defaults" + with_token(), true);
  ASSERT_EQ(o.status, 0) << o.out;
  const json direct = rpc({"params.get", {{"device", "sim-1"}, {"source", "defaults"}}});
  ASSERT_TRUE(direct.contains("result")) << direct.dump().substr(0, 300);
  EXPECT_EQ(json::parse(o.out), direct["result"]);
  o = run_cli("params get --device sim-1 --sensor gyro" + with_token());
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_EQ(json::parse(o.out), rpc({"params.get", {{"device", "sim-1"}, {"sensor", "gyro"}}})["result"]);

  // The token from the environment.
  const std::string cmd = "SHIMMERCAL_TOKEN=" + token_ + " " +
                          (std::filesystem::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal").string() +
                          " params get --device sim-1" + url() + " > /dev/null 2>&1";
  EXPECT_EQ(WEXITSTATUS(std::system(cmd.c_str())), 0);

  // Errors: the daemon's message and hint, exit 1.
  o = run_cli("params get --device sim-1" + url(), true);  // no token
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("hint: send the header Authorization: Bearer TOKEN"), std::string::npos) << o.out;
  o = run_cli("params get --device nobody" + with_token(), true);
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("nobody"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("hint:"), std::string::npos) << o.out;
}

TEST_F(ParamsThroughTheDaemon, ExportAndImportAConnectedDevicesFile) {
  const std::filesystem::path file = token_dir_ / "sim-1.ini";
  CommandOutput o = run_cli("params export --device sim-1 --ranges all --source device --out " + file.string() +
                        with_token(), true);
  ASSERT_EQ(o.status, 0) << o.out;
  auto read = formats::read_parameter_file(read_text(file));
  ASSERT_TRUE(read.ok()) << read.error().message;
  EXPECT_FALSE(read->file.sets.empty());
  o = run_cli("params export --device sim-1 --sensor gyro" + with_token());
  ASSERT_EQ(o.status, 0) << o.out;
  read = formats::read_parameter_file(o.out);
  ASSERT_TRUE(read.ok()) << read.error().message;
  for (const auto& set : read->file.sets) EXPECT_EQ(set.sensor, sensors::SensorKind::Gyro);

  o = run_cli("params import --device sim-1 " + file.string() + with_token(), true);
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("loaded "), std::string::npos) << o.out;
  EXPECT_NE(o.out.find(", active"), std::string::npos) << o.out;
  // A file for other chips is refused, and loads with the override.
  const std::filesystem::path other = token_dir_ / "old-imu.ini";
  ASSERT_EQ(run_cli("params defaults --hardware shimmer3 > " + other.string()).status, 0);
  o = run_cli("params import --device sim-1 " + other.string() + with_token(), true);
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("hint:"), std::string::npos) << o.out;
  // With the override, the whole file still needs ranges the device's chips have: the old
  // magnetometer's ±1.3 Ga is not one of the new one's, and the error names its line.
  o = run_cli("params import --device sim-1 " + other.string() + " --override-hardware" + with_token(), true);
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("line "), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("±1.3 Ga"), std::string::npos) << o.out;
  // The gyroscope's ranges are the same on both chips: it loads.
  o = run_cli("params import --device sim-1 " + other.string() + " --sensor gyro --override-hardware" + with_token(),
              true);
  EXPECT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("gyro"), std::string::npos) << o.out;
}

}  // namespace
}  // namespace shimmercal::testing
