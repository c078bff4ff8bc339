bayesid_add_plugin(stage_fixed SOURCES fixed.cpp)
