#pragma once
// sd_notify(3) for Type=notify units: READY=1, STATUS=, STOPPING=1, WATCHDOG=1. Every call
// is a no-op when NOTIFY_SOCKET is unset (not started by systemd).
#include <chrono>
#include <optional>
#include <string_view>

namespace shimmercal::daemon::systemd {

void ready(std::string_view status);
void status(std::string_view status);
void stopping(std::string_view status);
void watchdog();
// The watchdog period systemd expects (WatchdogSec=), if one is set for this process.
std::optional<std::chrono::microseconds> watchdog_interval();

}  // namespace shimmercal::daemon::systemd
