# The RBD library against KDL's Newton–Euler solver (an independent implementation), and the
# `bayesid robot` command.
bayesid_add_test(test_rbd SOURCES test_rbd.cpp LIBRARIES bayesid_rbd PkgConfig::OROCOS_KDL PkgConfig::URDFDOM)
bayesid_add_test(test_robot_cli SOURCES test_robot_cli.cpp)
# The arm generator: its simulator is compiled in to check its differentiator directly.
bayesid_add_test(test_arm SOURCES test_arm.cpp ${PROJECT_SOURCE_DIR}/plugins/arm/simulate.cpp LIBRARIES bayesid_rbd)
target_include_directories(test_arm PRIVATE ${PROJECT_SOURCE_DIR}/plugins/arm)
# Measured robot data (../shared/data/robots; the tests fail when it is missing).
bayesid_add_test(test_robot_data SOURCES test_robot_data.cpp LIBRARIES PkgConfig::MATIO)
