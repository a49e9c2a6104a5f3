# Google Benchmark programs. They print figures; they are built by default and run by hand
# (see docs/performance.md), never as timed unit tests.
find_package(benchmark REQUIRED)
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE shimmercal_core shimmercal_api shimmercal_server benchmark::benchmark
    shimmercal_warnings)
endforeach()

# The load program drives the real daemon binary through the integration tests' helpers.
if(TARGET server_load_bench)
  target_compile_definitions(server_load_bench PRIVATE
    SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(server_load_bench PRIVATE shimmercal_test_rpc_client)
  add_dependencies(server_load_bench shimmercald)
endif()

# daemon_load: its own program (not Google Benchmark): the real daemon with a separate
# shimmer-sim process streaming and WebSocket subscribers; prints throughput, CPU, latency, drops and RSS.
add_executable(daemon_load daemon_load.cpp)
target_compile_definitions(daemon_load PRIVATE
  SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_definitions(daemon_load PRIVATE SHIMMER_SIM_PATH="$<TARGET_FILE:shimmer-sim>")
target_link_libraries(daemon_load PRIVATE shimmercal_test_rpc_client GTest::gtest shimmercal_warnings)
add_dependencies(daemon_load shimmercald shimmer-sim)

if(TARGET history_bench)
  target_link_libraries(history_bench PRIVATE shimmercal_storage)
  target_compile_definitions(history_bench PRIVATE SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# lab_load: its own program: what the lab's MQTT link costs (publishing with and without live
# data, RPC latency through a private Mosquitto); prints the figures of docs/performance.md.
add_executable(lab_load lab_load.cpp)
target_compile_definitions(lab_load PRIVATE
  SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(lab_load PRIVATE shimmercal_test_rpc_client shimmercal_mqtt_client shimmercal_warnings)
add_dependencies(lab_load shimmercald)
