// Links against real peers: pseudo-terminal pairs, loopback TCP, the host's Bluetooth stack
// (or its absence), libserialport, and a private D-Bus with python-dbusmock's BlueZ.
#include <gtest/gtest.h>

#include <boost/asio/bind_cancellation_slot.hpp>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/cancellation_signal.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/write.hpp>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <numeric>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "daemon/links/link.hpp"
#include "daemon/links/link_error.hpp"
#include "daemon/links/scan.hpp"

extern char** environ;

namespace shimmercal::links {
namespace {

using namespace std::chrono_literals;
using boost::asio::ip::tcp;
using Bytes = std::vector<uint8_t>;

// ---------------------------------------------------------------------------------------------
// Helpers

// Runs `io` until `done()` or `limit` elapses.
template <class Predicate>
bool run_until(boost::asio::io_context& io, Predicate done, std::chrono::milliseconds limit = 5s) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    io.restart();
    io.run_for(5ms);
  }
  return done();
}

protocol::DeviceUri uri(std::string_view text) {
  auto parsed = protocol::parse_device_uri(text);
  EXPECT_TRUE(parsed.ok()) << text;
  return parsed.ok() ? *parsed : protocol::DeviceUri{};
}

OpenResult open_link(boost::asio::io_context& io, std::string_view text, std::chrono::milliseconds timeout = 2s) {
  auto result = std::make_shared<std::optional<OpenResult>>();
  async_open_link(io.get_executor(), uri(text), timeout, [result](OpenResult r) { result->emplace(std::move(r)); });
  EXPECT_TRUE(run_until(io, [&] { return result->has_value(); }, timeout + 3s)) << "open did not complete: " << text;
  if (!result->has_value()) return make_error("testTimeout", "the open did not complete");
  return std::move(**result);
}

std::unique_ptr<Link> open_ok(boost::asio::io_context& io, std::string_view text) {
  auto link = open_link(io, text);
  EXPECT_TRUE(link.ok()) << text << ": " << (link.ok() ? "" : link.error().code + ": " + link.error().message);
  return link.ok() ? std::move(*link) : nullptr;
}

Error open_error(boost::asio::io_context& io, std::string_view text, std::chrono::milliseconds timeout = 2s) {
  auto link = open_link(io, text, timeout);
  EXPECT_FALSE(link.ok()) << text << " opened";
  return link.ok() ? Error{} : link.error();
}

// Reads continuously from a link into shared state until an error ends the loop.
struct ReadState {
  Bytes bytes;
  std::optional<boost::system::error_code> error;
  std::array<uint8_t, 64> chunk{};
};

void read_forever(Link& link, const std::shared_ptr<ReadState>& state) {
  link.async_read_some(boost::asio::buffer(state->chunk), [&link, state](const boost::system::error_code& ec,
                                                                         std::size_t n) {
    if (ec) {
      state->error = ec;
      return;
    }
    state->bytes.insert(state->bytes.end(), state->chunk.begin(), state->chunk.begin() + static_cast<long>(n));
    read_forever(link, state);
  });
}

boost::system::error_code write_all(boost::asio::io_context& io, Link& link, const Bytes& bytes) {
  auto data = std::make_shared<Bytes>(bytes);
  auto done = std::make_shared<std::optional<boost::system::error_code>>();
  link.async_write(boost::asio::buffer(*data), [data, done](const boost::system::error_code& ec, std::size_t n) {
    EXPECT_TRUE(ec || n == data->size());
    *done = ec;
  });
  EXPECT_TRUE(run_until(io, [&] { return done->has_value(); }));
  return done->value_or(boost::asio::error::timed_out);
}

// One read: what it returned, or its error.
Result<Bytes> read_once(boost::asio::io_context& io, Link& link) {
  auto chunk = std::make_shared<std::array<uint8_t, 512>>();
  auto done = std::make_shared<std::optional<std::pair<boost::system::error_code, std::size_t>>>();
  link.async_read_some(boost::asio::buffer(*chunk), [chunk, done](const boost::system::error_code& ec, std::size_t n) {
    done->emplace(ec, n);
  });
  if (!run_until(io, [&] { return done->has_value(); })) return make_error("testTimeout", "the read did not complete");
  if ((*done)->first) return make_error("readFailed", (*done)->first.message());
  return Bytes(chunk->begin(), chunk->begin() + static_cast<long>((*done)->second));
}

