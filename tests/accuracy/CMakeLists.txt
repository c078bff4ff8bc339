# Statistical accuracy claims of the thesis on fixed seeds (ctest -L accuracy).
bayesid_add_test(test_accuracy SOURCES test_accuracy.cpp LABELS accuracy)
