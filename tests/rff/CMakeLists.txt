bayesid_add_test(test_rff SOURCES test_rff.cpp)
bayesid_add_test(test_rls SOURCES test_rls.cpp)
