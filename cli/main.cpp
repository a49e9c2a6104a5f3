// shimmercal: the offline command line. Solves run recordings without a device, makes
// synthetic recordings from the emulator's model, reads the daemon's history and parameter
// files, and talks to a running daemon for a connected device's parameter files.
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

std::string Args::take_subcommand() {
  if (items_.empty() || items_.front().rfind("--", 0) == 0) return {};
  std::string sub = items_.front();
  items_.erase(items_.begin());
  return sub;
}

std::vector<std::string> Args::rest() {
  for (const auto& a : items_)
    if (a.rfind("--", 0) == 0 && error_.empty()) error_ = "unknown option " + a;
  return items_;
}

void print_help(std::string_view topic) {
  if (topic != "solve" && topic != "simulate" && topic != "history" && topic != "params") topic = {};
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
    std::puts(R"(shimmercal history list [--device ID] [--sensor S] [--limit N] [--before ID] [--json] [--state-dir DIR | --db FILE]
shimmercal history show ID [--recording] [--state-dir DIR | --db FILE]
shimmercal history resolve ID [--method shimmer|best|both] [--state-dir DIR | --db FILE]

  Reads shimmercald's calibration history (DIR/history.sqlite, or the file FILE; --file FILE
  is the older spelling of --db) read-only; the daemon may be running. Without either, the
  state directory shimmercald takes from the environment ($STATE_DIRECTORY under systemd).
  list: newest first, --before ID pages back. show: the entry as JSON (history.get, with its
  drift against the previous calibration), or with --recording only its run recording, for
  `shimmercal solve`. resolve: solves the stored run again and prints the solutions side by
  side with the stored one (JSON, as history.resolve).
)");
  }
  if (topic.empty() || topic == "params") {
    std::puts(R"(shimmercal params defaults [--hardware H]... [--out DIR]
shimmercal params check FILE [--hardware H]
shimmercal params export --history ID [--state-dir DIR | --db FILE] [--out FILE]
shimmercal params export --device ID [--sensor S]... [--ranges current|all] [--source app|device] [--out FILE] [DAEMON]
shimmercal params import --device ID FILE [--sensor S]... [--override-hardware] [DAEMON]
shimmercal params get --device ID [--sensor S] [--source device|app|defaults] [DAEMON]

  Calibration parameter files (.ini, shimmercal-parameters/1, docs/formats.md).

  defaults  the datasheet defaults of every sensor and range (the manual's
            ShimmerX_default.ini): one hardware to standard output, or the files of the
            hardware named (all without --hardware) into DIR.
            H: shimmer2, shimmer2r, shimmer3 (old IMU chips), shimmer3-newimu
  check     reads and validates FILE and prints its sets and warnings; with --hardware,
            also whether it loads into that hardware. Exit 1 with the line, key and what is
            wrong when it is invalid.
  export    --history ID: a history entry's parameters, without a daemon (the history is
            opened read-only; DIR and FILE as for shimmercal history).
            --device ID: a connected device's parameters from a running shimmercald
            (params.exportIni): its sensors (or those named), at the current range or every
            range the application holds, from the application or the device (the daemon's
            default without --source).
  import    loads FILE into the application's parameters of a connected device
            (params.importIni); nothing is written to the device until params.writeToDevice.
            --override-hardware loads a file made for other hardware or chips.
  get       a device's parameters as JSON (params.get: {device, source, sensors: [...]};
            source device by default).

  DAEMON: --url http://HOST:PORT (default http://127.0.0.1:8750) and, when the daemon
  needs one, the token: --token-file FILE, or the environment variable SHIMMERCAL_TOKEN.
  Standard output without --out.
)");
  }
  if (topic.empty()) {
    std::puts(R"(shimmercal --help | shimmercal help [solve|simulate|history|params] | shimmercal --version

Exit status: 0 when at least one method produced a solution (or the command succeeded),
1 when nothing was solved, an input could not be read or is invalid, or the daemon refused
the call, 2 on a usage error.)");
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
  if (command == "params") return run_params(args);
  std::fprintf(stderr, "shimmercal: unknown command \"%s\" (solve, simulate, history, params, help, --version)\n",
               argv[1]);
  return kExitUsage;
}
