// Every host of a lab through one MQTT broker (docs/lab.md): real shimmercald processes with
// emulated devices, a private Mosquitto on a loopback port (config, password and ACL files
// written here), `shimmercal lab` and the lab's MQTT client.
// - two hosts listed by the CLI; a calibration on each host through MQTT RPC only, its
//   solution retained on the broker with its history id and quality figures;
// - a broker restart: both daemons reconnect and republish; SIGKILL: the last will turns the
//   host offline and the listing shows its devices unreachable;
// - refusals: no token, a wrong token (an error response), a client the ACL forbids to
//   publish (no response), a host without a token (RPC off: no response);
// - lab.hosts: host A lists host B's devices from the broker; B killed: offline, unreachable;
// - TLS: a broker verified by its CA; a host given another CA stays out;
// - a broker that stops reading (SIGSTOP): streaming over WebSocket and the HTTP API keep
//   their latency, and the drops are counted in /metrics.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include "api/schema.hpp"
#include "calibration_script.hpp"
#include "cli/mqtt_client.hpp"
#include "control_client.hpp"
#include "daemon_process.hpp"
#include "mosquitto_process.hpp"
#include "../support/shell_command.hpp"
#include "rpc_client.hpp"

namespace shimmercal::testing {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

const BrokerUser kDaemonUser{"daemon", "daemon-secret-1"};
const BrokerUser kLabUser{"lab", "lab-secret-2"};
const std::string kToken = "lab-token-0123456789abcdef";

// Daemons and lab scripts may do everything under the prefix; anonymous clients may only read
// it and use their own reply topic (%c: the client id), so their requests never reach a host.
const std::string kAcl =
    "topic read shimmercal/#\n"
    "pattern readwrite shimmercal/_reply/%c\n"
    "user daemon\n"
    "topic readwrite shimmercal/#\n"
    "user lab\n"
    "topic readwrite shimmercal/#\n";

using CliOutput = shimmercal::testing::CommandOutput;

CliOutput run_cli(const std::string& args) {
  return shimmercal::testing::run_shell(
      (std::filesystem::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal").string() + " " + args + " 2>&1");
}

uint64_t metric(const std::string& text, const std::string& series) {
  const auto at = text.find("\n" + series + " ");
  if (at == std::string::npos) return 0;
  return uint64_t(std::stod(text.substr(at + series.size() + 2)));
}

class LabOverMqtt : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!MosquittoProcess::available()) GTEST_SKIP() << "mosquitto is not installed (scripts/setup installs it)";
    broker_ = std::make_unique<MosquittoProcess>(std::vector<BrokerUser>{kDaemonUser, kLabUser}, kAcl);
    if (std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()).find("Tls") != std::string::npos) {
      if (find_program("openssl").empty()) GTEST_SKIP() << "openssl is not installed (scripts/setup installs it)";
      ASSERT_TRUE(broker_->use_tls());
    }
    ASSERT_TRUE(broker_->start()) << broker_->log();
    token_file_ = (broker_->dir() / "token").string();
    std::ofstream(token_file_) << kToken << "\n";
    ::chmod(token_file_.c_str(), 0600);
  }
  void TearDown() override {
    if (!HasFailure()) return;
    for (const auto& [name, d] : hosts_) {
      const std::string log = d->log();
      std::cerr << "---- " << name << "\n" << log.substr(log.size() > 8000 ? log.size() - 8000 : 0);
    }
    if (broker_) std::cerr << "---- broker\n" << broker_->log().substr(0, 6000);
  }

  struct HostOptions {
    int devices = 1;
    bool fast = true;
    bool token = true;
    std::vector<std::string> extra;
    std::string ca_file;  // mqtts: another CA than the broker's
  };
  DaemonProcess& start_host(const std::string& name, HostOptions o) {
    std::vector<std::string> args = {"--host-name", name, "--mqtt-url", broker_->url(), "--mqtt-credentials-file",
                                     broker_->credentials_file(kDaemonUser), "--mqtt-keepalive-s", "5",
                                     "--simulate", std::to_string(o.devices), "--simulate-profiles",
                                     "shimmer3-ls016", "--rate-limit-per-s", "1000", "--rate-limit-burst", "1000"};
    if (o.fast) args.push_back("--simulate-fast");
    if (broker_->url().starts_with("mqtts://")) {
      args.push_back("--mqtt-ca-file");
      args.push_back(o.ca_file.empty() ? broker_->ca_file() : o.ca_file);
    }
    if (o.token) {
      args.push_back("--token-file");
      args.push_back(token_file_);
    }
    args.push_back("--simulate-control-port");
    args.push_back("0");
    for (const auto& e : o.extra) args.push_back(e);
    auto d = std::make_unique<DaemonProcess>(args);
    EXPECT_TRUE(d->start()) << d->log();
    control_ports_[name] = d->emulator_control_port();
    EXPECT_NE(control_ports_[name], 0) << d->log();
    return *(hosts_[name] = std::move(d));
  }

  std::unique_ptr<cli::BrokerClient> client(const BrokerUser* user) {
    const bool tls = broker_->url().starts_with("mqtts://");
    auto o = cli::broker_options(broker_->url(), tls ? std::optional<std::string>(broker_->ca_file()) : std::nullopt,
                                 user ? std::optional<std::string>(broker_->credentials_file(*user)) : std::nullopt);
    EXPECT_TRUE(o);
    auto c = cli::BrokerClient::connect(*o);
    EXPECT_TRUE(c) << c.error().message;
    return c ? std::move(*c) : nullptr;
  }

  // The lab as a fresh client sees it from the retained topics.
  lab::LabView view() {
    lab::LabView v("shimmercal");
    auto c = client(&kLabUser);
    if (!c) return v;
    for (const std::string f : {"shimmercal/+/status", "shimmercal/+/devices/+", "shimmercal/+/solutions/+/+"})
      EXPECT_TRUE(c->subscribe(f));
    c->run_until([] { return false; }, 300ms);
    for (const auto& m : c->messages()) v.add(m.topic, m.payload);
    return v;
  }
  // Waits until `pred` holds for the lab's view.
  bool wait_view(const std::function<bool(const lab::LabView&)>& pred, std::chrono::seconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (pred(view())) return true;
      std::this_thread::sleep_for(200ms);
    }
    return false;
  }
  static bool online_with_devices(const lab::LabView& v, const std::string& host, std::size_t devices) {
    const auto it = v.hosts().find(host);
    return it != v.hosts().end() && it->second.online() && it->second.devices.size() == devices;
  }

  std::string metrics_of(const std::string& host) {
    const HttpReply r = http_request(hosts_[host]->port(), http::verb::get, "/metrics", "",
                                     {{"Authorization", "Bearer " + kToken}});
    return r.body;
  }
  std::string broker_args(const BrokerUser& user) {
    return "--mqtt " + broker_->url() + " --credentials-file " + broker_->credentials_file(user) +
           (broker_->url().starts_with("mqtts://") ? " --ca-file " + broker_->ca_file() : std::string());
  }

  std::unique_ptr<MosquittoProcess> broker_;
  std::string token_file_;
  std::map<std::string, std::unique_ptr<DaemonProcess>> hosts_;
  std::map<std::string, uint16_t> control_ports_;
};

