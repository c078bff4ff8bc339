# Benchmarks: ./run bench [NAME...] builds and runs them; each prints JSON with medians.
add_executable(bench_batch bench_batch.cpp)
target_link_libraries(bench_batch PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_batch bayesid_all_plugins)

# Samplers: draws/s (and ESS/s) of rwmh and am on a correlated 10-d Gaussian.
add_executable(bench_samplers bench_samplers.cpp)
target_link_libraries(bench_samplers PRIVATE bayesid bayesid_warnings)
add_dependencies(bench_samplers bayesid_all_plugins)
