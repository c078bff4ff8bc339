# The allocation count of the marginal-likelihood evaluation: its own executable,
# because it replaces malloc for the whole process (see test_alloc.cpp).
bayesid_add_test(test_alloc SOURCES test_alloc.cpp)
