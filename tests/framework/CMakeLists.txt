bayesid_add_test(test_smoke SOURCES test_smoke.cpp)
bayesid_add_test(test_registry SOURCES test_registry.cpp DEPENDS bayesid_fixture_plugins)
bayesid_add_test(test_spec SOURCES test_spec.cpp)
bayesid_add_test(test_dataset SOURCES test_dataset.cpp)
