#pragma once
// A private Mosquitto broker for the lab tests: a free loopback port, its own config, password
// and ACL files in a temporary directory (never the system's broker), stop / restart on the
// same port, SIGSTOP / SIGCONT. Everything bounded in time. available() is false when the
// mosquitto binaries are not installed (scripts/setup installs them): tests then skip.
#include <pwd.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon_process.hpp"

extern char** environ;

namespace shimmercal::testing {

inline std::filesystem::path find_program(const std::string& name) {
  std::string path = std::getenv("PATH") ? std::getenv("PATH") : "";
  path += ":/usr/sbin:/usr/bin:/sbin";
  std::size_t start = 0;
  while (start <= path.size()) {
    const auto colon = path.find(':', start);
    const std::string dir = path.substr(start, colon == std::string::npos ? std::string::npos : colon - start);
    if (!dir.empty() && ::access((std::filesystem::path(dir) / name).c_str(), X_OK) == 0)
      return std::filesystem::path(dir) / name;
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  return {};
}

struct BrokerUser {
  std::string name;
  std::string password;
};

class MosquittoProcess {
 public:
  // `acl`: the ACL file's text (empty: every client may do everything).
  MosquittoProcess(std::vector<BrokerUser> users, std::string acl)
      : dir_(make_temp_dir("mosquitto")), users_(std::move(users)), acl_(std::move(acl)) {}
  ~MosquittoProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGCONT);
      ::kill(pid_, SIGKILL);
      int st = 0;
      ::waitpid(pid_, &st, 0);
    }
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }

  // TLS on the listener with a CA and a server certificate for 127.0.0.1 made by openssl here
  // (call before start()); ca_file() is what clients verify the broker with.
  bool use_tls() {
    const std::string d = dir_.string();
    std::ofstream(dir_ / "san.ext") << "subjectAltName=IP:127.0.0.1\n";
    const std::string openssl = find_program("openssl").string();
    if (openssl.empty()) return false;
    const std::string q = " >/dev/null 2>&1";
    for (const std::string& cmd :
         {openssl + " req -x509 -newkey rsa:2048 -nodes -keyout " + d + "/ca.key -out " + d + "/ca.pem -days 2 -subj /CN=lab-test-ca" + q,
          openssl + " req -newkey rsa:2048 -nodes -keyout " + d + "/server.key -out " + d + "/server.csr -subj /CN=127.0.0.1" + q,
          openssl + " x509 -req -in " + d + "/server.csr -CA " + d + "/ca.pem -CAkey " + d + "/ca.key -CAcreateserial -out " +
              d + "/server.pem -days 2 -extfile " + d + "/san.ext" + q}) {
      if (std::system(cmd.c_str()) != 0) return false;
    }
    tls_ = true;
    return true;
  }
  std::string ca_file() const { return (dir_ / "ca.pem").string(); }

  static bool available() { return !find_program("mosquitto").empty() && !find_program("mosquitto_passwd").empty(); }

  // Writes the files (once) and starts the broker; true once its port accepts connections.
  bool start() {
    // The port is held until the broker listens (the first start picks it, a restart holds the
    // same one again).
    const PortReservation reserved(port_);
    if (port_ == 0) {
      port_ = reserved.port();
      if (port_ == 0 || !write_files()) return false;
    }
    const std::string bin = find_program("mosquitto").string();
    const std::string conf = (dir_ / "mosquitto.conf").string();
    const std::string log = (dir_ / "mosquitto.log").string();
    std::vector<std::string> argv = {bin, "-c", conf};
    std::vector<char*> cargv;
    for (auto& a : argv) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    const int rc = posix_spawn(&pid_, bin.c_str(), &actions, nullptr, cargv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) return false;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      int st = 0;
      if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        return false;
      }
      if (accepts()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  // SIGTERM and wait (the port is free again afterwards).
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGCONT);
    ::kill(pid_, SIGTERM);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
  }
  void pause() const { ::kill(pid_, SIGSTOP); }
  void resume() const { ::kill(pid_, SIGCONT); }

  uint16_t port() const { return port_; }
  std::string url() const { return (tls_ ? "mqtts://127.0.0.1:" : "mqtt://127.0.0.1:") + std::to_string(port_); }
  std::string log() const { return read_text(dir_ / "mosquitto.log"); }
  // A credentials file for `user` (username line, password line), mode 0600.
  std::string credentials_file(const BrokerUser& user) const {
    const auto path = dir_ / ("credentials-" + user.name);
    std::ofstream(path) << user.name << "\n" << user.password << "\n";
    std::filesystem::permissions(path, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
    return path.string();
  }
  const std::filesystem::path& dir() const { return dir_; }

 private:
  bool write_files() {
    const auto password_file = dir_ / "passwd";
    bool first = true;
    for (const auto& u : users_) {
      const std::string cmd = find_program("mosquitto_passwd").string() + " -b " + (first ? "-c " : "") + password_file.string() +
                              " " + u.name + " " + u.password + " >/dev/null 2>&1";
      if (std::system(cmd.c_str()) != 0) return false;
      first = false;
    }
    std::ofstream conf(dir_ / "mosquitto.conf");
    conf << "listener " << port_ << " 127.0.0.1\n"
         << "allow_anonymous true\n"
         << "persistence false\n"
         // A lab broker wants it too (docs/lab.md): without it a response written right after
         // a PUBACK waits for the requester's delayed ACK, about 40 ms a call.
         << "set_tcp_nodelay true\n"
         << "log_dest stderr\n"
         << "log_type error\nlog_type warning\nlog_type notice\nlog_type information\n";
    // Run as ourselves: the files are in a private temporary directory.
    if (const struct passwd* pw = ::getpwuid(::getuid())) conf << "user " << pw->pw_name << "\n";
    if (tls_) {
      conf << "cafile " << (dir_ / "ca.pem").string() << "\ncertfile " << (dir_ / "server.pem").string()
           << "\nkeyfile " << (dir_ / "server.key").string() << "\n";
    }
    if (!users_.empty()) conf << "password_file " << password_file.string() << "\n";
    if (!acl_.empty()) {
      std::ofstream(dir_ / "acl") << acl_;
      conf << "acl_file " << (dir_ / "acl").string() << "\n";
    }
    return bool(conf);
  }

  bool accepts() const {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port_);
    const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    ::close(fd);
    return ok;
  }

  std::filesystem::path dir_;
  std::vector<BrokerUser> users_;
  std::string acl_;
  bool tls_ = false;
  uint16_t port_ = 0;
  pid_t pid_ = -1;
};

}  // namespace shimmercal::testing
