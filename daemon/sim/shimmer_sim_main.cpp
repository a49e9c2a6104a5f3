// shimmer-sim: N emulated Shimmers on pseudo-terminals and/or TCP ports (docs/emulator.md).
//
//   shimmer-sim --devices 2 --profile shimmer3-ls016 --pty --tcp-base-port 0 --seed 7
//
// Prints one JSON line per device (index, profile, MAC, pty path, TCP port) and then a ready
// line; control commands are read from stdin (and from --control-port), one per line.
#include <charconv>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <string>
#include <string_view>
#include <vector>

#include "core/formats/manual.hpp"
#include "daemon/sim/emulator_host.hpp"

namespace {

using shimmercal::Error;
using shimmercal::make_error;
using shimmercal::Result;

// The options, for --help and shimmer-sim(1) (--print-man-page).
const std::vector<shimmercal::formats::ManBlock>& options_table() {
  using shimmercal::formats::ManBlock;
  static const std::vector<ManBlock> table = {
      ManBlock::entry("--devices N", "number of emulated devices (default 1)"),
      ManBlock::entry("--profile NAME", "shimmer3-ls016 (default), shimmer3-bts07, shimmer3-ls1, shimmer2r-bts12; "
                                        "repeat to give devices different profiles (the last one repeats)"),
      ManBlock::entry("--new-imu", "Shimmer3 LogAndStream units with the newer IMU chips"),
      ManBlock::entry("--shimmer2r-mag CHIP", "HMC5883L (default) or HMC5843"),
      ManBlock::entry("--pty", "serve each device on a pseudo-terminal (default without --tcp-base-port)"),
      ManBlock::entry("--pty-dir DIR", "also keep a symlink DIR/shimmer-<i> to each device's pty"),
      ManBlock::entry("--tcp-base-port P", "serve device i on 127.0.0.1:P+i (0: any free port)"),
      ManBlock::entry("--control-port C", "accept control commands on 127.0.0.1:C (0: any free port)"),
      ManBlock::entry("--no-stdin", "do not read control commands from stdin"),
      ManBlock::entry("--seed S", "deterministic devices for a seed (default 1)"),
      ManBlock::entry("--fast", "stream as fast as the reader consumes instead of in real time"),
      ManBlock::entry("--tick-ms T", "real-time pacing period in ms (default 2)"),
      ManBlock::entry("--verbose", "log link events to stderr"),
      ManBlock::entry("--help", "print the options and exit"),
      ManBlock::entry("--print-man-page", "print the manual page shimmer-sim(1) and exit"),
  };
  return table;
}

std::string usage_text() {
  return "usage: shimmer-sim [options]\n" + shimmercal::formats::format_entries(options_table(), 2, 23);
}

std::string man_page_roff() {
  using shimmercal::formats::ManBlock;
  shimmercal::formats::ManPage page;
  page.name = "shimmer-sim";
  page.section = 1;
  page.summary = "emulated Shimmer IMUs on pseudo-terminals and TCP ports";
  page.source = std::string("shimmercal ") + SHIMMERCAL_VERSION;
  page.manual = "shimmercal manual";
  page.synopsis = {"shimmer-sim [options]"};
  shimmercal::formats::ManSection description{
      "DESCRIPTION",
      {ManBlock::paragraph("shimmer-sim runs N emulated Shimmers (the byte protocol, firmware memory and an IMU "
                           "error model with a known truth) on pseudo-terminals and/or TCP ports on 127.0.0.1, for "
                           "trying shimmercald(8) and its clients without hardware. It prints one JSON line per "
                           "device (index, profile, MAC, pty path, TCP port) and then a ready line; control "
                           "commands (move a device, inject faults) are read from standard input and from "
                           "--control-port, one per line (docs/emulator.md).")}};
  shimmercal::formats::ManSection options{"OPTIONS", options_table()};
  shimmercal::formats::ManSection example{
      "EXAMPLES", {ManBlock::example("shimmer-sim --devices 2 --profile shimmer3-ls016 --pty --tcp-base-port 0 --seed 7")}};
  shimmercal::formats::ManSection see{"SEE ALSO", {ManBlock::paragraph("shimmercald(8), shimmercal(1)")}};
  page.sections = {description, options, example, see};
  return shimmercal::formats::to_roff(page);
}

struct Args {
  int devices = 1;
  std::vector<std::string> profiles;
  shimmercal::sim::ProfileOptions profile_options;
  bool pty = false;
  std::string pty_dir;
  std::optional<uint16_t> tcp_base_port;
  std::optional<uint16_t> control_port;
  bool stdin_control = true;
  uint64_t seed = 1;
  bool fast = false;
  double tick_ms = 2.0;
  bool verbose = false;
  bool help = false;
  bool print_man_page = false;
};

template <class T>
Result<T> parse_number(std::string_view flag, std::string_view s) {
  T v{};
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size())
    return make_error("badOption", std::string(flag) + " needs a number, got '" + std::string(s) + "'");
  return v;
}

Result<Args> parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string_view flag = argv[i];
    auto value = [&]() -> Result<std::string_view> {
      if (i + 1 >= argc) return make_error("badOption", std::string(flag) + " needs a value");
      return std::string_view(argv[++i]);
    };
