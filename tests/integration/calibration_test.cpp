// The calibration service and the calibration.* / params.* methods, in process: the device
// manager and the calibration manager on two io threads (as in the daemon), the real
// shimmer-sim with --fast pacing as the devices, every call through the JSON-RPC dispatcher.
// The emulator's motion is commanded over its control channel and solutions are compared
// with its ground truth (`truth`). Every wait is bounded.
//
// KEEP_TEST_DIR=1 in the environment keeps each test's temporary directory (the emulator's
// ptys and the state directory with the runs' recordings, which `shimmercal solve` re-solves
// offline).
#include <gtest/gtest.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <filesystem>
#include <future>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "api/calibration_methods.hpp"
#include "core/formats/solution_json.hpp"
#include "core/sim/metrics.hpp"
#include "daemon/calibration/calibration_manager.hpp"
#include "daemon/devices/device_manager.hpp"
#include "calibration_script.hpp"
#include "sim_process.hpp"

namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace api = shimmercal::api;
namespace sim = shimmercal::sim;
using shimmercal::calibration::CalibrationParameters;

class TestClient final : public api::ClientSession {
 public:
  explicit TestClient(uint64_t id) : id_(id) {}
  uint64_t client_id() const override { return id_; }
  api::Transport transport() const override { return api::Transport::Http; }
  std::string peer() const override { return "127.0.0.1:" + std::to_string(41000 + id_); }
  bool authenticated() const override { return true; }
  void set_authenticated() override {}
  shimmercal::Result<void> admit_call() override { return {}; }
  api::NotificationChannel* notifications() override { return nullptr; }

 private:
  uint64_t id_;
};

class RecordingHistory final : public api::HistorySink {
 public:
  shimmercal::Result<int64_t> record(const api::HistoryEntry& e) override {
    std::lock_guard lock(m);
    entries.push_back(e);
    return int64_t(entries.size());
  }
  std::mutex m;
  std::vector<api::HistoryEntry> entries;
};

// shimmer-sim with --fast pacing on ptys.
struct Sim {
  explicit Sim(const std::vector<std::string>& profiles)
      : dir(std::filesystem::path(::testing::TempDir()) / ("calibration-test-" + std::to_string(::getpid()) + "-" +
                                                          std::to_string(counter++))) {
    std::filesystem::create_directories(dir);
    std::vector<std::string> args = {"--devices", std::to_string(profiles.size()), "--pty-dir", dir.string(),
                                     "--seed", "5", "--fast"};
    for (const auto& p : profiles) {
      args.push_back("--profile");
      args.push_back(p);
    }
    process = std::make_unique<shimmercal::testing::SimProcess>(args);
    for (std::size_t i = 0; i < profiles.size(); ++i) process->read_line();
    ready = !process->read_line().empty();
  }
  ~Sim() {
    process.reset();
    std::error_code ec;
    if (!std::getenv("KEEP_TEST_DIR")) std::filesystem::remove_all(dir, ec);
  }
  std::string pty(std::size_t i) const { return (dir / ("shimmer-" + std::to_string(i))).string(); }
  json control(const std::string& line) {
    std::lock_guard lock(m);
    return process->command(line, line.starts_with("wait-idle") ? 120000 : 5000);
  }
  static inline int counter = 0;
  std::mutex m;
  std::filesystem::path dir;
  std::unique_ptr<shimmercal::testing::SimProcess> process;
  bool ready = false;
};

