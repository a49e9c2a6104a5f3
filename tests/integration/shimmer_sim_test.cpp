// The real shimmer-sim executable on real links: a pseudo-terminal and TCP on 127.0.0.1,
// driven by hand-written command bytes; the control channel moves a device and drops a
// link. Every wait is bounded.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

extern char** environ;

#include "sim_process.hpp"

namespace {

using shimmercal::testing::SimProcess;

using Bytes = std::vector<uint8_t>;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr int kTimeoutMs = 5000;

// Reads until `n` bytes arrived or the timeout passed.
Bytes read_bytes(int fd, std::size_t n, int timeout_ms = kTimeoutMs) {
  Bytes out;
  const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
  while (out.size() < n) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
    if (left <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, int(left)) <= 0) continue;
    uint8_t buf[4096];
    const ssize_t r = ::read(fd, buf, std::min(sizeof buf, n - out.size()));
    if (r <= 0) break;
    out.insert(out.end(), buf, buf + r);
  }
  return out;
}

// Reads for `ms` milliseconds; `eof` tells whether the peer closed.
Bytes read_for(int fd, int ms, bool* eof = nullptr) {
  Bytes out;
  const auto end = Clock::now() + std::chrono::milliseconds(ms);
  if (eof) *eof = false;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
    if (left <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, int(left)) <= 0) continue;
    uint8_t buf[4096];
    const ssize_t r = ::read(fd, buf, sizeof buf);
    if (r <= 0) {
      if (eof) *eof = true;
      break;
    }
    out.insert(out.end(), buf, buf + r);
  }
  return out;
}

void send(int fd, const Bytes& b) { ASSERT_EQ(::write(fd, b.data(), b.size()), ssize_t(b.size())); }

int open_pty(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY);
  if (fd < 0) return fd;
  termios t{};
  ::tcgetattr(fd, &t);
  ::cfmakeraw(&t);
  ::tcsetattr(fd, TCSANOW, &t);
  return fd;
}

int connect_tcp(uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Mean of channel `index` of Shimmer3 BtStream packets (0x00, u16 timestamp, u16 LE values).
// A read may start inside a packet (TCP need not keep write boundaries): the first packet
// is where three headers in a row line up.
double mean_u16(const Bytes& stream, std::size_t n_channels, std::size_t index, std::size_t* packets) {
  const std::size_t size = 3 + 2 * n_channels;
  std::size_t start = 0;
  while (start + 3 * size <= stream.size() &&
         !(stream[start] == 0 && stream[start + size] == 0 && stream[start + 2 * size] == 0))
    ++start;
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t at = start; at + size <= stream.size() && stream[at] == 0x00; at += size, ++n)
    sum += double(stream[at + 3 + 2 * index] | (stream[at + 4 + 2 * index] << 8));
  *packets = n;
  return n ? sum / double(n) : 0.0;
}