// Reads `count` bytes as the device connection paces them: the link is unwatched between
// reads. Fewer bytes when a read fails.
Bytes read_paced(boost::asio::io_context& io, Link& link, std::size_t count) {
  Bytes got;
  while (got.size() < count) {
    auto more = read_once(io, link);
    EXPECT_TRUE(more.ok()) << more.error().message;
    if (!more.ok()) break;
    got.insert(got.end(), more->begin(), more->end());
    link.unwatch();
  }
  return got;
}

// Every byte value, so framing bytes (0x0A, 0x0D, XON 0x11, XOFF 0x13, 0xFF) are covered.
Bytes all_byte_values() {
  Bytes b(256);
  std::iota(b.begin(), b.end(), uint8_t{0});
  return b;
}

// The emulator's side of a pseudo-terminal: the master.
class PtyPeer {
 public:
  PtyPeer() {
    master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
    if (master_ < 0 || ::grantpt(master_) != 0 || ::unlockpt(master_) != 0) {
      ADD_FAILURE() << "cannot create a pseudo-terminal";
      return;
    }
    char name[128];
    if (::ptsname_r(master_, name, sizeof name) == 0) slave_path_ = name;
  }
  ~PtyPeer() { close(); }
  PtyPeer(const PtyPeer&) = delete;
  PtyPeer& operator=(const PtyPeer&) = delete;

  const std::string& slave_path() const { return slave_path_; }

  void write(const Bytes& bytes) const {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(master_, bytes.data() + done, bytes.size() - done);
      ASSERT_GT(n, 0) << "write to pty master failed";
      done += static_cast<std::size_t>(n);
    }
  }

  Bytes read(std::size_t count, std::chrono::milliseconds limit = 3s) const {
    Bytes out;
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (out.size() < count && std::chrono::steady_clock::now() < deadline) {
      pollfd p{master_, POLLIN, 0};
      if (::poll(&p, 1, 20) <= 0) continue;
      uint8_t buf[256];
      const ssize_t n = ::read(master_, buf, std::min(sizeof buf, count - out.size()));
      if (n <= 0) break;
      out.insert(out.end(), buf, buf + n);
    }
    return out;
  }

  void close() {
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }

 private:
  int master_ = -1;
  std::string slave_path_;
};

// A temporary directory, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "shimmercal-links-XXXXXX").string();
    if (::mkdtemp(pattern.data()) != nullptr) path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

