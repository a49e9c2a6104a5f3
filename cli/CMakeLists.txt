# shimmercal: the offline command line (solve a run recording without a device, read the
# daemon's history file, parameter files) and a small client of a running daemon.
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/mqtt_client.cpp)

# The synchronous MQTT client of `shimmercal lab` (libmosquitto), a library of its own so that
# the lab's tests drive the broker with the same code.
add_library(shimmercal_mqtt_client STATIC mqtt_client.cpp)
target_link_libraries(shimmercal_mqtt_client PUBLIC shimmercal_core PRIVATE PkgConfig::LIBMOSQUITTO shimmercal_warnings)

if(CLI_SOURCES)
  add_executable(shimmercal ${CLI_SOURCES})
  # Boost.Beast for `shimmercal params ... --device` (a running daemon), in rpc_client.cpp only.
  target_link_libraries(shimmercal PRIVATE shimmercal_core shimmercal_storage shimmercal_mqtt_client Boost::headers Threads::Threads
    shimmercal_warnings)
  target_compile_definitions(shimmercal PRIVATE BOOST_ASIO_NO_DEPRECATED)
  target_compile_definitions(shimmercal PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
  install(TARGETS shimmercal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  shimmercal_man_page(shimmercal 1)
endif()
