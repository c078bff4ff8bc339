bayesid_add_plugin(dataset_robotdata SOURCES robotdata.cpp readers.cpp LIBRARIES bayesid_rbd PkgConfig::MATIO)
