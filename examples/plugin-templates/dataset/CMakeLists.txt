# An out-of-tree bayesid dataset plugin: template_first_order (template_first_order.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_dataset_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(dataset_template_first_order SOURCES template_first_order.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_first_order.unknown_without_plugin COMMAND bayesid::cli check dataset template_first_order)
  set_tests_properties(template_first_order.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown dataset 'template_first_order'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_first_order.check COMMAND bayesid::cli check dataset template_first_order)
  set_tests_properties(template_first_order.check PROPERTIES ENVIRONMENT "${here}")
  add_test(NAME template_first_order.uses COMMAND bayesid::cli simulate --spec "template_first_order(records=2, N=200)" --out ${CMAKE_CURRENT_BINARY_DIR}/records)
  set_tests_properties(template_first_order.uses PROPERTIES ENVIRONMENT "${here}" PASS_REGULAR_EXPRESSION "wrote 2 records")
endif()
