// DeviceConnection: the connect sequence, the command queue, streaming and link-loss
// handling of one Shimmer, as C++20 coroutines on the device's strand. Nothing here blocks:
// every wait is an Asio operation (link I/O, a timer), and every operation of the
// connection runs on the strand, so its state needs no locks. The snapshot and the sink
// list are the exceptions (read from other threads) and have their own mutexes.
#include "daemon/devices/device_connection.hpp"

#include <boost/asio/as_tuple.hpp>
#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <deque>
#include <mutex>
#include <random>

#include "core/protocol/calib_dump.hpp"
#include "core/protocol/channels.hpp"
#include "core/protocol/commands.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/protocol/device_uri.hpp"
#include "core/protocol/responses.hpp"
#include "core/protocol/stream_parser.hpp"
#include "daemon/links/link.hpp"
#include "daemon/devices/subscriber_list.hpp"
#include "daemon/links/link_error.hpp"

namespace shimmercal::devices {

namespace asio = boost::asio;
using asio::awaitable;
using Clock = std::chrono::steady_clock;
using api::DeviceState;
using protocol::Command;
using protocol::CommandEncoder;
using sensors::SensorKind;

namespace {

constexpr auto use_awaitable = asio::use_awaitable;
constexpr auto nothrow_awaitable = asio::as_tuple(asio::use_awaitable);

struct Reply {
  std::vector<uint8_t> payload;  // after the response opcode (in-stream: after the sub-opcode)
};

std::string hex_opcode(uint8_t op) { return fmt::format("0x{:02X}", op); }

Error timeout_error(const Command& c, std::chrono::milliseconds t, bool streaming) {
  return make_error("deviceTimeout",
                    fmt::format("the device did not answer {} ({}) within {:g} s", c.name, hex_opcode(c.opcode()),
                                double(t.count()) / 1000.0),
                    streaming ? "the link may be overloaded or failing; if this repeats, disconnect and connect again"
                              : "check that the Shimmer is switched on and in range; if this repeats, disconnect and "
                                "connect again");
}

Error nack_error(const Command& c, bool streaming, const protocol::DeviceDescription& d) {
  return make_error("deviceRefused",
                    fmt::format("the device refused {} ({}) with a NACK", c.name, hex_opcode(c.opcode())),
                    streaming ? fmt::format("{} refuses configuration changes while streaming; stop streaming first",
                                            d.firmware_label())
                              : fmt::format("{} does not accept this command on this hardware", d.firmware_label()));
}

Error not_connected(const std::string& id, DeviceState state, const std::string& reason) {
  if (state == DeviceState::Reconnecting)
    return make_error("notConnected", fmt::format("device {} lost its link ({}) and is reconnecting", id, reason),
                      "wait for it to reconnect (deviceState events), or disconnect it");
  return make_error("notConnected", fmt::format("device {} is not connected", id), "call device.connect first");
}

Error shutting_down() {
  return make_error("shuttingDown", "the device connection is closing", "the daemon is stopping or the device was removed");
}

// Calibration blocks are compared field by field for the message; the bytes decide.
std::string block_difference(std::span<const uint8_t> wrote, std::span<const uint8_t> read, SensorKind s,
                             sensors::Hardware hw) {
  const auto a = protocol::decode_calibration_block(wrote, s, hw);
  const auto b = protocol::decode_calibration_block(read, s, hw);
  if (b.state != protocol::BlockState::Valid)
    return fmt::format("the device holds a {} block", protocol::block_state_name(b.state));
  std::string out;
  const auto add = [&](const std::string& what, double x, double y) {
    if (x == y) return;
    out += fmt::format("{}{}: wrote {:g}, read {:g}", out.empty() ? "" : "; ", what, x, y);
  };
  static constexpr const char* kAxis[] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) add(fmt::format("offset {}", kAxis[i]), a.parameters.offset[i], b.parameters.offset[i]);
  for (int i = 0; i < 3; ++i)
    add(fmt::format("sensitivity {}", kAxis[i]), a.parameters.sensitivity[i], b.parameters.sensitivity[i]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      add(fmt::format("alignment [{}][{}]", r, c), a.parameters.alignment(r, c), b.parameters.alignment(r, c));
  return out.empty() ? "the bytes differ" : out;
}

uint64_t unix_ticks_now() {
  const auto us = std::chrono::duration_cast<std::chrono::microseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  return uint64_t(us) * 32768u / 1000000u;
}

}  // namespace

struct DeviceConnection::Impl : std::enable_shared_from_this<Impl> {
  using Strand = asio::strand<asio::any_io_executor>;
  using OpFn = std::function<awaitable<Result<void>>()>;

  struct Operation {
    std::string name;
    OpFn run;
    Done done;
  };

  struct InFlight {
    std::string_view name;
    std::optional<protocol::ResponseSpec> response;
    std::optional<Result<Reply>> result;
  };

  Impl(const asio::any_io_executor& io, api::DeviceRecord r, ConnectionOptions o, EventCallback cb)
      : strand(asio::make_strand(io)),
        record(std::move(r)),
        opt(o),
        on_event(std::move(cb)),
        log(spdlog::default_logger()->clone("device " + record.id)),
        reply_timer(strand),
        wait_timer(strand),
        backoff_timer(strand),
        housekeeping_timer(strand),
        jitter(std::hash<std::string>{}(record.id)) {
    published.record = record;
    published.reason = "registered";
  }

  // ---- identity and configuration ------------------------------------------------------

  Strand strand;
  api::DeviceRecord record;
  ConnectionOptions opt;
  EventCallback on_event;
  std::shared_ptr<spdlog::logger> log;

  // Link.
  std::shared_ptr<links::Link> link;
  uint64_t link_generation = 0;

  // Protocol.
  protocol::StreamParser parser;
  std::optional<protocol::DeviceModel> model;
  std::optional<CommandEncoder> encoder;
  bool calibration_per_range = false;
  std::optional<uint8_t> status_byte;
  std::optional<double> battery_volts;
  api::AccelOption accel_option = api::AccelOption::LowNoise;

  // The command in flight (at most one; operations are serialised).
  std::optional<InFlight> in_flight;
  asio::steady_timer reply_timer;
  asio::steady_timer wait_timer;  // settle delays
  Clock::time_point settle_until{};
  Clock::time_point last_rx{};
  Clock::time_point last_command{};

