bayesid_add_plugin(model_fir SOURCES fir.cpp)