// Daemon-like wiring without the transport.
struct Harness {
  explicit Harness(const std::vector<std::string>& profiles)
      : sim(profiles), state_dir(sim.dir / "state") {
    shimmercal::devices::ManagerOptions o;
    o.scan.query_bluez = false;
    manager = std::make_unique<shimmercal::devices::DeviceManager>(io.get_executor(), o);
    manager->load();
    shimmercal::calibrations::CalibrationOptions co;
    co.state_dir = state_dir.string();
    calibration = std::make_unique<shimmercal::calibrations::CalibrationManager>(
        io.get_executor(), *manager, co,
        [this](std::string_view, json event) {
          std::lock_guard lock(events_mutex);
          events.push_back(std::move(event));
        },
        &history);
    api::register_calibration_methods(table, *calibration);
    app_source = api::make_app_parameter_source(*manager, *calibration);
    app_pointer = app_source.get();
    api::register_device_methods(table, *manager, &app_pointer);
    api::register_parameter_methods(table, *manager, *calibration);
    dispatcher = std::make_unique<api::Dispatcher>(table, api::Limits{});
    for (int i = 0; i < 2; ++i) threads.emplace_back([this] { io.run(); });
    for (std::size_t i = 0; i < profiles.size(); ++i) {
      auto rec = manager->add(sim.pty(i), "");
      if (!rec) continue;
      ids.push_back(rec->id);
      auto p = std::make_shared<std::promise<bool>>();
      manager->connect(rec->id, api::Caller::internal(),
                       [p](shimmercal::Result<api::DeviceSnapshot> r) { p->set_value(bool(r)); });
      auto f = p->get_future();
      connected.push_back(f.wait_for(30s) == std::future_status::ready && f.get());
    }
  }
  ~Harness() {
    calibration->shutdown();
    std::promise<void> closed;
    manager->shutdown([&] { closed.set_value(); });
    closed.get_future().wait_for(10s);
    calibration.reset();
    work.reset();
    io.stop();
    for (auto& t : threads) t.join();
    manager.reset();
  }

  // The whole response: {result} or {error}.
  json call(const std::shared_ptr<TestClient>& client, const std::string& method, json params,
            std::chrono::seconds timeout = 60s) {
    const json request = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", std::move(params)}};
    auto p = std::make_shared<std::promise<std::string>>();
    dispatcher->handle(request.dump(), client, [p](api::Reply r) { p->set_value(r.text); });
    auto f = p->get_future();
    if (f.wait_for(timeout) != std::future_status::ready) return {{"error", {{"data", {{"code", "testTimeout"}}}}}};
    return json::parse(f.get());
  }
  json ok(const std::shared_ptr<TestClient>& client, const std::string& method, json params) {
    json r = call(client, method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump().substr(0, 600);
    return r.value("result", json{});
  }
  static std::string error_code(const json& r) {
    return r.contains("error") ? r["error"]["data"].value("code", "") : std::string("none");
  }

  // The calibration script of device `dev` (calibration_script.hpp) for `client`.
  shimmercal::testing::CalibrationScript script(const std::shared_ptr<TestClient>& client, std::size_t dev) {
    return {[this, client](const std::string& method, const json& params) { return call(client, method, params); },
            [this](const std::string& line) { return sim.control(line); }, ids[dev], int(dev)};
  }
  // The runs' step events so far, for failure messages: "gyro stepFailed rotate-x deviceMoved; ...".
  std::string trail() {
    std::lock_guard lock(events_mutex);
    std::string out;
    for (const auto& e : events) {
      const std::string type = e.value("type", "");
      if (type == "stepProgress") continue;
      out += e.value("sensor", "") + " " + type + " " + e.value("step", "");
      if (e.contains("error")) out += " " + e["error"].value("code", "");
      if (e.contains("summary")) out += " (" + e["summary"].value("message", "") + ")";
      out += "; ";
    }
    return out;
  }

  boost::asio::io_context io;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work{io.get_executor()};
  Sim sim;
  std::filesystem::path state_dir;
  std::unique_ptr<api::AppParameterSource> app_source;
  const api::AppParameterSource* app_pointer = nullptr;
  RecordingHistory history;
  std::unique_ptr<shimmercal::devices::DeviceManager> manager;
  std::unique_ptr<shimmercal::calibrations::CalibrationManager> calibration;
  api::MethodTable table;
  std::unique_ptr<api::Dispatcher> dispatcher;
  std::vector<std::thread> threads;
  std::vector<std::string> ids;
  std::vector<bool> connected;
  std::mutex events_mutex;
  std::vector<json> events;
};

using shimmercal::testing::Accuracy;
using shimmercal::testing::CalibrationScript;

// Every sensor of a Shimmer3, the Shimmer method then best; the accuracies per sensor.
std::map<std::string, Accuracy> calibrate_shimmer3(Harness& h, const std::shared_ptr<TestClient>& c) {
  const CalibrationScript script = h.script(c, 0);
  std::map<std::string, Accuracy> acc;
  for (const std::string sensor : {"lnAccel", "wrAccel"}) {
    const json s = script.ok("calibration.start", {{"sensor", sensor}});
    EXPECT_EQ(s["pending_steps"].size(), 6u) << s.dump();
    script.accel_faces(sensor);
    acc[sensor] = script.solve_both(sensor);
  }
  script.ok("calibration.start", {{"sensor", "gyro"}});
  script.gyro_steps();
  acc["gyro"] = script.solve_both("gyro");
  script.ok("calibration.start", {{"sensor", "mag"}});
  script.mag_rotation();
  acc["mag"] = script.solve_both("mag");
  for (const auto& [sensor, a] : acc)
    std::printf("Shimmer3 %-8s Shimmer %.4f %%  best %.4f %% %s\n", sensor.c_str(), a.shimmer, a.best,
                a.best_error.c_str());
  return acc;
}

// Every sensor of a Shimmer3 through the API, compared with the emulator's truth; the
// solutions become app parameters, are written to the device, recorded and in the history.
TEST(CalibrationService, Shimmer3EverySensorMatchesTheTruth) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const std::string dev = h.ids[0];
  auto acc = calibrate_shimmer3(h, c);

