// Parameter files through the real shimmercald (--simulate, a Shimmer3 with the new IMU chips,
// emulator control port), over plain HTTP:
// - end to end: six faces solved, exported, the device reset, the file imported, written to the
//   device and read back: the device holds the file's parameters at its resolution;
// - a file with a set per wide-range accelerometer range: the current one active, and after
//   device.configure params.get and the calibrated stream use the new range's set;
// - one sensor loaded from a file of all sensors leaves the others as they were;
// - validation errors (line and key in the error data, hardware mismatch and its override),
//   nothing changed after a refused import;
// - the parameters/ folder's path rules (traversal, absolute, symbolic links, not .ini) and a
//   good path round trip;
// - crash safety: SIGKILLs while it writes parameter files, app parameters and history entries;
// - the emulator's stored LSM303AHTR defaults flagged by params.get (implausibleStoredParameters).
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>

#include "calibration_script.hpp"
#include "control_client.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/formats/solution_json.hpp"
#include "core/protocol/device_representation.hpp"
#include "daemon_process.hpp"
#include "rpc_client.hpp"

namespace shimmercal::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace fs = std::filesystem;

constexpr auto kControlTimeout = 120s;
constexpr const char* kDevice = "sim-1";

class ParameterFiles : public ::testing::Test {
 protected:
  void SetUp() override { start(); }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::cerr << daemon_->log().substr(daemon_->log().size() > 20000 ? daemon_->log().size() - 20000 : 0);
  }

  void start() {
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--simulate", "1", "--simulate-profiles", "shimmer3-ls016-newimu", "--simulate-fast",
        "--simulate-control-port", "0", "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    control_port_ = daemon_->emulator_control_port();
    ASSERT_NE(control_port_, 0) << daemon_->log();
    control_ = std::make_unique<ControlClient>(control_port_);
  }

  // One call on its own HTTP connection (its lease ends with it, as for a curl script).
  json call(const std::string& method, json params) {
    const HttpReply r = rpc_post(daemon_->port(),
                                 json{{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}},
                                 {{"Connection", "close"}});
    EXPECT_EQ(r.status, 200u) << method << ": " << r.ec.message() << " " << r.body.substr(0, 300);
    return r.json_body();
  }
  // A call that may fail (the daemon killed meanwhile): no expectations.
  json try_call(const std::string& method, json params) {
    const HttpReply r = rpc_post(daemon_->port(),
                                 json{{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}},
                                 {{"Connection", "close"}});
    return r.json_body();
  }
  json ok(const std::string& method, json params) {
    json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump().substr(0, 300) << " -> "
                                      << r.dump().substr(0, 800);
    return r.value("result", json{});
  }
  json on_device(const std::string& method, json params = json::object()) {
    params["device"] = kDevice;
    return ok(method, std::move(params));
  }
  json error_of(const std::string& method, json params) {
    params["device"] = kDevice;
    json r = call(method, params);
    EXPECT_TRUE(r.contains("error")) << method << " -> " << r.dump().substr(0, 600);
    return r.value("error", json{});
  }
  json control(const std::string& line) {
    std::lock_guard lock(control_mutex_);
    return control_->command(line, kControlTimeout);
  }
  CalibrationScript script() {
    return {[this](const std::string& method, const json& params) { return call(method, params); },
            [this](const std::string& line) { return control(line); }, kDevice, 0};
  }
  fs::path parameters_dir() const { return daemon_->dir() / "state" / "parameters"; }

  // The device's chips (device.get), as the file writer wants them.
  sensors::ChipSet chips() {
    const json d = on_device("device.get");
    sensors::ChipSet c;
    for (const auto& [sensor, chip] : d["chips"].items()) {
      const auto k = *sensors::parse_sensor_kind(sensor);
      const auto parsed = sensors::parse_chip(chip.get<std::string>());
      if (k == sensors::SensorKind::LnAccel) c.ln_accel = parsed;
      if (k == sensors::SensorKind::WrAccel) c.wr_accel = parsed;
      if (k == sensors::SensorKind::Gyro) c.gyro = parsed;
      if (k == sensors::SensorKind::Mag) c.mag = parsed;
    }
    return c;
  }
  // The datasheet file of this device, every sensor and range.
  formats::ParameterFile defaults_file() {
    auto f = formats::default_parameter_file(sensors::Hardware::Shimmer3, chips());
    EXPECT_TRUE(f);
    f->device.name = "test file";
    return *f;
  }
  json app_entry(const std::string& sensor) {
    const json doc = on_device("params.get", {{"sensor", sensor}, {"source", "app"}});
    EXPECT_EQ(doc["sensors"].size(), 1u) << doc.dump();
    return doc["sensors"][0];
  }

  uint16_t control_port_ = 0;
  std::unique_ptr<DaemonProcess> daemon_;
  std::mutex control_mutex_;
  std::unique_ptr<ControlClient> control_;
  std::atomic<int> id_{0};
};

