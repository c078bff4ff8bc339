bayesid_add_plugin(model_arx SOURCES arx.cpp)
