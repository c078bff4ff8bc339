// template_rwm — an out-of-tree bayesid sampler plugin, written as a template to copy.
//
// Random-walk Metropolis inside a box: propose x' = x + s·D·z, z ~ N(0, I), D = diag of
// per-coordinate scales, accept with probability min(1, p(x')/p(x)); a proposal outside
// the box has density 0 and is rejected. During burn-in the step s adapts towards an
// acceptance rate of 0.3 (Robbins–Monro on log s) and D to the chain's running standard
// deviations; after burn-in the kernel is fixed, so the kept draws are a Markov chain
// with the target as its stationary law. Every draw comes from the caller's engine:
// the same seed gives the same chain. `bayesid check sampler template_rwm` runs it on an
// analytic Gaussian target.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using Eigen::VectorXd;

class RandomWalkSampler final : public bayesid::Sampler {
 public:
  RandomWalkSampler(int draws, int burn_in, int thin) : draws_(draws), burn_in_(burn_in), thin_(thin) {}

  bayesid::Chain sample(const bayesid::Target& target, const VectorXd& x0, std::mt19937_64& rng) const override {
    const auto inside = [&](const VectorXd& x) {
      return (x.array() >= target.lower.array()).all() && (x.array() <= target.upper.array()).all();
    };
    if (!inside(x0)) throw bayesid::NumericalError("the start is outside the box", "template_rwm");
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    VectorXd x = x0, scale = VectorXd::Ones(target.dim), mean = x0, m2 = VectorXd::Zero(target.dim);
    double lp = target.log_density(x), log_step = std::log(2.38 / std::sqrt(static_cast<double>(target.dim)));
    if (!std::isfinite(lp)) throw bayesid::NumericalError("the log density is not finite at the start", "template_rwm");
    bayesid::Chain chain;
    chain.draws.resize(draws_, target.dim);
    long accepted = 0, kept_steps = 0;
    const long total = burn_in_ + static_cast<long>(draws_) * thin_;
    for (long i = 0, row = 0; i < total; ++i) {
      VectorXd proposal(target.dim);
      for (Eigen::Index j = 0; j < target.dim; ++j) proposal(j) = x(j) + std::exp(log_step) * scale(j) * normal(rng);
      double lq = -HUGE_VAL;
      if (inside(proposal)) lq = target.log_density(proposal);
      const bool accept = std::isfinite(lq) && std::log(uniform(rng)) < lq - lp;
      if (accept) {
        x = proposal;
        lp = lq;
      }
      if (i < burn_in_) {
        // Adapt: step towards 30 % acceptance, scales to the running standard deviations.
        log_step += (accept ? 0.7 : -0.3) / std::sqrt(static_cast<double>(i + 1));
        const VectorXd delta = x - mean;
        mean += delta / static_cast<double>(i + 1);
        m2 += delta.cwiseProduct(x - mean);
        if (i > 100) scale = (m2 / static_cast<double>(i)).cwiseSqrt().cwiseMax(1e-12);
        continue;
      }
      ++kept_steps;
      accepted += accept ? 1 : 0;
      if ((i - burn_in_ + 1) % thin_ == 0) chain.draws.row(row++) = x.transpose();
    }
    chain.acceptance = kept_steps ? static_cast<double>(accepted) / static_cast<double>(kept_steps) : 0.0;
    return chain;
  }

 private:
  int draws_, burn_in_, thin_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::sampler, "template_rwm", "adaptive random-walk Metropolis in a box (sampler template)");
  schema.describe("Gaussian random-walk proposals, adapted during burn-in (step and per-coordinate scales), then "
                  "fixed. Built out of tree from bayesid's examples/plugin-templates/sampler.");
  schema.add(param::integer("draws", "draws kept after burn-in and thinning").def(20000).in(Range::closed(1, 100000000)));
  schema.add(param::integer("burn_in", "adaptation steps, discarded").def(5000).in(Range::closed(0, 100000000)));
  schema.add(param::integer("thin", "keep every thin-th draw").def(1).in(Range::closed(1, 10000)));
  registry.add<Sampler>(schema, [](const Config& c) -> std::unique_ptr<Sampler> {
    return std::make_unique<RandomWalkSampler>(static_cast<int>(c.integer("draws")), static_cast<int>(c.integer("burn_in")),
                                               static_cast<int>(c.integer("thin")));
  });
}

}  // namespace

BAYESID_PLUGIN("template_rwm", "0.1.0", register_components)
