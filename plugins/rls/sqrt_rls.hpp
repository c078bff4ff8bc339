// Square-root RLS (thesis eq. 6.52–6.55, Björck's Cholesky form): the update of one
// lower-triangular factor of P shared by m outputs. Header-only, so that tests/rls checks
// the recursion itself (triangular factor, P = LLᵀ against the naive (6.54)); the
// derivation is at the top of rls.cpp.
#pragma once

#include <Eigen/Dense>
#include <cmath>

namespace bayesid::rls {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

/// The square-root RLS state of one factor shared by m outputs: θ̂ (c × m) and the
/// lower-triangular L with P = LLᵀ (the update is explained at the top of rls.cpp).
class SqrtRls {
 public:
  SqrtRls(MatrixXd L0, Index outputs, double gamma)
      : L_(std::move(L0)), theta_(MatrixXd::Zero(L_.rows(), outputs)), gamma_(gamma), v_(L_.rows()), k_(L_.rows()) {}

  /// One sample: regressor φ (c) and outputs y (m). Writes the one-step-ahead prediction
  /// errors y − θ̂ᵀφ (before the update) into `error`.
  void update(const Eigen::Ref<const VectorXd>& phi, const Eigen::Ref<const VectorXd>& y, Eigen::Ref<VectorXd> error) {
    const Index c = L_.rows();
    error.noalias() = y - theta_.transpose() * phi;
    v_.noalias() = L_.triangularView<Eigen::Lower>().transpose() * phi;  // v = Lᵀφ
    double top = std::sqrt(gamma_);                                      // the (0, 0) entry of the array
    k_.setZero();
    for (Index j = c - 1; j >= 0; --j) {
      const double b = v_(j);
      if (b == 0.0) continue;
      const double r = std::hypot(top, b);
      const double cs = top / r, sn = b / r;
      top = r;
      double* x = k_.data() + j;
      double* l = L_.col(j).data() + j;
      const Index n = c - j;
      for (Index i = 0; i < n; ++i) {
        const double xi = x[i], li = l[i];
        x[i] = cs * xi + sn * li;
        l[i] = cs * li - sn * xi;
      }
    }
    // top = √β, k̄ = Pφ/√β: the gain (6.53) is k̄/√β.
    theta_.noalias() += (k_ / top) * error.transpose();
    if (gamma_ != 1.0) L_.triangularView<Eigen::Lower>() *= 1.0 / std::sqrt(gamma_);
  }

  [[nodiscard]] const MatrixXd& factor() const noexcept { return L_; }
  [[nodiscard]] const MatrixXd& theta() const noexcept { return theta_; }

 private:
  MatrixXd L_;
  MatrixXd theta_;
  double gamma_;
  VectorXd v_, k_;
};

}  // namespace bayesid::rls
