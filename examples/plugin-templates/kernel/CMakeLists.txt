# An out-of-tree bayesid kernel plugin: the exponential (Ornstein–Uhlenbeck) kernel.
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
#
# See README.md here and docs/writing-a-plugin.md in the bayesid tree.
cmake_minimum_required(VERSION 3.22)
project(bayesid_kernel_template VERSION 0.1.0 LANGUAGES CXX)

# The SDK: the target bayesid::sdk (what a plugin links), bayesid_add_plugin(), the CLI as
# bayesid::cli, and Release as the default build type.
find_package(bayesid 0.1 REQUIRED)

# One MODULE library, bayesid_kernel_template_exp.so, in this build folder, built with
# hidden visibility so that it exports exactly one symbol (BAYESID_PLUGIN).
# `cmake --install` puts it into <prefix>/lib/bayesid/plugins.
bayesid_add_plugin(kernel_template_exp SOURCES template_exp.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  # The LLVM way: the same spec fails while the plugin's folder is not on the search
  # path, and works once it is.
  set(spec "fir(n=10, kernel=template_exp) | ls")
  add_test(NAME template_exp.unknown_without_plugin COMMAND bayesid::cli explain "${spec}")
  set_tests_properties(template_exp.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown kernel 'template_exp'")
  add_test(NAME template_exp.found_on_plugin_path COMMAND bayesid::cli explain "${spec}")
  set_tests_properties(template_exp.found_on_plugin_path PROPERTIES ENVIRONMENT "${here}"
    PASS_REGULAR_EXPRESSION "kernel=template_exp\\(ell0=5.0, ell_max=1000.0\\)")
  add_test(NAME template_exp.bad_configuration COMMAND bayesid::cli explain
    "fir(n=10, kernel=template_exp(ell0=50, ell_max=20)) | ls")
  set_tests_properties(template_exp.bad_configuration PROPERTIES ENVIRONMENT "${here}"
    PASS_REGULAR_EXPRESSION "ell0 = 50 must not exceed ell_max = 20")
  # The conformance run: symmetry, PSD, ∂K/∂η against finite differences, names, ...
  add_test(NAME template_exp.check COMMAND bayesid::cli check kernel template_exp)
  set_tests_properties(template_exp.check PROPERTIES ENVIRONMENT "${here}")
  # The same checks from C++ (bayesid/testing.hpp), plus the closed form, with doctest.
  find_package(doctest QUIET)
  if(doctest_FOUND)
    add_executable(test_template_exp test_template_exp.cpp)
    target_link_libraries(test_template_exp PRIVATE bayesid::sdk doctest::doctest)
    target_compile_definitions(test_template_exp PRIVATE
      PLUGIN_FILE="$<TARGET_FILE:kernel_template_exp>")
    add_dependencies(test_template_exp kernel_template_exp)
    add_test(NAME template_exp.conformance COMMAND test_template_exp)
  endif()
endif()
