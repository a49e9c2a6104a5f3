#pragma once
// DeviceConnection: one Shimmer, driven from its own strand. It owns the link, the stream
// parser, the decoded device model, a command queue with one command in flight, and the
// device's state:
//
//   disconnected -> connecting -> connected <-> streaming
//                                     |  link lost (read/write error, silence, keep-alive)
//                                     v
//                               reconnecting (backoff 0.5 s doubling to 15 s, with jitter)
//                                     -> connected, and streaming again if it was
//
// Requests (connect, configure, stream, parameters) are operations that run one at a time
// in the order they were made; each is a sequence of commands. Timeouts follow the
// official hosts: 2 s for the version queries, the keep-alive and everything while
// streaming, 5 s otherwise. Decoded samples and events go to the registered sinks (the
// only way samples leave a connection) and events also to the owner's callback.
//
// All Asio code is in device_connection.cpp; the methods here may be called from any thread.
#include <boost/asio/any_io_executor.hpp>

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "api/device_service.hpp"

namespace shimmercal::devices {

struct ConnectionOptions {
  std::chrono::milliseconds open_timeout{10000};     // TCP / RFCOMM connect
  std::chrono::milliseconds connect_timeout{20000};  // the whole connect sequence (Java: 20 s)
  std::chrono::milliseconds short_timeout{2000};     // version queries, keep-alive, while streaming
  std::chrono::milliseconds command_timeout{5000};   // everything else
  std::chrono::milliseconds settle_after_timeout{300};  // quiet time before the next command
  std::chrono::milliseconds keep_alive_interval{10000};  // idle and connected
  std::chrono::milliseconds silence_timeout{3000};   // streaming without a byte: link lost
  std::chrono::milliseconds backoff_initial{500};
  std::chrono::milliseconds backoff_max{15000};
  std::chrono::milliseconds counters_interval{5000}; // deviceCounters events while connected
  // While streaming, the pause between reads of the link (0: read as soon as bytes arrive).
  // One read then takes several packets instead of one, which saves most of the per-read
  // cost (syscalls, wake-ups) at 512 Hz; the pauses of all devices end on the same grid of
  // the steady clock, so one wake-up serves them all. It adds at most this much latency.
  // shimmercald sets it to stream_batch_ms: one paced read is then one batch.
  std::chrono::milliseconds stream_read_interval{10};
};

class DeviceConnection {
 public:
  using Done = std::function<void(Result<void>)>;
  using EventCallback = std::function<void(const api::DeviceEvent&)>;

  // `executor`: the io_context's; the connection makes its own strand. `on_event` receives
  // every event of the device (on the strand).
  DeviceConnection(const boost::asio::any_io_executor& executor, api::DeviceRecord record, ConnectionOptions options,
                   EventCallback on_event);
  ~DeviceConnection();  // shuts down
  DeviceConnection(const DeviceConnection&) = delete;
  DeviceConnection& operator=(const DeviceConnection&) = delete;

  const api::DeviceRecord& record() const;
  api::DeviceSnapshot snapshot() const;  // thread-safe; the lease is the manager's to fill in

  // `why` goes into the state's reason, e.g. "connect requested by 127.0.0.1:4711".
  void connect(std::string why, Done done);
  void disconnect(std::string why, Done done);
  void configure(api::ConfigureRequest request, Done done);
  void start_streaming(Done done);
  void stop_streaming(Done done);
  void read_calibration(Done done);
  void write_calibration(api::ParameterWrite write, std::function<void(Result<api::WriteReport>)> done);
  void reset_calibration(Done done);

  uint64_t add_sink(std::shared_ptr<api::SampleSink> sink);
  void remove_sink(uint64_t id);

  // Ends every activity and closes the link; pending requests fail with "shuttingDown".
  // `done` runs once the link is closed. Idempotent.
  void shutdown(std::function<void()> done = {});

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace shimmercal::devices