  // Operations.
  std::deque<Operation> ops;
  bool ops_running = false;
  std::string current_op;

  // State.
  DeviceState state = DeviceState::Disconnected;
  std::string reason = "registered";
  std::optional<Error> last_error;
  bool wanted_connected = false;
  bool streaming_wanted = false;
  bool shut_down = false;
  asio::steady_timer backoff_timer;
  asio::steady_timer housekeeping_timer;
  bool housekeeping_started = false;
  Clock::time_point last_counters_event{};
  api::DeviceCounters extra;  // what the parser does not count
  std::minstd_rand jitter;

  // Samples.
  api::StreamLayout layout;
  uint64_t layout_generation = 0;
  std::vector<uint64_t> batch_ticks;
  std::vector<Raw3> batch_raw;
  uint32_t batch_lost = 0;

  SubscriberList<api::SampleSink> sinks;

  // What other threads read.
  mutable std::mutex published_mutex;
  api::DeviceSnapshot published;

  // ---- operations ------------------------------------------------------------------------

  void enqueue(std::string name, OpFn run, Done done, bool front = false) {
    asio::post(strand, [self = shared_from_this(), name = std::move(name), run = std::move(run),
                        done = std::move(done), front]() mutable {
      if (self->shut_down) {
        if (done) done(shutting_down());
        return;
      }
      Operation op{std::move(name), std::move(run), std::move(done)};
      if (front) self->ops.push_front(std::move(op));
      else self->ops.push_back(std::move(op));
      self->start_ops();
    });
  }

  void start_ops() {
    if (ops_running || ops.empty()) return;
    ops_running = true;
    asio::co_spawn(strand, run_ops(shared_from_this()), [self = shared_from_this()](std::exception_ptr e) {
      if (!e) return;
      // Nothing here throws by design; if something does, keep the queue alive.
      try {
        std::rethrow_exception(e);
      } catch (const std::exception& ex) {
        self->log->error("operation {} failed with an exception: {}", self->current_op, ex.what());
      }
      self->ops_running = false;
      self->current_op.clear();
      self->start_ops();
    });
  }

  static awaitable<void> run_ops(std::shared_ptr<Impl> self) {
    while (!self->ops.empty()) {
      Operation op = std::move(self->ops.front());
      self->ops.pop_front();
      self->current_op = op.name;
      Result<void> r = shutting_down();
      if (!self->shut_down) r = co_await op.run();
      self->current_op.clear();
      if (!r) self->log->debug("{}: {}", op.name, r.error().message);
      if (op.done) op.done(r);
    }
    self->ops_running = false;
  }

  bool connected() const { return state == DeviceState::Connected || state == DeviceState::Streaming; }

  Result<void> require_connected() const {
    if (connected() && link && model) return {};
    return not_connected(record.id, state, reason);
  }

  // ---- state, snapshot, events -------------------------------------------------------------

  void set_state(DeviceState s, std::string why, std::optional<Error> error = std::nullopt) {
    const DeviceState previous = state;
    state = s;
    reason = std::move(why);
    if (error) last_error = error;
    if (previous != s) log->info("{} -> {}: {}", api::device_state_name(previous), api::device_state_name(s), reason);
    else log->info("{}: {}", api::device_state_name(s), reason);
    publish_snapshot();
    api::DeviceEvent e;
    e.type = api::DeviceEventType::State;
    e.device = record.id;
    e.state = s;
    e.previous = previous;
    e.reason = reason;
    e.error = std::move(error);
    e.counters = counters();
    emit(e);
  }

  void emit_simple(api::DeviceEventType type, std::string why) {
    api::DeviceEvent e;
    e.type = type;
    e.device = record.id;
    e.state = state;
    e.previous = state;
    e.reason = std::move(why);
    e.counters = counters();
    emit(e);
  }

  void emit(const api::DeviceEvent& e) {
    if (on_event) on_event(e);
    sinks.for_each([&e](api::SampleSink& sink) { sink.on_device_event(e); });
  }

  api::DeviceCounters counters() const {
    const auto& p = parser.counters();
    api::DeviceCounters c = extra;
    c.packets = p.data_packets;
    c.bytes = p.bytes;
    c.crc_errors = p.crc_failures;
    c.garbage_bytes = p.garbage_bytes;
    c.garbage_runs = p.garbage_runs;
    c.gaps = p.timestamp_gaps;
    c.lost_packets = p.lost_packets;
    return c;
  }

  void publish_snapshot() {
    api::DeviceSnapshot s;
    s.record = record;
    s.state = state;
    s.reason = reason;
    s.last_error = last_error;
    s.link = link ? link->describe() : std::string();
    s.crc = link ? parser.crc_mode() : protocol::CrcMode::Off;
    s.streaming_wanted = streaming_wanted;
    s.accel_option = accel_option;
    s.calibration_per_range = calibration_per_range;
    s.status_byte = status_byte;
    s.battery_volts = battery_volts;
    s.counters = counters();
    if (model) {
      s.description = model->description();
      s.inquiry = model->inquiry();
      for (SensorKind k : sensors::kAllSensorKinds) {
        s.ranges[std::size_t(k)] = model->range_of(k);
        const auto chip = model->description().chips.of(k);
        const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(k, *chip) : nullptr;
        if (!table) continue;
        for (const auto& r : table->ranges)
          if (auto c = model->calibration(k, r.code); c) s.calibration.push_back(*c);
      }
    }
    std::lock_guard lock(published_mutex);
    published = std::move(s);
  }

  void publish_counters() {
    std::lock_guard lock(published_mutex);
    published.counters = counters();
  }

  // ---- link ------------------------------------------------------------------------------

  void attach_link(std::unique_ptr<links::Link> l) {
    link = std::shared_ptr<links::Link>(std::move(l));
    const uint64_t gen = ++link_generation;
    parser.reset();
    in_flight.reset();
    settle_until = {};
    last_rx = last_command = Clock::now();
    asio::co_spawn(strand, read_loop(shared_from_this(), link, gen), asio::detached);
  }

  void close_link() {
    if (!link) return;
    ++link_generation;
    link->close();
    link.reset();
    parser.flush([this](const protocol::ParserEvent& e) { on_parser_event(e); });
    parser.clear_expectation();
    deliver_batch();
  }

