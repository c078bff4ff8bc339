bayesid_add_test(test_kernels SOURCES test_kernels.cpp)

# `bayesid check`, bayesid/testing.hpp, the hyperparameter-name rule and ml(check=true),
# against a fixture plugin whose kernels each break one property (never installed).
bayesid_add_plugin(fixture_wrong_kernels SOURCES fixtures/wrong_kernels.cpp
  OUTPUT_DIRECTORY "${BAYESID_FIXTURE_DIR}/wrong_kernels" NO_INSTALL)
bayesid_add_test(test_check SOURCES test_check.cpp DEPENDS fixture_wrong_kernels)
