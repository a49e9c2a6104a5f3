#pragma once
// A virtual Shimmer: the firmware's side of the Bluetooth serial protocol for one device,
// per firmware flavour (protocol.md; docs/emulator.md lists what each flavour does), on top
// of the motion and sensor error models. Pure: no I/O, no clocks. The host feeds it the
// bytes the host application wrote, advances its time, and takes the bytes it sends back.
//
//   device.link_connected();
//   device.receive(bytes_from_host);
//   device.advance(0.010);                 // 10 ms of device time
//   auto bytes = device.take_output();     // what goes back over the link
#include <cstdint>
#include <deque>
#include <optional>
#include <span>
#include <vector>

#include "core/protocol/crc.hpp"
#include "core/sim/channel_layout.hpp"
#include "core/sim/device_profile.hpp"
#include "core/sim/firmware_memory.hpp"
#include "core/sim/imu_model.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/random.hpp"

namespace shimmercal::sim {

// Faults that stay in force until changed, and one-shot faults that clear themselves.
struct FaultPlan {
  double lose_probability = 0.0;     // each device-to-host byte is dropped with this probability
  double corrupt_probability = 0.0;  // ... or has bits flipped
  std::optional<uint64_t> lose_at_byte;     // one-shot: drop the byte at this stream position
  std::optional<uint64_t> corrupt_at_byte;  // one-shot: flip bits of the byte at this position
  double ack_delay_s = 0.0;          // every command reply is held back this long
  bool omit_next_ack = false;        // the next command reply (ACK and payload) is never sent
  bool nack_next_command = false;    // the next command is answered 0xFE and not executed
  bool corrupt_next_calibration_write = false;  // the next calibration write stores altered bytes
};

class ShimmerDevice {
 public:
  explicit ShimmerDevice(DeviceProfile profile);

  // The Bluetooth link. While it is down the device receives and sends nothing. A drop does
  // what the firmware does on disconnect: stops streaming, clears pending output and partial
  // commands, turns CRC off and re-enables the in-stream ACK prefix; memory is kept.
  void link_connected();
  void link_dropped();
  bool link_up() const { return link_up_; }

  void receive(std::span<const uint8_t> from_host);
  // Moves device time (motion, sampling, delayed output) forward by dt_s >= 0.
  void advance(double dt_s);
  // Bytes released to the link now (after stalls, delays, loss and corruption).
  std::vector<uint8_t> take_output();
  std::size_t queued_output_bytes() const;
  // Stream position: bytes offered to the link so far (before loss).
  uint64_t output_position() const { return output_position_; }

  // Faults.
  FaultPlan& faults() { return faults_; }
  const FaultPlan& faults() const { return faults_; }
  void set_faults(const FaultPlan& plan) { faults_ = plan; }
  void stall(double seconds);          // send nothing for `seconds`, then everything held back
  // A device that stops answering (out of radio range, hung firmware) for `seconds` (0 ends
  // it): what arrives is ignored and what it produces is lost, nothing is held back. Unlike
  // a stall it outlasts link drops, so a host that reconnects meets the same silence.
  void mute(double seconds);
  bool muted() const { return time_s() < mute_until_s_; }
  void drop_link();                    // link_dropped() and ask the host to close the transport
  bool take_link_drop_request();       // true once after drop_link()
  Result<void> send_unsolicited_status();  // LogAndStream only

  // Environment: putting the device on / taking it off the dock (LogAndStream reports it with
  // an unsolicited status).
  void set_docked(bool docked);

  MotionModel& motion() { return motion_; }
  const MotionModel& motion() const { return motion_; }
  const ImuModel& model() const { return model_; }  // ground truth (tests and `truth` only)
  const DeviceProfile& profile() const { return profile_; }
  const FirmwareTraits& traits() const { return traits_; }

  double time_s() const;              // device time since construction
  double clock_ticks() const { return now_ticks_; }  // 32768 Hz clock since power-up
  bool sensing() const { return sensing_; }
  bool streaming() const { return sensing_ && bt_streaming_; }
  double sampling_rate_hz() const;    // 0 when the configured rate cannot sample
  std::vector<uint8_t> channels() const;  // channel IDs of a data packet now
  protocol::CrcMode crc_mode() const { return crc_mode_; }
  std::span<const uint8_t> config_memory() const { return config_; }  // infomem / Shimmer2r flash
  const fw::CalibrationDump& calibration_dump() const { return dump_; }

