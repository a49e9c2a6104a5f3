// The device manager and its connections against the real shimmer-sim: every firmware
// flavour over a pseudo-terminal and over TCP, stored calibration, configuration,
// streaming at the Shimmer3 rates, faults injected through the emulator's control channel.
// The manager runs in this process on two io threads, as in the daemon. Every wait is bounded.
#include <gtest/gtest.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "daemon/devices/device_manager.hpp"
#include "sim_process.hpp"

namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using shimmercal::Error;
using shimmercal::Result;
using shimmercal::testing::SimProcess;
namespace api = shimmercal::api;
namespace devices = shimmercal::devices;
using api::DeviceState;
using shimmercal::sensors::SensorKind;

// The manager on its own io_context with two threads.
class Daemonless {
 public:
  explicit Daemonless(std::string state_dir = {}, devices::ConnectionOptions connection = {}) {
    devices::ManagerOptions o;
    o.state_dir = std::move(state_dir);
    o.connection = connection;
    o.scan.query_bluez = false;
    manager = std::make_unique<devices::DeviceManager>(io.get_executor(), o);
    manager->load();
    for (int i = 0; i < 2; ++i) threads.emplace_back([this] { io.run(); });
  }
  ~Daemonless() {
    std::promise<void> closed;
    manager->shutdown([&] { closed.set_value(); });
    closed.get_future().wait_for(10s);
    manager.reset();
    work.reset();
    io.stop();
    for (auto& t : threads) t.join();
  }

  template <class T>
  Result<T> wait(const std::function<void(api::DeviceService::Done<T>)>& start, std::chrono::seconds timeout = 30s) {
    auto p = std::make_shared<std::promise<Result<T>>>();
    start([p](Result<T> r) { p->set_value(std::move(r)); });
    auto f = p->get_future();
    if (f.wait_for(timeout) != std::future_status::ready)
      return shimmercal::make_error("testTimeout", "no reply within the test's timeout");
    return f.get();
  }

  Result<api::DeviceSnapshot> connect(const std::string& id, const api::Caller& c = api::Caller::internal()) {
    return wait<api::DeviceSnapshot>([&](auto done) { manager->connect(id, c, done); });
  }
  Result<api::DeviceSnapshot> disconnect(const std::string& id, const api::Caller& c = api::Caller::internal()) {
    return wait<api::DeviceSnapshot>([&](auto done) { manager->disconnect(id, c, done); });
  }
  Result<api::DeviceSnapshot> start(const std::string& id, const api::Caller& c = api::Caller::internal()) {
    return wait<api::DeviceSnapshot>([&](auto done) { manager->start_streaming(id, c, done); });
  }
  Result<api::DeviceSnapshot> stop(const std::string& id) {
    return wait<api::DeviceSnapshot>([&](auto done) { manager->stop_streaming(id, api::Caller::internal(), done); });
  }
  Result<api::DeviceSnapshot> configure(const std::string& id, const api::ConfigureRequest& r,
                                        const api::Caller& c = api::Caller::internal()) {
    return wait<api::DeviceSnapshot>([&](auto done) { manager->configure(id, r, c, done); });
  }
  Result<api::WriteReport> write(const std::string& id, const api::ParameterWrite& w) {
    return wait<api::WriteReport>([&](auto done) { manager->write_parameters(id, w, api::Caller::internal(), done); });
  }

  boost::asio::io_context io;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work{io.get_executor()};
  std::unique_ptr<devices::DeviceManager> manager;
  std::vector<std::thread> threads;
};

