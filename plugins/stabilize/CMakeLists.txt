# stabilize: a stable forward model from an ARX predictor (thesis chapter 5). The LMI
# method needs DSDP (Debian: libdsdp-dev, a C library without a CMake package).
find_path(DSDP_INCLUDE_DIR dsdp/dsdp5.h REQUIRED)
find_library(DSDP_LIBRARY dsdp REQUIRED)
bayesid_add_plugin(stage_stabilize SOURCES stabilize.cpp lmi.cpp)
target_include_directories(stage_stabilize PRIVATE ${DSDP_INCLUDE_DIR})
target_link_libraries(stage_stabilize PRIVATE ${DSDP_LIBRARY})
