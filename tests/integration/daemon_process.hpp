#pragma once
// Runs the real shimmercald as a child process for integration tests: a free loopback
// port, a temporary directory (state, logs), readiness by polling /healthz, and
// SIGTERM / exit-status helpers. Everything is bounded in time.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

extern char** environ;

namespace shimmercal::testing {

inline std::filesystem::path daemon_binary() { return std::filesystem::path(SHIMMERCAL_BINARY_DIR) / "daemon" / "shimmercald"; }
inline std::filesystem::path source_dir() { return SHIMMERCAL_SOURCE_DIR; }

// A loopback port free right now. Once this returns, a bind(0) or an outgoing connection of
// any process may be given it too; DaemonProcess::start holds a PortReservation instead, and
// the emulator's control port is the daemon's choice (emulator_control_port).
inline uint16_t free_loopback_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

// A loopback port held for a server about to start: bound with SO_REUSEADDR and not listening,
// so the server (shimmercald and Mosquitto set SO_REUSEADDR too) can bind it, while the kernel
// gives it to no other bind(0) or outgoing connection meanwhile. With a port merely found
// free, two tests started at once were given the same one, and the loser's readiness probe
// was answered by the winner's daemon. `port` 0 reserves a free one; another holds that one
// again (a broker restarted on its port), or none when it is taken (port() is then 0).
class PortReservation {
 public:
  explicit PortReservation(uint16_t port = 0) : fd_(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
    const int on = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &on, sizeof on);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return;
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  ~PortReservation() { ::close(fd_); }
  PortReservation(const PortReservation&) = delete;
  PortReservation& operator=(const PortReservation&) = delete;

  uint16_t port() const { return port_; }

 private:
  int fd_;
  uint16_t port_ = 0;
};

inline std::filesystem::path make_temp_dir(const std::string& tag) {
  std::string pattern = (std::filesystem::temp_directory_path() / ("shimmercal-" + tag + "-XXXXXX")).string();
  if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
  return pattern;
}

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class DaemonProcess {
 public:
  // `args` come after --listen/--state-dir; `env` is added to the environment.
  DaemonProcess(std::vector<std::string> args, std::map<std::string, std::string> env = {}, bool listen = true)
      : dir_(make_temp_dir("daemon")), args_(std::move(args)), env_(std::move(env)), listen_(listen) {}
  ~DaemonProcess() {
    if (pid_ > 0 && !exited_) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      ::waitpid(pid_, &status, 0);
    }
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  // Another shimmercald to run (an A/B comparison of builds); the build's own by default.
  void set_binary(std::filesystem::path binary) { binary_ = std::move(binary); }
  // A program that runs the daemon (its arguments, given the port, come before the daemon's
  // path): systemd-socket-activate for socket activation.
  void set_launcher(std::function<std::vector<std::string>(uint16_t port)> launcher) { launcher_ = std::move(launcher); }

  // Spawns and waits until /healthz answers (or the process exits). False on failure,
  // with the log available through log().
  bool start(std::chrono::milliseconds timeout = std::chrono::seconds(15)) {
    for (int attempt = 0; attempt < 3; ++attempt) {
      const PortReservation reserved;  // until the daemon is up or has failed
      port_ = reserved.port();
      const std::size_t earlier = log().size();  // the log is appended to: judge this attempt's lines only
      spawn();
      if (wait_ready(timeout)) return true;
      // The daemon's own hint for EADDRINUSE: the OS's text ("Address already in use") is not ours to match.
      if (!exited_ || log().find("another program uses that port", earlier) == std::string::npos) return false;
    }
    return false;
  }

  // Spawns without waiting (for processes expected to fail at start-up).
  void spawn() {
    std::vector<std::string> argv;
    if (launcher_) argv = launcher_(port_);
    argv.push_back(binary_.empty() ? daemon_binary().string() : binary_.string());
    if (listen_) {
      argv.push_back("--listen");
      argv.push_back("127.0.0.1:" + std::to_string(port_));
    }
    argv.push_back("--state-dir");
    argv.push_back((dir_ / "state").string());
    for (const auto& a : args_) argv.push_back(a);
    std::vector<char*> cargv;
    for (auto& a : argv) cargv.push_back(a.data());
    cargv.push_back(nullptr);

    std::vector<std::string> envs;
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      const std::string key = kv.substr(0, kv.find('='));
      if (!env_.count(key) && key != "NOTIFY_SOCKET" && key != "WATCHDOG_USEC" && key != "WATCHDOG_PID" &&
          key != "JOURNAL_STREAM") {
        envs.push_back(kv);
      }
    }
    for (const auto& [k, v] : env_) envs.push_back(k + "=" + v);
    std::vector<char*> cenv;
    for (auto& e : envs) cenv.push_back(e.data());
    cenv.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    const std::string log_path = (dir_ / "daemon.log").string();
    posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_addopen(&actions, 2, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    exited_ = false;
    const int rc = posix_spawn(&pid_, cargv[0], &actions, nullptr, cargv.data(), cenv.data());
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) throw std::runtime_error(std::string("posix_spawn: ") + std::strerror(rc));
  }

  bool wait_ready(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (wait_exit(std::chrono::milliseconds(0))) return false;
      if (healthz_answers()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  // The exit status (WEXITSTATUS, or 128 + signal) once the process ended within `timeout`.
  std::optional<int> wait_exit(std::chrono::milliseconds timeout) {
    if (exited_) return status_;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      int status = 0;
      const pid_t r = ::waitpid(pid_, &status, WNOHANG);
      if (r == pid_) {
        exited_ = true;
        status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return status_;
      }
      if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }

  void signal(int sig) const { ::kill(pid_, sig); }

  uint16_t port() const { return port_; }
  pid_t pid() const { return pid_; }
  const std::filesystem::path& dir() const { return dir_; }
  std::string log() const { return read_text(dir_ / "daemon.log"); }

  // The emulator's control port of a daemon started with `--simulate-control-port 0`, from
  // its log ("emulator control on ..."); 0 when it has none. The daemon picks the port: one
  // found free beforehand could be taken by another test before the daemon binds it.
  uint16_t emulator_control_port() const {
    static constexpr std::string_view kLine = "emulator control on 127.0.0.1:";
    const std::string text = log();
    const auto at = text.find(kLine);
    return at == std::string::npos ? 0 : static_cast<uint16_t>(std::atoi(text.c_str() + at + kLine.size()));
  }

 private:
  bool healthz_answers() const {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port_);
    bool ok = false;
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
      const std::string req = "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port_) + "\r\nConnection: close\r\n\r\n";
      if (::send(fd, req.data(), req.size(), MSG_NOSIGNAL) == ssize_t(req.size())) {
        char buf[64] = {};
        timeval tv{1, 0};
        ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
        const ssize_t n = ::recv(fd, buf, sizeof buf - 1, 0);
        ok = n > 12 && std::strncmp(buf, "HTTP/1.1 200", 12) == 0;
      }
    }
    ::close(fd);
    return ok;
  }

  std::filesystem::path dir_;
  std::filesystem::path binary_;
  std::function<std::vector<std::string>(uint16_t)> launcher_;
  std::vector<std::string> args_;
  std::map<std::string, std::string> env_;
  bool listen_;
  uint16_t port_ = 0;
  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = -1;
};

}  // namespace shimmercal::testing
