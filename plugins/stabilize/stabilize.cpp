// stabilize — a stable forward model from a Bayesian ARX predictor (thesis chapter 5).
//
// After `arx(…) | ml | eb` the predictor θ̂ = [ŵ^y; ŵ^u] is stable, but the forward model
// G = W^u/(1 − W^y), H = 1/(1 − W^y) (eq. 5.6) is stable only when every root of
// A(z) = z^na − Σ ŵ^y(k) z^(na−k) (eq. 5.7) lies inside the unit disc: ρ̄ < 1. When it
// does, this stage changes nothing and says so; otherwise one of three remedies:
//
// - method=lmi (§5.3): project ŵ^y onto the LMI region (problem 5.13, w^y = P⁻¹ψ, 5.14),
//   by DSDP (lmi.cpp); ŵ^u is kept ("LMI" model). scope=full is (5.13) on all na
//   coefficients; scope=factor (the default, for speed) on the factor of A(z) holding the
//   roots of modulus ≥ threshold, the other roots kept (lmi_projection_factor).
// - method=penalty (§5.4, Algorithm 11): re-tune η by minimising −ln p_η(Y) + J(ρ̄_η)
//   (5.17–5.18) with the configured optimiser (Ipopt by default), where ρ̄_η is the
//   dominant root of the posterior mean ŵ^y_η (5.16). The gradient is exact:
//   ∂J/∂η = J'(ρ̄) (∂ρ̄/∂w^y)ᵀ ∂ŵ^y_η/∂η, with ∂ρ̄/∂w^y by eigenvalue perturbation
//   (plugins/arx/dominant_root.hpp) and, writing θ̂ = K a, a = (RK + σ²I)⁻¹ r (no K⁻¹,
//   so a singular kernel is fine),  ∂θ̂/∂η_j = (I − K (RK + σ²I)⁻¹ R) ∂K/∂η_j a.
//   Schedule: α = 1, δ = ρ̄_k(1 + ε) while ρ̄_k ≥ 1, α and δ lowered by Δα, Δδ when a
//   round makes no progress; then a last minimisation with α = ε, δ = 1 from the stable
//   point (5.19), and the posterior mean there (5.20): the "ML+PF" model.
// - method=mcmc (§5.5, Algorithm 13): a random-walk chain on η with proposal N(η, γH⁻¹)
//   (H the Hessian of −ln p_η(Y)p(η) at the mode, 5.27–5.29; γ by a pilot run toward
//   30 % acceptance; the configured sampler through bayesid::mcmc::sample), then an
//   independence Metropolis–Hastings chain on θ = (w^y, w^u) whose proposal is the
//   mixture (1/M) Σ_i N(μ_i, Σ_i) of the posteriors at M of the η draws (5.31–5.33).
//   With q(η) = p(η|Y) in (5.34), p(Y|θ) p_S(θ|η_i) p(η_i)/q(η_i) = k_i 1_S(θ) N(θ; μ_i, Σ_i)
//   (Bayes' rule at η_i), so the stable posterior is p_S(θ|Y) ∝ 1_S(θ) Σ_i k_i N(θ; μ_i, Σ_i).
//   The truncation constants k_i = 1/P_{η_i}(stable) of (5.22) have no closed form; we
//   take them equal over the draws (documented approximation), so that the acceptance
//   (5.36) is 1 for a stable proposal and 0 for an unstable one. estimate=mean averages
//   the forward impulse responses g_i, h_i of the chain (5.37: stable, as an average of
//   stable responses); estimate=map keeps the draw with the largest p_S (5.38).
//
// Everything runs on the workspace's (normalised) record; w^y has no units, g and the
// reported w^u are converted back to the user's units with Workspace::scaling.
#include <fmt/format.h>

#include <Eigen/Dense>
#include <bayesid/mcmc.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <limits>

#include "../arx/dominant_root.hpp"
#include "lmi.hpp"

