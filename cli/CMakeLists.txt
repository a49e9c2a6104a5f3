# shimmercal: the offline command line (solve a run recording without a device, read the
# daemon's history file, parameter files) and a small client of a running daemon.
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(CLI_SOURCES)
  add_executable(shimmercal ${CLI_SOURCES})
  # Boost.Beast for `shimmercal params ... --device` (a running daemon), in rpc_client.cpp only.
  target_link_libraries(shimmercal PRIVATE shimmercal_core shimmercal_storage Boost::headers Threads::Threads
    shimmercal_warnings)
  target_compile_definitions(shimmercal PRIVATE BOOST_ASIO_NO_DEPRECATED)
  target_compile_definitions(shimmercal PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
  install(TARGETS shimmercal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  shimmercal_man_page(shimmercal 1)
endif()
