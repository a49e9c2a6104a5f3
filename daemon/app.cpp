#include "daemon/app.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <optional>
#include <thread>

#include "api/calibration_methods.hpp"
#include "api/device_methods.hpp"
#include "api/history_methods.hpp"
#include "api/jsonrpc.hpp"
#include "api/lab_methods.hpp"
#include "api/openrpc.hpp"
#include "api/parameter_file_methods.hpp"
#include "api/server_methods.hpp"
#include "api/subscription_methods.hpp"
#include "api/test_methods.hpp"
#include "core/sim/device_profile.hpp"
#include "daemon/access_token.hpp"
#include "daemon/calibration/calibration_manager.hpp"
#include "daemon/device_publisher.hpp"
#include "daemon/devices/device_manager.hpp"
#include "daemon/devices/parameter_folder.hpp"
#include "daemon/logging.hpp"
#include "daemon/mqtt/lab_bridge.hpp"
#include "daemon/mqtt/mqtt_link.hpp"
#include "daemon/server/iso_time.hpp"
#include "daemon/server/server.hpp"
#include "daemon/server/stream_registry.hpp"
#include "daemon/sim/emulator_host.hpp"
#include "daemon/socket_activation.hpp"
#include "daemon/storage/history_store.hpp"
#include "daemon/systemd_notify.hpp"
#include "daemon/test_source.hpp"
#include "daemon/web_root.hpp"

#ifndef SHIMMERCAL_VERSION
#define SHIMMERCAL_VERSION "0.0.0"
#endif

namespace shimmercal::daemon {

namespace net = boost::asio;

namespace {

server::ServerOptions server_options(const Config& c) {
  server::ServerOptions o;
  for (const auto& text : c.listen) {
    auto a = server::parse_listen_address(text);
    // Validated again by finalise() callers; a bad address here is reported by start().
    if (a) o.listen.push_back(*a);
  }
  o.listen_explicit = c.listen_explicit;
  o.unix_socket = c.unix_socket;
  o.unix_socket_mode = c.unix_socket_mode;
  o.token = c.token;
  o.allowed_hosts = c.allowed_hosts;
  o.allowed_origins = c.allowed_origins;
  o.rpc = api::Limits{static_cast<std::size_t>(c.max_message_bytes), c.max_json_depth,
                      static_cast<std::size_t>(c.max_batch)};
  o.max_connections = c.max_connections;
  o.max_connections_per_client = c.max_connections_per_client;
  o.rate_limit_per_s = c.rate_limit_per_s;
  o.rate_limit_burst = c.rate_limit_burst;
  o.send_queue = server::SendQueue::Limits{static_cast<std::size_t>(c.send_queue_messages),
                                           static_cast<std::size_t>(c.send_queue_bytes)};
  o.max_subscriptions = static_cast<std::size_t>(c.max_subscriptions);
  o.max_in_flight = static_cast<std::size_t>(c.max_in_flight);
  o.auth_timeout = std::chrono::milliseconds(c.auth_timeout_ms);
  o.http_timeout = std::chrono::milliseconds(c.http_timeout_ms);
  o.server_header = std::string("shimmercald/") + SHIMMERCAL_VERSION;
  return o;
}

// The profiles of --simulate: the configured ones repeating, or a mix of hardware and
// firmware (Shimmer3 new IMU with CRC, Shimmer3 old IMU on BtStream, Shimmer2r, LogAndStream 1.x).
Result<std::vector<sim::DeviceProfile>> simulated_profiles(const Config& c) {
  static const std::vector<std::string> kMix = {"shimmer3-ls016-newimu", "shimmer3-bts07", "shimmer2r-bts12",
                                                "shimmer3-ls1"};
  const auto& names = c.simulate_profiles.empty() ? kMix : c.simulate_profiles;
  std::vector<sim::DeviceProfile> out;
  for (int i = 0; i < c.simulate; ++i) {
    std::string name = names[static_cast<std::size_t>(i) % names.size()];
    sim::ProfileOptions options;
    constexpr std::string_view kNewImu = "-newimu";
    if (name.size() > kNewImu.size() && name.ends_with(kNewImu)) {
      name.resize(name.size() - kNewImu.size());
      options.new_imu = true;
    }
    auto p = sim::make_profile(name, 1000 + static_cast<uint64_t>(i), options);
    if (!p) {
      std::string known;
      for (const auto& n : sim::profile_names()) known += (known.empty() ? "" : ", ") + std::string(n);
      return make_error("invalidConfig", fmt::format("simulate_profiles: {}", p.error().message),
                        fmt::format("use {} (add -newimu to a Shimmer3 LogAndStream profile for the newer chips)", known));
    }
    // Named as configured: the log and server.info say shimmer3-ls016-newimu for the newer
    // chips, not the base profile.
    p->name = names[static_cast<std::size_t>(i) % names.size()];
    out.push_back(std::move(*p));
  }
  return out;
}

// server.info's view of the process.
class Status final : public api::ServerService {
 public:
  Status(const Config& config, const server::NotificationHub& hub) : config_(config), hub_(hub) {}
  void attach(const server::Server* s) { server_ = s; }

