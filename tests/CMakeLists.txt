# The test suite: doctest executables, one test case = one CTest test.
include(doctest)

# Where the fixture plugins of tests/fixtures land, one folder per case.
set(BAYESID_FIXTURE_DIR "${CMAKE_CURRENT_BINARY_DIR}/fixtures")

# Shared main() and helpers (running the CLI, temporary folders, data paths).
add_library(bayesid_test_support STATIC support/main.cpp support/support.cpp)
target_include_directories(bayesid_test_support PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
target_link_libraries(bayesid_test_support PUBLIC bayesid doctest::doctest bayesid_warnings)
target_compile_definitions(bayesid_test_support PUBLIC
  BAYESID_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  BAYESID_BINARY_DIR="${PROJECT_BINARY_DIR}"
  BAYESID_CLI="$<TARGET_FILE:bayesid_cli>"
  BAYESID_PLUGIN_BUILD_DIR="${BAYESID_BUILD_PLUGIN_DIR}"
  BAYESID_FIXTURE_DIR="${BAYESID_FIXTURE_DIR}"
  BAYESID_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# bayesid_add_test(<name> SOURCES <src>... [LIBRARIES <lib>...] [DEPENDS <target>...] [LABELS <label>...])
function(bayesid_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBRARIES;DEPENDS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE bayesid_test_support ${ARG_LIBRARIES})
  # Tests load the real plugins and run the real CLI: build them first.
  add_dependencies(${name} bayesid_cli bayesid_all_plugins ${ARG_DEPENDS})
  set(props ENVIRONMENT "BAYESID_PLUGIN_PATH=")
  if(ARG_LABELS)
    list(APPEND props LABELS "${ARG_LABELS}")
  endif()
  doctest_discover_tests(${name} TEST_PREFIX "${name}: " PROPERTIES ${props})
endfunction()

# Every test folder with a CMakeLists.txt (framework/, kernels/, plugins/, cli/, ...).
file(GLOB children LIST_DIRECTORIES true CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*")
list(SORT children)
foreach(child IN LISTS children)
  if(IS_DIRECTORY "${child}" AND EXISTS "${child}/CMakeLists.txt")
    add_subdirectory("${child}")
  endif()
endforeach()
