#include "daemon/devices/parameter_folder.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>

#include "daemon/devices/state_files.hpp"

namespace shimmercal::devices {

namespace fs = std::filesystem;

namespace {

constexpr const char* kPathHint =
    "give a relative path inside the parameters folder ending .ini, such as \"lab/shimmer-3A1F.ini\"";

Error path_error(std::string what, std::string hint = kPathHint) {
  return make_error("invalidParams", "params.path: " + std::move(what), std::move(hint));
}

Error folder_error(std::string what, std::string hint = "check the state directory's parameters folder") {
  return make_error("parameterFolderUnavailable", std::move(what), std::move(hint));
}

std::string joined(const std::vector<std::string>& parts) {
  std::string out;
  for (const auto& p : parts) out += (out.empty() ? "" : "/") + p;
  return out;
}

enum class Entry { Missing, Directory, Regular, Symlink, Other };

Entry entry_of(const std::string& path, int* error) {
  struct stat st{};
  if (::lstat(path.c_str(), &st) != 0) {
    *error = errno;
    return Entry::Missing;
  }
  *error = 0;
  if (S_ISLNK(st.st_mode)) return Entry::Symlink;
  if (S_ISDIR(st.st_mode)) return Entry::Directory;
  if (S_ISREG(st.st_mode)) return Entry::Regular;
  return Entry::Other;
}

// Checks the folder and every folder below it on the way to the file, refusing symbolic
// links and creating missing folders when `create`. Returns the file's full path (the file
// itself is the caller's to look at).
Result<std::string> walk(const std::string& root, const std::vector<std::string>& parts, bool create) {
  std::string at = root;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string shown = i == 0 ? std::string(kParameterFolderName)
                                     : fmt::format("{}/{}", kParameterFolderName,
                                                   joined({parts.begin(), parts.begin() + std::ptrdiff_t(i)}));
    int err = 0;
    const Entry e = entry_of(at, &err);
    if (e == Entry::Symlink) {
      return path_error(fmt::format("{} is a symbolic link; files are read and written only inside the "
                                    "parameters folder",
                                    shown));
    }
    if (e == Entry::Missing) {
      if (!create)
        return path_error(fmt::format("no file {}/{}", kParameterFolderName, joined(parts)),
                          "params.exportIni with a path writes one");
      if (::mkdir(at.c_str(), 0755) != 0 && errno != EEXIST)
        return folder_error(fmt::format("cannot create {}: {}", at, std::strerror(errno)));
    } else if (e != Entry::Directory) {
      return path_error(fmt::format("{} is not a folder", shown));
    }
    at += "/" + parts[i];
  }
  return at;
}

}  // namespace

Result<std::vector<std::string>> check_parameter_path(std::string_view p) {
  if (p.empty()) return path_error("empty; give a file name");
  if (p.size() > 1024) return path_error("longer than 1024 characters");
  for (const char c : p) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      return path_error("contains a control character (or NUL)");
  }
  if (p.front() == '/') return path_error("is absolute; paths are relative to the parameters folder");
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (start <= p.size()) {
    const auto slash = p.find('/', start);
    const auto part = p.substr(start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (part.empty()) return path_error("has an empty component (\"//\" or a trailing \"/\")");
    if (part == "." || part == "..")
      return path_error(fmt::format("has a \"{}\" component; paths stay inside the parameters folder", part));
    if (part.front() == '.') return path_error(fmt::format("\"{}\" starts with a dot (hidden files are refused)", part));
    if (part.size() > 255) return path_error("has a component longer than 255 characters");
    parts.emplace_back(part);
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  const std::string& name = parts.back();
  if (name.size() <= 4 || !name.ends_with(".ini")) return path_error(fmt::format("\"{}\" does not end in .ini", name));
  return parts;
}

ParameterFolderOnDisk::ParameterFolderOnDisk(std::string state_dir)
    : root_(state_dir.empty() ? std::string() : (fs::path(state_dir) / kParameterFolderName).string()) {}

Result<std::string> ParameterFolderOnDisk::write(const std::string& relative_path, const std::string& text) {
  if (root_.empty())
    return folder_error("this daemon has no state directory, so there is no parameters folder",
                        "start shimmercald with --state-dir, or use the text of the reply");
  auto parts = check_parameter_path(relative_path);
  if (!parts) return parts.error();
  std::lock_guard lock(write_mutex_);
  auto path = walk(root_, *parts, /*create=*/true);
  if (!path) return path.error();
  int err = 0;
  const Entry e = entry_of(*path, &err);
  const std::string rel = joined(*parts);
  if (e == Entry::Symlink)
    return path_error(fmt::format("{}/{} is a symbolic link; it is not replaced", kParameterFolderName, rel));
  if (e != Entry::Missing && e != Entry::Regular)
    return path_error(fmt::format("{}/{} exists and is not a file", kParameterFolderName, rel));
  auto written = write_file_atomically(*path, text, "parameterFolderUnavailable");
  if (!written) return written.error();
  return rel;
}

Result<std::string> ParameterFolderOnDisk::read(const std::string& relative_path) const {
  if (root_.empty())
    return folder_error("this daemon has no state directory, so there is no parameters folder",
                        "start shimmercald with --state-dir, or send the file's text");
  auto parts = check_parameter_path(relative_path);
  if (!parts) return parts.error();
  auto path = walk(root_, *parts, /*create=*/false);
  if (!path) return path.error();
  const std::string rel = joined(*parts);
  // O_NOFOLLOW: a link put in place after the walk is refused too.
  const int fd = ::open(path->c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) {
    const int e = errno;
    if (e == ENOENT)
      return path_error(fmt::format("no file {}/{}", kParameterFolderName, rel), "params.exportIni with a path writes one");
    if (e == ELOOP)
      return path_error(fmt::format("{}/{} is a symbolic link; files are read only inside the parameters folder",
                                    kParameterFolderName, rel));
    return folder_error(fmt::format("cannot read {}: {}", *path, std::strerror(e)));
  }
  struct stat st{};
  std::string text;
  Result<std::string> out = text;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    out = path_error(fmt::format("{}/{} is not a file", kParameterFolderName, rel));
  } else if (std::size_t(st.st_size) > kMaxParameterFileBytes) {
    out = path_error(fmt::format("{}/{} is larger than {} bytes; it is not a parameter file", kParameterFolderName,
                                 rel, kMaxParameterFileBytes));
  } else {
    text.resize(std::size_t(st.st_size));
    std::size_t done = 0;
    while (done < text.size()) {
      const ssize_t n = ::read(fd, text.data() + done, text.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      done += std::size_t(n);
    }
    text.resize(done);
    out = std::move(text);
  }
  ::close(fd);
  return out;
}

}  // namespace shimmercal::devices