  static awaitable<void> read_loop(std::shared_ptr<Impl> self, std::shared_ptr<links::Link> l, uint64_t gen) {
    std::array<uint8_t, 4096> buffer;
    asio::steady_timer pause(self->strand);
    for (;;) {
      auto [ec, n] = co_await l->async_read_some(asio::buffer(buffer), nothrow_awaitable);
      if (gen != self->link_generation) co_return;
      if (ec) {
        self->on_link_lost(links::link_error(ec, *l));
        co_return;
      }
      self->on_bytes(std::span<const uint8_t>(buffer.data(), n));
      // A full buffer means a backlog: read on at once. A command waiting for its reply
      // is not held up either.
      if (self->state != DeviceState::Streaming || self->in_flight || n == buffer.size()) continue;
      const auto interval = self->opt.stream_read_interval;
      if (interval.count() <= 0) continue;
      l->unwatch();  // what arrives until the next grid point waits in the kernel
      pause.expires_at(Clock::time_point((Clock::now().time_since_epoch() / interval + 1) * interval));
      co_await pause.async_wait(nothrow_awaitable);
      if (gen != self->link_generation) co_return;
    }
  }

  // The link is gone (read or write error, silence while streaming, keep-alive timeout).
  void on_link_lost(const Error& e) {
    if (!link) return;
    log->warn("link lost: {}", e.message);
    close_link();
    if (in_flight && !in_flight->result) {
      in_flight->result = Result<Reply>(e);
      reply_timer.cancel();
    }
    if (!connected()) return;  // a connect sequence in progress fails by itself
    if (!wanted_connected) {
      set_state(DeviceState::Disconnected, "the link closed: " + e.message, e);
      return;
    }
    set_state(DeviceState::Reconnecting, e.message, e);
    enqueue("reconnect", [self = shared_from_this()] { return self->op_reconnect(); }, {}, true);
  }

  void on_bytes(std::span<const uint8_t> bytes) {
    last_rx = Clock::now();
    parser.feed(bytes, [this](const protocol::ParserEvent& e) { on_parser_event(e); });
    deliver_batch();
  }

  void complete(Result<Reply> r) {
    if (!in_flight || in_flight->result) return;
    in_flight->result = std::move(r);
    reply_timer.cancel();
  }

  void on_parser_event(const protocol::ParserEvent& event) {
    std::visit(
        [this](const auto& e) {
          using E = std::decay_t<decltype(e)>;
          if constexpr (std::is_same_v<E, protocol::Ack>) {
            if (!in_flight) return;
            if (in_flight->response)
              return complete(make_error("invalidResponse",
                                         fmt::format("the device acknowledged {} but sent no answer", in_flight->name),
                                         "the firmware may not support it with these arguments"));
            complete(Reply{});
          } else if constexpr (std::is_same_v<E, protocol::Nack>) {
            if (in_flight) complete(make_error("nack", "NACK"));
          } else if constexpr (std::is_same_v<E, protocol::Response>) {
            if (in_flight && in_flight->response && in_flight->response->opcode == e.opcode)
              complete(Reply{std::vector<uint8_t>(e.payload.begin(), e.payload.end())});
          } else if constexpr (std::is_same_v<E, protocol::DataPacket>) {
            on_data(e);
          } else if constexpr (std::is_same_v<E, protocol::InStreamStatus>) {
            status_byte = e.status;
            if (in_flight && in_flight->response && in_flight->response->in_stream() &&
                in_flight->response->in_stream_sub == protocol::op::kStatusResponse && e.acked)
              complete(Reply{{e.status}});
          } else if constexpr (std::is_same_v<E, protocol::InStreamBattery>) {
            battery_volts = e.volts();
            if (in_flight && in_flight->response && in_flight->response->in_stream() &&
                in_flight->response->in_stream_sub == protocol::op::kBatteryResponse && e.acked)
              complete(Reply{{uint8_t(e.adc & 0xFF), uint8_t(e.adc >> 8), e.charger}});
          }
        },
        event);
  }

  // ---- samples ---------------------------------------------------------------------------

  void rebuild_layout() {
    api::StreamLayout l;
    l.generation = ++layout_generation;
    if (model && model->inquiry()) {
      l.rate_hz = model->inquiry()->rate_hz();
      l.period_ticks = model->inquiry()->period_ticks();
      for (SensorKind k : sensors::kAllSensorKinds) {
        if (!model->enabled(k)) continue;
        const auto chip = model->description().chips.of(k);
        const auto range = model->range_of(k);
        const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(k, *chip) : nullptr;
        const sensors::RangeSpec* spec = table && range ? table->find_code(*range) : nullptr;
        auto cal = model->calibration(k);
        if (!spec || !cal) continue;
        l.sensors.push_back(api::SensorStream{k, *chip, *range, spec->full_scale, cal->parameters, cal->source});
      }
    }
    layout = std::move(l);
  }

  void on_data(const protocol::DataPacket& p) {
    if (layout.sensors.empty()) return;
    batch_lost += p.lost_before;
    batch_ticks.push_back(p.ticks);
    for (const auto& s : layout.sensors) batch_raw.push_back(p.has(s.sensor) ? p.of(s.sensor) : Raw3{0, 0, 0});
  }

  void deliver_batch() {
    if (batch_ticks.empty()) return;
    api::SampleBatch b;
    b.device = record.id;
    b.layout = &layout;
    b.ticks = batch_ticks;
    b.raw = batch_raw;
    b.lost_before = batch_lost;
    sinks.for_each([&b](api::SampleSink& sink) { sink.on_samples(b); });
    batch_ticks.clear();
    batch_raw.clear();
    batch_lost = 0;
  }

  // ---- commands --------------------------------------------------------------------------

  std::chrono::milliseconds timeout_for(const Command& c) const {
    switch (c.opcode()) {
      case protocol::op::kGetDeviceVersion:
      case protocol::op::kGetDeviceVersionLegacy:
      case protocol::op::kGetFirmwareVersion:
      case protocol::op::kGetSamplingRate:
      case protocol::op::kKeepAlive:
        return opt.short_timeout;
      default:
        return state == DeviceState::Streaming ? opt.short_timeout : opt.command_timeout;
    }
  }

  awaitable<void> sleep_until(Clock::time_point t) {
    wait_timer.expires_at(t);
    co_await wait_timer.async_wait(nothrow_awaitable);
  }

