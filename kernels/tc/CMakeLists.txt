bayesid_add_plugin(kernel_tc SOURCES tc.cpp)
