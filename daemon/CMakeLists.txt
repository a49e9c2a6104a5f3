# The daemon side (I/O). Each area is a subdirectory with its own library; the shimmercald
# executable links them. Add one add_subdirectory line per area.
add_subdirectory(links)
add_subdirectory(sim)
add_subdirectory(devices)
add_subdirectory(calibration)
add_subdirectory(server)
add_subdirectory(storage)
add_subdirectory(mqtt)

include(GNUInstallDirs)

# shimmercald_lib: the process around the libraries (configuration, logging, systemd
# notification and socket activation, the generated token, the test source, start-up and
# shutdown), kept apart from main.cpp so that tests can link it.
add_library(shimmercald_lib STATIC access_token.cpp app.cpp config.cpp device_publisher.cpp logging.cpp manual.cpp
  socket_activation.cpp systemd_notify.cpp test_source.cpp web_root.cpp)
target_link_libraries(shimmercald_lib PUBLIC shimmercal_server shimmercal_devices shimmercal_calibration shimmercal_simhost shimmercal_storage
  shimmercal_mqtt
  PkgConfig::LIBSYSTEMD PRIVATE shimmercal_warnings)
target_compile_definitions(shimmercald_lib PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
# The dashboard relative to the installed executable (sbin -> share/shimmercal/web), so one
# binary works under any prefix; a binary in this build tree serves the source tree's web/.
# Only web_root.cpp sees these paths.
file(RELATIVE_PATH shimmercal_web_from_exe ${CMAKE_INSTALL_FULL_SBINDIR} ${CMAKE_INSTALL_FULL_DATADIR}/shimmercal/web)
set_source_files_properties(web_root.cpp PROPERTIES COMPILE_DEFINITIONS
  "SHIMMERCAL_WEB_ROOT_FROM_EXE=\"${shimmercal_web_from_exe}\";SHIMMERCAL_BUILD_DIR=\"${PROJECT_BINARY_DIR}\";SHIMMERCAL_SOURCE_WEB_ROOT=\"${PROJECT_SOURCE_DIR}/web\"")

add_executable(shimmercald main.cpp)
target_link_libraries(shimmercald PRIVATE shimmercald_lib shimmercal_warnings)
target_compile_definitions(shimmercald PRIVATE SHIMMERCAL_VERSION="${PROJECT_VERSION}")
install(TARGETS shimmercald RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
# The dashboard with its vendored libraries (web/vendor, filled by scripts/setup).
install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/shimmercal/web)
shimmercal_man_page(shimmercald 8)

# The generated references (docs/api.md, docs/configuration.md); a test fails when the
# committed files differ from what the binary prints.
add_custom_target(api-doc
  COMMAND shimmercald --print-api-doc > ${PROJECT_SOURCE_DIR}/docs/api.md
  DEPENDS shimmercald VERBATIM)
add_custom_target(config-doc
  COMMAND shimmercald --print-config-doc > ${PROJECT_SOURCE_DIR}/docs/configuration.md
  DEPENDS shimmercald VERBATIM)
