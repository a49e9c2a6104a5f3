#include "daemon/devices/device_manager.hpp"

#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include <boost/asio/steady_timer.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <vector>

#include "core/protocol/device_uri.hpp"
#include "core/util/iso_time.hpp"
#include "daemon/devices/registry.hpp"
#include "daemon/devices/subscriber_list.hpp"
#include "daemon/links/link.hpp"

namespace shimmercal::devices {

namespace asio = boost::asio;

namespace {

std::string now_iso() { return iso8601_utc(std::chrono::system_clock::now()); }

std::string describe(const api::Caller& c) {
  return c.is_internal() ? std::string("the daemon") : fmt::format("client {} ({})", c.client_id, c.peer);
}

Error not_found(const std::string& id) {
  return make_error("deviceNotFound", fmt::format("no device \"{}\" is registered", id),
                    "devices.list shows the registered devices; devices.add registers one");
}

}  // namespace

Result<void> check_device_path(const std::string& path, std::vector<Error>& warnings) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int err = errno;
    if (err == ENOENT || err == ENOTDIR)
      return make_error("noSuchDevice", fmt::format("{} does not exist", path),
                        "check the path: a USB dock appears as /dev/ttyUSB<n>, a bound Bluetooth port as "
                        "/dev/rfcomm<n> (devices.scan lists what this host has)");
    if (err == EACCES) {
      warnings.push_back(make_error("permissionDenied",
                                    fmt::format("{} cannot be examined by the daemon (permission denied)", path),
                                    "connecting will fail until the daemon's user may open it"));
      return {};
    }
    return make_error("noSuchDevice", fmt::format("{} cannot be examined: {}", path, std::strerror(err)), "");
  }
  if (!S_ISCHR(st.st_mode))
    return make_error("notASerialPort",
                      fmt::format("{} is {}, not a serial port or terminal", path, links::file_kind_phrase(st.st_mode)),
                      "name the serial port, rfcomm or pseudo-terminal the Shimmer is on, e.g. /dev/rfcomm0 or "
                      "/dev/ttyUSB0 (devices.scan lists them); a TCP bridge is tcp://HOST:PORT");
  // A character device: a terminal when the kernel files it under the tty subsystem.
  std::error_code ec;
  const auto subsystem = std::filesystem::canonical(
      fmt::format("/sys/dev/char/{}:{}/subsystem", major(st.st_rdev), minor(st.st_rdev)), ec);
  if (!ec && subsystem.filename() != "tty")
    warnings.push_back(make_error("notASerialPort",
                                  fmt::format("{} is a character device of the kernel's {} subsystem, not a "
                                              "terminal: connecting to it will fail",
                                              path, subsystem.filename().string()),
                                  "remove it (devices.remove) and add the serial port the Shimmer is on"));
  if (::access(path.c_str(), R_OK | W_OK) != 0)
    warnings.push_back(make_error("permissionDenied",
                                  fmt::format("the daemon may not open {} for reading and writing", path),
                                  "add the daemon's user to the group that owns it (dialout for serial ports), "
                                  "then connect"));
  return {};
}

std::string device_id_for(const protocol::DeviceUri& uri) {
  if (uri.scheme == protocol::UriScheme::Bluetooth) return uri.bt_address.to_string();
  return protocol::to_string(uri);
}

struct DeviceManager::State : std::enable_shared_from_this<State> {
  struct Lease {
    api::LeaseHolder holder;
    std::weak_ptr<const void> alive;
    uint64_t serial = 0;  // which taking of the lease this is (give_back)
  };
  // What a call that changes the device holds: the connection, and the serial of the lease
  // when this call took it (0 when the caller held it already, or is the daemon).
  struct Taken {
    std::shared_ptr<DeviceConnection> connection;
    uint64_t fresh = 0;
  };
  struct Entry {
    std::shared_ptr<DeviceConnection> connection;
    std::optional<Lease> lease;
  };

  State(const asio::any_io_executor& e, ManagerOptions o)
      : io(e), options(std::move(o)), file(options.state_dir), log(spdlog::default_logger()->clone("devices")),
        lease_timer(e) {}

