bayesid_add_plugin(kernel_ss SOURCES ss.cpp)
