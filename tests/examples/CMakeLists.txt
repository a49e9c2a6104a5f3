# Each example of docs/examples calibrates every sensor of an emulated Shimmer3 through the
# real daemon (--simulate 1 --simulate-fast). A missing tool (jq, curl) skips the test.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  set(example_runner ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/run_example.py
      --daemon $<TARGET_FILE:shimmercald>)
  add_test(NAME docs_example_shell
    COMMAND ${example_runner} --needs bash --needs curl --needs jq -- bash ${PROJECT_SOURCE_DIR}/docs/examples/calibrate.sh)
  add_test(NAME docs_example_python
    COMMAND ${example_runner} -- ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/docs/examples/calibrate.py)
  set_tests_properties(docs_example_shell docs_example_python PROPERTIES
    TIMEOUT 600 SKIP_RETURN_CODE 77 LABELS "integration;examples")
endif()
