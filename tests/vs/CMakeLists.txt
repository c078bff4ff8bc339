bayesid_add_test(test_vs SOURCES test_vs.cpp)
