bayesid_add_test(test_rff SOURCES test_rff.cpp)
bayesid_add_test(test_rls SOURCES test_rls.cpp)
bayesid_add_test(test_semiparametric SOURCES test_semiparametric.cpp LIBRARIES bayesid_rbd)
bayesid_add_test(test_locations SOURCES test_locations.cpp)
