#pragma once
// Private to daemon/links: the Link over one Asio stream (descriptor or socket) and the
// openers each link kind provides. Included only by the links' own .cpp files.
#include <unistd.h>

#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/append.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "daemon/links/link.hpp"

namespace shimmercal::links::detail {

using OpenHandler = boost::asio::any_completion_handler<OpenSignature>;

// A socket's protocol (what assign() needs back after release()); descriptors have none.
struct NoProtocol {};
template <class Stream>
struct ProtocolOf {
  using type = NoProtocol;
};
template <class Stream>
  requires requires { typename Stream::protocol_type; }
struct ProtocolOf<Stream> {
  using type = typename Stream::protocol_type;
};

template <class Stream>
class StreamLink : public Link {
 public:
  StreamLink(LinkKind kind, std::string target, Stream stream)
      : Link(kind, std::move(target)), stream_(std::move(stream)) {}
  ~StreamLink() override { close(); }

  executor_type get_executor() override { return stream_.get_executor(); }
  bool is_open() const override { return stream_.is_open() || unwatched_fd_ >= 0; }
  void close() override {
    boost::system::error_code ignored;
    stream_.close(ignored);  // outstanding operations complete with operation_aborted
    if (unwatched_fd_ >= 0) ::close(unwatched_fd_);
    unwatched_fd_ = -1;
  }

  // release() leaves the descriptor open and takes it out of the reactor; watch() gives it
  // back. The file (and its socket options, termios, serial port) is untouched.
  void unwatch() override {
    if (unwatched_fd_ >= 0 || !stream_.is_open()) return;
    boost::system::error_code ec;
    if constexpr (kIsSocket) {
      if (!protocol_) {
        protocol_ = stream_.local_endpoint(ec).protocol();
        if (ec) return protocol_.reset();
      }
      unwatched_fd_ = stream_.release(ec);
      if (ec) unwatched_fd_ = -1;
    } else {
      unwatched_fd_ = stream_.release();
    }
  }

 protected:
  void start_read_some(const boost::asio::mutable_buffer& buffer,
                       boost::asio::any_completion_handler<ReadSignature> handler) override {
    if (auto ec = watch()) return fail(ec, std::move(handler));
    stream_.async_read_some(buffer, std::move(handler));
  }
  void start_write(const boost::asio::const_buffer& buffer,
                   boost::asio::any_completion_handler<WriteSignature> handler) override {
    if (auto ec = watch()) return fail(ec, std::move(handler));
    boost::asio::async_write(stream_, buffer, std::move(handler));
  }

  // Lets go of the descriptor without closing it, watched or not (libserialport closes a
  // serial port's fd itself; closing it here too could close a reused fd number).
  void forget_descriptor() {
    boost::system::error_code ignored;
    if (stream_.is_open()) {
      stream_.cancel(ignored);
      stream_.release();
    }
    unwatched_fd_ = -1;
  }

  Stream stream_;

 private:
  static constexpr bool kIsSocket = requires { typename Stream::protocol_type; };

  boost::system::error_code watch() {
    boost::system::error_code ec;
    if (unwatched_fd_ < 0) return ec;
    const int fd = std::exchange(unwatched_fd_, -1);
    if constexpr (kIsSocket) stream_.assign(*protocol_, fd, ec);
    else stream_.assign(fd, ec);
    if (ec) ::close(fd);
    return ec;
  }

  template <class Handler>
  void fail(boost::system::error_code ec, Handler handler) {
    boost::asio::post(stream_.get_executor(), boost::asio::append(std::move(handler), ec, std::size_t{0}));
  }

  std::optional<typename ProtocolOf<Stream>::type> protocol_;  // what release() forgets and assign() needs
  int unwatched_fd_ = -1;
};

// Path links open at once (the fd is opened non-blocking).
OpenResult open_tty(const boost::asio::any_io_executor& executor, const std::string& path);
OpenResult open_serial(const boost::asio::any_io_executor& executor, const std::string& path);

// Socket links connect asynchronously, bounded by `timeout` (none when it is zero or less).
void start_tcp_open(const boost::asio::any_io_executor& executor, const std::string& host, uint16_t port,
                    std::chrono::milliseconds timeout, OpenHandler handler);
void start_rfcomm_open(const boost::asio::any_io_executor& executor, const protocol::BtAddress& address,
                       uint8_t channel, std::chrono::milliseconds timeout, OpenHandler handler);

// True for a Unix98 pseudo-terminal slave (/dev/pts/N), following symlinks.
bool is_pseudo_terminal(const std::string& path);

}  // namespace shimmercal::links::detail
