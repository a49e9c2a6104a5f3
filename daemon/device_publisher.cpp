#include "daemon/device_publisher.hpp"

#include <fmt/format.h>

#include <cmath>
#include <algorithm>
#include <atomic>
#include <map>
#include <mutex>

#include "api/client.hpp"
#include "api/device_methods.hpp"
#include "api/jsonrpc.hpp"
#include "core/calibration/parameters.hpp"

namespace shimmercal::daemon {

using nlohmann::json;

std::vector<api::StreamChannel> stream_channels(const std::vector<api::SensorStream>& sensors, bool calibrated,
                                                const std::vector<std::string>& calibrated_units) {
  std::vector<api::StreamChannel> out;
  for (std::size_t i = 0; i < sensors.size(); ++i) {
    const auto& s = sensors[i];
    std::string unit = "counts";
    if (calibrated) {
      const auto* table = sensors::find_sensor_chip(s.sensor, s.chip);
      unit = i < calibrated_units.size() && !calibrated_units[i].empty() ? calibrated_units[i]
             : table                                                     ? std::string(sensors::unit_symbol(table->unit))
                                                                         : "counts";
    }
    for (const char* axis : {"X", "Y", "Z"}) out.push_back({std::string(sensors::sensor_api_name(s.sensor)) + axis, unit});
  }
  return out;
}

StreamDataText::StreamDataText(std::string_view device, std::string_view kind,
                               const std::vector<api::StreamChannel>& channels)
    : columns_(channels.size()) {
  json names = json::array(), units = json::array();
  for (const auto& c : channels) {
    names.push_back(c.name);
    units.push_back(c.unit);
  }
  head_ = fmt::format(R"({{"channels":{},"device":{},"kind":{},"lost":)", api::to_text(names),
                      api::to_text(json(device)), api::to_text(json(kind)));
  units_ = fmt::format(R"(,"units":{}}})", api::to_text(units));
}

std::string StreamDataText::batch(uint64_t seq, double t0_s, double rate_hz, uint32_t lost,
                                  std::span<const double> values) const {
  std::string out;
  // About 9 characters a value ("-1234.0,", "9.8123,").
  out.reserve(head_.size() + units_.size() + 96 + values.size() * 9);
  out += head_;
  out += std::to_string(lost);
  out += R"(,"rate_hz":)";
  api::append_json_number(out, rate_hz);
  out += R"(,"samples":[)";
  const std::size_t rows = columns_ == 0 ? 0 : values.size() / columns_;
  for (std::size_t r = 0; r < rows; ++r) {
    if (r) out += ',';
    out += '[';
    for (std::size_t c = 0; c < columns_; ++c) {
      if (c) out += ',';
      api::append_json_number(out, values[r * columns_ + c]);
    }
    out += ']';
  }
  out += R"(],"seq":)";
  out += std::to_string(seq);
  out += R"(,"t0":)";
  api::append_json_number(out, t0_s);
  out += units_;
  return out;
}

namespace {

constexpr double kTicksPerSecond = 32768.0;

// Calibrated values are rounded to 4 decimals: far below any sensor's resolution, and the
// shortest decimal form keeps the notifications small.
double round4(double v) { return std::round(v * 1e4) / 1e4; }

// The topic of a stream at 1/factor of the device rate ("stream/<device>/<kind>/every-<factor>").
std::string decimated_topic(const std::string& device, std::string_view kind, int factor) {
  const auto base = api::stream_topic(device, kind);
  return factor == 1 ? base : fmt::format("{}/every-{}", base, factor);
}

// The display rates asked for on one device, as divisors of its sampling rate (1 is the
// full rate). stream.subscribe adds to it from API threads; the sink reads it on the strand.
struct Decimations {
  std::mutex mutex;
  std::vector<int> factors{1};
  std::atomic<uint64_t> version{1};
  // Bumped when the application's parameters of the device change: the calibrated streams
  // take them up with the next samples.
  std::atomic<uint64_t> app_parameters_version{0};

