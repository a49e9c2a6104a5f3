# libFuzzer targets, built only with clang (scripts/fuzz builds and runs them; docs/reliability.md):
#   cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DSHIMMERCAL_FUZZ=ON \
#         -DSHIMMERCAL_TESTS=OFF -DSHIMMERCAL_BENCHMARKS=OFF
#   ninja -C build-fuzz fuzz-targets
#   build-fuzz/tests/fuzz/device_uri_fuzz -max_total_time=60 NEW_INPUTS_DIR tests/fuzz/corpus/device_uri
# The top-level CMakeLists.txt instruments every library of this build (fuzzer-no-link, ASan,
# UBSan); each target here adds the fuzzer runtime (its main).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SHIMMERCAL_FUZZ needs clang++ (libFuzzer)")
endif()

# Targets on core alone: no Asio, no daemon code, so they build in a fraction of the time.
set(SHIMMERCAL_CORE_FUZZERS stream_parser_fuzz recording_fuzz parameter_ini_fuzz device_uri_fuzz calib_dump_fuzz
  inquiry_fuzz)
foreach(name ${SHIMMERCAL_CORE_FUZZERS})
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE shimmercal_core shimmercal_warnings)
endforeach()

# The JSON-RPC envelope and dispatcher with the daemon's real method table (rpc_world.hpp):
# needs the device, calibration and history libraries (Asio, SQLite) and the three Beast-free
# units of the daemon that the subscription methods use.
add_library(shimmercal_rpc_world STATIC ${CMAKE_CURRENT_SOURCE_DIR}/rpc_world.cpp
  ${PROJECT_SOURCE_DIR}/daemon/device_publisher.cpp
  ${PROJECT_SOURCE_DIR}/daemon/server/notification_hub.cpp
  ${PROJECT_SOURCE_DIR}/daemon/server/stream_registry.cpp)
target_link_libraries(shimmercal_rpc_world PUBLIC shimmercal_calibration shimmercal_devices shimmercal_storage
  spdlog::spdlog PRIVATE shimmercal_warnings)
add_executable(jsonrpc_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/jsonrpc_fuzz.cpp)
target_link_options(jsonrpc_fuzz PRIVATE -fsanitize=fuzzer)
target_link_libraries(jsonrpc_fuzz PRIVATE shimmercal_rpc_world shimmercal_warnings)

# Write the seed corpora (tests/fuzz/corpus/<target>/) from the emulator, the sample
# recordings, the parameter-file writer and the method table: scripts/fuzz --make-corpus.
add_executable(make_fuzz_corpus ${CMAKE_CURRENT_SOURCE_DIR}/make_fuzz_corpus.cpp)
target_link_options(make_fuzz_corpus PRIVATE -fsanitize=fuzzer-no-link)
target_link_libraries(make_fuzz_corpus PRIVATE shimmercal_core shimmercal_warnings)
add_executable(make_jsonrpc_corpus ${CMAKE_CURRENT_SOURCE_DIR}/make_jsonrpc_corpus.cpp)
target_link_options(make_jsonrpc_corpus PRIVATE -fsanitize=fuzzer-no-link)
target_link_libraries(make_jsonrpc_corpus PRIVATE shimmercal_rpc_world shimmercal_warnings)

add_custom_target(fuzz-targets DEPENDS ${SHIMMERCAL_CORE_FUZZERS} jsonrpc_fuzz)
