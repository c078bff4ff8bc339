bayesid_add_plugin(metrics SOURCES metrics.cpp)
