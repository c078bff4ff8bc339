bayesid_add_test(test_stages SOURCES test_stages.cpp)
bayesid_add_test(test_validation SOURCES test_validation.cpp)
bayesid_add_test(test_scale SOURCES test_scale.cpp)
bayesid_add_test(test_records SOURCES test_records.cpp)
