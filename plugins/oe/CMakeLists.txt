bayesid_add_plugin(model_oe SOURCES oe.cpp)
