// Guided calibration through the real shimmercald, with emulated devices (--simulate,
// --simulate-fast) moved through the daemon's emulator control port:
// - a Shimmer3's low-noise accelerometer over plain HTTP (one connection per call, as a curl
//   script or a lab robot does it), solved with both methods, compared with the emulator's
//   ground truth, written to the device with read-back, and the run's errors over HTTP;
// - calls on fresh connections, each changing the device, never refused by their own
//   previous connection's lease;
// - every sensor of a Shimmer2r over HTTP against the truth, best at least as good;
// - four devices calibrated at once by four WebSocket clients, none able to step another's run.
#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <thread>

#include "calibration_script.hpp"
#include "control_client.hpp"
#include "core/formats/solution_json.hpp"
#include "core/protocol/calibration_block.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/random.hpp"
#include "daemon_process.hpp"
#include "rpc_client.hpp"

namespace shimmercal::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using sensors::SensorKind;

// A wait-idle replies when the emulator's queued motion is done (a 90 s tumble at most, sped
// up by --simulate-fast).
constexpr auto kControlTimeout = 120s;

class CalibrationOverHttp : public ::testing::Test {
 protected:
  // shimmercald with one emulated device per profile (sim-1, sim-2, ...).
  void start(const std::vector<std::string>& profiles) {
    std::string list;
    for (const auto& p : profiles) list += (list.empty() ? "" : ",") + p;
    daemon_ = std::make_unique<DaemonProcess>(std::vector<std::string>{
        "--simulate", std::to_string(profiles.size()), "--simulate-profiles", list, "--simulate-fast",
        "--simulate-control-port", "0", "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
    control_port_ = daemon_->emulator_control_port();
    ASSERT_NE(control_port_, 0) << daemon_->log();
    control_ = std::make_unique<ControlClient>(control_port_);
  }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::cerr << daemon_->log().substr(daemon_->log().size() > 20000 ? daemon_->log().size() - 20000 : 0);
  }

  // One JSON-RPC call over its own HTTP connection, as a loopback curl script does. No retry:
  // a call never finds the device held by its own previous connection (the lease ends before
  // that connection's last reply is written).
  json call(const std::string& method, json params) {
    const HttpReply r = rpc_post(
        daemon_->port(), json{{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}},
        {{"Connection", "close"}});
    EXPECT_EQ(r.status, 200u) << method << ": " << r.ec.message() << " " << r.body.substr(0, 300)
                              << (daemon_->wait_exit(0ms) ? " (the daemon exited)" : "");
    return r.json_body();
  }
  json ok(const std::string& method, json params) {
    json r = call(method, params);
    EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << " -> " << r.dump().substr(0, 600);
    return r.value("result", json{});
  }
  json control(const std::string& line) {
    std::lock_guard lock(control_mutex_);
    return control_->command(line, kControlTimeout);
  }
  // The calibration script of emulated device `index` over plain HTTP.
  CalibrationScript script(int index) {
    return {[this](const std::string& method, const json& params) { return call(method, params); },
            [this](const std::string& line) { return control(line); }, "sim-" + std::to_string(index + 1), index};
  }

  uint16_t control_port_ = 0;
  std::unique_ptr<DaemonProcess> daemon_;
  std::mutex control_mutex_;
  std::unique_ptr<ControlClient> control_;
  int id_ = 0;
};

TEST_F(CalibrationOverHttp, SixFacesSolvedWrittenAndCheckedAgainstTheTruth) {
  start({"shimmer3-ls016"});
  const CalibrationScript s = script(0);
  ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
  ASSERT_EQ(s.ok("device.startStreaming", json::object())["state"], "streaming");
  ASSERT_TRUE(s.ok("calibration.start", {{"sensor", "lnAccel"}}).is_object());

  // A wrong face: the device lies z+ up while x+ is asked for; the error names the face up.
  s.motion("lnAccel").move("face 0 z+");
  json wrong = s.call("calibration.beginStep", {{"sensor", "lnAccel"}, {"step", "x+"}, {"timeout_s", 30}});
  ASSERT_TRUE(wrong.contains("error")) << wrong.dump();
  EXPECT_EQ(wrong["error"]["data"]["code"], "wrongFace") << wrong.dump();
  EXPECT_NE(wrong["error"]["message"].get<std::string>().find("z+"), std::string::npos) << wrong.dump();

  // The faces in a shuffled order, one re-done; each beginStep returns when its step ends.
  for (const std::string f : {"z+", "x-", "y+", "x+", "z-", "y-", "x-"}) {
    s.motion("lnAccel").move("face 0 " + f);
    const json step = s.ok("calibration.beginStep", {{"sensor", "lnAccel"}, {"step", f}, {"timeout_s", 60}});
    EXPECT_TRUE(step.value("completed", false)) << f << ": " << step.dump().substr(0, 400);
  }

  const json truth = control("truth 0");
  const auto true_params = CalibrationScript::truth_of(truth, "lnAccel", 0);
  sim::Rng rng(11);
  for (const std::string method : {"best", "shimmer"}) {
    const json r = s.ok("calibration.solve", {{"sensor", "lnAccel"}, {"method", method}});
    ASSERT_TRUE(r.contains("solution")) << r.dump().substr(0, 400);
    EXPECT_EQ(r["solution"].dump().find("null"), std::string::npos) << r["solution"].dump();
    auto est = formats::parameters_from_json(r["solution"]["parameters"]);
    ASSERT_TRUE(est);
    const double err = sim::vector_errors(*est, true_params, 1.0, 200, rng, false).norm_pct.rms;
    // calibration.md: faces placed exactly, the Shimmer method is at the noise floor (<< 0.3 %).
    EXPECT_LT(err, 0.3) << method;
  }

  // The last solve (shimmer) is the app's; it differs from the device until written.
  json app = s.ok("params.get", {{"sensor", "lnAccel"}, {"source", "app"}});
  ASSERT_EQ(app["sensors"].size(), 1u) << app.dump();
  EXPECT_EQ(app["sensors"][0]["origin"], "shimmer") << app.dump();
  EXPECT_TRUE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();
  const json written = s.ok("params.writeToDevice", {{"sensors", {"lnAccel"}}});
  EXPECT_EQ(written["written"].size(), 1u) << written.dump();
  app = s.ok("params.get", {{"sensor", "lnAccel"}, {"source", "app"}});
  EXPECT_FALSE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();

  // What the device holds, read back, against the emulator's truth (not the solved values):
  // the joint choice of its integers, within 1.5 times the format's floor (the same lattice
  // searched widely, docs/calibration.md) plus the solution's own error, and below 0.15 % of g.
  ASSERT_EQ(written["written"].size(), 1u);
  const json& report = written["written"][0];
  ASSERT_TRUE(report.contains("as_stored")) << report.dump();
  EXPECT_LT(report["as_stored"]["norm_error_rms_pct"].get<double>(), 0.15) << report.dump();
  EXPECT_TRUE(report["warnings"].is_array()) << report.dump();
  const auto solved = formats::parameters_from_json(app["sensors"][0]["parameters"]);
  const auto held = formats::parameters_from_json(
      s.ok("params.get", {{"sensor", "lnAccel"}, {"source", "device"}})["sensors"][0]["parameters"]);
  ASSERT_TRUE(solved && held);
  const auto chosen = protocol::as_stored_on_device(*solved, SensorKind::LnAccel, sensors::Hardware::Shimmer3, "m/s^2");
  ASSERT_TRUE(chosen);
  EXPECT_TRUE(*chosen == *held) << "the device holds what the chooser gives";
  const auto floor = protocol::choose_device_representation(
      *solved, SensorKind::LnAccel, sensors::Hardware::Shimmer3, kStandardGravity,
      {.min_row_length = 0.4, .candidates_per_row = 32});
  const auto rounded = protocol::rounded_to_device_format(*solved, SensorKind::LnAccel, sensors::Hardware::Shimmer3);
  ASSERT_TRUE(floor && rounded);
  const auto against_truth = [&](const calibration::CalibrationParameters& p) {
    sim::Rng directions(3);
    return sim::vector_errors(p, true_params, kStandardGravity, 1000, directions).norm_pct.rms;
  };
  const double held_pct = against_truth(*held), floor_pct = against_truth(floor->parameters),
               solved_pct = against_truth(*solved), rounded_pct = against_truth(*rounded);
  std::printf("lnAccel against the truth, %% of g RMS: solved %.4f, on the device %.4f, floor %.4f, per-number "
              "rounding %.4f\n",
              solved_pct, held_pct, floor_pct, rounded_pct);
  EXPECT_LT(held_pct, 0.15);
  EXPECT_LE(held_pct, 1.5 * floor_pct + solved_pct);

  // A device that holds each number rounded alone does not hold the best representation.
  if (!(*rounded == *held)) {
    s.ok("params.writeToDevice", {{"sensor", "lnAccel"}, {"parameters", formats::parameters_to_json(*rounded)}});
    app = s.ok("params.get", {{"sensor", "lnAccel"}, {"source", "app"}});
    EXPECT_TRUE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();
    s.ok("params.writeToDevice", {{"sensors", {"lnAccel"}}});
    app = s.ok("params.get", {{"sensor", "lnAccel"}, {"source", "app"}});
    EXPECT_FALSE(app["sensors"][0]["differs_from_device"].get<bool>()) << app.dump();
  }

  // Both solves are in the history, re-solvable side by side.
  const json history = ok("history.list", {{"device", "sim-1"}});
  ASSERT_GE(history["entries"].size(), 2u) << history.dump().substr(0, 400);
  const json resolved = ok("history.resolve", {{"id", history["entries"][0]["id"]}, {"method", "both"}});
  EXPECT_TRUE(resolved.is_object()) << resolved.dump().substr(0, 400);
}

// Two calibrations of the same sensor: the second's drift is against the first (a lab's
// repeatability figure), small for a device that did not change; history.get says the same.
TEST_F(CalibrationOverHttp, TheSecondCalibrationComparesWithTheFirst) {
  start({"shimmer3-ls016"});
  const CalibrationScript s = script(0);
  ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
  ASSERT_EQ(s.ok("device.startStreaming", json::object())["state"], "streaming");
  std::vector<json> solved;
  for (int take = 0; take < 2; ++take) {
    ASSERT_TRUE(s.ok("calibration.start", {{"sensor", "lnAccel"}}).is_object());
    s.accel_faces("lnAccel");
    solved.push_back(s.ok("calibration.solve", {{"sensor", "lnAccel"}, {"method", "best"}}));
    ASSERT_TRUE(solved.back().contains("history_id")) << solved.back().dump().substr(0, 400);
  }
  EXPECT_TRUE(solved[0].contains("drift"));
  EXPECT_TRUE(solved[0]["drift"].is_null()) << solved[0]["drift"].dump();
  const json drift = solved[1]["drift"];
  ASSERT_TRUE(drift.is_object()) << solved[1].dump().substr(0, 600);
  EXPECT_EQ(drift["previous"]["history_id"], solved[0]["history_id"]);
  EXPECT_EQ(drift["previous"]["method"], "best");
  EXPECT_EQ(drift["offset"]["unit"], "m/s^2");
  EXPECT_LT(drift["offset"]["norm"].get<double>(), 0.05) << drift.dump();
  EXPECT_LT(drift["sensitivity_percent"]["max_abs"].get<double>(), 0.5) << drift.dump();
  EXPECT_LT(drift["alignment_deg"]["rotation"].get<double>(), 0.5) << drift.dump();
  EXPECT_TRUE(drift["exceeds_uncertainty"].is_boolean()) << drift.dump();  // best estimates its uncertainty
  EXPECT_EQ(ok("history.get", {{"id", solved[1]["history_id"]}})["drift"], drift);

  // The Shimmer method on the second run: no earlier Shimmer calibration, so the first run's
  // best estimate (not the second run's: the same recording is no calibration of its own);
  // no uncertainty, so "exceeds" is unknown.
  const json shimmer = s.ok("calibration.solve", {{"sensor", "lnAccel"}, {"method", "shimmer"}});
  ASSERT_TRUE(shimmer["drift"].is_object()) << shimmer.dump().substr(0, 600);
  EXPECT_EQ(shimmer["drift"]["previous"]["history_id"], solved[0]["history_id"]);
  EXPECT_TRUE(shimmer["drift"]["exceeds_uncertainty"].is_null()) << shimmer["drift"].dump();

  // The run's status keeps the last result of each method, as replied: a client that comes
  // back (a reloaded dashboard) shows both solutions again.
  const json status = s.ok("calibration.status", {{"sensor", "lnAccel"}});
  ASSERT_TRUE(status.contains("solutions")) << status.dump().substr(0, 400);
  EXPECT_EQ(status["solutions"]["shimmer"], shimmer);
  EXPECT_EQ(status["solutions"]["best"], solved[1]);
}

// Step "face" as the dashboard uses it: whichever face is up among those not captured yet
// (faces = pending_steps), recorded under the face's name; on an edge between two faces it
// waits and says so, and captures the face the device is then laid on.
TEST_F(CalibrationOverHttp, FaceStepCapturesWhicheverFaceIsUp) {
  start({"shimmer3-ls016"});
  const CalibrationScript s = script(0);
  ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
  const json started = s.ok("calibration.start", {{"sensor", "wrAccel"}});
  // Before the run's detector has seen a window, `still` says nothing, and judged says so.
  EXPECT_FALSE(started["motion"]["judged"].get<bool>()) << started.dump().substr(0, 400);

  s.motion("wrAccel").move("pose 0 45 0 0");  // 45 deg between z+ and y-
  EXPECT_TRUE(s.status("wrAccel")["motion"]["judged"].get<bool>());
  const json begun = s.ok("calibration.beginStep", {{"sensor", "wrAccel"}, {"step", "face"}, {"wait", false}});
  EXPECT_EQ(begun["step"], "face") << begun.dump();
  json st;
  for (int i = 0; i < 200; ++i) {
    st = s.status("wrAccel");
    if (st.contains("active_step") && st["active_step"].value("message", "") == "lay the device flat on one face") break;
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(st.contains("active_step")) << st.dump().substr(0, 600);
  EXPECT_EQ(st["active_step"]["step"], "face");
  EXPECT_EQ(st["active_step"].value("message", ""), "lay the device flat on one face") << st.dump().substr(0, 600);
  s.motion("wrAccel").move("face 0 y-");
  st = s.settle("wrAccel");
  ASSERT_EQ(st["completed_steps"].size(), 1u) << st.dump().substr(0, 600);
  EXPECT_EQ(st["completed_steps"][0]["step"], "y-");
  EXPECT_EQ(st["completed_steps"][0]["requested"], "face");

  for (const std::string f : {"z-", "x+", "y+", "x-", "z+"}) {
    s.motion("wrAccel").move("face 0 " + f);
    const json pending = s.status("wrAccel")["pending_steps"];
    const json r = s.ok("calibration.beginStep",
                        {{"sensor", "wrAccel"}, {"step", "face"}, {"faces", pending}, {"timeout_s", 60}});
    EXPECT_EQ(r.value("step", ""), f) << r.dump().substr(0, 400);
    EXPECT_EQ(r.value("requested", ""), "face") << r.dump().substr(0, 400);
    EXPECT_EQ(r["summary"].value("step", ""), f);
  }
  EXPECT_TRUE(s.status("wrAccel")["pending_steps"].empty());
  const json solved = s.ok("calibration.solve", {{"sensor", "wrAccel"}, {"method", "shimmer"}});
  EXPECT_TRUE(solved.contains("solution")) << solved.dump().substr(0, 400);
  // faces belong to step face only.
  EXPECT_EQ(CalibrationScript::error_code(
                s.call("calibration.beginStep", {{"sensor", "wrAccel"}, {"step", "x+"}, {"faces", {"x+"}}})),
            "invalidParams");
}

// A loopback connection opened before it is needed, so that a call can follow the previous
// call's reply within microseconds, as the next request of a fast script may.
class PreparedConnection {
 public:
  explicit PreparedConnection(uint16_t port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    const timeval timeout{10, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    const int one = 1;
    ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~PreparedConnection() { ::close(fd_); }
  PreparedConnection(const PreparedConnection&) = delete;
  PreparedConnection& operator=(const PreparedConnection&) = delete;

  // POST /rpc with Connection: close; returns the body as soon as all of it has arrived (by
  // its Content-Length), without waiting for the server to close. Null on any failure.
  json call(const json& request) {
    if (!connected_) return nullptr;
    const std::string body = request.dump();
    const std::string text = "POST /rpc HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                             "Connection: close\r\nContent-Length: " +
                             std::to_string(body.size()) + "\r\n\r\n" + body;
    if (::send(fd_, text.data(), text.size(), MSG_NOSIGNAL) != ssize_t(text.size())) return nullptr;
    std::string in;
    std::size_t header_end = std::string::npos, length = 0;
    while (header_end == std::string::npos || in.size() < header_end + length) {
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return nullptr;
      in.append(buf, std::size_t(n));
      if (header_end == std::string::npos && (header_end = in.find("\r\n\r\n")) != std::string::npos) {
        std::string head = in.substr(0, header_end);
        for (auto& c : head) c = char(std::tolower(static_cast<unsigned char>(c)));
        const auto at = head.find("content-length:");
        if (at == std::string::npos) return nullptr;
        length = std::stoul(head.substr(at + 15));
        header_end += 4;
      }
    }
    return json::parse(in.substr(header_end, length), nullptr, false);
  }

 private:
  int fd_;
  bool connected_ = false;
};

// Quick calls, each on a fresh connection and each changing the device (streaming, runs), the
// next one sent the moment the previous reply is complete: none finds the device still held by
// the previous call's connection. Before the lease ended ahead of the last reply, about one in
// a few hundred such calls got deviceBusy naming the previous connection.
TEST_F(CalibrationOverHttp, CallsOnFreshConnectionsNeverFindTheirOwnOldLease) {
  start({"shimmer3-ls016"});
  ASSERT_EQ(ok("device.connect", {{"device", "sim-1"}})["state"], "connected");
  ASSERT_EQ(ok("device.startStreaming", {{"device", "sim-1"}})["state"], "streaming");
  const std::vector<std::pair<std::string, json>> cycle = {
      {"device.stopStreaming", {{"device", "sim-1"}}},
      {"calibration.start", {{"device", "sim-1"}, {"sensor", "lnAccel"}}},  // starts streaming again
      {"calibration.abort", {{"device", "sim-1"}, {"sensor", "lnAccel"}}},
  };
  int calls = 0, busy = 0;
  std::string first_busy;
  auto next = std::make_unique<PreparedConnection>(daemon_->port());
  const auto t0 = std::chrono::steady_clock::now();
  // 45 calls: each takes a device command (~0.2 s); without the fix about 1 call in 6 was
  // refused, so a regression shows in practically every run.
  for (int round = 0; round < 15; ++round) {
    for (const auto& [method, params] : cycle) {
      auto connection = std::move(next);
      next = std::make_unique<PreparedConnection>(daemon_->port());
      const json r =
          connection->call(json{{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}});
      ++calls;
      ASSERT_TRUE(r.is_object()) << method << ": no reply";
      if (CalibrationScript::error_code(r) == "deviceBusy") {
        if (busy++ == 0) first_busy = method + ": " + r.dump();
        continue;
      }
      EXPECT_TRUE(r.contains("result")) << method << " -> " << r.dump().substr(0, 400);
    }
  }
  std::printf("%d calls on fresh connections in %.1f s\n", calls,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_EQ(busy, 0) << busy << " of " << calls << " calls refused; the first: " << first_busy;
}

// Every sensor of a Shimmer2r over HTTP (one accelerometer, 12-bit ADC), against the truth;
// the magnetometer rotation ends by itself (the daemon's default acceptance rule).
TEST_F(CalibrationOverHttp, Shimmer2rEverySensorMatchesTheTruth) {
  start({"shimmer2r-bts12"});
  const CalibrationScript s = script(0);
  ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
  s.shimmer2r_every_sensor("Shimmer2r over HTTP");
}

// Four devices, four WebSocket clients (each holding its own connection and so its own
// leases), calibrating at once; a client cannot step or abort another client's run.
TEST_F(CalibrationOverHttp, FourDevicesFourClientsAndNoForeignSteps) {
  start({"shimmer3-ls016", "shimmer3-ls1", "shimmer3-bts07", "shimmer3-ls016"});
  struct Client {
    WsClient ws;
    std::unique_ptr<ControlClient> control;
    int next_id = 0;
    json call(const std::string& method, const json& params) {
      json r = ws.call(WsClient::request(++next_id, method, params), 130s);
      return r.is_object() ? r : json{{"error", {{"data", {{"code", "testTimeout"}}}}}};
    }
  };
  std::vector<std::unique_ptr<Client>> clients;
  std::vector<CalibrationScript> scripts;
  scripts.reserve(4);  // a script's motion() refers to it
  for (int i = 0; i < 4; ++i) {
    auto c = std::make_unique<Client>();
    ASSERT_FALSE(c->ws.connect(daemon_->port()).ec) << i;
    c->control = std::make_unique<ControlClient>(control_port_);
    Client* raw = c.get();
    scripts.emplace_back([raw](const std::string& m, const json& p) { return raw->call(m, p); },
                         [raw](const std::string& line) { return raw->control->command(line, kControlTimeout); },
                         "sim-" + std::to_string(i + 1), i);
    clients.push_back(std::move(c));
    ASSERT_EQ(scripts[std::size_t(i)].ok("device.connect", json::object())["state"], "connected") << i;
    scripts[std::size_t(i)].ok("calibration.start", {{"sensor", "lnAccel"}});
  }
  // Client 2 can read client 1's run but not step or abort it.
  auto foreign = [&](const std::string& method, json params) {
    params["device"] = "sim-1";
    return clients[1]->call(method, params);
  };
  EXPECT_TRUE(foreign("calibration.status", {{"sensor", "lnAccel"}}).contains("result"));
  EXPECT_EQ(CalibrationScript::error_code(foreign("calibration.beginStep", {{"sensor", "lnAccel"}, {"step", "z+"}})),
            "deviceBusy");
  EXPECT_EQ(CalibrationScript::error_code(foreign("calibration.abort", {{"sensor", "lnAccel"}})), "deviceBusy");

  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::thread> workers;
  std::vector<double> errors(4, -1);
  for (std::size_t i = 0; i < 4; ++i) {
    workers.emplace_back([&, i] {
      scripts[i].accel_faces("lnAccel");
      errors[i] = scripts[i].solve_both("lnAccel").shimmer;
    });
  }
  for (auto& w : workers) w.join();
  std::printf("four devices' six faces and solves in %.1f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_GE(errors[i], 0) << i;
    EXPECT_LT(errors[i], 0.3) << i;
  }
}

}  // namespace
}  // namespace shimmercal::testing
