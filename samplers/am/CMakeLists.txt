bayesid_add_plugin(sampler_am SOURCES am.cpp)
