#pragma once
// Files of the state directory (registry, app parameters, run recordings): written
// atomically, so a crash or power loss leaves either the old or the new file, never half of
// one: a temporary file beside the target, fsync, rename over the target, fsync of the
// directory.
#include <optional>
#include <string>

#include "core/util/error.hpp"

namespace shimmercal::devices {

// Writes `text` to `path` atomically. Errors carry `error_code` and say what failed. The file
// is mode 0644 less the umask, or exactly `mode` when one is given (the temporary file has it
// from the start, so the text is never readable by more users than that).
Result<void> write_file_atomically(const std::string& path, const std::string& text, const char* error_code,
                                   std::optional<unsigned> mode = std::nullopt);

// A file-name-safe UTC time: 20261213T204501Z.
std::string compact_utc_now();

}  // namespace shimmercal::devices
