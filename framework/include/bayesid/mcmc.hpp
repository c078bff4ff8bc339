// bayesid — MCMC numerics shared by every sampler and every stage that samples
// (fbs, confidence(method=lik), stabilize): running several chains of a Sampler with
// chain length and burn-in by Raftery–Lewis, and the diagnostics (ESS, split-R̂).
//
// The pieces, each with its reference:
// - effective sample size by Geyer's initial monotone sequence estimator (Geyer 1992,
//   "Practical Markov chain Monte Carlo", §3.3) and by batch means;
// - split-R̂ (Gelman et al., Bayesian Data Analysis 3rd ed., §11.4);
// - the Raftery–Lewis run length and burn-in (Raftery & Lewis 1992, "How many
//   iterations in the Gibbs sampler?"), applied twice as thesis §3.5 does;
// - the proposal covariance of adaptive Metropolis (Haario, Saksman & Tamminen 2001;
//   thesis eq. 3.15) from RunningMoments, s_d and ε;
// - a finite-difference Hessian for the initial proposal (Algorithm 1: the inverse
//   Hessian at the mode) when the target gives no covariance;
// - the prior on hyperparameters η (uniform in natural coordinates, log-uniform) and
//   the log-coordinate transform with its Jacobian.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "bayesid/core.hpp"
#include "bayesid/interfaces.hpp"

