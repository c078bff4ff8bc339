# Every plugin template in one build: each folder below is also a complete project of
# its own (copy one to start a plugin). bayesid's test suite configures and builds this
# folder once against the installed SDK and runs every template's tests.
#
#   cmake -S examples/plugin-templates -B build-templates -G Ninja -DCMAKE_PREFIX_PATH=PREFIX
#   cmake --build build-templates && ctest --test-dir build-templates
#
cmake_minimum_required(VERSION 3.22)
project(bayesid_plugin_templates LANGUAGES CXX)
include(CTest)
foreach(kind IN ITEMS kernel model stage optimizer sampler dataset metric)
  add_subdirectory(${kind})
endforeach()
