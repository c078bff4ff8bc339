# An out-of-tree bayesid model plugin: template_fir (template_fir.cpp).
#
#   cmake -S . -B build -G Ninja -DCMAKE_PREFIX_PATH=/where/bayesid/is/installed
#   cmake --build build && ctest --test-dir build
#   cmake --install build --prefix /where/bayesid/is/installed    # then bayesid finds it
cmake_minimum_required(VERSION 3.22)
project(bayesid_model_template VERSION 0.1.0 LANGUAGES CXX)
find_package(bayesid 0.1 REQUIRED)

bayesid_add_plugin(model_template_fir SOURCES template_fir.cpp)

include(CTest)
if(BUILD_TESTING AND TARGET bayesid::cli)
  set(here "BAYESID_PLUGIN_PATH=${CMAKE_CURRENT_BINARY_DIR}")
  set(data "${CMAKE_CURRENT_SOURCE_DIR}/data.csv")
  # The LLVM way: unknown while the plugin's folder is not on the search path ...
  add_test(NAME template_fir.unknown_without_plugin COMMAND bayesid::cli check model template_fir)
  set_tests_properties(template_fir.unknown_without_plugin PROPERTIES
    ENVIRONMENT "BAYESID_PLUGIN_PATH=" PASS_REGULAR_EXPRESSION "unknown model 'template_fir'")
  # ... and conforming to its interface once it is (bayesid check: exit 0 when every property holds).
  add_test(NAME template_fir.check COMMAND bayesid::cli check model template_fir)
  set_tests_properties(template_fir.check PROPERTIES ENVIRONMENT "${here}")
  add_test(NAME template_fir.uses COMMAND bayesid::cli fit --spec "template_fir(n=10, kernel=tc) | ml | eb" --data ${data})
  set_tests_properties(template_fir.uses PROPERTIES ENVIRONMENT "${here}" PASS_REGULAR_EXPRESSION "\"hyperparameters\"")
endif()