// Counts samples and checks their spacing: consecutive samples of one stream generation
// are exactly one sampling period apart unless the batch reports lost packets.
class CountingSink final : public api::SampleSink {
 public:
  void on_samples(const api::SampleBatch& b) override {
    std::lock_guard lock(m_);
    if (b.layout->generation != generation_) {
      generation_ = b.layout->generation;
      last_ = 0;
      sensors_ = b.layout->sensors.size();
      rate_hz_ = b.layout->rate_hz;
    }
    lost_ += b.lost_before;
    for (std::size_t i = 0; i < b.size(); ++i) {
      if (last_ != 0 && b.ticks[i] - last_ != b.layout->period_ticks) ++irregular_;
      last_ = b.ticks[i];
      ++samples_;
    }
    if (b.size()) last_raw_ = b.at(b.size() - 1, 0);
  }
  void on_device_event(const api::DeviceEvent& e) override {
    std::lock_guard lock(m_);
    events_.push_back(e);
  }
  uint64_t samples() const { std::lock_guard lock(m_); return samples_; }
  uint64_t lost() const { std::lock_guard lock(m_); return lost_; }
  uint64_t irregular() const { std::lock_guard lock(m_); return irregular_; }
  std::size_t sensors() const { std::lock_guard lock(m_); return sensors_; }
  double rate_hz() const { std::lock_guard lock(m_); return rate_hz_; }
  std::vector<api::DeviceEvent> events() const { std::lock_guard lock(m_); return events_; }

 private:
  mutable std::mutex m_;
  uint64_t generation_ = 0, last_ = 0, samples_ = 0, lost_ = 0, irregular_ = 0;
  std::size_t sensors_ = 0;
  double rate_hz_ = 0;
  shimmercal::Raw3 last_raw_{};
  std::vector<api::DeviceEvent> events_;
};

// Every event of every device, with a bounded wait for one that matches.
class EventLog final : public api::DeviceEventListener {
 public:
  void on_device_event(const api::DeviceEvent& e) override {
    std::lock_guard lock(m_);
    events_.push_back(e);
    cv_.notify_all();
  }
  bool wait_for(const std::function<bool(const api::DeviceEvent&)>& match, std::chrono::milliseconds timeout) {
    std::unique_lock lock(m_);
    return cv_.wait_for(lock, timeout, [&] {
      for (const auto& e : events_)
        if (match(e)) return true;
      return false;
    });
  }
  std::vector<api::DeviceEvent> all() const { std::lock_guard lock(m_); return events_; }
  void clear() { std::lock_guard lock(m_); events_.clear(); }

 private:
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::vector<api::DeviceEvent> events_;
};

