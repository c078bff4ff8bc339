bayesid_add_test(test_fbs SOURCES test_fbs.cpp)
