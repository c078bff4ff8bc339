# The rpem stage (plugins/rpem) through the registry: RLS equivalence, convergence on a
# simulated OE system, order selection, streaming, bad input.
bayesid_add_test(test_rpem SOURCES test_rpem.cpp)
target_include_directories(test_rpem PRIVATE "${CMAKE_SOURCE_DIR}/plugins")
