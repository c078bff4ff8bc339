# rpem includes the rational-filter numerics of the oe model (plugins/oe/rational.hpp).
bayesid_add_plugin(stage_rpem SOURCES rpem.cpp)
target_include_directories(stage_rpem PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/..")
