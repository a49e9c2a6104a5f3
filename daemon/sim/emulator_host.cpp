// EmulatorHost: the only translation unit of the emulator that uses Asio.
//
// Pseudo-terminals: the host keeps the master (driven by a posix::stream_descriptor) and
// also holds the slave open itself, so the raw termios it sets survive the application
// closing and reopening the port (Linux resets a pty's termios when its last fd closes). An
// application opening or closing the slave is seen through inotify (IN_OPEN / IN_CLOSE on
// the /dev/pts node), which is the link going up or down. Dropping the link closes the
// master (the application reads a hang-up) and opens a new pty; a symlink in the pty
// directory keeps one stable path.
#include "daemon/sim/emulator_host.hpp"

#include <fcntl.h>
#include <pty.h>
#include <sys/inotify.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <boost/asio.hpp>
#include <chrono>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fmt/format.h>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "core/sim/control.hpp"
#include "core/sim/shimmer_device.hpp"

namespace shimmercal::simhost {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

// A host application that does not read gets at most this much backlog; beyond it output is
// discarded, as a radio buffer would overflow.
constexpr std::size_t kMaxPendingOutput = std::size_t(1) << 20;
// Device time produced per write in --fast mode.
constexpr double kFastChunk_s = 0.05;

enum class Link : uint8_t { None, Pty, Tcp };

std::string bt_name(const sim::DeviceProfile& p) {
  // Shimmer3 firmware names its radio "Shimmer3-XXXX"; Shimmer2r keeps the RN42 factory name.
  return (p.hardware == sensors::Hardware::Shimmer2r ? "RN42-" : "Shimmer3-") + p.bt_radio_id();
}

struct Slot {
  int index = 0;
  std::unique_ptr<sim::ShimmerDevice> dev;
  sim::Rng rng{1};
  Link active = Link::None;

  // Pseudo-terminal.
  std::unique_ptr<asio::posix::stream_descriptor> master;
  std::unique_ptr<asio::posix::stream_descriptor> watch;  // inotify
  int held_slave = -1;
  int open_count = 0;
  uint64_t pty_generation = 0;
  std::string pty_path, pty_link;
  std::array<uint8_t, 4096> pty_buf{};
  alignas(inotify_event) std::array<char, 4096> watch_buf{};

  // TCP.
  std::unique_ptr<tcp::acceptor> acceptor;
  std::unique_ptr<tcp::socket> client;
  uint64_t tcp_generation = 0;
  std::optional<uint16_t> tcp_port;
  std::array<uint8_t, 4096> tcp_buf{};

  // Output towards the active link.
  std::vector<uint8_t> pending, in_flight;
  bool writing = false;
  bool overflow_logged = false;
  bool fast_running = false;
  Clock::time_point last_tick = Clock::now();
  std::vector<std::function<void(std::string)>> idle_waiters;
};

struct ControlClient {
  explicit ControlClient(tcp::socket s) : socket(std::move(s)) {}
  tcp::socket socket;
  asio::streambuf in;
  std::deque<std::string> out;
  bool writing = false;
};

}  // namespace

struct EmulatorHost::Impl {
  Impl(asio::io_context& context, EmulatorOptions o)
      : io(asio::make_strand(context)), opt(std::move(o)), timer(io) {}

  // Every handler of the host runs on this strand: the daemon runs its io_context on several
  // threads, and the emulated devices (and their output queues) are not thread-safe.
  asio::strand<asio::io_context::executor_type> io;
  EmulatorOptions opt;
  std::vector<std::unique_ptr<Slot>> slots;
  asio::steady_timer timer;
  std::unique_ptr<tcp::acceptor> control_acceptor;
  std::optional<uint16_t> control_port;
  std::unique_ptr<asio::posix::stream_descriptor> stdin_desc;
  asio::streambuf stdin_buf;
  std::function<void()> quit_handler;
  bool stopped = false;

  // --- pseudo-terminal -------------------------------------------------------------------

