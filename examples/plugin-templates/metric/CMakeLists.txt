# An out-of-tree bayesid metric plugin: template_gain_error (template_gain_error.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_metric_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(metric_template_gain_error SOURCES template_gain_error.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_gain_error.unknown_without_plugin COMMAND bayesid::cli check metric template_gain_error)
  set_tests_properties(template_gain_error.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown metric 'template_gain_error'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_gain_error.check COMMAND bayesid::cli check metric template_gain_error)
  set_tests_properties(template_gain_error.check PROPERTIES ENVIRONMENT "${here}")
  # Used by a study: every run scored, the metric in the summary.
  add_test(NAME template_gain_error.study COMMAND bayesid::cli study --data "bank(systems=2, N=200, seed=3)"
    --estimator "EB=fir(n=20) | ml | eb" --metric template_gain_error --plot none --jobs 1 --quiet
    --out ${CMAKE_CURRENT_BINARY_DIR}/study)
  set_tests_properties(template_gain_error.study PROPERTIES ENVIRONMENT "${here}")
  add_test(NAME template_gain_error.summary COMMAND ${CMAKE_COMMAND} -E cat ${CMAKE_CURRENT_BINARY_DIR}/study/summary.txt)
  set_tests_properties(template_gain_error.summary PROPERTIES DEPENDS template_gain_error.study
    PASS_REGULAR_EXPRESSION "template_gain_error")
endif()
