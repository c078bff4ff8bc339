bayesid_add_plugin(sampler_rwmh SOURCES rwmh.cpp)
