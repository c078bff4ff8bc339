// template_rwm — an out-of-tree bayesid sampler plugin, written as a template to copy.
//
// A sampler plugin is a transition kernel: `start` builds a SamplerState at a point and
// `advance` makes transitions, taking every random number from state.rng. The library
// (bayesid/mcmc.hpp: mcmc::sample) runs the chains around it — several chains, log
// coordinates with their Jacobian, Raftery–Lewis chain length and burn-in, ESS, R̂,
// resuming from a saved state — so the plugin holds only the algorithm.
//
// This one is random-walk Metropolis inside a box: propose x' = x + s·D·z, z ~ N(0, I),
// D = diag of per-coordinate scales, accept with probability min(1, p(x')/p(x))
// (mcmc::metropolis_step; a proposal outside the box has density 0 and is rejected).
// During burn-in the step s adapts towards an acceptance rate of 0.3 (Robbins–Monro on
// log s, kept in state.log_scale) and D to the chain's running standard deviations
// (state.moments); after burn-in the kernel is fixed, so the kept draws are a Markov chain
// with the target as its stationary law. Everything that changes lives in the state, so
// a chain resumed from it continues exactly. `bayesid check sampler template_rwm` runs it
// on analytic targets.
#include <bayesid/mcmc.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using Eigen::VectorXd;

class RandomWalkSampler final : public bayesid::Sampler {
 public:
  bayesid::SamplerState start(const bayesid::Target& target, const VectorXd& x0, std::uint64_t seed) const override {
    bayesid::SamplerState s;
    s.x = x0;
    s.log_density = target.log_density(x0);
    s.proposal = Eigen::MatrixXd::Identity(target.dim, target.dim);  // D² until the chain has a history
    s.log_scale = std::log(2.38 / std::sqrt(static_cast<double>(target.dim)));
    s.rng.seed(seed);
    return s;
  }

  void advance(const bayesid::Target& target, bayesid::SamplerState& state, Eigen::Ref<Eigen::MatrixXd> draws,
               Eigen::Ref<VectorXd> log_density, bool burn_in) const override {
    for (Eigen::Index i = 0; i < draws.rows(); ++i) {
      // The proposal factor s·D (diagonal, so its own Cholesky factor).
      const Eigen::MatrixXd factor =
          std::exp(state.log_scale) * Eigen::MatrixXd(state.proposal.diagonal().cwiseSqrt().asDiagonal());
      const bool accepted = bayesid::mcmc::metropolis_step(target, state, factor);
      draws.row(i) = state.x.transpose();
      log_density(i) = state.log_density;
      if (!burn_in) continue;
      // Adapt: step towards 30 % acceptance, scales to the running variances.
      state.log_scale += (accepted ? 0.7 : -0.3) / std::sqrt(static_cast<double>(state.steps));
      state.moments.add(state.x);
      if (state.moments.count > 100)
        state.proposal.diagonal() = state.moments.covariance.diagonal().cwiseMax(1e-24);
    }
  }
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::sampler, "template_rwm", "adaptive random-walk Metropolis in a box (sampler template)");
  schema.describe("Gaussian random-walk proposals, adapted during burn-in (step and per-coordinate scales), then "
                  "fixed. Built out of tree from bayesid's examples/plugin-templates/sampler.");
  registry.add<Sampler>(schema, [](const Config&) -> std::unique_ptr<Sampler> {
    return std::make_unique<RandomWalkSampler>();
  });
}

}  // namespace

BAYESID_PLUGIN("template_rwm", "0.1.0", register_components)
