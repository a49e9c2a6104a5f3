#pragma once
// The layer under a WebSocket session's Beast stream that lets several queued messages
// leave in one socket write. Beast writes one message per async_write, each with its own
// send call; with 32 devices streaming to one client that is ~1300 sends per second, and on
// a VM each send costs 10-25 us. While the session says more messages follow, writes are
// copied into `pending_` and complete at once; the first write after that goes out together
// with everything gathered, as one gathered send. Included by websocket.cpp only, which
// keeps its instantiations in that translation unit.
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/bind_handler.hpp>
#include <boost/beast/core/buffers_cat.hpp>
#include <boost/beast/core/error.hpp>
#include <boost/beast/core/role.hpp>
#include <boost/beast/websocket/teardown.hpp>
#include <cstddef>
#include <string>
#include <utility>

#include "daemon/server/metrics.hpp"

namespace shimmercal::server {

class GatheringSocket {
 public:
  using socket_type = boost::asio::generic::stream_protocol::socket;  // TCP or a Unix socket
  using executor_type = socket_type::executor_type;
  using next_layer_type = socket_type;

  GatheringSocket(socket_type&& socket, Counter& gathered_writes)
      : socket_(std::move(socket)), gathered_writes_(gathered_writes) {}

  executor_type get_executor() noexcept { return socket_.get_executor(); }
  socket_type& next_layer() noexcept { return socket_; }
  const socket_type& next_layer() const noexcept { return socket_; }

  // The session sets this while more messages of the batch it is writing follow the one it
  // is about to write, and clears it before the batch's last one (a batch is what was queued
  // when it began: send_queue.hpp). Gathering also stops at max_pending_bytes, so a long
  // batch goes out in bounded sends.
  void set_more_follows(bool more) noexcept { more_follows_ = more; }

  template <class MutableBufferSequence, class ReadHandler>
  auto async_read_some(const MutableBufferSequence& buffers, ReadHandler&& handler) {
    return socket_.async_read_some(buffers, std::forward<ReadHandler>(handler));
  }

  template <class ConstBufferSequence, class WriteHandler>
  auto async_write_some(const ConstBufferSequence& buffers, WriteHandler&& handler) {
    return boost::asio::async_initiate<WriteHandler, void(boost::beast::error_code, std::size_t)>(
        [this](auto h, const ConstBufferSequence& b) { initiate_write(std::move(h), b); }, handler, buffers);
  }

  // Writes what is gathered, then tears the socket down (Beast's closing handshake ends here).
  template <class TeardownHandler>
  void async_teardown(boost::beast::role_type role, TeardownHandler&& handler) {
    if (pending_.empty()) {
      boost::beast::websocket::async_teardown(role, socket_, std::forward<TeardownHandler>(handler));
      return;
    }
    auto ex = boost::asio::get_associated_executor(handler, socket_.get_executor());
    boost::asio::async_write(
        socket_, boost::asio::buffer(pending_),
        boost::asio::bind_executor(ex, [this, role, h = std::forward<TeardownHandler>(handler)](
                                           boost::beast::error_code, std::size_t) mutable {
          pending_.clear();
          boost::beast::websocket::async_teardown(role, socket_, std::move(h));
        }));
  }

  void teardown(boost::beast::role_type role, boost::beast::error_code& ec) {
    if (!pending_.empty()) {
      boost::asio::write(socket_, boost::asio::buffer(pending_), ec);
      pending_.clear();
    }
    boost::beast::websocket::teardown(role, socket_, ec);
  }

  static constexpr std::size_t max_pending_bytes = 256u << 10;

 private:
  template <class Handler, class ConstBufferSequence>
  void initiate_write(Handler&& handler, const ConstBufferSequence& buffers) {
    const std::size_t n = boost::asio::buffer_size(buffers);
    if (more_follows_ && pending_.size() + n <= max_pending_bytes) {
      const std::size_t at = pending_.size();
      pending_.resize(at + n);
      boost::asio::buffer_copy(boost::asio::buffer(pending_.data() + at, n), buffers);
      boost::asio::post(socket_.get_executor(),
                        boost::beast::bind_front_handler(std::forward<Handler>(handler), boost::beast::error_code{}, n));
      return;
    }
    if (pending_.empty()) {
      socket_.async_write_some(buffers, std::forward<Handler>(handler));
      return;
    }
    // Everything gathered plus this write, in one send; the caller hears only of its own bytes.
    gathered_writes_.inc();
    auto ex = boost::asio::get_associated_executor(handler, socket_.get_executor());
    boost::asio::async_write(socket_, boost::beast::buffers_cat(boost::asio::buffer(pending_), buffers),
                             boost::asio::bind_executor(ex, [this, n, h = std::forward<Handler>(handler)](
                                                                boost::beast::error_code ec, std::size_t) mutable {
                               pending_.clear();
                               std::move(h)(ec, ec ? std::size_t{0} : n);
                             }));
  }

  socket_type socket_;
  std::string pending_;
  Counter& gathered_writes_;
  bool more_follows_ = false;
};

// Beast's websocket stream finds these by argument-dependent lookup.
inline void teardown(boost::beast::role_type role, GatheringSocket& socket, boost::beast::error_code& ec) {
  socket.teardown(role, ec);
}

template <class TeardownHandler>
void async_teardown(boost::beast::role_type role, GatheringSocket& socket, TeardownHandler&& handler) {
  socket.async_teardown(role, std::forward<TeardownHandler>(handler));
}

}  // namespace shimmercal::server