  // calibration.md: accelerometer faces placed exactly, |g| RMS well below 0.24 % (Shimmer);
  // gyroscope turns on the axes 0.51 % scale; magnetometer 1.9 % |m| RMS (Shimmer).
  EXPECT_LT(acc["lnAccel"].shimmer, 0.3);
  EXPECT_LT(acc["wrAccel"].shimmer, 0.3);
  EXPECT_LT(acc["gyro"].shimmer, 0.6);
  EXPECT_LT(acc["mag"].shimmer, 4.0);
  std::size_t solves = 0;
  for (const auto& [sensor, a] : acc) {
    EXPECT_GE(a.shimmer, 0) << sensor;
    solves += (a.shimmer >= 0) + (a.best >= 0);
  }

  // The last solution of each sensor is in the application, different from the device.
  json app = h.ok(c, "params.get", {{"device", dev}, {"source", "app"}});
  ASSERT_EQ(app["sensors"].size(), 4u);
  for (const auto& e : app["sensors"]) {
    EXPECT_EQ(e["origin"], acc[e["sensor"].get<std::string>()].best >= 0 ? "best" : "shimmer") << e.dump();
    EXPECT_TRUE(e["differs_from_device"].get<bool>()) << e.dump();
  }
  // Written to the device with read-back, after which app and device agree (at the device's
  // resolution).
  json w = h.ok(c, "params.writeToDevice", {{"device", dev}, {"sensors", {"lnAccel", "gyro"}}});
  EXPECT_EQ(w["written"].size(), 2u) << w.dump();
  app = h.ok(c, "params.get", {{"device", dev}, {"source", "app"}});
  for (const auto& e : app["sensors"]) {
    const bool written = e["sensor"] == "lnAccel" || e["sensor"] == "gyro";
    EXPECT_EQ(e["differs_from_device"].get<bool>(), !written) << e.dump();
  }
  // Every solve went to the history; every run's recording is in the state directory.
  {
    std::lock_guard lock(h.history.m);
    EXPECT_EQ(h.history.entries.size(), solves);
  }
  std::size_t recordings = 0;
  for (int i = 0; i < 100 && recordings < 4; ++i) {  // written off the device strand
    recordings = 0;
    for (const auto& f : std::filesystem::directory_iterator(h.state_dir / "recordings"))
      if (f.path().extension() == ".jsonl") ++recordings;
    if (recordings < 4) std::this_thread::sleep_for(20ms);
  }
  EXPECT_EQ(recordings, 4u);
  EXPECT_TRUE(std::filesystem::exists(h.state_dir / "app-parameters.json"));
}

