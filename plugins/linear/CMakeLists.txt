bayesid_add_plugin(model_linear SOURCES linear.cpp)
