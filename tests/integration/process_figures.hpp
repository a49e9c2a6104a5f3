#pragma once
// What the kernel says about another process: its CPU time, resident memory and open
// descriptors, for the load and soak programs that watch a running shimmercald.
#include <sys/types.h>
#include <time.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace shimmercal::testing {

// The CPU time of a process in seconds: the kernel's precise run time of all its threads,
// living and exited (its CLOCK_PROCESS_CPUTIME_ID, read from outside).
inline double cpu_seconds(pid_t pid) {
  clockid_t clock{};
  timespec ts{};
  if (::clock_getcpuclockid(pid, &clock) != 0 || ::clock_gettime(clock, &ts) != 0) return 0;
  return double(ts.tv_sec) + double(ts.tv_nsec) / 1e9;
}

// VmRSS of /proc/PID/status in KiB; 0 when the process is gone.
inline long rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

// Entries of /proc/PID/fd; -1 when it cannot be read.
inline int open_fds(pid_t pid) {
  std::error_code ec;
  std::filesystem::directory_iterator it("/proc/" + std::to_string(pid) + "/fd", ec);
  if (ec) return -1;
  int n = 0;
  for (; it != std::filesystem::directory_iterator(); it.increment(ec)) {
    if (ec) return -1;
    ++n;
  }
  return n;
}

}  // namespace shimmercal::testing