TEST(ShimmerSim, PtyAndTcpLinksControlAndDrop) {
  const std::string dir = ::testing::TempDir() + "shimmer-sim-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  SimProcess sim({"--devices", "2", "--profile", "shimmer3-ls016", "--profile", "shimmer3-bts07", "--pty", "--pty-dir",
                  dir, "--tcp-base-port", "0", "--seed", "5"});
  ASSERT_TRUE(sim.running());
  json dev[2];
  for (auto& d : dev) {
    const std::string line = sim.read_line();
    ASSERT_FALSE(line.empty());
    d = json::parse(line);
  }
  const json ready = json::parse(sim.read_line());
  ASSERT_TRUE(ready["ready"].get<bool>());
  EXPECT_EQ(dev[0]["profile"], "shimmer3-ls016");
  EXPECT_EQ(dev[1]["firmware"], "BtStream 0.7.0");
  ASSERT_TRUE(dev[0]["pty"].is_string());
  ASSERT_TRUE(dev[1]["tcpPort"].is_number());

  // Device 0 over its pseudo-terminal (through the stable link).
  const int pty = open_pty(dev[0]["ptyLink"].get<std::string>());
  ASSERT_GE(pty, 0);
  send(pty, {0x3F});
  EXPECT_EQ(read_bytes(pty, 3), (Bytes{0xFF, 0x25, 0x03}));
  send(pty, {0x2E});
  EXPECT_EQ(read_bytes(pty, 8), (Bytes{0xFF, 0x2F, 0x03, 0x00, 0x00, 0x00, 0x10, 0x00}));

  // Device 1 over TCP: LN accel only at 51.2 Hz, stream for a second.
  const int tcp = connect_tcp(dev[1]["tcpPort"].get<uint16_t>());
  ASSERT_GE(tcp, 0);
  send(tcp, {0x08, 0x80, 0x00, 0x00});
  EXPECT_EQ(read_bytes(tcp, 1), Bytes{0xFF});
  send(tcp, {0x01});
  EXPECT_EQ(read_bytes(tcp, 13), (Bytes{0xFF, 0x02, 0x80, 0x02, 0x50, 0x9B, 0x39, 0x00, 0x03, 0x01, 0x00, 0x01, 0x02}));
  // A second client is refused while the first holds the link.
  const int second = connect_tcp(dev[1]["tcpPort"].get<uint16_t>());
  bool second_eof = false;
  if (second >= 0) {
    read_for(second, 300, &second_eof);
    ::close(second);
  }
  EXPECT_TRUE(second >= 0 && second_eof);

  send(tcp, {0x07});
  Bytes z_up = read_for(tcp, 1200);
  ASSERT_FALSE(z_up.empty());
  ASSERT_EQ(z_up[0], 0xFF);  // the START ACK
  z_up.erase(z_up.begin());
  std::size_t n_up = 0;
  const double mean_up = mean_u16(z_up, 3, 2, &n_up);
  EXPECT_GT(n_up, 40u);

  // Move device 1 so its z axis points down; its LN accel z mean must follow K R x + b.
  EXPECT_TRUE(sim.command("face 1 z- 0 0.3")["ok"].get<bool>());
  EXPECT_TRUE(sim.command("wait-idle 1")["idle"].get<bool>());
  read_for(tcp, 200);  // packets from during the move
  const Bytes z_down = read_for(tcp, 1200);
  std::size_t n_down = 0;
  const double mean_down = mean_u16(z_down, 3, 2, &n_down);
  EXPECT_GT(n_down, 40u);
  const json truth = sim.command("truth 1");
  const json& ln = truth["sensors"]["lnAccel"]["ranges"][0];
  const double g = truth["environment"]["gravity_mps2"].get<double>();
  // Row z of K R applied to gravity along -z (z down) and +z (z up).
  const double kr_zz = ln["sensitivity"][2].get<double>() * ln["alignment"][2][2].get<double>();
  const double b_z = ln["offset"][2].get<double>();
  EXPECT_NEAR(mean_up, b_z + kr_zz * g, 2.0);
  EXPECT_NEAR(mean_down, b_z - kr_zz * g, 2.0);

  // Dropping device 1's link: the TCP client reads EOF.
  EXPECT_TRUE(sim.command("fault 1 drop")["ok"].get<bool>());
  bool eof = false;
  read_for(tcp, 2000, &eof);
  EXPECT_TRUE(eof);
  ::close(tcp);
  // ... and a reconnect finds the device idle with its memory intact.
  const int again = connect_tcp(dev[1]["tcpPort"].get<uint16_t>());
  ASSERT_GE(again, 0);
  send(again, {0x01});
  EXPECT_EQ(read_bytes(again, 13), (Bytes{0xFF, 0x02, 0x80, 0x02, 0x50, 0x9B, 0x39, 0x00, 0x03, 0x01, 0x00, 0x01, 0x02}));
  ::close(again);

  // Dropping the pty link hangs the pty up; the symlink then leads to a fresh one.
  const json dropped = sim.command("fault 0 drop");
  EXPECT_TRUE(dropped["ok"].get<bool>());
  bool pty_eof = false;
  read_for(pty, 2000, &pty_eof);
  EXPECT_TRUE(pty_eof);
  ::close(pty);
  const int pty2 = open_pty(dev[0]["ptyLink"].get<std::string>());
  ASSERT_GE(pty2, 0);
  send(pty2, {0x3F});
  EXPECT_EQ(read_bytes(pty2, 3), (Bytes{0xFF, 0x25, 0x03}));
  ::close(pty2);

  const json list = sim.command("list");
  ASSERT_EQ(list["devices"].size(), 2u);
  EXPECT_EQ(list["devices"][0]["pty"], dropped["pty"]);
  EXPECT_FALSE(sim.command("fly 1")["ok"].get<bool>());
  EXPECT_TRUE(sim.command("quit")["quit"].get<bool>());
  EXPECT_EQ(sim.wait_exit(kTimeoutMs), 0);
  EXPECT_FALSE(std::filesystem::exists(dir + "/shimmer-0"));
  std::filesystem::remove_all(dir);
}