  api::ServerStatus status() const override {
    api::ServerStatus s;
    s.version = SHIMMERCAL_VERSION;
    s.started_at = iso_started_;
    s.uptime_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    if (server_) {
      for (const auto& a : server_->bound()) s.listening.push_back(a.to_string());
      s.unix_sockets = server_->unix_sockets();
      const auto counts = server_->clients();
      s.websocket_clients = counts.websocket;
      s.http_clients = counts.http;
      s.rpc = server_->options().rpc;
    }
    s.subscriptions = static_cast<int>(hub_.subscription_count());
    s.token_required = token_required();
    s.test_source = config_.test_source;
    s.max_connections = config_.max_connections;
    s.max_connections_per_client = config_.max_connections_per_client;
    s.rate_limit_per_s = config_.rate_limit_per_s;
    s.rate_limit_burst = config_.rate_limit_burst;
    s.send_queue_messages = static_cast<std::size_t>(config_.send_queue_messages);
    s.max_subscriptions = static_cast<std::size_t>(config_.max_subscriptions);
    return s;
  }
  bool token_required() const override { return !config_.token.empty(); }
  bool token_matches(std::string_view token) const override { return server_ && server_->token_matches(token); }

 private:
  const Config& config_;
  const server::NotificationHub& hub_;
  const server::Server* server_ = nullptr;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::string iso_started_ = server::iso8601_utc(std::chrono::system_clock::now());
};

// The history as the method table and the calibration service see it from construction on:
// it forwards to the store once run() has opened it, and answers historyUnavailable before
// (and after it closed).
class HistoryHandle final : public api::HistorySink, public api::HistoryService {
 public:
  void attach(std::unique_ptr<storage::HistoryStore> store) {
    std::lock_guard lock(mutex_);
    store_ = std::move(store);
  }
  std::unique_ptr<storage::HistoryStore> detach() {
    std::lock_guard lock(mutex_);
    return std::move(store_);
  }

  Result<int64_t> record(const api::HistoryEntry& entry) override {
    std::lock_guard lock(mutex_);
    if (!store_) return unavailable();
    return store_->record(entry);
  }
  Result<api::HistoryPage> list(const api::HistoryQuery& q) const override {
    std::lock_guard lock(mutex_);
    if (!store_) return unavailable();
    return store_->list(q);
  }
  Result<api::HistoryRecord> get(int64_t id, bool with_recording) const override {
    std::lock_guard lock(mutex_);
    if (!store_) return unavailable();
    return store_->get(id, with_recording);
  }
  bool persistent() const override {
    std::lock_guard lock(mutex_);
    return store_ && store_->persistent();
  }

 private:
  static Error unavailable() {
    return make_error("historyUnavailable", "the history is not open", "the daemon is starting or stopping; try again");
  }
  mutable std::mutex mutex_;
  std::unique_ptr<storage::HistoryStore> store_;
};

// systemd's StateDirectory= exports the path.
void resolve_state_dir(std::string& dir) {
  if (dir.empty()) dir = storage::state_dir_from_environment();
}

Result<void> prepare_state_dir(const std::string& dir) {
  if (dir.empty()) return {};
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    return make_error("stateDirUnavailable", fmt::format("cannot create the state directory {}: {}", dir, ec.message()),
                      "create it, or point --state-dir elsewhere");
  }
  if (::access(dir.c_str(), W_OK) != 0) {
    return make_error("stateDirUnavailable", fmt::format("the state directory {} is not writable", dir),
                      "fix its owner or permissions, or point --state-dir elsewhere");
  }
  return {};
}

}  // namespace

