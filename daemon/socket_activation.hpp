#pragma once
// Socket activation: the listening sockets systemd passes (a .socket unit's ListenStream=,
// or `systemd-socket-activate -l ...`; LISTEN_FDS/LISTEN_PID, sd_listen_fds(3)). Each is
// classified with getsockname(): AF_INET/AF_INET6 is a TCP listener, AF_UNIX the Unix-socket
// listener. Anything else (a datagram socket, a socket that is not listening, another
// address family, not a socket at all) is an error that names the descriptor.
#include <vector>

#include "core/util/error.hpp"
#include "daemon/server/server.hpp"

namespace shimmercal::daemon {

// The sockets passed to this process (none when it was not socket-activated). The
// environment variables are removed, so no child process takes them for its own.
Result<std::vector<server::PassedListener>> take_passed_listeners();

}  // namespace shimmercal::daemon
