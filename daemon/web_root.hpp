#pragma once
// Where the dashboard's files are when web_root is not configured.
#include <filesystem>
#include <string>

namespace shimmercal::daemon {

// `exe` is the running executable (/proc/self/exe). An installed shimmercald finds the
// dashboard relative to its own prefix (PREFIX/sbin -> PREFIX/share/shimmercal/web), so a
// package, /usr/local or any other --prefix works without a path compiled in. A binary
// inside the build tree serves the source tree's web/ instead (so a build-tree run shows the
// dashboard being worked on). `configured` (web_root) wins over both.
std::string choose_web_root(const std::string& configured, const std::filesystem::path& exe);

// /proc/self/exe resolved; empty when it cannot be read.
std::filesystem::path running_executable();

}  // namespace shimmercal::daemon