  asio::any_io_executor io;
  ManagerOptions options;
  RegistryFile file;
  std::shared_ptr<spdlog::logger> log;
  asio::steady_timer lease_timer;

  mutable std::mutex mutex;
  std::vector<std::string> order;  // registration order
  std::map<std::string, Entry> entries;
  std::string registry_problem;
  bool closing = false;
  uint64_t next_lease = 1;

  SubscriberList<api::DeviceEventListener> listeners;

  void emit(const api::DeviceEvent& e) {
    listeners.for_each([&e](api::DeviceEventListener& l) { l.on_device_event(e); });
  }

  void emit_registry(api::DeviceEventType type, const std::string& device, std::string reason) {
    api::DeviceEvent e;
    e.type = type;
    e.device = device;
    e.reason = std::move(reason);
    emit(e);
  }

  static api::DeviceEvent lease_event(const std::string& device, std::optional<api::LeaseHolder> holder,
                                      std::string reason) {
    api::DeviceEvent e;
    e.type = api::DeviceEventType::Lease;
    e.device = device;
    e.lease = std::move(holder);
    e.reason = std::move(reason);
    return e;
  }

  std::shared_ptr<DeviceConnection> make_connection(api::DeviceRecord record) {
    std::weak_ptr<State> weak = weak_from_this();
    return std::make_shared<DeviceConnection>(io, std::move(record), options.connection,
                                              [weak](const api::DeviceEvent& e) {
                                                if (auto self = weak.lock()) self->emit(e);
                                              });
  }

  std::vector<api::DeviceRecord> records_locked() const {
    std::vector<api::DeviceRecord> out;
    for (const auto& id : order) out.push_back(entries.at(id).connection->record());
    return out;
  }

  api::DeviceSnapshot snapshot_locked(const Entry& e) const {
    api::DeviceSnapshot s = e.connection->snapshot();
    if (e.lease && !e.lease->alive.expired()) s.lease = e.lease->holder;
    return s;
  }

  Result<api::DeviceSnapshot> snapshot(const std::string& id) const {
    std::lock_guard lock(mutex);
    const auto it = entries.find(id);
    if (it == entries.end()) return not_found(id);
    return snapshot_locked(it->second);
  }

  // Checks the lease and takes it when it is free. Events go out after the lock is released.
  Result<Taken> take(const std::string& id, const api::Caller& caller, std::vector<api::DeviceEvent>& events) {
    const auto it = entries.find(id);
    if (it == entries.end()) return not_found(id);
    Entry& e = it->second;
    if (caller.is_internal()) return Taken{e.connection, 0};
    if (e.lease && e.lease->alive.expired()) {
      events.push_back(lease_event(id, std::nullopt, fmt::format("the connection of client {} ended", e.lease->holder.client_id)));
      e.lease.reset();
    }
    if (e.lease && e.lease->holder.client_id != caller.client_id) {
      const auto& h = e.lease->holder;
      return make_error("deviceBusy",
                        fmt::format("device {} is held by client {} ({}) since {}", id, h.client_id, h.peer, h.since),
                        "others can watch it (device.get, stream.subscribe, events.subscribe); only the holder "
                        "changes it, until that client disconnects or calls device.release");
    }
    if (e.lease) return Taken{e.connection, 0};
    e.lease = Lease{api::LeaseHolder{caller.client_id, caller.peer, now_iso()}, caller.alive, next_lease++};
    events.push_back(lease_event(id, e.lease->holder, fmt::format("taken by {}", describe(caller))));
    return Taken{e.connection, e.lease->serial};
  }

  Result<Taken> take(const std::string& id, const api::Caller& caller) {
    std::vector<api::DeviceEvent> events;
    Result<Taken> r = not_found(id);
    {
      std::lock_guard lock(mutex);
      r = take(id, caller, events);
    }
    for (const auto& e : events) emit(e);
    return r;
  }

