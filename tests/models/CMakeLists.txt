bayesid_add_test(test_models SOURCES test_models.cpp)
