bayesid_add_plugin(kernel_sum SOURCES sum.cpp)
