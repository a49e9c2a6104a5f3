# shimmercal_server: the HTTP/WebSocket server (Boost.Beast), the notification hub, the
# per-client send queue, metrics, static files and access rules. Beast is instantiated only
# in http.cpp and websocket.cpp.
add_library(shimmercal_server STATIC
  access.cpp
  connection_table.cpp
  http.cpp
  metrics.cpp
  notification_hub.cpp
  send_queue.cpp
  server_state.cpp
  static_files.cpp
  stream_registry.cpp
  websocket.cpp)
target_link_libraries(shimmercal_server
  PUBLIC shimmercal_api spdlog::spdlog Boost::headers Threads::Threads
  PRIVATE shimmercal_warnings)
# Boost.Asio with an io_context, no deprecated interfaces.
target_compile_definitions(shimmercal_server PUBLIC BOOST_ASIO_NO_DEPRECATED)
