// ShimmerDevice: link, command parsing, output queue and faults, time and sampling. The
// per-flavour command handlers live in shimmer3_commands.cpp and shimmer2r_commands.cpp.
#include "core/sim/shimmer_device.hpp"

#include <algorithm>
#include <cmath>

namespace shimmercal::sim {

namespace {
constexpr double kClockHz = 32768.0;
constexpr uint8_t kAck = 0xFF;
constexpr uint8_t kNack = 0xFE;
}  // namespace

ShimmerDevice::ShimmerDevice(DeviceProfile profile)
    : profile_(std::move(profile)),
      traits_(firmware_traits(profile_.hardware, profile_.firmware)),
      model_(profile_.model),
      noise_rng_(profile_.seed),
      fault_rng_(profile_.seed ^ 0xA5A5F00DCAFE1234ull) {
  // The firmware detects its chips (I2C probing, board revision); the emulator's chips are
  // the ones the sensor model carries.
  chips_ = sensors::identify_chips(profile_.hardware,
                                   profile_.hardware == sensors::Hardware::Shimmer3
                                       ? std::optional<sensors::DaughterCard>(profile_.card)
                                       : std::nullopt);
  for (SensorKind k : sensors::kAllSensorKinds) {
    if (!model_.has(k)) continue;
    const auto chip = model_.sensor(k)->chip;
    switch (k) {
      case SensorKind::LnAccel: chips_.ln_accel = chip; break;
      case SensorKind::WrAccel: chips_.wr_accel = chip; break;
      case SensorKind::Gyro: chips_.gyro = chip; break;
      case SensorKind::Mag: chips_.mag = chip; break;
    }
  }
  created_ticks_ = now_ticks_ = std::floor(std::max(0.0, profile_.initial_uptime_s) * kClockHz);
  if (traits_.family == FirmwareFamily::Shimmer2rBtStream) init_shimmer2r_memory();
  else init_shimmer3_memory();
  channels_ = channels();
  sync_model_ranges();
}

// ---------------------------------------------------------------------------------------
// Link

void ShimmerDevice::link_connected() {
  if (link_up_) return;
  link_up_ = true;
  pending_op_.reset();
  args_.clear();
}

void ShimmerDevice::link_dropped() {
  if (!link_up_) return;
  link_up_ = false;
  tx_.clear();
  pending_op_.reset();
  args_.clear();
  stall_until_s_ = -1;
  last_reply_release_s_ = 0;
  crc_mode_ = protocol::CrcMode::Off;
  unsolicited_ack_prefix_ = true;
  switch (traits_.family) {
    case FirmwareFamily::Shimmer3LogAndStream:
      bt_streaming_ = false;
      if (!logging_) stop_sensing();
      break;
    case FirmwareFamily::Shimmer3BtStream:
      bts_stop_pending_ = bts_start_pending_ = false;
      stop_sensing();
      break;
    case FirmwareFamily::Shimmer2rBtStream:
      s2r_stop_pending_ = s2r_restart_pending_ = false;
      stop_sensing();
      break;
  }
  // A baud-rate change of the radio UART takes effect once the link is gone (BtStream, 0.x).
  if (pending_baud_ && !sensing_) {
    config_[fw::kNvBaudRate] = *pending_baud_;
    pending_baud_.reset();
  }
}

void ShimmerDevice::drop_link() {
  link_dropped();
  drop_requested_ = true;
}

bool ShimmerDevice::take_link_drop_request() { return std::exchange(drop_requested_, false); }

// ---------------------------------------------------------------------------------------
// Commands

void ShimmerDevice::receive(std::span<const uint8_t> from_host) {
  if (!link_up_ || muted()) return;
  for (uint8_t b : from_host) {
    if (!pending_op_) {
      const auto spec = arg_spec(b);
      if (!spec) continue;  // unknown opcodes are silently ignored (no ACK)
      if (spec->fixed == 0) {
        on_command(b, {});
      } else {
        pending_op_ = b;
        args_.clear();
        args_needed_ = spec->fixed;
        length_added_ = false;
      }
      continue;
    }
    args_.push_back(b);
    const auto spec = arg_spec(*pending_op_);
    if (!length_added_ && spec && spec->length_at >= 0 && args_.size() == std::size_t(spec->length_at) + 1) {
      args_needed_ += b;
      length_added_ = true;
    }
    if (args_.size() >= args_needed_) {
      const uint8_t op = *pending_op_;
      pending_op_.reset();
      const std::vector<uint8_t> args = std::move(args_);
      args_.clear();
      on_command(op, args);
    }
  }
}

void ShimmerDevice::on_command(uint8_t opcode, std::span<const uint8_t> args) {
  if (faults_.nack_next_command) {
    faults_.nack_next_command = false;
    send_reply({Reply::Kind::Nack, {}});
    return;
  }
  if (traits_.nack_while_sensing && sensing_ && blocked_while_sensing(opcode)) {
    send_reply({Reply::Kind::Nack, {}});
    return;
  }
  const Reply r = traits_.family == FirmwareFamily::Shimmer2rBtStream ? execute_shimmer2r(opcode, args)
                                                                     : execute_shimmer3(opcode, args);
  send_reply(r);
  if (traits_.family == FirmwareFamily::Shimmer3BtStream) run_bts_main_loop();
}

bool ShimmerDevice::blocked_while_sensing(uint8_t op) const {
  // log-and-stream-common ShimBt_isCmdBlockedWhileSensing (protocol.md §1.4).
  constexpr uint8_t kBlocked[] = {0x05, 0x08, 0x09, 0x0E, 0x11, 0x14, 0x17, 0x1A, 0x21, 0x37, 0x3A,
                                  0x40, 0x43, 0x46, 0x49, 0x4C, 0x4F, 0x52, 0x5A, 0x5B, 0x5E, 0x61,
                                  0x64, 0x67, 0x6A, 0x6D, 0x73, 0x76, 0x79, 0x7C, 0x7F, 0x82, 0x85,
                                  0x8C, 0x98, 0x9B, 0x9C, 0xA4, 0xA8, 0xA9, 0xAC, 0xAF, 0xB2};
  return std::find(std::begin(kBlocked), std::end(kBlocked), op) != std::end(kBlocked);
}

void ShimmerDevice::send_reply(const Reply& r) {
  if (r.kind == Reply::Kind::Silent) return;
  if (faults_.omit_next_ack) {
    // As the LogAndStream < 0.15.4 race did: the whole reply write is lost.
    faults_.omit_next_ack = false;
    return;
  }
  std::vector<uint8_t> unit;
  unit.reserve(r.payload.size() + 3);
  unit.push_back(r.kind == Reply::Kind::Ack ? kAck : kNack);
  unit.insert(unit.end(), r.payload.begin(), r.payload.end());
  append_crc(unit);
  queue(std::move(unit), true);
}

// ---------------------------------------------------------------------------------------
// Output

void ShimmerDevice::append_crc(std::vector<uint8_t>& unit) const {
  if (crc_mode_ == protocol::CrcMode::Off) return;
  const uint16_t crc = protocol::shimmer_crc(unit);
  unit.push_back(uint8_t(crc & 0xFF));
  if (crc_mode_ == protocol::CrcMode::TwoByte) unit.push_back(uint8_t(crc >> 8));
}

void ShimmerDevice::queue(std::vector<uint8_t> unit, bool reply) {
  if (!link_up_ || unit.empty()) return;
  const double now = time_s();
  double release = now;
  if (reply) {
    // Replies keep their order even when delayed; data packets are not held behind them.
    release = std::max(now + faults_.ack_delay_s, last_reply_release_s_);
    last_reply_release_s_ = release;
  }
  tx_.push_back(TxUnit{std::move(unit), release, reply});
}

std::size_t ShimmerDevice::queued_output_bytes() const {
  std::size_t n = 0;
  for (const auto& u : tx_) n += u.bytes.size();
  return n;
}

void ShimmerDevice::stall(double seconds) { stall_until_s_ = std::max(stall_until_s_, time_s() + seconds); }

void ShimmerDevice::mute(double seconds) { mute_until_s_ = seconds > 0 ? time_s() + seconds : -1; }

std::vector<uint8_t> ShimmerDevice::take_output() {
  std::vector<uint8_t> out;
  const double now = time_s();
  if (muted()) {
    tx_.clear();  // lost on the way, not held back
    return out;
  }
  if (!link_up_ || now < stall_until_s_) return out;
  bool replies_blocked = false;
  std::deque<TxUnit> kept;
  for (auto& u : tx_) {
    const bool ready = u.release_s <= now + 1e-12 && !(u.reply && replies_blocked);
    if (!ready) {
      if (u.reply) replies_blocked = true;
      kept.push_back(std::move(u));
      continue;
    }
    for (uint8_t b : u.bytes) {
      const uint64_t pos = output_position_++;
      if (faults_.lose_at_byte && *faults_.lose_at_byte == pos) {
        faults_.lose_at_byte.reset();
        continue;
      }
      if (faults_.lose_probability > 0 && fault_rng_.uniform() < faults_.lose_probability) continue;
      bool corrupt = false;
      if (faults_.corrupt_at_byte && *faults_.corrupt_at_byte == pos) {
        faults_.corrupt_at_byte.reset();
        corrupt = true;
      }
      if (faults_.corrupt_probability > 0 && fault_rng_.uniform() < faults_.corrupt_probability) corrupt = true;
      if (corrupt) b ^= uint8_t(1 + fault_rng_.next() % 255);  // never XOR 0: the byte changes
      out.push_back(b);
    }
  }
  tx_ = std::move(kept);
  return out;
}

Result<void> ShimmerDevice::send_unsolicited_status() {
  if (!traits_.in_stream)
    return make_error("unsupported", "only LogAndStream firmware sends in-stream status packets",
                      "use a shimmer3-ls016 or shimmer3-ls1 device");
  if (!link_up_) return make_error("notConnected", "the device has no link to send the status on");
  std::vector<uint8_t> unit;
  if (unsolicited_ack_prefix_) unit.push_back(kAck);
  unit.insert(unit.end(), {0x8A, 0x71, status_byte()});
  append_crc(unit);
  queue(std::move(unit), false);
  return {};
}

void ShimmerDevice::set_docked(bool docked) {
  if (profile_.docked == docked) return;
  profile_.docked = docked;
  if (traits_.family != FirmwareFamily::Shimmer3LogAndStream) return;
  if (docked && logging_) {
    // SD logging needs the card, which the dock takes over.
    logging_ = false;
    if (!bt_streaming_) stop_sensing();
  }
  if (link_up_) (void)send_unsolicited_status();
}

// ---------------------------------------------------------------------------------------
// Time and sampling

double ShimmerDevice::time_s() const { return (now_ticks_ - created_ticks_) / kClockHz; }

double ShimmerDevice::sampling_rate_hz() const {
  const int64_t p = period_ticks();
  return p > 0 ? kClockHz / double(p) : 0.0;
}

int64_t ShimmerDevice::period_ticks() const {
  if (traits_.family == FirmwareFamily::Shimmer2rBtStream) {
    // Period in TinyOS binary milliseconds (1024 per second); 255 means off.
    const uint8_t code = config_[fw::kS2rSamplingRate];
    return (code == 0 || code == 255) ? 0 : int64_t(code) * 32;
  }
  return rate_ticks();
}

void ShimmerDevice::start_sensing() {
  sensing_ = true;
  channels_ = channels();
  stream_start_tick_ = int64_t(std::ceil(now_ticks_));
  next_sample_tick_ = stream_start_tick_ + period_ticks();
  skip_until_tick_ = double(stream_start_tick_) + traits_.skip_after_start_s * kClockHz;
  s2r_buffer_.clear();
  s2r_buffered_ = 0;
}

void ShimmerDevice::stop_sensing() {
  sensing_ = false;
  s2r_buffer_.clear();
  s2r_buffered_ = 0;
}

void ShimmerDevice::config_changed() {
  channels_ = channels();
  sync_model_ranges();
  if (!sensing_) return;
  switch (traits_.family) {
    case FirmwareFamily::Shimmer3LogAndStream:
      // 0.x: stopSensing + SetStartSensing: the sampling grid restarts now.
      stop_sensing();
      start_sensing();
      break;
    case FirmwareFamily::Shimmer3BtStream:
      bts_stop_pending_ = true;
      bts_start_pending_ = true;
      break;
    case FirmwareFamily::Shimmer2rBtStream:
      s2r_stop_pending_ = true;
      s2r_restart_pending_ = true;
      break;
  }
}

void ShimmerDevice::run_bts_main_loop() {
  if (bts_start_pending_ && !bts_stop_pending_) {
    bts_start_pending_ = false;
    if (!sensing_) start_sensing();
  }
}

void ShimmerDevice::advance(double dt_s) {
  if (!(dt_s > 0)) return;
  const double target = now_ticks_ + dt_s * kClockHz;
  while (sensing_ && period_ticks() > 0 && double(next_sample_tick_) <= target) {
    const int64_t tick = next_sample_tick_;
    now_ticks_ = std::max(now_ticks_, double(tick));
    motion_.advance(time_s() - motion_.state().t_s);
    take_sample(tick);
  }
  now_ticks_ = target;
  motion_.advance(time_s() - motion_.state().t_s);
}

void ShimmerDevice::take_sample(int64_t tick) {
  next_sample_tick_ = tick + period_ticks();
  const bool sendable = link_up_ && bt_streaming_ && double(tick) >= skip_until_tick_;
  switch (traits_.family) {
    case FirmwareFamily::Shimmer3LogAndStream: {
      if (!sendable) return;
      std::vector<uint8_t> pkt{0x00};
      for (int i = 0; i < traits_.timestamp_bytes; ++i) pkt.push_back(uint8_t(uint64_t(tick) >> (8 * i)));
      SampleValues v;
      fill_sample(v, channels_);
      write_shimmer3_channels(pkt, channels_, v, chips_.mag == sensors::Chip::LSM303AHTR);
      append_crc(pkt);
      queue(std::move(pkt), false);
      return;
    }
    case FirmwareFamily::Shimmer3BtStream: {
      // Timer B restarts with sensing, so the timestamp counts from the start.
      std::vector<uint8_t> pkt{0x00};
      const auto ts = uint64_t(tick - stream_start_tick_);
      for (int i = 0; i < traits_.timestamp_bytes; ++i) pkt.push_back(uint8_t(ts >> (8 * i)));
      SampleValues v;
      fill_sample(v, channels_);
      write_shimmer3_channels(pkt, channels_, v, chips_.mag == sensors::Chip::LSM303AHTR);
      if (bts_stop_pending_) {
        // The STOP ACK rides at the end of the last data packet, in the same write.
        bts_stop_pending_ = false;
        stop_sensing();
        if (faults_.omit_next_ack) faults_.omit_next_ack = false;
        else pkt.push_back(kAck);
      }
      // Skip50ms(): nothing is written during the first 50 ms after a start, not even that ACK.
      if (link_up_ && bt_streaming_ && double(tick) >= skip_until_tick_) queue(std::move(pkt), false);
      run_bts_main_loop();
      return;
    }
    case FirmwareFamily::Shimmer2rBtStream: {
      if (s2r_stop_pending_) {
        // The sample prepared when the stop is seen is not sent.
        s2r_stop_pending_ = false;
        stop_sensing();
        if (std::exchange(s2r_restart_pending_, false)) start_sensing();
        return;
      }
      const uint8_t buffer_size = std::max<uint8_t>(1, config_[fw::kS2rBufferSize]);
      const auto ts = uint16_t(uint64_t(tick) & 0xFFFF);
      s2r_buffer_.push_back(uint8_t(ts & 0xFF));
      s2r_buffer_.push_back(uint8_t(ts >> 8));
      SampleValues v;
      fill_sample(v, channels_);
      write_shimmer2r_channels(s2r_buffer_, channels_, v);
      if (++s2r_buffered_ < buffer_size) return;
      std::vector<uint8_t> pkt{0x00};
      pkt.insert(pkt.end(), s2r_buffer_.begin(), s2r_buffer_.end());
      s2r_buffer_.clear();
      s2r_buffered_ = 0;
      if (link_up_ && bt_streaming_) queue(std::move(pkt), false);
      return;
    }
  }
}

void ShimmerDevice::fill_sample(SampleValues& v, const std::vector<uint8_t>& ids) {
  const bool s2r = traits_.family == FirmwareFamily::Shimmer2rBtStream;
  auto has = [&ids](uint8_t lo, uint8_t hi) {
    return std::any_of(ids.begin(), ids.end(), [&](uint8_t id) { return id >= lo && id <= hi; });
  };
  auto sense = [this](SensorKind k) { return model_.sense(k, motion_.state(), noise_rng_).value_or(Raw3{}); };
  auto adc = [this](double mean, double sd) {
    return uint16_t(std::clamp(std::lround(mean + noise_rng_.normal(sd)), 0L, 4095L));
  };
  if (s2r) {
    if (has(0x00, 0x02)) v.ln_accel = sense(SensorKind::LnAccel);
    if (has(0x03, 0x05)) v.gyro = sense(SensorKind::Gyro);
    if (has(0x06, 0x08)) v.mag = sense(SensorKind::Mag);
    for (uint8_t id : ids)
      if (id >= 0x09 && id < v.adc.size()) v.adc[id] = adc(2048, 2);
    const uint8_t gsr_range = std::min<uint8_t>(config_[fw::kS2rGsrRange], 3);
    v.adc[0x0B] = uint16_t((v.adc[0x0B] & 0x0FFF) | (gsr_range << 14));
    v.adc[0x12] = 0;  // heart rate: no beat
    return;
  }
  if (has(0x00, 0x02)) v.ln_accel = sense(SensorKind::LnAccel);
  if (has(0x04, 0x06)) v.wr_accel = sense(SensorKind::WrAccel);
  if (has(0x07, 0x09)) v.mag = sense(SensorKind::Mag);
  if (has(0x0A, 0x0C)) v.gyro = sense(SensorKind::Gyro);
  if (has(0x14, 0x19)) {
    // The MPU's own accelerometer and AK8975 magnetometer: datasheet scale, die axes of the
    // gyroscope, no error model (they are not calibrated by this product).
    const Mat3 die = sensors::default_parameters(SensorKind::Gyro, chips_.gyro.value_or(sensors::Chip::MPU9150), 1)
                         .value_or(CalibrationParameters{})
                         .alignment;
    const Vec3 g = die * model_.physical(SensorKind::LnAccel, motion_.state()) / kStandardGravity;
    const Vec3 b = die * model_.physical(SensorKind::Mag, motion_.state());
    const int range = (cfg(3) >> 6) & 0x03;
    for (int i = 0; i < 3; ++i) {
      v.alt_accel[i] = int32_t(std::clamp(std::lround(g[i] * (16384 >> range) + noise_rng_.normal(4)), -32768L, 32767L));
      v.alt_mag[i] = int32_t(std::lround(b[i] * 100.0 / 0.3 + noise_rng_.normal(1)));  // 0.3 uT per count
    }
  }
  v.adc[0x03] = adc(profile_.battery.adc, 1.0);
  for (uint8_t id : {0x0D, 0x0E, 0x0F, 0x10, 0x11, 0x12, 0x13, 0x27, 0x28}) v.adc[id] = adc(id == 0x10 ? 2048 : 1024, 2);
  const uint8_t gsr_range = (cfg(3) >> 1) & 0x07;
  v.adc[0x1C] = uint16_t((adc(2500, 3) & 0x0FFF) | ((gsr_range > 3 ? 1 : gsr_range) << 14));
  v.bmp_temperature = uint16_t(27898 + std::lround(noise_rng_.normal(2)));
  v.bmp_pressure = uint32_t(6100000 + std::lround(noise_rng_.normal(20)));
  v.exg_status = {0xC0, 0xC0};
  for (auto& e : v.exg) e = int32_t(std::lround(noise_rng_.normal(200)));
}

}  // namespace shimmercal::sim