  void add(int factor) {
    std::lock_guard lock(mutex);
    if (std::find(factors.begin(), factors.end(), factor) != factors.end()) return;
    factors.push_back(factor);
    ++version;
  }
};

// One device's samples to its stream topics (raw and calibrated, at the full rate and at
// every display rate asked for). Called on the device's strand only (one call at a time),
// so it needs no lock of its own.
class DeviceSink final : public api::SampleSink {
 public:
  DeviceSink(std::string device, server::NotificationHub& hub, server::StreamRegistry& streams,
             std::chrono::milliseconds batch, std::shared_ptr<Decimations> decimations,
             DevicePublisher::AppParametersLookup app_parameters)
      : device_(std::move(device)), hub_(hub), streams_(streams), batch_(batch), decimations_(std::move(decimations)),
        app_parameters_(std::move(app_parameters)) {}

  void on_samples(const api::SampleBatch& b) override {
    if (decimations_->version != decimations_version_) sync_decimations();
    if (b.layout->generation != generation_) {
      adopt(*b.layout);
    } else if (decimations_->app_parameters_version != app_parameters_version_) {
      for (auto& p : pending_) flush(p);
      derive();
    }
    const std::size_t n_sensors = b.layout->sensors.size();
    for (Pending& p : pending_) {
      const bool wanted = hub_.has_subscribers(p.topic);
      if (!wanted) p.clear();
      else p.lost += b.lost_before;
      // The samples of this chunk the topic takes (every factor-th, from its phase).
      const std::size_t first = std::size_t((p.factor - p.phase) % p.factor);
      const std::size_t chunk = first < b.size() ? (b.size() - 1 - first) / std::size_t(p.factor) + 1 : 0;
      std::size_t left = chunk;
      for (std::size_t i = 0; i < b.size(); ++i) {
        // The phase runs on while nobody listens, so every subscriber of a rate gets the same samples.
        const bool take = p.phase == 0;
        p.phase = (p.phase + 1) % p.factor;
        if (!wanted || !take) continue;
        // A chunk of more than a batch (a backlog): cut it into batches of the nominal size,
        // leaving at least half a batch for the last one.
        if (p.ticks.size() >= p.batch_samples && 2 * left >= p.batch_samples) flush(p);
        --left;
        p.ticks.push_back(b.ticks[i]);
        for (std::size_t s = 0; s < n_sensors; ++s) {
          const Raw3& raw = b.at(i, s);
          if (!p.calibrated) {
            p.values.insert(p.values.end(), {double(raw[0]), double(raw[1]), double(raw[2])});
          } else {
            const Vec3 c = calibrators_[s].apply(raw);
            p.values.insert(p.values.end(), {round4(c[0]), round4(c[1]), round4(c[2])});
          }
        }
      }
      // Batches end with a chunk: flushed once nearer the nominal size than another chunk
      // like this one would take it (held samples >= nominal - chunk / 2). With reads paced
      // on the batch interval, every paced read is one batch, delivered as soon as it is
      // read; with one packet per read it is the nominal count.
      if (wanted && !p.ticks.empty() && 2 * p.ticks.size() + chunk >= 2 * p.batch_samples) flush(p);
    }
  }

  void on_device_event(const api::DeviceEvent& e) override {
    if (e.type != api::DeviceEventType::State || e.state == api::DeviceState::Streaming) return;
    if (e.previous != api::DeviceState::Streaming) return;
    for (auto& p : pending_) flush(p);
    streams_.remove_device(device_);
    generation_ = 0;  // registered again with the next samples
  }

 private:
  struct Pending {
    std::string topic;
    bool calibrated = false;
    int factor = 1;
    int phase = 0;
    std::size_t batch_samples = 1;
    uint64_t seq = 0;
    uint32_t lost = 0;
    std::vector<uint64_t> ticks;
    std::vector<double> values;
    std::optional<StreamDataText> text;  // from the layout
    void clear() {
      ticks.clear();
      values.clear();
      lost = 0;
    }
  };

  void sync_decimations() {
    std::vector<int> factors;
    {
      std::lock_guard lock(decimations_->mutex);
      factors = decimations_->factors;
      decimations_version_ = decimations_->version;
    }
    for (const int f : factors) {
      for (const bool calibrated : {false, true}) {
        const auto topic = decimated_topic(device_, calibrated ? "calibrated" : "raw", f);
        if (std::any_of(pending_.begin(), pending_.end(), [&](const Pending& p) { return p.topic == topic; })) continue;
        Pending p;
        p.topic = topic;
        p.calibrated = calibrated;
        p.factor = f;
        pending_.push_back(std::move(p));
        generation_ = 0;  // fill in channels and batch sizes
      }
    }
  }

