# An out-of-tree bayesid optimizer plugin: template_spg (template_spg.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_optimizer_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(optimizer_template_spg SOURCES template_spg.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  set(data "${CMAKE_CURRENT_SOURCE_DIR}/data.csv")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_spg.unknown_without_plugin COMMAND bayesid::cli check optimizer template_spg)
  set_tests_properties(template_spg.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown optimizer 'template_spg'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_spg.check COMMAND bayesid::cli check optimizer template_spg)
  set_tests_properties(template_spg.check PROPERTIES ENVIRONMENT "${here}")
  add_test(NAME template_spg.uses COMMAND bayesid::cli fit --spec "fir(n=10, kernel=tc) | ml(optimizer=template_spg) | eb" --data ${data})
  set_tests_properties(template_spg.uses PROPERTIES ENVIRONMENT "${here}" PASS_REGULAR_EXPRESSION "\"evidence\"")
endif()
