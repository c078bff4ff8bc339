# Benchmarks: ./run bench [NAME...] builds and runs them; each prints JSON with medians.
add_executable(bench_batch bench_batch.cpp)
target_link_libraries(bench_batch PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_batch bayesid_all_plugins)

# The Table 3.1-size study through the real CLI (and mpirun when built with MPI).
add_executable(bench_study bench_study.cpp)
target_link_libraries(bench_study PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_study bayesid_all_plugins bayesid_cli)
target_compile_definitions(bench_study PRIVATE BAYESID_CLI="$<TARGET_FILE:bayesid_cli>"
  BAYESID_MPIEXEC="$<$<BOOL:${BAYESID_MPI}>:${MPIEXEC_EXECUTABLE}>")

# Samplers: draws/s (and ESS/s) of rwmh and am on a correlated 10-d Gaussian.
add_executable(bench_samplers bench_samplers.cpp)
target_link_libraries(bench_samplers PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_samplers bayesid_all_plugins)

# Rigid-body dynamics: the 7-DOF regressor per sample, torques through it, the arm generator.
add_executable(bench_rbd bench_rbd.cpp)
target_link_libraries(bench_rbd PRIVATE bayesid bayesid_rbd bayesid_warnings)
add_dependencies(bench_rbd bayesid_all_plugins)
# Online identification (chapter 4): cumulative update time per rule, forgetting, windows.
add_executable(bench_online bench_online.cpp)
target_link_libraries(bench_online PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_online bayesid_all_plugins)
# Chapter 3 speed: PPEM+BIC over 29 orders at N = 500, pem's confidence sets; fbs with 10 000 η draws
# at n = 100 (one file per part).
add_executable(bench_uncertainty bench_uncertainty.cpp bench_uncertainty_pem.cpp bench_uncertainty_fbs.cpp)
target_link_libraries(bench_uncertainty PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_uncertainty bayesid_all_plugins)
# Chapter 5: stabilisation cost per unstable ARX forward model (LMI, penalty, MCMC).
add_executable(bench_stability bench_stability.cpp)
target_link_libraries(bench_stability PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_stability bayesid_all_plugins)
# Several outputs sharing Φ and K (plugin API 5): one factorisation for m outputs vs m of them.
add_executable(bench_multi bench_multi.cpp)
target_link_libraries(bench_multi PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_multi bayesid_all_plugins)
# Chapter 6 (issue 12): one square-root RLS update (c = 400, 6 outputs), NP-ML on 1000 arm samples.
add_executable(bench_robot bench_robot.cpp)
target_link_libraries(bench_robot PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_robot bayesid_all_plugins)
# Threads: one pipeline's fits on 1, 2 and 4 threads, with Ceres and with Ipopt (docs/embedding.md).
add_executable(bench_threads bench_threads.cpp)
target_link_libraries(bench_threads PRIVATE bayesid bayesid_warnings Threads::Threads)
add_dependencies(bench_threads bayesid_all_plugins)
