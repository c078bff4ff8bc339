bayesid_add_plugin(kernel_dc SOURCES dc.cpp)