calibration::CalibrationParameters params_of(const json& j) { return *formats::parameters_from_json(j); }

// What the device holds for the file's parameters: their best representation in its format
// (whole counts, hundredths; protocol::as_stored_on_device, the chooser params.writeToDevice uses).
void expect_same_at_device_resolution(const calibration::CalibrationParameters& file,
                                      const calibration::CalibrationParameters& device, sensors::SensorKind sensor,
                                      std::string_view output_unit = {}) {
  const auto expected = protocol::as_stored_on_device(file, sensor, sensors::Hardware::Shimmer3, output_unit);
  ASSERT_TRUE(expected.ok()) << expected.error().message;
  EXPECT_EQ(device.offset, expected->offset);
  EXPECT_EQ(device.sensitivity, expected->sensitivity);
  EXPECT_EQ(device.alignment, expected->alignment);
}

TEST_F(ParameterFiles, SolvedExportedResetImportedWrittenAndReadBack) {
  const CalibrationScript s = script();
  ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
  ASSERT_TRUE(s.ok("calibration.start", {{"sensor", "lnAccel"}}).is_object());
  s.accel_faces("lnAccel");
  const json solved = s.ok("calibration.solve", {{"sensor", "lnAccel"}, {"method", "shimmer"}});
  ASSERT_TRUE(solved.contains("solution")) << solved.dump().substr(0, 400);
  const auto solution = params_of(solved["solution"]["parameters"]);

  const json exported = on_device("params.exportIni", {{"sensors", {"lnAccel"}}});
  ASSERT_TRUE(exported.contains("text")) << exported.dump();
  EXPECT_EQ(exported["sets"].size(), 1u) << exported.dump();
  EXPECT_EQ(exported["sets"][0]["origin"], "shimmer");
  EXPECT_EQ(exported["sets"][0]["range"], json({{"code", 0}, {"full_scale", 2.0}, {"unit", "g"}}));
  EXPECT_NE(exported["filename"].get<std::string>().find("_lnAccel_"), std::string::npos) << exported["filename"];
  EXPECT_TRUE(exported["filename"].get<std::string>().ends_with(".ini"));
  // The file holds the solution bit-exactly, with its provenance.
  auto read = formats::read_parameter_file(exported["text"].get<std::string>());
  ASSERT_TRUE(read) << read.error().message;
  ASSERT_EQ(read->file.sets.size(), 1u);
  EXPECT_EQ(read->file.sets[0].parameters, solution);
  EXPECT_EQ(read->file.sets[0].provenance.method, "shimmer");
  EXPECT_EQ(read->file.sets[0].provenance.history_id, solved["history_id"].get<int64_t>());
  EXPECT_FALSE(read->file.sets[0].provenance.solved_at.empty());
  EXPECT_FALSE(read->file.sets[0].provenance.quality.empty());
  EXPECT_EQ(read->file.device.hardware, sensors::Hardware::Shimmer3);

  on_device("params.resetDevice");
  const json imported = on_device("params.importIni", {{"text", exported["text"]}});
  ASSERT_EQ(imported["loaded"].size(), 1u) << imported.dump();
  EXPECT_EQ(imported["loaded"][0]["sensor"], "lnAccel");
  EXPECT_TRUE(imported["loaded"][0]["active"].get<bool>());
  EXPECT_TRUE(imported["loaded"][0]["differs_from_device"].get<bool>());
  EXPECT_EQ(imported["file"]["hardware"], "Shimmer3");
  json app = app_entry("lnAccel");
  EXPECT_EQ(app["origin"], "file") << app.dump();
  EXPECT_EQ(app["method"], "shimmer") << app.dump();
  EXPECT_EQ(app["history_id"], solved["history_id"]) << app.dump();
  EXPECT_EQ(params_of(app["parameters"]), solution);

  const json written = on_device("params.writeToDevice", {{"sensors", {"lnAccel"}}});
  EXPECT_EQ(written["written"].size(), 1u) << written.dump();
  on_device("params.readFromDevice");
  const json stored = on_device("params.get", {{"sensor", "lnAccel"}, {"source", "device"}})["sensors"][0];
  EXPECT_EQ(stored["origin"], "stored") << stored.dump();
  expect_same_at_device_resolution(solution, params_of(stored["parameters"]), sensors::SensorKind::LnAccel);
  EXPECT_FALSE(app_entry("lnAccel")["differs_from_device"].get<bool>());
}