void write_file(const std::filesystem::path& file, const std::string& text) {
  std::filesystem::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

// ---------------------------------------------------------------------------------------------
// TtyLink over a real pseudo-terminal

TEST(TtyLink, BarePtsPathOpensAsTty) {
  PtyPeer pty;
  EXPECT_EQ(choose_link(uri(pty.slave_path())).value(), LinkKind::Tty);
  boost::asio::io_context io;
  auto link = open_ok(io, pty.slave_path());
  ASSERT_TRUE(link);
  EXPECT_EQ(link->kind(), LinkKind::Tty);
  EXPECT_EQ(link->target(), pty.slave_path());
  EXPECT_EQ(link->describe(), "tty " + pty.slave_path());
  EXPECT_TRUE(link->is_open());
}

TEST(TtyLink, SymlinkToPtsIsStillTty) {
  PtyPeer pty;
  TempDir dir;
  const auto alias = dir.path() / "shimmer0";
  std::filesystem::create_symlink(pty.slave_path(), alias);
  EXPECT_EQ(choose_link(uri(alias.string())).value(), LinkKind::Tty);
}

TEST(TtyLink, BinaryBytesPassUntouchedBothWays) {
  PtyPeer pty;
  boost::asio::io_context io;
  auto link = open_ok(io, pty.slave_path());
  ASSERT_TRUE(link);
  const Bytes bytes = all_byte_values();

  ASSERT_FALSE(write_all(io, *link, bytes));
  EXPECT_EQ(pty.read(bytes.size()), bytes);

  auto state = std::make_shared<ReadState>();
  read_forever(*link, state);
  pty.write(bytes);
  ASSERT_TRUE(run_until(io, [&] { return state->bytes.size() >= bytes.size() || state->error; }));
  EXPECT_EQ(state->bytes, bytes);
  EXPECT_FALSE(state->error);
}

TEST(TtyLink, PeerCloseEndsTheReadWithLinkClosed) {
  PtyPeer pty;
  boost::asio::io_context io;
  auto link = open_ok(io, pty.slave_path());
  ASSERT_TRUE(link);
  auto state = std::make_shared<ReadState>();
  read_forever(*link, state);
  pty.write({0xFF, 0x00});
  ASSERT_TRUE(run_until(io, [&] { return state->bytes.size() == 2; }));
  pty.close();
  ASSERT_TRUE(run_until(io, [&] { return state->error.has_value(); }));
  const Error e = link_error(*state->error, *link);
  EXPECT_EQ(e.code, codes::kLinkClosed);
  EXPECT_EQ(e.message, "the other end of " + pty.slave_path() + " closed");
}

TEST(TtyLink, CloseCancelsAPendingRead) {
  PtyPeer pty;
  boost::asio::io_context io;
  auto link = open_ok(io, pty.slave_path());
  ASSERT_TRUE(link);
  auto state = std::make_shared<ReadState>();
  read_forever(*link, state);
  io.restart();
  io.poll();
  link->close();
  link->close();  // idempotent
  EXPECT_FALSE(link->is_open());
  ASSERT_TRUE(run_until(io, [&] { return state->error.has_value(); }));
  EXPECT_EQ(*state->error, boost::asio::error::operation_aborted);
  EXPECT_EQ(link_error(*state->error, *link).code, codes::kCancelled);
}

// Paced reading takes the link out of the event loop between reads (Link::unwatch): bytes
// that arrive meanwhile wait for the next read, writes still go out, close still closes.
TEST(TtyLink, UnwatchedLinkKeepsArrivingBytesForTheNextRead) {
  PtyPeer pty;
  boost::asio::io_context io;
  auto link = open_ok(io, pty.slave_path());
  ASSERT_TRUE(link);
  pty.write({0x01, 0x02});
  auto first = read_once(io, *link);
  ASSERT_TRUE(first.ok()) << first.error().message;
  EXPECT_EQ(*first, (Bytes{0x01, 0x02}));

  link->unwatch();
  link->unwatch();  // idempotent
  EXPECT_TRUE(link->is_open());
  const Bytes bytes = all_byte_values();
  pty.write(bytes);
  io.restart();
  io.run_for(30ms);
  EXPECT_EQ(read_paced(io, *link, bytes.size()), bytes);

  ASSERT_FALSE(write_all(io, *link, {0x0A, 0xFF}));
  EXPECT_EQ(pty.read(2), (Bytes{0x0A, 0xFF}));

  link->unwatch();
  link->close();
  EXPECT_FALSE(link->is_open());
  auto after = read_once(io, *link);
  EXPECT_FALSE(after.ok());
}

TEST(TtyLink, SecondOpenOfTheSamePtyIsBusy) {
  PtyPeer pty;
  boost::asio::io_context io;
  auto first = open_ok(io, pty.slave_path());
  ASSERT_TRUE(first);
  const Error e = open_error(io, pty.slave_path());
  EXPECT_EQ(e.code, codes::kLinkBusy);
  EXPECT_EQ(e.message, pty.slave_path() + " is already in use by another program");
  first->close();
  EXPECT_TRUE(open_ok(io, pty.slave_path()));  // the lock goes with the link
}

TEST(TtyLink, ForcedTtyOnANonTerminalIsRefused) {
  boost::asio::io_context io;
  const Error e = open_error(io, "tty:///dev/null");
  EXPECT_EQ(e.code, codes::kNotASerialPort);
  EXPECT_EQ(e.message, "/dev/null is not a serial port or terminal");
}

// ---------------------------------------------------------------------------------------------
// Path choice and SerialLink (libserialport)

TEST(ChooseLink, MissingPathIsNoSuchDevice) {
  const Result<LinkKind> kind = choose_link(uri("/dev/ttyUSB-shimmercal-missing"));
  ASSERT_FALSE(kind.ok());
  EXPECT_EQ(kind.error().code, codes::kNoSuchDevice);
  EXPECT_EQ(kind.error().message, "no such device: /dev/ttyUSB-shimmercal-missing");
}

TEST(ChooseLink, RegularFileIsNotASerialPort) {
  TempDir dir;
  write_file(dir.path() / "notes.txt", "x");
  const Result<LinkKind> kind = choose_link(uri((dir.path() / "notes.txt").string()));
  ASSERT_FALSE(kind.ok());
  EXPECT_EQ(kind.error().code, codes::kNotASerialPort);
  EXPECT_NE(kind.error().message.find("is not a device (it is a regular file)"), std::string::npos)
      << kind.error().message;
}

TEST(ChooseLink, OtherCharacterDevicesAreSerial) {
  EXPECT_EQ(choose_link(uri("/dev/null")).value(), LinkKind::Serial);
  EXPECT_EQ(choose_link(uri("tcp://127.0.0.1:1")).value(), LinkKind::Tcp);
  EXPECT_EQ(choose_link(uri("bt://00:06:66:42:24:18")).value(), LinkKind::Rfcomm);
  EXPECT_EQ(choose_link(uri("serial:///dev/pts/0")).value(), LinkKind::Serial);
}

TEST(SerialLink, LibserialportRefusesAPtyWithAClearError) {
  PtyPeer pty;
  boost::asio::io_context io;
  const Error e = open_error(io, "serial://" + pty.slave_path());
  EXPECT_EQ(e.code, codes::kNotASerialPort);
  EXPECT_EQ(e.message, "libserialport cannot open the pseudo-terminal " + pty.slave_path() +
                           " (it finds ports through /sys/class/tty, where pseudo-terminals have no entry)");
  EXPECT_EQ(e.hint, "open it as a plain tty: use the bare path " + pty.slave_path() + " or tty://" +
                        pty.slave_path());
}

TEST(SerialLink, MissingDeviceIsNoSuchDevice) {
  boost::asio::io_context io;
  for (const char* text : {"serial:///dev/ttyUSB-shimmercal-missing", "/dev/ttyUSB-shimmercal-missing"}) {
    const Error e = open_error(io, text);
    EXPECT_EQ(e.code, codes::kNoSuchDevice) << text;
    EXPECT_EQ(e.message, "no such device: /dev/ttyUSB-shimmercal-missing") << text;
  }
}

// A character device that is no terminal is named as such, with no hint to force tty://.
TEST(SerialLink, NonSerialCharacterDeviceIsRefusedBeforeLibserialport) {
  boost::asio::io_context io;
  const Error e = open_error(io, "/dev/null");
  EXPECT_EQ(e.code, codes::kNotASerialPort);
  EXPECT_EQ(e.message, "/dev/null is not a serial port or terminal");
  EXPECT_EQ(e.hint.find("tty://"), std::string::npos) << e.hint;
}

// Opening a real port changes its line settings, so it is opt-in:
// SHIMMERCAL_TEST_SERIAL_PORT=/dev/ttyS0 ctest -R SerialLink
TEST(SerialLink, OpensARealPortWhenOneIsNamed) {
  const char* port = std::getenv("SHIMMERCAL_TEST_SERIAL_PORT");
  if (port == nullptr) GTEST_SKIP() << "set SHIMMERCAL_TEST_SERIAL_PORT to a serial port this test may open";
  boost::asio::io_context io;
  auto link = open_ok(io, std::string("serial://") + port);
  ASSERT_TRUE(link);
  EXPECT_EQ(link->kind(), LinkKind::Serial);
  EXPECT_TRUE(link->is_open());
  const Error busy = open_error(io, std::string("serial://") + port);
  EXPECT_EQ(busy.code, codes::kLinkBusy);
  auto state = std::make_shared<ReadState>();
  read_forever(*link, state);
  io.restart();
  io.poll();
  link->close();
  EXPECT_FALSE(link->is_open());
  ASSERT_TRUE(run_until(io, [&] { return state->error.has_value(); }));
  EXPECT_EQ(*state->error, boost::asio::error::operation_aborted);
  EXPECT_TRUE(open_ok(io, std::string("serial://") + port));  // released cleanly
}

// ---------------------------------------------------------------------------------------------
// TcpLink on loopback

struct TcpPeer {
  explicit TcpPeer(boost::asio::io_context& io) : acceptor(io, tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0)), socket(io) {
    acceptor.async_accept(socket, [this](const boost::system::error_code& ec) { accepted = !ec; });
  }
  std::string uri() const { return "tcp://127.0.0.1:" + std::to_string(acceptor.local_endpoint().port()); }
  tcp::acceptor acceptor;
  tcp::socket socket;
  bool accepted = false;
};

