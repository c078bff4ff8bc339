#include "bayesid/rbd/differentiator.hpp"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace bayesid::rbd {

Eigen::Matrix<double, 2, Eigen::Dynamic> causal_derivative_weights(int window, double dt) {
  if (window < 1 || !(dt > 0.0)) throw std::invalid_argument("causal_derivative_weights: window ≥ 1 and dt > 0");
  const int degree = std::min(2, window - 1);
  Eigen::MatrixXd v(window, degree + 1);
  for (int i = 0; i < window; ++i)
    for (int d = 0; d <= degree; ++d) v(i, d) = std::pow(-(window - 1 - i) * dt, d);
  // coefficients c = V⁺ y (V has full column rank); the derivatives at t = 0 are c₁ and 2c₂
  const Eigen::MatrixXd pinv = v.colPivHouseholderQr().solve(Eigen::MatrixXd::Identity(window, window));
  Eigen::Matrix<double, 2, Eigen::Dynamic> w = Eigen::MatrixXd::Zero(2, window);
  if (degree >= 1) w.row(0) = pinv.row(1);
  if (degree >= 2) w.row(1) = 2.0 * pinv.row(2);
  return w;
}

Derivatives causal_derivatives(const Eigen::Ref<const Eigen::MatrixXd>& x, int window, double dt) {
  std::vector<Eigen::Matrix<double, 2, Eigen::Dynamic>> weights;
  for (int w = 1; w <= window; ++w) weights.push_back(causal_derivative_weights(w, dt));
  Derivatives d{Eigen::MatrixXd::Zero(x.rows(), x.cols()), Eigen::MatrixXd::Zero(x.rows(), x.cols())};
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    const int w = static_cast<int>(std::min<Eigen::Index>(i + 1, window));
    const auto& wt = weights[static_cast<std::size_t>(w - 1)];
    const auto block = x.middleRows(i - w + 1, w);
    d.first.row(i).noalias() = wt.row(0) * block;
    d.second.row(i).noalias() = wt.row(1) * block;
  }
  return d;
}

}  // namespace bayesid::rbd