// The magnitude of the wide-range accelerometer's calibrated samples (m/s^2) over a few batches.
double calibrated_wr_accel_magnitude(uint16_t port) {
  WsClient ws;
  if (ws.connect(port).ec) return -1;
  const json sub = ws.call(WsClient::request(1, "stream.subscribe", {{"device", kDevice}, {"kind", "calibrated"}}));
  if (!sub.contains("result")) return -2;
  std::vector<json> batches = std::move(ws.notifications);
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  // Batches from the subscription on; the first few may predate a layout change.
  while (batches.size() < 8 && std::chrono::steady_clock::now() < deadline) {
    const auto f = ws.read(2s);
    if (f.kind != WsFrame::Message) continue;
    batches.push_back(json::parse(f.text));
  }
  double sum = 0;
  int n = 0;
  for (std::size_t b = 4; b < batches.size(); ++b) {
    const json& r = batches[b]["params"]["result"];
    const auto& ch = r["channels"];
    int x = -1;
    for (std::size_t i = 0; i < ch.size(); ++i)
      if (ch[i] == "wrAccelX") x = int(i);
    if (x < 0) return -3;
    for (const auto& row : r["samples"]) {
      const double ax = row[x].get<double>(), ay = row[x + 1].get<double>(), az = row[x + 2].get<double>();
      sum += std::sqrt(ax * ax + ay * ay + az * az);
      ++n;
    }
  }
  return n ? sum / n : -4;
}

TEST_F(ParameterFiles, EveryRangeLoadedAndEachAppliesWhenTheRangeChanges) {
  ASSERT_EQ(on_device("device.connect")["state"], "connected");
  on_device("device.configure", {{"accel", {{"option", "wideRange"}, {"range", 2}}}});
  // A set per wide-range range; the ±8 g one with twice the sensitivity, so what it applies
  // shows in the calibrated stream (|a| half of g).
  formats::ParameterFile file = defaults_file();
  std::erase_if(file.sets, [](const auto& s) { return s.sensor != sensors::SensorKind::WrAccel; });
  ASSERT_EQ(file.sets.size(), 4u);
  for (auto& set : file.sets) {
    set.parameters.offset = Vec3(set.full_scale, -set.full_scale, 3);  // tells the sets apart
    if (set.full_scale == 8) set.parameters.sensitivity *= 2;
  }
  const json imported = on_device("params.importIni", {{"text", formats::write_parameter_file(file)}});
  ASSERT_EQ(imported["loaded"].size(), 4u) << imported.dump();
  int active = 0;
  for (const auto& l : imported["loaded"]) {
    EXPECT_EQ(l["sensor"], "wrAccel");
    if (l["active"].get<bool>()) {
      ++active;
      EXPECT_EQ(l["range"]["full_scale"], 2.0) << l.dump();
    }
  }
  EXPECT_EQ(active, 1) << imported.dump();
  EXPECT_EQ(app_entry("wrAccel")["parameters"]["offset"], json({2.0, -2.0, 3.0}));

  on_device("device.startStreaming");
  const double at_2g = calibrated_wr_accel_magnitude(daemon_->port());
  EXPECT_NEAR(at_2g, 9.81, 0.8);

  on_device("device.configure", {{"accel", {{"option", "wideRange"}, {"range", 8}}}});
  const json app = app_entry("wrAccel");
  EXPECT_EQ(app["origin"], "file") << app.dump();
  EXPECT_EQ(app["range"]["full_scale"], 8.0) << app.dump();
  EXPECT_EQ(app["parameters"]["offset"], json({8.0, -8.0, 3.0})) << app.dump();
  const double at_8g = calibrated_wr_accel_magnitude(daemon_->port());
  EXPECT_NEAR(at_8g, 9.81 / 2, 0.5) << "the calibrated stream did not take the ±8 g set";
  on_device("device.stopStreaming");
}