struct Daemon::Impl {
  explicit Impl(Config c) : config(std::move(c)), status(config, hub), log(make_logger("daemon")) {
    resolve_state_dir(config.state_dir);
    io = std::make_unique<net::io_context>(config.io_threads);
    devices::ManagerOptions device_options;
    device_options.state_dir = config.state_dir;
    // Reads of a streaming device on the batch grid: one paced read is one stream.data batch
    // (DeviceSink cuts batches at the ends of chunks), so the pacing and the batching delay
    // overlap instead of adding up, with one wake-up per batch for all devices.
    device_options.connection.stream_read_interval = std::chrono::milliseconds(config.stream_batch_ms);
    device_manager = std::make_unique<devices::DeviceManager>(io->get_executor(), std::move(device_options));
    publisher = std::make_unique<DevicePublisher>(*device_manager, hub, streams,
                                                  std::chrono::milliseconds(config.stream_batch_ms));
    api::register_server_methods(table, status);
    api::register_subscription_methods(table, *publisher);
    calibrations::CalibrationOptions calibration_options;
    calibration_options.state_dir = config.state_dir;
    calibration_options.file_writer = blocking_runner();
    calibration = std::make_unique<calibrations::CalibrationManager>(
        io->get_executor(), *device_manager, std::move(calibration_options),
        [this](std::string_view device, nlohmann::json event) {
          if (event.value("type", "") == "appParameters") publisher->app_parameters_changed(std::string(device));
          hub.publish_event(device, std::move(event));
        },
        &history, &history);
    publisher->use_app_parameters([this](const std::string& device) { return calibration->app_parameters(device); });
    app_parameter_source = api::make_app_parameter_source(*device_manager, *calibration);
    app_parameters = app_parameter_source.get();
    api::register_device_methods(table, *device_manager, &app_parameters);
    api::register_calibration_methods(table, *calibration, blocking_runner());
    api::register_parameter_methods(table, *device_manager, *calibration);
    parameter_folder = std::make_unique<devices::ParameterFolderOnDisk>(config.state_dir);
    api::register_parameter_file_methods(table, *device_manager, *calibration, parameter_folder.get(),
                                         blocking_runner());
    api::register_history_methods(table, history, blocking_runner());
    api::register_lab_methods(table, lab_directory);
    if (config.test_source) {
      test = std::make_unique<TestSource>(*io, hub, streams);
      api::register_test_methods(table, *test);
    }
    dispatcher = std::make_unique<api::Dispatcher>(table, server_options(config).rpc, observer());
  }

  ~Impl() {
    remove_shared_token();
    // Order matters: objects that own I/O objects go before the io_context, and the
    // io_context (whose destruction drops pending handlers, and with them any Responder
    // still waiting, which then replies) goes before the dispatcher and the table.
    if (server) server->stopped();
    signals.reset();
    watchdog_timer.reset();
    drain_timer.reset();
    server.reset();
    lab_bridge.reset();
    mqtt_link.reset();
    if (publisher) publisher->stop();
    if (calibration) calibration->shutdown();
    emulator.reset();
    publisher.reset();
    calibration.reset();
    device_manager.reset();
    test.reset();
    io.reset();
    close_history();
  }

  api::BlockingRunner blocking_runner() {
    return [this](std::function<void()> job) {
      if (blocking_worker) net::post(*blocking_worker, std::move(job));
      else job();
    };
  }

  // The history's file lives in the state directory; without one it is kept in memory (and
  // said so), so a calibration never fails for want of a place to keep its record.
  Result<void> open_history() {
    const std::string path = config.state_dir.empty() ? std::string(":memory:") : storage::history_path(config.state_dir);
    std::vector<std::string> notices;
    auto store = storage::HistoryStore::open(path, {}, &notices);
    for (const auto& n : notices) log->warn("{}", n);
    if (!store) return store.error();
    if ((*store)->persistent()) log->info("history {} (schema {})", path, (*store)->schema_version());
    else log->warn("no state directory: the calibration history is kept in memory only (set --state-dir)");
    history.attach(std::move(*store));
    blocking_worker.emplace(1);
    return {};
  }