 private:
  struct Reply {
    enum class Kind : uint8_t { Ack, Nack, Silent } kind = Kind::Ack;
    std::vector<uint8_t> payload;  // response after the ACK (may be empty)
  };
  struct TxUnit {
    std::vector<uint8_t> bytes;
    double release_s = 0;
    bool reply = false;
  };

  // Command parsing (the firmware's byte-at-a-time argument collection).
  struct ArgSpec {
    uint8_t fixed = 0;
    int8_t length_at = -1;  // index of an argument that announces that many more bytes
  };
  std::optional<ArgSpec> arg_spec(uint8_t opcode) const;
  void on_command(uint8_t opcode, std::span<const uint8_t> args);
  Reply execute_shimmer3(uint8_t op, std::span<const uint8_t> a);
  Reply execute_shimmer2r(uint8_t op, std::span<const uint8_t> a);
  bool blocked_while_sensing(uint8_t op) const;
  void send_reply(const Reply& r);

  // Output.
  void queue(std::vector<uint8_t> unit, bool reply);
  void append_crc(std::vector<uint8_t>& unit) const;

  // Shimmer3 memory helpers.
  void init_shimmer3_memory();
  void init_shimmer2r_memory();
  void set_default_shimmer3_config();
  uint16_t rate_ticks() const;
  uint8_t cfg(int i) const;  // config setup byte i (0..3)
  void set_cfg(int i, uint8_t v);
  uint8_t status_byte() const;
  uint64_t rwc_ticks() const;
  uint64_t calib_timestamp() const;
  static uint16_t dump_id_of_slot(int slot);
  uint8_t dump_range_of_slot(int slot) const;
  void sync_slots_from_dump();
  void sync_dump_from_slots();
  std::array<uint8_t, 21> single_calibration(int slot) const;
  void write_single_calibration(int slot, std::span<const uint8_t> block);
  void reset_calibration();
  void sync_model_ranges();
  void maybe_corrupt_calibration(std::vector<uint8_t>& bytes);
  std::string infomem_string(uint16_t at) const;
  void set_infomem_string(uint16_t at, std::span<const uint8_t> text);

  // Sensing.
  void start_sensing();
  void stop_sensing();
  void config_changed();  // what each flavour does when a setting changes while sensing
  void take_sample(int64_t tick);
  void fill_sample(SampleValues& v, const std::vector<uint8_t>& ids);
  int64_t period_ticks() const;
  void run_bts_main_loop();

  DeviceProfile profile_;
  FirmwareTraits traits_;
  sensors::ChipSet chips_;
  ImuModel model_;
  MotionModel motion_;
  Rng noise_rng_;
  Rng fault_rng_;

  std::vector<uint8_t> config_;  // Shimmer3 infomem (512) or Shimmer2r flash (94)
  fw::CalibrationDump dump_;
  std::array<uint8_t, 16> dc_id_{};
  std::vector<uint8_t> dc_mem_;

  // Link and protocol state.
  bool link_up_ = false;
  bool drop_requested_ = false;
  protocol::CrcMode crc_mode_ = protocol::CrcMode::Off;
  bool unsolicited_ack_prefix_ = true;
  std::optional<uint8_t> pending_op_;
  std::vector<uint8_t> args_;
  std::size_t args_needed_ = 0;
  bool length_added_ = false;
  std::optional<uint8_t> pending_baud_;
  uint8_t selected_led_ = 0;
  bool red_led_ = false;
  int64_t rwc_diff_ = 0;
  bool rwc_set_ = false;

  // Sensing.
  bool sensing_ = false;
  bool bt_streaming_ = false;
  bool logging_ = false;
  int64_t stream_start_tick_ = 0;
  int64_t next_sample_tick_ = 0;
  double skip_until_tick_ = 0;
  bool bts_stop_pending_ = false;   // BtStream: stop at the next sample, ACK after its packet
  bool bts_start_pending_ = false;  // BtStream: (re)start once no stop is pending
  bool s2r_stop_pending_ = false;   // Shimmer2r: the next sample is dropped and sensing stops
  bool s2r_restart_pending_ = false;
  std::vector<uint8_t> s2r_buffer_;  // samples of a Shimmer2r packet with buffer size > 1
  int s2r_buffered_ = 0;
  std::vector<uint8_t> channels_;

  // Time.
  double created_ticks_ = 0;
  double now_ticks_ = 0;

  // Output.
  std::deque<TxUnit> tx_;
  double stall_until_s_ = -1;
  double mute_until_s_ = -1;
  double last_reply_release_s_ = 0;
  uint64_t output_position_ = 0;
  FaultPlan faults_;
};

}  // namespace shimmercal::sim
