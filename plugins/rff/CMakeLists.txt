bayesid_add_plugin(model_rff SOURCES rff.cpp LIBRARIES bayesid_rbd)
