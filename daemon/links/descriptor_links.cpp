// TtyLink and SerialLink: a tty file descriptor driven by asio::posix::stream_descriptor.
// TtyLink opens and configures the tty itself (termios); SerialLink lets libserialport open
// and configure it and only borrows the descriptor.
#include <boost/asio/posix/stream_descriptor.hpp>
#include <fcntl.h>
#include <fmt/format.h>
#include <libserialport.h>
#include <sys/file.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdlib>

#include "daemon/links/link_error.hpp"
#include "daemon/links/stream_link.hpp"

namespace shimmercal::links::detail {
namespace {

using boost::asio::posix::stream_descriptor;

constexpr int kShimmerBaudRate = 115200;  // protocol.md §13: hosts open 115200 8N1

class UniqueFd {
 public:
  explicit UniqueFd(int fd) : fd_(fd) {}
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  UniqueFd(UniqueFd&& other) noexcept : fd_(other.release()) {}
  UniqueFd& operator=(UniqueFd&& other) noexcept {
    if (this != &other) {
      if (fd_ >= 0) ::close(fd_);
      fd_ = other.release();
    }
    return *this;
  }
  ~UniqueFd() {
    if (fd_ >= 0) ::close(fd_);
  }
  int get() const { return fd_; }
  int release() { return std::exchange(fd_, -1); }

 private:
  int fd_;
};

// One program at a time per port: libserialport 0.1.1 does not lock, and TIOCEXCL does not
// stop root. flock() does, and other serial tools honour it.
Result<void> lock_exclusive(int fd, LinkKind kind, const std::string& path) {
  if (::flock(fd, LOCK_EX | LOCK_NB) == 0) return {};
  if (errno == EWOULDBLOCK) return busy_error(kind, path);
  return errno_error(errno, kind, path);
}

// Raw 8N1 at 115200, no flow control of either kind: XON/XOFF (0x11/0x13), CR/LF and 0xFF
// are data in the Shimmer protocol.
Result<void> configure_raw(int fd, const std::string& path) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) return errno_error(errno, LinkKind::Tty, path);
  ::cfmakeraw(&tio);
  tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS);
  tio.c_cflag |= CS8 | CLOCAL | CREAD;
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  ::cfsetispeed(&tio, B115200);
  ::cfsetospeed(&tio, B115200);
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) return errno_error(errno, LinkKind::Tty, path);
  return {};
}

// libserialport leaves VMIN=0 for its own polling reads; then a tty read with no data returns
// 0 even on a non-blocking fd, which Asio (rightly) reports as end of file. VMIN=1 makes an
// empty non-blocking read fail with EAGAIN, so the reactor waits for data instead.
Result<void> wait_for_one_byte(int fd, LinkKind kind, const std::string& path) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) return errno_error(errno, kind, path);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) return errno_error(errno, kind, path);
  return {};
}

class TtyLink final : public StreamLink<stream_descriptor> {
 public:
  TtyLink(std::string path, stream_descriptor descriptor)
      : StreamLink(LinkKind::Tty, std::move(path), std::move(descriptor)) {}
};

class SerialLink final : public StreamLink<stream_descriptor> {
 public:
  SerialLink(std::string path, stream_descriptor descriptor, sp_port* port, UniqueFd lock)
      : StreamLink(LinkKind::Serial, std::move(path), std::move(descriptor)), port_(port), lock_(std::move(lock)) {}
  ~SerialLink() override { release_port(); }

  bool is_open() const override { return port_ != nullptr; }
  void close() override { release_port(); }

 private:
  // The link lets go of the fd before sp_close closes it.
  void release_port() {
    if (port_ == nullptr) return;
    forget_descriptor();
    sp_close(port_);
    sp_free_port(port_);
    port_ = nullptr;
    lock_ = UniqueFd(-1);
  }

  sp_port* port_;
  UniqueFd lock_;  // holds the flock while the port is open
};

// The last libserialport error, read right after the failing call (it is thread-local).
Error last_sp_error(sp_return result, const std::string& path, bool is_pty) {
  const int os_error = sp_last_error_code();
  char* message = sp_last_error_message();
  const std::string os_message = message != nullptr ? message : "";
  sp_free_error_message(message);
  return serial_port_error(result, os_error, os_message, path, is_pty);
}

}  // namespace