TEST(TcpLink, ConnectsAndCarriesBytesBothWays) {
  boost::asio::io_context io;
  TcpPeer peer(io);
  auto link = open_ok(io, peer.uri());
  ASSERT_TRUE(link);
  ASSERT_TRUE(run_until(io, [&] { return peer.accepted; }));
  EXPECT_EQ(link->kind(), LinkKind::Tcp);
  EXPECT_EQ(link->describe(), "tcp 127.0.0.1:" + std::to_string(peer.acceptor.local_endpoint().port()));

  const Bytes bytes = all_byte_values();
  ASSERT_FALSE(write_all(io, *link, bytes));
  Bytes received(bytes.size());
  boost::system::error_code ec;
  boost::asio::read(peer.socket, boost::asio::buffer(received), ec);
  ASSERT_FALSE(ec);
  EXPECT_EQ(received, bytes);

  auto state = std::make_shared<ReadState>();
  read_forever(*link, state);
  boost::asio::write(peer.socket, boost::asio::buffer(bytes), ec);
  ASSERT_FALSE(ec);
  ASSERT_TRUE(run_until(io, [&] { return state->bytes.size() >= bytes.size() || state->error; }));
  EXPECT_EQ(state->bytes, bytes);

  peer.socket.close();
  ASSERT_TRUE(run_until(io, [&] { return state->error.has_value(); }));
  const Error e = link_error(*state->error, *link);
  EXPECT_EQ(e.code, codes::kLinkClosed);
  EXPECT_EQ(e.message, link->target() + " closed the connection");
}