  // Ends the lease `serial` if it is still the one held: the call that took it failed.
  void give_back(const std::string& id, uint64_t serial) {
    std::optional<api::DeviceEvent> event;
    {
      std::lock_guard lock(mutex);
      const auto it = entries.find(id);
      if (it == entries.end() || !it->second.lease || it->second.lease->serial != serial) return;
      event = lease_event(id, std::nullopt,
                          fmt::format("given back: the call of client {} that took it failed",
                                      it->second.lease->holder.client_id));
      it->second.lease.reset();
    }
    emit(*event);
  }

  // `done`, giving the lease `fresh` back first when the call fails.
  template <class T>
  Done<T> keep_lease_on_success(const std::string& id, uint64_t fresh, Done<T> done) {
    if (!fresh) return done;
    return [weak = weak_from_this(), id, fresh, done = std::move(done)](Result<T> r) {
      if (!r)
        if (auto self = weak.lock()) self->give_back(id, fresh);
      done(std::move(r));
    };
  }

  Result<std::shared_ptr<DeviceConnection>> find(const std::string& id) const {
    std::lock_guard lock(mutex);
    const auto it = entries.find(id);
    if (it == entries.end()) return not_found(id);
    return it->second.connection;
  }

  // A connection's completion: the snapshot (with the lease) or the error.
  static DeviceConnection::Done reply_snapshot(std::weak_ptr<State> weak, std::string id,
                                               Done<api::DeviceSnapshot> done) {
    return [weak, id = std::move(id), done = std::move(done)](Result<void> r) {
      if (!r) return done(r.error());
      auto self = weak.lock();
      if (!self) return done(make_error("shuttingDown", "the daemon is stopping"));
      done(self->snapshot(id));
    };
  }

  Result<void> save_locked() {
    auto saved = file.save(records_locked());
    if (!saved) {
      registry_problem = saved.error().message;
      log->error("{}", saved.error().message);
    } else {
      registry_problem.clear();
    }
    return saved;
  }

  // Registers `record`, or returns the record already registered under its id or URI.
  Result<api::DeviceRecord> add(api::DeviceRecord record) {
    {
      std::lock_guard lock(mutex);
      if (closing) return make_error("shuttingDown", "the daemon is stopping");
      for (const auto& [id, e] : entries)
        if (id == record.id || e.connection->record().uri == record.uri) return e.connection->record();
      entries[record.id] = Entry{make_connection(record), std::nullopt};
      order.push_back(record.id);
      if (!record.ephemeral) {
        if (auto saved = save_locked(); !saved) {
          // Not persisted: undo, so what the client sees matches what survives a restart.
          entries.erase(record.id);
          order.pop_back();
          return saved.error();
        }
      }
    }
    log->info("registered {} ({}{})", record.id, record.uri, record.ephemeral ? ", emulated" : "");
    emit_registry(api::DeviceEventType::Added, record.id, record.uri);
    return record;
  }

  void sweep_leases() {
    std::vector<api::DeviceEvent> events;
    {
      std::lock_guard lock(mutex);
      for (auto& [id, e] : entries) {
        if (e.lease && e.lease->alive.expired()) {
          events.push_back(lease_event(id, std::nullopt,
                                       fmt::format("the connection of client {} ended", e.lease->holder.client_id)));
          e.lease.reset();
        }
      }
    }
    for (const auto& e : events) emit(e);
  }

  void arm_lease_timer() {
    lease_timer.expires_after(std::chrono::seconds(1));
    lease_timer.async_wait([weak = weak_from_this()](const boost::system::error_code& ec) {
      auto self = weak.lock();
      if (ec || !self) return;
      self->sweep_leases();
      self->arm_lease_timer();
    });
  }
};

DeviceManager::DeviceManager(const asio::any_io_executor& executor, ManagerOptions options)
    : state_(std::make_shared<State>(executor, std::move(options))) {
  state_->arm_lease_timer();
}

DeviceManager::~DeviceManager() {
  state_->lease_timer.cancel();
  std::lock_guard lock(state_->mutex);
  state_->closing = true;
  for (auto& [id, e] : state_->entries) e.connection->shutdown();
}