TEST_F(ParameterFiles, OneSensorFromAFileOfAllLeavesTheOthers) {
  ASSERT_EQ(on_device("device.connect")["state"], "connected");
  const json manual = on_device("params.set", {{"sensor", "lnAccel"},
                                               {"parameters",
                                                {{"offset", {2250, 2260, 2240}},
                                                 {"sensitivity", {91, 92, 93}},
                                                 {"alignment", {{0, -1, 0}, {-1, 0, 0}, {0, 0, -1}}}}}});
  ASSERT_EQ(manual["sensors"][0]["origin"], "manual") << manual.dump();
  const json before = on_device("params.get", {{"source", "app"}});
  formats::ParameterFile file = defaults_file();
  for (auto& set : file.sets) set.parameters.offset = Vec3(1, 2, 3);
  const json imported =
      on_device("params.importIni", {{"text", formats::write_parameter_file(file)}, {"sensors", {"gyro"}}});
  ASSERT_EQ(imported["loaded"].size(), 4u) << imported.dump();  // the four gyroscope ranges
  for (const auto& l : imported["loaded"]) EXPECT_EQ(l["sensor"], "gyro");
  const json after = on_device("params.get", {{"source", "app"}});
  for (std::size_t i = 0; i < after["sensors"].size(); ++i) {
    const json& a = after["sensors"][i];
    if (a["sensor"] == "gyro") {
      EXPECT_EQ(a["origin"], "file");
      EXPECT_EQ(a["parameters"]["offset"], json({1.0, 2.0, 3.0}));
    } else {
      EXPECT_EQ(a, before["sensors"][i]) << "changed: " << a.dump();
    }
  }
}

TEST_F(ParameterFiles, ARefusedFileNamesItsLineAndChangesNothing) {
  ASSERT_EQ(on_device("device.connect")["state"], "connected");
  const json before = on_device("params.get", {{"source", "app"}});
  std::string text = formats::write_parameter_file(defaults_file());
  // A bad number: the first sensitivity line of the gyroscope.
  std::size_t line = 1, pos = 0, target_line = 0;
  bool in_gyro = false;
  for (std::size_t i = 0; i < text.size(); i = text.find('\n', i) + 1, ++line) {
    const std::string_view l(text.data() + i, text.find('\n', i) - i);
    if (l.starts_with("[gyro")) in_gyro = true;
    if (in_gyro && l.starts_with("sensitivity")) {
      pos = i;
      target_line = line;
      break;
    }
  }
  ASSERT_GT(target_line, 0u);
  std::string bad = text;
  bad.replace(pos, bad.find('\n', pos) - pos, "sensitivity = 131 1,31e2 131");
  json e = error_of("params.importIni", {{"text", bad}});
  EXPECT_EQ(e["data"]["code"], "invalidParameterFile") << e.dump();
  EXPECT_EQ(e["code"], -32066);
  EXPECT_EQ(e["data"]["line"], target_line) << e.dump();
  EXPECT_EQ(e["data"]["key"], "sensitivity") << e.dump();
  EXPECT_FALSE(e["data"].value("hint", "").empty()) << e.dump();

  // Another chip set (the old IMU chips): refused, then accepted with the override for the
  // sensors whose ranges this device has.
  std::string old_imu;
  for (const auto& d : formats::default_parameter_files())
    if (d.file_name == "Shimmer3_oldIMU_default.ini") old_imu = formats::write_parameter_file(d.file);
  ASSERT_FALSE(old_imu.empty());
  e = error_of("params.importIni", {{"text", old_imu}, {"sensors", {"lnAccel", "gyro"}}});
  EXPECT_EQ(e["data"]["code"], "hardwareMismatch") << e.dump();
  EXPECT_EQ(e["data"]["file"]["chips"]["lnAccel"], "KXRB5-2042") << e.dump();
  EXPECT_EQ(e["data"]["device"]["chips"]["lnAccel"], "KXTC9-2050") << e.dump();
  EXPECT_NE(e["data"]["hint"].get<std::string>().find("override_hardware"), std::string::npos) << e.dump();
  // Nothing changed by either refusal.
  EXPECT_EQ(on_device("params.get", {{"source", "app"}}), before);

  // Neither text nor path, or both.
  e = error_of("params.importIni", json::object());
  EXPECT_EQ(e["data"]["field"], "params.text") << e.dump();

  const json accepted = on_device("params.importIni",
                                  {{"text", old_imu}, {"sensors", {"lnAccel", "gyro"}}, {"override_hardware", true}});
  EXPECT_EQ(accepted["loaded"].size(), 5u) << accepted.dump();  // ±2 g and the four gyroscope ranges
  bool overridden = false;
  for (const auto& w : accepted["warnings"]) overridden |= w["code"] == "hardwareOverridden";
  EXPECT_TRUE(overridden) << accepted.dump();
  EXPECT_EQ(app_entry("lnAccel")["origin"], "file");
}

