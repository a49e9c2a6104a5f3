#pragma once
// The test source behind the test.* methods (enabled by --test-source): events on the
// hub's event topics for device "test", live batches on the stream ("test", "raw") at a
// nominal 100 Hz, and delayed replies. It exercises the real push path (hub -> session
// strand -> send queue) without a device.
#include <memory>

#include "api/test_methods.hpp"
#include "daemon/server/notification_hub.hpp"
#include "daemon/server/stream_registry.hpp"

namespace boost::asio {
class io_context;
}

namespace shimmercal::daemon {

class TestSource final : public api::TestService {
 public:
  static constexpr double kRateHz = 100;

  // Registers the ("test", "raw") stream with `streams`.
  TestSource(boost::asio::io_context& io, server::NotificationHub& hub, server::StreamRegistry& streams);
  ~TestSource() override;

  void emit_events(int count, int interval_ms, int payload_bytes, std::function<void(int)> done) override;
  void emit_data(int count, int interval_ms, int samples_per_batch, std::function<void(int)> done) override;
  void delay(int ms, std::function<void()> done) override;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace shimmercal::daemon