namespace bayesid::mcmc {

// ------------------------------------------------------------------ diagnostics

/// Effective sample size of one scalar chain by Geyer's initial monotone sequence
/// estimator: autocorrelations ρ_k (by FFT), pairs Γ_m = ρ_{2m} + ρ_{2m+1} summed while
/// positive and made monotone, τ = −1 + 2 Σ Γ_m, ESS = N/τ (at most N·log10(N), as
/// Stan caps antithetic chains). A chain that never moved has ESS 1 (one draw's worth).
/// AR(1) with coefficient φ: ESS → N(1 − φ)/(1 + φ).
[[nodiscard]] double ess_monotone(const Eigen::Ref<const Eigen::VectorXd>& chain);
/// ESS by batch means: N · s² / (b · s²_batch) with b = ⌊√N⌋ batches of ⌊N/b⌋ draws.
[[nodiscard]] double ess_batch_means(const Eigen::Ref<const Eigen::VectorXd>& chain);
/// Autocorrelations ρ_0..ρ_{N−1} of a chain (FFT, biased estimator, ρ_0 = 1).
[[nodiscard]] Eigen::VectorXd autocorrelation(const Eigen::Ref<const Eigen::VectorXd>& chain);

/// Split-R̂ of one coordinate over m ≥ 2 chains (each cut in two halves; BDA3 §11.4):
/// sqrt(((n−1)/n · W + B/n) / W). Near 1 when the chains agree; > 1.1 is the usual alarm.
/// Chains of different length are cut to the shortest. NaN when W = 0.
[[nodiscard]] double split_rhat(const std::vector<Eigen::VectorXd>& chains);

struct RafteryLewisOptions {
  double q = 0.025;      ///< the quantile to estimate
  double r = 0.005;      ///< to within ±r (in probability)
  double s = 0.95;       ///< with probability s
  double epsilon = 0.001;  ///< burn-in: |P(Z_m = i | Z_0) − π_i| ≤ ε
};

struct RafteryLewis {
  long thin = 1;        ///< k: the thinning at which Z is first-order Markov
  long burn_in = 0;     ///< M = m*·k
  long draws = 0;       ///< N = n*·k, the draws after burn-in
  long minimum = 0;     ///< N_min = Φ⁻¹((1+s)/2)² q(1−q)/r², what i.i.d. draws would need
  double dependence = 0;  ///< I = (M + N)/N_min
  bool enough = true;   ///< false when the chain is shorter than N_min (figures then from what there is)
};

/// N_min for these options (the length of the pilot run). q = 0.025, r = 0.005,
/// s = 0.95 gives 3746, the figure of Raftery & Lewis (1992).
[[nodiscard]] long raftery_lewis_minimum(const RafteryLewisOptions& options = {});
/// Raftery–Lewis on one scalar chain: Z_t = 1{x_t ≤ û_q}; the smallest thinning k for
/// which a first-order Markov chain beats a second-order one by BIC; α = P(0→1),
/// β = P(1→0) of the k-thinned Z; m* = log(ε(α+β)/max(α,β)) / log|1−α−β|,
/// n* = (2−α−β)αβ/(α+β)³ · (Φ⁻¹((1+s)/2)/r)². Normal quantiles from Boost.Math.
[[nodiscard]] RafteryLewis raftery_lewis(const Eigen::Ref<const Eigen::VectorXd>& chain,
                                         const RafteryLewisOptions& options = {});

// ------------------------------------------------------------------ proposals

/// The Hessian of f at x by central differences (step h·max(1, |x_j|), shrunk to stay in
/// the box; one-sided at a bound), symmetrised.
[[nodiscard]] Eigen::MatrixXd hessian(const std::function<double(const Eigen::VectorXd&)>& f,
                                      const Eigen::VectorXd& x, const Eigen::VectorXd& lower,
                                      const Eigen::VectorXd& upper, double h = 1e-4);

/// The initial proposal covariance Π₀ for `target` (sampling coordinates) near x:
/// target.covariance when given, else the inverse of −∇² log p at target.mode (or x),
/// where the Hessian is not negative definite or not finite, a diagonal
/// from the box ((width/10)²; (max(1, |x_j|)/10)² when unbounded).
/// Never throws; `note` (if non-null) receives what was done ("hessian", "given", "box").
[[nodiscard]] Eigen::MatrixXd initial_proposal(const Target& target, const Eigen::VectorXd& x,
                                               std::string* note = nullptr);

/// The state every random-walk sampler starts from: x0 and its log density, the
/// proposal Π₀ = initial_proposal(target, x0) (how it was chosen in extra["proposal_from"]),
/// log_scale = log(scale), and the chain's engine seeded with `seed`.
[[nodiscard]] SamplerState start_state(const Target& target, const Eigen::VectorXd& x0, std::uint64_t seed,
                                       double scale);

/// The AM proposal covariance s·(C + εI) (eq. 3.15 with constant s_d; see mcmc.cpp).
[[nodiscard]] Eigen::MatrixXd adaptive_covariance(const RunningMoments& moments, double scale, double epsilon);

/// A lower Cholesky factor L of a covariance (LLᵀ = C), with growing jitter when C is
/// only semidefinite. Throws NumericalError when even 1e-6·trace jitter fails.
[[nodiscard]] Eigen::MatrixXd proposal_factor(const Eigen::MatrixXd& covariance);

/// Whether x lies in [lower, upper] (all finite entries).
[[nodiscard]] bool inside(const Target& target, const Eigen::VectorXd& x) noexcept;

/// One Metropolis step with the symmetric proposal x' = x + L z (z ~ N(0, I) from
/// state.rng): a proposal outside the box or with non-finite log density is rejected.
/// Updates state.x, log_density, steps, accepted; returns whether it accepted.
bool metropolis_step(const Target& target, SamplerState& state, const Eigen::MatrixXd& factor);

// ------------------------------------------------------------------ coordinates and priors

/// The target in sampling coordinates: z_j = log x_j where target.log[j], with
/// log density log p(x(z)) + Σ_{log j} z_j (the Jacobian), box, mode and covariance
/// mapped (C_z = D⁻¹ C_x D⁻¹, D = diag(x) at the mode, else at x0). Throws
/// NumericalError when a log coordinate has lower < 0.
[[nodiscard]] Target sampling_target(const Target& target, const Eigen::VectorXd& x0);
/// z → x for one point of the sampling target of `target`.
[[nodiscard]] Eigen::VectorXd to_natural(const Target& target, const Eigen::VectorXd& z);
/// x → z.
[[nodiscard]] Eigen::VectorXd to_sampling(const Target& target, const Eigen::VectorXd& x);

/// The prior p(η) on hyperparameters: `uniform` on the box in natural coordinates (the
/// thesis' non-informative prior, eq. 3.14; improper where the box is unbounded), or
/// `log_uniform`: p(η_j) ∝ 1/η_j for every hyperparameter searched in log coordinates
/// (Hyper::log), uniform for the others.
enum class EtaPrior { uniform, log_uniform };
/// "uniform" or "log_uniform"; throws std::invalid_argument otherwise.
[[nodiscard]] EtaPrior eta_prior_from_string(std::string_view name);
[[nodiscard]] std::string to_string(EtaPrior prior);
/// log p(η) up to a constant: −inf outside the box.
[[nodiscard]] double log_eta_prior(EtaPrior prior, const std::vector<Hyper>& hypers, const Eigen::VectorXd& eta);

/// The target p(η|Y) ∝ p(Y|η) p(η) of eq. 3.14 over the hyperparameters' box: names
/// from the Hypers, log density log_likelihood(η) + log_eta_prior(prior, η), and, with
/// `log_coordinates`, the Hyper::log coordinates (λ, c) sampled as log η (the Jacobian
/// is added by sampling_target, so the draws still follow this density).
[[nodiscard]] Target hyperparameter_target(const std::vector<Hyper>& hypers,
                                           std::function<double(const Eigen::VectorXd&)> log_likelihood,
                                           EtaPrior prior, bool log_coordinates);

// ------------------------------------------------------------------ running chains

struct SampleOptions {
  /// Kept draws per chain. 0: by Raftery–Lewis (applied twice); otherwise, with
  /// burn_in given too, exactly this many, and a lower bound when burn_in is not.
  long draws = 0;
  /// Transitions discarded at the start. −1: by Raftery–Lewis.
  long burn_in = -1;
  long thin = 1;
  int chains = 1;
  std::uint64_t seed = 1;
  RafteryLewisOptions raftery_lewis;
  /// The most transitions one chain makes (Raftery–Lewis may ask for more: a warning).
  long max_steps = 2'000'000;
  /// Starts for chains 2..m (natural coordinates); missing ones are drawn around x0
  /// from N(x0, 4Π₀), kept inside the box and at finite density.
  std::vector<Eigen::VectorXd> starts;
};

/// Several chains of one sampler on one target, with their diagnostics.
struct ChainSet {
  std::vector<Chain> chains;
  std::vector<std::string> names;  ///< coordinate names
  /// "chains", "draws", "burn_in", "thin", "steps", "acceptance" (per chain and "mean"),
  /// "ess" and "ess_batch" per coordinate (summed over chains), "rhat" per coordinate
  /// (when m ≥ 2), "raftery_lewis" (the figures behind burn-in and length, worst
  /// coordinate), "proposal" (how Π₀ was chosen), "warnings".
  nlohmann::json diagnostics = nlohmann::json::object();
  /// What the run itself noticed (Raftery–Lewis capped, a start refused, ...);
  /// diagnose() adds these to diagnostics["warnings"].
  std::vector<std::string> run_warnings;
  [[nodiscard]] std::vector<std::string> warnings() const;
  /// All chains' kept draws stacked (chain 1 first).
  [[nodiscard]] Eigen::MatrixXd pooled() const;
  [[nodiscard]] Eigen::VectorXd pooled_log_density() const;
};

/// Runs options.chains chains of `sampler` on `target` from x0 (natural coordinates,
/// inside the box, finite density; else NumericalError). Chain c is seeded from
/// options.seed and c alone. Draws are returned in natural coordinates.
[[nodiscard]] ChainSet sample(const Sampler& sampler, const Target& target, const Eigen::VectorXd& x0,
                              const SampleOptions& options);
/// `more` further kept draws per chain, resumed from each chain's state (the same draws a
/// longer run would have made); diagnostics recomputed over all kept draws.
void extend(const Sampler& sampler, const Target& target, ChainSet& set, long more);
/// Recomputes set.diagnostics' acceptance, ESS and R̂ from the chains (sample() and
/// extend() call it; keeps "raftery_lewis", "proposal" and warnings from the run).
void diagnose(ChainSet& set);

}  // namespace bayesid::mcmc
