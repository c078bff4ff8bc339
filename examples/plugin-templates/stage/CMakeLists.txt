# An out-of-tree bayesid stage plugin: template_ridge (template_ridge.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_stage_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(stage_template_ridge SOURCES template_ridge.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  set(data "${CMAKE_CURRENT_SOURCE_DIR}/data.csv")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_ridge.unknown_without_plugin COMMAND bayesid::cli check stage template_ridge)
  set_tests_properties(template_ridge.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown stage 'template_ridge'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_ridge.check COMMAND bayesid::cli check stage template_ridge)
  set_tests_properties(template_ridge.check PROPERTIES ENVIRONMENT "${here}")
  add_test(NAME template_ridge.uses COMMAND bayesid::cli fit --spec "fir(n=10) | template_ridge(alpha=0.5)" --data ${data})
  set_tests_properties(template_ridge.uses PROPERTIES ENVIRONMENT "${here}" PASS_REGULAR_EXPRESSION "\"g\"")
endif()