  // Writes one command and waits for its ACK / response, a NACK, the timeout or the loss
  // of the link. One command in flight at a time: operations run one after another.
  awaitable<Result<Reply>> command(Command cmd) {
    if (!link) co_return Result<Reply>(make_error(std::string(links::codes::kLinkClosed), "the link is closed"));
    if (Clock::now() < settle_until) co_await sleep_until(settle_until);
    if (!link) co_return Result<Reply>(make_error(std::string(links::codes::kLinkClosed), "the link is closed"));
    const auto timeout = timeout_for(cmd);
    const bool streaming = state == DeviceState::Streaming;
    in_flight = InFlight{cmd.name, cmd.response, std::nullopt};
    parser.expect(cmd);
    ++extra.commands;
    last_command = Clock::now();
    std::shared_ptr<links::Link> l = link;
    const uint64_t gen = link_generation;
    auto [wec, written] = co_await l->async_write(asio::buffer(cmd.bytes), nothrow_awaitable);
    (void)written;
    if (wec && gen == link_generation) on_link_lost(links::link_error(wec, *l));
    if (in_flight && !in_flight->result) {
      reply_timer.expires_after(timeout);
      co_await reply_timer.async_wait(nothrow_awaitable);
    }
    if (in_flight && !in_flight->result && link) {
      // Decide what the parser still holds (a lone final ACK byte) before calling it a timeout.
      parser.flush([this](const protocol::ParserEvent& e) { on_parser_event(e); });
      deliver_batch();
    }
    if (!in_flight) co_return Result<Reply>(shutting_down());
    InFlight done = std::move(*in_flight);
    in_flight.reset();
    if (done.result) {
      if (!*done.result && done.result->error().code == "nack") {
        ++extra.nacks;
        co_return Result<Reply>(nack_error(cmd, streaming, model ? model->description() : protocol::DeviceDescription{}));
      }
      co_return std::move(*done.result);
    }
    parser.clear_expectation();
    ++extra.timeouts;
    settle_until = Clock::now() + opt.settle_after_timeout;  // a late reply must not answer the next command
    log->warn("no answer to {} ({}) within {} ms", cmd.name, hex_opcode(cmd.opcode()), timeout.count());
    co_return Result<Reply>(timeout_error(cmd, timeout, streaming));
  }

  awaitable<Result<Reply>> command(Result<Command> cmd) {
    if (!cmd) co_return Result<Reply>(cmd.error());
    co_return co_await command(std::move(*cmd));
  }

  // ---- connect sequence ------------------------------------------------------------------

  awaitable<Result<void>> read_inquiry() {
    auto r = co_await command(encoder->inquiry());
    if (!r) co_return r.error();
    const auto& d = model->description();
    auto inquiry = protocol::parse_inquiry(r->payload, d.hardware, d.chips, d.timestamp_bytes());
    if (!inquiry) co_return inquiry.error();
    if (auto a = model->apply_inquiry(*inquiry); !a) co_return a.error();
    if (d.hardware == sensors::Hardware::Shimmer2r || d.hardware == sensors::Hardware::Shimmer2) {
      // The magnetometer gain is not part of a Shimmer2r inquiry.
      auto gain = co_await command(encoder->get_range(SensorKind::Mag));
      if (!gain) co_return gain.error();
      auto code = protocol::decode_byte(gain->payload);
      if (!code) co_return code.error();
      if (auto s = model->set_range(SensorKind::Mag, *code); !s) co_return s.error();
    }
    co_return Result<void>{};
  }

  // The calibration dump, in chunks of at most 128 bytes as the official host reads it.
  awaitable<Result<protocol::CalibDump>> read_dump() {
    protocol::CalibDumpReader reader;
    while (auto chunk = reader.next()) {
      auto r = co_await command(encoder->get_calib_dump(chunk->offset, chunk->length));
      if (!r) co_return r.error();
      if (auto a = reader.accept(r->payload); !a) co_return a.error();
    }
    co_return protocol::CalibDump::parse(reader.image());
  }

  awaitable<Result<void>> read_calibration_memory() {
    const auto& caps = model->description().capabilities;
    if (caps.calib_dump) {
      auto dump = co_await read_dump();
      if (!dump) co_return dump.error();
      if (auto a = model->apply_calib_dump(*dump); !a) co_return a.error();
      calibration_per_range = true;
    } else {
      auto r = co_await command(encoder->get_all_calibration());
      if (!r) co_return r.error();
      if (auto a = model->apply_all_calibration(r->payload); !a) co_return a.error();
      calibration_per_range = false;
    }
    co_return Result<void>{};
  }

  awaitable<void> read_status() {
    if (!model->description().capabilities.in_stream_responses) co_return;
    // Informative only: a device that does not answer is still usable.
    if (auto s = co_await command(encoder->get_status()); !s) log->debug("status: {}", s.error().message);
    if (auto b = co_await command(encoder->get_battery()); !b) log->debug("battery: {}", b.error().message);
  }

