#include "daemon/manual.hpp"

#include <fmt/format.h>

#include "core/formats/manual.hpp"
#include "daemon/config.hpp"

namespace shimmercal::daemon {

std::string man_page_roff(const std::string& version) {
  using formats::ManBlock;
  formats::ManPage page;
  page.name = "shimmercald";
  page.section = 8;
  page.summary = "calibration daemon for Shimmer IMUs, with a JSON-RPC API and a dashboard";
  page.source = "shimmercal " + version;
  page.manual = "shimmercal manual";
  page.synopsis = {"shimmercald [--config FILE] [--KEY VALUE ...]",
                   "shimmercald --print-openrpc | --print-api-doc | --print-config-doc | --print-man-page",
                   "shimmercald --version | --help"};

  page.sections.push_back(
      {"DESCRIPTION",
       {ManBlock::paragraph(
            "shimmercald owns the serial and Bluetooth (RFCOMM) links to the Shimmer wearable IMUs of a lab, runs "
            "the guided calibration procedures of the Shimmer manual for each device and sensor (accelerometers, "
            "gyroscope, magnetometer), keeps every solved run in a SQLite history, and serves a JSON-RPC 2.0 API "
            "over HTTP (POST /rpc) and WebSocket (GET /ws) together with the browser dashboard (GET /)."),
        ManBlock::paragraph(
            "Without any configuration it listens on 127.0.0.1:8750 and [::1]:8750 and needs no token. Listening "
            "on any other address requires a token (token_file). Under systemd (shimmercald.service) it runs as a "
            "dynamic user in group shimmercal, keeps its state in /var/lib/shimmercal and reads "
            "/etc/shimmercal/shimmercald.conf.")}});

  page.sections.push_back(
      {"OPTIONS",
       {ManBlock::entry("--config FILE",
                        "Read key = value lines from FILE first (# starts a comment, lists are comma separated, a "
                        "key may appear once). Every other flag overrides the file."),
        ManBlock::entry("--help", "Print the flags and exit."),
        ManBlock::entry("--version", "Print the version of the daemon and of its API and exit."),
        ManBlock::entry("--print-openrpc", "Print the OpenRPC document of the API (also served as /openrpc.json)."),
        ManBlock::entry("--print-api-doc", "Print the API reference in Markdown (docs/api.md)."),
        ManBlock::entry("--print-config-doc", "Print the configuration reference in Markdown (docs/configuration.md)."),
        ManBlock::entry("--print-man-page", "Print this manual page (roff).")}});

  formats::ManSection keys{"CONFIGURATION KEYS",
                           {ManBlock::paragraph("Each key is a line of the configuration file and a flag: the key "
                                                "with _ written as -. Flags override the file.")}};
  for (const auto& k : config_key_docs()) {
    std::string text = k.help;
    if (!text.empty() && text.back() != '.') text += '.';
    text += fmt::format(" Key: {}.", k.name);
    if (!k.default_value.empty()) text += fmt::format(" Default: {}.", k.default_value);
    keys.blocks.push_back(ManBlock::entry(k.value_hint.empty() ? k.flag : k.flag + " " + k.value_hint, text));
  }
  page.sections.push_back(std::move(keys));

  page.sections.push_back(
      {"ENDPOINTS",
       {ManBlock::entry("GET /", "The dashboard (static files of the web root)."),
        ManBlock::entry("POST /rpc", "JSON-RPC 2.0 requests and batches. Scripts send Authorization: Bearer TOKEN "
                                     "when a token is required."),
        ManBlock::entry("GET /ws", "JSON-RPC 2.0 over WebSocket, with notifications (events, live data). Clients "
                                   "authenticate with auth.login or the token as a subprotocol."),
        ManBlock::entry("GET /openrpc.json", "The OpenRPC document of every method."),
        ManBlock::entry("GET /healthz", "{\"status\":\"ok\"}, or 503 while draining."),
        ManBlock::entry("GET /metrics", "Prometheus text format.")}});

  page.sections.push_back(
      {"SIGNALS",
       {ManBlock::entry("SIGTERM, SIGINT",
                        "Drain: new connections are answered 503 with Retry-After, requests in flight finish, "
                        "WebSockets are closed with 1001, then the process exits 0. After drain_timeout_ms the "
                        "remaining connections are cut. A second signal exits at once (128 + signal).")}});

  page.sections.push_back(
      {"ENVIRONMENT",
       {ManBlock::entry("STATE_DIRECTORY",
                        "Set by systemd for StateDirectory=; the state directory when state_dir is not set (the "
                        "first of several, colon-separated)."),
        ManBlock::entry("NOTIFY_SOCKET",
                        "Set by systemd for Type=notify: READY=1 once serving, STOPPING=1 when draining."),
        ManBlock::entry("WATCHDOG_USEC", "Set by systemd for WatchdogSec=: WATCHDOG=1 every half period from the "
                                         "event loop."),
        ManBlock::entry("JOURNAL_STREAM", "Set by systemd when standard error goes to the journal; log_target auto "
                                          "then writes to the journal with priorities.")}});

  page.sections.push_back(
      {"FILES",
       {ManBlock::entry("/etc/shimmercal/shimmercald.conf", "The configuration the systemd unit passes with --config."),
        ManBlock::entry("/var/lib/shimmercal/history.sqlite",
                        "The calibration history (SQLite, WAL). Back it up with sqlite3 .backup, not cp."),
        ManBlock::entry("/var/lib/shimmercal/devices.json", "The registered devices (devices.add)."),
        ManBlock::entry("/var/lib/shimmercal/parameters/", "Parameter files of params.exportIni and params.importIni."),
        ManBlock::entry("/run/shimmercal/", "The runtime directory (mode 0750, group shimmercal)."),
        ManBlock::entry("DATADIR/shimmercal/web/",
                        "The dashboard, found relative to the executable (../share/shimmercal/web); web_root "
                        "overrides it.")}});

  page.sections.push_back(
      {"EXIT STATUS",
       {ManBlock::entry("0", "Drained after SIGTERM or SIGINT, or a --print or --help action succeeded."),
        ManBlock::entry("1", "Start-up failed (an address could not be bound, the state directory or history is "
                             "unusable); the log says why."),
        ManBlock::entry("2", "A usage error: an unknown flag or key, or an invalid value, named with its file "
                             "and line."),
        ManBlock::entry("128+N", "A second signal N arrived while draining.")}});

  page.sections.push_back(
      {"EXAMPLES",
       {ManBlock::paragraph("Three emulated Shimmers, state in a scratch directory:"),
        ManBlock::example("shimmercald --listen 127.0.0.1:8750 --state-dir \"$(mktemp -d)\" --simulate 3"),
        ManBlock::paragraph("The service and its log:"),
        ManBlock::example("systemctl start shimmercald\njournalctl -u shimmercald -f")}});

  page.sections.push_back(
      {"SEE ALSO",
       {ManBlock::paragraph("shimmercal(1), systemd.exec(5), journalctl(1), and in /usr/share/doc/shimmercal: "
                            "operations.md, configuration.md, api.md, calibrating.md.")}});
  return formats::to_roff(page);
}

}  // namespace shimmercal::daemon