  // Waits for history work in progress, then closes the file (the WAL is checkpointed).
  void close_history() {
    if (blocking_worker) {
      blocking_worker->join();
      blocking_worker.reset();
    }
    if (history.detach()) log->info("history closed");
  }

  api::DispatchObserver observer() {
    auto rpc_log = make_logger("rpc");
    return api::DispatchObserver{
        .on_call =
            [this](std::string_view method, bool known) {
              metrics.counter("shimmercal_rpc_calls_total", "JSON-RPC calls dispatched, by method",
                              {{"method", known ? std::string(method) : std::string("unknown")}})
                  .inc();
            },
        .on_error =
            [this](std::string_view, const api::RpcError& e) {
              metrics.counter("shimmercal_rpc_errors_total", "JSON-RPC error responses, by error name",
                              {{"code", e.name}})
                  .inc();
            },
        .on_internal_error =
            [rpc_log](std::string_view method, std::string_view what) {
              rpc_log->error("{} threw: {}", method, what);
            },
    };
  }

  void begin_drain(int signal_number) {
    if (draining) {
      // A second signal: no more waiting.
      log->warn("second signal ({}) during shutdown; exiting now", ::strsignal(signal_number));
      spdlog::default_logger()->flush();
      std::_Exit(128 + signal_number);
    }
    draining = true;
    log->info("{}: draining (finishing in-flight requests, closing connections)", ::strsignal(signal_number));
    calibration->shutdown();  // steps waiting fail with shuttingDown; recordings are kept
    device_manager->shutdown([] {});
    if (emulator) emulator->stop();
    systemd::stopping("draining connections");
    signals->async_wait([this](const boost::system::error_code& ec, int n) {
      if (!ec) begin_drain(n);
    });
    // The loop stops once the connections are closed and the lab's broker has heard that
    // this host goes offline (at most 2 s of flushing).
    auto pending = std::make_shared<int>(lab_bridge ? 2 : 1);
    auto one_done = [this, pending] {
      if (--*pending == 0) io->stop();
    };
    if (lab_bridge) {
      lab_bridge->stop(std::chrono::seconds(2), [this, one_done] {
        log->info("left the MQTT broker");
        one_done();
      });
    }
    server->drain([this, one_done] {
      log->info("all connections closed");
      one_done();
    });
    drain_timer = std::make_unique<net::steady_timer>(*io, std::chrono::milliseconds(config.drain_timeout_ms));
    drain_timer->async_wait([this](const boost::system::error_code& ec) {
      if (ec) return;
      const auto c = server->clients();
      log->warn("{} connections still open after {} ms; closing them", c.websocket + c.http, config.drain_timeout_ms);
      server->close_all();
      // Give the closes a moment to run, then stop whatever is left.
      drain_timer->expires_after(std::chrono::milliseconds(500));
      drain_timer->async_wait([this](const boost::system::error_code& e) {
        if (!e) io->stop();
      });
    });
  }

  void arm_watchdog(std::chrono::microseconds period) {
    // Pinged from the event loop itself: if the loop wedges, the pings stop and systemd
    // restarts the daemon. Half the period leaves room for scheduling delays.
    watchdog_timer->expires_after(period / 2);
    watchdog_timer->async_wait([this, period](const boost::system::error_code& ec) {
      if (ec) return;
      systemd::watchdog();
      arm_watchdog(period);
    });
  }

  // What systemd passed replaces listen and unix_socket, which are then ignored (said so).
  Result<std::vector<server::PassedListener>> passed_listeners() {
    auto passed = take_passed_listeners();
    if (!passed || passed->empty()) return passed;
    std::string received;
    for (const auto& p : *passed) {
      received += (received.empty() ? "" : ", ") + (p.unix_socket ? "unix:" + p.path : p.address.to_string());
    }
    std::string configured;
    for (const auto& l : config.listen) configured += (configured.empty() ? "" : ",") + l;
    log->info("systemd passed {} listening socket{}: {}; listen ({}){} ignored", passed->size(),
              passed->size() == 1 ? "" : "s", received, configured,
              config.unix_socket.empty() ? std::string(" is") : fmt::format(" and unix_socket ({}) are", config.unix_socket));
    return passed;
  }

