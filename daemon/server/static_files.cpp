#include "daemon/server/static_files.hpp"

#include <fmt/format.h>

#include <fstream>
#include <sstream>

namespace shimmercal::server {
namespace {

namespace fs = std::filesystem;

struct MimeEntry {
  std::string_view extension;
  std::string_view mime;
};
constexpr MimeEntry kMimeTypes[] = {
    {".html", "text/html; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".json", "application/json"},
    {".map", "application/json"},
    {".svg", "image/svg+xml"},
    {".png", "image/png"},
    {".ico", "image/x-icon"},
    {".woff2", "font/woff2"},
    {".txt", "text/plain; charset=utf-8"},
};

std::string etag_for(const std::string& content) {
  uint64_t h = 14695981039346656037ull;  // FNV-1a 64
  for (unsigned char c : content) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return fmt::format("\"{:016x}\"", h);
}

}  // namespace

std::string_view mime_type_for(std::string_view filename) {
  const auto dot = filename.rfind('.');
  if (dot == std::string_view::npos) return {};
  const std::string_view ext = filename.substr(dot);
  for (const auto& m : kMimeTypes) {
    if (m.extension == ext) return m.mime;
  }
  return {};
}

Result<StaticFiles> StaticFiles::load(const fs::path& root, std::size_t max_file_bytes) {
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    return make_error("webRootMissing", fmt::format("the web root {} is not a directory", root.string()),
                      "set web_root to the directory that holds index.html");
  }
  StaticFiles out;
  // No following of directory symlinks, and symlinked files are skipped below: the tree
  // served is exactly the tree installed.
  fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const fs::directory_entry& entry = *it;
    const std::string rel = fs::relative(entry.path(), root, ec).generic_string();
    const std::string name = entry.path().filename().string();
    if (!name.empty() && name.front() == '.') {
      out.skipped_.push_back(rel + " (hidden)");
      if (entry.is_directory(ec)) it.disable_recursion_pending();
      continue;
    }
    if (entry.is_symlink(ec)) {
      out.skipped_.push_back(rel + " (symbolic link)");
      continue;
    }
    if (!entry.is_regular_file(ec)) continue;
    const std::string_view mime = mime_type_for(name);
    if (mime.empty()) {
      out.skipped_.push_back(rel + " (unknown type)");
      continue;
    }
    if (entry.file_size(ec) > max_file_bytes) {
      out.skipped_.push_back(rel + " (too large)");
      continue;
    }
    std::ifstream in(entry.path(), std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    if (!in) {
      out.skipped_.push_back(rel + " (unreadable)");
      continue;
    }
    out.add("/" + rel, bytes.str(), std::string(mime));
  }
  if (ec) {
    return make_error("webRootUnreadable", fmt::format("cannot read the web root {}: {}", root.string(), ec.message()));
  }
  return out;
}

void StaticFiles::add(std::string path, std::string content, std::string mime) {
  StaticFile f{std::move(content), std::move(mime), {}};
  f.etag = etag_for(f.content);
  files_[std::move(path)] = std::move(f);
}

const StaticFile* StaticFiles::find(std::string_view target) const {
  const auto query = target.find_first_of("?#");
  std::string path(target.substr(0, query));
  if (path.empty() || path.front() != '/') return nullptr;
  if (path.back() == '/') path += "index.html";
  const auto it = files_.find(path);
  return it == files_.end() ? nullptr : &it->second;
}

std::vector<std::string> StaticFiles::paths() const {
  std::vector<std::string> out;
  for (const auto& [p, f] : files_) out.push_back(p);
  return out;
}

}  // namespace shimmercal::server