TEST_F(ParameterFiles, PathsStayInsideTheParametersFolder) {
  ASSERT_EQ(on_device("device.connect")["state"], "connected");
  const fs::path outside = daemon_->dir() / "outside";
  fs::create_directories(outside);
  {
    std::ofstream(outside / "x.ini") << "[device]\nhardware = Shimmer3\n";
  }
  for (const std::string& bad : std::vector<std::string>{"../x.ini", "/etc/passwd", "a/../../x.ini", "x.txt", "", "a//b.ini", ".hidden.ini",
                                std::string("x\x01.ini"), "./x.ini", "dir/"}) {
    json e = error_of("params.exportIni", {{"path", bad}});
    EXPECT_EQ(e["data"]["code"], "invalidParams") << bad << ": " << e.dump();
    EXPECT_EQ(e["data"]["field"], "params.path") << bad << ": " << e.dump();
    e = error_of("params.importIni", {{"path", bad}});
    EXPECT_EQ(e["data"]["field"], "params.path") << bad << ": " << e.dump();
  }
  EXPECT_FALSE(fs::exists(daemon_->dir() / "state" / "x.ini"));

  // A good path round trips, in a folder of its own.
  const json exported = on_device("params.exportIni", {{"path", "lab/dev.ini"}, {"ranges", "all"}});
  EXPECT_EQ(exported["path"], "lab/dev.ini") << exported.dump();
  EXPECT_EQ(read_text(parameters_dir() / "lab" / "dev.ini"), exported["text"].get<std::string>());
  const json imported = on_device("params.importIni", {{"path", "lab/dev.ini"}});
  EXPECT_EQ(imported["loaded"].size(), exported["sets"].size()) << imported.dump();
  EXPECT_EQ(error_of("params.importIni", {{"path", "lab/none.ini"}})["data"]["field"], "params.path");

  // Symbolic links anywhere below the state directory are refused, for reading and writing.
  fs::create_symlink(outside / "x.ini", parameters_dir() / "evil.ini");
  fs::create_symlink(outside, parameters_dir() / "link");
  for (const std::string linked : {"evil.ini", "link/x.ini", "link/new.ini"}) {
    json e = error_of("params.exportIni", {{"path", linked}});
    EXPECT_EQ(e["data"]["field"], "params.path") << linked << ": " << e.dump();
    EXPECT_NE(e["message"].get<std::string>().find("symbolic link"), std::string::npos) << e.dump();
    e = error_of("params.importIni", {{"path", linked}});
    EXPECT_EQ(e["data"]["field"], "params.path") << linked << ": " << e.dump();
  }
  EXPECT_EQ(read_text(outside / "x.ini"), "[device]\nhardware = Shimmer3\n");
  EXPECT_FALSE(fs::exists(outside / "new.ini"));
  // A temporary name planted as a link is not written through either.
  fs::create_symlink(outside / "x.ini", parameters_dir() / "lab" / "t.ini.tmp");
  EXPECT_TRUE(call("params.exportIni", {{"device", kDevice}, {"path", "lab/t.ini"}}).contains("error"));
  EXPECT_EQ(read_text(outside / "x.ini"), "[device]\nhardware = Shimmer3\n");
}

TEST_F(ParameterFiles, StoredDefaultsInTheWrongRangeSlotsAreFlagged) {
  ASSERT_EQ(on_device("device.connect")["state"], "connected");
  // LogAndStream 0.x writes the LSM303AHTR defaults by the LSM303DLHC's range order
  // (docs/emulator.md): ±4 g holds 418, ±8 g 209, ±16 g 836; ±2 g is right.
  for (const auto& [range, flagged] : {std::pair{2.0, false}, {4.0, true}, {8.0, true}, {16.0, true}}) {
    const json d = on_device("params.get", {{"sensor", "wrAccel"}, {"source", "device"}, {"range", range}})["sensors"][0];
    ASSERT_TRUE(d.contains("warnings")) << d.dump();
    EXPECT_EQ(d["warnings"].size(), flagged ? 1u : 0u) << range << ": " << d.dump();
    if (flagged) {
      EXPECT_EQ(d["warnings"][0]["code"], "implausibleStoredParameters");
      EXPECT_NE(d["warnings"][0]["message"].get<std::string>().find("wide-range accelerometer"), std::string::npos);
    }
  }
  // The application column falls back to the device's values with the same warning.
  on_device("device.configure", {{"accel", {{"option", "wideRange"}, {"range", 4}}}});
  const json app = app_entry("wrAccel");
  EXPECT_EQ(app["origin"], "device");
  ASSERT_EQ(app["warnings"].size(), 1u) << app.dump();
  EXPECT_NE(app["warnings"][0]["message"].get<std::string>().find("418"), std::string::npos) << app.dump();
}

