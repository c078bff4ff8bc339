bayesid_add_plugin(stage_ml SOURCES ml.cpp)
