// The OE predictor with its analytic Jacobian, and pem's confidence sets in
// impulse-response space (thesis §3.4).
//
// Jacobian (eq. 3.5, 3.7). From F(q)ŷ(t) = B(q)u(t):
//     ∂ŷ(t)/∂b_j = u(t − nk − j + 1)/F(q),     ∂ŷ(t)/∂f_i = −ŷ(t − i)/F(q),
// so ψ(t, θ) needs two all-pole filterings per evaluation — w = u/F and v = ŷ/F — and
// every column is a shift of one of them: O(N·(nb + nf)) for the whole N × d matrix.
// The residual is ε = y − ŷ, hence ∂ε/∂θ = −ψᵀ.
//
// The asymptotic set (eq. 3.8–3.9, 3.20): θ ~ N(θ̂, Σ̂) with Σ̂ = σ̂²(Σ ψψᵀ)⁻¹ (eq. 3.6,
// already the covariance of θ̂, i.e. P/N), drawn as θ̂ + Lz with LLᵀ = Σ̂, kept when
// (θ − θ̂)ᵀΣ̂⁻¹(θ − θ̂) = ‖z‖² ≤ χ²_d(α) (the α-level ellipsoid; Boost.Math quantile)
// and F(θ) is stable (the truncation of §3.5), mapped to g = I(θ).
//
// The likelihood set (eq. 3.10–3.11, 3.21): a random-walk Metropolis chain (the sampler
// given to pem, rwmh by default, through bayesid::mcmc::sample) on
// p(Y|θ) ∝ exp(−‖ε(θ)‖²/(2σ̂²)) with σ̂² from least squares, on stable F, started at θ̂
// with the proposal covariance Σ̂ (2000 transitions of burn-in, then 2·count/α draws kept,
// every 5th transition); of its draws the α fraction with the highest likelihood is the
// set, and `count` of them (evenly spread over that sorted fraction) are mapped to g.
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <bayesid/mcmc.hpp>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <numeric>

#include "oe/rational.hpp"
#include "pem.hpp"

