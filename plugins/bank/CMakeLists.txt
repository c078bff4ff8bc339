bayesid_add_plugin(dataset_bank SOURCES bank.cpp system.cpp)
