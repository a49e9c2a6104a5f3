// shimmercal: the offline command line. Solves run recordings without a device and makes
// synthetic recordings from the emulator's model.
#include <cstdio>
#include <string_view>

#include "cli/commands.hpp"
#include "core/formats/recording.hpp"

namespace shimmercal::cli {

Args::Args(std::span<char* const> argv) {
  for (char* a : argv) items_.emplace_back(a);
}

std::optional<std::string> Args::take(std::string_view name) {
  const std::string flag = "--" + std::string(name);
  for (std::size_t i = 0; i < items_.size(); ++i) {
    if (items_[i] == flag) {
      if (i + 1 >= items_.size() || items_[i + 1].rfind("--", 0) == 0) {
        error_ = flag + " needs a value";
        items_.erase(items_.begin() + long(i));
        return std::nullopt;
      }
      std::string v = items_[i + 1];
      items_.erase(items_.begin() + long(i), items_.begin() + long(i) + 2);
      return v;
    }
    if (items_[i].rfind(flag + "=", 0) == 0) {
      std::string v = items_[i].substr(flag.size() + 1);
      items_.erase(items_.begin() + long(i));
      return v;
    }
  }
  return std::nullopt;
}

std::vector<std::string> Args::take_all(std::string_view name) {
  std::vector<std::string> out;
  while (auto v = take(name)) out.push_back(*v);
  return out;
}

bool Args::take_flag(std::string_view name) {
  const std::string flag = "--" + std::string(name);
  for (std::size_t i = 0; i < items_.size(); ++i)
    if (items_[i] == flag) {
      items_.erase(items_.begin() + long(i));
      return true;
    }
  return false;
}

std::vector<std::string> Args::rest() {
  for (const auto& a : items_)
    if (a.rfind("--", 0) == 0 && error_.empty()) error_ = "unknown option " + a;
  return items_;
}

void print_help(std::string_view topic) {
  if (topic != "solve" && topic != "simulate" && topic != "history") topic = {};
  if (topic.empty())
    std::puts("shimmercal: offline calibration of Shimmer IMUs from run recordings\n");
  if (topic.empty() || topic == "solve") {
    std::puts(R"(shimmercal solve RECORDING [--sensor S] [--method shimmer|best|both] [--json] [--with RECORDING]...

  Solves a run recording (.jsonl, docs/formats.md) offline and prints the parameters and
  their quality figures: a table for people, or JSON with --json.

  --sensor S    lnAccel, wrAccel (or accel), gyro or mag; default: the recording's sensor.
                The face steps of one accelerometer recording calibrate both accelerometers.
  --method M    shimmer (the application's method, default), best (best estimate), or both
  --json        print JSON: {"recording", "sensor", "device", "solutions": [...]}
  --with FILE   another recording of the same device (repeatable). An accelerometer run
                there gives the magnetometer its alignment (Shimmer3: wrAccel, Shimmer2r:
                lnAccel), and every run is offered to the best-estimate solvers.
)");
  }
  if (topic.empty() || topic == "simulate") {
    std::puts(R"(shimmercal simulate --sensor S --seed N [--hardware H] [--placement-deg X] [--tilt-deg X]
                    [--closure-deg X] [--tumble-s T] [--truth FILE] [--comment TEXT] > run.jsonl

  Plays the manual's procedure for sensor S on a simulated device and writes the recording
  to standard output: six faces (accelerometers), stationary and three turns (gyroscope),
  a 30 s free rotation (magnetometer). The same seed gives the same device and recording.

  --hardware H       shimmer3 (old IMU chips, default), shimmer3-new, shimmer2r
  --placement-deg X  tilt error of each face, RMS degrees (default 0)
  --tilt-deg X       turn axis off the case axis, RMS degrees (default 0)
  --closure-deg X    turn angle off 360 deg, RMS degrees (default 0)
  --tumble-s T       length of the magnetometer rotation in seconds (default 30)
  --truth FILE       also write the device's true parameters (test-only truth) as JSON
  --comment TEXT     stored in the recording header
)");
  }
  if (topic.empty() || topic == "history") {
    std::puts(R"(shimmercal history list [--device ID] [--sensor S] [--limit N] [--before ID] [--json] (--state-dir DIR | --file FILE)
shimmercal history show ID [--recording] (--state-dir DIR | --file FILE)
shimmercal history resolve ID [--method shimmer|best|both] (--state-dir DIR | --file FILE)

  Reads shimmercald's calibration history (DIR/history.sqlite) read-only; the daemon may be
  running. list: newest first, --before ID pages back. show: the entry as JSON (history.get),
  or with --recording only its run recording, for `shimmercal solve`. resolve: solves the
  stored run again and prints the solutions side by side with the stored one (JSON, as
  history.resolve).
)");
  }
  if (topic.empty()) {
    std::puts(R"(shimmercal --help | shimmercal help [solve|simulate|history] | shimmercal --version

Exit status: 0 when at least one method produced a solution (or the command succeeded),
1 when nothing was solved or an input could not be read, 2 on a usage error.)");
  }
}

}  // namespace shimmercal::cli

int main(int argc, char** argv) {
  using namespace shimmercal::cli;
  if (argc < 2) {
    print_help({});
    return kExitUsage;
  }
  const std::string_view command = argv[1];
  Args args(std::span<char* const>(argv + 2, std::size_t(argc - 2)));
  if (command == "--help" || command == "-h" || command == "help") {
    print_help(argc > 2 ? std::string_view(argv[2]) : std::string_view());
    return kExitOk;
  }
  if (args.take_flag("help")) {
    print_help(command);
    return kExitOk;
  }
  if (command == "--version" || command == "version") {
    // The same form as shimmercald --version, with the recording format it reads and writes.
    std::printf("shimmercal %s (recordings %.*s)\n", SHIMMERCAL_VERSION, int(shimmercal::formats::kRecordingFormat.size()),
                shimmercal::formats::kRecordingFormat.data());
    return kExitOk;
  }
  if (command == "solve") return run_solve(args);
  if (command == "simulate") return run_simulate(args);
  if (command == "history") return run_history(args);
  std::fprintf(stderr, "shimmercal: unknown command \"%s\" (solve, simulate, history, help, --version)\n", argv[1]);
  return kExitUsage;
}
