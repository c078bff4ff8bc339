cmake_minimum_required(VERSION 3.22)
project(bayesid VERSION 0.1.0 DESCRIPTION "Bayesian (kernel-based) system identification" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BAYESID_WERROR "Treat warnings in bayesid's own code as errors" ON)
option(BAYESID_TESTS "Build the test suite" ON)
option(BAYESID_BENCH "Build the benchmarks" ON)
option(BAYESID_PYTHON "Build the Python package (pybind11-dev, python3-dev)" ON)

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(Dependencies)   # every third-party package, in one place

# Build-tree layout mirrors the install layout: bin/, lib/, lib/bayesid/plugins/.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/bin")
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/lib")
set(BAYESID_PLUGIN_DIR "${CMAKE_INSTALL_LIBDIR}/bayesid/plugins")
set(BAYESID_BUILD_PLUGIN_DIR "${PROJECT_BINARY_DIR}/${BAYESID_PLUGIN_DIR}")
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")

# Warnings for the project's own targets only (third-party headers are SYSTEM).
add_library(bayesid_warnings INTERFACE)
target_compile_options(bayesid_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast -Wcast-align
  -Woverloaded-virtual -Wimplicit-fallthrough
  # GCC 12 reports false -Wrestrict positives inside std::string concatenation at -O3
  # (GCC PR 105329); the warning stays on but cannot fail the build.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-error=restrict>
  $<$<BOOL:${BAYESID_WERROR}>:-Werror>)

include(BayesidPlugin)  # bayesid_add_plugin(), also installed for third parties

add_custom_target(bayesid_all_plugins)  # every in-tree plugin (tests depend on it)
# The plugin API version, read from the one place it is defined (registry.hpp); a bump there
# reconfigures (bayesid/version.hpp carries it to hosts).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS framework/include/bayesid/registry.hpp)
file(STRINGS framework/include/bayesid/registry.hpp api_line REGEX "plugin_api_version = [0-9]+;")
string(REGEX MATCH "plugin_api_version = ([0-9]+)" api_match "${api_line}")
set(BAYESID_PLUGIN_API_VERSION "${CMAKE_MATCH_1}")
if(NOT BAYESID_PLUGIN_API_VERSION MATCHES "^[0-9]+$")
  message(FATAL_ERROR "cannot read plugin_api_version from framework/include/bayesid/registry.hpp")
endif()
add_subdirectory(framework)
add_subdirectory(kernels)
add_subdirectory(plugins)
add_subdirectory(optimizers)
add_subdirectory(samplers)
if(BAYESID_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BAYESID_BENCH)
  add_subdirectory(bench)
endif()

# --- install: the SDK (headers, library, CMake package), CLI and plugins -------------
include(CMakePackageConfigHelpers)
install(EXPORT bayesidTargets NAMESPACE bayesid:: DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/bayesid")
configure_package_config_file(cmake/bayesidConfig.cmake.in "${PROJECT_BINARY_DIR}/bayesidConfig.cmake"
  INSTALL_DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/bayesid"
  PATH_VARS BAYESID_PLUGIN_DIR)
write_basic_package_version_file("${PROJECT_BINARY_DIR}/bayesidConfigVersion.cmake" COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/bayesidConfig.cmake" "${PROJECT_BINARY_DIR}/bayesidConfigVersion.cmake"
  cmake/BayesidPlugin.cmake DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/bayesid")
