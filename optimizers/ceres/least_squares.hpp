// The least-squares half of the `ceres` optimizer (Optimizer::minimize_least_squares):
// Ceres' trust-region solver on min ‖r(x)‖² with the caller's analytic Jacobian.
#pragma once

#include <bayesid/interfaces.hpp>

namespace bayesid::ceres_lsq {

struct Settings {
  int max_iterations = 200;
  double gradient_tolerance = 1e-10;
  double function_tolerance = 1e-12;
  double parameter_tolerance = 1e-10;
};

[[nodiscard]] OptimizeResult minimize(const LeastSquaresObjective& objective, const Eigen::VectorXd& x0,
                                      const Settings& settings);

}  // namespace bayesid::ceres_lsq
