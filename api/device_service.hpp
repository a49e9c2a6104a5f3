#pragma once
// The device service: what the device, params and stream methods of the API, and the
// calibration service, ask of the daemon's device manager (daemon/devices implements it).
// Calls may come from any thread. Methods that talk to a device reply through a callback,
// later and possibly on another thread; the others answer at once.
//
// Decoded samples leave a device through one path only: a SampleSink registered with
// add_sample_sink(). stream.subscribe and the calibration procedures both use it. Sinks and
// listeners are called on the device's strand, one call at a time per device: they must be
// quick and must not call back into the service synchronously.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/calibration/parameters.hpp"
#include "core/protocol/device_model.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/protocol/discovery.hpp"
#include "core/protocol/inquiry.hpp"
#include "core/sensors/sensors.hpp"
#include "core/util/error.hpp"
#include "core/util/math.hpp"

namespace shimmercal::api {

using sensors::SensorKind;

// disconnected -> connecting -> connected <-> streaming; reconnecting after a link loss
// (with backoff, until the link is back or the client disconnects).
enum class DeviceState : uint8_t { Disconnected, Connecting, Connected, Streaming, Reconnecting };
std::string_view device_state_name(DeviceState s);  // "disconnected", ...

struct DeviceCounters {
  uint64_t packets = 0;        // data packets decoded
  uint64_t bytes = 0;          // bytes received
  uint64_t crc_errors = 0;     // units whose CRC did not verify
  uint64_t garbage_bytes = 0;  // bytes dropped while resynchronising
  uint64_t garbage_runs = 0;
  uint64_t gaps = 0;           // timestamp gaps (each means one or more lost packets)
  uint64_t lost_packets = 0;   // packets missing according to the timestamps
  uint64_t reconnects = 0;     // automatic reconnections after a link loss
  uint64_t commands = 0;       // commands sent
  uint64_t timeouts = 0;       // commands without a reply in time
  uint64_t nacks = 0;          // commands the device refused
};

// The client that changes a device holds it; others may read and watch. A lease ends with
// the client's connection or with device.release.
struct LeaseHolder {
  uint64_t client_id = 0;
  std::string peer;   // "127.0.0.1:50312"
  std::string since;  // ISO 8601 UTC
};

// Device ids, one rule for every method and the registry: what devices.add makes of the URI
// (the Bluetooth address, else the canonical URI), 1 to kMaxDeviceIdLength characters
// without control characters. A URI whose id would break it is refused when it is added, so
// every registered device can be read, connected and removed.
inline constexpr std::size_t kMaxDeviceIdLength = 256;
Result<void> check_device_id(std::string_view id);

// A lease as a call holds it: the holder, and `taken` (non-zero) when this very call took it,
// so that the call gives it back when it fails (DeviceService::give_back): only calls that
// succeed keep a lease.
struct LeaseClaim {
  LeaseHolder holder;
  uint64_t taken = 0;
};

// Who calls: the API passes the client; the daemon's own calls (e.g. --simulate) are
// internal and need no lease. `alive` expires when the client's connection ends
// (ClientSession::lease_token: over HTTP as soon as the connection's last response is
// about to be written).
struct Caller {
  uint64_t client_id = 0;
  std::string peer;
  std::weak_ptr<const void> alive;