TEST_F(LabOverMqtt, TwoHostsListedAndCalibratedThroughRpcOnly) {
  start_host("lab-a", {});
  start_host("lab-b", {});
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 1) && online_with_devices(v, "lab-b", 1); }, 20s));

  const CliOutput listing = run_cli("lab " + broker_args(kLabUser));
  EXPECT_EQ(listing.status, 0) << listing.out;
  EXPECT_NE(listing.out.find("lab-a  online"), std::string::npos) << listing.out;
  EXPECT_NE(listing.out.find("lab-b  online"), std::string::npos) << listing.out;
  EXPECT_GE(std::count(listing.out.begin(), listing.out.end(), '\n'), 4) << listing.out;
  EXPECT_NE(listing.out.find("  sim-1"), std::string::npos) << listing.out;
  const CliOutput info = run_cli("lab call lab-b server.info " + broker_args(kLabUser) + " --token-file " + token_file_);
  EXPECT_EQ(info.status, 0) << info.out;
  EXPECT_NE(info.out.find("\"version\""), std::string::npos) << info.out;

  auto lab = client(&kLabUser);
  ASSERT_TRUE(lab);
  std::map<std::string, int64_t> history_ids;
  for (const std::string host : {"lab-a", "lab-b"}) {
    ControlClient control(control_ports_[host]);
    const CalibrationScript s(
        [&](const std::string& method, const json& params) {
          auto r = lab->call("shimmercal", host, method, params, kToken, 120s);
          EXPECT_TRUE(r) << method << ": " << r.error().message;
          return r ? *r : json::object();
        },
        [&](const std::string& line) { return control.command(line, 120s); }, "sim-1", 0);
    ASSERT_EQ(s.ok("device.connect", json::object())["state"], "connected");
    ASSERT_EQ(s.ok("device.startStreaming", json::object())["state"], "streaming");
    ASSERT_TRUE(s.ok("calibration.start", {{"sensor", "lnAccel"}}).is_object());
    s.accel_faces("lnAccel");
    const json solved = s.ok("calibration.solve", {{"sensor", "lnAccel"}, {"method", "shimmer"}});
    ASSERT_TRUE(solved.contains("history_id")) << solved.dump().substr(0, 400);
    history_ids[host] = solved["history_id"].get<int64_t>();
  }

  // The solutions and the progress are on the broker, retained.
  lab::LabView v;
  ASSERT_TRUE(wait_view(
      [&](const lab::LabView& seen) {
        v = seen;
        for (const std::string host : {"lab-a", "lab-b"}) {
          const auto h = seen.hosts().find(host);
          if (h == seen.hosts().end() || !h->second.solutions.count("sim-1/lnAccel")) return false;
          const json& d = h->second.devices.at("sim-1");
          if (d["calibration_progress"]["lnAccel"].value("state", "") != "solved") return false;
        }
        return true;
      },
      10s))
      << v.to_json().dump().substr(0, 2000);
  for (const std::string host : {"lab-a", "lab-b"}) {
    const json& sol = v.hosts().at(host).solutions.at("sim-1/lnAccel");
    EXPECT_EQ(sol["history_id"], history_ids[host]) << sol.dump();
    EXPECT_EQ(sol["method"], "shimmer") << sol.dump();
    EXPECT_EQ(sol["host"], host);
    EXPECT_FALSE(sol["quality"].empty()) << sol.dump();
    const json& d = v.hosts().at(host).devices.at("sim-1");
    EXPECT_EQ(d["state"], "streaming");
    EXPECT_EQ(d["calibration_progress"]["lnAccel"]["completed_steps"].size(), 6u) << d.dump().substr(0, 600);
    // The lease is held by the MQTT requester (its response topic).
    ASSERT_TRUE(d["lease"].is_object()) << d.dump().substr(0, 600);
    EXPECT_EQ(d["lease"]["peer"].get<std::string>().rfind("mqtt:shimmercal/_reply/", 0), 0u) << d["lease"].dump();
  }
  // A device removed through the broker: its retained topic is cleared.
  const auto removed = lab->call("shimmercal", "lab-b", "devices.remove", {{"device", "sim-1"}}, kToken, 20s);
  ASSERT_TRUE(removed && removed->contains("result")) << (removed ? removed->dump() : removed.error().message);
  EXPECT_TRUE(wait_view([](const lab::LabView& seen) { return online_with_devices(seen, "lab-b", 0); }, 10s))
      << view().to_json().dump().substr(0, 600);
  // The events topic carries the same events as the WebSocket: collect a few.
  auto watcher = client(&kLabUser);
  ASSERT_TRUE(watcher->subscribe("shimmercal/lab-a/events"));
  EXPECT_TRUE(watcher->run_until(
      [&] {
        return std::any_of(watcher->messages().begin(), watcher->messages().end(), [](const cli::BrokerMessage& m) {
          return json::parse(m.payload, nullptr, false).value("type", "") == "deviceCounters";
        });
      },
      12s));
}

