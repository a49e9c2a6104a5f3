# shimmercal-soak: the real shimmercald with emulated devices under device and client faults
# for a given time, printing a PASS/FAIL line per criterion (docs/reliability.md, "Soak").
# Its own program, like the load programs; the WebSocket and HTTP clients are the integration
# tests' (no Beast code of its own). A 60-second variant runs under CTest with the label
# `soak`, alone (it streams 16 devices at 512 Hz and would disturb tests run beside it).
add_executable(shimmercal-soak soak.cpp)
target_compile_definitions(shimmercal-soak PRIVATE
  SHIMMERCAL_BINARY_DIR="${PROJECT_BINARY_DIR}" SHIMMERCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(shimmercal-soak PRIVATE shimmercal_test_rpc_client shimmercal_storage shimmercal_warnings)
add_dependencies(shimmercal-soak shimmercald)
add_test(NAME soak_60s COMMAND shimmercal-soak --daemon $<TARGET_FILE:shimmercald> --duration-s 60)
set_tests_properties(soak_60s PROPERTIES LABELS soak TIMEOUT 300 RUN_SERIAL TRUE)
