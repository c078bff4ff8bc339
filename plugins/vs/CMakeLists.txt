bayesid_add_plugin(stage_vs SOURCES vs.cpp)
