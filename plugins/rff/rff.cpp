// Random Fourier features for the Gaussian kernel (Rahimi & Recht 2007; thesis §6.3.1,
// eq. 6.14–6.18) and the approximated nonparametric inverse-dynamics model NP
// (eq. 6.25–6.29): every output k = 1..m is
//     y_k(s) = φ(x(s))ᵀ α_k + e_k(s),   α_k ~ N(0, ρ² I_{2d}),   e_k ~ N(0, σ²),
//     φ(x) = d^{-1/2} [cos(ω_1ᵀx/τ) … cos(ω_dᵀx/τ)  sin(ω_1ᵀx/τ) … sin(ω_dᵀx/τ)]ᵀ ∈ R^{2d},
// with ω_1..ω_d ~ N(0, I_nx) drawn once from `seed` (eq. 6.16) and x(s) the inputs of row
// s (a static map: no lags, no impulse response). φᵀ ⊗ I (eq. 6.28) means one Φ and one
// prior for all outputs: shares_outputs() is true, so the core evaluates the joint evidence
// of the m outputs from ONE c×c factorisation (c = 2d, +1 with `bias`).
//
// Kernel and width. E_ω[cos(ωᵀ(x − x')/τ)] = exp(−‖x − x'‖²/(2τ²)) for ω ~ N(0, I), so
// φ(x)ᵀφ(x') → exp(−‖x − x'‖²/(2τ²)) as d → ∞, with error O(d^{-1/2}). Eq. (6.14) as printed
// writes 2τ in the denominator; with the features (6.18) exactly as printed the limit has
// 2τ² (and §6.3.3 lists τ² among the hyperparameters): τ here is the length scale of
// (6.18), in the units of x.
//
// τ is a hyperparameter outside K (Prior::add_hyperparameters, after the kernel's ρ²)
// that enters the regressors: statistics_at(data, output, η, derivatives) builds the
// statistics at η's τ and the exact directions ∂Stats/∂τ,
//     ∂φ_j/∂τ = d^{-1/2} sin(a_j/τ) a_j/τ²,   ∂φ_{d+j}/∂τ = −d^{-1/2} cos(a_j/τ) a_j/τ²,   a_j = ω_jᵀx,
//     ∂R/∂τ = ∂ΦᵀΦ + Φᵀ∂Φ,   ∂r_k/∂τ = ∂Φᵀy_k,
// from which MarginalLikelihood::evaluate adds the τ part of ∂(−2 log p)/∂τ (`ml`'s
// analytic gradient). Cost per evaluation: O(N·d·nx) for the angles, O(N·c²) for R and
// its derivative; the evidence itself is O(c³) and never touches the rows.
//
// What regression(), predict() and simulate() cannot know (plugin API 5): the tuned τ.
// They use the spec's `tau` (the prior's initial value); only statistics_at sees η. See
// docs/algorithms.md ("Random features") for what this means for validation scores.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>
#include <random>

namespace {

using bayesid::Dataset;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

class RffModel final : public bayesid::Model {
 public:
  RffModel(Index d, std::uint64_t seed, double tau, bool bias, std::shared_ptr<const bayesid::Kernel> kernel)
      : d_(d), seed_(seed), tau_(tau), bias_(bias), kernel_(std::move(kernel)) {}