TEST(TcpLink, UnwatchedLinkKeepsArrivingBytesAndClosesCleanly) {
  boost::asio::io_context io;
  TcpPeer peer(io);
  auto link = open_ok(io, peer.uri());
  ASSERT_TRUE(link);
  ASSERT_TRUE(run_until(io, [&] { return peer.accepted; }));

  link->unwatch();
  EXPECT_TRUE(link->is_open());
  const Bytes bytes = all_byte_values();
  boost::system::error_code ec;
  boost::asio::write(peer.socket, boost::asio::buffer(bytes), ec);
  ASSERT_FALSE(ec);
  io.restart();
  io.run_for(30ms);
  EXPECT_EQ(read_paced(io, *link, bytes.size()), bytes);

  // A write while unwatched, then a close while unwatched: the peer gets both.
  ASSERT_FALSE(write_all(io, *link, {0x20, 0x21, 0x22}));
  Bytes received(3);
  boost::asio::read(peer.socket, boost::asio::buffer(received), ec);
  ASSERT_FALSE(ec);
  EXPECT_EQ(received, (Bytes{0x20, 0x21, 0x22}));
  link->unwatch();
  link->close();
  EXPECT_FALSE(link->is_open());
  std::array<uint8_t, 1> one{};
  boost::asio::read(peer.socket, boost::asio::buffer(one), ec);
  EXPECT_EQ(ec, boost::asio::error::eof);
}

TEST(TcpLink, RefusedPortIsConnectionRefused) {
  boost::asio::io_context io;
  uint16_t port = 0;
  {
    tcp::acceptor probe(io, tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
    port = probe.local_endpoint().port();
  }
  const Error e = open_error(io, "tcp://127.0.0.1:" + std::to_string(port));
  EXPECT_EQ(e.code, codes::kConnectionRefused);
  EXPECT_EQ(e.message, "connection refused by 127.0.0.1:" + std::to_string(port));
  EXPECT_NE(e.hint.find("nothing listens"), std::string::npos);
}

// A listener whose accept queue is full drops new SYNs, so a connect to it hangs: the
// loopback stand-in for a host that does not answer.
class SilentListener {
 public:
  SilentListener() {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof addr;
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), len) != 0 || ::listen(fd_, 0) != 0 ||
        ::getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
      ADD_FAILURE() << "cannot create the listener";
    }
    port_ = ntohs(addr.sin_port);
    for (int& filler : fillers_) {  // these fill the accept queue
      filler = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
      (void)::connect(filler, reinterpret_cast<sockaddr*>(&addr), len);
    }
    std::this_thread::sleep_for(50ms);
  }
  ~SilentListener() {
    for (int filler : fillers_) ::close(filler);
    ::close(fd_);
  }
  std::string uri() const { return "tcp://127.0.0.1:" + std::to_string(port_); }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }

 private:
  int fd_ = -1;
  std::array<int, 3> fillers_{};
  uint16_t port_ = 0;
};