void DeviceManager::load() {
  auto loaded = state_->file.load();
  std::lock_guard lock(state_->mutex);
  std::string problems;
  for (const auto& p : loaded.problems) {
    state_->log->error("device registry: {}", p);
    problems += (problems.empty() ? "" : "; ") + p;
  }
  state_->registry_problem = problems;
  for (auto& r : loaded.records) {
    if (state_->entries.count(r.id)) continue;
    state_->order.push_back(r.id);
    state_->entries[r.id] = State::Entry{state_->make_connection(r), std::nullopt};
  }
  if (state_->file.persistent())
    state_->log->info("{} device(s) in the registry {}", loaded.records.size(), state_->file.path());
  else
    state_->log->warn("no state directory: the device registry is not saved");
}

Result<api::DeviceRecord> DeviceManager::add_ephemeral(const std::string& uri, const std::string& name,
                                                       const std::string& id) {
  auto parsed = protocol::parse_device_uri(uri);
  if (!parsed) return parsed.error();
  return state_->add(api::DeviceRecord{id, protocol::to_string(*parsed), name, now_iso(), true});
}

void DeviceManager::shutdown(std::function<void()> done) {
  state_->lease_timer.cancel();
  std::vector<std::shared_ptr<DeviceConnection>> all;
  {
    std::lock_guard lock(state_->mutex);
    state_->closing = true;
    for (auto& [id, e] : state_->entries) all.push_back(e.connection);
  }
  if (all.empty()) {
    if (done) done();
    return;
  }
  auto left = std::make_shared<std::atomic<std::size_t>>(all.size());
  auto finish = std::make_shared<std::function<void()>>(std::move(done));
  for (auto& c : all)
    c->shutdown([left, finish] {
      if (--*left == 0 && *finish) (*finish)();
    });
}

void DeviceManager::scan(std::function<void(protocol::ScanResult)> done) {
  links::async_scan(state_->io, state_->options.scan, std::move(done));
}

Result<api::DeviceRecord> DeviceManager::add(const std::string& uri, const std::string& name,
                                             std::vector<Error>* warnings) {
  auto parsed = protocol::parse_device_uri(uri);
  if (!parsed) return parsed.error();
  const std::string id = device_id_for(*parsed);
  if (auto valid = api::check_device_id(id); !valid) return valid.error();
  std::vector<Error> found;
  if (parsed->scheme == protocol::UriScheme::Path || parsed->scheme == protocol::UriScheme::Serial ||
      parsed->scheme == protocol::UriScheme::Tty) {
    if (auto usable = check_device_path(parsed->path, found); !usable) return usable.error();
  }
  auto added = state_->add(api::DeviceRecord{id, protocol::to_string(*parsed), name, now_iso(), false});
  if (added && warnings) *warnings = std::move(found);
  return added;
}

void DeviceManager::remove(const std::string& device, const api::Caller& caller, Done<void> done) {
  std::vector<api::DeviceEvent> events;
  std::shared_ptr<DeviceConnection> connection;
  {
    std::lock_guard lock(state_->mutex);
    auto taken = state_->take(device, caller, events);
    if (!taken) {
      done(taken.error());
      return;
    }
    connection = taken->connection;
    const bool ephemeral = connection->record().ephemeral;
    state_->entries.erase(device);
    std::erase(state_->order, device);
    // A failed write is logged and shown by registry_status(); the device is gone either way.
    if (!ephemeral) (void)state_->save_locked();
  }
  for (const auto& e : events) state_->emit(e);
  state_->log->info("removed {} ({})", device, describe(caller));
  connection->shutdown([weak = std::weak_ptr<State>(state_), device, done = std::move(done)] {
    if (auto self = weak.lock()) self->emit_registry(api::DeviceEventType::Removed, device, "removed");
    done(Result<void>{});
  });
}

std::vector<api::DeviceSnapshot> DeviceManager::list() const {
  std::lock_guard lock(state_->mutex);
  std::vector<api::DeviceSnapshot> out;
  for (const auto& id : state_->order) out.push_back(state_->snapshot_locked(state_->entries.at(id)));
  return out;
}

