#pragma once
// DevicePublisher: the devices' side of the push API. It puts every device event on the
// hub's event topics, and attaches one sample sink per device (the sample sink is the only
// way samples leave a connection) that turns decoded samples into `stream.data` batches on
// the topics stream/<device>/raw and stream/<device>/calibrated, for the server's
// StreamRegistry / NotificationHub / slow-client policy to deliver. Nothing is built for a
// topic nobody subscribes to.
//
// It is also the StreamService stream.subscribe asks: the StreamRegistry first (the test
// source, devices whose samples flow), then the device service, so a client can subscribe
// right after device.startStreaming, and a device that exists but does not stream gets
// notStreaming rather than deviceNotFound.
#include <chrono>
#include <functional>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "api/calibration_service.hpp"
#include "api/device_service.hpp"
#include "api/subscription_methods.hpp"
#include "daemon/server/notification_hub.hpp"
#include "daemon/server/stream_registry.hpp"

namespace shimmercal::daemon {

// The channels of a stream of these sensors: lnAccelX.. per sensor, units "counts" (raw) or
// the sensor's calibrated unit (`calibrated_units` per sensor, empty: the chip's).
std::vector<api::StreamChannel> stream_channels(const std::vector<api::SensorStream>& sensors, bool calibrated,
                                                const std::vector<std::string>& calibrated_units = {});

// The result text of the stream.data notifications of one stream, written directly rather
// than built as a json tree and serialised (at 32 devices x 512 Hz the tree was most of the
// publishing cost). The text is what api::to_text gives for the object {channels, device,
// kind, lost, rate_hz, samples, seq, t0, units}: the keys in nlohmann's (sorted) order,
// numbers as api::append_json_number writes them.
class StreamDataText {
 public:
  StreamDataText(std::string_view device, std::string_view kind, const std::vector<api::StreamChannel>& channels);
  // `values`: one row of channels.size() values per sample.
  std::string batch(uint64_t seq, double t0_s, double rate_hz, uint32_t lost, std::span<const double> values) const;

 private:
  std::string head_;   // {"channels":[...],"device":"...","kind":"...","lost":
  std::string units_;  // ,"units":[...]}
  std::size_t columns_;
};

class DevicePublisher final : public api::StreamService {
 public:
  // `batch`: the time one stream.data notification covers (20..100 ms).
  DevicePublisher(api::DeviceService& devices, server::NotificationHub& hub, server::StreamRegistry& streams,
                  std::chrono::milliseconds batch);
  ~DevicePublisher() override;
  DevicePublisher(const DevicePublisher&) = delete;
  DevicePublisher& operator=(const DevicePublisher&) = delete;

  // The application's parameters of a device (a solved run, manual entry), which the
  // calibrated streams apply where they have some; the device's parameters otherwise. Set
  // before start(); app_parameters_changed() makes the streams take changes up.
  using AppParametersLookup = std::function<std::vector<api::AppParameters>(const std::string& device)>;
  void use_app_parameters(AppParametersLookup lookup);
  void app_parameters_changed(const std::string& device);

  // Listens to device events and attaches to every registered device (and later ones).
  void start();
  // Detaches everything (before the device service goes).
  void stop();

  Result<api::StreamInfo> find_stream(const std::string& device, const std::string& kind,
                                      std::optional<double> rate_hz) const override;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace shimmercal::daemon
