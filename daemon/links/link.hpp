#pragma once
// A byte link to one Shimmer: a serial port (libserialport), a pseudo-terminal (termios), a TCP
// stream or an RFCOMM socket. A DeviceConnection owns one Link, reads the byte stream with
// async_read_some and writes whole commands with async_write, all from its own strand.
//
// Operations follow Asio's rules: any completion token (callbacks, bind_executor(strand, ...),
// use_awaitable, bind_cancellation_slot) is accepted; handlers run through their associated
// executor, defaulting to the link's executor; one read and one write may be outstanding at a
// time. Completion errors are boost::system::error_code; link_error() (link_error.hpp) turns
// them into a shimmercal::Error a user can act on. A peer close or tty hang-up completes a read
// with an error that link_error() maps to "linkClosed".
#include <boost/asio/any_completion_handler.hpp>
#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/async_result.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/system/error_code.hpp>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "core/protocol/device_uri.hpp"
#include "core/util/error.hpp"

namespace shimmercal::links {

enum class LinkKind : uint8_t {
  Serial,  // libserialport: USB/UART adapters, /dev/rfcommN
  Tty,     // plain termios: pseudo-terminals (libserialport cannot open them)
  Tcp,     // tcp://HOST:PORT
  Rfcomm,  // bt://ADDRESS[/CHANNEL]: an AF_BLUETOOTH stream socket
};

std::string_view to_string(LinkKind kind);  // "serial", "tty", "tcp", "rfcomm"

class Link {
 public:
  using executor_type = boost::asio::any_io_executor;
  using ReadSignature = void(boost::system::error_code, std::size_t);
  using WriteSignature = void(boost::system::error_code, std::size_t);

  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;
  virtual ~Link();

  LinkKind kind() const { return kind_; }
  // What the link is connected to: the device path, "HOST:PORT" or the Bluetooth address.
  const std::string& target() const { return target_; }
  // One line for logs and the UI, e.g. "tty /dev/pts/3", "tcp 127.0.0.1:5000".
  const std::string& describe() const { return description_; }

  virtual executor_type get_executor() = 0;
  virtual bool is_open() const = 0;
  // Cancels outstanding operations (they complete with operation_aborted) and releases the
  // device. Idempotent; the destructor calls it.
  virtual void close() = 0;
  // Takes the link out of the event loop until its next read or write: bytes that arrive
  // meanwhile wait in the kernel instead of waking the daemon. A device streaming to a
  // paced reader (one read per stream_batch_ms) would otherwise wake it at every arrival,
  // hundreds of times a second per device; each paced read now costs two cheap syscalls
  // (out of and back into the loop) instead. Only with no operation outstanding.
  virtual void unwatch() {}

  // Reads at least one byte into `buffer` (completion: error, bytes read).
  template <class CompletionToken>
  auto async_read_some(const boost::asio::mutable_buffer& buffer, CompletionToken&& token) {
    return boost::asio::async_initiate<CompletionToken, ReadSignature>(
        [this](auto handler, const boost::asio::mutable_buffer& b) { start_read_some(b, std::move(handler)); },
        token, buffer);
  }

  // Writes all of `buffer` (completion: error, bytes written). The bytes must stay valid until
  // the handler runs.
  template <class CompletionToken>
  auto async_write(const boost::asio::const_buffer& buffer, CompletionToken&& token) {
    return boost::asio::async_initiate<CompletionToken, WriteSignature>(
        [this](auto handler, const boost::asio::const_buffer& b) { start_write(b, std::move(handler)); }, token,
        buffer);
  }

 protected:
  Link(LinkKind kind, std::string target);

  virtual void start_read_some(const boost::asio::mutable_buffer& buffer,
                               boost::asio::any_completion_handler<ReadSignature> handler) = 0;
  virtual void start_write(const boost::asio::const_buffer& buffer,
                           boost::asio::any_completion_handler<WriteSignature> handler) = 0;

 private:
  LinkKind kind_;
  std::string target_;
  std::string description_;
};

// The link a URI names. A bare path is a pseudo-terminal (Tty) or a serial port (Serial) by
// what the path is: a Unix98 pty slave (/dev/pts/N, or a symlink to one) is Tty, any other
// character device is Serial. Errors: noSuchDevice, notASerialPort, permissionDenied.
Result<LinkKind> choose_link(const protocol::DeviceUri& uri);
// What a file is, for messages: "a regular file", "a directory", "a named pipe (FIFO)", "a
// Unix socket", "a block device", "a character device" (st_mode of stat()).
std::string_view file_kind_phrase(unsigned mode);

using OpenResult = Result<std::unique_ptr<Link>>;
using OpenSignature = void(OpenResult);

namespace detail {
void start_open(const boost::asio::any_io_executor& executor, protocol::DeviceUri uri,
                std::chrono::milliseconds timeout, boost::asio::any_completion_handler<OpenSignature> handler);
}  // namespace detail

// Opens the link `uri` names; the link's I/O runs on `executor` (pass the device's strand).
// TCP and RFCOMM connects are limited to `timeout` (error "linkTimeout") and honour per-op
// cancellation (bind_cancellation_slot; error "cancelled"). Path opens finish at once: tty
// opens are non-blocking, so a bound /dev/rfcommN that cannot reach its device shows up as a
// hang-up (linkClosed) on the first read instead.
template <class CompletionToken>
auto async_open_link(const boost::asio::any_io_executor& executor, const protocol::DeviceUri& uri,
                     std::chrono::milliseconds timeout, CompletionToken&& token) {
  return boost::asio::async_initiate<CompletionToken, OpenSignature>(
      [](auto handler, const boost::asio::any_io_executor& ex, const protocol::DeviceUri& u,
         std::chrono::milliseconds t) { detail::start_open(ex, u, t, std::move(handler)); },
      token, executor, uri, timeout);
}

}  // namespace shimmercal::links
