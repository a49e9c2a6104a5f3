// shimmercald: the shimmercal calibration daemon.
#include <fmt/format.h>
#include <malloc.h>

#include <string>
#include <vector>

#include "api/jsonrpc.hpp"
#include "api/openrpc.hpp"
#include "daemon/app.hpp"
#include "daemon/config.hpp"
#include "daemon/logging.hpp"
#include "daemon/manual.hpp"

#ifndef SHIMMERCAL_VERSION
#define SHIMMERCAL_VERSION "0.0.0"
#endif

int main(int argc, char** argv) {
  using namespace shimmercal;
  const std::vector<std::string> args(argv + 1, argv + argc);
  auto cl = daemon::parse_command_line(args);
  if (!cl) {
    fmt::print(stderr, "shimmercald: {}\n", cl.error().message);
    if (!cl.error().hint.empty()) fmt::print(stderr, "  {}\n", cl.error().hint);
    return 2;
  }
  switch (cl->action) {
    case daemon::Action::Help: fmt::print("{}", daemon::usage_text()); return 0;
    case daemon::Action::Version: fmt::print("shimmercald {} (API {})\n", SHIMMERCAL_VERSION, api::kApiVersion); return 0;
    case daemon::Action::PrintConfigDoc: fmt::print("{}", daemon::config_reference_markdown()); return 0;
    case daemon::Action::PrintManPage: fmt::print("{}", daemon::man_page_roff(SHIMMERCAL_VERSION)); return 0;
    case daemon::Action::PrintOpenRpc:
    case daemon::Action::PrintApiDoc: {
      // The same table the daemon serves: built by the daemon's own constructor.
      daemon::Daemon d(cl->config);
      if (cl->action == daemon::Action::PrintOpenRpc) fmt::print("{}\n", api::openrpc_document(d.methods()).dump(2));
      else fmt::print("{}", api::api_markdown(d.methods()));
      return 0;
    }
    case daemon::Action::Run: break;
  }
#ifdef __GLIBC__
  // Large buffers (a run's recording text, the solvers' matrices: megabytes, a few per solve)
  // are mapped and given back to the system when freed. Left to itself glibc raises its mmap
  // threshold to the largest such buffer freed, after which they come from the heap and its
  // high-water mark stays: over 10 minutes of calibrations the soak measured the RSS climbing
  // from 33 to 40 MiB that way, and flat at 25.5 MiB with the threshold fixed
  // (docs/reliability.md, "Soak").
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);
#endif
  if (auto r = daemon::setup_logging(cl->config.log_level, cl->config.log_target); !r) {
    fmt::print(stderr, "shimmercald: {}\n", r.error().message);
    return 2;
  }
  if (!cl->config_file.empty()) spdlog::info("configuration from {}", cl->config_file);
  daemon::Daemon d(cl->config);
  return d.run();
}