  Result<void> open_pty(Slot& s) {
    int m = -1, sl = -1;
    std::array<char, 128> name{};
    if (::openpty(&m, &sl, name.data(), nullptr, nullptr) != 0)
      return make_error("ptyFailed", fmt::format("cannot open a pseudo-terminal: {}", std::strerror(errno)),
                        "check /dev/ptmx and the pty limit (sysctl kernel.pty.max)");
    termios t{};
    ::tcgetattr(sl, &t);
    ::cfmakeraw(&t);
    ::tcsetattr(sl, TCSANOW, &t);
    ::fcntl(m, F_SETFD, FD_CLOEXEC);
    ::fcntl(sl, F_SETFD, FD_CLOEXEC);
    const int in = ::inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
    if (in < 0 || ::inotify_add_watch(in, name.data(), IN_OPEN | IN_CLOSE) < 0) {
      const std::string why = std::strerror(errno);
      ::close(m);
      ::close(sl);
      if (in >= 0) ::close(in);
      return make_error("ptyFailed", fmt::format("cannot watch {} for opens: {}", name.data(), why),
                        "raise fs.inotify.max_user_watches / max_user_instances");
    }
    s.master = std::make_unique<asio::posix::stream_descriptor>(io, m);
    s.watch = std::make_unique<asio::posix::stream_descriptor>(io, in);
    s.held_slave = sl;
    s.open_count = 0;
    s.pty_path = name.data();
    const uint64_t gen = ++s.pty_generation;
    if (!opt.pty_dir.empty()) {
      // Replace the symlink atomically, so a reconnecting application never sees it missing.
      namespace fs = std::filesystem;
      const fs::path link = fs::path(opt.pty_dir) / fmt::format("shimmer-{}", s.index);
      const fs::path tmp = fs::path(opt.pty_dir) / fmt::format(".shimmer-{}.new", s.index);
      std::error_code ec;
      fs::remove(tmp, ec);
      fs::create_symlink(s.pty_path, tmp, ec);
      if (!ec) fs::rename(tmp, link, ec);
      if (ec) spdlog::warn("device {}: cannot link {} to {}: {}", s.index, link.string(), s.pty_path, ec.message());
      else s.pty_link = link.string();
    }
    read_pty(s, gen);
    watch_pty(s, gen);
    return {};
  }

  void close_pty(Slot& s) {
    ++s.pty_generation;
    boost::system::error_code ignored;
    if (s.master) s.master->close(ignored);
    if (s.watch) s.watch->close(ignored);
    s.master.reset();
    s.watch.reset();
    if (s.held_slave >= 0) ::close(s.held_slave);
    s.held_slave = -1;
    s.open_count = 0;
  }

  void read_pty(Slot& s, uint64_t gen) {
    s.master->async_read_some(asio::buffer(s.pty_buf), [this, &s, gen](boost::system::error_code ec, std::size_t n) {
      if (stopped || gen != s.pty_generation) return;
      if (ec) {
        if (ec != asio::error::operation_aborted) spdlog::warn("device {}: pty read: {}", s.index, ec.message());
        return;
      }
      deliver(s, Link::Pty, std::span<const uint8_t>(s.pty_buf.data(), n));
      read_pty(s, gen);
    });
  }

  void watch_pty(Slot& s, uint64_t gen) {
    s.watch->async_read_some(asio::buffer(s.watch_buf), [this, &s, gen](boost::system::error_code ec, std::size_t n) {
      if (stopped || gen != s.pty_generation || ec) return;
      // The kernel pads each event so the next one is aligned.
      for (std::size_t at = 0; at + sizeof(inotify_event) <= n;) {
        const auto* e = reinterpret_cast<const inotify_event*>(&s.watch_buf[at]);
        if (e->mask & IN_OPEN) ++s.open_count;
        if (e->mask & IN_CLOSE) s.open_count = std::max(0, s.open_count - 1);
        at += sizeof(inotify_event) + e->len;
      }
      if (s.open_count > 0) {
        connect(s, Link::Pty);
      } else if (s.active == Link::Pty) {
        disconnect(s, Link::Pty);
        ::tcflush(s.held_slave, TCIOFLUSH);  // nothing stale for the next application
      }
      watch_pty(s, gen);
    });
  }

  // --- TCP -------------------------------------------------------------------------------

  Result<void> open_tcp(Slot& s, uint16_t port) {
    boost::system::error_code ec;
    auto acc = std::make_unique<tcp::acceptor>(io);
    const tcp::endpoint ep(asio::ip::make_address("127.0.0.1"), port);
    acc->open(ep.protocol(), ec);
    if (!ec) acc->set_option(tcp::acceptor::reuse_address(true), ec);
    if (!ec) acc->bind(ep, ec);
    if (!ec) acc->listen(asio::socket_base::max_listen_connections, ec);
    if (ec)
      return make_error("portUnavailable", fmt::format("device {}: cannot listen on 127.0.0.1:{}: {}", s.index, port,
                                                       ec.message()),
                        "choose another --tcp-base-port, or 0 for free ports");
    s.tcp_port = acc->local_endpoint().port();
    s.acceptor = std::move(acc);
    accept_tcp(s);
    return {};
  }

