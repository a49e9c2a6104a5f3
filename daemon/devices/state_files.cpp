#include "daemon/devices/state_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fmt/format.h>

namespace shimmercal::devices {

namespace {

Result<void> write_all(int fd, const std::string& text, const char* error_code) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return make_error(error_code, std::string("write: ") + std::strerror(errno));
    }
    done += std::size_t(n);
  }
  return {};
}

}  // namespace

Result<void> write_file_atomically(const std::string& path, const std::string& text, const char* error_code,
                                   std::optional<unsigned> mode) {
  const std::string tmp = path + ".tmp";
  // O_NOFOLLOW: a symbolic link planted at the temporary name is never written through.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW,
                        static_cast<mode_t>(mode.value_or(0644)));
  if (fd < 0)
    return make_error(error_code, fmt::format("cannot write {}: {}", tmp, std::strerror(errno)),
                      "check that the state directory is writable");
  // Exactly the mode asked for: the umask may have taken bits away, and a temporary file left
  // by a crash keeps its old mode through O_TRUNC. Before any byte is written.
  Result<void> written;
  if (mode && ::fchmod(fd, static_cast<mode_t>(*mode)) != 0) {
    written = make_error(error_code, std::string("fchmod: ") + std::strerror(errno));
  } else {
    written = write_all(fd, text, error_code);
  }
  if (written && ::fsync(fd) != 0) written = make_error(error_code, std::string("fsync: ") + std::strerror(errno));
  ::close(fd);
  if (!written) {
    ::unlink(tmp.c_str());
    return make_error(error_code, fmt::format("cannot write {}: {}", tmp, written.error().message),
                      "check the free space of the state directory");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    return make_error(error_code, fmt::format("cannot replace {}: {}", path, why));
  }
  // The rename is durable once the directory entry is.
  const std::string dir = std::filesystem::path(path).parent_path().string();
  if (const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return {};
}

std::string compact_utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  return fmt::format("{:04}{:02}{:02}T{:02}{:02}{:02}Z", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour,
                     tm.tm_min, tm.tm_sec);
}

}  // namespace shimmercal::devices
