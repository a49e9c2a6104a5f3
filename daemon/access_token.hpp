#pragma once
// The token of a daemon that must require one (it listens beyond loopback, or
// require_token_on_loopback is set) and was given none: generated on the first start into
// <state_dir>/token (mode 0600) and reused on every later start, so clients configured with
// it keep working across restarts. And token_share_file, the group-readable copy.
#include <string>

#include "core/util/error.hpp"

namespace shimmercal::daemon {

// 24 random bytes from getrandom(2), base64url without padding: 32 characters, all of them
// valid in an HTTP header and a WebSocket subprotocol name.
Result<std::string> generate_token();
std::string generated_token_path(const std::string& state_dir);

struct StoredToken {
  std::string token;
  bool created = false;  // generated now (else read from an earlier start)
};
// Reads <state_dir>/token, or generates it when there is none (written atomically, mode 0600).
Result<StoredToken> load_or_create_token(const std::string& state_dir);

// Writes the token to `path` with mode 0640 (atomically), for the members of the daemon's group.
Result<void> write_token_share_file(const std::string& path, const std::string& token);

}  // namespace shimmercal::daemon
