bayesid_add_plugin(stage_fbs SOURCES fbs.cpp)