namespace {

using bayesid::Dataset;
using bayesid::NumericalError;
using bayesid::Workspace;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

enum class Method { lmi, penalty, mcmc };
enum class Estimate { mean, map };

nlohmann::json vec(const VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

/// The forward impulse responses of θ: g (horizon × nu, from the model) and h (1..horizon).
struct Forward {
  MatrixXd g;
  VectorXd h;
};

VectorXd noise_response(const VectorXd& wy, Index horizon) {
  VectorXd h = VectorXd::Zero(horizon + 1);
  h(0) = 1;
  for (Index k = 1; k <= horizon; ++k)
    for (Index j = 1; j <= wy.size() && j <= k; ++j) h(k) += wy(j - 1) * h(k - j);
  return h.tail(horizon);
}

/// Posterior mean θ̂(η) = K a, a = (RK + σ²I)⁻¹ r, and (optionally) ∂θ̂/∂η_j.
struct MeanDerivative {
  VectorXd mean;
  MatrixXd d;  ///< c × dim η
};

MeanDerivative posterior_mean(const bayesid::Stats& s, const bayesid::Prior& prior, const VectorXd& eta, double sigma2,
                              bool derivative) {
  MeanDerivative out;
  MatrixXd K;
  prior.matrix(eta, K);
  const Index c = K.rows();
  MatrixXd A = s.R * K;
  A.diagonal().array() += sigma2;
  const Eigen::PartialPivLU<MatrixXd> lu(A);
  const VectorXd a = lu.solve(s.r);
  out.mean = K * a;
  if (derivative) {
    std::vector<MatrixXd> dK;
    prior.gradient(eta, dK);
    out.d.resize(c, static_cast<Index>(dK.size()));
    for (std::size_t j = 0; j < dK.size(); ++j) {
      const VectorXd b = dK[j] * a;
      out.d.col(static_cast<Index>(j)) = b - K * lu.solve(s.R * b);
    }
  }
  return out;
}

/// What a method returns: the stabilised θ (and η for penalty), its figures, and — for
/// the MCMC mean — impulse responses that are not those of one θ.
struct Outcome {
  VectorXd theta;
  std::optional<VectorXd> eta;
  std::optional<Forward> forward;  ///< set: g, h of the estimate (MCMC mean); else from theta
  double dominant_pole = 0.0;
  double objective = 0.0;
  nlohmann::json diagnostics = nlohmann::json::object();
};

class StabilizeStage final : public bayesid::Stage {
 public:
  StabilizeStage(bayesid::Config config, Method method, Estimate estimate,
                 std::shared_ptr<const bayesid::Optimizer> optimizer, std::shared_ptr<const bayesid::Sampler> sampler)
      : config_(std::move(config)),
        method_(method),
        estimate_(estimate),
        optimizer_(std::move(optimizer)),
        sampler_(std::move(sampler)) {}

  // A forward model is what the model's report says it has: w^y and its dominant root.
  void check(const bayesid::Model& model, const Dataset& shape) const override {
    nlohmann::json j;
    try {
      model.report(VectorXd::Zero(model.dim(shape)), shape, j);
    } catch (const bayesid::DataError&) {
      return;  // a model that needs the data to report: checked when the stage runs
    }
    if (!j.contains("wy") || !j.contains("dominant_pole"))
      config_.fail_at(config_.where,
                      "stabilize needs a model with a forward model G = W^u/(1 − W^y) built from a predictor, and this "
                      "model has none (an FIR is stable as it is): use e.g. 'arx(na=30, nb=30) | ml | eb | stabilize'");
  }

  void run(Workspace& ws) const override {
    const auto start = std::chrono::steady_clock::now();
    if (!ws.theta || !ws.eta || !ws.sigma2)
      throw std::logic_error("stabilize: no estimate or hyperparameters in the workspace (the builder checks this)");
    const bayesid::Model& model = ws.model();
    const Dataset& data = ws.data();
    nlohmann::json report;
    model.report(*ws.theta, data, report);
    if (!report.contains("wy") || !report.contains("dominant_pole"))
      config_.fail_at(config_.where, "stabilize needs a model with a forward model (arx): this model reports none");
    na_ = static_cast<Index>(report["wy"].size());
    const Index horizon = model.impulse_length();
    const bayesid_arx::DominantRoot before = bayesid_arx::dominant_root(ws.theta->head(na_), false);
    nlohmann::json info = {{"method", method_name()},
                           {"estimate", estimate_ == Estimate::mean ? "mean" : "map"},
                           {"dominant_pole_before", before.radius}};
    // ∂ρ̄/∂η through the posterior mean (5.16) at the hyperparameters of the estimate, in the
    // user's units of η (a scale hyperparameter's derivative divides by its factor).
    {
      const MeanDerivative md = posterior_mean(ws.stats(), ws.prior(), *ws.eta, *ws.sigma2, true);
      const bayesid_arx::DominantRoot r = bayesid_arx::dominant_root(md.mean.head(na_), true);
      const VectorXd d_eta = md.d.topRows(na_).transpose() * r.gradient;
      const auto hypers = ws.prior().hyperparameters();
      nlohmann::json dj = nlohmann::json::object();
      for (Index j = 0; j < d_eta.size(); ++j)
        dj[hypers[static_cast<std::size_t>(j)].name] = d_eta(j) / ws.hyper_factor(j);
      info["dominant_pole_d_eta"] = std::move(dj);
      info["dominant_pole_smooth"] = r.smooth;
    }
    Outcome out;
    if (stable(before.radius)) {
      out.theta = *ws.theta;
      out.dominant_pole = before.radius;
      info["changed"] = false;
      info["note"] = fmt::format("the forward model is already stable (ρ̄ = {:.6g} < 1): the estimate is unchanged",
                                 before.radius);
    } else {
      switch (method_) {
        case Method::lmi: out = lmi(ws); break;
        case Method::penalty: out = penalty(ws); break;
        case Method::mcmc: out = mcmc(ws, horizon); break;
      }
      if (!stable(out.dominant_pole) || !out.theta.allFinite())
        throw NumericalError(fmt::format("stabilize(method={}): the result is still unstable (ρ̄ = {:.9g})", method_name(),
                                         out.dominant_pole));
      info["changed"] = true;
      ws.theta = out.theta;
      // The posterior covariance at the EB hyperparameters no longer describes the estimate.
      ws.covariance.reset();
      ws.uncertainty.reset();
      if (out.eta) {
        ws.eta = *out.eta;
        bayesid::MarginalLikelihood ml(ws.stats(), ws.prior());
        ws.covariance = ml.posterior(*ws.eta, *ws.sigma2, true).covariance;
        ws.result["evidence"] = ml.evaluate(*ws.eta, *ws.sigma2, false).value;
      }
    }
    Forward f = out.forward ? *out.forward
                            : Forward{model.impulse_response(out.theta, data, horizon), noise_response(out.theta.head(na_), horizon)};
    // Back to the user's units: g and w^u scale by the θ factor of their input's block.
    const auto factor = [&](Index input) {
      return ws.scaling.theta.size() > 0 ? ws.scaling.theta(na_ + input * nb(ws)) : 1.0;
    };
    nlohmann::json g = nlohmann::json::object(), wu = nlohmann::json::object();
    for (Index i = 0; i < data.inputs(); ++i) {
      const VectorXd gi = f.g.col(i) * factor(i);
      const VectorXd wui = out.theta.segment(na_ + i * nb(ws), nb(ws)) * factor(i);
      if (data.inputs() == 1) {
        g = vec(gi);
        wu = vec(wui);
      } else {
        g[data.input_names[static_cast<std::size_t>(i)]] = vec(gi);
        wu[data.input_names[static_cast<std::size_t>(i)]] = vec(wui);
      }
    }
    info["wy"] = vec(out.theta.head(na_));
    info["wu"] = wu;
    info["g"] = g;
    info["h"] = vec(f.h);
    info["dominant_pole"] = out.dominant_pole;
    info["stable"] = stable(out.dominant_pole);
    info["objective"] = out.objective;
    info["seconds"] = bayesid::seconds_since(start);
    ws.result["stabilize"] = std::move(info);
    out.diagnostics["seconds"] = bayesid::seconds_since(start);
    ws.diagnostics["stabilize"] = std::move(out.diagnostics);
    ws.add_time("stabilize", bayesid::seconds_since(start));
  }

 private:
  // Stable: ρ̄ < 1 − margin (a root within rounding of the unit circle, such as ρ̄ = 1
  // computed as 1 − 1e-16, counts as unstable).
  bool stable(double rho) const { return rho < 1.0 - config_.real("margin"); }
  std::string method_name() const {
    return method_ == Method::lmi ? "lmi" : method_ == Method::penalty ? "penalty" : "mcmc";
  }
  Index nb(Workspace& ws) const { return (ws.theta->size() - na_) / std::max<Index>(1, ws.data().inputs()); }

  // ------------------------------------------------------------ §5.3
  Outcome lmi(Workspace& ws) const {
    const VectorXd wt = ws.theta->head(na_);
    const double radius = config_.real("radius"), threshold = config_.real("threshold");
    const int max_iterations = static_cast<int>(config_.integer("max_iterations"));
    const bayesid_stabilize::LmiResult r =
        config_.string("scope") == "factor"
            ? bayesid_stabilize::lmi_projection_factor(wt, radius, threshold, config_.real("p_min"),
                                                       config_.real("gap_tolerance"), max_iterations)
            : bayesid_stabilize::lmi_projection(wt, radius, config_.real("p_min"), config_.real("gap_tolerance"),
                                                max_iterations);
    Outcome out;
    out.theta = *ws.theta;
    out.theta.head(na_) = r.wy;
    out.dominant_pole = bayesid_arx::dominant_root(r.wy, false).radius;
    out.objective = r.objective;
    out.diagnostics = r.diagnostics;
    out.diagnostics["distance"] = (r.wy - wt).norm();
    if (!stable(out.dominant_pole))
      throw NumericalError(fmt::format("lmi: DSDP reported '{}' but w^y = P̂⁻¹ψ̂ has ρ̄ = {:.9g}, not below 1 − margin "
                                       "= {:.9g} (a P̂ too close to singular; lower 'radius')",
                                       r.diagnostics["status"].get<std::string>(), out.dominant_pole,
                                       1.0 - config_.real("margin")));
    return out;
  }

  // ------------------------------------------------------------ §5.4, Algorithm 11
  Outcome penalty(Workspace& ws) const {
    const bayesid::Stats& stats = ws.stats();
    const bayesid::Prior& prior = ws.prior();
    const double sigma2 = *ws.sigma2;
    const double eps = config_.real("epsilon"), d_alpha = config_.real("delta_alpha"),
                 d_delta = config_.real("delta_delta");
    const long rounds = config_.integer("max_rounds");
    bayesid::MarginalLikelihood ml(stats, prior);
    const auto hypers = prior.hyperparameters();
    const Index d = static_cast<Index>(hypers.size());
    bayesid::Objective objective;
    objective.dim = d;
    objective.lower.resize(d);
    objective.upper.resize(d);
    for (Index j = 0; j < d; ++j) {
      objective.lower(j) = hypers[static_cast<std::size_t>(j)].lower;
      objective.upper(j) = hypers[static_cast<std::size_t>(j)].upper;
    }
    double alpha = 1.0, delta = 1.0;  // step 5
    long evaluations = 0;
    // A round (5.18) only has to reach Ω_S: the first evaluated η with a stable posterior
    // mean and an objective no worse than at the round's start ends it (thrown through the
    // optimiser, caught below) — then steps 12–13.
    struct StableFound {
      VectorXd eta;
    };
    bool stop_when_stable = false;
    double round_start = 0.0;  // f at the round's start: a stable point must not be worse
    // −ln p_η(Y) + J(ρ̄_η) (5.18); +∞ where ρ̄_η ≥ δ (the optimiser steps back).
    objective.evaluate = [&](const VectorXd& eta, VectorXd* grad) -> double {
      ++evaluations;
      const bayesid::Evidence ev = ml.evaluate(eta, sigma2, grad != nullptr);
      const MeanDerivative m = posterior_mean(stats, prior, eta, sigma2, grad != nullptr);
      const bayesid_arx::DominantRoot root = bayesid_arx::dominant_root(m.mean.head(na_), grad != nullptr);
      if (!(root.radius < delta)) return std::numeric_limits<double>::infinity();
      const double J = std::pow(alpha * (delta - root.radius), -alpha) - std::pow(alpha * delta, -alpha);
      if (stop_when_stable && stable(root.radius) && 0.5 * ev.value + J <= round_start) throw StableFound{eta};
      if (grad) {
        const double dJ = alpha * std::pow(alpha, -alpha) * std::pow(delta - root.radius, -alpha - 1.0);
        *grad = 0.5 * ev.d_eta + dJ * (m.d.topRows(na_).transpose() * root.gradient);
      }
      return 0.5 * ev.value + J;
    };
    const auto rho_of = [&](const VectorXd& eta) {
      return bayesid_arx::dominant_root(posterior_mean(stats, prior, eta, sigma2, false).mean.head(na_), false).radius;
    };
    VectorXd eta = *ws.eta;
    double rho = rho_of(eta);
    nlohmann::json history = nlohmann::json::array();
    int stalls = 0;
    for (long round = 0; !stable(rho); ++round) {
      if (round >= rounds)
        throw NumericalError(fmt::format("penalty: ρ̄ = {:.6g} is still ≥ 1 after {} rounds of Algorithm 11 (α = {:.3g}, "
                                         "δ = {:.6g}); raise max_rounds",
                                         rho, rounds, alpha, delta));
      // Step 7: the barrier just beyond the current ρ̄, so that the start is admissible.
      delta = rho * (1.0 + eps);
      const double f0 = objective.evaluate(eta, nullptr);
      round_start = f0;
      bayesid::OptimizeResult r;
      bool reached = false;
      stop_when_stable = true;
      try {
        r = optimizer_->minimize(objective, eta);
      } catch (const StableFound& found) {
        reached = true;
        r.x = found.eta;
        r.value = -std::numeric_limits<double>::infinity();
        r.message = "stopped at the first stable point (Ω_S reached)";
      }
      stop_when_stable = false;
      const bool better =
          reached || (r.x.allFinite() && std::isfinite(r.value) && r.value < f0 - 1e-12 * std::abs(f0));
      const double rho_start = rho;
      if (better) {
        eta = r.x;
        rho = rho_of(eta);
      }
      // Progress is progress toward Ω_S: a better f whose ρ̄ moved by less than 1 % of its
      // distance to the circle counts as a stall too (rounds of ~1e-6 in ρ̄ otherwise run
      // to max_rounds before the stable start of Remark 5.4.2).
      const bool progress = reached || (better && rho < rho_start - 0.01 * (rho_start - 1.0));
      if (!progress) {
        // Step 9–11: no progress — a softer barrier (smaller α); δ follows ρ̄ at the next round.
        alpha = std::max(eps, alpha - d_alpha);
        delta = std::max(1.0, delta - d_delta);
        ++stalls;
      }
      history.push_back({{"alpha", alpha}, {"delta", delta}, {"value", reached ? nlohmann::json(nullptr) : nlohmann::json(r.value)},
                         {"rho", rho}, {"progress", progress}, {"reached_stable", reached},
                         {"iterations", r.iterations}, {"message", r.message}});
      if (!stable(rho) && (stalls >= 2 || round + 1 >= rounds)) {
        // Remark 5.4.2: Ω_S is not empty because a scale hyperparameter of the w^y block
        // taken to 0 gives ŵ^y → 0. The barrier cannot cross ρ̄ = δ, so when the rounds stall
        // the stable start of steps 12–13 is the largest factor t (halving, then 30
        // bisection steps) by which the block's scale hyperparameters can be multiplied
        // for a stable posterior mean.
        const auto& groups = prior.groups();
        const auto& block0 = prior.blocks().front();
        const auto& group = groups[static_cast<std::size_t>(block0.group)];
        std::vector<Index> scales;
        for (Index j = group.first; j < group.first + group.count; ++j)
          if (hypers[static_cast<std::size_t>(j)].magnitude) scales.push_back(j);
        if (scales.empty())
          throw NumericalError(fmt::format("penalty: ρ̄ = {:.6g} ≥ 1 and Algorithm 11 stalls; the w^y block's kernel has "
                                           "no scale hyperparameter to shrink toward a stable start (Remark 5.4.2)",
                                           rho));
        const auto scaled = [&](double t) {
          VectorXd e = eta;
          for (const Index j : scales) e(j) = std::max(objective.lower(j), t * eta(j));
          return e;
        };
        double lo = 0.0, hi = 1.0;  // ρ̄(scaled(hi)) ≥ 1; find lo with a stable ρ̄
        for (int k = 0; k < 60 && lo == 0.0; ++k) {
          const double t = hi * 0.5;
          if (stable(rho_of(scaled(t)))) lo = t;
          else hi = t;
        }
        if (lo == 0.0)
          throw NumericalError(fmt::format("penalty: no stable posterior mean even with the w^y block's scale "
                                           "hyperparameters shrunk by 2^-60 (ρ̄ = {:.6g})",
                                           rho_of(scaled(0.0))));
        for (int k = 0; k < 30; ++k) {
          const double t = 0.5 * (lo + hi);
          if (stable(rho_of(scaled(t)))) lo = t;
          else hi = t;
        }
        eta = scaled(lo);
        rho = rho_of(eta);
        history.push_back({{"remark_5_4_2_scale", lo}, {"rho", rho}});
      }
    }
    // Step 12–13: α = ε, δ = 1 from the stable point, then the posterior mean (5.19–5.20).
    alpha = eps;
    delta = 1.0;
    const double start_value = objective.evaluate(eta, nullptr);
    const bayesid::OptimizeResult last = optimizer_->minimize(objective, eta);
    std::string last_message = last.message;
    if (last.x.allFinite() && std::isfinite(last.value) && last.value <= start_value) eta = last.x;
    Outcome out;
    out.eta = eta;
    out.theta = posterior_mean(stats, prior, eta, sigma2, false).mean;
    out.dominant_pole = bayesid_arx::dominant_root(out.theta.head(na_), false).radius;
    out.objective = objective.evaluate(eta, nullptr);
    out.diagnostics = {{"optimizer", config_.component("optimizer").canonical()},
                       {"rounds", history},
                       {"final", {{"alpha", alpha}, {"delta", delta}, {"iterations", last.iterations},
                                  {"converged", last.converged}, {"message", last_message}}},
                       {"evaluations", evaluations},
                       {"neg_log_evidence_before", 0.5 * ml.evaluate(*ws.eta, sigma2, false).value},
                       {"neg_log_evidence_after", 0.5 * ml.evaluate(eta, sigma2, false).value}};
    return out;
  }

  // ------------------------------------------------------------ §5.5, Algorithm 13
  Outcome mcmc(Workspace& ws, Index horizon) const {
    namespace mc = bayesid::mcmc;
    const bayesid::Stats& stats = ws.stats();
    const bayesid::Prior& prior = ws.prior();
    const double sigma2 = *ws.sigma2;
    const auto hypers = prior.hyperparameters();
    const Index d = static_cast<Index>(hypers.size());
    bayesid::MarginalLikelihood ml(stats, prior);
    const auto log_lik = [&](const VectorXd& eta) {
      try {
        return -0.5 * ml.evaluate(eta, sigma2, false).value;
      } catch (const NumericalError&) {
        return -std::numeric_limits<double>::infinity();
      }
    };
    // (o) η ~ p(η|Y): random walk N(η, γH⁻¹) from the mode η̲ = η̂ (uniform p(η): 5.27 = ML).
    bayesid::Target target = mc::hyperparameter_target(hypers, log_lik, mc::EtaPrior::uniform, false);
    const VectorXd mode = *ws.eta;
    target.mode = mode;
    MatrixXd H = mc::hessian([&](const VectorXd& x) { return -target.log_density(x); }, mode, target.lower, target.upper);
    std::string proposal = "hessian";
    MatrixXd Hinv;
    {
      Eigen::SelfAdjointEigenSolver<MatrixXd> es(H);
      if (H.allFinite() && es.info() == Eigen::Success && es.eigenvalues().minCoeff() > 0) {
        Hinv = es.eigenvectors() * es.eigenvalues().cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
      } else {
        // A mode on a bound (or a flat direction): the library's fallback.
        Hinv = mc::initial_proposal(target, mode, &proposal);
      }
    }
    const std::uint64_t seed = ws.seed() ^ 0x5eab1e5ULL;
    double gamma = 2.38 * 2.38 / static_cast<double>(d);
    const long pilot = config_.integer("pilot");
    nlohmann::json pilots = nlohmann::json::array();
    for (int k = 0; k < 8; ++k) {
      target.covariance = gamma * Hinv;
      mc::SampleOptions po;
      po.draws = pilot;
      po.burn_in = 0;
      po.seed = seed + 17 * static_cast<std::uint64_t>(k + 1);
      const mc::ChainSet p = mc::sample(*sampler_, target, mode, po);
      const double acc = p.chains[0].acceptance;
      pilots.push_back({{"gamma", gamma}, {"acceptance", acc}});
      if (std::abs(acc - 0.3) < 0.05) break;
      gamma *= std::clamp(std::pow(std::max(acc, 0.01) / 0.3, 1.5), 0.2, 5.0);
    }
    target.covariance = gamma * Hinv;
    mc::SampleOptions so;
    so.draws = config_.integer("draws");
    so.burn_in = config_.integer("burn_in");
    so.seed = seed;
    const mc::ChainSet chain = mc::sample(*sampler_, target, mode, so);
    const MatrixXd etas = chain.pooled();
    const Index T = etas.rows();
    // (i) the mixture proposal (5.31–5.33) over M of the η draws, evenly spaced.
    const Index M = std::min<Index>(T, config_.integer("components"));
    struct Component {
      VectorXd mean;
      MatrixXd L;   // Σ = LLᵀ
      double log_norm;  // −½ log det Σ
    };
    std::vector<Component> comps;
    comps.reserve(static_cast<std::size_t>(M));
    for (Index i = 0; i < M; ++i) {
      const VectorXd eta = etas.row((i * T) / M).transpose();
      bayesid::Posterior post = ml.posterior(eta, sigma2, true);
      Component c;
      c.L = mc::proposal_factor(post.covariance);
      c.log_norm = -c.L.diagonal().array().log().sum();
      c.mean = std::move(post.mean);
      comps.push_back(std::move(c));
    }
    const Index dim = comps.front().mean.size();
    // log of (1/M) Σ_i N(θ; μ_i, Σ_i) up to the common (2π)^{−c/2}.
    const auto log_mixture = [&](const VectorXd& theta) {
      double best = -std::numeric_limits<double>::infinity();
      std::vector<double> terms(comps.size());
      for (std::size_t i = 0; i < comps.size(); ++i) {
        const VectorXd z = comps[i].L.triangularView<Eigen::Lower>().solve(theta - comps[i].mean);
        terms[i] = comps[i].log_norm - 0.5 * z.squaredNorm();
        best = std::max(best, terms[i]);
      }
      double s = 0;
      for (double t : terms) s += std::exp(t - best);
      return best + std::log(s / static_cast<double>(comps.size()));
    };
    // (ii) the independence chain with acceptance (5.36): p_S/q is 1_S (see the top).
    std::mt19937_64& rng = ws.rng();
    std::normal_distribution<double> normal;
    std::uniform_int_distribution<Index> pick(0, M - 1);
    const long draws = config_.integer("draws");
    VectorXd current;
    double current_rho = 0;
    long proposals = 0, accepted = 0, unstable = 0;
    MatrixXd gsum = MatrixXd::Zero(horizon, ws.data().inputs());
    VectorXd hsum = VectorXd::Zero(horizon);
    MatrixXd gcur;
    VectorXd hcur;
    double max_rho = 0;
    long kept = 0;
    VectorXd best;
    double best_log = -std::numeric_limits<double>::infinity(), best_rho = 0;
    const long max_proposals = draws * config_.integer("max_tries");
    while (kept < draws) {
      if (proposals >= max_proposals)
        throw NumericalError(fmt::format("mcmc: {} of {} proposals from the posterior mixture (5.31) were unstable; no "
                                         "stable posterior to sample (raise max_tries, or use method=lmi)",
                                         unstable, proposals));
      ++proposals;
      const Component& c = comps[static_cast<std::size_t>(pick(rng))];
      VectorXd z(dim);
      for (Index k = 0; k < dim; ++k) z(k) = normal(rng);
      const VectorXd proposal_theta = c.mean + c.L * z;
      const double rho = bayesid_arx::dominant_root(proposal_theta.head(na_), false).radius;
      const bool is_stable = stable(rho) && proposal_theta.allFinite();
      if (!is_stable) ++unstable;
      if (is_stable) {
        ++accepted;
        current = proposal_theta;
        current_rho = rho;
        gcur = ws.model().impulse_response(current, ws.data(), horizon);
        hcur = noise_response(current.head(na_), horizon);
        if (estimate_ == Estimate::map) {
          const double lp = log_mixture(current);
          if (lp > best_log) {
            best_log = lp;
            best = current;
            best_rho = rho;
          }
        }
      }
      if (current.size() == 0) continue;  // no stable state yet: the chain starts at the first stable draw
      gsum += gcur;
      hsum += hcur;
      max_rho = std::max(max_rho, current_rho);
      ++kept;
    }
    Outcome out;
    out.diagnostics = {{"sampler", config_.component("sampler").canonical()},
                       {"eta_chain", chain.diagnostics},
                       {"gamma", gamma},
                       {"pilot", pilots},
                       {"proposal", proposal},
                       {"components", M},
                       {"proposals", proposals},
                       {"accepted", accepted},
                       {"unstable", unstable},
                       {"acceptance", static_cast<double>(accepted) / static_cast<double>(proposals)},
                       {"draws", kept},
                       {"note", "the truncation constants k_eta of (5.22) are taken equal over the eta draws"}};
    if (estimate_ == Estimate::map) {
      out.theta = best;
      out.dominant_pole = best_rho;
      out.objective = -best_log;  // −log p_S(θ̄|Y) up to a constant
      return out;
    }
    // Mean (5.37): ĝ, ĥ; the predictor W^y = 1 − 1/Ĥ, W^u = Ĝ/Ĥ truncated to na, nb lags.
    Forward f{gsum / static_cast<double>(kept), hsum / static_cast<double>(kept)};
    VectorXd inv = VectorXd::Zero(horizon + 1);  // 1/Ĥ
    inv(0) = 1;
    for (Index k = 1; k <= horizon; ++k)
      for (Index j = 1; j <= k; ++j) inv(k) -= f.h(j - 1) * inv(k - j);
    out.theta = VectorXd::Zero(ws.theta->size());
    const Index nbl = nb(ws);
    for (Index k = 1; k <= na_ && k <= horizon; ++k) out.theta(k - 1) = -inv(k);
    for (Index i = 0; i < ws.data().inputs(); ++i)
      for (Index k = 1; k <= nbl && k <= horizon; ++k) {
        double acc = 0;
        for (Index j = 1; j <= k; ++j) acc += inv(k - j) * f.g(j - 1, i);
        out.theta(na_ + i * nbl + k - 1) = acc;
      }
    // The poles of an average of transfer functions are the union of theirs.
    out.dominant_pole = max_rho;
    out.forward = std::move(f);
    out.objective = 0.0;
    out.diagnostics["predictor_dominant_pole"] = bayesid_arx::dominant_root(out.theta.head(na_), false).radius;
    return out;
  }

  bayesid::Config config_;
  Method method_;
  Estimate estimate_;
  std::shared_ptr<const bayesid::Optimizer> optimizer_;
  std::shared_ptr<const bayesid::Sampler> sampler_;
  mutable Index na_ = 0;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "stabilize",
                "a stable forward model from an ARX predictor: LMI (eq. 5.13), penalty (Alg. 11) or stable-posterior "
                "MCMC (Alg. 13)");
  schema.describe(
      "After 'arx(…) | ml | eb': when the forward model G = W^u/(1 − W^y), H = 1/(1 − W^y) (eq. 5.6) is already "
      "stable (dominant root ρ̄ < 1) nothing changes and 'stabilize.note' says so. Otherwise method=lmi projects w^y "
      "onto the LMI region |z| ≤ radius (problem 5.13–5.14, DSDP); method=penalty re-tunes η by minimising "
      "−ln p_η(Y) + J(ρ̄_η) (5.17–5.20, Algorithm 11) with the optimizer; method=mcmc samples the stable posterior "
      "(Algorithm 13, 5.27–5.38) and reports its mean forward impulse responses (estimate=mean, 5.37) or its best "
      "draw (estimate=map, 5.38). The result's 'stabilize' object has the stabilised w^y, w^u, g, h, dominant_pole, "
      "objective and seconds; diagnostics.stabilize the solver's figures. A result that is still unstable is a "
      "numerical error, never returned.");
  schema.add(param::enumeration("method", {"lmi", "penalty", "mcmc"}, "the remedy of thesis §5.3, §5.4 or §5.5")
                 .def_spec("lmi"));
  schema.add(param::enumeration("estimate", {"mean", "map"},
                                "method=mcmc: the average of the forward impulse responses (5.37) or the draw of "
                                "largest stable posterior density (5.38)")
                 .def_spec("mean"));
  schema.add(param::real("margin", "a forward model counts as stable when ρ̄ < 1 − margin")
                 .def(1e-9)
                 .in(Range{0.0, 0.5, false, true}));
  schema.add(param::real("radius", "method=lmi: the LMI region is the disc |z| ≤ radius (1: the closed unit disc)")
                 .def(0.999)
                 .in(Range{0.0, 1.0, true, false}));
  schema.add(param::enumeration("scope", {"factor", "full"},
                                "method=lmi: 'full' is problem (5.13) on all na coefficients of A(z) (na(na+1)/2 + na SDP "
                                "variables: about 1 s for na = 30); 'factor' applies (5.13) to the factor of A(z) with the "
                                "roots of modulus >= threshold only and keeps the other roots (a documented deviation; "
                                "milliseconds)")
                 .def_spec("factor"));
  schema.add(param::real("threshold",
                         "method=lmi, scope=factor: the roots of modulus >= threshold are projected, the others kept "
                         "(below radius)")
                 .def(0.9)
                 .in(Range{0.0, 1.0, true, false}));
  schema.add(param::real("p_min",
                         "method=lmi: P ⪰ p_min·I in (5.13) (Tr P = n, so 1 is the mean eigenvalue); 0: the thesis' "
                         "P ⪰ 0, whose minimum need not be attained")
                 .def(1e-3)
                 .in(Range{0.0, 1.0, false, true}));
  schema.add(param::real("gap_tolerance", "method=lmi: DSDP's relative duality-gap tolerance").def(1e-7).in(
      Range{0.0, 1.0, true, true}));
  schema.add(param::integer("max_iterations", "method=lmi: DSDP's iteration limit").def(200).in(Range::closed(1, 100000)));
  schema.add(param::component("optimizer", Kind::optimizer, "method=penalty: the optimiser of each round of (5.18) (a round needs a better point, not full convergence)").def_spec("ceres(max_iterations=30)"));
  schema.add(param::real("epsilon", "method=penalty: ε of Algorithm 11 (δ = ρ̄(1 + ε); the final α)").def(0.01).in(
      Range{0.0, 1.0, true, true}));
  schema.add(param::real("delta_alpha", "method=penalty: Δα when a round makes no progress").def(0.1).in(
      Range{0.0, 1.0, true, true}));
  schema.add(param::real("delta_delta", "method=penalty: Δδ when a round makes no progress").def(0.01).in(
      Range{0.0, 1.0, true, true}));
  schema.add(param::integer("max_rounds", "method=penalty: the most rounds of Algorithm 11 (then, or after two rounds without progress, "
                                               "the stable start of Remark 5.4.2)").def(50).in(
      Range::closed(1, 10000)));
  schema.add(param::component("sampler", Kind::sampler, "method=mcmc: the random walk on η (proposal γH⁻¹, 5.29)")
                 .def_spec("rwmh(scale=1)"));
  schema.add(param::integer("draws", "method=mcmc: T, kept draws of each chain").def(1000).in(Range::closed(10, 10000000)));
  schema.add(param::integer("burn_in", "method=mcmc: burn-in of the η chain").def(200).in(Range::closed(0, 10000000)));
  schema.add(param::integer("pilot", "method=mcmc: length of each pilot run that tunes γ toward 30 % acceptance")
                 .def(200)
                 .in(Range::closed(10, 1000000)));
  schema.add(param::integer("components", "method=mcmc: M, η draws whose posteriors make the proposal mixture (5.31)")
                 .def(50)
                 .in(Range::closed(1, 100000)));
  schema.add(param::integer("max_tries", "method=mcmc: at most draws × max_tries proposals").def(50).in(
      Range::closed(1, 1000000)));
  schema.need("model").need("hyperparameters").need("estimate").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    const std::string m = c.string("method");
    const Method method = m == "lmi" ? Method::lmi : m == "penalty" ? Method::penalty : Method::mcmc;
    if (method == Method::lmi) {
      // The LMI region must lie inside what the stage then calls stable (ρ̄ < 1 − margin), and
      // scope=factor keeps the roots below threshold: they must lie inside the region too.
      const double radius = c.real("radius"), margin = c.real("margin"), threshold = c.real("threshold");
      if (!(radius < 1.0 - margin))
        c.fail("radius", fmt::format("stabilize(method=lmi): the region |z| ≤ radius = {:g} reaches beyond what "
                                     "margin={:g} calls stable (ρ̄ < 1 − margin = {:g}): give a radius below {:g}",
                                     radius, margin, 1.0 - margin, 1.0 - margin));
      if (c.string("scope") == "factor" && !(threshold < radius))
        c.fail("threshold", fmt::format("stabilize(method=lmi, scope=factor): threshold {:g} must lie below radius "
                                        "{:g} (the roots kept, |z| < threshold, must stay inside the region)",
                                        threshold, radius));
    }
    std::shared_ptr<const Optimizer> optimizer;
    std::shared_ptr<const Sampler> sampler;
    if (method == Method::penalty) optimizer = c.make<Optimizer>("optimizer");
    if (method == Method::mcmc) sampler = c.make<Sampler>("sampler");
    return std::make_unique<StabilizeStage>(c, method, c.string("estimate") == "map" ? Estimate::map : Estimate::mean,
                                            std::move(optimizer), std::move(sampler));
  });
}

}  // namespace

BAYESID_PLUGIN("stabilize", "0.1.0", register_components)
