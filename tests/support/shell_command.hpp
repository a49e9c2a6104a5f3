#pragma once
// Runs a shell command line and captures what it prints (the tests' one popen wrapper).
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace shimmercal::testing {

struct CommandOutput {
  int status = -1;  // the exit status, -1 when it did not exit normally or could not start
  std::string out;  // stdout (and stderr when the command line redirects it)
};

inline CommandOutput run_shell(const std::string& command_line) {
  CommandOutput o;
  FILE* p = ::popen(command_line.c_str(), "r");
  if (!p) return o;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) o.out.append(buf.data(), n);
  const int st = ::pclose(p);
  o.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return o;
}

}  // namespace shimmercal::testing