namespace bayesid::pem {

Predictor::Predictor(const VectorXd& u, const VectorXd& y, OutputErrorOrder order)
    : u_(u), y_(y), order_(order), yhat_(u.size()), w_(u.size()), v_(u.size()) {}

bool Predictor::residuals(const VectorXd& theta, VectorXd& r, MatrixXd* jacobian) const {
  const Index nb = order_.nb, nf = order_.nf, nk = order_.nk, n = u_.size();
  const auto b = theta.head(nb);
  const auto f = theta.segment(nb, nf);
  if (!oe::stable(f)) return false;
  oe::filter(b, f, nk, u_, yhat_);
  r = y_ - yhat_;
  if (jacobian != nullptr) {
    MatrixXd& J = *jacobian;
    J.resize(n, nb + nf);
    oe::inverse_filter(f, u_, w_);
    oe::inverse_filter(f, yhat_, v_);
    for (Index j = 0; j < nb; ++j) {
      const Index s = std::min(n, nk + j);
      J.col(j).head(s).setZero();
      J.col(j).tail(n - s) = -w_.head(n - s);
    }
    for (Index i = 0; i < nf; ++i) {
      const Index s = std::min(n, i + 1);
      J.col(nb + i).head(s).setZero();
      J.col(nb + i).tail(n - s) = v_.head(n - s);
    }
  }
  return true;
}

double Predictor::sum_of_squares(const VectorXd& theta) const {
  if (!residuals(theta, r_, nullptr)) return HUGE_VAL;
  const double s = r_.squaredNorm();
  return std::isfinite(s) ? s : HUGE_VAL;
}

VectorXd Predictor::impulse(const VectorXd& theta, Index length) const {
  return oe::impulse(theta.head(order_.nb), theta.segment(order_.nb, order_.nf), order_.nk, length);
}

Uncertainty::Uncertainty(std::shared_ptr<const Predictor> predictor, VectorXd theta, MatrixXd covariance,
                         double sigma2, std::shared_ptr<const Sampler> sampler)
    : predictor_(std::move(predictor)),
      theta_(std::move(theta)),
      covariance_(std::move(covariance)),
      sigma2_(sigma2),
      sampler_(std::move(sampler)) {
  // A semidefinite Σ̂ (an overparameterised order) gets the library's growing jitter.
  factor_ = mcmc::proposal_factor(covariance_);
}

double Uncertainty::log_likelihood(const VectorXd& theta) const {
  const double s = predictor_->sum_of_squares(theta);
  return std::isfinite(s) ? -0.5 * s / sigma2_ : -HUGE_VAL;
}

double Uncertainty::chi2_radius(double alpha) const {
  const boost::math::chi_squared chi2(static_cast<double>(theta_.size()));
  return boost::math::quantile(chi2, alpha);
}

double Uncertainty::mahalanobis(const VectorXd& theta) const {
  const VectorXd z = factor_.triangularView<Eigen::Lower>().solve(theta - theta_);
  return z.squaredNorm();
}

MatrixXd Uncertainty::theta_particles(const std::string& method, double alpha, Index count, std::mt19937_64& rng,
                                      nlohmann::json& diagnostics) const {
  if (!(alpha > 0 && alpha < 1)) throw NumericalError(fmt::format("alpha must lie in (0, 1), got {}", alpha), "pem");
  if (count < 1) throw NumericalError("at least one particle is needed", "pem");
  const Index d = theta_.size();
  MatrixXd out(d, count);
  if (method == "asymp") {
    const double radius = chi2_radius(alpha);
    std::normal_distribution<double> normal;
    const long max_draws = std::max<long>(100000, 1000 * static_cast<long>(count));
    long drawn = 0, outside = 0, unstable = 0;
    Index kept = 0;
    VectorXd z(d);
    while (kept < count && drawn < max_draws) {
      ++drawn;
      for (Index i = 0; i < d; ++i) z(i) = normal(rng);
      if (z.squaredNorm() > radius) {
        ++outside;
        continue;
      }
      const VectorXd theta = theta_ + factor_ * z;
      if (!oe::stable(theta.segment(predictor_->order().nb, predictor_->order().nf))) {
        ++unstable;
        continue;
      }
      out.col(kept++) = theta;
    }
    diagnostics = {{"method", "asymp"}, {"alpha", alpha},        {"chi2_radius", radius}, {"drawn", drawn},
                   {"outside_ellipsoid", outside}, {"unstable", unstable}, {"kept", kept}};
    if (kept < count)
      throw NumericalError(fmt::format("the asymptotic set kept {} of {} particles after {} draws ({} with an unstable "
                                       "F): the estimate sits on the stability boundary",
                                       kept, count, drawn, unstable),
                           "pem");
    return out;
  }
  if (method == "lik") {
    if (!sampler_) throw NumericalError("no sampler for the likelihood set", "pem");
    Target target;
    target.dim = d;
    target.log_density = [this](const VectorXd& x) { return log_likelihood(x); };
    target.lower = VectorXd::Constant(d, -HUGE_VAL);
    target.upper = VectorXd::Constant(d, HUGE_VAL);
    for (Index j = 0; j < predictor_->order().nb; ++j) target.names.push_back(fmt::format("b{}", j + 1));
    for (Index i = 0; i < predictor_->order().nf; ++i) target.names.push_back(fmt::format("f{}", i + 1));
    target.mode = theta_;
    target.covariance = covariance_;
    mcmc::SampleOptions options;
    // A fixed length, not Raftery–Lewis: the chain starts at the mode with the
    // asymptotic covariance as its proposal, so a short burn-in suffices, and the set
    // needs `count` well-spread points of the α fraction, not a tail quantile to ±0.005.
    // 2·count/α kept draws, every 5th of the chain, after 2000 transitions.
    options.draws = static_cast<long>(std::ceil(2.0 * static_cast<double>(count) / alpha));
    options.burn_in = 2000;
    options.thin = 5;
    options.chains = 1;
    options.seed = rng();
    const mcmc::ChainSet set = mcmc::sample(*sampler_, target, theta_, options);
    const MatrixXd draws = set.pooled();
    const VectorXd logp = set.pooled_log_density();
    const Index m = draws.rows();
    std::vector<Index> order(static_cast<std::size_t>(m));
    std::iota(order.begin(), order.end(), Index{0});
    std::sort(order.begin(), order.end(), [&](Index a, Index b) { return logp(a) > logp(b); });
    const Index top = std::max<Index>(1, static_cast<Index>(std::floor(alpha * static_cast<double>(m))));
    for (Index k = 0; k < count; ++k) {
      const Index pick = top == 1 ? 0 : (k * (top - 1)) / std::max<Index>(1, count - 1);
      out.col(k) = draws.row(order[static_cast<std::size_t>(count == 1 ? 0 : pick)]).transpose();
    }
    const double threshold = logp(order[static_cast<std::size_t>(top - 1)]);
    diagnostics = set.diagnostics;
    diagnostics["method"] = "lik";
    diagnostics["alpha"] = alpha;
    diagnostics["draws_in_set"] = top;
    // The set {θ : log p(Y|θ) ≥ threshold}, relative to the maximum at θ̂ (eq. 3.11).
    diagnostics["log_likelihood_threshold"] = threshold - log_likelihood(theta_);
    diagnostics["sigma2"] = sigma2_;
    return out;
  }
  throw NumericalError(fmt::format("pem has no confidence set '{}' (it offers asymp and lik)", method), "pem");
}

MatrixXd Uncertainty::particles(const std::string& method, double alpha, Index count, Index length,
                                std::mt19937_64& rng, nlohmann::json& diagnostics) const {
  const MatrixXd thetas = theta_particles(method, alpha, count, rng, diagnostics);
  MatrixXd g(length, count);
  for (Index k = 0; k < count; ++k) g.col(k) = predictor_->impulse(thetas.col(k), length);
  if (!g.allFinite()) throw NumericalError("a particle's impulse response is not finite", "pem");
  return g;
}

}  // namespace bayesid::pem