  // A daemon reachable beyond loopback, or told to require a token on loopback too, never
  // runs without one: without token_file or token it generates one into the state directory
  // (and reuses it on later starts).
  Result<void> ensure_token(const std::vector<server::PassedListener>& passed) {
    if (!config.token.empty()) return {};
    std::string why;
    if (config.require_token_on_loopback) {
      why = "require_token_on_loopback is set";
    } else {
      std::vector<server::ListenAddress> tcp;
      if (passed.empty()) {
        for (const auto& text : config.listen) tcp.push_back(*server::parse_listen_address(text));
      } else {
        for (const auto& p : passed) {
          if (!p.unix_socket) tcp.push_back(p.address);
        }
      }
      for (const auto& a : tcp) {
        if (!server::is_loopback(a)) {
          why = fmt::format("listening on {} would open the daemon to the network without a token", a.to_string());
          break;
        }
      }
    }
    if (why.empty()) return {};
    if (config.state_dir.empty()) {
      return make_error("tokenRequired",
                        fmt::format("{}, and there is no state directory to keep a generated token in", why),
                        "set token_file (or token), or a state directory (state_dir; StateDirectory= under systemd) "
                        "where shimmercald generates one");
    }
    auto stored = load_or_create_token(config.state_dir);
    if (!stored) return stored.error();
    config.token = stored->token;
    const std::string path = generated_token_path(config.state_dir);
    if (stored->created) log->info("{}: generated a token into {} (mode 0600)", why, path);
    else log->info("{}: using the token generated earlier, {}", why, path);
    return {};
  }

  // token_share_file: the token for the members of the daemon's group (the state directory
  // stays private); removed at exit.
  Result<void> share_token() {
    if (config.token_share_file.empty()) return {};
    if (config.token.empty()) {
      log->warn("token_share_file {} is not written: no token is in use (loopback clients need none; set "
                "require_token_on_loopback)",
                config.token_share_file);
      return {};
    }
    if (auto r = write_token_share_file(config.token_share_file, config.token); !r) return r;
    shared_token_file = config.token_share_file;
    log->info("token shared in {} (mode 0640)", shared_token_file);
    return {};
  }

  void remove_shared_token() {
    if (shared_token_file.empty()) return;
    if (::unlink(shared_token_file.c_str()) != 0 && errno != ENOENT) {
      log->warn("cannot remove {}: {}", shared_token_file, std::strerror(errno));
    }
    shared_token_file.clear();
  }

  int run() {
    auto warnings = finalise(config);
    if (!warnings) return fail(warnings.error());
    for (const auto& w : *warnings) log->warn("{}", w);
    for (const auto& text : config.listen) {
      if (auto a = server::parse_listen_address(text); !a) return fail(a.error());
    }
    auto passed = passed_listeners();
    if (!passed) return fail(passed.error());
    if (auto r = prepare_state_dir(config.state_dir); !r) return fail(r.error());
    if (!config.state_dir.empty()) log->info("state directory {}", config.state_dir);
    if (auto r = ensure_token(*passed); !r) return fail(r.error());
    if (auto r = share_token(); !r) return fail(r.error());
    if (auto r = open_history(); !r) return fail(r.error());

    const std::string web_root = choose_web_root(config.web_root, running_executable());
    server::StaticFiles files;
    if (auto loaded = server::StaticFiles::load(web_root); loaded) {
      files = std::move(*loaded);
      log->info("serving {} dashboard files from {}", files.size(), web_root);
      for (const auto& s : files.skipped()) log->debug("not served: {}", s);
    } else {
      log->warn("the dashboard is not served: {} ({})", loaded.error().message, loaded.error().hint);
    }

    server::ServerOptions options = server_options(config);
    options.passed = std::move(*passed);
    server = std::make_unique<server::Server>(*io, std::move(options), *dispatcher, hub, metrics, std::move(files),
                                              api::openrpc_document(table).dump(2) + "\n");
    status.attach(server.get());
    metrics.gauge_callback("shimmercal_subscriptions", "active subscriptions over all clients",
                           [this] { return double(hub.subscription_count()); });
    metrics.gauge_callback("shimmercal_uptime_seconds", "seconds since the daemon started",
                           [this] { return status.status().uptime_s; });
    metrics.gauge("shimmercal_build_info", "version of the running daemon", {{"version", SHIMMERCAL_VERSION}}).set(1);
    if (auto started = server->start(); !started) return fail(started.error());

    device_manager->load();
    if (auto problem = calibration->load(); !problem.empty()) log->warn("{}", problem);
    publisher->start();
    if (auto r = start_simulation(); !r) return fail(r.error());
    if (auto r = start_lab(); !r) return fail(r.error());

    signals = std::make_unique<net::signal_set>(*io, SIGTERM, SIGINT);
    signals->async_wait([this](const boost::system::error_code& ec, int n) {
      if (!ec) begin_drain(n);
    });
    watchdog_timer = std::make_unique<net::steady_timer>(*io);
    if (auto period = systemd::watchdog_interval()) {
      log->info("systemd watchdog every {} ms", period->count() / 1000);
      arm_watchdog(*period);
    }

    std::string where;
    for (const auto& a : server->bound()) where += (where.empty() ? "" : ", ") + a.to_string();
    for (const auto& path : server->unix_sockets()) where += (where.empty() ? "unix:" : ", unix:") + path;
    // READY from inside the loop: systemd hears it once requests can actually be served.
    net::post(*io, [where] { systemd::ready("listening on " + where); });

    std::vector<std::thread> threads;
    for (int i = 1; i < config.io_threads; ++i) threads.emplace_back([this] { io->run(); });
    io->run();
    for (auto& t : threads) t.join();
    server->stopped();
    close_history();
    log->info("stopped");
    return 0;
  }

