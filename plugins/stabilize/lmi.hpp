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

/// The same projection applied to the factor of A(z) that holds its roots of modulus ≥
/// `threshold` (threshold < radius): A = A_u·A_s, (5.13)–(5.14) on the coefficients of
/// A_u (degree k, so k(k+1)/2 + k SDP variables instead of na(na+1)/2 + na), and the
/// result's w^y is that of A_u'·A_s, whose roots are those of A_s (modulus < threshold) and
/// the projected ones (|z| ≤ radius). P, ψ, objective are the factor's; diagnostics add
/// scope "factor", factor_degree and threshold. With every root in A_u it is lmi_projection.
[[nodiscard]] LmiResult lmi_projection_factor(const Eigen::VectorXd& wy, double radius, double threshold, double p_min,
                                              double gap_tolerance, int max_iterations);

/// The split of A(z) used by lmi_projection_factor: the w-coefficients of A_u (roots of
/// modulus ≥ threshold, conjugate pairs kept together) and of A_s (the others), so that
/// A(z) = A_u(z) A_s(z) up to rounding.
struct RootSplit {
  Eigen::VectorXd unstable;  ///< w of A_u: A_u(z) = z^k − Σ unstable(j) z^(k−j)
  Eigen::VectorXd stable;    ///< w of A_s
};
[[nodiscard]] RootSplit split_roots(const Eigen::VectorXd& wy, double threshold);

/// w of A₁(z)·A₂(z) from the w of the factors (the convolution of their coefficients).
[[nodiscard]] Eigen::VectorXd multiply(const Eigen::VectorXd& w1, const Eigen::VectorXd& w2);

}  // namespace bayesid_stabilize