  Index dim(const Dataset&) const override { return 2 * d_ + (bias_ ? 1 : 0); }
  // One row already has a posterior (the prior regularises); `ml` with sigma2=ls needs more.
  Index min_samples(const Dataset&) const override { return 1; }
  Index history(const Dataset&) const override { return 0; }  // a static map: row t needs sample t only

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check(data);
    return {features(data, tau_, nullptr), data.y.col(output), {}};
  }
  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    return statistics_at(data, output, prior(data).initial(), nullptr);
  }
  bool shares_outputs(const Dataset&) const override { return true; }
  bool regressors_depend_on_hyperparameters() const override { return true; }

  bayesid::Stats statistics_at(const Dataset& data, Index output, const VectorXd& eta,
                               std::vector<bayesid::Stats>* derivatives) const override {
    check(data);
    const Index h = eta.size();
    const double tau = eta(h - 1);  // τ comes after the kernel's hyperparameters
    if (!(tau > 0) || !std::isfinite(tau))
      throw bayesid::NumericalError(fmt::format("rff: the width tau = {} is not positive and finite", tau), "rff");
    MatrixXd dphi;
    const MatrixXd phi = features(data, tau, derivatives ? &dphi : nullptr);
    const MatrixXd Y = output == all_outputs ? data.y : MatrixXd(data.y.col(output));
    bayesid::Stats s = bayesid::Stats::shared(phi, Y);
    if (derivatives) {
      derivatives->assign(static_cast<std::size_t>(h), bayesid::Stats());
      bayesid::Stats& ds = derivatives->back();
      ds = bayesid::Stats(phi.cols());
      ds.R.noalias() = dphi.transpose() * phi;
      ds.R += ds.R.transpose().eval();
      const MatrixXd dr = dphi.transpose() * Y;
      ds.r = dr.col(0);
      if (Y.cols() > 1) {
        ds.r_more = dr.rightCols(Y.cols() - 1);
        ds.yy_more = VectorXd::Zero(Y.cols() - 1);
      }
    }
    return s;
  }

  bayesid::Prior prior(const Dataset& data) const override {
    bayesid::Prior p;
    p.add_block(kernel_, dim(data));
    p.add_hyperparameters({bayesid::Hyper{.name = "tau",
                                          .lower = tau_ * 1e-3,
                                          .upper = tau_ * 1e3,
                                          .initial = tau_,
                                          .log = true,
                                          .magnitude = false,
                                          .doc = "width (length scale) of the Gaussian kernel the features approximate",
                                          .grid = {tau_ / 4, tau_, tau_ * 4}}});
    return p;
  }
  VectorXd predict(const VectorXd& theta, const Dataset& data, Index) const override {
    return features(data, tau_, nullptr) * theta;
  }
  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index) const override {
    return features(data, tau_, nullptr) * theta;
  }

  /// Φ(τ) (N × c) and, when `dphi` is non-null, ∂Φ/∂τ.
  MatrixXd features(const Dataset& data, double tau, MatrixXd* dphi) const {
    const MatrixXd omega = frequencies(data.inputs());
    const MatrixXd a = data.u * omega.transpose();  // N × d: a_j = ω_jᵀx
    const double s = 1.0 / std::sqrt(static_cast<double>(d_));
    const Index N = data.samples(), c = dim(data);
    // One pass over the angles, straight into Φ and ∂Φ/∂τ (no N × d temporaries: at
    // N = 1000, d = 200 each would be a fresh 1.6 MB allocation per evaluation).
    MatrixXd phi(N, c);
    if (dphi) dphi->resize(N, c);
    for (Index j = 0; j < d_; ++j) {
      const double* aj = a.col(j).data();
      double* pc = phi.col(j).data();
      double* ps = phi.col(d_ + j).data();
      for (Index i = 0; i < N; ++i) {
        const double cs = std::cos(aj[i] / tau), sn = std::sin(aj[i] / tau);
        pc[i] = s * cs;
        ps[i] = s * sn;
      }
      if (dphi) {
        double* dc = dphi->col(j).data();
        double* ds = dphi->col(d_ + j).data();
        for (Index i = 0; i < N; ++i) {
          dc[i] = ps[i] * (aj[i] / (tau * tau));
          ds[i] = -pc[i] * (aj[i] / (tau * tau));
        }
      }
    }
    if (bias_) phi.col(2 * d_).setOnes();
    if (dphi && bias_) dphi->col(2 * d_).setZero();
    return phi;
  }
  /// ω_1..ω_d ~ N(0, I_nx) (rows), a function of (seed, nx) only.
  MatrixXd frequencies(Index nx) const {
    std::mt19937_64 rng(seed_);
    std::normal_distribution<double> normal;
    MatrixXd omega(d_, nx);
    for (Index j = 0; j < d_; ++j)
      for (Index i = 0; i < nx; ++i) omega(j, i) = normal(rng);
    return omega;
  }

 private:
  void check(const Dataset& data) const {
    if (data.inputs() < 1)
      throw bayesid::DataError("rff needs at least one input column (the input locations x)", data.source);
    if (data.samples() < 1) throw bayesid::DataError("rff needs at least one sample; the record has none", data.source);
  }

  Index d_;
  std::uint64_t seed_;
  double tau_;
  bool bias_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "rff",
                "random Fourier features of the Gaussian kernel, the NP model y_k = φ(x)ᵀα_k + e_k shared by every "
                "output (thesis eq. 6.17–6.18, 6.26–6.29)");
  schema.describe(
      "φ(x) = d^{-1/2}[cos(ω_jᵀx/τ), sin(ω_jᵀx/τ)]_{j=1..d} ∈ R^{2d} with ω_j ~ N(0, I) drawn once from `seed` and x "
      "the inputs of the current row (a static map). φ(x)ᵀφ(x') approximates exp(−‖x − x'‖²/(2τ²)). Every output "
      "has α_k ~ N(0, ρ²I) with the prior `kernel` (diag: ρ² = lambda) and one noise variance, so `ml` tunes ρ², τ "
      "(and σ²) on the joint evidence from one factorisation, with the exact gradient through Φ(τ); NP-ML is "
      "'rff(d=200) | ml | eb'. `tau` is τ's starting value; ml searches it in [tau/1000, 1000·tau] from the grid "
      "{tau/4, tau, 4·tau}. Give inputs of comparable scale (one τ serves every input).");
  schema.add(param::integer("d", "number of random frequencies (c = 2d features, +1 with bias)").def(100).in(
      Range::closed(1, 20000)));
  schema.add(param::integer("seed", "seed of the frequencies ω_1..ω_d ~ N(0, I)").def(1).in(Range::at_least(0)));
  schema.add(param::real("tau", "kernel width τ (length scale, units of the inputs): the starting value of the "
                                "hyperparameter 'tau'")
                 .def(1.0)
                 .in(Range::above(0.0)));
  schema.add(param::boolean("bias", "add a constant regressor (prior variance from the same kernel)").def(false));
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of each α_k (diag: ρ²I)").def_spec("diag"));
  schema.provide("model");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    const double tau = c.real("tau");
    if (!std::isfinite(tau) || !(tau > 0)) c.fail("tau", fmt::format("tau={} must be positive and finite", tau));
    return std::make_unique<RffModel>(static_cast<Index>(c.integer("d")), static_cast<std::uint64_t>(c.integer("seed")),
                                      tau, c.boolean("bias"), c.make<Kernel>("kernel"));
  });
}

}  // namespace

BAYESID_PLUGIN("rff", "0.1.0", register_components)
