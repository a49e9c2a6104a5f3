#include "daemon/test_source.hpp"

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <cmath>

#include "core/util/math.hpp"

namespace shimmercal::daemon {

namespace net = boost::asio;

namespace {

// Publishes items 1..count, one per step; with no interval each step is posted separately,
// so other work (sessions, other emissions) interleaves as it would with real devices.
class Emission : public std::enable_shared_from_this<Emission> {
 public:
  Emission(net::strand<net::io_context::executor_type> strand, int count, int interval_ms,
           std::function<void(int)> publish, std::function<void(int)> done)
      : timer_(strand), count_(count), interval_ms_(interval_ms), publish_(std::move(publish)), done_(std::move(done)) {}

  void start() { schedule(); }

 private:
  void schedule() {
    if (interval_ms_ == 0) {
      net::post(timer_.get_executor(), [self = shared_from_this()] { self->step(); });
      return;
    }
    timer_.expires_after(std::chrono::milliseconds(interval_ms_));
    timer_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      if (!ec) self->step();
    });
  }

  void step() {
    publish_(next_);
    if (next_ == count_) return done_(count_);
    ++next_;
    schedule();
  }

  net::steady_timer timer_;
  int count_;
  int interval_ms_;
  int next_ = 1;
  std::function<void(int)> publish_;
  std::function<void(int)> done_;
};

}  // namespace

struct TestSource::Impl {
  Impl(net::io_context& io_context, server::NotificationHub& h) : io(io_context), hub(h) {}
  net::io_context& io;
  server::NotificationHub& hub;
};

TestSource::TestSource(net::io_context& io, server::NotificationHub& hub, server::StreamRegistry& streams)
    : impl_(std::make_shared<Impl>(io, hub)) {
  streams.add(api::kTestDevice, "raw", server::StreamRegistry::Source{kRateHz, {{"ramp", "counts"}, {"sine", "counts"}}});
}

TestSource::~TestSource() = default;

void TestSource::emit_events(int count, int interval_ms, int payload_bytes, std::function<void(int)> done) {
  auto impl = impl_;
  std::make_shared<Emission>(
      net::make_strand(impl->io), count, interval_ms,
      [impl, padding = std::string(static_cast<std::size_t>(payload_bytes), 'x')](int seq) {
        nlohmann::json event = {{"type", "testEvent"}, {"seq", seq}};
        if (!padding.empty()) event["padding"] = padding;
        impl->hub.publish_event(api::kTestDevice, std::move(event));
      },
      std::move(done))
      ->start();
}

void TestSource::emit_data(int count, int interval_ms, int samples_per_batch, std::function<void(int)> done) {
  auto impl = impl_;
  const std::string topic = api::stream_topic(api::kTestDevice, "raw");
  std::make_shared<Emission>(
      net::make_strand(impl->io), count, interval_ms,
      [impl, topic, n = samples_per_batch](int seq) {
        nlohmann::json samples = nlohmann::json::array();
        const int64_t first = int64_t(seq - 1) * n;
        for (int j = 0; j < n; ++j) {
          const int64_t k = first + j;
          samples.push_back({k, std::lround(1000.0 * std::sin(2.0 * kPi * double(k) / kRateHz))});
        }
        impl->hub.publish(topic, {{"device", api::kTestDevice},
                                  {"kind", "raw"},
                                  {"seq", seq},
                                  {"t0", double(first) / kRateHz},
                                  {"rate_hz", kRateHz},
                                  {"channels", {"ramp", "sine"}},
                                  {"units", {"counts", "counts"}},
                                  {"samples", std::move(samples)}});
      },
      std::move(done))
      ->start();
}

void TestSource::delay(int ms, std::function<void()> done) {
  auto timer = std::make_shared<net::steady_timer>(impl_->io, std::chrono::milliseconds(ms));
  timer->async_wait([timer, done = std::move(done)](const boost::system::error_code&) { done(); });
}

}  // namespace shimmercal::daemon
