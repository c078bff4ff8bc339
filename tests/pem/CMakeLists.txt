# The pem stage and oe model through the registry and the CLI; their numerics
# (plugins/pem/uncertainty.cpp: the predictor, its Jacobian, the confidence sets)
# compiled into the test as well, to test them directly.
bayesid_add_test(test_pem SOURCES test_pem.cpp "${CMAKE_SOURCE_DIR}/plugins/pem/uncertainty.cpp")
target_include_directories(test_pem PRIVATE "${CMAKE_SOURCE_DIR}/plugins" "${CMAKE_SOURCE_DIR}/plugins/pem")
