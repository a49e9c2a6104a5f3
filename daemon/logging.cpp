#include "daemon/logging.hpp"

#include <fmt/format.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>

namespace shimmercal::daemon {
namespace {

// systemd sets JOURNAL_STREAM=device:inode when stderr goes to the journal; compare it with
// stderr itself, since the variable is inherited by children whose stderr may differ.
bool stderr_is_journal() {
  const char* env = std::getenv("JOURNAL_STREAM");
  if (!env) return false;
  unsigned long long dev = 0, ino = 0;
  if (std::sscanf(env, "%llu:%llu", &dev, &ino) != 2) return false;
  struct stat st {};
  if (fstat(2, &st) != 0) return false;
  return static_cast<unsigned long long>(st.st_dev) == dev && static_cast<unsigned long long>(st.st_ino) == ino;
}

}  // namespace

Result<void> setup_logging(std::string_view level, std::string_view target) {
  const auto lvl = spdlog::level::from_str(std::string(level));
  if (lvl == spdlog::level::off && level != "off") {
    return make_error("invalidConfig", fmt::format("unknown log level \"{}\"", level), "use trace, debug, info, warn or error");
  }
  const bool journal = target == "journal" || (target == "auto" && stderr_is_journal());
  std::shared_ptr<spdlog::logger> logger;
  if (journal) {
    // The journal records time and process; the message keeps the area name.
    auto sink = std::make_shared<spdlog::sinks::systemd_sink_mt>("shimmercald");
    sink->set_pattern("[%n] %v");
    logger = std::make_shared<spdlog::logger>("daemon", sink);
  } else {
    auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
    sink->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ [%n] %v");
    logger = std::make_shared<spdlog::logger>("daemon", sink);
  }
  logger->set_level(lvl);
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(logger);
  return {};
}

std::shared_ptr<spdlog::logger> make_logger(const std::string& name) { return spdlog::default_logger()->clone(name); }

}  // namespace shimmercal::daemon
