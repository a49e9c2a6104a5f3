#pragma once
// The emulator's control channel (docs/emulator.md) over TCP on 127.0.0.1, for tests and the
// load program: one command line, one JSON reply line; every wait is bounded.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

namespace shimmercal::testing {

// The emulator's control channel over TCP: one command line, one JSON reply line.
class ControlClient {
 public:
  explicit ControlClient(uint16_t port) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < deadline) {
      fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      a.sin_port = htons(port);
      if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) return;
      ::close(fd_);
      fd_ = -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  ~ControlClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  // A `wait-idle` replies when the motion is done: give it a timeout of the motion's length.
  nlohmann::json command(const std::string& line, std::chrono::milliseconds timeout = std::chrono::seconds(5)) {
    const std::string l = line + "\n";
    if (fd_ < 0 || ::send(fd_, l.data(), l.size(), MSG_NOSIGNAL) != ssize_t(l.size())) return nullptr;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (auto nl = buffer_.find('\n'); nl != std::string::npos) {
        const std::string reply = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return nlohmann::json::parse(reply, nullptr, false);
      }
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 200) <= 0) continue;
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return nullptr;
      buffer_.append(buf, std::size_t(n));
    }
    return nullptr;
  }

 private:
  int fd_ = -1;
  std::string buffer_;
};

}  // namespace shimmercal::testing