  // --simulate N: the emulator host on this io_context, each device on a pseudo-terminal
  // behind a stable symlink (a dropped link re-creates the pty; the symlink follows), and
  // registered through the same tty link path a lab device takes.
  Result<void> start_simulation() {
    if (config.simulate <= 0) return {};
    auto profiles = simulated_profiles(config);
    if (!profiles) return profiles.error();
    simhost::EmulatorOptions o;
    o.devices = std::move(*profiles);
    o.pty = true;
    if (!config.state_dir.empty()) {
      o.pty_dir = (std::filesystem::path(config.state_dir) / "simulated").string();
    } else {
      std::string pattern = (std::filesystem::temp_directory_path() / "shimmercald-sim-XXXXXX").string();
      if (!::mkdtemp(pattern.data()))
        return make_error("stateDirUnavailable", "cannot create a directory for the emulated devices' ptys",
                          "set --state-dir");
      o.pty_dir = pattern;
    }
    std::error_code ec;
    std::filesystem::create_directories(o.pty_dir, ec);
    if (config.simulate_control_port >= 0) o.control_port = static_cast<uint16_t>(config.simulate_control_port);
    o.fast = config.simulate_fast;
    auto host = simhost::EmulatorHost::create(*io, std::move(o));
    if (!host) return host.error();
    emulator = std::move(*host);
    emulator->start();
    if (const auto port = emulator->control_port()) log->info("emulator control on 127.0.0.1:{}", *port);
    for (const auto& e : emulator->endpoints()) {
      const std::string id = fmt::format("sim-{}", e.index + 1);
      auto r = device_manager->add_ephemeral("tty://" + (e.pty_link.empty() ? e.pty : e.pty_link),
                                      fmt::format("emulated {} ({})", e.profile, e.firmware), id);
      if (!r) return r.error();
      log->info("emulated device {}: {}, {} on {}", id, e.profile, e.firmware, e.pty_link.empty() ? e.pty : e.pty_link);
    }
    return {};
  }

