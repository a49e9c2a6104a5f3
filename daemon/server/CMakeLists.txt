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
# No BOOST_ASIO_NO_DEPRECATED here: it changes templates that every Asio unit of the program
# instantiates (how an executor is adapted and queried), and the links, devices and emulator
# are built without it; one program with both is an ODR violation, which the sanitizer build
# turned into a garbage service pointer in the emulator's acceptor (docs/reliability.md, "Soak").
