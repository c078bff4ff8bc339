# The RBD library against KDL's Newton–Euler solver (an independent implementation), and the
# `bayesid robot` command.
bayesid_add_test(test_rbd SOURCES test_rbd.cpp LIBRARIES bayesid_rbd PkgConfig::OROCOS_KDL PkgConfig::URDFDOM)
bayesid_add_test(test_robot_cli SOURCES test_robot_cli.cpp)