api::RegistryStatus DeviceManager::registry_status() const {
  std::lock_guard lock(state_->mutex);
  return api::RegistryStatus{state_->file.path(), state_->registry_problem};
}

Result<api::DeviceSnapshot> DeviceManager::get(const std::string& device) const { return state_->snapshot(device); }

Result<api::LeaseClaim> DeviceManager::acquire(const std::string& device, const api::Caller& caller) {
  if (caller.is_internal()) return make_error("invalidParams", "the daemon does not take leases");
  auto taken = state_->take(device, caller);
  if (!taken) return taken.error();
  auto s = state_->snapshot(device);
  if (!s) return s.error();
  // No holder in the snapshot: the caller's connection has ended meanwhile.
  return api::LeaseClaim{s->lease.value_or(api::LeaseHolder{caller.client_id, caller.peer, now_iso()}), taken->fresh};
}

void DeviceManager::give_back(const std::string& device, uint64_t taken) { state_->give_back(device, taken); }

Result<void> DeviceManager::release(const std::string& device, const api::Caller& caller) {
  std::optional<api::DeviceEvent> event;
  {
    std::lock_guard lock(state_->mutex);
    const auto it = state_->entries.find(device);
    if (it == state_->entries.end()) return not_found(device);
    auto& lease = it->second.lease;
    if (lease && !lease->alive.expired() && lease->holder.client_id != caller.client_id)
      return make_error("deviceBusy",
                        fmt::format("device {} is held by client {} ({}), not by this client", device,
                                    lease->holder.client_id, lease->holder.peer),
                        "only the holder can release it");
    if (lease) {
      event = State::lease_event(device, std::nullopt, fmt::format("released by {}", describe(caller)));
      lease.reset();
    }
  }
  if (event) state_->emit(*event);
  return {};
}

void DeviceManager::connect(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->connect(fmt::format("connect requested by {}", describe(caller)),
                         State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

void DeviceManager::disconnect(const std::string& device, const api::Caller& caller, Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->disconnect(fmt::format("disconnected by {}", describe(caller)),
                            State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

void DeviceManager::configure(const std::string& device, const api::ConfigureRequest& request,
                              const api::Caller& caller, Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->configure(request, State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

void DeviceManager::start_streaming(const std::string& device, const api::Caller& caller,
                                    Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->start_streaming(State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

void DeviceManager::stop_streaming(const std::string& device, const api::Caller& caller,
                                   Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->stop_streaming(State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

void DeviceManager::read_parameters(const std::string& device, Done<api::DeviceSnapshot> done) {
  auto c = state_->find(device);
  if (!c) return done(c.error());
  (*c)->read_calibration(State::reply_snapshot(state_, device, std::move(done)));
}

void DeviceManager::write_parameters(const std::string& device, const api::ParameterWrite& write,
                                     const api::Caller& caller, Done<api::WriteReport> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->write_calibration(write, state_->keep_lease_on_success(device, c->fresh, std::move(done)));
}

void DeviceManager::reset_parameters(const std::string& device, const api::Caller& caller,
                                     Done<api::DeviceSnapshot> done) {
  auto c = state_->take(device, caller);
  if (!c) return done(c.error());
  c->connection->reset_calibration(State::reply_snapshot(state_, device, state_->keep_lease_on_success(device, c->fresh, std::move(done))));
}

Result<uint64_t> DeviceManager::add_sample_sink(const std::string& device, std::shared_ptr<api::SampleSink> sink) {
  auto c = state_->find(device);
  if (!c) return c.error();
  return (*c)->add_sink(std::move(sink));
}

void DeviceManager::remove_sample_sink(const std::string& device, uint64_t sink_id) {
  if (auto c = state_->find(device); c) (*c)->remove_sink(sink_id);
}

uint64_t DeviceManager::add_listener(std::shared_ptr<api::DeviceEventListener> listener) {
  return state_->listeners.add(std::move(listener));
}

void DeviceManager::remove_listener(uint64_t listener_id) { state_->listeners.remove(listener_id); }

}  // namespace shimmercal::devices
