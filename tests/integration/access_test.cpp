// Access on a shared machine, against the real shimmercald on loopback: connection limits per
// client address (idle connections give way to new ones; WebSockets and requests in flight
// never do), socket activation with systemd's own systemd-socket-activate, the Unix socket
// (no token, its file mode, what is at its path), the CLI over it, and the token required on
// loopback (generated into the state directory, kept across restarts, shared with the group).
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>

#include <cstdlib>
#include <thread>

#include "daemon_process.hpp"
#include "rpc_client.hpp"
#include "../support/shell_command.hpp"

namespace shimmercal::testing {
namespace {

namespace fs = std::filesystem;

json rpc(int id, const std::string& method, json params = json::object()) {
  return WsClient::request(id, method, std::move(params));
}

// Requests about the daemon (metrics, client counts) come from an address of their own, so
// they never count toward the limit of the address a test fills.
Endpoint observer(uint16_t port) { return Endpoint(port).from("127.0.0.9"); }

double metric(uint16_t port, const std::string& series) {
  const std::string text = http_request(observer(port), http::verb::get, "/metrics").body;
  const auto at = text.find("\n" + series + " ");
  if (at == std::string::npos) return 0;  // a series appears with its first count
  return std::stod(text.substr(at + series.size() + 2));
}

// Waits (at most 10 s) until the daemon holds exactly `n` HTTP connections besides the one asking.
bool http_clients_become(uint16_t port, int n) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < deadline) {
    const json info = rpc_post(observer(port), rpc(1, "server.info")).json_body();
    if (info.is_object() && info.contains("result") && info["result"]["clients"]["http"] == n + 1) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

// Waits (at most 10 s) until a metric reaches `value`.
bool metric_reaches(uint16_t port, const std::string& series, double value) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < deadline) {
    if (metric(port, series) >= value) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

// A TCP connection from a loopback source address that never sends a byte.
class IdleSocket {
 public:
  IdleSocket(uint16_t port, const char* source) : fd_(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
    sockaddr_in from{};
    from.sin_family = AF_INET;
    ::inet_pton(AF_INET, source, &from.sin_addr);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(port);
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&from), sizeof from) == 0 &&
                 ::connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0;
  }
  ~IdleSocket() { ::close(fd_); }
  IdleSocket(const IdleSocket&) = delete;
  IdleSocket& operator=(const IdleSocket&) = delete;

