// The prediction-error method for output-error models (plugins/pem): shared by the
// stage (pem.cpp) and its confidence sets (uncertainty.cpp).
#pragma once

#include <bayesid/plugin.hpp>
#include <memory>

namespace bayesid::pem {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

/// The OE predictor of one order on one record: residuals ε = y − B/F u and their
/// Jacobian ∂ε/∂θ = −ψᵀ (thesis eq. 3.5, 3.7) by filtering, θ = [b; f].
class Predictor {
 public:
  Predictor(const VectorXd& u, const VectorXd& y, OutputErrorOrder order);
  [[nodiscard]] Index dim() const { return order_.nb + order_.nf; }
  [[nodiscard]] Index samples() const { return u_.size(); }
  [[nodiscard]] const OutputErrorOrder& order() const { return order_; }
  /// False when F(θ) is not stable (then nothing is filled). J: N × dim.
  bool residuals(const VectorXd& theta, VectorXd& r, MatrixXd* jacobian) const;
  /// ‖ε(θ)‖² (+inf for an unstable F).
  [[nodiscard]] double sum_of_squares(const VectorXd& theta) const;
  /// The impulse response g(1..length) = I(θ) (eq. 3.19).
  [[nodiscard]] VectorXd impulse(const VectorXd& theta, Index length) const;

 private:
  VectorXd u_, y_;
  OutputErrorOrder order_;
  // Scratch for one evaluation at a time (a Predictor is not for concurrent use).
  mutable VectorXd yhat_, w_, v_, r_;
};

/// What pem leaves for `confidence` (interfaces.hpp, ImpulseUncertainty): the asymptotic
/// set (3.8–3.9, 3.20) and the likelihood set (3.10–3.11, 3.21) around θ̂.
class Uncertainty final : public ImpulseUncertainty {
 public:
  Uncertainty(std::shared_ptr<const Predictor> predictor, VectorXd theta, MatrixXd covariance, double sigma2,
              std::shared_ptr<const Sampler> sampler);
  [[nodiscard]] std::vector<std::string> methods() const override { return {"asymp", "lik"}; }
  [[nodiscard]] MatrixXd particles(const std::string& method, double alpha, Index count, Index length,
                                   std::mt19937_64& rng, nlohmann::json& diagnostics) const override;
  /// log p(Y|θ) up to a constant with σ̂² fixed: −‖ε(θ)‖²/(2σ̂²); −inf for an unstable F.
  [[nodiscard]] double log_likelihood(const VectorXd& theta) const;
  /// χ²_d quantile of level α (Boost.Math): the radius² of the asymptotic ellipsoid.
  [[nodiscard]] double chi2_radius(double alpha) const;
  /// (θ − θ̂)ᵀ Σ̂⁻¹ (θ − θ̂).
  [[nodiscard]] double mahalanobis(const VectorXd& theta) const;
  /// The θ particles of the last particles() call (dim × count), for tests.
  [[nodiscard]] MatrixXd theta_particles(const std::string& method, double alpha, Index count, std::mt19937_64& rng,
                                         nlohmann::json& diagnostics) const;

 private:
  std::shared_ptr<const Predictor> predictor_;
  VectorXd theta_;
  MatrixXd covariance_;
  MatrixXd factor_;  ///< L with LLᵀ = Σ̂
  double sigma2_;
  std::shared_ptr<const Sampler> sampler_;
};

}  // namespace bayesid::pem