TEST(TcpLink, UnansweredConnectTimesOut) {
  SilentListener silent;
  boost::asio::io_context io;
  const auto started = std::chrono::steady_clock::now();
  const Error e = open_error(io, silent.uri(), 300ms);
  const auto elapsed = std::chrono::steady_clock::now() - started;
  EXPECT_EQ(e.code, codes::kLinkTimeout);
  EXPECT_EQ(e.message, "no connection to " + silent.target() + " within 300 ms");
  EXPECT_GE(elapsed, 300ms);
  EXPECT_LT(elapsed, 2s);
}

TEST(TcpLink, PendingConnectCanBeCancelled) {
  SilentListener silent;
  boost::asio::io_context io;
  boost::asio::cancellation_signal cancel;
  auto result = std::make_shared<std::optional<OpenResult>>();
  async_open_link(io.get_executor(), uri(silent.uri()), 10s,
                  boost::asio::bind_cancellation_slot(cancel.slot(), [result](OpenResult r) { result->emplace(std::move(r)); }));
  run_until(io, [] { return false; }, 100ms);
  EXPECT_FALSE(result->has_value());
  cancel.emit(boost::asio::cancellation_type::terminal);
  ASSERT_TRUE(run_until(io, [&] { return result->has_value(); }, 2s));
  ASSERT_FALSE((*result)->ok());
  EXPECT_EQ((*result)->error().code, codes::kCancelled);
  EXPECT_EQ((*result)->error().message, "opening " + silent.target() + " was cancelled");
}

TEST(TcpLink, CompletesOnTheHandlersStrand) {
  boost::asio::io_context io;
  TcpPeer peer(io);
  auto strand = boost::asio::make_strand(io);
  bool on_strand = false;
  bool done = false;
  async_open_link(io.get_executor(), uri(peer.uri()), 2s, boost::asio::bind_executor(strand, [&](OpenResult r) {
                    on_strand = strand.running_in_this_thread();
                    done = r.ok();
                  }));
  ASSERT_TRUE(run_until(io, [&] { return done; }));
  EXPECT_TRUE(on_strand);
}

// ---------------------------------------------------------------------------------------------
// RfcommLink on this host

bool host_has_af_bluetooth() {
  const int fd = ::socket(AF_BLUETOOTH, SOCK_STREAM, 3 /* BTPROTO_RFCOMM */);
  if (fd < 0) return false;
  ::close(fd);
  return true;
}

TEST(RfcommLink, ReportsWhyItCannotConnect) {
  boost::asio::io_context io;
  const Error e = open_error(io, "bt://00:06:66:42:24:18", 3s);
  if (!host_has_af_bluetooth()) {
    EXPECT_EQ(e.code, codes::kBluetoothUnavailable);
    EXPECT_EQ(e.message, "Bluetooth is not available on this host");
    EXPECT_NE(e.hint.find("AF_BLUETOOTH"), std::string::npos);
  } else {
    // A kernel with Bluetooth: no adapter, nobody at that address, or no answer in time.
    const std::vector<std::string_view> expected = {codes::kBluetoothUnavailable, codes::kHostDown,
                                                    codes::kConnectionRefused, codes::kLinkTimeout,
                                                    codes::kPermissionDenied};
    EXPECT_NE(std::find(expected.begin(), expected.end(), e.code), expected.end()) << e.code << ": " << e.message;
    EXPECT_NE(e.message.find("00:06:66:42:24:18"), std::string::npos) << e.message;
  }
}

// ---------------------------------------------------------------------------------------------
// Discovery

