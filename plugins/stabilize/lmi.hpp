// The LMI projection of thesis §5.3 (problem 5.13–5.14), solved by DSDP.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace bayesid_stabilize {

struct LmiResult {
  Eigen::VectorXd wy;        ///< P̂⁻¹ψ̂ (5.14)
  Eigen::MatrixXd P;         ///< P̂
  Eigen::VectorXd psi;       ///< ψ̂
  double objective = 0.0;    ///< ‖ψ̂ − P̂ w̃‖² (5.13)
  nlohmann::json diagnostics;  ///< solver, status, solution type, iterations, gap, seconds
};

/// Solves (5.13) for the preliminary estimate `wy` with the region |z| ≤ radius (radius 1
/// is the thesis' closed unit disc) and P ⪰ p_min·I (the thesis' P ⪰ 0 with a floor that keeps
/// the minimum attained). Throws NumericalError naming DSDP and its status when
/// the solver fails, declares the problem infeasible or returns a P̂ that is not positive
/// definite.
[[nodiscard]] LmiResult lmi_projection(const Eigen::VectorXd& wy, double radius, double p_min, double gap_tolerance,
                                       int max_iterations);

}  // namespace bayesid_stabilize