// The best method never refuses and is at least as good as the Shimmer method (see
// expect_best_at_least_as_good for the accelerometers).
TEST(CalibrationService, Shimmer3BestAtLeastAsGoodAsShimmer) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  for (const auto& [sensor, a] : calibrate_shimmer3(h, c)) shimmercal::testing::expect_best_at_least_as_good(sensor, a, 0.01);
}

// The manual's gyroscope procedure through the daemon, the emulated hand leaving every turn
// 2 deg short of or past where it began (rotate-z flat on the table: about the vertical, which
// only the magnetometer sees). Best, against the emulator's truth, on every axis.
// The quality figures of a calibration.solve reply, by name.
std::map<std::string, double> quality_figures(const json& solve_reply) {
  std::map<std::string, double> figures;
  for (const auto& q : solve_reply["result"]["solution"]["quality"])
    figures[q["name"].get<std::string>()] = q["value"].get<double>();
  return figures;
}

TEST(CalibrationService, GyroscopeTurnsLeft2DegreesOffAreMeasuredOnEveryAxis) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const CalibrationScript script = h.script(c, 0);
  script.ok("calibration.start", {{"sensor", "wrAccel"}});
  script.accel_faces("wrAccel");  // the gravity reference (a related run)
  script.ok("calibration.start", {{"sensor", "gyro"}});
  script.gyro_steps({362, 358, 362});
  const json truth = script.control("truth " + script.index());
  const json r = script.call("calibration.solve", {{"sensor", "gyro"}, {"method", "best"}});
  ASSERT_TRUE(r.contains("result")) << r.dump().substr(0, 600);
  const auto est = shimmercal::formats::parameters_from_json(r["result"]["solution"]["parameters"]);
  ASSERT_TRUE(est);
  const auto tru = CalibrationScript::truth_of(truth, "gyro", r["result"]["range_code"].get<int>());
  const shimmercal::Mat3 e = est->gain_matrix().inverse() * tru.gain_matrix();
  auto figures = quality_figures(r);
  for (int k = 0; k < 3; ++k) {
    const double scale_pct = std::abs(e.col(k).norm() - 1.0) * 100.0;
    const std::string turn = std::string("rotate-") + "xyz"[k];
    std::printf("gyro, turns 2 deg off, axis %c: scale error %.4f %% (closure %.3f deg, source %.0f, SD %.3f deg)\n",
                "xyz"[k], scale_pct, figures["closure_" + turn + "_deg"], figures["closure_source_" + turn],
                figures["closure_" + turn + "_sd_deg"]);
    EXPECT_LE(scale_pct, 0.1) << turn;
    EXPECT_EQ(figures["closure_source_" + turn], k == 2 ? 2.0 : 1.0) << turn;
  }
  // No magnetometer calibration is known: the heading came from the turn's own circle.
  EXPECT_EQ(figures.count("mag_through_calibration_rotate-z"), 1u);
  EXPECT_EQ(figures["mag_through_calibration_rotate-z"], 0.0);
}

// The magnetometer calibrated with the best method (its alignment from a wide-range
// accelerometer run); the solution becomes the application's parameters.
void calibrate_magnetometer_best(const CalibrationScript& script) {
  script.ok("calibration.start", {{"sensor", "wrAccel"}});
  script.accel_faces("wrAccel");
  script.ok("calibration.start", {{"sensor", "mag"}});
  script.mag_rotation();
  const json mag = script.call("calibration.solve", {{"sensor", "mag"}, {"method", "best"}});
  ASSERT_TRUE(mag.contains("result")) << mag.dump().substr(0, 600);
}