// The BlueZ stand-in: bluez_mock.py on a private system bus, run by an interpreter that has
// python3-dbusmock.
class BusFixture {
 public:
  explicit BusFixture(std::vector<std::string> args) {
    const std::string python = SHIMMERCAL_DBUSMOCK_PYTHON;
    if (python.empty()) {
      ADD_FAILURE() << "no python3 with the dbusmock module was found at configure time: run scripts/setup "
                       "(python3-dbusmock) and configure again";
      return;
    }
    int out_pipe[2];
    int in_pipe[2];
    if (::pipe2(out_pipe, O_CLOEXEC) != 0 || ::pipe2(in_pipe, O_CLOEXEC) != 0) {
      ADD_FAILURE() << "pipe failed";
      return;
    }
    std::vector<std::string> argv_text = {python, std::string(SHIMMERCAL_SOURCE_DIR) + "/tests/integration/bluez_mock.py"};
    argv_text.insert(argv_text.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : argv_text) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, in_pipe[0], STDIN_FILENO);
    posix_spawn_file_actions_adddup2(&actions, out_pipe[1], STDOUT_FILENO);
    const int spawned = ::posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    ::close(in_pipe[0]);
    ::close(out_pipe[1]);
    stdin_ = in_pipe[1];
    stdout_ = out_pipe[0];
    if (spawned != 0) {
      pid_ = -1;
      ADD_FAILURE() << "cannot start " << python;
      return;
    }
    address_ = read_line(20s);
    if (address_.empty()) ADD_FAILURE() << "the D-Bus mock did not start";
  }

  ~BusFixture() {
    if (stdin_ >= 0) ::close(stdin_);  // the fixture tears its bus down when stdin closes
    if (pid_ > 0) {
      int status = 0;
      for (int i = 0; i < 100 && ::waitpid(pid_, &status, WNOHANG) == 0; ++i) std::this_thread::sleep_for(50ms);
      if (::waitpid(pid_, &status, WNOHANG) == 0) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
      }
    }
    if (stdout_ >= 0) ::close(stdout_);
  }

  const std::string& address() const { return address_; }

 private:
  std::string read_line(std::chrono::milliseconds limit) {
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{stdout_, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      char c = 0;
      if (::read(stdout_, &c, 1) != 1) break;
      if (c == '\n') return line;
      line += c;
    }
    return {};
  }

  pid_t pid_ = -1;
  int stdin_ = -1;
  int stdout_ = -1;
  std::string address_;
};

ScanResult scan(const ScanOptions& options) {
  boost::asio::io_context io;
  std::optional<ScanResult> result;
  async_scan(io.get_executor(), options, [&](ScanResult r) { result = std::move(r); });
  EXPECT_TRUE(run_until(io, [&] { return result.has_value(); }, options.bluez_timeout + 2s));
  return result.value_or(ScanResult{});
}

// A fake /dev and /sys/class/tty with two bound rfcomm ttys and things that are not.
struct FakeRfcommHost {
  FakeRfcommHost() {
    for (const char* name : {"rfcomm0", "rfcomm12", "rfcomm", "rfcomm3x", "ttyUSB0", "rfcomm7.bak"}) {
      write_file(dev() / name, "");
    }
    write_file(sys() / "rfcomm0" / "address", "00:06:66:42:24:18\n");  // the kernel's %pMR spelling
    write_file(sys() / "rfcomm0" / "channel", "1\n");
    write_file(sys() / "rfcomm12" / "address", "e8:eb:1b:71:3e:36\n");
    write_file(sys() / "rfcomm12" / "channel", "5\n");
  }
  std::filesystem::path dev() const { return dir.path() / "dev"; }
  std::filesystem::path sys() const { return dir.path() / "sys"; }
  ScanOptions options(std::string bus_address) const {
    ScanOptions o;
    o.list_serial_ports = false;  // the host's own ports are not under test here
    o.dev_dir = dev().string();
    o.sys_class_tty_dir = sys().string();
    o.bluez_bus_address = std::move(bus_address);
    return o;
  }
  TempDir dir;
};

TEST(Scan, GlobsRfcommTtysAndReadsTheirBinding) {
  FakeRfcommHost host;
  ScanOptions options = host.options("");
  options.query_bluez = false;
  const ScanResult r = scan(options);
  ASSERT_EQ(r.ports.size(), 2u);
  EXPECT_EQ(r.ports[0].uri, (host.dev() / "rfcomm0").string());
  EXPECT_EQ(r.ports[0].kind, CandidateKind::Rfcomm);
  EXPECT_EQ(r.ports[0].bt_address, "00:06:66:42:24:18");
  EXPECT_EQ(r.ports[0].description, "rfcomm tty bound to 00:06:66:42:24:18 channel 1");
  EXPECT_EQ(r.ports[1].uri, (host.dev() / "rfcomm12").string());
  EXPECT_EQ(r.ports[1].bt_address, "E8:EB:1B:71:3E:36");
  EXPECT_EQ(r.ports[1].description, "rfcomm tty bound to E8:EB:1B:71:3E:36 channel 5");
  EXPECT_FALSE(r.bluez_available);
}

TEST(Scan, WithoutASystemBusStillListsPorts) {
  FakeRfcommHost host;
  const std::string missing = "unix:path=" + (host.dir.path() / "no-bus-here").string();
  const ScanResult r = scan(host.options(missing));
  EXPECT_EQ(r.ports.size(), 2u);
  EXPECT_FALSE(r.bluez_available);
  EXPECT_EQ(r.bluez_message, "BlueZ is unavailable: cannot connect to " + missing + " (No such file or directory)");
}

