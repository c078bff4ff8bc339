bayesid_add_plugin(stage_rls SOURCES rls.cpp)
