bayesid_add_plugin(kernel_scaled SOURCES scaled.cpp)
