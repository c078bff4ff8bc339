bayesid_add_plugin(optimizer_ceres SOURCES ceres.cpp LIBRARIES Ceres::ceres)
