# An out-of-tree bayesid sampler plugin: template_rwm (template_rwm.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_sampler_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(sampler_template_rwm SOURCES template_rwm.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_rwm.unknown_without_plugin COMMAND bayesid::cli check sampler template_rwm)
  set_tests_properties(template_rwm.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown sampler 'template_rwm'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_rwm.check COMMAND bayesid::cli check sampler template_rwm)
  set_tests_properties(template_rwm.check PROPERTIES ENVIRONMENT "${here}")
endif()
