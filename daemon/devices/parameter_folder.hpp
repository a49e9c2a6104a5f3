#pragma once
// The state directory's `parameters/` folder (api::ParameterFolder): parameter files that
// params.exportIni writes and params.importIni reads by a path relative to the folder. Every
// path that could resolve outside it is refused before any file is opened: absolute paths,
// `..` and `.` components, empty components, names starting with a dot or not ending `.ini`,
// control characters, and symbolic links anywhere below the state directory (the folder
// itself included). Writes are atomic (write_file_atomically) and serialised.
#include <mutex>
#include <string>
#include <string_view>

#include "api/parameter_file_methods.hpp"

namespace shimmercal::devices {

inline constexpr const char* kParameterFolderName = "parameters";
inline constexpr std::size_t kMaxParameterFileBytes = 1 << 20;

// The lexical rules alone (no file system access): the path split into its components, or
// invalidParams naming params.path.
Result<std::vector<std::string>> check_parameter_path(std::string_view relative_path);

class ParameterFolderOnDisk final : public api::ParameterFolder {
 public:
  // `state_dir` empty: no folder; every call fails with parameterFolderUnavailable.
  explicit ParameterFolderOnDisk(std::string state_dir);

  Result<std::string> write(const std::string& relative_path, const std::string& text) override;
  Result<std::string> read(const std::string& relative_path) const override;

  const std::string& root() const { return root_; }  // <state_dir>/parameters, empty without one

 private:
  std::string root_;
  std::mutex write_mutex_;  // one write at a time: writes of one path share its temporary file
};

}  // namespace shimmercal::devices