  // Open the link, identify the device, switch CRC on when it can, read its configuration
  // and calibration memory (protocol.md §13, the official host's order).
  awaitable<Result<void>> connect_sequence() {
    const auto deadline = Clock::now() + opt.connect_timeout;
    auto uri = protocol::parse_device_uri(record.uri);
    if (!uri) co_return uri.error();
    links::OpenResult opened = co_await links::async_open_link(strand, *uri, opt.open_timeout, use_awaitable);
    if (!opened) co_return opened.error();
    attach_link(std::move(*opened));
    log->debug("link open: {}", link->describe());
    const auto check_deadline = [&]() -> Result<void> {
      if (!wanted_connected || shut_down) return make_error("cancelled", "the connection was cancelled");
      if (Clock::now() <= deadline) return {};
      return make_error("deviceTimeout",
                        fmt::format("connecting took longer than {} s", opt.connect_timeout.count() / 1000),
                        "the device answers too slowly; check the link and try again");
    };
    if (auto d = check_deadline(); !d) co_return d.error();

    // Identification: 0x3F, falling back to 0x24 (Shimmer2r); 0x2E (none: BoilerPlate).
    auto hw_reply = co_await command(CommandEncoder::get_device_version());
    if (!hw_reply && hw_reply.error().code == "deviceTimeout")
      hw_reply = co_await command(CommandEncoder::get_device_version_legacy());
    if (!hw_reply) {
      if (hw_reply.error().code != "deviceTimeout") co_return hw_reply.error();
      co_return make_error("deviceTimeout",
                           fmt::format("{} does not answer the version queries (0x3F, 0x24)", link->describe()),
                           "check that it is a Shimmer, switched on, in range and not connected to another host");
    }
    auto hw = protocol::decode_device_version(hw_reply->payload);
    if (!hw) co_return hw.error();
    if (*hw != sensors::Hardware::Shimmer3 && *hw != sensors::Hardware::Shimmer2r && *hw != sensors::Hardware::Shimmer2)
      co_return make_error("unsupportedHardware",
                           fmt::format("the device is a {}; shimmercal streams Shimmer2/2r and Shimmer3",
                                       sensors::hardware_name(*hw)));
    std::optional<protocol::FirmwareVersion> fw;
    auto fw_reply = co_await command(CommandEncoder::get_firmware_version());
    if (fw_reply) {
      auto v = protocol::decode_firmware_version(fw_reply->payload);
      if (!v) co_return v.error();
      fw = *v;
    } else if (fw_reply.error().code != "deviceTimeout") {
      co_return fw_reply.error();
    }
    std::optional<sensors::DaughterCard> card;
    const auto pre = protocol::DeviceDescription::identify(*hw, fw, std::nullopt);
    if (pre.capabilities.daughter_card_read) {
      auto c = co_await command(CommandEncoder(pre).get_daughter_card_id(3, 0));
      if (!c) co_return c.error();
      auto decoded = protocol::decode_daughter_card(c->payload);
      if (!decoded) co_return decoded.error();
      card = *decoded;
    }
    const auto desc = protocol::DeviceDescription::identify(*hw, fw, card);
    parser.configure(desc);
    encoder.emplace(desc);
    model.emplace(desc);
    log->info("identified: {} {}{}", sensors::hardware_name(desc.hardware), desc.firmware_label(),
              card ? fmt::format(", daughter card SR{} rev {}", card->board_id, card->revision) : std::string());
    if (auto d = check_deadline(); !d) co_return d.error();

    if (desc.capabilities.crc) {
      // One-byte CRC by default, as the Java host does.
      auto c = co_await command(encoder->set_crc_mode(protocol::CrcMode::OneByte));
      if (!c) co_return c.error();
    }
    auto inquiry = co_await read_inquiry();
    if (!inquiry && inquiry.error().code == "unsupportedBufferSize") {
      // Shimmer2r can pack several samples per packet; we read one per packet.
      auto b = co_await command(encoder->set_buffer_size(1));
      if (!b) co_return b.error();
      inquiry = co_await read_inquiry();
    }
    if (!inquiry) co_return inquiry.error();
    if (auto d = check_deadline(); !d) co_return d.error();
    auto cal = co_await read_calibration_memory();
    if (!cal) co_return cal.error();
    co_await read_status();
    if (auto d = check_deadline(); !d) co_return d.error();
    rebuild_layout();
    co_return Result<void>{};
  }

  // ---- streaming ---------------------------------------------------------------------------

  // The sensors every calibration needs: all calibratable ones the hardware has (and the
  // battery on Shimmer3, which the official configuration streams too).
  Result<uint32_t> imu_bitmap() const {
    const auto& d = model->description();
    std::vector<SensorKind> wanted;
    for (SensorKind k : sensors::kAllSensorKinds)
      if (d.has(k)) wanted.push_back(k);
    auto bits = protocol::sensor_bitmap(d.hardware, wanted);
    if (!bits) return bits.error();
    return *bits | (d.hardware == sensors::Hardware::Shimmer3 ? protocol::bitmap::kS3Battery : 0u);
  }

  awaitable<Result<void>> start_stream() {
    bool missing = false;
    for (SensorKind k : sensors::kAllSensorKinds) missing |= model->description().has(k) && !model->enabled(k);
    if (missing) {
      auto bits = imu_bitmap();
      if (!bits) co_return bits.error();
      log->info("enabling the IMU sensors for streaming (sensor bitmap 0x{:06X})", *bits);
      auto s = co_await command(encoder->set_sensors(*bits));
      if (!s) co_return s.error();
      auto i = co_await read_inquiry();
      if (!i) co_return i.error();
    }
    auto r = co_await command(encoder->start_streaming());
    if (!r) co_return r.error();
    rebuild_layout();
    last_rx = Clock::now();
    set_state(DeviceState::Streaming,
              fmt::format("streaming at {:g} Hz", model->inquiry() ? model->inquiry()->rate_hz() : 0.0));
    co_return Result<void>{};
  }

  awaitable<Result<void>> stop_stream() {
    auto r = co_await command(encoder->stop_streaming());
    // The last packet waits for the unit after it; nothing more comes.
    parser.flush([this](const protocol::ParserEvent& e) { on_parser_event(e); });
    deliver_batch();
    if (!r) co_return r.error();
    set_state(DeviceState::Connected, "streaming stopped");
    co_return Result<void>{};
  }

  // Runs `body` with streaming paused (configuration and calibration writes: LogAndStream
  // 1.x refuses them while sensing, older firmware restarts sensing by itself), and resumes.
  template <class Body>
  awaitable<Result<void>> paused(Body body) {
    const bool was_streaming = state == DeviceState::Streaming;
    if (was_streaming) {
      auto s = co_await stop_stream();
      if (!s) co_return s.error();
    }
    Result<void> r = co_await body();
    if (was_streaming && link) {
      auto s = co_await start_stream();
      if (r && !s) co_return s.error();
    }
    co_return r;
  }

  // ---- operations ----------------------------------------------------------------------------

  awaitable<Result<void>> op_connect(std::string why) {
    wanted_connected = true;
    if (connected()) co_return Result<void>{};
    if (state == DeviceState::Reconnecting) co_return Result<void>{};  // it keeps trying by itself
    set_state(DeviceState::Connecting, why);
    auto r = co_await connect_sequence();
    if (!r) {
      close_link();
      wanted_connected = false;
      set_state(DeviceState::Disconnected, "connect failed: " + r.error().message, r.error());
      co_return r.error();
    }
    streaming_wanted = false;
    set_state(DeviceState::Connected, fmt::format("connected: {} {}", sensors::hardware_name(model->description().hardware),
                                                  model->description().firmware_label()));
    start_housekeeping();
    co_return Result<void>{};
  }