// SIGKILL at random moments while the daemon writes parameter files, app parameters and (in its
// first life) history entries, restarted on the same state directory each time: every file of
// parameters/ reads, no temporary file poses as a .ini, the app parameters and the registry
// load, and the history holds complete runs only (every run six faces and a solution).
TEST_F(ParameterFiles, KilledWhileWritingLeavesOnlyWholeFiles) {
  constexpr int kLives = 15;
  std::mt19937 rng(20261220);
  std::size_t files_checked = 0;
  for (int life = 0; life < kLives; ++life) {
    if (life > 0) {
      ASSERT_TRUE(daemon_->start()) << daemon_->log();  // the same state directory
      const json list = ok("devices.list", json::object());
      EXPECT_FALSE(list["registry"].contains("problem")) << list.dump().substr(0, 400);
      const json history = ok("history.list", {{"device", kDevice}, {"limit", 200}});
      EXPECT_TRUE(history["persistent"].get<bool>());
      if (life == 1) {
        EXPECT_FALSE(history["entries"].empty()) << "no run was solved before the first kill";
      }
      for (const auto& h : history["entries"]) {
        EXPECT_EQ(h["steps"].size(), 6u) << "an incomplete run: " << h.dump().substr(0, 300);
        const json entry = ok("history.get", {{"id", h["id"]}});
        EXPECT_TRUE(entry["solution"].contains("parameters")) << entry.dump().substr(0, 300);
        EXPECT_GT(entry["recording_bytes"].get<int64_t>(), 0);
      }
    }
    ASSERT_EQ(on_device("device.connect")["state"], "connected");
    if (life == 0) {
      const CalibrationScript s = script();
      ASSERT_TRUE(s.ok("calibration.start", {{"sensor", "lnAccel"}}).is_object());
      s.accel_faces("lnAccel");
      if (HasFatalFailure()) return;
    }
    std::atomic<bool> stop{false};
    std::thread writer([&, life] {
      for (int k = 0; !stop; ++k) {
        const double offset = 2000 + (k % 97);
        try_call("params.set", {{"device", kDevice},
                                {"sensor", "gyro"},
                                {"parameters",
                                 {{"offset", {offset, 1, 2}},
                                  {"sensitivity", {65.5, 65.5, 65.5}},
                                  {"alignment", {{0, -1, 0}, {-1, 0, 0}, {0, 0, -1}}}}}});
        try_call("params.exportIni",
                 {{"device", kDevice}, {"ranges", "all"}, {"path", "crash/f" + std::to_string(k % 3) + ".ini"}});
        if (life == 0) try_call("calibration.solve", {{"device", kDevice}, {"sensor", "lnAccel"}, {"method", "shimmer"}});
      }
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(150, 900)(rng)));
    daemon_->signal(SIGKILL);
    const auto status = daemon_->wait_exit(5s);
    stop = true;
    writer.join();
    ASSERT_TRUE(status);

    const fs::path dir = parameters_dir();
    if (!fs::exists(dir)) continue;
    for (const auto& e : fs::recursive_directory_iterator(dir)) {
      if (!e.is_regular_file()) continue;
      const std::string name = e.path().filename().string();
      if (name.ends_with(".ini.tmp")) continue;  // a write cut short; never read as a parameter file
      ASSERT_TRUE(name.ends_with(".ini")) << name;
      const auto read = formats::read_parameter_file(read_text(e.path()));
      ASSERT_TRUE(read) << e.path() << " after kill " << life + 1 << ": " << read.error().message;
      EXPECT_TRUE(read->warnings.empty()) << e.path() << ": " << read->warnings[0].message;
      ++files_checked;
    }
    const fs::path app_file = daemon_->dir() / "state" / "app-parameters.json";
    if (fs::exists(app_file)) {
      EXPECT_FALSE(json::parse(read_text(app_file), nullptr, false).is_discarded())
          << "app-parameters.json does not parse after kill " << life + 1;
    }
  }
  EXPECT_GE(files_checked, std::size_t(kLives)) << "the daemon wrote too few parameter files to test anything";
}

}  // namespace
}  // namespace shimmercal::testing
