bayesid_add_plugin(optimizer_ceres SOURCES ceres.cpp least_squares.cpp LIBRARIES Ceres::ceres)
