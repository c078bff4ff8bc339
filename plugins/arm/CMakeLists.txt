bayesid_add_plugin(dataset_arm SOURCES arm.cpp simulate.cpp LIBRARIES bayesid_rbd)