TEST_F(LabOverMqtt, BrokerRestartRepublishesAndAKilledHostGoesOfflineByItsWill) {
  start_host("lab-a", {.devices = 2, .fast = true, .token = true, .extra = {}, .ca_file = {}});
  start_host("lab-b", {});
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 2) && online_with_devices(v, "lab-b", 1); }, 20s));

  broker_->stop();  // without persistence: every retained message is gone
  std::this_thread::sleep_for(1s);
  ASSERT_TRUE(broker_->start()) << broker_->log();
  const auto restarted = std::chrono::steady_clock::now();
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 2) && online_with_devices(v, "lab-b", 1); }, 30s))
      << view().to_json().dump().substr(0, 1000);
  std::printf("both hosts republished %.1f s after the broker came back\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - restarted).count());
  EXPECT_GE(metric(metrics_of("lab-a"), "shimmercal_mqtt_connects_total"), 2u);

  hosts_["lab-b"]->signal(SIGKILL);
  ASSERT_TRUE(hosts_["lab-b"]->wait_exit(5s));
  ASSERT_TRUE(wait_view(
      [](const lab::LabView& v) {
        const auto it = v.hosts().find("lab-b");
        return it != v.hosts().end() && it->second.status.is_object() && !it->second.online();
      },
      15s));
  const lab::LabView v = view();
  EXPECT_EQ(v.hosts().at("lab-b").status["reason"], "connection lost");
  EXPECT_TRUE(v.hosts().at("lab-a").online());
  const CliOutput listing = run_cli("lab " + broker_args(kLabUser));
  EXPECT_NE(listing.out.find("lab-b  OFFLINE"), std::string::npos) << listing.out;
  EXPECT_NE(listing.out.find("unreachable"), std::string::npos) << listing.out;
  const CliOutput as_json = run_cli("lab --json " + broker_args(kLabUser));
  const json j = json::parse(as_json.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << as_json.out;
  for (const auto& h : j["hosts"]) {
    for (const auto& d : h["devices"]) EXPECT_EQ(d["reachable"], h["host"] == "lab-a") << h.dump().substr(0, 300);
  }

  // A graceful stop says so itself (no will needed).
  hosts_["lab-a"]->signal(SIGTERM);
  EXPECT_EQ(hosts_["lab-a"]->wait_exit(15s), 0);
  ASSERT_TRUE(wait_view([](const lab::LabView& seen) { return !seen.hosts().at("lab-a").online(); }, 5s));
  EXPECT_EQ(view().hosts().at("lab-a").status["reason"], "stopped");
}

TEST_F(LabOverMqtt, LabHostsOnOneHostListsTheOtherAndItsDeath) {
  start_host("lab-a", {});
  start_host("lab-b", {.devices = 2, .fast = true, .token = true, .extra = {}, .ca_file = {}});
  const auto hosts = [&]() -> json {
    const HttpReply r = rpc_post(hosts_["lab-a"]->port(),
                                 {{"jsonrpc", "2.0"}, {"id", 1}, {"method", "lab.hosts"}, {"params", json::object()}},
                                 {{"Authorization", "Bearer " + kToken}});
    const json j = json::parse(r.body, nullptr, false);
    return j.is_object() ? j.value("result", json()) : json();
  };
  const auto host_of = [](const json& result, const std::string& name) -> json {
    if (!result.is_object()) return json();
    for (const auto& h : result["hosts"]) if (h["host"] == name) return h;
    return json();
  };
  // The result schema of /openrpc.json, so the enabled form is checked as ResultSchemas checks
  // the disabled one.
  const json document = http_request(hosts_["lab-a"]->port(), http::verb::get, "/openrpc.json").json_body();
  std::optional<api::Schema> schema;
  for (const json& m : document["methods"])
    if (m["name"] == "lab.hosts") schema = *api::Schema::from_json_schema(m["result"]["schema"]);
  ASSERT_TRUE(schema) << "lab.hosts is not in /openrpc.json";
  const auto matches = [&](const json& result) {
    std::string path;
    const auto v = schema->validate(result, "result", &path);
    EXPECT_TRUE(v) << path << ": " << (v ? "" : v.error().message) << " in " << result.dump().substr(0, 1500);
  };
  const auto deadline = [](std::chrono::seconds s) { return std::chrono::steady_clock::now() + s; };
  json b;
  for (const auto until = deadline(20s); std::chrono::steady_clock::now() < until; std::this_thread::sleep_for(200ms)) {
    const json r = hosts();
    b = host_of(r, "lab-b");
    if (b.is_object() && b["online"] == true && b["devices"].size() == 2 && host_of(r, "lab-a").is_object()) break;
  }
  ASSERT_TRUE(b.is_object()) << hosts().dump();
  matches(hosts());
  EXPECT_EQ(b["online"], true) << b.dump();
  EXPECT_EQ(b["version"], host_of(hosts(), "lab-a")["version"]);
  EXPECT_TRUE(b["dashboard_url"].get<std::string>().starts_with("http://")) << b.dump();
  ASSERT_EQ(b["devices"].size(), 2u) << b.dump();
  for (const auto& d : b["devices"]) {
    EXPECT_EQ(d["reachable"], true);
    EXPECT_NE(d["state"], "unreachable");
    EXPECT_EQ(d["host"], "lab-b");
    EXPECT_TRUE(d["calibration_progress"].is_object());
  }

  hosts_["lab-b"]->signal(SIGKILL);
  for (const auto until = deadline(30s); std::chrono::steady_clock::now() < until; std::this_thread::sleep_for(200ms)) {
    b = host_of(hosts(), "lab-b");
    if (b.is_object() && b["online"] == false) break;
  }
  ASSERT_TRUE(b.is_object());
  matches(hosts());
  EXPECT_EQ(b["online"], false) << b.dump();
  EXPECT_EQ(b["reason"], "connection lost") << b.dump();
  ASSERT_EQ(b["devices"].size(), 2u) << b.dump();
  for (const auto& d : b["devices"]) {
    EXPECT_EQ(d["state"], "unreachable") << d.dump();
    EXPECT_EQ(d["reachable"], false);
    EXPECT_TRUE(d["last_state"].is_string());
  }
  EXPECT_EQ(host_of(hosts(), "lab-a")["online"], true);
}

TEST_F(LabOverMqtt, RequestsWithoutTheTokenOrFromAForbiddenClientAreRefused) {
  start_host("lab-a", {});
  start_host("lab-n", {.devices = 1, .fast = true, .token = false, .extra = {}, .ca_file = {}});
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 1) && online_with_devices(v, "lab-n", 1); }, 20s));
  EXPECT_EQ(view().hosts().at("lab-n").status["rpc"], false);

  auto lab = client(&kLabUser);
  ASSERT_TRUE(lab);
  for (const std::string token : {"", "a-wrong-token-of-some-length"}) {
    const auto r = lab->call("shimmercal", "lab-a", "server.info", json::object(), token, 10s);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_EQ((*r)["error"]["data"]["code"], "unauthorized") << r->dump();
    EXPECT_FALSE(r->contains("result"));
  }
  const auto good = lab->call("shimmercal", "lab-a", "server.info", json::object(), kToken, 10s);
  ASSERT_TRUE(good) << good.error().message;
  EXPECT_TRUE(good->contains("result")) << good->dump();

  // The ACL lets anonymous clients read but not publish requests: the broker drops them (an
  // MQTT 5 PUBACK "not authorized", or nothing), and the host never sees one.
  auto anonymous = client(nullptr);
  ASSERT_TRUE(anonymous);
  const auto refused = anonymous->call("shimmercal", "lab-a", "server.info", json::object(), kToken, 3s);
  ASSERT_FALSE(refused);
  EXPECT_TRUE(refused.error().code == "brokerRefused" || refused.error().code == "noResponse") << refused.error().message;
  const std::string m = metrics_of("lab-a");
  EXPECT_EQ(metric(m, R"(shimmercal_mqtt_rpc_requests_total{outcome="dispatched"})"), 1u) << m;
  EXPECT_EQ(metric(m, R"(shimmercal_mqtt_rpc_requests_total{outcome="unauthorized"})"), 2u) << m;

  // Without a token the host does not take requests over MQTT at all.
  const auto off = lab->call("shimmercal", "lab-n", "server.info", json::object(), kToken, 3s);
  ASSERT_FALSE(off);
  EXPECT_EQ(off.error().code, "noResponse");
  const CliOutput cli = run_cli("lab call lab-a server.info --timeout-ms 5000 " + broker_args(kLabUser));
  EXPECT_EQ(cli.status, 1) << cli.out;
  EXPECT_NE(cli.out.find("unauthorized"), std::string::npos) << cli.out;
}

