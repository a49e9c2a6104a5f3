# The dashboard's browser tests: playwright-core (npm, pinned in package-lock.json) driving
# Debian's Chromium against the real shimmercald with emulated devices, on loopback. One
# CTest test per file, so ctest -j runs files side by side. scripts/setup installs node, the
# npm packages and Chromium; without them the tests are skipped, with a message, not passed.
find_program(NODE_EXECUTABLE node)
set(SHIMMERCAL_CHROMIUM /usr/bin/chromium CACHE FILEPATH "Chromium the browser tests drive")
file(GLOB WEB_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.test.mjs)
foreach(test_file ${WEB_TESTS})
  get_filename_component(name ${test_file} NAME_WE)
  add_test(NAME web.${name}
    COMMAND ${CMAKE_COMMAND} -E env
      SHIMMERCAL_DAEMON=$<TARGET_FILE:shimmercald>
      SHIMMERCAL_CHROMIUM=${SHIMMERCAL_CHROMIUM}
      SHIMMERCAL_WEB_ARTIFACTS=${CMAKE_CURRENT_BINARY_DIR}/artifacts
      ${CMAKE_CURRENT_SOURCE_DIR}/run-test ${test_file})
  set_tests_properties(web.${name} PROPERTIES TIMEOUT 600 LABELS web SKIP_RETURN_CODE 77)
endforeach()
# The responsiveness figures are only meaningful on an otherwise idle machine.
if(TEST web.perf)
  set_tests_properties(web.perf PROPERTIES RUN_SERIAL TRUE)
endif()