  void accept_tcp(Slot& s) {
    s.acceptor->async_accept([this, &s](boost::system::error_code ec, tcp::socket sock) {
      if (stopped || ec == asio::error::operation_aborted) return;
      if (!ec) {
        if (s.client || s.active != Link::None) {
          // One connection at a time, like the radio: a second client is refused.
          boost::system::error_code ignored;
          sock.close(ignored);
        } else {
          sock.set_option(tcp::no_delay(true), ec);
          s.client = std::make_unique<tcp::socket>(std::move(sock));
          const uint64_t gen = ++s.tcp_generation;
          connect(s, Link::Tcp);
          read_tcp(s, gen);
        }
      }
      accept_tcp(s);
    });
  }

  void read_tcp(Slot& s, uint64_t gen) {
    s.client->async_read_some(asio::buffer(s.tcp_buf), [this, &s, gen](boost::system::error_code ec, std::size_t n) {
      if (stopped || gen != s.tcp_generation) return;
      if (ec) {
        close_tcp_client(s);  // the application closed: the link is down
        return;
      }
      deliver(s, Link::Tcp, std::span<const uint8_t>(s.tcp_buf.data(), n));
      read_tcp(s, gen);
    });
  }

  void close_tcp_client(Slot& s) {
    ++s.tcp_generation;
    if (s.client) {
      boost::system::error_code ignored;
      s.client->shutdown(tcp::socket::shutdown_both, ignored);
      s.client->close(ignored);
      s.client.reset();
    }
    disconnect(s, Link::Tcp);
    if (s.open_count > 0) connect(s, Link::Pty);  // a pty application is still there
  }

  // --- link state and data ---------------------------------------------------------------

  void connect(Slot& s, Link l) {
    if (s.active != Link::None) return;
    s.active = l;
    s.pending.clear();
    s.dev->link_connected();
    spdlog::info("device {}: {} connected", s.index, l == Link::Pty ? "pty" : "tcp");
  }

  void disconnect(Slot& s, Link l) {
    if (s.active != l) return;
    s.active = Link::None;
    s.pending.clear();
    s.dev->link_dropped();
    spdlog::info("device {}: {} disconnected", s.index, l == Link::Pty ? "pty" : "tcp");
  }

  void deliver(Slot& s, Link from, std::span<const uint8_t> bytes) {
    if (s.active == Link::None && from == Link::Pty) connect(s, Link::Pty);  // data means it is open
    if (s.active != from) return;  // another link holds the device
    s.dev->receive(bytes);
    flush(s);
  }

  void flush(Slot& s) {
    std::vector<uint8_t> out = s.dev->take_output();
    if (!out.empty() && s.active != Link::None) {
      if (s.pending.size() + out.size() > kMaxPendingOutput) {
        if (!s.overflow_logged) spdlog::warn("device {}: the application is not reading; output discarded", s.index);
        s.overflow_logged = true;
      } else {
        s.pending.insert(s.pending.end(), out.begin(), out.end());
      }
    }
    if (s.dev->take_link_drop_request()) drop(s);
    write_more(s);
  }

  void write_more(Slot& s) {
    if (s.writing || s.pending.empty() || s.active == Link::None) return;
    s.in_flight.swap(s.pending);
    s.pending.clear();
    s.writing = true;
    auto done = [this, &s, link = s.active, pty_gen = s.pty_generation, tcp_gen = s.tcp_generation](
                    boost::system::error_code ec, std::size_t) {
      if (stopped) return;
      s.writing = false;
      s.in_flight.clear();
      const bool stale = link == Link::Pty ? pty_gen != s.pty_generation : tcp_gen != s.tcp_generation;
      if (stale) return;
      if (ec) {
        if (link == Link::Tcp) close_tcp_client(s);
        return;
      }
      write_more(s);
      pump_fast(s);
    };
    if (s.active == Link::Pty) asio::async_write(*s.master, asio::buffer(s.in_flight), done);
    else asio::async_write(*s.client, asio::buffer(s.in_flight), done);
  }

