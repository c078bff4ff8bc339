bayesid_add_test(test_mcmc SOURCES test_mcmc.cpp)
bayesid_add_test(test_samplers SOURCES test_samplers.cpp)
