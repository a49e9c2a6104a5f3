// Writes the seed corpora of the fuzz targets (tests/fuzz/corpus/<target>/) from real inputs:
// the emulator's replies to the host's commands (stream_parser, inquiry, calib_dump), the
// sample recordings of tests/data cut short (recording), the parameter-file writer's files
// (parameter_ini) and the URI forms docs/architecture.md documents (device_uri). The jsonrpc
// seeds come from make_jsonrpc_corpus.cpp, which needs the daemon's libraries.
//   make_fuzz_corpus SOURCE_DIR OUT_DIR   (scripts/fuzz --make-corpus)
// The files are named after what they hold; libFuzzer reads a directory whatever the names.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/formats/parameter_ini.hpp"
#include "core/formats/recording.hpp"
#include "core/protocol/calib_dump.hpp"
#include "core/protocol/channels.hpp"
#include "core/protocol/commands.hpp"
#include "core/protocol/device_model.hpp"
#include "core/protocol/device_uri.hpp"
#include "core/sim/device_profile.hpp"
#include "core/sim/shimmer_device.hpp"
#include "tests/fuzz/emulated_devices.hpp"

namespace {

namespace fs = std::filesystem;
using namespace shimmercal;
using namespace shimmercal::protocol;
using Bytes = std::vector<uint8_t>;

fs::path out_root;
int written_files = 0;

void write_seed(const std::string& target, const std::string& name, const void* data, std::size_t size) {
  const fs::path dir = out_root / target;
  fs::create_directories(dir);
  std::ofstream out(dir / name, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), std::streamsize(size));
  if (!out) throw std::runtime_error("cannot write " + (dir / name).string());
  ++written_files;
}
void write_seed(const std::string& target, const std::string& name, const Bytes& b) {
  write_seed(target, name, b.data(), b.size());
}
void write_seed(const std::string& target, const std::string& name, const std::string& s) {
  write_seed(target, name, s.data(), s.size());
}

