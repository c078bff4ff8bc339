// Square-root RLS (thesis eq. 6.52–6.55, Björck's Cholesky form): the update of one
// lower-triangular factor of P shared by m outputs. Header-only, so that tests/rls checks
// the recursion itself (triangular factor, P = LLᵀ against the naive (6.54)); the
// derivation is at the top of rls.cpp.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <vector>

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
    update(phi, y, error, gamma_);
  }
  /// The same with this update's forgetting factor: a sample of several rows (a model that
  /// stacks its outputs, one θ) is several updates of which only the first forgets (then
  /// P_t⁻¹ = γP_{t−1}⁻¹ + Σ_k φ_kφ_kᵀ: every row of the sample has weight 1).
  void update(const Eigen::Ref<const VectorXd>& phi, const Eigen::Ref<const VectorXd>& y, Eigen::Ref<VectorXd> error,
              double gamma) {
    const Index c = L_.rows();
    error.noalias() = y - theta_.transpose() * phi;
    v_.noalias() = L_.triangularView<Eigen::Lower>().transpose() * phi;  // v = Lᵀφ
    double top = std::sqrt(gamma);                                       // the (0, 0) entry of the array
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
    beta_ = top * top;
    theta_.noalias() += (k_ / top) * error.transpose();
    if (gamma != 1.0) L_.triangularView<Eigen::Lower>() *= 1.0 / std::sqrt(gamma);
  }
  [[nodiscard]] double forget() const noexcept { return gamma_; }
  /// β = γ + φᵀP_{t−1}φ of the last update (the denominator of 6.53–6.54).
  [[nodiscard]] double last_beta() const noexcept { return beta_; }

  [[nodiscard]] const MatrixXd& factor() const noexcept { return L_; }
  [[nodiscard]] const MatrixXd& theta() const noexcept { return theta_; }

 private:
  MatrixXd L_;
  MatrixXd theta_;
  double gamma_;
  double beta_ = 1.0;
  VectorXd v_, k_;
};

/// The horizon index of (6.61) for every output i,
///     ε_t⁽ⁱ⁾ = Σ_{s=1..T} (y⁽ⁱ⁾_{t+s} − ŷ⁽ⁱ⁾_{t+s|t})² / Σ_{s=1..T} (y⁽ⁱ⁾_{t+s})²,   ŷ_{t+s|t} = θ̂_tᵀφ_{t+s},
/// computed online: θ̂_t is kept for the next T samples (a ring of T estimates, c × T·m), each
/// arriving sample adds its squared errors under every kept θ̂ (one product ringᵀφ, O(c T m)),
/// and ε_t is complete when sample t + T arrives. Memory O(c T m), independent of the stream.
/// (A horizon without output power, Σ y² = 0, divides by the smallest positive double.)
class HorizonIndex {
 public:
  HorizonIndex(Index c, Index m, Index T)
      : m_(m), T_(T), ring_(MatrixXd::Zero(c, T * m)), num_(MatrixXd::Zero(m, T)), den_(MatrixXd::Zero(m, T)),
        live_(static_cast<std::size_t>(T), false), pred_(T * m) {}

  /// Sample t' arrives (before θ̂ is updated with it). Returns true when it completes the
  /// horizon of t = t' − T, with ε_t (m values) in `epsilon`.
  bool observe(const Eigen::Ref<const VectorXd>& phi, const Eigen::Ref<const VectorXd>& y, Eigen::Ref<VectorXd> epsilon) {
    return observe(phi, y, y, epsilon);
  }
  /// The same when the regression's target y = y_measured − μ is the measurement less a known
  /// mean μ (ŷ = μ + θ̂ᵀφ): the errors are y's, the denominators the measured outputs'.
  bool observe(const Eigen::Ref<const VectorXd>& phi, const Eigen::Ref<const VectorXd>& y,
               const Eigen::Ref<const VectorXd>& measured, Eigen::Ref<VectorXd> epsilon) {
    pred_.noalias() = ring_.transpose() * phi;
    for (Index j = 0; j < T_; ++j) {
      if (!live_[static_cast<std::size_t>(j)]) continue;
      for (Index k = 0; k < m_; ++k) {
        const double r = y(k) - pred_(j * m_ + k);
        num_(k, j) += r * r;
        den_(k, j) += measured(k) * measured(k);
      }
    }
    const Index slot = count_ % T_;
    if (!live_[static_cast<std::size_t>(slot)]) return false;
    epsilon = num_.col(slot).cwiseQuotient(den_.col(slot).cwiseMax(std::numeric_limits<double>::min()));
    return true;
  }
  /// θ̂_{t'} (c × m), after the update with sample t': kept for the next T samples.
  void store(const MatrixXd& theta) {
    const Index slot = count_ % T_;
    ring_.middleCols(slot * m_, m_) = theta;
    num_.col(slot).setZero();
    den_.col(slot).setZero();
    live_[static_cast<std::size_t>(slot)] = true;
    ++count_;
  }

 private:
  Index m_, T_;
  MatrixXd ring_, num_, den_;
  std::vector<bool> live_;
  VectorXd pred_;
  Index count_ = 0;
};

}  // namespace bayesid::rls