TEST_F(LabOverMqtt, TlsBrokerVerifiedByItsCa) {
  start_host("lab-t", {.devices = 1, .fast = true, .token = true, .extra = {}, .ca_file = {}});
  // A host that trusts another CA never gets in (and says why in its log).
  MosquittoProcess other({}, {});
  ASSERT_TRUE(other.use_tls());
  start_host("lab-x", {.devices = 1, .fast = true, .token = true, .extra = {}, .ca_file = other.ca_file()});
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-t", 1); }, 20s));
  auto lab = client(&kLabUser);
  ASSERT_TRUE(lab);
  for (int i = 0; i < 20; ++i) {  // enough to have TLS records hold more than one packet
    const auto r = lab->call("shimmercal", "lab-t", "devices.list", json::object(), kToken, 10s);
    ASSERT_TRUE(r && r->contains("result")) << (r ? r->dump() : r.error().message);
  }
  const CliOutput listing = run_cli("lab " + broker_args(kLabUser));
  EXPECT_NE(listing.out.find("lab-t  online"), std::string::npos) << listing.out;
  EXPECT_EQ(view().hosts().count("lab-x"), 0u);
  const std::string log = hosts_["lab-x"]->log();
  const auto at = log.find("warning [mqtt]");
  ASSERT_NE(at, std::string::npos) << log;
  std::printf("a host with another CA logs: %s\n", log.substr(at, log.find('\n', at) - at).c_str());
}

