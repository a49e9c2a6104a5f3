#include "core/protocol/stream_parser.hpp"

#include <algorithm>
#include <cstring>

#include "core/protocol/inquiry.hpp"
#include "core/protocol/opcodes.hpp"

namespace shimmercal::protocol {
namespace {

// How far apart (in sampling periods) a data packet and its successors may be: the device
// may drop a few samples itself (LogAndStream under load), which the timestamps show.
constexpr uint32_t kMaxAdjacentPeriods = 5;
constexpr uint32_t kHistorySlackPeriods = 1;
// Bytes dropped (in data units) after which the history no longer vouches for anything.
constexpr std::size_t kReanchorUnits = 3;

std::size_t in_stream_body_size(uint8_t sub) {
  switch (sub) {
    case op::kStatusResponse: return 1;
    case op::kBatteryResponse: return 3;
    default: return 0;  // directory: 1 + length byte; unknown: 0
  }
}

}  // namespace

void StreamParser::configure(const DeviceDescription& device) { device_ = device; }

void StreamParser::set_layout(const PacketLayout& layout, uint32_t period_ticks) {
  layout_ = layout;
  has_layout_ = true;
  layout_error_.reset();
  unwrapper_.configure(layout.timestamp_bytes, period_ticks);
  verified_at_ = SIZE_MAX;
  skipped_since_data_ = 0;
}

void StreamParser::expect(const Command& command) {
  expected_ = command.response;
  awaiting_ack_ = true;
  if (command.switches_crc_to) crc_mode_ = *command.switches_crc_to;
}

void StreamParser::reset() {
  if (in_process_) {
    reset_pending_ = true;
    return;
  }
  do_reset();
}

void StreamParser::do_reset() {
  reset_pending_ = false;
  end_ = 0;
  expected_.reset();
  awaiting_ack_ = false;
  crc_mode_ = CrcMode::Off;
  in_sync_ = true;
  pending_garbage_ = 0;
  skipped_since_data_ = 0;
  verified_at_ = SIZE_MAX;
  loose_timing_ = false;
  unwrapper_.reset();
}

void StreamParser::feed(std::span<const uint8_t> bytes, EventSink sink) {
  counters_.bytes += bytes.size();
  while (!bytes.empty()) {
    const std::size_t n = std::min(bytes.size(), kBufferSize - end_);
    std::memcpy(buffer_.data() + end_, bytes.data(), n);
    end_ += n;
    bytes = bytes.subspan(n);
    if (!process(sink, false)) return;  // reset from the callback: drop the rest
  }
}

void StreamParser::flush(EventSink sink) {
  if (!process(sink, true)) return;
  emit_garbage(sink);
  // Everything pending is decided; the device writes whole units, so after a quiet link the
  // next byte starts one.
  in_sync_ = end_ == 0;
}

bool StreamParser::process(EventSink& sink, bool final) {
  in_process_ = true;
  std::size_t pos = 0;
  while (pos < end_) {
    const Decision d = try_unit(pos, final);
    if (d.verdict == Verdict::NeedMore) {
      // The buffer is sized far above the longest lookahead; if it is ever full, give up
      // on the oldest byte rather than stall.
      if (pos == 0 && end_ == kBufferSize) {
        ++pending_garbage_;
        ++skipped_since_data_;
        in_sync_ = false;
        ++pos;
        continue;
      }
      break;
    }
    if (d.verdict == Verdict::Reject) {
      ++pending_garbage_;
      ++skipped_since_data_;
      in_sync_ = false;
      ++pos;
      continue;
    }
    // A CRC-less single unit found while resynchronising proves little: the bytes after it
    // must prove themselves. Data packets and CRC-checked units re-establish sync.
    const bool anchors = in_sync_ || crc_mode_ != CrcMode::Off || buffer_[pos] == op::kDataPacket;
    emit_garbage(sink);
    emit_unit(pos, d.length, sink);
    if (reset_pending_) break;
    pos += d.length;
    in_sync_ = anchors;
  }
  in_process_ = false;
  if (reset_pending_) {
    do_reset();
    return false;
  }
  if (pos > 0) {
    std::memmove(buffer_.data(), buffer_.data() + pos, end_ - pos);
    end_ -= pos;
    verified_at_ = (verified_at_ != SIZE_MAX && verified_at_ >= pos) ? verified_at_ - pos : SIZE_MAX;
  }
  return true;
}

StreamParser::Decision StreamParser::try_unit(std::size_t at, bool final) {
  const uint8_t b = buffer_[at];
  if (b == op::kDataPacket) {
    if (has_layout_) {
      // try_data's rhythm bookkeeping belongs to a decision: a unit that needs more bytes is
      // tried again when they arrive and must not count once per try, or the events would
      // depend on how the link cut the stream (found by tests/fuzz/stream_parser_fuzz).
      const bool loose_timing_before = loose_timing_;
      const uint32_t rhythm_streak_before = rhythm_streak_;
      const Decision d = try_data(at, final);
      if (d.verdict == Verdict::NeedMore) {
        loose_timing_ = loose_timing_before;
        rhythm_streak_ = rhythm_streak_before;
      }
      return d;
    }
    return {Verdict::Reject};
  }
  if (b == op::kAck) return try_ack_prefixed(at, final);
  if (b == op::kNack) {
    // A NACK answers a command, and only LogAndStream v1.x sends one.
    if (!awaiting_ack_ || (device_ && !device_->capabilities.nack_while_streaming)) return {Verdict::Reject};
    const std::size_t len = 1 + crc_size(crc_mode_);
    if (at + len > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
    if (!crc_ok(at, 1)) {
      if (in_sync_) ++counters_.crc_failures;
      return {Verdict::Reject};
    }
    return finish_non_data(at, len, final);
  }
  if (b == op::kInStreamResponse) return try_in_stream(at, at + 1, final);
  if (expected_ && !expected_->in_stream() && b == expected_->opcode) return try_response(at, at, final);
  return {Verdict::Reject};
}

StreamParser::Decision StreamParser::try_ack_prefixed(std::size_t at, bool final) {
  if (at + 1 >= end_) {
    // A lone FF at the end. With CRC off, when it answers a command that has no response, it
    // is a complete ACK (an unsolicited in-stream unit after it still parses on its own).
    if (crc_mode_ == CrcMode::Off && awaiting_ack_ && !expected_) {
      if (final || in_sync_) return {Verdict::Accept, 1};
    }
    return {final ? Verdict::Reject : Verdict::NeedMore};
  }
  const uint8_t next = buffer_[at + 1];
  if (next == op::kInStreamResponse) return try_in_stream(at, at + 2, final);
  if (expected_ && !expected_->in_stream() && next == expected_->opcode) return try_response(at, at + 1, final);
  // A plain ACK answers the command in flight; without one, an FF not followed by 8A is noise.
  if (!awaiting_ack_) return {Verdict::Reject};
  const std::size_t len = 1 + crc_size(crc_mode_);
  if (at + len > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
  if (!crc_ok(at, 1)) {
    if (in_sync_) ++counters_.crc_failures;
    return {Verdict::Reject};
  }
  return finish_non_data(at, len, final);
}

StreamParser::Decision StreamParser::try_in_stream(std::size_t at, std::size_t sub_at, bool final) {
  if (sub_at >= end_) return {final ? Verdict::Reject : Verdict::NeedMore};
  const uint8_t sub = buffer_[sub_at];
  std::size_t body = in_stream_body_size(sub);
  if (sub == op::kDirResponse) {
    if (sub_at + 1 >= end_) return {final ? Verdict::Reject : Verdict::NeedMore};
    body = 1 + std::size_t(buffer_[sub_at + 1]);
  } else if (body == 0) {
    return {Verdict::Reject};
  }
  const std::size_t message = sub_at + 1 + body - at;
  const std::size_t len = message + crc_size(crc_mode_);
  if (at + len > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
  if (!crc_ok(at, message)) {
    if (in_sync_) ++counters_.crc_failures;
    return {Verdict::Reject};
  }
  return finish_non_data(at, len, final);
}

StreamParser::Decision StreamParser::try_response(std::size_t at, std::size_t opcode_at, bool final) {
  const ResponseSpec& spec = *expected_;
  std::size_t payload = spec.fixed_size;
  if (spec.count_index >= 0) {
    const std::size_t count_at = opcode_at + 1 + std::size_t(spec.count_index);
    if (count_at >= end_) return {final ? Verdict::Reject : Verdict::NeedMore};
    payload += buffer_[count_at];
  }
  const std::size_t message = opcode_at + 1 + payload - at;
  const std::size_t len = message + crc_size(crc_mode_);
  if (len > kBufferSize / 2) return {Verdict::Reject};
  if (at + len > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
  // A response whose ACK was lost still carries the CRC computed over the ACK byte.
  if (!crc_ok(at, message, /*virtual_ack=*/at == opcode_at)) {
    if (in_sync_) ++counters_.crc_failures;
    return {Verdict::Reject};
  }
  return finish_non_data(at, len, final);
}

StreamParser::Decision StreamParser::finish_non_data(std::size_t at, std::size_t length, bool final) {
  if (in_sync_) return {Verdict::Accept, length};
  // After dropped bytes, a unit is believed only if a plausible unit follows it.
  const std::size_t s = at + length;
  if (s >= end_) return {final ? Verdict::Accept : Verdict::NeedMore, length};
  const uint8_t b = buffer_[s];
  if (b == op::kDataPacket && has_layout_) {
    if (s + data_unit_size() > end_) return {final ? Verdict::Accept : Verdict::NeedMore, length};
    return {data_frame_ok(s) ? Verdict::Accept : Verdict::Reject, length};
  }
  return {plausible_start(b) ? Verdict::Accept : Verdict::Reject, length};
}

StreamParser::Decision StreamParser::try_data(std::size_t at, bool final) {
  const std::size_t unit = data_unit_size();
  if (at + unit > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
  if (!data_frame_ok(at)) {
    if (in_sync_ && crc_mode_ != CrcMode::Off) ++counters_.crc_failures;
    return {Verdict::Reject};
  }
  const Decision accept{Verdict::Accept, unit};
  const Decision reject{Verdict::Reject};
  // A two-byte CRC alone is strong enough (a misframed unit passes 1 time in 65536).
  if (crc_mode_ == CrcMode::TwoByte) return accept;

  const uint32_t ts = timestamp_at(at);
  // History: the timestamp follows the last accepted packet by whole periods, allowing for
  // the packets that the dropped bytes could have held plus a few lost by the device.
  const bool no_history = !unwrapper_.started();
  const uint32_t max_history_periods = 2 + skipped_since_data_ / uint32_t(unit) + kHistorySlackPeriods;
  const bool history_ok = !no_history && periods_apart(unwrapper_.distance_from_last(ts), 1, max_history_periods);
  if (loose_timing_ && !no_history) {
    // Trust the rhythm again after 8 packets in a row that keep it within 2 ticks.
    if (periods_apart(unwrapper_.distance_from_last(ts), 1, max_history_periods, /*strict=*/true))
      loose_timing_ = ++rhythm_streak_ < 8;
    else
      rhythm_streak_ = 0;
  }
  // Without usable history (stream start, a long loss, a large device-side gap) the packet
  // must anchor a new timeline. After a short loss, a history mismatch means misframing.
  const bool long_loss = skipped_since_data_ >= kReanchorUnits * unit;
  const bool anchoring = no_history || long_loss;
  // A packet that starts inside this one and continues the history means this one is the
  // misframed one (it lost a byte, and its last bytes belong to the next packet).
  // (That inner packet must itself be confirmed by the packet after it.)
  auto misframed = [&] {
    if (no_history) return false;
    for (std::size_t q = at + 1; q < at + unit; ++q) {
      if (buffer_[q] != op::kDataPacket || q + unit > end_ || !data_frame_ok(q)) continue;
      if (!periods_apart(unwrapper_.distance_from_last(timestamp_at(q)), 1, max_history_periods, true)) continue;
      const std::size_t next = q + unit;
      if (final && next == end_) return true;  // it ends exactly where the stream ends
      if (next + unit > end_) continue;
      if (buffer_[next] != op::kDataPacket) {
        if (plausible_start(buffer_[next])) return true;
      } else if (data_frame_ok(next) &&
                 periods_apart((timestamp_at(next) - timestamp_at(q)) & unwrapper_.mask(), 1, kMaxAdjacentPeriods,
                               true)) {
        return true;
      }
    }
    return false;
  };
  // Not enough bytes to confirm: wait, or (flushing) decide on what is there.
  const Decision undecided{
      final ? ((history_ok || anchoring) && !misframed() ? Verdict::Accept : Verdict::Reject) : Verdict::NeedMore,
      unit};
  auto follows = [&](std::size_t from, std::size_t q, uint32_t min_p, uint32_t max_p) {
    return buffer_[q] == op::kDataPacket && data_frame_ok(q) &&
           periods_apart((timestamp_at(q) - timestamp_at(from)) & unwrapper_.mask(), min_p, max_p);
  };

  const std::size_t s = at + unit;
  if (s >= end_) return undecided;
  const uint8_t b = buffer_[s];
  const bool successor_is_data = b == op::kDataPacket;
  if (successor_is_data && s + unit > end_) return undecided;
  const bool successor_follows = successor_is_data && follows(at, s, 1, kMaxAdjacentPeriods);

  if (!history_ok) {
    if (anchoring) {
      if (successor_follows) return accept;
      if (plausible_start(b) && !successor_is_data && in_sync_) return accept;
      // Safety net for a device whose timestamps do not keep the timer's rhythm: after a
      // long loss, fall back to the Java host's rule (header, CRC and the next header).
      if (long_loss && successor_is_data && data_frame_ok(s)) {
        loose_timing_ = true;  // until packets keep the rhythm again
        rhythm_streak_ = 0;
        return accept;
      }
    }
    // A timeline that disagrees with the history is believed only when two more packets
    // continue it (a device-side gap longer than the history allows).
    if (!successor_follows) return anchoring ? confirm_by_packet_after_next(at, final) : reject;
    const std::size_t s2 = s + unit;
    if (s2 + unit > end_) return {final ? Verdict::Reject : Verdict::NeedMore};
    return follows(s, s2, 1, kMaxAdjacentPeriods) ? accept : reject;
  }

  // The packet continues the history; its successor confirms the framing: a data packet
  // that follows it, or a complete non-data unit after which such a packet (or another unit,
  // or the end of the stream) comes.
  if (successor_follows) return accept;
  if (!successor_is_data && plausible_start(b)) {
    const std::size_t len = non_data_length(s);
    if (len == SIZE_MAX || (len != 0 && s + len >= end_)) {
      if (!final) return {Verdict::NeedMore};
      if (len != SIZE_MAX && !misframed()) return accept;
    } else if (len != 0) {
      const std::size_t after = s + len;
      const uint8_t c = buffer_[after];
      if (c != op::kDataPacket) {
        if (plausible_start(c)) return accept;
      } else if (after + unit > end_) {
        if (!final) return {Verdict::NeedMore};
        if (!misframed()) return accept;
      } else if (follows(at, after, 1, kMaxAdjacentPeriods)) {
        return accept;
      }
    }
  }
  // A successor that continues the history but not this packet: this one is the odd one.
  if (successor_is_data && data_frame_ok(s) &&
      periods_apart(unwrapper_.distance_from_last(timestamp_at(s)), 1, max_history_periods))
    return reject;
  // The successor is damaged. The packet after it may still confirm this one anywhere
  // within two units (the damaged successor may have lost or gained bytes), unless this one
  // is the misframed one.
  if (misframed()) return reject;
  const std::size_t window_end = s + 2 * unit;
  if (window_end + unit > end_) return undecided;
  for (std::size_t q = s + 1; q <= window_end; ++q)
    if (follows(at, q, 1, kMaxAdjacentPeriods + 1)) return accept;
  return reject;
}

StreamParser::Decision StreamParser::confirm_by_packet_after_next(std::size_t at, bool final) {
  // Anchoring packet whose successor is damaged: the packet after the successor confirms it.
  const std::size_t unit = data_unit_size();
  const std::size_t s2 = at + 2 * unit;
  if (s2 + unit > end_) return {final ? Verdict::Accept : Verdict::NeedMore, unit};
  if (buffer_[s2] == op::kDataPacket && data_frame_ok(s2) &&
      periods_apart((timestamp_at(s2) - timestamp_at(at)) & unwrapper_.mask(), 2, kMaxAdjacentPeriods + 1))
    return {Verdict::Accept, unit};
  return {Verdict::Reject};
}

// Length of the non-data unit framed at `at` (with its CRC bytes), 0 when no unit can start
// there, SIZE_MAX when more bytes are needed to tell. Pure: no counters, no sync state.
std::size_t StreamParser::non_data_length(std::size_t at) const {
  const std::size_t crc = crc_size(crc_mode_);
  auto need = [&](std::size_t n) { return at + n > end_; };
  auto in_stream = [&](std::size_t sub_at) -> std::size_t {
    if (sub_at >= end_) return SIZE_MAX;
    const uint8_t sub = buffer_[sub_at];
    std::size_t body = in_stream_body_size(sub);
    if (sub == op::kDirResponse) {
      if (sub_at + 1 >= end_) return SIZE_MAX;
      body = 1 + std::size_t(buffer_[sub_at + 1]);
    } else if (body == 0) {
      return 0;
    }
    return sub_at + 1 + body - at + crc;
  };
  auto response = [&](std::size_t opcode_at) -> std::size_t {
    std::size_t payload = expected_->fixed_size;
    if (expected_->count_index >= 0) {
      const std::size_t count_at = opcode_at + 1 + std::size_t(expected_->count_index);
      if (count_at >= end_) return SIZE_MAX;
      payload += buffer_[count_at];
    }
    return opcode_at + 1 + payload - at + crc;
  };
  const uint8_t b = buffer_[at];
  const bool awaited_response = expected_ && !expected_->in_stream();
  if (b == op::kInStreamResponse) return in_stream(at + 1);
  if (awaited_response && b == expected_->opcode) return response(at);
  if (b == op::kNack) return (awaiting_ack_ && (!device_ || device_->capabilities.nack_while_streaming)) ? 1 + crc : 0;
  if (b != op::kAck) return 0;
  if (need(2)) return SIZE_MAX;
  const uint8_t next = buffer_[at + 1];
  if (next == op::kInStreamResponse) return in_stream(at + 2);
  if (awaited_response && next == expected_->opcode) return response(at + 1);
  return awaiting_ack_ ? 1 + crc : 0;
}

bool StreamParser::periods_apart(uint32_t d, uint32_t min_periods, uint32_t max_periods, bool strict) const {
  const uint32_t period = unwrapper_.period_ticks();
  if (period == 0) return d > 0 && d <= unwrapper_.mask() / 2;  // rate unknown: forward only
  // Firmware timestamps come from a fixed-period timer; allow 1/32 period of jitter. A veto
  // (this packet is misframed) needs the strict form: within 2 ticks.
  // After the safety net below had to be used, the rhythm is not trusted: any distance that
  // rounds to the right number of periods counts.
  const uint32_t tolerance = strict ? 2 : loose_timing_ ? period / 2 : std::max<uint32_t>(2, period / 32);
  const uint32_t j = static_cast<uint32_t>((uint64_t(d) + period / 2) / period);
  if (j < min_periods || j > max_periods) return false;
  const uint64_t nominal = uint64_t(j) * period;
  const uint64_t diff = d > nominal ? d - nominal : nominal - d;
  return diff <= tolerance;
}

bool StreamParser::plausible_start(uint8_t b) const {
  return b == op::kAck || b == op::kNack || b == op::kInStreamResponse ||
         (expected_ && !expected_->in_stream() && b == expected_->opcode);
}

bool StreamParser::crc_ok(std::size_t at, std::size_t message_length, bool virtual_ack) const {
  if (crc_mode_ == CrcMode::Off) return true;
  const std::span<const uint8_t> crc(&buffer_[at + message_length], crc_size(crc_mode_));
  if (!virtual_ack) return crc_matches({&buffer_[at], message_length}, crc, crc_mode_);
  std::array<uint8_t, kBufferSize / 2 + 1> tmp;
  tmp[0] = op::kAck;
  std::memcpy(tmp.data() + 1, &buffer_[at], message_length);
  return crc_matches({tmp.data(), message_length + 1}, crc, crc_mode_);
}

bool StreamParser::data_frame_ok(std::size_t at) {
  if (at == verified_at_) return true;
  if (buffer_[at] != op::kDataPacket) return false;
  if (!crc_ok(at, layout_.packet_size)) return false;
  verified_at_ = at;
  return true;
}

void StreamParser::emit_garbage(EventSink& sink) {
  if (pending_garbage_ == 0) return;
  counters_.garbage_bytes += pending_garbage_;
  ++counters_.garbage_runs;
  const ParserEvent e{Garbage{pending_garbage_}};
  pending_garbage_ = 0;
  sink(e);
}

void StreamParser::emit_data(std::size_t at, EventSink& sink) {
  ParserEvent e{std::in_place_type<DataPacket>};
  DataPacket& p = std::get<DataPacket>(e);
  const uint8_t* packet = &buffer_[at];
  p.timestamp_raw = layout_.timestamp(packet);
  const auto step = unwrapper_.next(p.timestamp_raw);
  p.ticks = step.ticks;
  p.lost_before = step.lost;
  const std::size_t n = layout_.channel_count;
  for (std::size_t i = 0; i < n; ++i) values_[i] = layout_.channel_value(packet, i);
  for (std::size_t s = 0; s < 4; ++s) {
    const auto& axes = layout_.axis_channel[s];
    if (axes[0] < 0) continue;
    p.sensors = static_cast<uint8_t>(p.sensors | (1u << s));
    p.raw[s] = {values_[std::size_t(axes[0])], values_[std::size_t(axes[1])], values_[std::size_t(axes[2])]};
  }
  p.channels = {values_.data(), n};
  p.bytes = {packet, layout_.packet_size};
  ++counters_.data_packets;
  if (step.lost) {
    ++counters_.timestamp_gaps;
    counters_.lost_packets += step.lost;
  }
  skipped_since_data_ = 0;
  sink(e);
}

void StreamParser::emit_unit(std::size_t at, std::size_t length, EventSink& sink) {
  const std::size_t crc = crc_size(crc_mode_);
  const uint8_t first = buffer_[at];
  if (first == op::kDataPacket) return emit_data(at, sink);
  if (first == op::kNack) {
    ++counters_.nacks;
    expected_.reset();
    awaiting_ack_ = false;
    return sink(ParserEvent{Nack{}});
  }
  const bool acked = first == op::kAck;
  const std::size_t body_at = acked ? at + 1 : at;  // opcode or 8A
  if (acked && length == 1 + crc) {
    ++counters_.acks;
    expected_.reset();
    awaiting_ack_ = false;
    return sink(ParserEvent{Ack{}});
  }
  if (buffer_[body_at] == op::kInStreamResponse) {
    ++counters_.in_stream;
    const uint8_t sub = buffer_[body_at + 1];
    if (expected_ && expected_->in_stream() && expected_->in_stream_sub == sub) {
      expected_.reset();
      awaiting_ack_ = false;
    }
    const uint8_t* b = &buffer_[body_at + 2];
    if (sub == op::kStatusResponse) return sink(ParserEvent{InStreamStatus{b[0], acked}});
    if (sub == op::kBatteryResponse)
      return sink(ParserEvent{InStreamBattery{static_cast<uint16_t>(b[0] | (b[1] << 8)), b[2], acked}});
    return sink(ParserEvent{InStreamDirectory{{b + 1, b[0]}, acked}});
  }
  ++counters_.responses;
  const uint8_t opcode = buffer_[body_at];
  const std::span<const uint8_t> payload(&buffer_[body_at + 1], at + length - crc - (body_at + 1));
  expected_.reset();
  awaiting_ack_ = false;
  if (opcode == op::kInquiryResponse) on_inquiry(payload);
  sink(ParserEvent{Response{opcode, payload, acked}});
}

void StreamParser::on_inquiry(std::span<const uint8_t> payload) {
  if (!device_) return;
  auto inquiry = parse_inquiry(payload, device_->hardware, device_->chips, device_->timestamp_bytes());
  if (!inquiry) {
    ++counters_.layout_errors;
    has_layout_ = false;
    layout_error_ = inquiry.error();
    return;
  }
  set_layout(inquiry->layout, inquiry->period_ticks());
}

}  // namespace shimmercal::protocol
