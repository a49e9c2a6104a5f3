#pragma once
// spdlog set-up: one sink for the process (stderr with colours and times, or the journal
// with priorities), shared by the named loggers of each area (server, rpc, daemon; devices
// add theirs with their id in the name).
#include <memory>
#include <string>
#include <string_view>

#include <spdlog/spdlog.h>

#include "core/util/error.hpp"

namespace shimmercal::daemon {

// `level`: trace..off; `target`: auto, stderr or journal.
Result<void> setup_logging(std::string_view level, std::string_view target);
// A logger named `name` on the process sink.
std::shared_ptr<spdlog::logger> make_logger(const std::string& name);

}  // namespace shimmercal::daemon
