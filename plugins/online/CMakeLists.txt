bayesid_add_plugin(stage_online SOURCES online.cpp)