  static Caller internal() { return {}; }
  bool is_internal() const { return client_id == 0; }
};

// One entry of the device registry.
struct DeviceRecord {
  std::string id;     // stable: the Bluetooth address when known, else the canonical URI
  std::string uri;    // canonical spelling (core/protocol/device_uri.hpp)
  std::string name;   // for people; may be empty
  std::string added_at;  // ISO 8601 UTC
  bool ephemeral = false;  // not persisted (emulated devices of --simulate)
};

// The Shimmer3 has two accelerometers; the option says which one `accel` settings (and the
// accelerometer steps of a calibration) refer to. Shimmer2/2r have only the low-noise one.
enum class AccelOption : uint8_t { LowNoise, WideRange };
std::string_view accel_option_name(AccelOption o);  // "lowNoise", "wideRange"
std::optional<AccelOption> parse_accel_option(std::string_view name);

// Everything known about a device now. Identity, configuration and calibration stay from
// the last connection while the device is disconnected or reconnecting.
struct DeviceSnapshot {
  DeviceRecord record;
  DeviceState state = DeviceState::Disconnected;
  std::string reason;               // why it is in this state ("connected by 127.0.0.1:4711")
  std::optional<Error> last_error;  // of the last failed connect, command or link
  std::string link;                 // "tty /dev/pts/3" while a link is open
  protocol::CrcMode crc = protocol::CrcMode::Off;  // CRC on the device's units (LogAndStream >= 0.13.7)
  bool streaming_wanted = false;    // streaming resumes after a reconnect
  std::optional<protocol::DeviceDescription> description;
  std::optional<protocol::Inquiry> inquiry;             // rate, config bytes, channels
  std::array<std::optional<uint8_t>, 4> ranges{};       // range code by SensorKind
  AccelOption accel_option = AccelOption::LowNoise;
  // True when the calibration of every range was read from the calibration dump; false when
  // the firmware keeps one slot per sensor (then only the range current at the read is known).
  bool calibration_per_range = false;
  std::vector<protocol::StoredCalibration> calibration;  // every sensor the device has x every range
  std::optional<uint8_t> status_byte;    // LogAndStream status (docked, sensing, ...)
  std::optional<double> battery_volts;   // LogAndStream
  DeviceCounters counters;
  std::optional<LeaseHolder> lease;
};

struct RegistryStatus {
  std::string path;     // empty: no state directory, the registry lives in memory only
  std::string problem;  // set when the file could not be read (it was kept aside) or written
};

// A range by full scale in natural units (2 g, 500 deg/s, 1.3 Ga) or by the chip's code.
struct RangeRequest {
  std::optional<double> full_scale;
  std::optional<int> code;
};

struct ConfigureRequest {
  std::optional<double> rate_hz;
  std::optional<AccelOption> accel_option;
  std::optional<RangeRequest> accel_range;  // of the accelerometer the option selects
  std::optional<RangeRequest> wr_accel_range;  // of the wide-range accelerometer, whatever the option
  std::optional<RangeRequest> gyro_range;
  std::optional<RangeRequest> mag_range;
};

// Parameters to store on the device for one sensor, in the manual's units, at the current
// range or (calibration dump firmware) at another range.
struct ParameterWrite {
  SensorKind sensor = SensorKind::LnAccel;
  std::optional<RangeRequest> range;
  calibration::CalibrationParameters parameters;  // full precision: the device stores its best representation
  // Unit of the calibrated output ("local" or "Ga" for a magnetometer); it sets the magnitude
  // the stored values are judged at (protocol::typical_magnitude). Empty: the sensor's own.
  std::string output_unit = {};
};

struct WriteReport {
  protocol::StoredCalibration stored;  // what the read-back holds
  std::string method;                  // "calibrationBlock" or "calibrationDump"
  // What the stored values cost against the parameters asked for (as_stored figures).
  std::optional<protocol::StorageError> storage = {};
};

// ---- Samples

// One sensor in the samples of a stream, and the device parameters in effect for it.
struct SensorStream {
  SensorKind sensor = SensorKind::LnAccel;
  sensors::Chip chip = sensors::Chip::KXRB5_2042;
  uint8_t range_code = 0;
  double full_scale = 0;  // natural units (g, deg/s, Ga)
  calibration::CalibrationParameters parameters;
  protocol::ParameterSource source = protocol::ParameterSource::DatasheetDefault;
};

// What the samples of a stream mean. `generation` changes whenever that changes (start,
// configuration, parameters written, reconnect), so a sink can rebuild what it derived.
struct StreamLayout {
  uint64_t generation = 0;
  double rate_hz = 0;
  uint32_t period_ticks = 0;           // 32768 Hz ticks between samples
  std::vector<SensorStream> sensors;   // the order of the Raw3 values of each sample
};

// Samples decoded from one read of the link. Views valid during the call only.
struct SampleBatch {
  std::string_view device;
  const StreamLayout* layout = nullptr;
  std::span<const uint64_t> ticks;  // per sample: 32768 Hz device clock, unwrapped on this connection
  std::span<const Raw3> raw;        // ticks.size() * layout->sensors.size() values, sample by sample
  uint32_t lost_before = 0;         // packets lost (timestamp gaps) since the previous batch

