#include "daemon/socket_activation.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <systemd/sd-daemon.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace shimmercal::daemon {
namespace {

std::string family_name(int family) {
  switch (family) {
    case AF_NETLINK: return "a netlink socket";
    case AF_PACKET: return "a packet socket";
    case AF_VSOCK: return "a vsock socket";
    case AF_BLUETOOTH: return "a Bluetooth socket";
    default: return fmt::format("a socket of address family {}", family);
  }
}

std::string type_name(int type) {
  switch (type) {
    case SOCK_DGRAM: return "a datagram socket";
    case SOCK_SEQPACKET: return "a seqpacket socket";
    case SOCK_RAW: return "a raw socket";
    default: return fmt::format("a socket of type {}", type);
  }
}

Error unusable(const std::string& what, const std::string& why) {
  return make_error("invalidConfig", fmt::format("systemd passed {}, which is {}", what, why),
                    "shimmercald serves listening stream sockets only: in its .socket unit use ListenStream= with "
                    "an address, a port or a socket path, and Accept=no");
}

Result<server::PassedListener> classify(int fd, const std::string& what) {
  sockaddr_storage storage{};
  socklen_t length = sizeof storage;
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&storage), &length) != 0) {
    return unusable(what, fmt::format("not a socket ({})", std::strerror(errno)));
  }
  int type = 0;
  socklen_t size = sizeof type;
  if (::getsockopt(fd, SOL_SOCKET, SO_TYPE, &type, &size) != 0) {
    return unusable(what, fmt::format("not a usable socket ({})", std::strerror(errno)));
  }
  if (type != SOCK_STREAM) return unusable(what, type_name(type));
  int listening = 0;
  size = sizeof listening;
  if (::getsockopt(fd, SOL_SOCKET, SO_ACCEPTCONN, &listening, &size) != 0 || !listening) {
    return unusable(what, "a stream socket that is not listening (a connection: Accept=yes?)");
  }
  server::PassedListener p;
  p.fd = fd;
  const auto* address = reinterpret_cast<const sockaddr*>(&storage);
  if (storage.ss_family == AF_INET || storage.ss_family == AF_INET6) {
    const auto inet = server::inet_address(address);
    if (!inet) return unusable(what, "a TCP socket whose address cannot be read");
    p.address = *inet;
    return p;
  }
  if (storage.ss_family == AF_UNIX) {
    const auto* un = reinterpret_cast<const sockaddr_un*>(&storage);
    const std::size_t path_bytes = length > offsetof(sockaddr_un, sun_path) ? length - offsetof(sockaddr_un, sun_path) : 0;
    p.unix_socket = true;
    if (path_bytes > 0 && un->sun_path[0] == '\0') {
      p.path = "@" + std::string(un->sun_path + 1, path_bytes - 1);  // abstract namespace
    } else {
      p.path = std::string(un->sun_path, ::strnlen(un->sun_path, path_bytes));
    }
    return p;
  }
  return unusable(what, family_name(storage.ss_family));
}

}  // namespace

Result<std::vector<server::PassedListener>> take_passed_listeners() {
  char** names = nullptr;
  const int n = sd_listen_fds_with_names(1, &names);
  if (n < 0) {
    return make_error("invalidConfig", fmt::format("cannot take the sockets systemd passed: {}", std::strerror(-n)),
                      "check LISTEN_FDS and LISTEN_PID in the daemon's environment");
  }
  std::vector<server::PassedListener> out;
  Result<void> failed;
  for (int i = 0; i < n; ++i) {
    const int fd = SD_LISTEN_FDS_START + i;
    ::fcntl(fd, F_SETFD, FD_CLOEXEC);  // no child process (the emulator's) inherits them
    const std::string name = names && names[i] ? names[i] : "";
    const std::string what = name.empty() || name == "unknown" || name == "stored"
                                 ? fmt::format("file descriptor {}", fd)
                                 : fmt::format("file descriptor {} (\"{}\")", fd, name);
    if (failed) {
      auto p = classify(fd, what);
      if (p) out.push_back(*p);
      else failed = p.error();
    }
  }
  if (names) {
    for (int i = 0; i < n; ++i) std::free(names[i]);
    std::free(names);
  }
  if (!failed) return failed.error();
  return out;
}

}  // namespace shimmercal::daemon