  awaitable<Result<void>> op_disconnect(std::string why) {
    wanted_connected = false;
    streaming_wanted = false;
    if (state == DeviceState::Streaming && link) {
      if (auto s = co_await stop_stream(); !s) log->info("stop before disconnect: {}", s.error().message);
    }
    close_link();
    if (state != DeviceState::Disconnected) set_state(DeviceState::Disconnected, why);
    co_return Result<void>{};
  }

  awaitable<Result<void>> op_reconnect() {
    auto backoff = opt.backoff_initial;
    int attempt = 0;
    while (wanted_connected && state == DeviceState::Reconnecting && !shut_down) {
      // +-20 % so that many devices that lost their links together do not retry in step.
      const double factor = 0.8 + 0.4 * (double(jitter() - jitter.min()) / double(jitter.max() - jitter.min()));
      backoff_timer.expires_after(std::chrono::milliseconds(int64_t(double(backoff.count()) * factor)));
      co_await backoff_timer.async_wait(nothrow_awaitable);
      if (!wanted_connected || shut_down) break;
      ++attempt;
      auto r = co_await connect_sequence();
      if (r) {
        ++extra.reconnects;
        set_state(DeviceState::Connected, fmt::format("link restored after {} attempt{}", attempt, attempt == 1 ? "" : "s"));
        if (streaming_wanted) {
          auto s = co_await start_stream();
          if (!s) log->warn("streaming did not resume: {}", s.error().message);
        }
        co_return Result<void>{};
      }
      close_link();
      set_state(DeviceState::Reconnecting, fmt::format("attempt {} failed: {}", attempt, r.error().message), r.error());
      backoff = std::min(backoff * 2, opt.backoff_max);
    }
    co_return Result<void>{};
  }

  awaitable<Result<void>> op_start() {
    if (auto c = require_connected(); !c) co_return c.error();
    if (state == DeviceState::Streaming) co_return Result<void>{};
    auto r = co_await start_stream();
    if (r) streaming_wanted = true;
    co_return r;
  }

  awaitable<Result<void>> op_stop() {
    if (auto c = require_connected(); !c) co_return c.error();
    streaming_wanted = false;
    if (state != DeviceState::Streaming)
      co_return make_error("notStreaming", fmt::format("device {} is not streaming", record.id),
                           "start it with device.startStreaming");
    co_return co_await stop_stream();
  }

  // A range request for sensor `s`: the code to set, or nullopt when it is already set.
  Result<std::optional<uint8_t>> plan_range(SensorKind s, const api::RangeRequest& req) const {
    const auto& d = model->description();
    const auto chip = d.chips.of(s);
    const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(s, *chip) : nullptr;
    if (!table)
      return make_error("sensorNotAvailable",
                        fmt::format("{} has no {}", sensors::hardware_name(d.hardware), sensors::sensor_display_name(s)),
                        "choose a sensor this device has");
    auto spec = table->select_range(req.full_scale, req.code);
    if (!spec) return spec.error();
    if (model->range_of(s) == (*spec)->code) return std::optional<uint8_t>();
    return std::optional<uint8_t>((*spec)->code);
  }

  awaitable<Result<void>> op_configure(api::ConfigureRequest req) {
    if (auto c = require_connected(); !c) co_return c.error();
    const auto& d = model->description();
    // Validate everything before sending anything: bad input changes nothing.
    api::AccelOption option = accel_option;
    if (req.accel_option) {
      if (*req.accel_option == api::AccelOption::WideRange && !d.has(SensorKind::WrAccel))
        co_return make_error("sensorNotAvailable",
                             fmt::format("{} has one accelerometer, the low-noise one", sensors::hardware_name(d.hardware)),
                             "use accel.option \"lowNoise\" or leave it out");
      option = *req.accel_option;
    }
    std::vector<Command> commands;  // rate and chip rates first: the config bytes carry the ranges too
    std::vector<SensorKind> changed;
    const auto add_range = [&](SensorKind s, const std::optional<api::RangeRequest>& r) -> Result<void> {
      if (!r) return {};
      auto code = plan_range(s, *r);
      if (!code) return code.error();
      if (!*code) return {};
      auto cmd = encoder->set_range(s, **code);
      if (!cmd) return cmd.error();
      commands.push_back(std::move(*cmd));
      changed.push_back(s);
      return {};
    };
    if (req.rate_hz) {
      auto cmd = encoder->set_sampling_rate_hz(*req.rate_hz);
      if (!cmd) co_return cmd.error();
      // The argument is the rate in the device's encoding (u16 LE ticks, or one byte on Shimmer2r).
      const auto& b = cmd->bytes;
      const uint16_t raw = b.size() >= 3 ? uint16_t(b[1] | (b[2] << 8)) : b[1];
      if (!model->inquiry() || model->inquiry()->rate_raw != raw) {
        commands.push_back(std::move(*cmd));
        if (const auto& cfg = model->inquiry() ? model->inquiry()->shimmer3_config : std::nullopt; cfg) {
          const auto chip_rates = protocol::with_chip_rates_for(*cfg, d.chips, protocol::shimmer3_rate_hz(raw));
          if (chip_rates != *cfg) {
            auto c = encoder->set_config_bytes(chip_rates.encode());
            if (!c) co_return c.error();
            commands.push_back(std::move(*c));
          }
        }
      }
    }
    const SensorKind accel = option == api::AccelOption::WideRange ? SensorKind::WrAccel : SensorKind::LnAccel;
    if (auto r = add_range(accel, req.accel_range); !r) co_return r.error();
    if (req.wr_accel_range) {
      if (!d.has(SensorKind::WrAccel))
        co_return make_error("sensorNotAvailable",
                             fmt::format("{} has no wide-range accelerometer", sensors::hardware_name(d.hardware)),
                             "leave wrAccel out");
      if (accel == SensorKind::WrAccel && req.accel_range)
        co_return make_error("invalidParams", "accel.range and wrAccel both set the wide-range accelerometer's range",
                             "give the range once: in wrAccel, or in accel with option \"wideRange\"");
      if (auto r = add_range(SensorKind::WrAccel, req.wr_accel_range); !r) co_return r.error();
    }
    if (auto r = add_range(SensorKind::Gyro, req.gyro_range); !r) co_return r.error();
    if (auto r = add_range(SensorKind::Mag, req.mag_range); !r) co_return r.error();
    const bool option_changed = option != accel_option;
    accel_option = option;
    if (commands.empty()) {
      if (option_changed) {
        publish_snapshot();
        emit_simple(api::DeviceEventType::Configured, fmt::format("accelerometer option {}", api::accel_option_name(option)));
      }
      co_return Result<void>{};
    }
    Result<void> r = co_await paused([&]() -> awaitable<Result<void>> {
      for (auto& c : commands) {
        auto sent = co_await command(std::move(c));
        if (!sent) co_return sent.error();
      }
      auto inquiry = co_await read_inquiry();
      if (!inquiry) co_return inquiry.error();
      if (!calibration_per_range) {
        // One slot per sensor: it now counts for the new range.
        for (SensorKind s : changed) {
          auto block = co_await command(encoder->get_calibration(s));
          if (!block) co_return block.error();
          if (auto a = model->apply_calibration_block(s, block->payload); !a) co_return a.error();
        }
      }
      co_return Result<void>{};
    });
    rebuild_layout();
    publish_snapshot();
    emit_simple(api::DeviceEventType::Configured, r ? "configuration changed" : "configuration partly changed: " + r.error().message);
    co_return r;
  }