  // The device asked for its link to be dropped (fault): close the transport under the
  // application. The device itself has already done its disconnect.
  void drop(Slot& s) {
    const Link was = s.active;
    if (was != Link::None) spdlog::info("device {}: dropping the {} link", s.index, was == Link::Pty ? "pty" : "tcp");
    s.active = Link::None;
    s.pending.clear();
    if (was == Link::Tcp) {
      close_tcp_client(s);
    } else if (was == Link::Pty) {
      close_pty(s);
      if (auto r = open_pty(s); !r) spdlog::error("device {}: {}", s.index, r.error().message);
    }
  }

  // --- pacing ----------------------------------------------------------------------------

  void arm_timer() {
    const auto period = std::chrono::microseconds(int64_t(opt.tick_s * 1e6));
    // Keep a steady period, but do not race to catch up after the process was held up.
    const auto now = Clock::now();
    timer.expires_at(timer.expiry() + period < now - 10 * period ? now + period : timer.expiry() + period);
    timer.async_wait([this](boost::system::error_code ec) {
      if (stopped || ec) return;
      tick();
      arm_timer();
    });
  }

  void tick() {
    const auto now = Clock::now();
    for (auto& sp : slots) {
      Slot& s = *sp;
      const double dt = std::chrono::duration<double>(now - s.last_tick).count();
      s.last_tick = now;
      if (!s.fast_running) s.dev->advance(dt);
      flush(s);
      pump_fast(s);
      check_waiters(s);
    }
  }

  // --fast: while a device streams to a connected application, produce the next chunk as
  // soon as the previous write has completed.
  void pump_fast(Slot& s) {
    if (!opt.fast) return;
    if (s.active == Link::None || !s.dev->streaming()) {
      s.fast_running = false;
      return;
    }
    if (s.writing || !s.pending.empty()) return;
    s.dev->advance(kFastChunk_s);
    flush(s);
    // Nothing to send (a stall, say): fall back to real time until output appears.
    s.fast_running = s.writing;
    check_waiters(s);
  }

  void check_waiters(Slot& s) {
    if (s.idle_waiters.empty() || !s.dev->motion().idle()) return;
    const std::string r = json{{"ok", true}, {"device", s.index}, {"idle", true}, {"time_s", s.dev->time_s()}}.dump();
    auto waiters = std::move(s.idle_waiters);
    s.idle_waiters.clear();
    for (auto& w : waiters) w(r);
  }

  // --- control ---------------------------------------------------------------------------

  json device_state(const Slot& s) const {
    const auto& p = s.dev->profile();
    json j{{"device", s.index},
           {"profile", p.name},
           {"firmware", p.firmware.label()},
           {"mac", p.mac_string()},
           {"btName", bt_name(p)},
           {"connected", s.active != Link::None},
           {"link", s.active == Link::Pty ? "pty" : s.active == Link::Tcp ? "tcp" : "none"},
           {"streaming", s.dev->streaming()},
           {"rate_hz", s.dev->sampling_rate_hz()},
           {"time_s", s.dev->time_s()},
           {"idle", s.dev->motion().idle()},
           // The device clock (32768 Hz; sample timestamps are its low 16 or 24 bits) and the
           // host's CLOCK_MONOTONIC when it had that value, so a client can tell how old a sample is.
           {"clock_ticks", uint64_t(s.dev->clock_ticks())},
           {"clock_steady_ns", std::chrono::duration_cast<std::chrono::nanoseconds>(s.last_tick.time_since_epoch()).count()}};
    j["pty"] = s.master ? json(s.pty_path) : json(nullptr);
    j["ptyLink"] = s.pty_link.empty() ? json(nullptr) : json(s.pty_link);
    j["tcpPort"] = s.tcp_port ? json(*s.tcp_port) : json(nullptr);
    return j;
  }

