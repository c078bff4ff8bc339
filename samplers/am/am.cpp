// am — the adaptive Metropolis of Haario, Saksman & Tamminen (2001), as thesis §3.3
// (Algorithm 1) uses it for Full Bayes.
//
// Proposals N(x_t, Π_t). For the first t0 transitions Π_t = s·Π₀ with Π₀ the target's
// covariance or the inverse Hessian of −log p at the mode (mcmc::initial_proposal:
// Algorithm 1's "inverse of the Hessian of the marginal likelihood at η̂_EB"); after
// that Π_t = s·(C_t + ε·diag Π₀) with C_t the covariance of the chain's whole history,
// kept by the recursion (3.15) (RunningMoments; see mcmc.cpp for the recursion and how
// it relates to the printed formula). ε regularises C_t (Haario's ε I), relative to Π₀'s
// diagonal so that it does not depend on the target's units.
//
// s starts at s_d = 2.4²/d (Gelman, Roberts & Gilks 1996) and is then adjusted toward
// the target acceptance (default 0.3, thesis §3.3) by the Robbins–Monro recursion
// log s ← log s + γ_t (a_t − a*), γ_t = (t + 1)^(−0.6), a_t ∈ {0, 1} whether transition t
// was accepted: a diminishing adaptation, so the chain stays ergodic (Andrieu & Thoms
// 2008, as Haario's covariance recursion itself). With adapt=burn_in both adaptations
// stop after burn-in and the kept draws are an ordinary Metropolis chain.
#include <bayesid/mcmc.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

struct Settings {
  double target_acceptance = 0.3;
  double epsilon = 1e-6;
  long t0 = 200;
  bool always = true;
};

class AdaptiveMetropolis final : public bayesid::Sampler {
 public:
  explicit AdaptiveMetropolis(Settings s) : s_(s) {}

  bayesid::SamplerState start(const bayesid::Target& target, const VectorXd& x0, std::uint64_t seed) const override {
    bayesid::SamplerState s =
        bayesid::mcmc::start_state(target, x0, seed, 2.4 * 2.4 / static_cast<double>(target.dim));  // s_d = 2.4²/d
    s.moments.add(x0);
    return s;
  }

  void advance(const bayesid::Target& target, bayesid::SamplerState& state, Eigen::Ref<MatrixXd> draws,
               Eigen::Ref<VectorXd> log_density, bool burn_in) const override {
    const bool adapting = s_.always || burn_in;
    const MatrixXd regulariser = s_.epsilon * MatrixXd(state.proposal.diagonal().asDiagonal());
    MatrixXd L;
    const auto factor = [&] {
      const double s = std::exp(state.log_scale);
      L = state.moments.count < s_.t0
              ? bayesid::mcmc::proposal_factor(s * state.proposal)
              : bayesid::mcmc::proposal_factor(bayesid::mcmc::adaptive_covariance(state.moments, s, 0.0) + s * regulariser);
    };
    factor();
    for (Eigen::Index i = 0; i < draws.rows(); ++i) {
      const bool accepted = bayesid::mcmc::metropolis_step(target, state, L);
      draws.row(i) = state.x.transpose();
      log_density(i) = state.log_density;
      if (!adapting) continue;
      const double gamma = std::pow(static_cast<double>(state.steps) + 1.0, -0.6);
      state.log_scale += gamma * ((accepted ? 1.0 : 0.0) - s_.target_acceptance);
      state.moments.add(state.x);
      factor();
    }
  }

 private:
  Settings s_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::sampler, "am", "adaptive Metropolis (Haario, Saksman & Tamminen 2001), thesis Algorithm 1");
  schema.describe("Gaussian random-walk proposals whose covariance follows the chain's history by the recursion "
                  "(3.15), started from the inverse Hessian at the mode, scaled by s (2.4²/d to start) tuned toward "
                  "the target acceptance. Chain length and burn-in by Raftery–Lewis unless the stage gives them.");
  schema.add(param::real("acceptance", "the acceptance rate s is tuned toward").def(0.3).in(Range{0.0, 1.0, true, true}));
  schema.add(param::real("epsilon", "regularisation ε of the adapted covariance, relative to diag Π₀")
                 .def(1e-6)
                 .in(Range::closed(0.0, 1.0)));
  schema.add(param::integer("t0", "transitions with the initial proposal before the covariance adapts")
                 .def(200)
                 .in(Range::closed(2, 100000000)));
  schema.add(param::enumeration("adapt", {"always", "burn_in"},
                                "adapt throughout (Haario; diminishing) or only during burn-in")
                 .def_spec("always"));
  registry.add<Sampler>(schema, [](const Config& c) -> std::unique_ptr<Sampler> {
    Settings s;
    s.target_acceptance = c.real("acceptance");
    s.epsilon = c.real("epsilon");
    s.t0 = c.integer("t0");
    s.always = c.string("adapt") == "always";
    return std::make_unique<AdaptiveMetropolis>(s);
  });
}

}  // namespace

BAYESID_PLUGIN("am", "0.1.0", register_components)