// The magnetometer calibrated first: its solution (now the application's parameters) is what
// the gyroscope solve measures the turn about the vertical through, and it still meets the
// target against the truth.
TEST(CalibrationService, AMagnetometerCalibratedFirstMeasuresTheVerticalTurn) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const CalibrationScript script = h.script(c, 0);
  calibrate_magnetometer_best(script);
  if (::testing::Test::HasFatalFailure()) return;
  const json app = h.ok(c, "params.get", {{"device", h.ids[0]}, {"source", "app"}, {"sensor", "mag"}});
  ASSERT_EQ(app["sensors"].size(), 1u) << app.dump();
  EXPECT_EQ(app["sensors"][0]["origin"], "best");

  script.ok("calibration.start", {{"sensor", "gyro"}});
  script.gyro_steps({362, 358, 362});
  const json truth = script.control("truth " + script.index());
  const json r = script.call("calibration.solve", {{"sensor", "gyro"}, {"method", "best"}});
  ASSERT_TRUE(r.contains("result")) << r.dump().substr(0, 600);
  auto figures = quality_figures(r);
  EXPECT_EQ(figures["closure_source_rotate-z"], 2.0);
  EXPECT_EQ(figures["mag_through_calibration_rotate-z"], 1.0) << "the magnetometer's app parameters were not used";
  const auto est = shimmercal::formats::parameters_from_json(r["result"]["solution"]["parameters"]);
  ASSERT_TRUE(est);
  const auto tru = CalibrationScript::truth_of(truth, "gyro", r["result"]["range_code"].get<int>());
  const shimmercal::Mat3 e = est->gain_matrix().inverse() * tru.gain_matrix();
  const double z_scale_pct = std::abs(e.col(2).norm() - 1.0) * 100.0;
  std::printf("gyro after mag, turn about the vertical 2 deg off: z scale error %.4f %% (closure %.3f deg)\n",
              z_scale_pct, figures["closure_rotate-z_deg"]);
  EXPECT_LE(z_scale_pct, 0.1);
}

// The magnetometer calibration stored on the device is used when the application has none:
// calibrated and written to the device here, then a second calibration service with an empty
// state directory (a daemon started afresh on the same device) solves the gyroscope run.
TEST(CalibrationService, AMagnetometerCalibrationStoredOnTheDeviceMeasuresTheVerticalTurn) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const CalibrationScript script = h.script(c, 0);
  calibrate_magnetometer_best(script);
  if (::testing::Test::HasFatalFailure()) return;
  const json w = h.ok(c, "params.writeToDevice", {{"device", h.ids[0]}, {"sensors", {"mag"}}});
  ASSERT_EQ(w["written"].size(), 1u) << w.dump();

  shimmercal::calibrations::CalibrationOptions fresh_options;
  fresh_options.state_dir = (h.sim.dir / "fresh-state").string();
  auto fresh = std::make_unique<shimmercal::calibrations::CalibrationManager>(
      h.io.get_executor(), *h.manager, fresh_options, [](std::string_view, json) {}, &h.history);
  api::MethodTable table;
  api::register_calibration_methods(table, *fresh);
  api::Dispatcher dispatcher(table, api::Limits{});
  auto call = [&](const std::string& method, const json& params) -> json {
    const json request = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}};
    auto p = std::make_shared<std::promise<std::string>>();
    dispatcher.handle(request.dump(), c, [p](api::Reply r) { p->set_value(r.text); });
    auto f = p->get_future();
    if (f.wait_for(60s) != std::future_status::ready) return {{"error", {{"data", {{"code", "testTimeout"}}}}}};
    return json::parse(f.get());
  };
  const CalibrationScript afresh(call, [&h](const std::string& line) { return h.sim.control(line); }, h.ids[0], 0);
  afresh.ok("calibration.start", {{"sensor", "gyro"}});
  afresh.gyro_steps({362, 358, 362});
  const json r = afresh.call("calibration.solve", {{"sensor", "gyro"}, {"method", "best"}});
  fresh->shutdown();
  ASSERT_TRUE(r.contains("result")) << r.dump().substr(0, 600);
  auto figures = quality_figures(r);
  EXPECT_EQ(figures["closure_source_rotate-z"], 2.0);
  EXPECT_EQ(figures["mag_through_calibration_rotate-z"], 1.0) << "the device's magnetometer calibration was not used";
}

