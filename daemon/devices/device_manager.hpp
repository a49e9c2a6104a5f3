#pragma once
// DeviceManager: the daemon's api::DeviceService. It keeps the registry (persisted in the
// state directory), one DeviceConnection per registered device, the leases, and discovery
// (daemon/links scan). Thread-safe; requests are forwarded to the device's strand.
//
// Leases: every call that changes a device (connect, disconnect, configure, streaming,
// parameter writes, removal) takes the device for the calling client when nobody holds it,
// and is refused with deviceBusy (naming the holder) when another client does. A lease
// ends when its client's connection closes (noticed within a second) or with release().
// The daemon's own calls are internal and need none.
#include <boost/asio/any_io_executor.hpp>

#include <functional>
#include <memory>
#include <string>

#include "api/device_service.hpp"
#include "core/protocol/device_uri.hpp"
#include "daemon/devices/device_connection.hpp"
#include "daemon/links/scan.hpp"

namespace shimmercal::devices {

struct ManagerOptions {
  std::string state_dir;  // empty: the registry lives in memory only
  ConnectionOptions connection;
  links::ScanOptions scan;
};

class DeviceManager final : public api::DeviceService {
 public:
  DeviceManager(const boost::asio::any_io_executor& executor, ManagerOptions options);
  ~DeviceManager() override;
  DeviceManager(const DeviceManager&) = delete;
  DeviceManager& operator=(const DeviceManager&) = delete;

  // Reads the registry file; what was wrong with it is logged and kept in registry_status().
  void load();
  // A device the daemon provides itself (--simulate): given id, never persisted.
  Result<api::DeviceRecord> add_ephemeral(const std::string& uri, const std::string& name, const std::string& id);
  // Closes every device; `done` runs once all links are closed.
  void shutdown(std::function<void()> done);

  // api::DeviceService
  void scan(std::function<void(protocol::ScanResult)> done) override;
  Result<api::DeviceRecord> add(const std::string& uri, const std::string& name,
                                std::vector<Error>* warnings = nullptr) override;
  void remove(const std::string& device, const api::Caller& caller, Done<void> done) override;
  std::vector<api::DeviceSnapshot> list() const override;
  api::RegistryStatus registry_status() const override;
  Result<api::DeviceSnapshot> get(const std::string& device) const override;
  Result<api::LeaseClaim> acquire(const std::string& device, const api::Caller& caller) override;
  void give_back(const std::string& device, uint64_t taken) override;
  Result<void> release(const std::string& device, const api::Caller& caller) override;
  void connect(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override;
  void disconnect(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override;
  void configure(const std::string& device, const api::ConfigureRequest& request, const api::Caller& caller,
                 Done<api::DeviceSnapshot> done) override;
  void start_streaming(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override;
  void stop_streaming(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override;
  void read_parameters(const std::string& device, Done<api::DeviceSnapshot> done) override;
  void write_parameters(const std::string& device, const api::ParameterWrite& write, const api::Caller& caller,
                        Done<api::WriteReport> done) override;
  void reset_parameters(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) override;
  Result<uint64_t> add_sample_sink(const std::string& device, std::shared_ptr<api::SampleSink> sink) override;
  void remove_sample_sink(const std::string& device, uint64_t sink_id) override;
  uint64_t add_listener(std::shared_ptr<api::DeviceEventListener> listener) override;
  void remove_listener(uint64_t listener_id) override;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

// The id of a device: its Bluetooth address for bt:// URIs, else the canonical URI.
std::string device_id_for(const protocol::DeviceUri& uri);
// What devices.add can tell about a device path without opening it: refused when it does not
// exist or is not a character device; warnings for a character device that is not a terminal
// or that this process may not open.
Result<void> check_device_path(const std::string& path, std::vector<Error>& warnings);

}  // namespace shimmercal::devices