// shimmer-sim with the given profiles on ptys (with stable symlinks) and TCP ports.
struct Sim {
  explicit Sim(const std::vector<std::string>& profiles, const std::vector<std::string>& extra = {})
      : dir(std::filesystem::path(::testing::TempDir()) / ("devices-test-" + std::to_string(::getpid()) + "-" +
                                                          std::to_string(counter++))) {
    std::filesystem::create_directories(dir);
    std::vector<std::string> args = {"--devices", std::to_string(profiles.size()), "--pty-dir", dir.string(),
                                     "--tcp-base-port", "0", "--seed", "11"};
    for (const auto& p : profiles) {
      args.push_back("--profile");
      args.push_back(p);
    }
    args.insert(args.end(), extra.begin(), extra.end());
    process = std::make_unique<SimProcess>(args);
    for (std::size_t i = 0; i < profiles.size(); ++i) {
      const std::string line = process->read_line();
      devices_info.push_back(line.empty() ? json{} : json::parse(line));
    }
    ready = !process->read_line().empty();
  }
  ~Sim() {
    process.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  std::string pty(std::size_t i) const { return (dir / ("shimmer-" + std::to_string(i))).string(); }
  std::string tcp(std::size_t i) const { return "tcp://127.0.0.1:" + std::to_string(devices_info[i]["tcpPort"].get<int>()); }
  json control(const std::string& line) { return process->command(line); }

  static inline int counter = 0;
  std::filesystem::path dir;
  std::unique_ptr<SimProcess> process;
  std::vector<json> devices_info;
  bool ready = false;
};

const shimmercal::protocol::StoredCalibration* find_cal(const api::DeviceSnapshot& s, SensorKind k, uint8_t range) {
  for (const auto& c : s.calibration)
    if (c.sensor == k && c.range_code == range) return &c;
  return nullptr;
}

api::Caller client(uint64_t id, const std::shared_ptr<const void>& alive) {
  return api::Caller{id, "127.0.0.1:" + std::to_string(40000 + id), alive};
}

TEST(DeviceConnection, ConnectsEveryFlavourOverPtyAndTcp) {
  Sim sim({"shimmer3-ls016", "shimmer3-bts07", "shimmer3-ls1", "shimmer2r-bts12"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  struct Expect {
    const char* firmware;
    shimmercal::protocol::CrcMode crc;
    bool per_range;
    shimmercal::sensors::Hardware hw;
  };
  using shimmercal::protocol::CrcMode;
  const Expect expect[] = {
      {"LogAndStream 0.16.0", CrcMode::OneByte, true, shimmercal::sensors::Hardware::Shimmer3},
      {"BtStream 0.7.0", CrcMode::Off, false, shimmercal::sensors::Hardware::Shimmer3},
      {"LogAndStream 1.1.2", CrcMode::OneByte, true, shimmercal::sensors::Hardware::Shimmer3},
      {"BtStream 1.2.0", CrcMode::Off, false, shimmercal::sensors::Hardware::Shimmer2r},
  };
  for (std::size_t i = 0; i < 4; ++i) {
    SCOPED_TRACE(sim.devices_info[i].dump());
    for (const std::string& uri : {sim.pty(i), sim.tcp(i)}) {
      SCOPED_TRACE(uri);
      auto rec = d.manager->add(uri, "");
      ASSERT_TRUE(rec) << rec.error().message;
      auto s = d.connect(rec->id);
      ASSERT_TRUE(s) << s.error().message << " / " << s.error().hint;
      EXPECT_EQ(s->state, DeviceState::Connected);
      ASSERT_TRUE(s->description);
      EXPECT_EQ(s->description->hardware, expect[i].hw);
      EXPECT_EQ(s->description->firmware_label(), expect[i].firmware);
      EXPECT_EQ(s->crc, expect[i].crc);
      EXPECT_EQ(s->calibration_per_range, expect[i].per_range);
      ASSERT_TRUE(s->inquiry);
      // Stored calibration for the gyroscope at the current range, decoded in the manual's units.
      const auto gyro_range = s->ranges[std::size_t(SensorKind::Gyro)];
      ASSERT_TRUE(gyro_range);
      const auto* gyro = find_cal(*s, SensorKind::Gyro, *gyro_range);
      ASSERT_NE(gyro, nullptr);
      if (expect[i].hw == shimmercal::sensors::Hardware::Shimmer3 && expect[i].per_range) {
        // LogAndStream writes its defaults into the dump: 6550 on the wire is 65.5 counts per deg/s.
        EXPECT_EQ(gyro->source, shimmercal::protocol::ParameterSource::Stored);
        EXPECT_DOUBLE_EQ(gyro->parameters.sensitivity.x(), 65.5);
      } else {
        // BtStream units start blank (0xFF): the datasheet defaults are in effect.
        EXPECT_EQ(gyro->block_state, shimmercal::protocol::BlockState::BlankFF);
        EXPECT_EQ(gyro->source, shimmercal::protocol::ParameterSource::DatasheetDefault);
      }
      auto off = d.disconnect(rec->id);
      ASSERT_TRUE(off) << off.error().message;
      EXPECT_EQ(off->state, DeviceState::Disconnected);
    }
  }
}

TEST(DeviceConnection, StreamsAtEveryRateWithoutLoss) {
  // One device per rate, streaming together for 10 s.
  const std::vector<double> rates = {51.2, 256, 512, 1024};
  Sim sim({"shimmer3-ls016", "shimmer3-ls016", "shimmer3-ls1", "shimmer3-ls016"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  std::vector<std::string> ids;
  std::vector<std::shared_ptr<CountingSink>> sinks;
  for (std::size_t i = 0; i < rates.size(); ++i) {
    auto rec = d.manager->add(sim.pty(i), "");
    ASSERT_TRUE(rec);
    ids.push_back(rec->id);
    ASSERT_TRUE(d.connect(rec->id));
    api::ConfigureRequest r;
    r.rate_hz = rates[i];
    auto c = d.configure(rec->id, r);
    ASSERT_TRUE(c) << c.error().message;
    // The chips' own rates follow: the gyroscope's divider of 8 kHz gives at least the rate.
    ASSERT_TRUE(c->inquiry && c->inquiry->shimmer3_config);
    EXPECT_EQ(c->inquiry->shimmer3_config->mpu_rate_divider, uint8_t(std::floor(8000.0 / rates[i]) - 1));
    sinks.push_back(std::make_shared<CountingSink>());
    ASSERT_TRUE(d.manager->add_sample_sink(rec->id, sinks.back()));
    auto s = d.start(rec->id);
    ASSERT_TRUE(s) << s.error().message;
    EXPECT_EQ(s->state, DeviceState::Streaming);
  }
  std::this_thread::sleep_for(10s);
  for (std::size_t i = 0; i < rates.size(); ++i) {
    SCOPED_TRACE(rates[i]);
    auto s = d.stop(ids[i]);
    ASSERT_TRUE(s) << s.error().message;
    EXPECT_EQ(sinks[i]->sensors(), 4u);  // both accelerometers, gyroscope, magnetometer
    EXPECT_NEAR(sinks[i]->rate_hz(), rates[i], 0.01 * rates[i]);
    EXPECT_GT(double(sinks[i]->samples()), rates[i] * 9.5);
    EXPECT_EQ(sinks[i]->lost(), 0u);
    EXPECT_EQ(sinks[i]->irregular(), 0u);
    EXPECT_EQ(s->counters.lost_packets, 0u);
    EXPECT_EQ(s->counters.crc_errors, 0u);
    EXPECT_EQ(s->counters.garbage_bytes, 0u);
  }
}

TEST(DeviceConnection, ConfigureRangesByFullScaleOrCode) {
  Sim sim({"shimmer3-ls016", "shimmer2r-bts12"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  auto s3 = d.manager->add(sim.pty(0), "");
  auto s2 = d.manager->add(sim.pty(1), "");
  ASSERT_TRUE(s3 && s2);
  ASSERT_TRUE(d.connect(s3->id));
  ASSERT_TRUE(d.connect(s2->id));

  api::ConfigureRequest r;
  r.accel_option = api::AccelOption::WideRange;
  r.accel_range = api::RangeRequest{8.0, std::nullopt};
  r.gyro_range = api::RangeRequest{std::nullopt, 3};  // code 3 = 2000 deg/s
  r.mag_range = api::RangeRequest{4.0, std::nullopt};
  auto c = d.configure(s3->id, r);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->ranges[std::size_t(SensorKind::WrAccel)], uint8_t(2));
  EXPECT_EQ(c->ranges[std::size_t(SensorKind::Gyro)], uint8_t(3));
  EXPECT_EQ(c->ranges[std::size_t(SensorKind::Mag)], uint8_t(4));
  EXPECT_EQ(c->accel_option, api::AccelOption::WideRange);
  // The stored gyroscope calibration at the new range comes from the dump: 16.4 counts per deg/s.
  const auto* gyro = find_cal(*c, SensorKind::Gyro, 3);
  ASSERT_NE(gyro, nullptr);
  EXPECT_DOUBLE_EQ(gyro->parameters.sensitivity.x(), 16.4);

  // A range the chip does not have: nothing changes, the error names the allowed values.
  api::ConfigureRequest bad;
  bad.gyro_range = api::RangeRequest{300.0, std::nullopt};
  bad.rate_hz = 256;
  auto e = d.configure(s3->id, bad);
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, "invalidRange");
  EXPECT_NE(e.error().hint.find("±250 deg/s (code 0)"), std::string::npos) << e.error().hint;
  auto after = d.manager->get(s3->id);
  ASSERT_TRUE(after);
  EXPECT_NEAR(after->inquiry->rate_hz(), 51.2, 0.01);

  // Shimmer2r: one accelerometer (1.5 g or 6 g), fixed gyroscope.
  api::ConfigureRequest wr;
  wr.accel_option = api::AccelOption::WideRange;
  auto e2 = d.configure(s2->id, wr);
  ASSERT_FALSE(e2);
  EXPECT_EQ(e2.error().code, "sensorNotAvailable");
  api::ConfigureRequest ln;
  ln.accel_range = api::RangeRequest{6.0, std::nullopt};
  auto c2 = d.configure(s2->id, ln);
  ASSERT_TRUE(c2) << c2.error().message;
  EXPECT_EQ(c2->ranges[std::size_t(SensorKind::LnAccel)], uint8_t(3));
  api::ConfigureRequest two_g;
  two_g.accel_range = api::RangeRequest{2.0, std::nullopt};
  auto e3 = d.configure(s2->id, two_g);
  ASSERT_FALSE(e3);
  EXPECT_EQ(e3.error().code, "invalidRange");
}

TEST(DeviceConnection, ConfigureWhileStreamingPausesAndResumes) {
  Sim sim({"shimmer3-ls1", "shimmer3-bts07"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  for (std::size_t i = 0; i < 2; ++i) {
    auto rec = d.manager->add(sim.pty(i), "");
    ASSERT_TRUE(rec);
    ASSERT_TRUE(d.connect(rec->id));
    auto sink = std::make_shared<CountingSink>();
    ASSERT_TRUE(d.manager->add_sample_sink(rec->id, sink));
    ASSERT_TRUE(d.start(rec->id));
    std::this_thread::sleep_for(500ms);
    api::ConfigureRequest r;
    r.rate_hz = 256;
    r.gyro_range = api::RangeRequest{1000.0, std::nullopt};
    auto c = d.configure(rec->id, r);
    ASSERT_TRUE(c) << c.error().message;
    EXPECT_EQ(c->state, DeviceState::Streaming);
    EXPECT_EQ(c->ranges[std::size_t(SensorKind::Gyro)], uint8_t(2));
    const uint64_t before = sink->samples();
    std::this_thread::sleep_for(1s);
    EXPECT_GT(sink->samples() - before, 200u);  // 256 Hz now
    EXPECT_NEAR(sink->rate_hz(), 256, 0.5);
    auto s = d.manager->get(rec->id);
    ASSERT_TRUE(s);
    EXPECT_EQ(sink->irregular(), 0u) << "lost " << sink->lost() << ", lost packets " << s->counters.lost_packets
                                     << ", garbage bytes " << s->counters.garbage_bytes << ", CRC errors "
                                     << s->counters.crc_errors;
    EXPECT_EQ(c->counters.nacks, 0u);
  }
}

TEST(DeviceConnection, LinkDropMidStreamReconnectsAndResumes) {
  Sim sim({"shimmer3-ls016", "shimmer3-bts07"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  auto events = std::make_shared<EventLog>();
  d.manager->add_listener(events);
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    auto rec = d.manager->add(i == 0 ? sim.pty(i) : sim.tcp(i), "");
    ASSERT_TRUE(rec);
    ASSERT_TRUE(d.connect(rec->id));
    auto sink = std::make_shared<CountingSink>();
    ASSERT_TRUE(d.manager->add_sample_sink(rec->id, sink));
    ASSERT_TRUE(d.start(rec->id));
    std::this_thread::sleep_for(300ms);
    events->clear();
    auto r = sim.control("fault " + std::to_string(i) + " drop");
    ASSERT_TRUE(r["ok"].get<bool>()) << r.dump();
    const auto id = rec->id;
    ASSERT_TRUE(events->wait_for(
        [&](const api::DeviceEvent& e) {
          return e.device == id && e.type == api::DeviceEventType::State && e.state == DeviceState::Reconnecting &&
                 e.error && e.error->code == "linkClosed" && !e.reason.empty();
        },
        5s));
    ASSERT_TRUE(events->wait_for(
        [&](const api::DeviceEvent& e) {
          return e.device == id && e.type == api::DeviceEventType::State && e.state == DeviceState::Streaming &&
                 e.previous == DeviceState::Connected;
        },
        15s));
    const uint64_t before = sink->samples();
    std::this_thread::sleep_for(500ms);
    EXPECT_GT(sink->samples(), before + 10);
    auto s = d.manager->get(id);
    ASSERT_TRUE(s);
    EXPECT_EQ(s->state, DeviceState::Streaming);
    EXPECT_EQ(s->counters.reconnects, 1u);
  }
}

TEST(DeviceConnection, CorruptBytesAreCountedAndTheStreamContinues) {
  Sim sim({"shimmer3-ls016", "shimmer3-bts07"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    auto rec = d.manager->add(sim.pty(i), "");
    ASSERT_TRUE(rec);
    ASSERT_TRUE(d.connect(rec->id));
    auto sink = std::make_shared<CountingSink>();
    ASSERT_TRUE(d.manager->add_sample_sink(rec->id, sink));
    ASSERT_TRUE(d.start(rec->id));
    std::this_thread::sleep_for(300ms);
    ASSERT_TRUE(sim.control("fault " + std::to_string(i) + " corrupt 0.002")["ok"].get<bool>());
    std::this_thread::sleep_for(2s);
    ASSERT_TRUE(sim.control("fault " + std::to_string(i) + " clear")["ok"].get<bool>());
    const uint64_t before = sink->samples();
    std::this_thread::sleep_for(500ms);
    auto s = d.manager->get(rec->id);
    ASSERT_TRUE(s);
    EXPECT_EQ(s->state, DeviceState::Streaming);
    EXPECT_GT(s->counters.garbage_bytes + s->counters.crc_errors, 0u);
    EXPECT_GT(sink->samples(), before + 10);
  }
}

TEST(DeviceConnection, MissingAckIsATimeoutAndNackARefusal) {
  Sim sim({"shimmer3-ls016", "shimmer3-ls1"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  auto a = d.manager->add(sim.pty(0), "");
  auto b = d.manager->add(sim.pty(1), "");
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(d.connect(a->id));
  ASSERT_TRUE(d.connect(b->id));

  ASSERT_TRUE(sim.control("fault 0 omit-ack")["ok"].get<bool>());
  api::ConfigureRequest r;
  r.gyro_range = api::RangeRequest{2000.0, std::nullopt};
  auto t = d.configure(a->id, r);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, "deviceTimeout");
  EXPECT_NE(t.error().message.find("within 5 s"), std::string::npos) << t.error().message;
  EXPECT_FALSE(t.error().hint.empty());
  // The connection is still usable.
  r.gyro_range = api::RangeRequest{250.0, std::nullopt};
  auto ok = d.configure(a->id, r);
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_EQ(ok->ranges[std::size_t(SensorKind::Gyro)], uint8_t(0));
  EXPECT_EQ(ok->counters.timeouts, 1u);

  ASSERT_TRUE(sim.control("fault 1 nack")["ok"].get<bool>());
  auto n = d.configure(b->id, r);
  ASSERT_FALSE(n);
  EXPECT_EQ(n.error().code, "deviceRefused");
  EXPECT_NE(n.error().message.find("NACK"), std::string::npos);
  auto again = d.configure(b->id, r);
  ASSERT_TRUE(again) << again.error().message;
}

TEST(DeviceConnection, WriteVerifyAndInjectedMismatch) {
  Sim sim({"shimmer3-ls016", "shimmer3-bts07"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  shimmercal::calibration::CalibrationParameters p;
  p.offset = shimmercal::Vec3(10, -20, 30);
  p.sensitivity = shimmercal::Vec3(66.0, 65.0, 64.5);
  p.alignment << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    auto rec = d.manager->add(sim.pty(i), "");
    ASSERT_TRUE(rec);
    ASSERT_TRUE(d.connect(rec->id));
    auto w = d.write(rec->id, api::ParameterWrite{SensorKind::Gyro, std::nullopt, p});
    ASSERT_TRUE(w) << w.error().message;
    EXPECT_EQ(w->method, "calibrationBlock");
    EXPECT_EQ(w->stored.source, shimmercal::protocol::ParameterSource::Stored);
    EXPECT_EQ(w->stored.parameters, p);

    ASSERT_TRUE(sim.control("fault " + std::to_string(i) + " bad-write")["ok"].get<bool>());
    auto bad = d.write(rec->id, api::ParameterWrite{SensorKind::Gyro, std::nullopt, p});
    ASSERT_FALSE(bad);
    EXPECT_EQ(bad.error().code, "writeVerifyFailed");
    EXPECT_NE(bad.error().message.find("alignment [2][2]"), std::string::npos) << bad.error().message;
  }
  // Another range goes through the calibration dump (LogAndStream) or is refused (one slot).
  auto ls = d.manager->list()[0];
  auto other = d.write(ls.record.id, api::ParameterWrite{SensorKind::Gyro, api::RangeRequest{2000.0, std::nullopt}, p});
  ASSERT_TRUE(other) << other.error().message;
  EXPECT_EQ(other->method, "calibrationDump");
  EXPECT_EQ(other->stored.range_code, 3);
  EXPECT_EQ(other->stored.parameters, p);
  auto bts = d.manager->list()[1];
  auto refused = d.write(bts.record.id, api::ParameterWrite{SensorKind::Gyro, api::RangeRequest{2000.0, std::nullopt}, p});
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().code, "invalidRange");
}

TEST(DeviceManager, LeasesBelongToOneClientUntilItGoes) {
  Sim sim({"shimmer3-ls016"});
  ASSERT_TRUE(sim.ready);
  Daemonless d;
  auto rec = d.manager->add(sim.pty(0), "bench unit");
  ASSERT_TRUE(rec);
  auto alive_a = std::make_shared<int>(1);
  auto alive_b = std::make_shared<int>(2);
  const auto a = client(1, alive_a), b = client(2, alive_b);
  auto s = d.connect(rec->id, a);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_TRUE(s->lease);
  EXPECT_EQ(s->lease->client_id, 1u);
  auto busy = d.start(rec->id, b);
  ASSERT_FALSE(busy);
  EXPECT_EQ(busy.error().code, "deviceBusy");
  EXPECT_NE(busy.error().message.find("client 1 (127.0.0.1:40001)"), std::string::npos) << busy.error().message;
  EXPECT_FALSE(d.manager->release(rec->id, b));
  // Watching needs no lease.
  EXPECT_TRUE(d.manager->add_sample_sink(rec->id, std::make_shared<CountingSink>()));
  // The holder's connection ends: the lease goes with it.
  alive_a.reset();
  auto taken = d.start(rec->id, b);
  ASSERT_TRUE(taken) << taken.error().message;
  EXPECT_EQ(taken->lease->client_id, 2u);
  ASSERT_TRUE(d.manager->release(rec->id, b));
  EXPECT_FALSE(d.manager->get(rec->id)->lease);
}

// Only calls that succeed keep the lease they took: a failed call gives it back at once, so
// another client is not refused because of a call that changed nothing. A lease held before
// the failing call stays.
TEST(DeviceManager, AFailedCallGivesBackTheLeaseItTook) {
  Daemonless d;
  auto rec = d.manager->add("tcp://127.0.0.1:1", "");  // nobody listens: connect fails
  ASSERT_TRUE(rec);
  auto alive_a = std::make_shared<int>(1), alive_b = std::make_shared<int>(2);
  const auto a = client(1, alive_a), b = client(2, alive_b);
  auto failed = d.connect(rec->id, a);
  ASSERT_FALSE(failed);
  EXPECT_EQ(failed.error().code, "connectionRefused");
  EXPECT_FALSE(d.manager->get(rec->id)->lease);
  failed = d.connect(rec->id, b);
  ASSERT_FALSE(failed);
  EXPECT_EQ(failed.error().code, "connectionRefused") << "refused by the first client's failed call";

  auto claim = d.manager->acquire(rec->id, a);
  ASSERT_TRUE(claim) << claim.error().message;
  EXPECT_NE(claim->taken, 0u);
  EXPECT_EQ(d.manager->acquire(rec->id, a)->taken, 0u);  // held already: nothing taken
  EXPECT_FALSE(d.connect(rec->id, a));
  ASSERT_TRUE(d.manager->get(rec->id)->lease);
  EXPECT_EQ(d.manager->get(rec->id)->lease->client_id, 1u);
  d.manager->give_back(rec->id, claim->taken + 1);  // not that lease: nothing happens
  EXPECT_TRUE(d.manager->get(rec->id)->lease);
  d.manager->give_back(rec->id, claim->taken);
  EXPECT_FALSE(d.manager->get(rec->id)->lease);
}

TEST(DeviceManager, ConnectFailureIsReportedAndNotRetried) {
  Daemonless d;
  auto rec = d.manager->add("tcp://127.0.0.1:1", "");
  ASSERT_TRUE(rec);
  auto s = d.connect(rec->id);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, "connectionRefused");
  auto after = d.manager->get(rec->id);
  ASSERT_TRUE(after);
  EXPECT_EQ(after->state, DeviceState::Disconnected);
  ASSERT_TRUE(after->last_error);
  EXPECT_EQ(after->last_error->code, "connectionRefused");
  auto unknown = d.connect("nope");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().code, "deviceNotFound");
  auto bad = d.manager->add("ftp://x", "");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, "invalidUri");
}

TEST(DeviceManager, RegistrySurvivesARestartAndACorruptFileIsKeptAside) {
  const auto dir = std::filesystem::path(::testing::TempDir()) / ("registry-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  {
    Daemonless d(dir.string());
    ASSERT_TRUE(d.manager->add("tcp://127.0.0.1:5000", "first"));
    ASSERT_TRUE(d.manager->add("bt://00:06:66:42:24:18", "second"));
    ASSERT_TRUE(d.manager->add_ephemeral("tcp://127.0.0.1:5001", "emulated", "E8:EB:1B:00:00:01"));
  }
  {
    Daemonless d(dir.string());
    const auto all = d.manager->list();
    ASSERT_EQ(all.size(), 2u);
    EXPECT_EQ(all[0].record.id, "tcp://127.0.0.1:5000");
    EXPECT_EQ(all[0].record.name, "first");
    EXPECT_EQ(all[1].record.id, "00:06:66:42:24:18");
    EXPECT_TRUE(d.manager->registry_status().problem.empty());
  }
  {
    std::ofstream(dir / "devices.json") << "{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\": ";
  }
  {
    Daemonless d(dir.string());
    EXPECT_TRUE(d.manager->list().empty());
    const auto status = d.manager->registry_status();
    EXPECT_NE(status.problem.find("not valid JSON"), std::string::npos) << status.problem;
    int kept = 0;
    for (const auto& f : std::filesystem::directory_iterator(dir))
      kept += f.path().filename().string().rfind("devices.json.unreadable-", 0) == 0;
    EXPECT_EQ(kept, 1);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