  awaitable<Result<void>> op_read_calibration() {
    if (auto c = require_connected(); !c) co_return c.error();
    auto r = co_await read_calibration_memory();
    rebuild_layout();
    publish_snapshot();
    if (r) emit_simple(api::DeviceEventType::Parameters, "calibration memory read");
    co_return r;
  }

  // Writes one sensor's block at `range` and reads it back. On calibration-dump firmware a
  // range other than the current one goes through the dump.
  awaitable<Result<void>> write_block(SensorKind s, uint8_t range, protocol::CalibrationBlock block,
                                      std::shared_ptr<api::WriteReport> report) {
    const auto& d = model->description();
    std::vector<uint8_t> read_back;
    if (model->range_of(s) == range) {
      report->method = "calibrationBlock";
      auto w = co_await command(encoder->set_calibration_block(s, block));
      if (!w) co_return w.error();
      auto r = co_await command(encoder->get_calibration(s));
      if (!r) co_return r.error();
      read_back = r->payload;
      if (auto a = model->apply_calibration_block(s, read_back); !a) co_return a.error();
    } else {
      report->method = "calibrationDump";
      auto dump = co_await read_dump();
      if (!dump) co_return dump.error();
      dump->set(s, range, block, unix_ticks_now());
      auto writes = encoder->write_calib_dump(dump->encode());
      if (!writes) co_return writes.error();
      for (auto& c : *writes) {
        auto w = co_await command(std::move(c));
        if (!w) co_return w.error();
      }
      if (auto persist = co_await command(encoder->persist_calib_dump()); !persist)
        log->warn("the calibration dump was not stored on the SD card: {}", persist.error().message);
      auto stored = co_await read_dump();
      if (!stored) co_return stored.error();
      if (auto a = model->apply_calib_dump(*stored); !a) co_return a.error();
      if (const auto* e = stored->find(s, range)) read_back = e->data;
    }
    if (auto c = model->calibration(s, range); c) report->stored = *c;
    if (!std::equal(block.begin(), block.end(), read_back.begin(), read_back.end()))
      co_return make_error("writeVerifyFailed",
                           fmt::format("the {} parameters read back differ from those written: {}",
                                       sensors::sensor_display_name(s), block_difference(block, read_back, s, d.hardware)),
                           "write them again; if it persists, the device's memory may be failing");
    co_return Result<void>{};
  }

  awaitable<Result<void>> op_write_calibration(api::ParameterWrite w, std::shared_ptr<api::WriteReport> report) {
    if (auto c = require_connected(); !c) co_return c.error();
    const auto& d = model->description();
    const auto chip = d.chips.of(w.sensor);
    const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(w.sensor, *chip) : nullptr;
    if (!table)
      co_return make_error("sensorNotAvailable",
                           fmt::format("{} has no {}", sensors::hardware_name(d.hardware),
                                       sensors::sensor_display_name(w.sensor)),
                           "choose a sensor this device has");
    const auto current = model->range_of(w.sensor);
    if (!current) co_return make_error("rangeUnknown", "the sensor's range is not known", "read the configuration first");
    uint8_t range = *current;
    if (w.range) {
      auto spec = table->select_range(w.range->full_scale, w.range->code);
      if (!spec) co_return spec.error();
      range = (*spec)->code;
    }
    const auto label = [table](uint8_t code) {
      const sensors::RangeSpec* r = table->find_code(code);
      return r ? table->range_label(*r) : fmt::format("range code {}", code);
    };
    if (range != *current && !d.capabilities.calib_dump)
      co_return make_error("invalidRange",
                           fmt::format("{} keeps one calibration slot per sensor; it holds the current range ({})",
                                       d.firmware_label(), label(*current)),
                           fmt::format("configure the {} to {} first, then write",
                                       sensors::sensor_display_name(w.sensor), label(range)));
    // The device's best representation of the parameters (the same choice as params.get's
    // differs_from_device), not each number rounded alone.
    auto chosen = protocol::choose_device_representation(w.parameters, w.sensor, d.hardware,
                                                         protocol::typical_magnitude(w.sensor, w.output_unit));
    if (!chosen) co_return chosen.error();
    report->storage = chosen->error;
    auto block = protocol::encode_calibration_block(chosen->parameters, w.sensor, d.hardware);
    if (!block) co_return block.error();
    Result<void> r = co_await paused([&]() { return write_block(w.sensor, range, *block, report); });
    rebuild_layout();
    publish_snapshot();
    emit_simple(api::DeviceEventType::Parameters,
                fmt::format("{} parameters written{}", sensors::sensor_api_name(w.sensor), r ? "" : " (verify failed)"));
    co_return r;
  }

  awaitable<Result<void>> op_reset_calibration() {
    if (auto c = require_connected(); !c) co_return c.error();
    Result<void> r = co_await paused([&]() -> awaitable<Result<void>> {
      const auto& d = model->description();
      if (d.capabilities.reset_calibration) {
        auto reset = co_await command(encoder->reset_calibration());
        if (!reset) co_return reset.error();
        co_return co_await read_calibration_memory();
      }
      // Shimmer2r has no reset command: write each sensor's datasheet defaults.
      for (SensorKind s : sensors::kAllSensorKinds) {
        const auto chip = d.chips.of(s);
        const auto range = model->range_of(s);
        if (!chip || !range) continue;
        auto defaults = sensors::default_parameters(s, *chip, *range);
        if (!defaults) continue;
        auto block = protocol::encode_calibration_block(*defaults, s, d.hardware);
        if (!block) co_return block.error();
        auto report = std::make_shared<api::WriteReport>();
        auto w = co_await write_block(s, *range, *block, report);
        if (!w) co_return w.error();
      }
      co_return Result<void>{};
    });
    rebuild_layout();
    publish_snapshot();
    emit_simple(api::DeviceEventType::Parameters, r ? "calibration memory reset to defaults" : "reset failed");
    co_return r;
  }

