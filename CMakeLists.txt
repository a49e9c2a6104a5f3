cmake_minimum_required(VERSION 3.25)
project(shimmercal VERSION 0.1.0 LANGUAGES CXX)

# One build for the whole product. Everything comes from Debian 12 packages (scripts/setup);
# nothing is vendored or downloaded at build time.
option(SHIMMERCAL_TESTS "Build the GoogleTest suites" ON)
option(SHIMMERCAL_BENCHMARKS "Build the Google Benchmark programs" ON)
option(SHIMMERCAL_WERROR "Treat warnings as errors" ON)
option(SHIMMERCAL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SHIMMERCAL_FUZZ "Build the libFuzzer targets (needs clang++)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Debug information in the product's code (RelWithDebInfo and Debug): "full" (-g, the build
# type's default), "lines" (-g1: function names and line tables, so gdb backtraces and
# addr2line still work, but no local variables) or "none". Full -g makes GCC track variables
# through the optimiser, about a quarter of the product's compile CPU; the CI build
# (scripts/test) uses "lines". Test code has its own switch (SHIMMERCAL_TEST_DEBUG_INFO).
set(SHIMMERCAL_DEBUG_INFO full CACHE STRING "Debug information in product code: full, lines or none")
set_property(CACHE SHIMMERCAL_DEBUG_INFO PROPERTY STRINGS full lines none)
if(SHIMMERCAL_DEBUG_INFO STREQUAL "lines")
  add_compile_options(-g1)
elseif(SHIMMERCAL_DEBUG_INFO STREQUAL "none")
  add_compile_options(-g0)
elseif(NOT SHIMMERCAL_DEBUG_INFO STREQUAL "full")
  message(FATAL_ERROR "SHIMMERCAL_DEBUG_INFO must be full, lines or none, not '${SHIMMERCAL_DEBUG_INFO}'")
endif()

add_library(shimmercal_warnings INTERFACE)
target_compile_options(shimmercal_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wnon-virtual-dtor -Woverloaded-virtual -Wcast-align -Wformat=2 -Wimplicit-fallthrough)
if(SHIMMERCAL_WERROR)
  target_compile_options(shimmercal_warnings INTERFACE -Werror)
endif()
# The fuzz build instruments every library (coverage for libFuzzer, ASan, UBSan) so the fuzzer
# sees and checks the code under test, not only the target's own file; tests/fuzz links the
# fuzzer runtime into each target.
if(SHIMMERCAL_FUZZ)
  # -fno-sanitize=function: clang 14's function-signature check cannot place its prologue data
  # in the split parts of a coroutine ("Cannot represent a difference across sections").
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize=function
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(SHIMMERCAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Link with lld when the toolchain has it (scripts/setup installs it): it links the test
# programs several times faster than the default linker on this 2-core budget.
option(SHIMMERCAL_LLD "Link with lld when available" ON)
if(SHIMMERCAL_LLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=lld" SHIMMERCAL_HAVE_LLD)
  if(SHIMMERCAL_HAVE_LLD)
    add_link_options(-fuse-ld=lld)
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(Boost 1.81 REQUIRED CONFIG)
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBSERIALPORT REQUIRED IMPORTED_TARGET libserialport)
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# The lab's MQTT broker (daemon/mqtt, `shimmercal lab`): libmosquitto, and OpenSSL for its TLS.
pkg_check_modules(LIBMOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)
find_package(OpenSSL REQUIRED)

include(cmake/Install.cmake)

add_subdirectory(core)
add_subdirectory(api)
add_subdirectory(daemon)
add_subdirectory(cli)
# The service around the programs: systemd units, sysusers.d, udev, the config file, docs.
add_subdirectory(systemd)
include(cmake/Packaging.cmake)

# The libFuzzer targets (tests/fuzz, docs/reliability.md); independent of the test suites so
# that scripts/fuzz can build them alone with clang.
if(SHIMMERCAL_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(SHIMMERCAL_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
