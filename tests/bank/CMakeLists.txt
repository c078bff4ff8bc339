# The bank generator's own drawing code is compiled in, to check what GeneratedData does not carry.
bayesid_add_test(test_bank SOURCES test_bank.cpp ${PROJECT_SOURCE_DIR}/plugins/bank/system.cpp)
