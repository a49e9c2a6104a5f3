#pragma once
// EmulatorHost: serves N emulated Shimmers (core/sim ShimmerDevice) over real links - each
// on a pseudo-terminal and/or a TCP port on 127.0.0.1 - paced in real time or as fast as
// the reader consumes, with a line-oriented control channel (stdin and/or a TCP port).
// Runs on the caller's io_context, so the daemon can embed it (`shimmercald --simulate N`);
// all Asio code of the emulator lives in emulator_host.cpp.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/sim/device_profile.hpp"
#include "core/util/error.hpp"

namespace boost::asio {
class io_context;
}

namespace shimmercal::simhost {

struct EmulatorOptions {
  std::vector<sim::DeviceProfile> devices;
  bool pty = true;                         // one pseudo-terminal per device
  std::string pty_dir;                     // if set: stable symlinks DIR/shimmer-<i> to the pty
  std::optional<uint16_t> tcp_base_port;   // device i listens on base + i (0: any free port)
  std::optional<uint16_t> control_port;    // control commands over TCP (0: any free port)
  bool control_stdin = false;              // control commands on stdin, replies on stdout
  bool fast = false;                       // stream as fast as the reader consumes
  double tick_s = 0.002;                   // real-time pacing period
};

struct DeviceEndpoint {
  int index = 0;
  std::string profile;
  std::string firmware;  // "LogAndStream 0.16.0"
  std::string mac;
  std::string bt_name;   // advertised radio name, e.g. "Shimmer3-3E36"
  std::string pty;       // slave path, e.g. /dev/pts/4 (empty without --pty)
  std::string pty_link;  // stable symlink (empty without a pty directory)
  std::optional<uint16_t> tcp_port;
};

class EmulatorHost {
 public:
  static Result<std::unique_ptr<EmulatorHost>> create(boost::asio::io_context& io, EmulatorOptions options);
  ~EmulatorHost();
  EmulatorHost(const EmulatorHost&) = delete;
  EmulatorHost& operator=(const EmulatorHost&) = delete;

  std::vector<DeviceEndpoint> endpoints() const;
  std::optional<uint16_t> control_port() const;

  // Starts pacing, the links and the control channel.
  void start();
  // Closes every link and listener; the io_context then runs out of work.
  void stop();
  // Called after a `quit` command has been answered.
  void on_quit(std::function<void()> handler);

  // Executes one control line; `reply` receives one JSON line (at once, or later for
  // wait-idle). Used by the stdin and TCP control channels, and by an embedding daemon.
  void execute(const std::string& line, std::function<void(std::string)> reply);

 private:
  struct Impl;
  explicit EmulatorHost(std::unique_ptr<Impl> impl);
  void start_on_strand();
  std::unique_ptr<Impl> impl_;
};

// Runs a host on its own io_context until a `quit` command, SIGINT or SIGTERM (what
// shimmer-sim does); `on_ready` is called once every link is open.
Result<void> run_standalone(EmulatorOptions options, const std::function<void(const EmulatorHost&)>& on_ready);

}  // namespace shimmercal::simhost
