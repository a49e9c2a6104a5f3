#pragma once
// The dashboard as an allow-list: at start-up every regular file under the web root with a
// known type is read into memory (path -> bytes, MIME type, ETag). Requests are looked up
// in that map only, so nothing outside it (no "..", no symlink, no file added later, no
// dotfile) can ever be served.
#include <cstddef>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "core/util/error.hpp"

namespace shimmercal::server {

struct StaticFile {
  std::string content;
  std::string mime;
  std::string etag;  // quoted, as sent in ETag
};

class StaticFiles {
 public:
  // Reads the tree under `root`. A missing root is an error; skipped entries (symlinks,
  // unknown types, dotfiles, files over `max_file_bytes`) are listed in skipped().
  static Result<StaticFiles> load(const std::filesystem::path& root, std::size_t max_file_bytes = 16u << 20);
  StaticFiles() = default;

  // The file for a request target: the query is ignored, "/" and "/dir/" mean index.html.
  const StaticFile* find(std::string_view target) const;
  std::size_t size() const { return files_.size(); }
  const std::vector<std::string>& skipped() const { return skipped_; }
  std::vector<std::string> paths() const;

  // Adds one file (tests and built-in pages).
  void add(std::string path, std::string content, std::string mime);

 private:
  std::map<std::string, StaticFile, std::less<>> files_;
  std::vector<std::string> skipped_;
};

// The MIME type for a file name, or empty when the type is not one we serve.
std::string_view mime_type_for(std::string_view filename);

}  // namespace shimmercal::server