#define SIM_VALUE(var)              \
  auto var = value();               \
  if (!var) return var.error()
    if (flag == "--help" || flag == "-h") {
      a.help = true;
    } else if (flag == "--print-man-page") {
      a.print_man_page = true;
    } else if (flag == "--devices") {
      SIM_VALUE(v);
      auto n = parse_number<int>(flag, *v);
      if (!n) return n.error();
      if (*n < 1 || *n > 64) return make_error("badOption", "--devices takes 1..64");
      a.devices = *n;
    } else if (flag == "--profile") {
      SIM_VALUE(v);
      a.profiles.emplace_back(*v);
    } else if (flag == "--new-imu") {
      a.profile_options.new_imu = true;
    } else if (flag == "--shimmer2r-mag") {
      SIM_VALUE(v);
      const auto chip = shimmercal::sensors::parse_chip(*v);
      if (!chip) return make_error("badOption", "--shimmer2r-mag takes HMC5883L or HMC5843");
      a.profile_options.shimmer2r_mag = *chip;
    } else if (flag == "--pty") {
      a.pty = true;
    } else if (flag == "--pty-dir") {
      SIM_VALUE(v);
      a.pty_dir = std::string(*v);
      a.pty = true;
    } else if (flag == "--tcp-base-port") {
      SIM_VALUE(v);
      auto p = parse_number<uint16_t>(flag, *v);
      if (!p) return p.error();
      a.tcp_base_port = *p;
    } else if (flag == "--control-port") {
      SIM_VALUE(v);
      auto p = parse_number<uint16_t>(flag, *v);
      if (!p) return p.error();
      a.control_port = *p;
    } else if (flag == "--no-stdin") {
      a.stdin_control = false;
    } else if (flag == "--seed") {
      SIM_VALUE(v);
      auto s = parse_number<uint64_t>(flag, *v);
      if (!s) return s.error();
      a.seed = *s;
    } else if (flag == "--fast") {
      a.fast = true;
    } else if (flag == "--tick-ms") {
      SIM_VALUE(v);
      auto t = parse_number<double>(flag, *v);
      if (!t) return t.error();
      if (*t < 0.1 || *t > 100) return make_error("badOption", "--tick-ms takes 0.1..100");
      a.tick_ms = *t;
    } else if (flag == "--verbose") {
      a.verbose = true;
    } else {
      return make_error("badOption", "unknown option " + std::string(flag));
    }
#undef SIM_VALUE
  }
  if (!a.tcp_base_port) a.pty = true;
  if (a.profiles.empty()) a.profiles.emplace_back("shimmer3-ls016");
  return a;
}

int fail(const Error& e) {
  std::cerr << "shimmer-sim: " << e.message << "\n";
  if (!e.hint.empty()) std::cerr << "  " << e.hint << "\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  auto args = parse_args(argc, argv);
  if (!args) {
    std::cerr << usage_text();
    return fail(args.error());
  }
  if (args->help) {
    std::cout << usage_text();
    return 0;
  }
  if (args->print_man_page) {
    std::cout << man_page_roff();
    return 0;
  }
  auto log = spdlog::stderr_color_mt("shimmer-sim");
  spdlog::set_default_logger(log);
  spdlog::set_level(args->verbose ? spdlog::level::info : spdlog::level::warn);

  shimmercal::simhost::EmulatorOptions opt;
  for (int i = 0; i < args->devices; ++i) {
    const std::string& name = args->profiles[std::min<std::size_t>(std::size_t(i), args->profiles.size() - 1)];
    auto p = shimmercal::sim::make_profile(name, args->seed, args->profile_options, i);
    if (!p) return fail(p.error());
    opt.devices.push_back(std::move(*p));
  }
  opt.pty = args->pty;
  opt.pty_dir = args->pty_dir;
  opt.tcp_base_port = args->tcp_base_port;
  opt.control_port = args->control_port;
  opt.control_stdin = args->stdin_control;
  opt.fast = args->fast;
  opt.tick_s = args->tick_ms / 1000.0;

  using nlohmann::json;
  const auto on_ready = [&](const shimmercal::simhost::EmulatorHost& h) {
    for (const auto& e : h.endpoints()) {
      json j{{"device", e.index}, {"profile", e.profile}, {"firmware", e.firmware}, {"mac", e.mac},
             {"btName", e.bt_name}};
      j["pty"] = e.pty.empty() ? json(nullptr) : json(e.pty);
      j["ptyLink"] = e.pty_link.empty() ? json(nullptr) : json(e.pty_link);
      j["tcpPort"] = e.tcp_port ? json(*e.tcp_port) : json(nullptr);
      std::cout << j.dump() << '\n';
    }
    json ready{{"ready", true}, {"devices", args->devices}, {"seed", args->seed}, {"fast", args->fast}};
    ready["controlPort"] = h.control_port() ? json(*h.control_port()) : json(nullptr);
    std::cout << ready.dump() << '\n' << std::flush;
  };
  if (auto r = shimmercal::simhost::run_standalone(std::move(opt), on_ready); !r) return fail(r.error());
  return 0;
}
