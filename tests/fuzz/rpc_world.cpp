#include "tests/fuzz/rpc_world.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio/io_context.hpp>
#include <mutex>
#include <utility>

#include "api/calibration_methods.hpp"
#include "api/device_methods.hpp"
#include "api/history_methods.hpp"
#include "api/parameter_file_methods.hpp"
#include "api/server_methods.hpp"
#include "api/subscription_methods.hpp"
#include "daemon/calibration/calibration_manager.hpp"
#include "daemon/device_publisher.hpp"
#include "daemon/devices/device_manager.hpp"
#include "daemon/devices/parameter_folder.hpp"
#include "daemon/server/notification_hub.hpp"
#include "daemon/server/stream_registry.hpp"
#include "daemon/storage/history_store.hpp"
#include "tests/unit/api_test_support.hpp"

namespace shimmercal::fuzz {
namespace {

namespace net = boost::asio;

// The device manager as the method table sees it, except that connect never opens a link: a
// fuzzed batch can register any URI and connect it in the next call.
class LinklessDevices final : public api::DeviceService {
 public:
  explicit LinklessDevices(api::DeviceService& real) : real_(real) {}

  void scan(std::function<void(protocol::ScanResult)> done) override { real_.scan(std::move(done)); }
  Result<api::DeviceRecord> add(const std::string& uri, const std::string& name, std::vector<Error>* warnings) override {
    return real_.add(uri, name, warnings);
  }
  void remove(const std::string& device, const api::Caller& caller, Done<void> done) override {
    real_.remove(device, caller, std::move(done));
  }
  std::vector<api::DeviceSnapshot> list() const override { return real_.list(); }
  api::RegistryStatus registry_status() const override { return real_.registry_status(); }
  Result<api::DeviceSnapshot> get(const std::string& device) const override { return real_.get(device); }
  Result<api::LeaseClaim> acquire(const std::string& device, const api::Caller& caller) override {
    return real_.acquire(device, caller);
  }
  void give_back(const std::string& device, uint64_t taken) override { real_.give_back(device, taken); }
  Result<void> release(const std::string& device, const api::Caller& caller) override {
    return real_.release(device, caller);
  }
  void connect(const std::string& device, const api::Caller&, Done<api::DeviceSnapshot> done) override {
    if (auto known = real_.get(device); !known) return done(known.error());
    done(make_error("linkFailed", "the fuzzing harness opens no links", "this is not a daemon"));
  }
  void disconnect(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override {
    real_.disconnect(device, caller, std::move(done));
  }
  void configure(const std::string& device, const api::ConfigureRequest& request, const api::Caller& caller,
                 Done<api::DeviceSnapshot> done) override {
    real_.configure(device, request, caller, std::move(done));
  }
  void start_streaming(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override {
    real_.start_streaming(device, caller, std::move(done));
  }
  void stop_streaming(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override {
    real_.stop_streaming(device, caller, std::move(done));
  }
  void read_parameters(const std::string& device, Done<api::DeviceSnapshot> done) override {
    real_.read_parameters(device, std::move(done));
  }
  void write_parameters(const std::string& device, const api::ParameterWrite& write, const api::Caller& caller,
                        Done<api::WriteReport> done) override {
    real_.write_parameters(device, write, caller, std::move(done));
  }
  void reset_parameters(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override {
    real_.reset_parameters(device, caller, std::move(done));
  }
  Result<uint64_t> add_sample_sink(const std::string& device, std::shared_ptr<api::SampleSink> sink) override {
    return real_.add_sample_sink(device, std::move(sink));
  }
  void remove_sample_sink(const std::string& device, uint64_t sink_id) override {
    real_.remove_sample_sink(device, sink_id);
  }
  uint64_t add_listener(std::shared_ptr<api::DeviceEventListener> listener) override {
    return real_.add_listener(std::move(listener));
  }
  void remove_listener(uint64_t listener_id) override { real_.remove_listener(listener_id); }

 private:
  api::DeviceService& real_;
};

class FixedServerStatus final : public api::ServerService {
 public:
  api::ServerStatus status() const override {
    api::ServerStatus s;
    s.version = "fuzz";
    s.started_at = "2000-01-01T00:00:00Z";
    s.listening = {"127.0.0.1:0"};
    s.websocket_clients = 1;
    return s;
  }
  bool token_required() const override { return false; }
  bool token_matches(std::string_view) const override { return false; }
};

devices::ManagerOptions device_options() {
  devices::ManagerOptions o;  // no state directory: the registry is in memory
  o.scan.list_serial_ports = false;
  o.scan.query_bluez = false;
  o.scan.dev_dir.clear();  // no rfcomm ttys are looked for
  o.scan.sys_class_tty_dir.clear();
  return o;
}

}  // namespace

void silence_logs() { spdlog::set_level(spdlog::level::off); }

struct RpcWorld::Impl {
  net::io_context io;
  devices::DeviceManager device_manager{io.get_executor(), device_options()};
  LinklessDevices devices{device_manager};
  std::unique_ptr<storage::HistoryStore> history = std::move(storage::HistoryStore::open(":memory:")).value();
  server::NotificationHub hub;
  server::StreamRegistry streams;
  daemon::DevicePublisher publisher{devices, hub, streams, std::chrono::milliseconds(25)};
  calibrations::CalibrationManager calibration{
      io.get_executor(), devices, calibrations::CalibrationOptions{},
      [this](std::string_view device, nlohmann::json event) {
        if (event.value("type", "") == "appParameters") publisher.app_parameters_changed(std::string(device));
        hub.publish_event(device, std::move(event));
      },
      history.get(), history.get()};
  std::unique_ptr<api::AppParameterSource> app_parameter_source =
      api::make_app_parameter_source(devices, calibration);
  const api::AppParameterSource* app_parameters = app_parameter_source.get();
  devices::ParameterFolderOnDisk parameter_folder{std::string()};  // no state directory: refuses paths
  FixedServerStatus status;
  api::MethodTable table;
  std::unique_ptr<api::Dispatcher> dispatcher;
  std::shared_ptr<api::testing::MemoryClient> client = std::make_shared<api::testing::MemoryClient>();

  Impl() {
    publisher.use_app_parameters([this](const std::string& device) { return calibration.app_parameters(device); });
    // The registrations of daemon/app.cpp, in its order; blocking work runs inline.
    api::register_server_methods(table, status);
    api::register_subscription_methods(table, publisher);
    api::register_device_methods(table, devices, &app_parameters);
    api::register_calibration_methods(table, calibration);
    api::register_parameter_methods(table, devices, calibration);
    api::register_parameter_file_methods(table, devices, calibration, &parameter_folder);
    api::register_history_methods(table, *history);
    dispatcher = std::make_unique<api::Dispatcher>(table, api::Limits{});
    device_manager.load();
    publisher.start();
  }

  ~Impl() {
    publisher.stop();
    calibration.shutdown();
    bool closed = false;
    device_manager.shutdown([&closed] { closed = true; });
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (!closed && std::chrono::steady_clock::now() < deadline) {
      io.restart();
      io.run_for(std::chrono::milliseconds(5));
    }
  }
};

RpcWorld::RpcWorld() : impl_(std::make_unique<Impl>()) {}
RpcWorld::~RpcWorld() = default;

std::optional<api::Reply> RpcWorld::call(std::string_view text, std::chrono::milliseconds timeout) {
  // The sink may run after a timeout, so what it writes outlives this call.
  struct Slot {
    std::mutex mutex;
    std::optional<api::Reply> reply;
  };
  auto slot = std::make_shared<Slot>();
  impl_->dispatcher->handle(text, impl_->client, [slot](api::Reply r) {
    std::lock_guard lock(slot->mutex);
    slot->reply = std::move(r);
  });
  const auto arrived = [&slot] {
    std::lock_guard lock(slot->mutex);
    return slot->reply.has_value();
  };
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!arrived() && std::chrono::steady_clock::now() < deadline) {
    impl_->io.restart();
    impl_->io.run_for(std::chrono::milliseconds(1));
  }
  std::optional<api::Reply> reply;
  {
    std::lock_guard lock(slot->mutex);
    reply = std::move(slot->reply);
  }
  if (reply)
    for (auto& hook : reply->after_queued) hook();
  impl_->io.restart();
  impl_->io.poll();  // what the reply set going (an activated subscription's first event)
  return reply;
}

const api::MethodTable& RpcWorld::table() const { return impl_->table; }
const api::Dispatcher& RpcWorld::dispatcher() const { return *impl_->dispatcher; }

}  // namespace shimmercal::fuzz
