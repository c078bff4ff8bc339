# pem includes the rational-filter numerics of the oe model (plugins/oe/rational.hpp).
bayesid_add_plugin(stage_pem SOURCES pem.cpp uncertainty.cpp)
target_include_directories(stage_pem PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/..")