  // The lab's broker (mqtt_url, docs/lab.md): this host's status, devices, events and
  // solutions on its topics, and JSON-RPC requests from it when a token is configured.
  Result<void> start_lab() {
    if (config.mqtt_url.empty()) return {};
    auto url = lab::parse_mqtt_url(config.mqtt_url);
    if (!url) return url.error();
    const lab::Topics topics{config.mqtt_topic_prefix, config.host_name};
    lab::StatusInfo info;
    info.host = config.host_name;
    info.version = SHIMMERCAL_VERSION;
    info.api_version = api::kApiVersion;
    info.started_at = status.status().started_at;
    info.rpc = !config.token.empty();
    if (const auto bound = server->bound(); !bound.empty()) {
      // An unspecified address is reached through the host's name.
      std::string where = bound.front().to_string();
      if (where.starts_with("0.0.0.0:")) where = config.host_name + where.substr(7);
      else if (where.starts_with("[::]:")) where = config.host_name + where.substr(4);
      info.dashboard_url = "http://" + where + "/";
    }
    mqtt::BridgeOptions bridge;
    bridge.topics = topics;
    bridge.status = info;
    bridge.rpc = info.rpc;
    bridge.token_matches = [this](std::string_view token) { return status.token_matches(token); };
    bridge.rate_limit_per_s = config.rate_limit_per_s;
    bridge.rate_limit_burst = config.rate_limit_burst;
    bridge.directory = &lab_directory;
    for (const auto& d : config.mqtt_data) {  // ID@HZ, checked by finalise()
      const auto at = d.rfind('@');
      bridge.data.push_back({d.substr(0, at), std::stod(d.substr(at + 1))});
    }
    mqtt::LinkOptions link;
    link.url = *url;
    link.ca_file = config.mqtt_ca_file;
    link.username = config.mqtt_username;
    link.password = config.mqtt_password;
    // The pid keeps two daemons that were given the same host name from taking each other's
    // session over in a loop; their topics still collide, which the log of both shows.
    link.client_id = fmt::format("shimmercald-{}-{}", config.host_name, ::getpid());
    link.keepalive_s = config.mqtt_keepalive_s;
    link.will_topic = topics.status();
    link.will_payload = lab::status_payload(info, false, "connection lost").dump();
    link.max_queued = static_cast<std::size_t>(config.mqtt_queue_messages);
    mqtt_link = std::make_unique<mqtt::Link>(*io, std::move(link), blocking_runner(), metrics);
    lab_bridge = std::make_unique<mqtt::LabBridge>(*io, *mqtt_link, *device_manager, *calibration, *publisher, hub,
                                                   *dispatcher, metrics, std::move(bridge));
    lab_bridge->start();
    log->info("lab: {} as host {} (topics {}/...), RPC {}", url->to_string(), config.host_name, topics.base(),
              info.rpc ? "on" : "off (no token)");
    return {};
  }

  int fail(const Error& e) {
    log->error("{}{}", e.message, e.hint.empty() ? "" : " (" + e.hint + ")");
    systemd::status("failed: " + e.message);
    return 1;
  }

  Config config;
  server::MetricsRegistry metrics;
  server::NotificationHub hub;
  server::StreamRegistry streams;
  Status status;
  HistoryHandle history;
  std::optional<net::thread_pool> blocking_worker;  // disk writes and solves: history.*, calibration.solve, recordings
  // Before the table: its lab.hosts handler and the bridge hold it.
  mqtt::LabDirectory lab_directory;
  api::MethodTable table;
  std::unique_ptr<api::Dispatcher> dispatcher;
  std::unique_ptr<net::io_context> io;
  std::unique_ptr<TestSource> test;
  std::unique_ptr<devices::DeviceManager> device_manager;
  std::unique_ptr<DevicePublisher> publisher;
  std::unique_ptr<calibrations::CalibrationManager> calibration;
  std::unique_ptr<api::AppParameterSource> app_parameter_source;
  std::unique_ptr<devices::ParameterFolderOnDisk> parameter_folder;  // parameters/ of the state directory
  const api::AppParameterSource* app_parameters = nullptr;  // the calibration service's
  std::unique_ptr<simhost::EmulatorHost> emulator;
  std::unique_ptr<server::Server> server;
  std::unique_ptr<mqtt::Link> mqtt_link;
  std::unique_ptr<mqtt::LabBridge> lab_bridge;
  std::unique_ptr<net::signal_set> signals;
  std::unique_ptr<net::steady_timer> watchdog_timer;
  std::unique_ptr<net::steady_timer> drain_timer;
  std::shared_ptr<spdlog::logger> log;
  std::string shared_token_file;  // written by share_token(), removed at exit
  bool draining = false;
};

Daemon::Daemon(Config config) : impl_(std::make_unique<Impl>(std::move(config))) {}
Daemon::~Daemon() = default;
const api::MethodTable& Daemon::methods() const { return impl_->table; }
api::HistorySink& Daemon::history_sink() { return impl_->history; }
api::BlockingRunner Daemon::blocking_runner() { return impl_->blocking_runner(); }
int Daemon::run() { return impl_->run(); }

}  // namespace shimmercal::daemon
