# Install bayesid into a temporary prefix, build examples/plugin-templates (every kind) against the
# installed SDK with Ninja, and use the plugin from the build-tree and installed CLIs.
# Label: integration (ctest -L integration; ctest -LE integration skips it).
find_program(BAYESID_NINJA NAMES ninja ninja-build)
if(NOT BAYESID_NINJA)
  message(STATUS "ninja not found: the integration test (plugin template against the installed SDK) is not built")
  return()
endif()
bayesid_add_test(test_integration SOURCES test_install.cpp LABELS integration)
target_compile_definitions(test_integration PRIVATE
  BAYESID_CMAKE="${CMAKE_COMMAND}"
  BAYESID_CTEST="${CMAKE_CTEST_COMMAND}"
  BAYESID_NINJA="${BAYESID_NINJA}"
  BAYESID_CXX_COMPILER="${CMAKE_CXX_COMPILER}"
  BAYESID_CXX_FLAGS="${CMAKE_CXX_FLAGS}"
  BAYESID_CXX_LAUNCHER="${CMAKE_CXX_COMPILER_LAUNCHER}"
  BAYESID_INSTALL_LIBDIR="${CMAKE_INSTALL_LIBDIR}"
  BAYESID_INSTALL_BINDIR="${CMAKE_INSTALL_BINDIR}")
# The installed Python package too (step 10), when it is built.
if(TARGET _bayesid AND NOT CMAKE_CXX_FLAGS MATCHES "sanitize")
  target_compile_definitions(test_integration PRIVATE
    BAYESID_PYTHON_EXECUTABLE="${BAYESID_PYTHON_EXECUTABLE}"
    BAYESID_PYTHON_INSTALL_DIR="${BAYESID_PYTHON_INSTALL_DIR}")
endif()