  std::size_t size() const { return ticks.size(); }
  const Raw3& at(std::size_t sample, std::size_t sensor_index) const {
    return raw[sample * layout->sensors.size() + sensor_index];
  }
};

// ---- Events

enum class DeviceEventType : uint8_t {
  Added,       // registered
  Removed,     // unregistered
  State,       // state changed (reason says why)
  Configured,  // rate, ranges or accelerometer option changed
  Parameters,  // the calibration memory was read, written or reset
  Counters,    // periodic counters while connected
  Lease,       // lease taken or released
};
std::string_view device_event_name(DeviceEventType t);  // "deviceState", ...

struct DeviceEvent {
  DeviceEventType type = DeviceEventType::State;
  std::string device;
  DeviceState state = DeviceState::Disconnected;
  DeviceState previous = DeviceState::Disconnected;
  std::string reason;
  std::optional<Error> error;       // the failure behind a state change, if any
  DeviceCounters counters;          // Counters (and State) events
  std::optional<LeaseHolder> lease; // Lease events: the new holder, none when released
};

class DeviceEventListener {
 public:
  virtual ~DeviceEventListener() = default;
  virtual void on_device_event(const DeviceEvent& event) = 0;
};

// Receives the decoded samples of one device and its events.
class SampleSink : public DeviceEventListener {
 public:
  virtual void on_samples(const SampleBatch& batch) = 0;
  void on_device_event(const DeviceEvent&) override {}
};

// ---- The service

class DeviceService {
 public:
  template <class T>
  using Done = std::function<void(Result<T>)>;

  virtual ~DeviceService() = default;

  // Discovery (never fails; problems are messages in the result).
  virtual void scan(std::function<void(protocol::ScanResult)> done) = 0;

  // Registry. add() of a URI already registered returns its record. It checks what it can at
  // once (a device path exists and is a character device; the id follows check_device_id)
  // and refuses the rest; what only a connect can tell goes to `warnings` (a character device
  // that is not a terminal, one this process may not open).
  virtual Result<DeviceRecord> add(const std::string& uri, const std::string& name,
                                   std::vector<Error>* warnings = nullptr) = 0;
  virtual void remove(const std::string& device, const Caller& caller, Done<void> done) = 0;
  virtual std::vector<DeviceSnapshot> list() const = 0;
  virtual RegistryStatus registry_status() const = 0;
  virtual Result<DeviceSnapshot> get(const std::string& device) const = 0;

  // Leases: taken implicitly by every call that changes the device, and kept only when the call
  // succeeds; deviceBusy names the holder when another client has it. give_back() ends the
  // lease a failed call took (LeaseClaim::taken), if it is still that lease.
  virtual Result<LeaseClaim> acquire(const std::string& device, const Caller& caller) = 0;
  virtual void give_back(const std::string& device, uint64_t taken) = 0;
  virtual Result<void> release(const std::string& device, const Caller& caller) = 0;

  virtual void connect(const std::string& device, const Caller& caller, Done<DeviceSnapshot> done) = 0;
  virtual void disconnect(const std::string& device, const Caller& caller, Done<DeviceSnapshot> done) = 0;
  virtual void configure(const std::string& device, const ConfigureRequest& request, const Caller& caller,
                         Done<DeviceSnapshot> done) = 0;
  virtual void start_streaming(const std::string& device, const Caller& caller, Done<DeviceSnapshot> done) = 0;
  virtual void stop_streaming(const std::string& device, const Caller& caller, Done<DeviceSnapshot> done) = 0;

  // Calibration memory: read it again, write one sensor with read-back verification
  // (writeVerifyFailed when the device holds something else), reset to the defaults.
  virtual void read_parameters(const std::string& device, Done<DeviceSnapshot> done) = 0;
  virtual void write_parameters(const std::string& device, const ParameterWrite& write, const Caller& caller,
                                Done<WriteReport> done) = 0;
  virtual void reset_parameters(const std::string& device, const Caller& caller, Done<DeviceSnapshot> done) = 0;

  // Samples and events of one device; the id is for removal. No calls after removal returns
  // (one already running on the device's strand may finish).
  virtual Result<uint64_t> add_sample_sink(const std::string& device, std::shared_ptr<SampleSink> sink) = 0;
  virtual void remove_sample_sink(const std::string& device, uint64_t sink_id) = 0;
  // Events of every device.
  virtual uint64_t add_listener(std::shared_ptr<DeviceEventListener> listener) = 0;
  virtual void remove_listener(uint64_t listener_id) = 0;
};

}  // namespace shimmercal::api
