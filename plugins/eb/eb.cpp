// The Empirical Bayes estimate: the posterior of θ at the tuned hyperparameters,
// θ̂ = (R + σ²K⁻¹)⁻¹ r and Σ = σ²(R + σ²K⁻¹)⁻¹ (thesis eq. 2.52–2.53, 2.55, 2.59),
// computed by the numerical core from the statistics.
//
// The EB confidence set (thesis §3.3–3.4). With η fixed at η̂ the posterior of θ is
// Gaussian, so the α-level region is the ellipsoid (3.12)
//     E_α = { x : (x − θ̂)ᵀ Σ⁻¹ (x − θ̂) ≤ χ²_{α,c} },   Pr(χ²(c) < χ²_{α,c}) = α,
// with c = dim θ (for FIR θ = g and c = n, exactly the thesis' χ_{α,n}). The particle
// set (3.22) is the draws θ = θ̂ + L z, z ~ N(0, I), Σ = LLᵀ, that fall inside it —
// ‖z‖² ≤ χ²_{α,c}, so the quadratic form costs a norm, not a solve — mapped through the
// model's impulse response (3.19). About a fraction α of the draws is kept; the
// diagnostics say how many. χ² quantiles from Boost.Math.
#include <fmt/format.h>

#include <bayesid/mcmc.hpp>
#include <bayesid/plugin.hpp>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

class EbUncertainty final : public bayesid::ImpulseUncertainty {
 public:
  EbUncertainty(std::shared_ptr<const bayesid::Model> model, bayesid::Dataset data, VectorXd mean, MatrixXd factor)
      : model_(std::move(model)), data_(std::move(data)), mean_(std::move(mean)), factor_(std::move(factor)) {}

  std::vector<std::string> methods() const override { return {"eb"}; }

  MatrixXd particles(const std::string& method, double alpha, Index count, Index length, std::mt19937_64& rng,
                     nlohmann::json& diagnostics) const override {
    if (method != "eb") throw std::logic_error("eb: asked for a set it does not support (the confidence stage checks)");
    const Index c = mean_.size();
    const double threshold = boost::math::quantile(boost::math::chi_squared(static_cast<double>(c)), alpha);
    // Expected draws count/α; the cap only guards against a broken engine.
    const long cap = static_cast<long>(100.0 * static_cast<double>(count) / alpha) + 1000;
    std::normal_distribution<double> normal;
    const Index nu = data_.inputs();
    MatrixXd out(length * nu, count);
    VectorXd z(c);
    long drawn = 0;
    Index kept = 0;
    while (kept < count) {
      if (drawn >= cap)
        throw bayesid::NumericalError(fmt::format("only {} of {} draws fell inside the χ² ellipsoid", kept, drawn), "eb");
      ++drawn;
      for (Index i = 0; i < c; ++i) z(i) = normal(rng);
      if (z.squaredNorm() > threshold) continue;
      const VectorXd theta = mean_ + factor_.triangularView<Eigen::Lower>() * z;
      out.col(kept++) = model_->impulse_response(theta, data_, length).reshaped();
    }
    diagnostics = {{"construction", "draws of N(θ̂, Σ) inside the χ² ellipsoid (3.12, 3.22)"},
                   {"dof", c},
                   {"chi2_quantile", threshold},
                   {"drawn", drawn},
                   {"kept", kept},
                   {"fraction", static_cast<double>(kept) / static_cast<double>(drawn)}};
    return out;
  }

 private:
  std::shared_ptr<const bayesid::Model> model_;
  bayesid::Dataset data_;
  VectorXd mean_;
  MatrixXd factor_;
};

class EbStage final : public bayesid::Stage {
 public:
  explicit EbStage(bool covariance) : covariance_(covariance) {}

  void run(bayesid::Workspace& ws) const override {
    const auto start = std::chrono::steady_clock::now();
    if (!ws.eta || !ws.sigma2)
      throw std::logic_error("eb: no hyperparameters in the workspace (the pipeline builder checks this)");
    bayesid::MarginalLikelihood ml(ws.stats(), ws.prior());
    bayesid::Posterior post = ml.posterior(*ws.eta, *ws.sigma2, covariance_);
    const bayesid::Evidence e = ml.evaluate(*ws.eta, *ws.sigma2, false);
    ws.uncertainty.reset();
    // The confidence sets live in impulse-response space: none for a model without an
    // impulse response or for outputs that share one workspace (θ stacks θ_1..θ_m).
    if (covariance_ && ws.output() != bayesid::Model::all_outputs && ws.model().impulse_length() > 0) {
      try {
        ws.uncertainty = std::make_shared<EbUncertainty>(ws.model_ptr(), ws.data(), post.mean,
                                                         bayesid::mcmc::proposal_factor(post.covariance));
      } catch (const bayesid::NumericalError&) {
        ws.warn("eb: the posterior covariance is not positive definite even with jitter: no confidence set");
      }
    }
    ws.theta = std::move(post.mean);
    if (covariance_) ws.covariance = std::move(post.covariance);
    else ws.covariance.reset();
    ws.result["evidence"] = e.value;
    ws.diagnostics["eb"] = {{"fast_path", e.fast_path}, {"kernel_clamped", e.clamped}};
    if (e.clamped) ws.warn("eb: the kernel is numerically singular at these hyperparameters (pivots clamped to 0)");
    ws.add_time("posterior", bayesid::seconds_since(start));
  }

 private:
  bool covariance_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "eb", "Empirical Bayes estimate: posterior mean and covariance of θ (eq. 2.52–2.53, 2.59)");
  schema.describe(
      "Computes θ̂ = (R + σ²K⁻¹)⁻¹ r and its posterior covariance at the hyperparameters set before it (by ml or "
      "fixed). The result has 'theta', 'theta_std' (posterior standard deviations), the model's impulse response "
      "'g' (for arx also w^y, w^u, h and the forward-model pole radius) and 'evidence'. With the covariance it "
      "leaves the posterior N(θ̂, Σ) for confidence(method=eb): the draws inside the χ² ellipsoid (3.12, 3.22).");
  schema.add(param::boolean("covariance", "also compute the posterior covariance (theta_std; needed by confidence)").def(true));
  schema.need("model").need("hyperparameters").provide("estimate").provide("uncertainty");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<EbStage>(c.boolean("covariance"));
  });
}

}  // namespace

BAYESID_PLUGIN("eb", "0.1.0", register_components)
