# Integration tests: real binaries (shimmercald, shimmer-sim) and real links on loopback.
# Each area registers its tests with shimmercal_integration_test(); tests are bounded in time.
function(shimmercal_integration_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main shimmercal_warnings)
  target_compile_definitions(${name} PRIVATE
    SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS integration)
endfunction()

# The HTTP and WebSocket test clients (rpc_client.hpp): their Beast code is compiled once here,
# not in every test that uses them.
add_library(shimmercal_test_rpc_client STATIC rpc_client.cpp)
target_link_libraries(shimmercal_test_rpc_client PUBLIC Boost::headers nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE shimmercal_warnings)

# Registered areas (one line each):

# links: device links over ptys, loopback TCP and the host's Bluetooth stack; discovery against
# python-dbusmock's BlueZ on a private bus. Debian installs python3-dbusmock for the system
# interpreter; a python3 found first in PATH (pyenv, a venv) may not have it.
find_program(SHIMMERCAL_PYTHON3 python3)
set(SHIMMERCAL_DBUSMOCK_PYTHON "")
foreach(candidate ${SHIMMERCAL_PYTHON3} /usr/bin/python3)
  execute_process(COMMAND ${candidate} -c "import dbus, dbusmock"
    RESULT_VARIABLE dbusmock_missing OUTPUT_QUIET ERROR_QUIET)
  if(dbusmock_missing EQUAL 0)
    set(SHIMMERCAL_DBUSMOCK_PYTHON ${candidate})
    break()
  endif()
endforeach()
shimmercal_integration_test(links_test TIMEOUT 120 SOURCES links_test.cpp LIBS shimmercal_links)
target_compile_definitions(links_test PRIVATE SHIMMERCAL_DBUSMOCK_PYTHON="${SHIMMERCAL_DBUSMOCK_PYTHON}")
shimmercal_integration_test(cli_tests TIMEOUT 120 SOURCES cli/cli_test.cpp LIBS shimmercal_core)
add_dependencies(cli_tests shimmercal)
shimmercal_integration_test(shimmer_sim_test SOURCES shimmer_sim_test.cpp LIBS nlohmann_json::nlohmann_json TIMEOUT 120)
add_dependencies(shimmer_sim_test shimmer-sim)
target_compile_definitions(shimmer_sim_test PRIVATE SHIMMER_SIM_PATH="$<TARGET_FILE:shimmer-sim>")
shimmercal_integration_test(server_test SOURCES server_test.cpp LIBS shimmercal_test_rpc_client TIMEOUT 120)
add_dependencies(server_test shimmercald)

# Access on a shared machine: per-client connection limits, socket activation (systemd's
# systemd-socket-activate; skipped without it), the Unix socket and the CLI over it, the
# token on loopback.
shimmercal_integration_test(access_test SOURCES access_test.cpp LIBS shimmercal_test_rpc_client TIMEOUT 120)
add_dependencies(access_test shimmercald shimmercal)

# devices: the device manager and its connections against the real shimmer-sim (pty and TCP).
shimmercal_integration_test(devices_test SOURCES devices_test.cpp LIBS shimmercal_devices TIMEOUT 240)
add_dependencies(devices_test shimmer-sim)
target_compile_definitions(devices_test PRIVATE SHIMMER_SIM_PATH="$<TARGET_FILE:shimmer-sim>")

# calibration: the calibration service and its methods, in process, on the device manager and
# the real shimmer-sim (--fast pacing), driven through the JSON-RPC dispatcher.
shimmercal_integration_test(calibration_test SOURCES calibration_test.cpp LIBS shimmercal_calibration TIMEOUT 300)
add_dependencies(calibration_test shimmer-sim)
target_compile_definitions(calibration_test PRIVATE SHIMMER_SIM_PATH="$<TARGET_FILE:shimmer-sim>")


# The real shimmercald with emulated devices (--simulate) and a separate shimmer-sim process.
shimmercal_integration_test(daemon_devices_test SOURCES daemon_devices_test.cpp LIBS shimmercal_test_rpc_client
  TIMEOUT 120)
add_dependencies(daemon_devices_test shimmercald shimmer-sim)
target_compile_definitions(daemon_devices_test PRIVATE SHIMMER_SIM_PATH="$<TARGET_FILE:shimmer-sim>")

# history: history.* over HTTP with a history file seeded through the store.
shimmercal_integration_test(history_test SOURCES history_test.cpp
  LIBS shimmercal_storage SQLite::SQLite3 shimmercal_test_rpc_client TIMEOUT 120)
add_dependencies(history_test shimmercald shimmercal)

# Guided calibration through the real shimmercald over HTTP (--simulate, emulator control port).
shimmercal_integration_test(calibration_http_test SOURCES calibration_http_test.cpp
  LIBS shimmercal_core shimmercal_test_rpc_client TIMEOUT 240)
add_dependencies(calibration_http_test shimmercald)

# Parameter files through the real shimmercald (--simulate): params.exportIni / importIni end
# to end, the parameters/ folder's path rules, and SIGKILLs while files are written.
shimmercal_integration_test(parameter_files_test SOURCES parameter_files_test.cpp
  LIBS shimmercal_core shimmercal_test_rpc_client TIMEOUT 240)
add_dependencies(parameter_files_test shimmercald)

# Every method's result against its schema in /openrpc.json, one call of each on the real
# shimmercald (--simulate); a method of the table without a call fails it.
shimmercal_integration_test(result_schema_test SOURCES result_schema_test.cpp
  LIBS shimmercal_api shimmercal_test_rpc_client TIMEOUT 120)
add_dependencies(result_schema_test shimmercald)

# The installed service and the Debian package (label package): cmake --install into a scratch
# root, systemd-analyze on the units, the man pages, the config file, cpack + lintian + dpkg -x
# and the unpacked shimmercald on loopback. Needs everything installed to be built.
add_executable(package_test package_test.cpp)
target_link_libraries(package_test PRIVATE shimmercal_test_rpc_client GTest::gtest_main shimmercal_warnings)
target_compile_definitions(package_test PRIVATE
  SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SHIMMERCAL_SYSTEMD_UNIT_DIR="${SHIMMERCAL_SYSTEMD_UNIT_DIR}" SHIMMERCAL_SYSUSERS_DIR="${SHIMMERCAL_SYSUSERS_DIR}"
  SHIMMERCAL_UDEV_RULES_DIR="${SHIMMERCAL_UDEV_RULES_DIR}")
add_dependencies(package_test shimmercald shimmercal shimmer-sim man-shimmercald man-shimmercal man-shimmer-sim
  package-changelog)
gtest_discover_tests(package_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS package)
# The lab through MQTT: two real shimmercald hosts, a private Mosquitto (config, password and ACL
# files written by the test), `shimmercal lab` and its MQTT client library.
shimmercal_integration_test(lab_mqtt_test SOURCES lab_mqtt_test.cpp
  LIBS shimmercal_core shimmercal_api shimmercal_mqtt_client shimmercal_test_rpc_client TIMEOUT 300)
add_dependencies(lab_mqtt_test shimmercald shimmercal)
