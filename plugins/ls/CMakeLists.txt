bayesid_add_plugin(stage_ls SOURCES ls.cpp)
