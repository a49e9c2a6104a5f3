#include "daemon/access_token.hpp"

#include <fmt/format.h>
#include <sys/random.h>
#include <sys/stat.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "daemon/config.hpp"
#include "daemon/devices/state_files.hpp"

namespace shimmercal::daemon {
namespace {

constexpr std::size_t kTokenBytes = 24;

std::string base64url(const unsigned char* data, std::size_t size) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out;
  uint32_t bits = 0;
  int count = 0;
  for (std::size_t i = 0; i < size; ++i) {
    bits = (bits << 8) | data[i];
    count += 8;
    while (count >= 6) {
      count -= 6;
      out.push_back(kAlphabet[(bits >> count) & 0x3f]);
    }
  }
  if (count > 0) out.push_back(kAlphabet[(bits << (6 - count)) & 0x3f]);
  return out;
}

std::string trimmed(const std::string& s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  return s.substr(first, s.find_last_not_of(" \t\r\n") - first + 1);
}

}  // namespace

Result<std::string> generate_token() {
  std::array<unsigned char, kTokenBytes> bytes{};
  std::size_t got = 0;
  while (got < bytes.size()) {
    const ssize_t n = ::getrandom(bytes.data() + got, bytes.size() - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      return make_error("tokenUnavailable", fmt::format("cannot generate a token: getrandom: {}", std::strerror(errno)),
                        "set token_file to a token of your own");
    }
    got += static_cast<std::size_t>(n);
  }
  return base64url(bytes.data(), bytes.size());
}

std::string generated_token_path(const std::string& state_dir) {
  return (std::filesystem::path(state_dir) / "token").string();
}

Result<StoredToken> load_or_create_token(const std::string& state_dir) {
  const std::string path = generated_token_path(state_dir);
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    const auto bad = [&](const std::string& why) {
      return make_error("tokenUnavailable", fmt::format("the token file {} {}", path, why),
                        "remove it to have a new token generated (clients then need the new one), or set token_file");
    };
    if (!S_ISREG(st.st_mode)) return bad("is not a regular file");
    std::ifstream in(path, std::ios::binary);
    if (!in) return bad(fmt::format("cannot be read: {}", std::strerror(errno)));
    std::ostringstream text;
    text << in.rdbuf();
    StoredToken stored{trimmed(text.str()), false};
    if (auto r = check_token(stored.token); !r) return bad("holds no valid token: " + r.error().message);
    return stored;
  }
  if (errno != ENOENT) {
    return make_error("tokenUnavailable", fmt::format("cannot check the token file {}: {}", path, std::strerror(errno)),
                      "check the state directory's permissions");
  }
  auto token = generate_token();
  if (!token) return token.error();
  if (auto w = devices::write_file_atomically(path, *token + "\n", "tokenUnavailable", 0600); !w) return w.error();
  return StoredToken{*token, true};
}

Result<void> write_token_share_file(const std::string& path, const std::string& token) {
  auto w = devices::write_file_atomically(path, token + "\n", "tokenShareFailed", 0640);
  if (!w) {
    return make_error("tokenShareFailed", fmt::format("token_share_file: {}", w.error().message),
                      "check that its directory exists and is writable by the daemon (RuntimeDirectory= under systemd)");
  }
  return {};
}

}  // namespace shimmercal::daemon