// The same for a Shimmer2r (one accelerometer, 12-bit ADC).
TEST(CalibrationService, Shimmer2rEverySensorMatchesTheTruth) {
  Harness h({"shimmer2r-bts12"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  h.script(c, 0).shimmer2r_every_sensor("Shimmer2r");
}

// Steps in any order and repeated; each mistake gives its own error, never a solution.
TEST(CalibrationService, EachMistakeHasItsOwnError) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const std::string dev = h.ids[0];
  h.ok(c, "calibration.start", {{"device", dev}, {"sensor", "lnAccel"}});

  // Steps in any order, repeated: y- first, then x+ twice.
  const CalibrationScript script = h.script(c, 0);
  for (const char* f : {"y-", "x+", "x+"}) EXPECT_TRUE(script.face("lnAccel", f).contains("result")) << f;
  // Solving now: the faces still missing are named.
  json r = h.call(c, "calibration.solve", {{"device", dev}, {"sensor", "lnAccel"}, {"method", "shimmer"}});
  EXPECT_EQ(Harness::error_code(r), "missingFace") << r.dump();

  // Wrong face: z+ is up while x- is asked for; the error names the face that is up.
  script.motion("lnAccel").move("face 0 z+");
  r = h.call(c, "calibration.beginStep", {{"device", dev}, {"sensor", "lnAccel"}, {"step", "x-"}});
  EXPECT_EQ(Harness::error_code(r), "wrongFace") << r.dump();
  EXPECT_NE(r["error"]["message"].get<std::string>().find("z+"), std::string::npos) << r.dump();

  // Motion during a static step: deviceMoved after the settle timeout (30 s of device time).
  // The motion is ten turns in 50 s about x, horizontal with z+ up: never still (gravity turns
  // through the case all the time) and never x- up, so no window can be captured, wrong face
  // or not, and the turn outlasts the timeout. A random tumble would not do: it has moments
  // the detector rightly calls still, and its end cannot be told from them.
  const auto lnaccel = script.motion("lnAccel");
  const double turning_from_s = lnaccel.begin("turn 0 x 3600 50");
  lnaccel.await_start(turning_from_s, "the long turn");
  r = h.call(c, "calibration.beginStep", {{"device", dev}, {"sensor", "lnAccel"}, {"step", "x-"}});
  EXPECT_EQ(Harness::error_code(r), "deviceMoved") << r.dump();
  EXPECT_FALSE(r["error"]["data"].value("hint", "").empty());
  lnaccel.await_end(turning_from_s, "the long turn");  // before the next run begins

  // The completed steps survived the failures (a repeat is kept; the solver uses the latest).
  json s = h.ok(c, "calibration.status", {{"device", dev}, {"sensor", "lnAccel"}});
  ASSERT_EQ(s["completed_steps"].size(), 3u) << s.dump().substr(0, 300);
  EXPECT_EQ(s["completed_steps"][0]["step"], "y-");
  EXPECT_EQ(s["completed_steps"][2]["step"], "x+");

  // Gyroscope: a half turn is refused at endStep with its own code.
  h.ok(c, "calibration.start", {{"device", dev}, {"sensor", "gyro"}});
  h.ok(c, "calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  script.motion("gyro").move("turn 0 x 180 3");
  r = h.call(c, "calibration.endStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  EXPECT_EQ(Harness::error_code(r), "insufficientRotation") << r.dump() << "\n" << h.trail();

  // Magnetometer turned about z only (yaw): refused, never a solution.
  h.ok(c, "calibration.start", {{"device", dev}, {"sensor", "mag"}});
  script.motion("mag").move("face 0 z+");
  h.ok(c, "calibration.beginStep", {{"device", dev}, {"sensor", "mag"}, {"step", "rotate-xyz"}});
  script.motion("mag").move("turn 0 z 720 12");
  r = h.call(c, "calibration.endStep", {{"device", dev}, {"sensor", "mag"}, {"step", "rotate-xyz"}});
  EXPECT_EQ(Harness::error_code(r), "poorCoverage") << r.dump() << "\n" << h.trail();
  r = h.call(c, "calibration.solve", {{"device", dev}, {"sensor", "mag"}});
  EXPECT_TRUE(r.contains("error")) << r.dump();

  // Unknown run, unknown step.
  EXPECT_EQ(Harness::error_code(h.call(c, "calibration.status", {{"device", dev}, {"sensor", "wrAccel"}})),
            "runNotFound");
  EXPECT_EQ(Harness::error_code(
                h.call(c, "calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "x+"}})),
            "unknownStep");
  // Manual entry is validated.
  r = h.call(c, "params.set",
             {{"device", dev},
              {"sensor", "gyro"},
              {"parameters", {{"offset", {0, 0, 0}}, {"sensitivity", {65.5, 0, 65.5}}, {"alignment", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}}}});
  EXPECT_EQ(Harness::error_code(r), "invalidParameters") << r.dump();
  r = h.call(c, "params.set",
             {{"device", dev},
              {"sensor", "gyro"},
              {"range", 1000},
              {"parameters", {{"offset", {1, 2, 3}}, {"sensitivity", {32.8, 32.8, 32.8}}, {"alignment", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}}}});
  ASSERT_TRUE(r.contains("result")) << r.dump();
  EXPECT_EQ(r["result"]["sensors"][0]["origin"], "manual");
  // No event carried a NaN (nlohmann writes them as null; figures never are).
  std::lock_guard lock(h.events_mutex);
  for (const auto& e : h.events) EXPECT_EQ(e.dump().find("null"), std::string::npos) << e.dump().substr(0, 300);
}

TEST(CalibrationService, FourDevicesFourClientsAndNoForeignSteps) {
  Harness h({"shimmer3-ls016", "shimmer3-ls1", "shimmer3-bts07", "shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  std::vector<std::shared_ptr<TestClient>> clients;
  for (std::size_t i = 0; i < 4; ++i) {
    ASSERT_TRUE(h.connected.at(i)) << i;
    clients.push_back(std::make_shared<TestClient>(i + 1));
    h.ok(clients[i], "calibration.start", {{"device", h.ids[i]}, {"sensor", "lnAccel"}});
  }
  // Another client can read a run but not step it.
  EXPECT_TRUE(h.call(clients[1], "calibration.status", {{"device", h.ids[0]}, {"sensor", "lnAccel"}})
                  .contains("result"));
  json r = h.call(clients[1], "calibration.beginStep", {{"device", h.ids[0]}, {"sensor", "lnAccel"}, {"step", "z+"}});
  EXPECT_EQ(Harness::error_code(r), "deviceBusy") << r.dump();
  EXPECT_EQ(Harness::error_code(h.call(clients[1], "calibration.abort", {{"device", h.ids[0]}, {"sensor", "lnAccel"}})),
            "deviceBusy");

  std::vector<std::thread> workers;
  std::vector<double> errors(4, -1);
  for (std::size_t i = 0; i < 4; ++i) {
    workers.emplace_back([&, i] {
      const CalibrationScript script = h.script(clients[i], i);
      script.accel_faces("lnAccel");
      errors[i] = script.solve_both("lnAccel").shimmer;
    });
  }
  for (auto& w : workers) w.join();
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_GE(errors[i], 0) << i;
    EXPECT_LT(errors[i], 0.3) << i;
  }
}

TEST(CalibrationService, LinkDropFailsTheStepAndTheRunGoesOn) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const std::string dev = h.ids[0];
  h.ok(c, "calibration.start", {{"device", dev}, {"sensor", "gyro"}});
  ASSERT_TRUE(h.call(c, "calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "stationary"}})
                  .contains("result"));

  // A turn in progress when the link drops: that step fails with linkLost.
  h.ok(c, "calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  h.sim.control("fault 0 drop");
  json s = h.script(c, 0).settle("gyro");
  bool lost = false;
  {
    std::lock_guard lock(h.events_mutex);
    for (const auto& e : h.events)
      if (e["type"] == "stepFailed" && e["step"] == "rotate-x" && e["error"]["code"] == "linkLost") lost = true;
  }
  EXPECT_TRUE(lost);

  // The device reconnects by itself and streams again; the completed step is still there and
  // the turn can be done again.
  for (int i = 0; i < 200; ++i) {
    s = h.ok(c, "calibration.status", {{"device", dev}, {"sensor", "gyro"}});
    if (s["link"] == "streaming") break;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_EQ(s["link"], "streaming") << s.dump().substr(0, 300);
  ASSERT_EQ(s["completed_steps"].size(), 1u);
  EXPECT_EQ(s["completed_steps"][0]["step"], "stationary");
  h.ok(c, "calibration.beginStep", {{"device", dev}, {"sensor", "gyro"}, {"step", "rotate-x"}});
  h.sim.control("turn 0 x 360 4");
  EXPECT_EQ(CalibrationScript::last_completed(h.script(c, 0).settle("gyro")), "rotate-x");
}

// A calibration call that fails leaves the device as free as it was: calibration.start of a
// sensor the Shimmer2r lacks is sensorNotAvailable and takes no lease, so another client may
// start a run; a failing call of the holder keeps the lease it already had.
TEST(CalibrationService, AFailedCallTakesNoLease) {
  Harness h({"shimmer2r-bts12"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected[0]);
  const auto first = std::make_shared<TestClient>(1), second = std::make_shared<TestClient>(2);
  const json r = h.call(first, "calibration.start", {{"device", h.ids[0]}, {"sensor", "wrAccel"}});
  EXPECT_EQ(Harness::error_code(r), "sensorNotAvailable") << r.dump();
  EXPECT_FALSE(h.manager->get(h.ids[0])->lease);
  h.ok(second, "calibration.start", {{"device", h.ids[0]}, {"sensor", "lnAccel"}});
  const json again = h.call(second, "calibration.start", {{"device", h.ids[0]}, {"sensor", "wrAccel"}});
  EXPECT_EQ(Harness::error_code(again), "sensorNotAvailable") << again.dump();
  ASSERT_TRUE(h.manager->get(h.ids[0])->lease);
  EXPECT_EQ(h.manager->get(h.ids[0])->lease->client_id, 2u);
  const json busy = h.call(first, "calibration.start", {{"device", h.ids[0]}, {"sensor", "lnAccel"}});
  EXPECT_EQ(Harness::error_code(busy), "deviceBusy") << busy.dump();
}

TEST(CalibrationService, RangeChangeAbortsTheRun) {
  Harness h({"shimmer3-ls016"});
  ASSERT_TRUE(h.sim.ready);
  ASSERT_TRUE(h.connected.at(0));
  auto c = std::make_shared<TestClient>(1);
  const std::string dev = h.ids[0];
  h.ok(c, "calibration.start", {{"device", dev}, {"sensor", "gyro"}});
  api::ConfigureRequest req;
  req.gyro_range = api::RangeRequest{1000.0, std::nullopt};
  auto p = std::make_shared<std::promise<bool>>();
  h.manager->configure(dev, req, api::Caller::internal(),
                       [p](shimmercal::Result<api::DeviceSnapshot> r) { p->set_value(bool(r)); });
  auto f = p->get_future();
  ASSERT_EQ(f.wait_for(30s), std::future_status::ready);
  ASSERT_TRUE(f.get());
  json status;
  for (int i = 0; i < 100; ++i) {
    status = h.call(c, "calibration.status", {{"device", dev}, {"sensor", "gyro"}});
    if (Harness::error_code(status) == "runNotFound") break;
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(Harness::error_code(status), "runNotFound");
  std::lock_guard lock(h.events_mutex);
  bool aborted = false;
  for (const auto& e : h.events)
    if (e["type"] == "runAborted" && e["error"]["code"] == "rangeChanged") aborted = true;
  EXPECT_TRUE(aborted);
}

}  // namespace