TEST(ShimmerSim, FastModeStreamsFasterThanRealTime) {
  SimProcess sim({"--devices", "1", "--profile", "shimmer3-ls016", "--tcp-base-port", "0", "--fast", "--seed", "2",
                  "--control-port", "0"});
  ASSERT_TRUE(sim.running());
  const json dev = json::parse(sim.read_line());
  const json ready = json::parse(sim.read_line());
  ASSERT_TRUE(ready["ready"].get<bool>());
  ASSERT_TRUE(ready["controlPort"].is_number());
  EXPECT_TRUE(dev["pty"].is_null());  // TCP only
  const int tcp = connect_tcp(dev["tcpPort"].get<uint16_t>());
  ASSERT_GE(tcp, 0);
  send(tcp, {0x07});
  const auto t0 = Clock::now();
  const Bytes stream = read_bytes(tcp, 1 + 24 * 5120, 10000);  // 100 s of default packets
  const double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_EQ(stream.size(), 1u + 24u * 5120u);
  EXPECT_LT(elapsed, 20.0);
  // Timestamps still advance by exactly one period per packet.
  for (std::size_t at = 1; at + 2 * 24 <= stream.size(); at += 24) {
    ASSERT_EQ(stream[at], 0x00);
    const uint32_t t1 = uint32_t(stream[at + 1] | (stream[at + 2] << 8) | (stream[at + 3] << 16));
    const uint32_t t2 = uint32_t(stream[at + 25] | (stream[at + 26] << 8) | (stream[at + 27] << 16));
    ASSERT_EQ((t2 - t1) & 0xFFFFFF, 640u);
  }
  // The control port answers like stdin does.
  const int control = connect_tcp(ready["controlPort"].get<uint16_t>());
  ASSERT_GE(control, 0);
  const std::string list = "list\n";
  ASSERT_EQ(::write(control, list.data(), list.size()), ssize_t(list.size()));
  std::string reply;
  for (const auto end = Clock::now() + std::chrono::milliseconds(kTimeoutMs);
       reply.find('\n') == std::string::npos && Clock::now() < end;) {
    const Bytes b = read_for(control, 100);
    reply.append(b.begin(), b.end());
  }
  ASSERT_NE(reply.find('\n'), std::string::npos);
  const json l = json::parse(reply.substr(0, reply.find('\n')));
  EXPECT_TRUE(l["devices"][0]["streaming"].get<bool>());
  EXPECT_EQ(l["devices"][0]["link"], "tcp");
  // Commands sent in one go (a reply queued behind another, a wait-idle answered later by
  // the motion's end): one reply line per command, in order, each a whole JSON object. The
  // stream is closed first: a fast device whose reader stops reading stops its clock too.
  ::close(tcp);
  const std::string batch = "face 0 x+ 0 0.2\nwait-idle 0\nlist\nhelp\nface 0 z+ 0 0.1\nwait-idle 0\nlist\n";
  ASSERT_EQ(::write(control, batch.data(), batch.size()), ssize_t(batch.size()));
  reply.erase(0, reply.find('\n') + 1);
  for (const auto end = Clock::now() + std::chrono::milliseconds(kTimeoutMs);
       std::count(reply.begin(), reply.end(), '\n') < 7 && Clock::now() < end;) {
    const Bytes b = read_for(control, 100);
    reply.append(b.begin(), b.end());
  }
  std::vector<json> replies;
  for (std::size_t at = 0, nl; (nl = reply.find('\n', at)) != std::string::npos; at = nl + 1)
    replies.push_back(json::parse(reply.substr(at, nl - at), nullptr, false));
  ASSERT_EQ(replies.size(), 7u) << reply;
  for (const auto& r : replies) EXPECT_TRUE(r.is_object() && r.value("ok", false)) << reply;
  EXPECT_TRUE(replies[1].value("idle", false)) << reply;
  EXPECT_TRUE(replies[2].contains("devices")) << reply;
  EXPECT_TRUE(replies[3].contains("help")) << reply;
  EXPECT_TRUE(replies[5].value("idle", false)) << reply;
  ::close(control);
  EXPECT_TRUE(sim.command("quit")["ok"].get<bool>());
  EXPECT_EQ(sim.wait_exit(kTimeoutMs), 0);
}

}  // namespace
