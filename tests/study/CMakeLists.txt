bayesid_add_test(test_study SOURCES test_study.cpp)
# The MPI test starts the CLI under the mpiexec that CMake found (empty without MPI).
if(BAYESID_MPI)
  target_compile_definitions(test_study PRIVATE BAYESID_MPIEXEC="${MPIEXEC_EXECUTABLE}")
else()
  target_compile_definitions(test_study PRIVATE BAYESID_MPIEXEC="")
endif()
# A plugin whose stage crashes the process on some records (test only, never installed).
bayesid_add_plugin(study_crash_stage SOURCES crash_stage.cpp OUTPUT_DIRECTORY "${BAYESID_FIXTURE_DIR}/study_crash" NO_INSTALL)
add_dependencies(test_study study_crash_stage)
target_compile_definitions(test_study PRIVATE STUDY_CRASH_DIR="${BAYESID_FIXTURE_DIR}/study_crash")