OpenResult open_tty(const boost::asio::any_io_executor& executor, const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC));
  if (fd.get() < 0) return errno_error(errno, LinkKind::Tty, path);
  if (::isatty(fd.get()) == 0) {
    return make_error(std::string(codes::kNotASerialPort), fmt::format("{} is not a serial port or terminal", path),
                      "name the serial port, rfcomm or pseudo-terminal the Shimmer is on, e.g. /dev/rfcomm0 or "
                      "/dev/pts/3");
  }
  if (auto locked = lock_exclusive(fd.get(), LinkKind::Tty, path); !locked) return locked.error();
  if (auto configured = configure_raw(fd.get(), path); !configured) return configured.error();
  stream_descriptor descriptor(executor);
  boost::system::error_code ec;
  descriptor.assign(fd.get(), ec);
  if (ec) return link_error(ec, LinkKind::Tty, path);
  fd.release();
  return std::unique_ptr<Link>(std::make_unique<TtyLink>(path, std::move(descriptor)));
}

OpenResult open_serial(const boost::asio::any_io_executor& executor, const std::string& path) {
  // libserialport 0.1.1 rejects symlinks such as /dev/serial/by-id/...: hand it the real name.
  char resolved[PATH_MAX];
  if (::realpath(path.c_str(), resolved) == nullptr) return errno_error(errno, LinkKind::Serial, path);
  const std::string device = resolved;

  // Lock on a descriptor of our own before sp_open: sp_open reconfigures the tty, and termios
  // settings belong to the device, so a refused second open must not get that far.
  UniqueFd lock(::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC));
  if (lock.get() < 0) return errno_error(errno, LinkKind::Serial, path);
  if (auto locked = lock_exclusive(lock.get(), LinkKind::Serial, path); !locked) return locked.error();
  // Not a terminal (/dev/null, /dev/zero): libserialport would only say "No such file".
  if (::isatty(lock.get()) == 0) {
    return make_error(std::string(codes::kNotASerialPort), fmt::format("{} is not a serial port or terminal", path),
                      "name the serial port, rfcomm or pseudo-terminal the Shimmer is on, e.g. /dev/rfcomm0 "
                      "(devices.scan lists them)");
  }

  sp_port* raw_port = nullptr;
  if (const sp_return r = sp_get_port_by_name(device.c_str(), &raw_port); r != SP_OK) {
    return last_sp_error(r, path, is_pseudo_terminal(device));
  }
  std::unique_ptr<sp_port, decltype(&sp_free_port)> port(raw_port, &sp_free_port);
  if (const sp_return r = sp_open(port.get(), SP_MODE_READ_WRITE); r != SP_OK) {
    return last_sp_error(r, path, is_pseudo_terminal(device));
  }
  const auto fail = [&](sp_return r) {
    Error e = last_sp_error(r, path, false);
    sp_close(port.get());
    return OpenResult(std::move(e));
  };
  if (const sp_return r = sp_set_baudrate(port.get(), kShimmerBaudRate); r != SP_OK) return fail(r);
  if (const sp_return r = sp_set_bits(port.get(), 8); r != SP_OK) return fail(r);
  if (const sp_return r = sp_set_parity(port.get(), SP_PARITY_NONE); r != SP_OK) return fail(r);
  if (const sp_return r = sp_set_stopbits(port.get(), 1); r != SP_OK) return fail(r);
  if (const sp_return r = sp_set_flowcontrol(port.get(), SP_FLOWCONTROL_NONE); r != SP_OK) return fail(r);
  int fd = -1;
  if (const sp_return r = sp_get_port_handle(port.get(), &fd); r != SP_OK) return fail(r);
  if (auto waiting = wait_for_one_byte(fd, LinkKind::Serial, path); !waiting) {
    sp_close(port.get());
    return waiting.error();
  }
  stream_descriptor descriptor(executor);
  boost::system::error_code ec;
  descriptor.assign(fd, ec);
  if (ec) {
    sp_close(port.get());
    return link_error(ec, LinkKind::Serial, path);
  }
  return std::unique_ptr<Link>(
      std::make_unique<SerialLink>(path, std::move(descriptor), port.release(), std::move(lock)));
}

}  // namespace shimmercal::links::detail