Bytes cat(Bytes a, const Bytes& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

using fuzz::EmulatedDevice;
using fuzz::emulated_devices;

// Sends one command and returns what the device answers at once.
Bytes exchange(sim::ShimmerDevice& dev, const Command& cmd) {
  dev.receive(cmd.bytes);
  return dev.take_output();
}

// Every calibratable sensor the device has, switched on, so its inquiry lists their channels.
void enable_sensors(sim::ShimmerDevice& dev, const EmulatedDevice& e, const CommandEncoder& enc) {
  std::vector<sensors::SensorKind> kinds;
  for (auto s : {sensors::SensorKind::LnAccel, sensors::SensorKind::WrAccel, sensors::SensorKind::Gyro,
                 sensors::SensorKind::Mag})
    if (e.description.chips.of(s)) kinds.push_back(s);
  if (auto bitmap = sensor_bitmap(e.profile.hardware, kinds))
    if (auto cmd = enc.set_sensors(*bitmap)) exchange(dev, *cmd);
}

Bytes stream_for(sim::ShimmerDevice& dev, double seconds) {
  Bytes out;
  for (int i = 0; i < int(seconds / 0.005); ++i) {
    dev.advance(0.005);
    out = cat(out, dev.take_output());
  }
  return out;
}

void stream_parser_seeds() {
  const auto devices = emulated_devices();
  for (std::size_t i = 0; i < devices.size(); ++i) {
    const auto& e = devices[i];
    const CommandEncoder enc(e.description);
    const uint8_t device_bits = uint8_t(i << 6);
    const uint8_t ts_bit = e.description.timestamp_bytes() == 3 ? 0x04 : 0x00;
    for (CrcMode crc : {CrcMode::Off, CrcMode::OneByte, CrcMode::TwoByte}) {
      sim::ShimmerDevice dev(e.profile);
      dev.link_connected();
      Bytes crc_ack;
      if (crc != CrcMode::Off) {
        auto cmd = enc.set_crc_mode(crc);
        if (!cmd) continue;  // firmware without CRC
        crc_ack = exchange(dev, *cmd);
      }
      enable_sensors(dev, e, enc);
      // The inquiry in flight, its reply, the start-streaming ACK and a tenth of a second of
      // data packets (the parser takes the layout from the inquiry).
      const Bytes inquiry = exchange(dev, enc.inquiry());
      const Bytes started = exchange(dev, enc.start_streaming());
      const Bytes packets = stream_for(dev, 0.1);
      const uint8_t selector = uint8_t(device_bits | ts_bit | (1 << 4) | uint8_t(crc));
      const std::string base = "emulator-" + e.label + "-crc" + std::to_string(int(crc));
      write_seed("stream_parser", base + "-inquiry-then-stream", cat(cat(Bytes{selector}, inquiry), cat(started, packets)));
      if (auto status = enc.get_status()) {
        const Bytes reply = exchange(dev, *status);
        write_seed("stream_parser", base + "-status-while-streaming",
                   cat(Bytes{uint8_t(device_bits | ts_bit | (2 << 4) | uint8_t(crc))}, cat(reply, stream_for(dev, 0.02))));
      }
      exchange(dev, enc.stop_streaming());
      stream_for(dev, 0.05);
      if (auto dump = enc.get_calib_dump(0, 128)) {
        write_seed("stream_parser", base + "-calib-dump-chunk",
                   cat(Bytes{uint8_t(device_bits | ts_bit | (3 << 4) | uint8_t(crc))}, exchange(dev, *dump)));
      }
      if (crc == CrcMode::Off)
        write_seed("stream_parser", base + "-set-crc-ack", cat(Bytes{uint8_t(device_bits | ts_bit)}, crc_ack));
    }
  }
}

void inquiry_seeds() {
  const auto devices = emulated_devices();
  for (std::size_t i = 0; i < devices.size(); ++i) {
    const auto& e = devices[i];
    const CommandEncoder enc(e.description);
    const uint8_t selector = uint8_t(i | (e.description.timestamp_bytes() == 3 ? 0x04 : 0x00));
    for (bool all_sensors : {false, true}) {
      sim::ShimmerDevice dev(e.profile);
      dev.link_connected();
      if (all_sensors) enable_sensors(dev, e, enc);
      const Bytes reply = exchange(dev, enc.inquiry());  // FF 02 payload (CRC off)
      if (reply.size() < 2 || reply[0] != 0xFF || reply[1] != 0x02) throw std::runtime_error("unexpected inquiry reply");
      write_seed("inquiry", "emulator-" + e.label + (all_sensors ? "-all-sensors" : "-default"),
                 cat(Bytes{selector}, Bytes(reply.begin() + 2, reply.end())));
    }
  }
}

// The dump as the daemon reads it from a LogAndStream device: 0x9A chunks, 0x99 replies.
void calib_dump_seeds() {
  for (const auto& e : emulated_devices()) {
    const CommandEncoder enc(e.description);
    if (!enc.get_calib_dump(0, 128)) continue;
    sim::ShimmerDevice dev(e.profile);
    dev.link_connected();
    CalibDumpReader reader;
    while (const auto chunk = reader.next()) {
      const Bytes reply = exchange(dev, *enc.get_calib_dump(chunk->offset, chunk->length));  // FF 99 payload
      if (reply.size() < 2 || !reader.accept(std::span(reply).subspan(2))) throw std::runtime_error("dump read failed");
    }
    write_seed("calib_dump", "emulator-" + e.label, reader.image());
    // The same dump after the host replaced one block (CalibDump::set), as a write does.
    auto dump = CalibDump::parse(reader.image()).value();
    if (!dump.entries.empty()) {
      const auto& first = dump.entries.front();
      if (const auto kind = dump_sensor_kind(first.sensor_id)) {
        const Bytes block = first.data;
        dump.set(*kind, first.range, block, 0x0000'0100'0000'0000ULL);
        write_seed("calib_dump", "emulator-" + e.label + "-block-rewritten", dump.encode());
      }
    }
  }
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The sample recordings with every sensor series cut to its first samples (seeds of a few
// kilobytes: libFuzzer mutates small inputs far faster).
void recording_seeds(const fs::path& source_dir) {
  for (const char* name : {"sample-lnaccel", "sample-wraccel", "sample-gyro", "sample-mag"}) {
    auto run = formats::read_recording(read_text(source_dir / "tests" / "data" / (std::string(name) + ".jsonl")));
    if (!run) throw std::runtime_error(std::string(name) + ": " + run.error().message);
    for (auto& step : run->steps)
      for (auto& series : step.series) {
        const std::size_t keep = std::min<std::size_t>(series.size(), 24);
        series.t_s.resize(keep);
        series.raw.resize(keep);
      }
    formats::RecordingOptions options;
    options.samples_per_line = 8;
    write_seed("recording", std::string(name) + "-cut", formats::write_recording(*run, options));
  }
}

void parameter_ini_seeds() {
  for (const auto& d : formats::default_parameter_files())
    write_seed("parameter_ini", d.file_name, formats::write_parameter_file(d.file));
  // A solved file: provenance, quality figures and a magnetometer in local field units, as
  // params.exportIni writes one after a calibration; then read-modify-written over a base a
  // person edited (a comment and a key of their own kept).
  auto files = formats::default_parameter_files();
  auto file = files.back().file;
  file.device.name = "lab-stand-2";
  file.device.address = "00:06:66:42:24:18";
  file.device.uri = "bt://00:06:66:42:24:18";
  file.device.firmware = "LogAndStream 0.16.0";
  for (auto& set : file.sets) {
    set.provenance.method = "best";
    set.provenance.solved_at = "2024-05-02T09:30:00Z";
    set.provenance.history_id = 42;
    set.provenance.quality = {{"norm_error_rms_pct", 0.31, "%", ""}, {"fit_points", 6, "", ""}};
    if (set.sensor == sensors::SensorKind::Mag) set.output_unit = "local";
    set.parameters.offset.x() += 12.5;
  }
  const std::string solved = formats::write_parameter_file(file);
  write_seed("parameter_ini", "solved-best", solved);
  const std::string edited = "# stand 2, recalibrated after the drop test\n" + solved + "checked_by = lab\n";
  if (auto updated = formats::update_parameter_file(edited, files.back().file))
    write_seed("parameter_ini", "solved-then-updated", *updated);
}

void device_uri_seeds() {
  // The forms docs/architecture.md ("Device links") and core/protocol/device_uri.hpp name.
  const char* forms[] = {"/dev/rfcomm0",          "/dev/ttyUSB0",          "/dev/pts/3",
                         "serial:///dev/ttyS0",   "tty:///dev/pts/3",      "tcp://127.0.0.1:5000",
                         "tcp://[::1]:5000",      "tcp://lab-pc.local:5000", "bt://00:06:66:42:24:18",
                         "bt://00:06:66:42:24:18/3", "bt://00-06-66-42-24-18", "bt://e8:eb:1b:71:3e:36/1"};
  int n = 0;
  for (const char* f : forms) {
    auto uri = parse_device_uri(f);
    if (!uri) throw std::runtime_error(std::string("documented URI refused: ") + f);
    write_seed("device_uri", "form-" + std::to_string(++n), std::string(f));
    if (to_string(*uri) != f) write_seed("device_uri", "form-" + std::to_string(n) + "-canonical", to_string(*uri));
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: make_fuzz_corpus SOURCE_DIR OUT_DIR\n");
    return 2;
  }
  out_root = argv[2];
  try {
    stream_parser_seeds();
    inquiry_seeds();
    calib_dump_seeds();
    recording_seeds(argv[1]);
    parameter_ini_seeds();
    device_uri_seeds();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_fuzz_corpus: %s\n", e.what());
    return 1;
  }
  std::printf("make_fuzz_corpus: %d seed files under %s\n", written_files, out_root.c_str());
  return 0;
}
