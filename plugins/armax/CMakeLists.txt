bayesid_add_plugin(armax SOURCES armax.cpp)
