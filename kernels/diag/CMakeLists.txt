bayesid_add_plugin(kernel_diag SOURCES diag.cpp)