  awaitable<Result<void>> op_keep_alive() {
    if (state != DeviceState::Connected || !link) co_return Result<void>{};
    auto r = co_await command(encoder->keep_alive());
    if (!r && r.error().code == "deviceTimeout") on_link_lost(r.error());
    co_return Result<void>{};
  }

  // ---- housekeeping: silence watchdog, keep-alive, counters -----------------------------------

  void start_housekeeping() {
    if (housekeeping_started) return;
    housekeeping_started = true;
    asio::co_spawn(strand, housekeeping(shared_from_this()), asio::detached);
  }

  static awaitable<void> housekeeping(std::shared_ptr<Impl> self) {
    while (!self->shut_down) {
      self->housekeeping_timer.expires_after(std::chrono::milliseconds(250));
      co_await self->housekeeping_timer.async_wait(nothrow_awaitable);
      if (self->shut_down) break;
      self->tick();
    }
  }

  void tick() {
    const auto now = Clock::now();
    publish_counters();  // snapshots see counters at most one tick old
    if (state == DeviceState::Streaming && link && !in_flight && now - last_rx > opt.silence_timeout) {
      on_link_lost(make_error(std::string(links::codes::kLinkClosed),
                              fmt::format("no data for {:g} s while streaming", double(opt.silence_timeout.count()) / 1000),
                              "the device may be out of range or switched off"));
    }
    if (state == DeviceState::Connected && link && !ops_running && now - last_command > opt.keep_alive_interval) {
      last_command = now;
      enqueue("keepAlive", [self = shared_from_this()] { return self->op_keep_alive(); }, {});
    }
    if (connected() && now - last_counters_event >= opt.counters_interval) {
      last_counters_event = now;
      emit_simple(api::DeviceEventType::Counters, "counters");
    }
  }

  void do_shutdown() {
    if (shut_down) return;
    shut_down = true;
    wanted_connected = false;
    backoff_timer.cancel();
    housekeeping_timer.cancel();
    wait_timer.cancel();
    close_link();
    if (in_flight && !in_flight->result) {
      in_flight->result = Result<Reply>(shutting_down());
      reply_timer.cancel();
    }
    auto pending = std::move(ops);
    ops.clear();
    for (auto& op : pending)
      if (op.done) op.done(shutting_down());
    if (state != DeviceState::Disconnected) set_state(DeviceState::Disconnected, "the connection was closed");
  }
};

// ---- public interface ----------------------------------------------------------------------

DeviceConnection::DeviceConnection(const asio::any_io_executor& executor, api::DeviceRecord record,
                                   ConnectionOptions options, EventCallback on_event)
    : impl_(std::make_shared<Impl>(executor, std::move(record), options, std::move(on_event))) {
  impl_->publish_snapshot();
}

DeviceConnection::~DeviceConnection() { shutdown(); }

const api::DeviceRecord& DeviceConnection::record() const { return impl_->record; }

api::DeviceSnapshot DeviceConnection::snapshot() const {
  std::lock_guard lock(impl_->published_mutex);
  return impl_->published;
}

void DeviceConnection::connect(std::string why, Done done) {
  auto self = impl_;
  impl_->enqueue("connect", [self, why = std::move(why)] { return self->op_connect(why); }, std::move(done));
}

void DeviceConnection::disconnect(std::string why, Done done) {
  auto self = impl_;
  asio::post(impl_->strand, [self] {
    // Stop a reconnect loop or a connect attempt at once; a live link is closed politely by
    // the operation below (stop streaming first).
    self->wanted_connected = false;
    if (self->state == DeviceState::Reconnecting || self->state == DeviceState::Connecting) {
      self->backoff_timer.cancel();
      self->close_link();
      if (self->in_flight && !self->in_flight->result) {
        self->in_flight->result = Result<Reply>(make_error("cancelled", "the connection was cancelled"));
        self->reply_timer.cancel();
      }
    }
  });
  impl_->enqueue("disconnect", [self, why = std::move(why)] { return self->op_disconnect(why); }, std::move(done));
}

void DeviceConnection::configure(api::ConfigureRequest request, Done done) {
  auto self = impl_;
  impl_->enqueue("configure", [self, request] { return self->op_configure(request); }, std::move(done));
}

void DeviceConnection::start_streaming(Done done) {
  auto self = impl_;
  impl_->enqueue("startStreaming", [self] { return self->op_start(); }, std::move(done));
}

void DeviceConnection::stop_streaming(Done done) {
  auto self = impl_;
  impl_->enqueue("stopStreaming", [self] { return self->op_stop(); }, std::move(done));
}

void DeviceConnection::read_calibration(Done done) {
  auto self = impl_;
  impl_->enqueue("readCalibration", [self] { return self->op_read_calibration(); }, std::move(done));
}

void DeviceConnection::write_calibration(api::ParameterWrite write,
                                         std::function<void(Result<api::WriteReport>)> done) {
  auto self = impl_;
  auto report = std::make_shared<api::WriteReport>();
  impl_->enqueue(
      "writeCalibration", [self, write, report] { return self->op_write_calibration(write, report); },
      [report, done = std::move(done)](Result<void> r) {
        if (!r) return done(r.error());
        done(*report);
      });
}

void DeviceConnection::reset_calibration(Done done) {
  auto self = impl_;
  impl_->enqueue("resetCalibration", [self] { return self->op_reset_calibration(); }, std::move(done));
}

uint64_t DeviceConnection::add_sink(std::shared_ptr<api::SampleSink> sink) { return impl_->sinks.add(std::move(sink)); }

void DeviceConnection::remove_sink(uint64_t id) { impl_->sinks.remove(id); }

void DeviceConnection::shutdown(std::function<void()> done) {
  auto self = impl_;
  asio::post(impl_->strand, [self, done = std::move(done)] {
    self->do_shutdown();
    if (done) done();
  });
}

}  // namespace shimmercal::devices
