# An out-of-tree bayesid plugin: the exponential (Ornstein–Uhlenbeck) kernel.
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build
#   BAYESID_PLUGIN_PATH=$PWD/build bayesid plugins template_exp
#
# See README.md here and docs/writing-a-plugin.md in the bayesid tree.
cmake_minimum_required(VERSION 3.22)
project(bayesid_plugin_template VERSION 0.1.0 LANGUAGES CXX)

# The SDK: the target bayesid::bayesid, the function bayesid_add_plugin(), the CLI as
# bayesid::cli, and bayesid_PLUGIN_INSTALL_DIR (where bayesid keeps its own plugins).
find_package(bayesid 0.1 REQUIRED)

# One MODULE library, bayesid_kernel_template_exp.so, in this build folder, built with
# hidden visibility so that it exports exactly one symbol (BAYESID_PLUGIN).
bayesid_add_plugin(kernel_template_exp SOURCES template_exp.cpp)

# `cmake --install build --prefix P`: installs the plugin into P/lib/bayesid/plugins.
# With P = bayesid's own prefix, bayesid finds it without BAYESID_PLUGIN_PATH.
install(TARGETS kernel_template_exp LIBRARY DESTINATION "${bayesid_PLUGIN_INSTALL_DIR}")

# Test the plugin the way LLVM tests pass plugins: the same spec fails while the
# plugin's folder is not on the search path, and works once it is.
include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(spec "fir(n=10, kernel=template_exp) | ls")
  add_test(NAME template_exp.unknown_without_plugin COMMAND bayesid::cli explain "${spec}")
  set_tests_properties(template_exp.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH="
    PASS_REGULAR_EXPRESSION "unknown kernel 'template_exp'")
  add_test(NAME template_exp.found_on_plugin_path COMMAND bayesid::cli explain "${spec}")
  set_tests_properties(template_exp.found_on_plugin_path PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}"
    PASS_REGULAR_EXPRESSION "kernel=template_exp\\(ell0=5.0, ell_max=1000.0\\)")
  add_test(NAME template_exp.bad_configuration COMMAND bayesid::cli explain
    "fir(n=10, kernel=template_exp(ell0=50, ell_max=20)) | ls")
  set_tests_properties(template_exp.bad_configuration PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}"
    PASS_REGULAR_EXPRESSION "ell0 = 50 must not exceed ell_max = 20")
endif()
