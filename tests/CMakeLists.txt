include(GoogleTest)

# Test and benchmark code is built without debug information unless asked: it is most of the
# compile and link time (gtest and json instantiations), and a failure names its file and
# line without it. The product's libraries they link keep theirs.
option(SHIMMERCAL_TEST_DEBUG_INFO "Debug information in test and benchmark code" OFF)
if(NOT SHIMMERCAL_TEST_DEBUG_INFO)
  add_compile_options(-g0)
endif()

# Unit tests for core, api and the pure parts of the daemon (queues, hub, access rules,
# config): fast, no sockets.
file(GLOB UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(unit_tests ${UNIT_SOURCES})
target_link_libraries(unit_tests PRIVATE shimmercal_core shimmercal_api shimmercald_lib GTest::gtest_main GTest::gmock shimmercal_warnings)
target_compile_definitions(unit_tests PRIVATE SHIMMERCAL_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
gtest_discover_tests(unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS unit)

# Unit tests for daemon libraries: pure parts (error mapping, name rules) and the SQLite
# history on real files in a temporary directory.
file(GLOB DAEMON_UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/daemon/*.cpp)
if(DAEMON_UNIT_SOURCES)
  add_executable(daemon_unit_tests ${DAEMON_UNIT_SOURCES})
  target_link_libraries(daemon_unit_tests PRIVATE shimmercal_links shimmercal_devices shimmercal_storage SQLite::SQLite3
    GTest::gtest_main shimmercal_warnings)
  target_compile_definitions(daemon_unit_tests PRIVATE SHIMMERCAL_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  gtest_discover_tests(daemon_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60 LABELS unit)
endif()

file(GLOB GOLDEN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/golden/*.cpp)
if(GOLDEN_SOURCES)
  add_executable(golden_tests ${GOLDEN_SOURCES})
  target_link_libraries(golden_tests PRIVATE shimmercal_core GTest::gtest_main shimmercal_warnings)
  gtest_discover_tests(golden_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60 LABELS golden)
endif()

# The parser's allocation check replaces the global operator new, so it has its own binary.
add_executable(parser_alloc_test ${CMAKE_CURRENT_SOURCE_DIR}/alloc/parser_alloc_test.cpp)
target_link_libraries(parser_alloc_test PRIVATE shimmercal_core GTest::gtest_main shimmercal_warnings)
gtest_discover_tests(parser_alloc_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60 LABELS unit)

if(SHIMMERCAL_BENCHMARKS)
  add_subdirectory(bench)
endif()

add_subdirectory(integration)
add_subdirectory(soak)
add_subdirectory(web)

# docs/examples run as written against the real shimmercald with an emulated device, so the
# documentation cannot drift from the product (tests/examples/run_example.py).
add_subdirectory(examples)
