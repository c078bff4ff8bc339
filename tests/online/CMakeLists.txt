bayesid_add_test(test_online SOURCES test_online.cpp)
bayesid_add_test(test_online_cli SOURCES test_online_cli.cpp)
