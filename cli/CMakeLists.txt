# shimmercal: the offline command line (solve a run recording without a device, read the
# daemon's history file).
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(CLI_SOURCES)
  add_executable(shimmercal ${CLI_SOURCES})
  target_link_libraries(shimmercal PRIVATE shimmercal_core shimmercal_storage shimmercal_warnings)
  target_compile_definitions(shimmercal PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
endif()
