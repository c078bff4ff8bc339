// rwmh — random-walk Metropolis with a given proposal covariance and scale.
//
// Proposals x' = x + L z, z ~ N(0, I), L Lᵀ = s·Π, accepted with probability
// min(1, p(x')/p(x)) (Metropolis et al. 1953); a proposal outside the box has density 0
// and is rejected. Π is the target's covariance when it gives one (an asymptotic
// covariance, the inverse Hessian at the mode: thesis §3.2's LIK sets use the asymptotic
// covariance of PEM), else the library's finite-difference inverse Hessian
// (mcmc::initial_proposal). s defaults to 2.38²/d, optimal for a Gaussian target with
// Π its covariance (Gelman, Roberts & Gilks 1996: acceptance ≈ 0.23 as d grows).
// Nothing adapts: the kernel is fixed, so every transition after burn-in leaves the
// target invariant. Chain length, burn-in, several chains and the diagnostics come from
// the library (mcmc::sample).
#include <bayesid/mcmc.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using Eigen::VectorXd;

class RandomWalkMetropolis final : public bayesid::Sampler {
 public:
  explicit RandomWalkMetropolis(double scale) : scale_(scale) {}

  bayesid::SamplerState start(const bayesid::Target& target, const VectorXd& x0, std::uint64_t seed) const override {
    const double d = static_cast<double>(target.dim);
    return bayesid::mcmc::start_state(target, x0, seed, scale_ > 0 ? scale_ : 2.38 * 2.38 / d);
  }

  void advance(const bayesid::Target& target, bayesid::SamplerState& state, Eigen::Ref<Eigen::MatrixXd> draws,
               Eigen::Ref<VectorXd> log_density, bool /*burn_in*/) const override {
    const Eigen::MatrixXd L = bayesid::mcmc::proposal_factor(std::exp(state.log_scale) * state.proposal);
    for (Eigen::Index i = 0; i < draws.rows(); ++i) {
      bayesid::mcmc::metropolis_step(target, state, L);
      draws.row(i) = state.x.transpose();
      log_density(i) = state.log_density;
    }
  }

 private:
  double scale_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::sampler, "rwmh", "random-walk Metropolis with a given proposal covariance and scale");
  schema.describe("Gaussian random-walk proposals N(x, s·Π) with Π the target's covariance (or the inverse "
                  "finite-difference Hessian of −log p at the mode), fixed throughout. Chain length and burn-in by "
                  "Raftery–Lewis unless the stage gives them.");
  schema.add(param::real("scale", "s in N(x, s·Π); 0: 2.38²/d (Gelman, Roberts & Gilks 1996)")
                 .def(0.0)
                 .in(Range::closed(0.0, 1e6)));
  registry.add<Sampler>(schema, [](const Config& c) -> std::unique_ptr<Sampler> {
    return std::make_unique<RandomWalkMetropolis>(c.real("scale"));
  });
}

}  // namespace

BAYESID_PLUGIN("rwmh", "0.1.0", register_components)