  void adopt(const api::StreamLayout& layout) {
    for (auto& p : pending_) flush(p);
    generation_ = layout.generation;
    rate_hz_ = layout.rate_hz;
    sensors_ = layout.sensors;
    derive();
  }

  // Calibrators, channels and batch sizes from the layout and the application's parameters:
  // a calibrated stream applies the application's parameters of a (sensor, range) when it
  // holds some (a solved run, manual entry), so a calibration can be checked live before it
  // is written; else the device's.
  void derive() {
    app_parameters_version_ = decimations_->app_parameters_version;
    const std::vector<api::AppParameters> app = app_parameters_ ? app_parameters_(device_) : std::vector<api::AppParameters>{};
    calibrators_.clear();
    std::vector<std::string> units;
    for (const auto& s : sensors_) {
      const api::AppParameters* in_app = nullptr;
      for (const auto& a : app)
        if (a.sensor == s.sensor && a.range_code == s.range_code) in_app = &a;
      auto c = calibration::Calibrator::create(in_app ? in_app->parameters : s.parameters);
      units.push_back(in_app && c ? in_app->output_unit : std::string());
      if (!c) {
        // Parameters that cannot calibrate: the chip's datasheet values instead (never NaN).
        const auto d = sensors::default_parameters(s.sensor, s.chip, s.range_code);
        c = calibration::Calibrator::create(d ? *d : calibration::CalibrationParameters{});
      }
      calibrators_.push_back(*c);
    }
    for (const bool calibrated : {false, true}) {
      const auto channels = stream_channels(sensors_, calibrated, units);
      for (auto& p : pending_) {
        if (p.calibrated != calibrated) continue;
        p.text.emplace(device_, calibrated ? "calibrated" : "raw", channels);
        p.phase = 0;
        p.batch_samples = std::max<std::size_t>(
            1, static_cast<std::size_t>(std::lround(rate_hz_ / p.factor * double(batch_.count()) / 1000.0)));
      }
      streams_.add(device_, calibrated ? "calibrated" : "raw", server::StreamRegistry::Source{rate_hz_, channels});
    }
  }

  void flush(Pending& p) {
    if (p.ticks.empty()) return;
    if (p.text)
      hub_.publish_text(p.topic, p.text->batch(++p.seq, double(p.ticks.front()) / kTicksPerSecond, rate_hz_ / p.factor,
                                             p.lost, p.values));
    p.clear();
  }

  std::string device_;
  server::NotificationHub& hub_;
  server::StreamRegistry& streams_;
  std::chrono::milliseconds batch_;
  std::shared_ptr<Decimations> decimations_;
  uint64_t decimations_version_ = 0;
  DevicePublisher::AppParametersLookup app_parameters_;
  uint64_t app_parameters_version_ = 0;
  uint64_t generation_ = 0;
  double rate_hz_ = 0;
  std::vector<api::SensorStream> sensors_;  // of the layout adopted
  std::vector<calibration::Calibrator> calibrators_;
  std::vector<Pending> pending_;
};

}  // namespace

struct DevicePublisher::State : api::DeviceEventListener, std::enable_shared_from_this<State> {
  State(api::DeviceService& d, server::NotificationHub& h, server::StreamRegistry& s, std::chrono::milliseconds b)
      : devices(d), hub(h), streams(s), batch(b) {}

  void on_device_event(const api::DeviceEvent& e) override {
    hub.publish_event(e.device, api::device_event_json(e));
    if (e.type == api::DeviceEventType::Added) attach(e.device);
    if (e.type == api::DeviceEventType::Removed) {
      streams.remove_device(e.device);
      std::lock_guard lock(mutex);
      sinks.erase(e.device);
      decimations.erase(e.device);
    }
  }

  void attach(const std::string& device) {
    std::lock_guard lock(mutex);
    if (stopped || sinks.count(device)) return;
    auto d = std::make_shared<Decimations>();
    auto id = devices.add_sample_sink(device, std::make_shared<DeviceSink>(device, hub, streams, batch, d, app_parameters));
    if (!id) return;
    sinks[device] = *id;
    decimations[device] = std::move(d);
  }

