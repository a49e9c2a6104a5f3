#include "daemon/links/link.hpp"

#include <boost/asio/append.hpp>
#include <boost/asio/associated_cancellation_slot.hpp>
#include <boost/asio/associated_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <fmt/format.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>

#include <cerrno>
#include <climits>
#include <cstdlib>

#include "daemon/links/link_error.hpp"
#include "daemon/links/pending_open.hpp"

namespace shimmercal::links {

std::string_view to_string(LinkKind kind) {
  switch (kind) {
    case LinkKind::Serial:
      return "serial";
    case LinkKind::Tty:
      return "tty";
    case LinkKind::Tcp:
      return "tcp";
    case LinkKind::Rfcomm:
      return "rfcomm";
  }
  return "unknown";
}

Link::Link(LinkKind kind, std::string target)
    : kind_(kind), target_(std::move(target)), description_(fmt::format("{} {}", to_string(kind_), target_)) {}

Link::~Link() = default;

namespace detail {

bool is_pseudo_terminal(const std::string& path) {
  // Unix98 pty slaves have majors 136..143 (UNIX98_PTY_SLAVE_MAJOR, 8 majors).
  constexpr unsigned kPtySlaveMajorFirst = 136;
  constexpr unsigned kPtySlaveMajorLast = 143;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISCHR(st.st_mode)) return false;
  const unsigned dev_major = major(st.st_rdev);
  return dev_major >= kPtySlaveMajorFirst && dev_major <= kPtySlaveMajorLast;
}

}  // namespace detail

Result<LinkKind> choose_link(const protocol::DeviceUri& uri) {
  switch (uri.scheme) {
    case protocol::UriScheme::Serial:
      return LinkKind::Serial;
    case protocol::UriScheme::Tty:
      return LinkKind::Tty;
    case protocol::UriScheme::Tcp:
      return LinkKind::Tcp;
    case protocol::UriScheme::Bluetooth:
      return LinkKind::Rfcomm;
    case protocol::UriScheme::Path:
      break;
  }
  struct stat st {};
  if (::stat(uri.path.c_str(), &st) != 0) return errno_error(errno, LinkKind::Serial, uri.path);
  if (!S_ISCHR(st.st_mode)) {
    return make_error(std::string(codes::kNotASerialPort),
                      fmt::format("{} is not a device (it is {})", uri.path, file_kind_phrase(st.st_mode)),
                      "name a serial port or pseudo-terminal, e.g. /dev/rfcomm0 or /dev/pts/3");
  }
  return detail::is_pseudo_terminal(uri.path) ? LinkKind::Tty : LinkKind::Serial;
}

std::string_view file_kind_phrase(unsigned mode) {
  if (S_ISREG(mode)) return "a regular file";
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a named pipe (FIFO)";
  if (S_ISSOCK(mode)) return "a Unix socket";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISCHR(mode)) return "a character device";
  return "not a device";
}

namespace detail {

namespace {

// Completes an open that finished (or failed) synchronously: never inline, always posted.
void complete_soon(const boost::asio::any_io_executor& executor, OpenHandler handler, OpenResult result) {
  boost::asio::post(executor, boost::asio::append(std::move(handler), std::move(result)));
}

}  // namespace

void start_open(const boost::asio::any_io_executor& executor, protocol::DeviceUri uri,
                std::chrono::milliseconds timeout, OpenHandler handler) {
  auto kind = choose_link(uri);
  if (!kind) return complete_soon(executor, std::move(handler), kind.error());
  switch (*kind) {
    case LinkKind::Serial:
      return complete_soon(executor, std::move(handler), open_serial(executor, uri.path));
    case LinkKind::Tty:
      return complete_soon(executor, std::move(handler), open_tty(executor, uri.path));
    case LinkKind::Tcp:
      return start_tcp_open(executor, uri.host, uri.port, timeout, std::move(handler));
    case LinkKind::Rfcomm:
      return start_rfcomm_open(executor, uri.bt_address, uri.rfcomm_channel, timeout, std::move(handler));
  }
}

PendingOpen::PendingOpen(const boost::asio::any_io_executor& io, OpenHandler handler, LinkKind kind,
                         std::string target, std::chrono::milliseconds timeout)
    : io_(io),
      strand_(boost::asio::make_strand(io)),
      handler_(std::move(handler)),
      kind_(kind),
      target_(std::move(target)),
      timeout_(timeout),
      deadline_(strand_) {}

void PendingOpen::arm(std::function<void()> abort_io) {
  abort_io_ = std::move(abort_io);
  if (timeout_.count() > 0) {
    deadline_.expires_after(timeout_);
    deadline_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
      if (!ec) self->abort(timeout_error(self->kind_, self->target_, self->timeout_));
    });
  }
  auto slot = boost::asio::get_associated_cancellation_slot(handler_);
  if (slot.is_connected()) {
    slot.assign([weak = weak_from_this()](boost::asio::cancellation_type type) {
      if (type == boost::asio::cancellation_type::none) return;
      if (auto self = weak.lock()) {
        boost::asio::post(self->strand_, [self] {
          self->abort(make_error(std::string(codes::kCancelled),
                                 fmt::format("opening {} was cancelled", self->target_), ""));
        });
      }
    });
  }
}

void PendingOpen::abort(Error error) {
  if (finished_) return;
  if (abort_io_) abort_io_();
  finish(std::move(error));
}

void PendingOpen::finish(OpenResult result) {
  if (finished_) {
    if (result.ok()) (*result)->close();
    return;
  }
  finished_ = true;
  deadline_.cancel();
  abort_io_ = nullptr;  // drops the I/O state it captured
  auto slot = boost::asio::get_associated_cancellation_slot(handler_);
  if (slot.is_connected()) slot.clear();
  auto handler_executor = boost::asio::get_associated_executor(handler_, io_);
  boost::asio::dispatch(handler_executor, boost::asio::append(std::move(handler_), std::move(result)));
}

void PendingOpen::finish_later(Error error) {
  boost::asio::post(strand_, [self = shared_from_this(), e = std::move(error)]() mutable { self->finish(std::move(e)); });
}

}  // namespace detail
}  // namespace shimmercal::links