// Lag of each stream.data batch: arrival minus the device time of its newest sample, less the
// smallest lag seen (the clocks' offset), in ms.
struct LagStats {
  std::vector<double> lag_ms;
  std::size_t batches = 0;
  double quantile(double q) const {
    if (lag_ms.empty()) return -1;
    auto v = lag_ms;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, std::size_t(q * double(v.size())))];
  }
};

LagStats watch_stream(WsClient& ws, std::chrono::seconds how_long, std::optional<double>& offset_s) {
  LagStats s;
  const auto end = std::chrono::steady_clock::now() + how_long;
  std::vector<double> raw;
  while (std::chrono::steady_clock::now() < end) {
    const auto f = ws.read(1s);
    if (f.kind != WsFrame::Message) continue;
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    const json n = json::parse(f.text, nullptr, false);
    if (n.value("method", "") != "stream.data") continue;
    const json& r = n["params"]["result"];
    const double newest = r["t0"].get<double>() + double(r["samples"].size() - 1) / r["rate_hz"].get<double>();
    raw.push_back(now - newest);
    ++s.batches;
  }
  if (!offset_s && !raw.empty()) offset_s = *std::min_element(raw.begin(), raw.end());
  for (double x : raw) s.lag_ms.push_back(1000.0 * (x - offset_s.value_or(0)));
  return s;
}

