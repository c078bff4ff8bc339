# libbayesid: registry, plugin loader, spec language, pipeline, data I/O, numerical core.
add_library(bayesid SHARED
  src/error.cpp
  src/schema.cpp
  src/hyperparameters.cpp
  src/abi.cpp
  src/testing.cpp
  src/spec.cpp
  src/config.cpp
  src/bind.cpp
  src/registry.cpp
  src/dataset.cpp
  src/core.cpp
  src/lagged.cpp
  src/evidence.cpp
  src/interfaces.cpp
  src/mcmc.cpp
  src/pipeline.cpp
  src/io.cpp
  src/metrics.cpp
  src/text.cpp
)
add_library(bayesid::bayesid ALIAS bayesid)
target_include_directories(bayesid PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(bayesid
  PUBLIC Eigen3::Eigen Boost::headers fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE Boost::filesystem ${CMAKE_DL_LIBS} bayesid_warnings)
target_compile_definitions(bayesid PRIVATE BAYESID_VERSION="${PROJECT_VERSION}")
set_target_properties(bayesid PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
install(TARGETS bayesid EXPORT bayesidTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/bayesid DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

add_subdirectory(cli)