TEST(Scan, BusWithoutBluezSaysBluezIsNotRunning) {
  BusFixture bus({"--no-bluez"});
  ASSERT_FALSE(bus.address().empty());
  FakeRfcommHost host;
  const ScanResult r = scan(host.options(bus.address()));
  EXPECT_EQ(r.ports.size(), 2u);
  EXPECT_FALSE(r.bluez_available);
  EXPECT_EQ(r.bluez_message,
            "BlueZ is not running (no org.bluez on the system bus): start bluetooth.service to list paired devices");
}

TEST(Scan, MockedBluezListsPairedDevicesAndJoinsRfcommTtys) {
  BusFixture bus({"--device", "00:06:66:42:24:18", "RN42-2418", "paired",          //
                  "--device", "E8:EB:1B:71:3E:36", "Shimmer3-3E36", "paired", "spp",  //
                  "--device", "11:22:33:44:55:66", "Shimmer3-5566", "unpaired",     //
                  "--device", "AA:BB:CC:DD:EE:FF", "JBL Flip", "paired"});
  ASSERT_FALSE(bus.address().empty());
  FakeRfcommHost host;
  const ScanResult r = scan(host.options(bus.address()));
  EXPECT_TRUE(r.bluez_available);
  EXPECT_EQ(r.bluez_message, "BlueZ lists 3 paired devices");
  ASSERT_EQ(r.ports.size(), 5u);

  const std::string rfcomm0 = (host.dev() / "rfcomm0").string();
  const std::string rfcomm12 = (host.dev() / "rfcomm12").string();
  EXPECT_EQ(r.ports[0].uri, rfcomm0);
  EXPECT_EQ(r.ports[0].name, "RN42-2418");
  EXPECT_TRUE(r.ports[0].paired);
  EXPECT_TRUE(r.ports[0].likely_shimmer);
  EXPECT_EQ(r.ports[0].description, "rfcomm tty bound to 00:06:66:42:24:18 channel 1 (RN42-2418)");
  EXPECT_EQ(r.ports[1].uri, rfcomm12);
  EXPECT_EQ(r.ports[1].name, "Shimmer3-3E36");
  EXPECT_TRUE(r.ports[1].likely_shimmer);

  const ScanCandidate& rn42 = r.ports[2];
  EXPECT_EQ(rn42.uri, "bt://00:06:66:42:24:18");
  EXPECT_EQ(rn42.kind, CandidateKind::Bluetooth);
  EXPECT_EQ(rn42.bt_address, "00:06:66:42:24:18");
  EXPECT_EQ(rn42.name, "RN42-2418");
  EXPECT_TRUE(rn42.paired);
  EXPECT_TRUE(rn42.likely_shimmer);
  EXPECT_EQ(rn42.description, "RN42-2418 (00:06:66:42:24:18), paired, bound to " + rfcomm0);

  const ScanCandidate& speaker = r.ports[3];
  EXPECT_EQ(speaker.uri, "bt://AA:BB:CC:DD:EE:FF");
  EXPECT_EQ(speaker.name, "JBL Flip");
  EXPECT_FALSE(speaker.likely_shimmer);

  const ScanCandidate& shimmer3 = r.ports[4];
  EXPECT_EQ(shimmer3.uri, "bt://E8:EB:1B:71:3E:36");
  EXPECT_TRUE(shimmer3.likely_shimmer);
  EXPECT_EQ(shimmer3.description,
            "Shimmer3-3E36 (E8:EB:1B:71:3E:36), paired, serial port profile, bound to " + rfcomm12);

  for (const ScanCandidate& c : r.ports) EXPECT_NE(c.bt_address, "11:22:33:44:55:66") << "unpaired device listed";
  // Every candidate is a URI the links accept.
  for (const ScanCandidate& c : r.ports) EXPECT_TRUE(protocol::parse_device_uri(c.uri).ok()) << c.uri;
}

TEST(Scan, ListsTheHostsSerialPortsThroughLibserialport) {
  ScanOptions options;
  options.query_bluez = false;
  const ScanResult r = scan(options);
  EXPECT_EQ(r.serial_message, "");
  for (const ScanCandidate& c : r.ports) {
    EXPECT_TRUE(c.uri.starts_with("/dev/")) << c.uri;
    EXPECT_FALSE(c.description.empty()) << c.uri;
  }
}

}  // namespace
}  // namespace shimmercal::links
