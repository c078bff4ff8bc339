// The Empirical Bayes estimate: the posterior of θ at the tuned hyperparameters,
// θ̂ = (R + σ²K⁻¹)⁻¹ r and Σ = σ²(R + σ²K⁻¹)⁻¹ (thesis eq. 2.52–2.53, 2.55, 2.59),
// computed by the numerical core from the statistics.
#include <bayesid/plugin.hpp>

namespace {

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
      "'g' (for arx also w^y, w^u, h and the forward-model pole radius) and 'evidence'.");
  schema.add(param::boolean("covariance", "also compute the posterior covariance (theta_std)").def(true));
  schema.need("model").need("hyperparameters").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<EbStage>(c.boolean("covariance"));
  });
}

}  // namespace

BAYESID_PLUGIN("eb", "0.1.0", register_components)
