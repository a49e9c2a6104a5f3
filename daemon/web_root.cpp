#include "daemon/web_root.hpp"

#include <system_error>

#ifndef SHIMMERCAL_WEB_ROOT_FROM_EXE
#define SHIMMERCAL_WEB_ROOT_FROM_EXE "../share/shimmercal/web"
#endif

namespace shimmercal::daemon {

namespace fs = std::filesystem;

#if defined(SHIMMERCAL_BUILD_DIR) && defined(SHIMMERCAL_SOURCE_WEB_ROOT)
namespace {

// True when `path` lies inside `dir` (both absolute and normalised).
bool is_inside(const fs::path& path, const fs::path& dir) {
  if (dir.empty()) return false;
  const auto rel = path.lexically_relative(dir);
  return !rel.empty() && *rel.begin() != "..";
}

}  // namespace
#endif

std::string choose_web_root(const std::string& configured, const fs::path& exe) {
  if (!configured.empty()) return configured;
#if defined(SHIMMERCAL_BUILD_DIR) && defined(SHIMMERCAL_SOURCE_WEB_ROOT)
  if (is_inside(exe.lexically_normal(), fs::path(SHIMMERCAL_BUILD_DIR).lexically_normal())) {
    return SHIMMERCAL_SOURCE_WEB_ROOT;
  }
#endif
  if (exe.empty()) return {};
  return (exe.parent_path() / SHIMMERCAL_WEB_ROOT_FROM_EXE).lexically_normal().string();
}

fs::path running_executable() {
  std::error_code ec;
  auto p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : p;
}

}  // namespace shimmercal::daemon
