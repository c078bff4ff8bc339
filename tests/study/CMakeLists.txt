bayesid_add_test(test_study SOURCES test_study.cpp)
# The MPI test starts the CLI under the mpiexec that CMake found (empty without MPI).
if(BAYESID_MPI)
  target_compile_definitions(test_study PRIVATE BAYESID_MPIEXEC="${MPIEXEC_EXECUTABLE}")
else()
  target_compile_definitions(test_study PRIVATE BAYESID_MPIEXEC="")
endif()