std::vector<double> http_round_trips_ms(uint16_t port, int n) {
  std::vector<double> out;
  for (int i = 0; i < n; ++i) {
    const auto t = std::chrono::steady_clock::now();
    const HttpReply r = rpc_post(port, json{{"jsonrpc", "2.0"}, {"id", i}, {"method", "server.info"}},
                                 {{"Authorization", "Bearer " + kToken}});
    EXPECT_EQ(r.status, 200u);
    out.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count());
    std::this_thread::sleep_for(20ms);
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST_F(LabOverMqtt, ABrokerThatStopsReadingSlowsNothing) {
  // Real-time streaming (not --simulate-fast), both devices' samples published on the broker
  // at their full rate, and a small bound so that the stall shows within seconds.
  DaemonProcess& host = start_host("lab-a", {.devices = 2,
                                              .fast = false,
                                              .token = true,
                                              .extra = {"--mqtt-data", "sim-1@512,sim-2@512", "--mqtt-queue-messages",
                                                        "64"},
                                              .ca_file = {}});
  ASSERT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 2); }, 20s));
  for (const std::string d : {"sim-1", "sim-2"}) {
    for (const std::string method : {"device.connect", "device.configure", "device.startStreaming"}) {
      json params = {{"device", d}};
      if (method == "device.configure") params["rate_hz"] = 512;
      const HttpReply r = rpc_post(host.port(), json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}},
                                   {{"Authorization", "Bearer " + kToken}});
      ASSERT_TRUE(r.json_body().contains("result")) << r.body;
    }
  }
  // The data reaches the broker.
  auto lab = client(&kLabUser);
  ASSERT_TRUE(lab->subscribe("shimmercal/lab-a/data/+"));
  ASSERT_TRUE(lab->run_until([&] { return lab->messages().size() > 20; }, 10s));
  lab.reset();

  WsClient ws;
  ASSERT_FALSE(ws.connect(host.port(), WsOptions().with_subprotocols("shimmercal.v1, bearer." + kToken)).ec);
  const json sub = ws.call(WsClient::request(1, "stream.subscribe", {{"device", "sim-1"}, {"kind", "raw"}}));
  ASSERT_TRUE(sub.contains("result")) << sub.dump();
  std::optional<double> offset;
  watch_stream(ws, 2s, offset);  // settle
  offset.reset();
  const LagStats before = watch_stream(ws, 5s, offset);
  const auto http_before = http_round_trips_ms(host.port(), 40);
  const uint64_t dropped_before = metric(metrics_of("lab-a"), R"(shimmercal_mqtt_dropped_total{reason="queueFull"})");

  // The stream waited in the socket while the HTTP calls ran: read it away first.
  watch_stream(ws, 1s, offset);
  broker_->pause();
  const LagStats during = watch_stream(ws, 5s, offset);
  const auto http_during = http_round_trips_ms(host.port(), 40);
  const std::string m = metrics_of("lab-a");
  broker_->resume();
  const uint64_t dropped = metric(m, R"(shimmercal_mqtt_dropped_total{reason="queueFull"})") - dropped_before;

  std::printf("stream.data lag over WebSocket (ms, relative): before median %.1f p95 %.1f max %.1f (%zu batches); "
              "broker stopped median %.1f p95 %.1f max %.1f (%zu batches)\n",
              before.quantile(0.5), before.quantile(0.95), before.quantile(1.0), before.batches, during.quantile(0.5),
              during.quantile(0.95), during.quantile(1.0), during.batches);
  std::printf("HTTP server.info round trip (ms): before median %.2f p95 %.2f; broker stopped median %.2f p95 %.2f; "
              "dropped while stopped: %llu\n",
              http_before[20], http_before[37], http_during[20], http_during[37], (unsigned long long)dropped);
  EXPECT_GT(dropped, 0u) << m;
  EXPECT_GT(during.batches, before.batches * 9 / 10);
  // Within noise: the shared 2-core machine's scheduling jitter is tens of ms.
  EXPECT_LT(during.quantile(0.5), before.quantile(0.5) + 15.0);
  EXPECT_LT(during.quantile(0.95), before.quantile(0.95) + 40.0);
  EXPECT_LT(http_during[20], http_before[20] + 10.0);

  // Once the broker reads again, the host is (or becomes) online with its state.
  EXPECT_TRUE(wait_view([](const lab::LabView& v) { return online_with_devices(v, "lab-a", 2); }, 30s));
}

}  // namespace
}  // namespace shimmercal::testing