  void execute(const std::string& line, const std::function<void(std::string)>& reply) {
    using Kind = sim::ControlCommand::Kind;
    auto cmd = sim::parse_control_line(line);
    if (!cmd) return reply(sim::error_json(cmd.error()).dump());
    const sim::ControlCommand& c = *cmd;
    switch (c.kind) {
      case Kind::List: {
        json devices = json::array();
        for (const auto& s : slots) devices.push_back(device_state(*s));
        return reply(json{{"ok", true}, {"devices", devices}}.dump());
      }
      case Kind::Help: return reply(json{{"ok", true}, {"help", sim::control_help()}}.dump());
      case Kind::Quit:
        reply(json{{"ok", true}, {"quit", true}}.dump());
        asio::post(io, [this] {
          if (quit_handler) quit_handler();
        });
        return;
      default: break;
    }
    if (c.device < 0 || std::size_t(c.device) >= slots.size())
      return reply(sim::error_json(make_error("badDevice",
                                              fmt::format("no device {}; this emulator has {}", c.device, slots.size()),
                                              "devices are numbered from 0"))
                       .dump());
    Slot& s = *slots[std::size_t(c.device)];
    if (c.kind == Kind::WaitIdle) {
      s.idle_waiters.push_back(reply);
      check_waiters(s);
      return;
    }
    json r = sim::apply_control(c, *s.dev, s.rng);
    flush(s);  // unsolicited status, link drop
    if (c.kind == Kind::Fault && c.fault == "drop") r["pty"] = s.master ? json(s.pty_path) : json(nullptr);
    reply(r.dump());
  }

  void read_stdin() {
    asio::async_read_until(*stdin_desc, stdin_buf, '\n', [this](boost::system::error_code ec, std::size_t) {
      if (stopped || ec) return;  // EOF: no more commands on stdin; keep serving
      std::istream is(&stdin_buf);
      std::string line;
      std::getline(is, line);
      execute(line, [this](std::string r) {
        std::cout << r << '\n' << std::flush;
        read_stdin();  // in order, as on the control port
      });
    });
  }

  void accept_control() {
    control_acceptor->async_accept([this](boost::system::error_code ec, tcp::socket sock) {
      if (stopped || ec == asio::error::operation_aborted) return;
      if (!ec) read_control(std::make_shared<ControlClient>(std::move(sock)));
      accept_control();
    });
  }

  void read_control(const std::shared_ptr<ControlClient>& c) {
    asio::async_read_until(c->socket, c->in, '\n', [this, c](boost::system::error_code ec, std::size_t) {
      if (stopped || ec) return;
      std::istream is(&c->in);
      std::string line;
      std::getline(is, line);
      // The next command is read once this one has replied (a wait-idle replies when the
      // motion ends), so replies come in the order of the commands. The reply holds the
      // session until then.
      execute(line, [this, c](std::string r) {
        send_control(c, std::move(r));
        read_control(c);
      });
    });
  }

  void send_control(const std::shared_ptr<ControlClient>& c, std::string line) {
    c->out.push_back(std::move(line) + "\n");
    if (!c->writing) write_control(c);
  }

  // Writes the queue's front, then the rest in order, one write at a time.
  void write_control(const std::shared_ptr<ControlClient>& c) {
    c->writing = true;
    asio::async_write(c->socket, asio::buffer(c->out.front()), [this, c](boost::system::error_code ec, std::size_t) {
      c->writing = false;
      if (stopped || ec) return;
      c->out.pop_front();
      if (!c->out.empty()) write_control(c);
    });
  }

  void stop_all() {
    if (stopped) return;
    stopped = true;
    timer.cancel();
    boost::system::error_code ignored;
    if (control_acceptor) control_acceptor->close(ignored);
    if (stdin_desc) stdin_desc->close(ignored);  // our duplicate; the process's stdin stays open
    for (auto& sp : slots) {
      Slot& s = *sp;
      if (s.acceptor) s.acceptor->close(ignored);
      if (s.client) s.client->close(ignored);
      close_pty(s);
      if (!s.pty_link.empty()) {
        std::error_code e;
        std::filesystem::remove(s.pty_link, e);
      }
    }
  }
};

