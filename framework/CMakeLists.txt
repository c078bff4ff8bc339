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
  src/truth.cpp
  src/io.cpp
  src/metrics.cpp
  src/text.cpp
  src/study.cpp
  src/study_run.cpp
  src/study_summary.cpp
  src/study_mpi.cpp
)
add_library(bayesid::bayesid ALIAS bayesid)
# The SDK headers are C++20: whatever links bayesid::bayesid compiles as C++20 at least.
target_compile_features(bayesid PUBLIC cxx_std_20)
target_include_directories(bayesid PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(bayesid
  PUBLIC Eigen3::Eigen Boost::headers fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE Boost::filesystem ${CMAKE_DL_LIBS} bayesid_warnings)
target_compile_definitions(bayesid PRIVATE BAYESID_VERSION="${PROJECT_VERSION}")
# Distributed studies (study_mpi.cpp): with MPI when it was found (cmake/Dependencies.cmake).
if(BAYESID_MPI)
  target_link_libraries(bayesid PRIVATE MPI::MPI_CXX Threads::Threads)
  target_compile_definitions(bayesid PRIVATE BAYESID_HAVE_MPI=1)
else()
  target_link_libraries(bayesid PRIVATE Threads::Threads)
endif()
set_target_properties(bayesid PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
install(TARGETS bayesid EXPORT bayesidTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/bayesid DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

add_subdirectory(rbd)
add_subdirectory(cli)