  std::shared_ptr<Decimations> decimations_of(const std::string& device) {
    std::lock_guard lock(mutex);
    const auto it = decimations.find(device);
    return it == decimations.end() ? nullptr : it->second;
  }

  api::DeviceService& devices;
  server::NotificationHub& hub;
  server::StreamRegistry& streams;
  std::chrono::milliseconds batch;
  std::mutex mutex;
  std::map<std::string, uint64_t> sinks;
  std::map<std::string, std::shared_ptr<Decimations>> decimations;
  DevicePublisher::AppParametersLookup app_parameters;  // set before start()
  std::optional<uint64_t> listener;
  bool stopped = false;
};

DevicePublisher::DevicePublisher(api::DeviceService& devices, server::NotificationHub& hub,
                                 server::StreamRegistry& streams, std::chrono::milliseconds batch)
    : state_(std::make_shared<State>(devices, hub, streams, batch)) {}

DevicePublisher::~DevicePublisher() { stop(); }

void DevicePublisher::use_app_parameters(AppParametersLookup lookup) { state_->app_parameters = std::move(lookup); }

void DevicePublisher::app_parameters_changed(const std::string& device) {
  if (const auto d = state_->decimations_of(device)) ++d->app_parameters_version;
}

void DevicePublisher::start() {
  state_->listener = state_->devices.add_listener(state_);
  for (const auto& s : state_->devices.list()) state_->attach(s.record.id);
}

void DevicePublisher::stop() {
  std::map<std::string, uint64_t> sinks;
  {
    std::lock_guard lock(state_->mutex);
    if (state_->stopped) return;
    state_->stopped = true;
    sinks.swap(state_->sinks);
  }
  if (state_->listener) state_->devices.remove_listener(*state_->listener);
  for (const auto& [device, id] : sinks) state_->devices.remove_sample_sink(device, id);
}

Result<api::StreamInfo> DevicePublisher::find_stream(const std::string& device, const std::string& kind,
                                                     std::optional<double> rate_hz) const {
  const auto decimations = state_->decimations_of(device);
  if (!decimations) return state_->streams.find_stream(device, kind, rate_hz);  // not a device (the test source)
  auto known = state_->streams.find_stream(device, kind, std::nullopt);
  if (!known && known.error().code != "deviceNotFound") return known;
  api::StreamInfo info;
  if (known) {
    info = std::move(*known);
  } else {
    auto s = state_->devices.get(device);
    if (!s) return s.error();
    if (s->state != api::DeviceState::Streaming || !s->inquiry || !s->description) {
      return make_error("notStreaming",
                        fmt::format("device {} is {}, not streaming", device, api::device_state_name(s->state)),
                        "start it with device.startStreaming, then subscribe");
    }
    // Streaming, but no samples have arrived yet: the layout from the device's state.
    std::vector<api::SensorStream> sensors;
    for (const auto k : sensors::kAllSensorKinds) {
      const auto chip = s->description->chips.of(k);
      const auto range = s->ranges[static_cast<std::size_t>(k)];
      if (!s->inquiry->layout.has(k) || !chip || !range || !sensors::find_sensor_chip(k, *chip)) continue;
      api::SensorStream st;
      st.sensor = k;
      st.chip = *chip;
      st.range_code = *range;
      sensors.push_back(st);
    }
    info = api::StreamInfo{api::stream_topic(device, kind), s->inquiry->rate_hz(),
                           stream_channels(sensors, kind == "calibrated")};
  }
  if (!rate_hz || std::fabs(*rate_hz - info.rate_hz) <= 1e-6 * info.rate_hz) return info;
  if (*rate_hz > info.rate_hz) {
    return make_error("unsupportedRate",
                      fmt::format("device {} samples at {:g} Hz; a display rate above it is not possible", device,
                                  info.rate_hz),
                      fmt::format("ask for {:g} Hz or less, or raise the sampling rate with device.configure", info.rate_hz));
  }
  // Every k-th sample: the display rate is the first divisor of the device rate at or above
  // the one asked for.
  const int factor = std::max(1, static_cast<int>(std::floor(info.rate_hz / *rate_hz + 1e-9)));
  decimations->add(factor);
  info.topic = decimated_topic(device, kind, factor);
  info.rate_hz /= factor;
  return info;
}

}  // namespace shimmercal::daemon
