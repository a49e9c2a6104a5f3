# The daemon side (I/O). Each area is a subdirectory with its own library; the shimmercald
# executable links them. Add one add_subdirectory line per area.
add_subdirectory(links)
add_subdirectory(sim)
add_subdirectory(devices)
add_subdirectory(calibration)
add_subdirectory(server)
add_subdirectory(storage)

include(GNUInstallDirs)

# shimmercald_lib: the process around the libraries (configuration, logging, systemd
# notification, the test source, start-up and shutdown), kept apart from main.cpp so that
# tests can link it.
add_library(shimmercald_lib STATIC app.cpp config.cpp device_publisher.cpp logging.cpp systemd_notify.cpp test_source.cpp)
target_link_libraries(shimmercald_lib PUBLIC shimmercal_server shimmercal_devices shimmercal_calibration shimmercal_simhost shimmercal_storage
  PkgConfig::LIBSYSTEMD PRIVATE shimmercal_warnings)
target_compile_definitions(shimmercald_lib PRIVATE
  SHIMMERCAL_VERSION="${PROJECT_VERSION}"
  SHIMMERCAL_DEFAULT_WEB_ROOT="${CMAKE_INSTALL_FULL_DATADIR}/shimmercal/web")

add_executable(shimmercald main.cpp)
target_link_libraries(shimmercald PRIVATE shimmercald_lib shimmercal_warnings)
target_compile_definitions(shimmercald PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
install(TARGETS shimmercald RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/shimmercal/web)

# The generated references (docs/api.md, docs/configuration.md); a test fails when the
# committed files differ from what the binary prints.
add_custom_target(api-doc
  COMMAND shimmercald --print-api-doc > ${PROJECT_SOURCE_DIR}/docs/api.md
  DEPENDS shimmercald VERBATIM)
add_custom_target(config-doc
  COMMAND shimmercald --print-config-doc > ${PROJECT_SOURCE_DIR}/docs/configuration.md
  DEPENDS shimmercald VERBATIM)
