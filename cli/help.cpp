// shimmercal's help: one table of topics that --help prints as text and
// `shimmercal --print-man-page` prints as shimmercal(1).
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "cli/commands.hpp"
#include "core/formats/manual.hpp"

namespace shimmercal::cli {
namespace {

using formats::ManBlock;

struct HelpTopic {
  std::string name;                 // the subcommand: solve, simulate, history, params, lab
  std::vector<std::string> usage;   // synopsis lines
  std::vector<std::string> about;   // paragraphs before the entries
  std::vector<ManBlock> entries;    // options or subcommands
  std::vector<std::string> notes;   // paragraphs after the entries
};

const char* const kSummary = "offline calibration of Shimmer IMUs from run recordings";

const std::vector<HelpTopic>& topics() {
  static const std::vector<HelpTopic> table = {
      {"solve",
       {"shimmercal solve RECORDING [--sensor S] [--method shimmer|best|both] [--json] [--with RECORDING]..."},
       {"Solves a run recording (.jsonl, docs/formats.md) offline and prints the parameters and their quality "
        "figures: a table for people, or JSON with --json."},
       {ManBlock::entry("--sensor S", "lnAccel, wrAccel (or accel), gyro or mag; default: the recording's sensor. "
                                      "The face steps of one accelerometer recording calibrate both "
                                      "accelerometers."),
        ManBlock::entry("--method M", "shimmer (the application's method, default), best (best estimate), or both"),
        ManBlock::entry("--json", "print JSON: {\"recording\", \"sensor\", \"device\", \"solutions\": [...]}"),
        ManBlock::entry("--with FILE", "another recording of the same device (repeatable). An accelerometer run "
                                       "there gives the magnetometer its alignment (Shimmer3: wrAccel, Shimmer2r: "
                                       "lnAccel), and every run is offered to the best-estimate solvers.")},
       {}},
      {"simulate",
       {"shimmercal simulate --sensor S --seed N [--hardware H] [--placement-deg X] [--tilt-deg X] "
        "[--closure-deg X] [--tumble-s T] [--truth FILE] [--comment TEXT] > run.jsonl"},
       {"Plays the manual's procedure for sensor S on a simulated device and writes the recording to standard "
        "output: six faces (accelerometers), stationary and three turns (gyroscope), a 30 s free rotation "
        "(magnetometer). The same seed gives the same device and recording."},
       {ManBlock::entry("--hardware H", "shimmer3 (old IMU chips, default), shimmer3-new, shimmer2r"),
        ManBlock::entry("--placement-deg X", "tilt error of each face, RMS degrees (default 0)"),
        ManBlock::entry("--tilt-deg X", "turn axis off the case axis, RMS degrees (default 0)"),
        ManBlock::entry("--closure-deg X", "turn angle off 360 deg, RMS degrees (default 0)"),
        ManBlock::entry("--tumble-s T", "length of the magnetometer rotation in seconds (default 30)"),
        ManBlock::entry("--truth FILE", "also write the device's true parameters (test-only truth) as JSON"),
        ManBlock::entry("--comment TEXT", "stored in the recording header")},
       {}},
      {"history",
       {"shimmercal history list [--device ID] [--sensor S] [--limit N] [--before ID] [--json] "
        "[--state-dir DIR | --db FILE]",
        "shimmercal history show ID [--recording] [--state-dir DIR | --db FILE]",
        "shimmercal history resolve ID [--method shimmer|best|both] [--state-dir DIR | --db FILE]"},
       {"Reads shimmercald's calibration history (DIR/history.sqlite, or the file FILE; --file FILE is the older "
        "spelling of --db) read-only; the daemon may be running. Without either, the state directory shimmercald "
        "takes from the environment ($STATE_DIRECTORY under systemd)."},
       {ManBlock::entry("list", "newest first; --before ID pages back"),
        ManBlock::entry("show", "the entry as JSON (history.get, with its drift against the previous "
                                "calibration), or with --recording only its run recording, for shimmercal solve"),
        ManBlock::entry("resolve", "solves the stored run again and prints the solutions side by side with the "
                                   "stored one (JSON, as history.resolve)")},
       {}},
      {"params",
       {"shimmercal params defaults [--hardware H]... [--out DIR]",
        "shimmercal params check FILE [--hardware H]",
        "shimmercal params export --history ID [--state-dir DIR | --db FILE] [--out FILE]",
        "shimmercal params export --device ID [--sensor S]... [--ranges current|all] [--source app|device] "
        "[--out FILE] [DAEMON]",
        "shimmercal params import --device ID FILE [--sensor S]... [--override-hardware] [DAEMON]",
        "shimmercal params get --device ID [--sensor S] [--source device|app|defaults] [DAEMON]"},
       {"Calibration parameter files (.ini, shimmercal-parameters/1, docs/formats.md)."},
       {ManBlock::entry("defaults", "the datasheet defaults of every sensor and range (the manual's "
                                    "ShimmerX_default.ini): one hardware to standard output, or the files of the "
                                    "hardware named (all without --hardware) into DIR. H: shimmer2, shimmer2r, "
                                    "shimmer3 (old IMU chips), shimmer3-newimu"),
        ManBlock::entry("check", "reads and validates FILE and prints its sets and warnings; with --hardware, also "
                                 "whether it loads into that hardware. Exit 1 with the line, key and what is wrong "
                                 "when it is invalid."),
        ManBlock::entry("export", "--history ID: a history entry's parameters, without a daemon (the history is "
                                  "opened read-only; DIR and FILE as for shimmercal history). --device ID: a "
                                  "connected device's parameters from a running shimmercald (params.exportIni): "
                                  "its sensors (or those named), at the current range or every range the "
                                  "application holds, from the application or the device (the daemon's default "
                                  "without --source)."),
        ManBlock::entry("import", "loads FILE into the application's parameters of a connected device "
                                  "(params.importIni); nothing is written to the device until "
                                  "params.writeToDevice. --override-hardware loads a file made for other hardware "
                                  "or chips."),
        ManBlock::entry("get", "a device's parameters as JSON (params.get: {device, source, sensors: [...]}; "
                               "source device by default).")},
       {"DAEMON: --url http://HOST:PORT, or unix:PATH for the daemon's Unix socket (default $SHIMMERCAL_URL, else "
        "http://127.0.0.1:8750) and, when the daemon needs one (never over the Unix socket), the token: "
        "--token-file FILE, or the environment variable SHIMMERCAL_TOKEN. Standard output without --out."}},
      {"lab",
       {"shimmercal lab [list] --mqtt mqtt://HOST:PORT [BROKER] [--json] [--wait-ms N]",
        "shimmercal lab call HOST METHOD [PARAMS-JSON] --mqtt mqtt://HOST:PORT [BROKER] [--token-file FILE] "
        "[--timeout-ms N]"},
       {"Every shimmercald of a lab through its MQTT broker (docs/lab.md)."},
       {ManBlock::entry("list", "every host and device the broker knows from the retained topics: each host online "
                                "or OFFLINE (its last will), each device with its state (unreachable when its host "
                                "is offline), hardware, firmware, battery, lease holder and calibration progress; "
                                "--json prints {\"hosts\": [...]}. Waits --wait-ms (default 500) for the retained "
                                "messages."),
        ManBlock::entry("call", "one JSON-RPC call to HOST through the broker (MQTT 5 request/response); prints the "
                                "result, or the error with its hint (exit 1). The token: --token-file FILE or "
                                "SHIMMERCAL_TOKEN; a host answers only with its token, and not at all without one "
                                "configured. --timeout-ms (default 60000).")},
       {"BROKER: --mqtt URL (or the environment variable SHIMMERCAL_MQTT; mqtts:// with --ca-file FILE), "
        "--credentials-file FILE (username line, password line), --prefix P (default shimmercal)."}},
  };
  return table;
}

const std::vector<std::string> kGeneralUsage = {
    "shimmercal --help | shimmercal help [solve|simulate|history|params|lab] | shimmercal --version",
    "shimmercal --print-man-page"};
const char* const kExitStatus =
    "Exit status: 0 when at least one method produced a solution (or the command succeeded), 1 when nothing was "
    "solved, an input could not be read or is invalid, or the daemon refused the call, 2 on a usage error.";

void print_topic(const HelpTopic& t) {
  std::string out;
  for (const auto& u : t.usage) out += u + '\n';
  out += '\n';
  for (const auto& p : t.about) out += formats::fill_text(p, 2) + '\n';
  if (!t.entries.empty()) out += formats::format_entries(t.entries, 2, 20) + '\n';
  for (const auto& p : t.notes) out += formats::fill_text(p, 2) + '\n';
  std::fputs(out.c_str(), stdout);
}

}  // namespace

void print_help(std::string_view topic) {
  bool known = false;
  for (const auto& t : topics()) known = known || t.name == topic;
  if (!known) topic = {};
  if (topic.empty()) std::printf("shimmercal: %s\n\n", kSummary);
  for (const auto& t : topics()) {
    if (topic.empty() || t.name == topic) print_topic(t);
  }
  if (topic.empty()) {
    std::string out;
    for (const auto& u : kGeneralUsage) out += u + '\n';
    out += '\n' + formats::fill_text(kExitStatus, 0);
    std::fputs(out.c_str(), stdout);
  }
}

std::string man_page_roff() {
  formats::ManPage page;
  page.name = "shimmercal";
  page.section = 1;
  page.summary = kSummary;
  page.source = std::string("shimmercal ") + SHIMMERCAL_VERSION;
  page.manual = "shimmercal manual";
  for (const auto& t : topics()) page.synopsis.insert(page.synopsis.end(), t.usage.begin(), t.usage.end());
  page.synopsis.insert(page.synopsis.end(), kGeneralUsage.begin(), kGeneralUsage.end());
  page.sections.push_back(
      {"DESCRIPTION",
       {ManBlock::paragraph("shimmercal solves Shimmer calibration run recordings without a device, makes "
                            "synthetic recordings from the emulator's model, reads the calibration history of "
                            "shimmercald(8), works on parameter files, and exports and imports a connected "
                            "device's parameters through a running shimmercald."),
        ManBlock::paragraph("Options take their value as --name value or --name=value; shimmercal help COMMAND "
                            "(or COMMAND --help) prints one command's part of this page.")}});
  for (const auto& t : topics()) {
    formats::ManSection s{"COMMAND: " + t.name, {}};
    for (const auto& p : t.about) s.blocks.push_back(ManBlock::paragraph(p));
    s.blocks.insert(s.blocks.end(), t.entries.begin(), t.entries.end());
    for (const auto& p : t.notes) s.blocks.push_back(ManBlock::paragraph(p));
    page.sections.push_back(std::move(s));
  }
  page.sections.push_back({"EXIT STATUS",
                           {ManBlock::entry("0", "at least one method produced a solution, or the command succeeded"),
                            ManBlock::entry("1", "nothing was solved, an input could not be read or is invalid, or "
                                                 "the daemon refused the call (its message and hint are printed)"),
                            ManBlock::entry("2", "a usage error")}});
  page.sections.push_back(
      {"ENVIRONMENT",
       {ManBlock::entry("STATE_DIRECTORY", "where history and params export --history look for history.sqlite "
                                           "when neither --state-dir nor --db is given"),
        ManBlock::entry("SHIMMERCAL_TOKEN", "the daemon's access token, when --token-file is not given"),
        ManBlock::entry("SHIMMERCAL_MQTT", "the lab's MQTT broker for shimmercal lab, when --mqtt is not given")}});
  page.sections.push_back(
      {"EXAMPLES",
       {ManBlock::example("shimmercal simulate --sensor gyro --seed 7 > gyro.jsonl\n"
                          "shimmercal solve gyro.jsonl --method both\n"
                          "shimmercal history list --state-dir /var/lib/shimmercal\n"
                          "shimmercal params export --device sim-1 --token-file /run/shimmercal/token > dev.ini")}});
  page.sections.push_back(
      {"SEE ALSO",
       {ManBlock::paragraph("shimmercald(8), and in /usr/share/doc/shimmercal: calibrating.md, formats.md, "
                            "operations.md.")}});
  return formats::to_roff(page);
}

}  // namespace shimmercal::cli