Result<std::unique_ptr<EmulatorHost>> EmulatorHost::create(asio::io_context& io, EmulatorOptions options) {
  if (options.devices.empty()) return make_error("noDevices", "the emulator needs at least one device");
  if (!options.pty && !options.tcp_base_port)
    return make_error("noLinks", "no link to serve the devices on", "use --pty and/or --tcp-base-port");
  auto impl = std::make_unique<Impl>(io, std::move(options));
  for (std::size_t i = 0; i < impl->opt.devices.size(); ++i) {
    auto s = std::make_unique<Slot>();
    s->index = int(i);
    s->rng = sim::Rng(impl->opt.devices[i].seed ^ 0x5EEDC0DE5EEDC0DEull);
    s->dev = std::make_unique<sim::ShimmerDevice>(impl->opt.devices[i]);
    impl->slots.push_back(std::move(s));
  }
  for (auto& s : impl->slots) {
    if (impl->opt.pty)
      if (auto r = impl->open_pty(*s); !r) return r.error();
    if (impl->opt.tcp_base_port) {
      const uint16_t base = *impl->opt.tcp_base_port;
      if (auto r = impl->open_tcp(*s, base == 0 ? 0 : uint16_t(base + s->index)); !r) return r.error();
    }
  }
  if (impl->opt.control_port) {
    boost::system::error_code ec;
    // On the host's strand like everything else (the accepted sockets inherit it): a control
    // session on the bare io_context raced the strand's wait-idle replies on its send queue.
    auto acc = std::make_unique<tcp::acceptor>(impl->io);
    const tcp::endpoint ep(asio::ip::make_address("127.0.0.1"), *impl->opt.control_port);
    acc->open(ep.protocol(), ec);
    if (!ec) acc->set_option(tcp::acceptor::reuse_address(true), ec);
    if (!ec) acc->bind(ep, ec);
    if (!ec) acc->listen(asio::socket_base::max_listen_connections, ec);
    if (ec)
      return make_error("portUnavailable",
                        fmt::format("cannot listen for control on 127.0.0.1:{}: {}", *impl->opt.control_port, ec.message()),
                        "choose another --control-port, or 0 for a free port");
    impl->control_port = acc->local_endpoint().port();
    impl->control_acceptor = std::move(acc);
  }
  return std::unique_ptr<EmulatorHost>(new EmulatorHost(std::move(impl)));
}

EmulatorHost::EmulatorHost(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
EmulatorHost::~EmulatorHost() { impl_->stop_all(); }

std::vector<DeviceEndpoint> EmulatorHost::endpoints() const {
  std::vector<DeviceEndpoint> out;
  for (const auto& s : impl_->slots) {
    const auto& p = s->dev->profile();
    out.push_back(DeviceEndpoint{s->index, p.name, p.firmware.label(), p.mac_string(), bt_name(p),
                                 s->master ? s->pty_path : std::string(), s->pty_link, s->tcp_port});
  }
  return out;
}

std::optional<uint16_t> EmulatorHost::control_port() const { return impl_->control_port; }

void EmulatorHost::start() { asio::dispatch(impl_->io, [this] { start_on_strand(); }); }

void EmulatorHost::start_on_strand() {
  Impl& m = *impl_;
  const auto now = Clock::now();
  for (auto& s : m.slots) s->last_tick = now;
  m.timer.expires_at(now);
  m.arm_timer();
  if (m.control_acceptor) m.accept_control();
  if (m.opt.control_stdin) {
    const int fd = ::dup(STDIN_FILENO);
    try {
      m.stdin_desc = std::make_unique<asio::posix::stream_descriptor>(m.io, fd);
      m.read_stdin();
    } catch (const boost::system::system_error& e) {
      // A regular file or /dev/null cannot be polled: no control commands on stdin then.
      spdlog::warn("stdin cannot carry control commands ({}); use --control-port", e.what());
      m.stdin_desc.reset();
      ::close(fd);
    }
  }
}

// Both may be called from any thread: they run on the host's strand.
void EmulatorHost::stop() { asio::dispatch(impl_->io, [impl = impl_.get()] { impl->stop_all(); }); }
void EmulatorHost::on_quit(std::function<void()> handler) { impl_->quit_handler = std::move(handler); }
void EmulatorHost::execute(const std::string& line, std::function<void(std::string)> reply) {
  asio::dispatch(impl_->io, [impl = impl_.get(), line, reply = std::move(reply)] { impl->execute(line, reply); });
}

Result<void> run_standalone(EmulatorOptions options, const std::function<void(const EmulatorHost&)>& on_ready) {
  asio::io_context io;
  auto host = EmulatorHost::create(io, std::move(options));
  if (!host) return host.error();
  EmulatorHost& h = **host;
  asio::signal_set signals(io, SIGINT, SIGTERM);
  auto shutdown = [&] {
    boost::system::error_code ignored;
    signals.cancel(ignored);
    h.stop();
    io.stop();
  };
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) shutdown();
  });
  h.on_quit(shutdown);
  on_ready(h);
  h.start();
  io.run();
  return {};
}

}  // namespace shimmercal::simhost
