#include "daemon/systemd_notify.hpp"

#include <systemd/sd-daemon.h>

#include <string>

namespace shimmercal::daemon::systemd {
namespace {

void send(const std::string& state) { sd_notify(0, state.c_str()); }

// STATUS is one line; a newline would start another assignment.
std::string one_line(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c == '\n') c = ' ';
  }
  return out;
}

}  // namespace

void ready(std::string_view s) { send("READY=1\nSTATUS=" + one_line(s)); }
void status(std::string_view s) { send("STATUS=" + one_line(s)); }
void stopping(std::string_view s) { send("STOPPING=1\nSTATUS=" + one_line(s)); }
void watchdog() { send("WATCHDOG=1"); }

std::optional<std::chrono::microseconds> watchdog_interval() {
  uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) <= 0 || usec == 0) return std::nullopt;
  return std::chrono::microseconds(usec);
}

}  // namespace shimmercal::daemon::systemd
