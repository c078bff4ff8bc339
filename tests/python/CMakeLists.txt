# The Python package's tests (pytest), against the build tree's package and CLI. Not in the
# sanitizer build: its module would need the ASan runtime preloaded into Python.
if(NOT TARGET _bayesid OR CMAKE_CXX_FLAGS MATCHES "sanitize")
  return()
endif()
add_test(NAME "python: the bayesid package (pytest)"
  COMMAND "${BAYESID_PYTHON_EXECUTABLE}" -m pytest -q -p no:cacheprovider "${CMAKE_CURRENT_SOURCE_DIR}")
set_tests_properties("python: the bayesid package (pytest)" PROPERTIES
  ENVIRONMENT "PYTHONPATH=${BAYESID_PYTHON_BUILD_DIR};BAYESID_PLUGIN_PATH=;BAYESID_CLI=$<TARGET_FILE:bayesid_cli>;BAYESID_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  TIMEOUT 600)
