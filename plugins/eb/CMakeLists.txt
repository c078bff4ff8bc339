bayesid_add_plugin(stage_eb SOURCES eb.cpp)