  bool connected() const { return connected_; }
  // Whether the daemon closed it (end of stream or reset) within `timeout`.
  bool closed_by_daemon(std::chrono::milliseconds timeout) const {
    pollfd p{fd_, POLLIN | POLLRDHUP, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return false;
    char c;
    const ssize_t n = ::recv(fd_, &c, 1, MSG_PEEK | MSG_DONTWAIT);
    return n == 0 || (n < 0 && errno == ECONNRESET);
  }

 private:
  int fd_;
  bool connected_ = false;
};

std::vector<std::unique_ptr<IdleSocket>> idle_sockets(uint16_t port, const char* source, int n) {
  std::vector<std::unique_ptr<IdleSocket>> out;
  for (int i = 0; i < n; ++i) {
    out.push_back(std::make_unique<IdleSocket>(port, source));
    EXPECT_TRUE(out.back()->connected()) << source << " #" << i << ": " << std::strerror(errno);
  }
  return out;
}

int count_closed(const std::vector<std::unique_ptr<IdleSocket>>& sockets, std::size_t from, std::size_t to) {
  int closed = 0;
  for (std::size_t i = from; i < to; ++i) closed += sockets[i]->closed_by_daemon(0ms) ? 1 : 0;
  return closed;
}

// ---- connection limits ----------------------------------------------------------------

constexpr const char* kEvictedPerClient = "shimmercal_connections_evicted_total{limit=\"per_client\"}";
constexpr const char* kEvictedTotal = "shimmercal_connections_evicted_total{limit=\"total\"}";
constexpr const char* kRefusedPerClient = "shimmercal_connections_rejected_total{limit=\"per_client\"}";
constexpr const char* kRefusedTotal = "shimmercal_connections_rejected_total{limit=\"total\"}";

// The bug: 64 sockets that send nothing took every slot, and the next client waited 30 s.
TEST(ConnectionLimits, SixtyFourIdleSocketsOfOneAddressDoNotLockOutARequest) {
  DaemonProcess d({});
  ASSERT_TRUE(d.start()) << d.log();
  ASSERT_TRUE(http_clients_become(d.port(), 0));
  const auto idle = idle_sockets(d.port(), "127.0.0.1", 64);
  // Beyond 16 (max_connections_per_client), each new one closed the longest-idle one.
  ASSERT_TRUE(idle[47]->closed_by_daemon(5s)) << d.log();
  EXPECT_EQ(count_closed(idle, 0, 48), 48);
  EXPECT_EQ(count_closed(idle, 48, 64), 0);
  // A real request from the same address takes the place of the longest-idle one at once.
  const HttpReply r = rpc_post(d.port(), rpc(1, "server.info"), {}, 1s);
  ASSERT_EQ(r.status, 200u) << r.ec.message() << "\n" << d.log();
  EXPECT_TRUE(idle[48]->closed_by_daemon(1s));
  EXPECT_EQ(count_closed(idle, 49, 64), 0);
  EXPECT_EQ(metric(d.port(), kEvictedPerClient), 49);
  EXPECT_EQ(metric(d.port(), kRefusedPerClient), 0);
}

TEST(ConnectionLimits, TheSeventeenthConnectionOfAnAddressClosesThatAddresssLongestIdleOne) {
  DaemonProcess d({});
  ASSERT_TRUE(d.start()) << d.log();
  ASSERT_TRUE(http_clients_become(d.port(), 0));
  const auto mine = idle_sockets(d.port(), "127.0.0.1", 16);
  const auto others = idle_sockets(d.port(), "127.0.0.2", 16);
  ASSERT_TRUE(http_clients_become(d.port(), 32)) << d.log();
  EXPECT_EQ(metric(d.port(), kEvictedPerClient), 0);
  IdleSocket seventeenth(d.port(), "127.0.0.1");
  ASSERT_TRUE(seventeenth.connected());
  EXPECT_TRUE(mine[0]->closed_by_daemon(2s)) << d.log();
  EXPECT_EQ(count_closed(mine, 1, 16), 0);
  EXPECT_EQ(count_closed(others, 0, 16), 0);
  EXPECT_FALSE(seventeenth.closed_by_daemon(0ms));
  EXPECT_EQ(metric(d.port(), kEvictedPerClient), 1);
  EXPECT_EQ(metric(d.port(), kEvictedTotal), 0);
}

// WebSocket sessions are never evicted: with 16 of them open, an address's next connection is
// refused (503), and another loopback address is not affected at all.
TEST(ConnectionLimits, WebSocketsAreNeverEvictedAndOtherAddressesAreNotAffected) {
  DaemonProcess d({"--test-source"});
  ASSERT_TRUE(d.start()) << d.log();
  ASSERT_TRUE(http_clients_become(d.port(), 0));
  std::vector<std::unique_ptr<WsClient>> sockets;
  for (int i = 0; i < 16; ++i) {
    sockets.push_back(std::make_unique<WsClient>());
    ASSERT_FALSE(sockets.back()->connect(Endpoint(d.port()).from("127.0.0.1")).ec) << i;
    ASSERT_TRUE(sockets.back()->call(rpc(1, "server.info")).contains("result")) << i;
  }
  const std::string refused = raw_exchange(Endpoint(d.port()).from("127.0.0.1"),
                                           "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused;
  EXPECT_NE(refused.find("Retry-After: 5"), std::string::npos) << refused;
  EXPECT_EQ(metric(d.port(), kRefusedPerClient), 1);

  const HttpReply other = rpc_post(Endpoint(d.port()).from("127.0.0.2"), rpc(2, "server.info"), {}, 1s);
  EXPECT_EQ(other.status, 200u) << other.ec.message();
  EXPECT_EQ(other.json_body()["result"]["clients"]["websocket"], 16);
  for (auto& s : sockets) EXPECT_TRUE(s->call(rpc(3, "server.info")).contains("result"));
  EXPECT_EQ(metric(d.port(), kEvictedPerClient), 0);
}

// At max_connections, any client's longest-idle connection gives way; a request in flight and
// a WebSocket do not, and once nothing is idle the new connection is refused.
TEST(ConnectionLimits, TheTotalLimitClosesAnyIdleConnectionButNeverOneInUse) {
  DaemonProcess d({"--test-source", "--max-connections", "6"});
  ASSERT_TRUE(d.start()) << d.log();
  ASSERT_TRUE(http_clients_become(d.port(), 0));
  WsClient ws;
  ASSERT_FALSE(ws.connect(Endpoint(d.port()).from("127.0.0.1")).ec);
  ASSERT_TRUE(ws.call(rpc(1, "server.info")).contains("result"));
  HttpReply delayed;
  std::thread in_flight([&] {
    delayed = rpc_post(Endpoint(d.port()).from("127.0.0.1"), rpc(2, "test.delay", {{"ms", 1500}}));
  });
  // The request is being answered (dispatched), so its connection is not idle.
  ASSERT_TRUE(metric_reaches(d.port(), "shimmercal_rpc_calls_total{method=\"test.delay\"}", 1)) << d.log();
  const auto idle = idle_sockets(d.port(), "127.0.0.2", 4);  // six connections now, four of them idle
  // A seventh client, from yet another address, is answered in place of the longest-idle one.
  const HttpReply r = rpc_post(Endpoint(d.port()).from("127.0.0.3"), rpc(3, "server.info"), {}, 1s);
  EXPECT_EQ(r.status, 200u) << r.ec.message() << "\n" << d.log();
  EXPECT_TRUE(idle[0]->closed_by_daemon(1s));
  EXPECT_EQ(count_closed(idle, 1, 4), 0);
  in_flight.join();
  EXPECT_EQ(delayed.status, 200u) << delayed.ec.message();
  EXPECT_EQ(delayed.json_body()["result"]["delayed_ms"], 1500);
  EXPECT_TRUE(ws.call(rpc(4, "server.info")).contains("result"));

  // Six WebSockets: nothing is idle, so a new connection is refused.
  std::vector<std::unique_ptr<WsClient>> more;
  for (int i = 0; i < 5; ++i) {
    more.push_back(std::make_unique<WsClient>());
    ASSERT_FALSE(more.back()->connect(Endpoint(d.port()).from("127.0.0.4")).ec) << i << "\n" << d.log();
  }
  const std::string refused = raw_exchange(Endpoint(d.port()).from("127.0.0.5"),
                                           "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused;
  EXPECT_TRUE(ws.call(rpc(5, "server.info")).contains("result"));
  more.clear();
  ws.close();
  ASSERT_TRUE(http_clients_become(d.port(), 0));
  EXPECT_GE(metric(d.port(), kEvictedTotal), 4);  // the idle ones, the last by the WebSockets
  // (The observer's own first try may have been refused too while the WebSockets were closing.)
  EXPECT_GE(metric(d.port(), kRefusedTotal), 1);
}

// ---- socket activation ------------------------------------------------------------------

std::string find_program(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  for (std::size_t at = 0; at <= dirs.size();) {
    const auto colon = dirs.find(':', at);
    const std::string dir = dirs.substr(at, colon == std::string::npos ? std::string::npos : colon - at);
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate.string();
    if (colon == std::string::npos) break;
    at = colon + 1;
  }
  return {};
}

TEST(SocketActivation, ServesTheTcpAndUnixSocketsSystemdPasses) {
  const std::string activate = find_program("systemd-socket-activate");
  if (activate.empty()) GTEST_SKIP() << "systemd-socket-activate is not installed (package systemd; scripts/setup)";
  const fs::path dir = make_temp_dir("activate");
  const std::string passed = (dir / "api.sock").string();
  const std::string configured = (dir / "configured.sock").string();
  // The daemon also gets --listen 127.0.0.1:PORT, the very port systemd-socket-activate
  // holds: binding it would fail, so answering proves the passed socket is used.
  DaemonProcess d({"--unix-socket", configured});
  d.set_launcher([&](uint16_t port) {
    return std::vector<std::string>{activate, "-l", "127.0.0.1:" + std::to_string(port), "-l", passed};
  });
  // The readiness probe's connection is what makes systemd-socket-activate start the daemon.
  ASSERT_TRUE(d.start()) << d.log();
  const HttpReply tcp = rpc_post(d.port(), rpc(1, "server.info"));
  ASSERT_EQ(tcp.status, 200u) << tcp.ec.message() << "\n" << d.log();
  const json info = tcp.json_body()["result"];
  EXPECT_EQ(info["listening"], json::array({"127.0.0.1:" + std::to_string(d.port())}));
  EXPECT_EQ(info["unix_sockets"], json::array({passed}));

  const HttpReply over_unix = rpc_post(Endpoint::unix_socket(passed), rpc(2, "server.info"));
  EXPECT_EQ(over_unix.status, 200u) << over_unix.ec.message();
  WsClient ws;
  ASSERT_FALSE(ws.connect(Endpoint::unix_socket(passed)).ec);
  EXPECT_EQ(ws.call(rpc(3, "server.info"))["result"]["unix_sockets"], json::array({passed}));
  ws.close();

  EXPECT_NE(d.log().find("systemd passed 2 listening sockets: 127.0.0.1:" + std::to_string(d.port()) + ", unix:" + passed +
                         "; listen (127.0.0.1:" + std::to_string(d.port()) + ") and unix_socket (" + configured +
                         ") are ignored"),
            std::string::npos)
      << d.log();
  EXPECT_FALSE(fs::exists(configured));
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait_exit(10s), 0) << d.log();
  // The socket file is systemd's (its .socket unit's): the daemon leaves it.
  EXPECT_TRUE(fs::is_socket(passed));
  fs::remove_all(dir);
}

TEST(SocketActivation, APassedDatagramSocketIsAStartUpErrorThatNamesIt) {
  const std::string activate = find_program("systemd-socket-activate");
  if (activate.empty()) GTEST_SKIP() << "systemd-socket-activate is not installed (package systemd; scripts/setup)";
  const uint16_t port = free_loopback_port();
  DaemonProcess d({}, {}, /*listen=*/false);
  d.set_launcher([&](uint16_t) {
    return std::vector<std::string>{activate, "--datagram", "-l", "127.0.0.1:" + std::to_string(port)};
  });
  d.spawn();
  // systemd-socket-activate starts the daemon at the first datagram.
  const int udp = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::optional<int> status;
  for (int attempt = 0; attempt < 50 && !status; ++attempt) {
    ::sendto(udp, "x", 1, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    status = d.wait_exit(200ms);
  }
  ::close(udp);
  ASSERT_TRUE(status.has_value()) << d.log();
  EXPECT_EQ(*status, 1) << d.log();
  EXPECT_NE(d.log().find("systemd passed file descriptor 3, which is a datagram socket"), std::string::npos) << d.log();
  EXPECT_NE(d.log().find("ListenStream="), std::string::npos) << d.log();
}

// ---- the Unix socket --------------------------------------------------------------------

constexpr const char* kToken = "access-test-token-0123456789";

fs::path write_token_file(const fs::path& dir) {
  const fs::path file = dir / "token";
  std::ofstream(file) << kToken << "\n";
  ::chmod(file.c_str(), 0600);
  return file;
}

unsigned file_mode(const fs::path& p) {
  struct stat st {};
  if (::lstat(p.c_str(), &st) != 0) return ~0u;
  return st.st_mode & 07777;
}

CommandOutput run_cli(const std::string& env, const std::string& args) {
  return run_shell(env + " " + (fs::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal").string() + " " + args + " 2>&1");
}

TEST(UnixSocket, ServesHttpAndWebSocketWithoutTheTokenTcpNeeds) {
  const fs::path dir = make_temp_dir("unix");
  const fs::path sock = dir / "api.sock";
  DaemonProcess d({"--token-file", write_token_file(dir).string(), "--unix-socket", sock.string(), "--unix-socket-mode",
                   "0600", "--simulate", "1", "--simulate-fast"});
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_TRUE(fs::is_socket(sock));
  EXPECT_EQ(file_mode(sock), 0600u);
  EXPECT_NE(d.log().find("listening on the Unix socket " + sock.string() + " (mode 0600)"), std::string::npos) << d.log();
  const Endpoint over_unix = Endpoint::unix_socket(sock.string());

  EXPECT_EQ(rpc_post(d.port(), rpc(1, "server.info")).status, 401u);
  const HttpReply r = rpc_post(over_unix, rpc(2, "server.info"));
  ASSERT_EQ(r.status, 200u) << r.ec.message() << " " << r.body;
  EXPECT_EQ(r.json_body()["result"]["unix_sockets"], json::array({sock.string()}));
  EXPECT_EQ(r.json_body()["result"]["auth"]["token_required"], true);  // over TCP
  EXPECT_EQ(http_request(over_unix, http::verb::get, "/metrics").status, 200u);
  EXPECT_EQ(http_request(d.port(), http::verb::get, "/metrics").status, 401u);

  WsClient ws;
  ASSERT_FALSE(ws.connect(over_unix).ec);
  EXPECT_TRUE(ws.call(rpc(3, "events.subscribe")).contains("result"));
  EXPECT_TRUE(ws.call(rpc(4, "devices.list")).contains("result"));

  // A Host must be sent, any name will do; a browser page (behind a proxy) must come from it.
  const std::string no_host = raw_exchange(over_unix, "GET /healthz HTTP/1.0\r\n\r\n");
  EXPECT_EQ(no_host.rfind("HTTP/1.0 403", 0), 0u) << no_host;
  EXPECT_EQ(http_request(over_unix, http::verb::get, "/healthz", {}, {{"Host", "lab-pc.example"}}).status, 200u);
  EXPECT_EQ(rpc_post(over_unix, rpc(5, "server.info"), {{"Origin", "http://evil.example"}}).status, 403u);
  EXPECT_EQ(rpc_post(over_unix, rpc(6, "server.info"), {{"Origin", "http://localhost"}}).status, 200u);

  // The command line over the Unix socket, by --url and by $SHIMMERCAL_URL, without a token.
  const json connected = rpc_post(over_unix, rpc(7, "device.connect", {{"device", "sim-1"}})).json_body();
  ASSERT_TRUE(connected.contains("result")) << connected.dump().substr(0, 300);
  CommandOutput o = run_cli("", "params get --device sim-1 --source defaults --url unix:" + sock.string());
  ASSERT_EQ(o.status, 0) << o.out;
  const json direct = rpc_post(over_unix, rpc(8, "params.get", {{"device", "sim-1"}, {"source", "defaults"}})).json_body();
  EXPECT_EQ(json::parse(o.out, nullptr, false), direct["result"]);
  o = run_cli("SHIMMERCAL_URL=unix:" + sock.string(), "params get --device sim-1 --source defaults");
  EXPECT_EQ(o.status, 0) << o.out;
  o = run_cli("", "params get --device sim-1 --url unix:" + (dir / "nothing.sock").string());
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("unix:" + (dir / "nothing.sock").string()), std::string::npos) << o.out;

  ws.close();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait_exit(10s), 0) << d.log();
  EXPECT_FALSE(fs::exists(sock)) << "the socket file is removed at exit";
  fs::remove_all(dir);
}

TEST(UnixSocket, AStaleSocketIsReplacedAnythingElseAtThePathIsRefused) {
  const fs::path dir = make_temp_dir("unix-path");
  const fs::path path = dir / "api.sock";
  const auto bind_unix = [&](bool listen) {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
    EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);
    if (listen) {
      EXPECT_EQ(::listen(fd, 4), 0);
    }
    return fd;
  };
  const auto refused = [&](const std::string& expected) {
    DaemonProcess d({"--unix-socket", path.string()});
    d.spawn();
    EXPECT_EQ(d.wait_exit(10s), 1) << d.log();
    EXPECT_NE(d.log().find("unix_socket " + path.string() + ": " + expected), std::string::npos) << d.log();
  };

  std::ofstream(path) << "not a socket\n";
  refused("the path exists and is not a socket");
  EXPECT_EQ(read_text(path), "not a socket\n");
  fs::remove(path);

  const int live = bind_unix(true);  // another program serves there
  refused("another program accepts connections on it");
  EXPECT_TRUE(fs::is_socket(path));
  ::close(live);  // and is gone, its file left behind: stale

  DaemonProcess d({"--unix-socket", path.string()});
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_NE(d.log().find("removed the stale socket file " + path.string()), std::string::npos) << d.log();
  EXPECT_EQ(file_mode(path), 0660u);  // the default mode
  EXPECT_EQ(rpc_post(Endpoint::unix_socket(path.string()), rpc(1, "server.info")).status, 200u);
  fs::remove_all(dir);
}

// ---- a token on loopback ----------------------------------------------------------------

TEST(LoopbackToken, GeneratedIntoTheStateDirectoryKeptAcrossRestartsAndShared) {
  const fs::path share_dir = make_temp_dir("share");
  const fs::path share = share_dir / "token";
  DaemonProcess d({"--require-token-on-loopback", "--token-share-file", share.string()});
  ASSERT_TRUE(d.start()) << d.log();
  const fs::path generated = d.dir() / "state" / "token";
  ASSERT_TRUE(fs::is_regular_file(generated)) << d.log();
  EXPECT_EQ(file_mode(generated), 0600u);
  std::string token = read_text(generated);
  ASSERT_FALSE(token.empty());
  token.pop_back();  // the newline
  EXPECT_EQ(token.size(), 32u);  // 24 random bytes, base64url
  EXPECT_EQ(token.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_"), std::string::npos);
  EXPECT_EQ(d.log().find(token), std::string::npos) << "the token is never logged";

  HttpReply r = rpc_post(d.port(), rpc(1, "server.info"));
  EXPECT_EQ(r.status, 401u);
  EXPECT_EQ(r.json_body()["error"]["data"]["code"], "unauthorized");
  r = rpc_post(d.port(), rpc(2, "server.info"), {{"Authorization", "Bearer " + token}});
  ASSERT_EQ(r.status, 200u) << r.body;
  EXPECT_EQ(r.json_body()["result"]["auth"]["token_required"], true);
  {
    WsClient ws;
    ASSERT_FALSE(ws.connect(d.port()).ec);
    EXPECT_EQ(ws.call(rpc(3, "server.info"))["error"]["data"]["code"], "unauthorized");
    EXPECT_EQ(ws.read().close_code, 1008u);
  }

  EXPECT_EQ(file_mode(share), 0640u);
  EXPECT_EQ(read_text(share), token + "\n");
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait_exit(10s), 0) << d.log();
  EXPECT_FALSE(fs::exists(share)) << "the shared copy is removed at exit";
  EXPECT_TRUE(fs::exists(generated));

  // The same token after a restart.
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_EQ(read_text(generated), token + "\n");
  EXPECT_EQ(rpc_post(d.port(), rpc(4, "server.info"), {{"Authorization", "Bearer " + token}}).status, 200u);
  EXPECT_EQ(rpc_post(d.port(), rpc(5, "server.info")).status, 401u);
  EXPECT_EQ(read_text(share), token + "\n");
  EXPECT_NE(d.log().find("using the token generated earlier, " + generated.string()), std::string::npos) << d.log();
  fs::remove_all(share_dir);
}

TEST(LoopbackToken, WithoutAStateDirectoryTheDaemonRefusesToStart) {
  DaemonProcess d({"--require-token-on-loopback", "--state-dir", ""}, {{"STATE_DIRECTORY", ""}});
  d.spawn();
  EXPECT_EQ(d.wait_exit(10s), 1) << d.log();
  EXPECT_NE(d.log().find("require_token_on_loopback is set, and there is no state directory to keep a generated token in"),
            std::string::npos)
      << d.log();
  EXPECT_NE(d.log().find("set token_file"), std::string::npos) << d.log();
}

TEST(LoopbackToken, AConfiguredTokenFileIsUsedAndNothingIsGenerated) {
  const fs::path dir = make_temp_dir("token-file");
  DaemonProcess d({"--require-token-on-loopback", "--token-file", write_token_file(dir).string()});
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_EQ(rpc_post(d.port(), rpc(1, "server.info")).status, 401u);
  EXPECT_EQ(rpc_post(d.port(), rpc(2, "server.info"), {{"Authorization", std::string("Bearer ") + kToken}}).status, 200u);
  EXPECT_FALSE(fs::exists(d.dir() / "state" / "token"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace shimmercal::testing
