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
// regression_at(data, output, η) (plugin API 7) gives the rows at η — Φ(η), y_k and Ψ_k —
// for rls and for the pipeline's validation; regression() is regression_at the spec's
// starting values. predict() and simulate() take no η and use the spec's `tau` (and the
// filters' starting coefficients); the pipeline validates through regression_at instead.
//
// The semiparametric models (thesis §6.3.2, all in the form y = μ(x) + φ(x)ᵀθ + e, eq. 6.21),
// `rbd=` with the RBD regressor Ψ_k of output k (rbd.hpp; base parameters π_b, from the
// record's q, dq, ddq inputs and tau/fx..mz outputs, `robot`, `sensor`):
//   rbd=none    NP  (6.26–6.29): as above.
//   rbd=mean    SP  (6.30–6.33): y_k = Ψ_kπ + Φα_k + e_k with π a hyperparameter (after τ in η,
//               Prior::set_mean_from_hyperparameters), shared by every output; `ml` minimises
//               over (ρ², τ, π, σ²) jointly, whose minimum over π at fixed (ρ², τ, σ²) is the
//               profile likelihood (6.46) at π̂_WLS (6.45); π starts at the LS estimate.
//   rbd=ls      SP2 (6.34–6.37): π̂ by least squares of y on Ψ first (Prior::set_fixed_mean),
//               the random features on the residuals y − Ψπ̂.
//   rbd=kernel  SPK (6.38–6.42): y_k = Ψ_kπ + Φα_k + e_k with π ~ N(0, γ²I) (`rbd_prior`, diag: γ² =
//               rbd.lambda) and α_k ~ N(0, ρ²I), one π for every output (pi=shared): the prior's mean
//               Ψ_kπ with π in η and the mean's prior N(0, K_π) (Prior::add_mean_prior, plugin API 10),
//               whose evidence minimised over π is the joint marginal likelihood with π integrated
//               out (at π = E[π | Y]). pi=per_output: θ_k = [π; α_k], Φ_k = [Ψ_k, Φ], prior
//               blockdiag(γ²I, ρ²I) per output channel (the `rbd_prior` block beside the features').
// The model `rbd` (P, 6.22–6.24) is y_k = Ψ_kπ + e_k with the prior `kernel` on π, one π for
// every output (stacks_outputs, plugin API 9: the regression of the stacked rows).
//
// Outputs. NP, SP, SP2 and SPK share Φ and the prior across outputs (one factorisation; π of SP,
// SP2 and SPK is one vector for every output through Ψ_k; SPK's couples the outputs a posteriori,
// which the mean's prior carries: the core's c×c factor and a p×p one). P stacks them (θ = π
// alone). rff(rbd=kernel, pi=per_output) estimates one π per output channel instead.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <bayesid/dense.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <memory>
#include <optional>

#include "features.hpp"
#include "locations.hpp"
#include "rbd.hpp"

namespace {

using bayesid::Dataset;
using bayesid::rff::Locations;
using bayesid::rff::RandomFeatures;
using bayesid::rff::RbdRegressor;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

enum class Rbd { none, mean, ls, kernel };

/// The direction ∂Stats/∂s of Stats::shared(Φ, Y, Ψ) when Φ moves along dΦ (Y and Ψ fixed).
// ∂Stats along one direction into `ds`, reusing its storage (ml keeps its directions
// between evaluations: c × c fresh pages per direction and evaluation cost as much as a
// syr2k at d = 50).
void direction_into(const MatrixXd& phi, const MatrixXd& dphi, const MatrixXd& Y, const std::vector<MatrixXd>& psi,
                    bayesid::Stats& ds) {
  const Index c = phi.cols();
  ds.R.resize(c, c);
  bayesid::dense::symmetric_cross_lower(dphi, phi, ds.R);  // dΦᵀΦ + ΦᵀdΦ (syr2k)
  bayesid::dense::symmetrize_lower(ds.R);
  ds.yy = 0.0;
  ds.n = 0.0;
  ds.logdet_w = 0.0;
  thread_local MatrixXd dr;  // every output in one product (the same rounding for each)
  dr.resize(c, Y.cols());
  bayesid::dense::cross_product(dphi, Y, dr);
  ds.r = dr.col(0);
  if (Y.cols() > 1) {
    ds.r_more = dr.rightCols(Y.cols() - 1);
    ds.yy_more = VectorXd::Zero(Y.cols() - 1);
  } else {
    ds.r_more.resize(0, 0);
    ds.yy_more.resize(0);
  }
  ds.mean_gram.resize(0, 0);
  ds.mean_rhs.resize(0, 0);
  if (!psi.empty()) {
    const Index p = psi.front().cols();
    ds.mean_cross.resize(c, p * static_cast<Index>(psi.size()));
    for (std::size_t k = 0; k < psi.size(); ++k)
      bayesid::dense::cross_product(dphi, psi[k], ds.mean_cross.middleCols(static_cast<Index>(k) * p, p));
  } else {
    ds.mean_cross.resize(0, 0);
  }
}

/// output_scale=[…] has one divisor per output column of the record.
void check_output_scale(const VectorXd& out_scale, const Dataset& data, const char* who) {
  if (out_scale.size() != 0 && out_scale.size() != data.outputs())
    throw bayesid::DataError(fmt::format("{}(output_scale=[…]) divides {} outputs, but the run has {} ({}): give one "
                                         "divisor per output column, in --output's order",
                                         who, out_scale.size(), data.outputs(), fmt::join(data.output_names, ", ")),
                             data.source);
}

/// A `list` of positive finite reals (scale=, output_scale=), or empty when absent.
VectorXd positive_list(const bayesid::Config& c, const char* name) {
  VectorXd v;
  if (!c.has(name)) return v;
  const auto& list = c.list(name);
  v.resize(static_cast<Index>(list.size()));
  for (std::size_t j = 0; j < list.size(); ++j) {
    const double s = list[j].as_real();
    if (!std::isfinite(s) || !(s > 0))
      c.fail_at(list[j].where, fmt::format("every {} must be positive and finite, got {}", name, s));
    v(static_cast<Index>(j)) = s;
  }
  return v;
}

class RffModel final : public bayesid::Model {
 public:
  RffModel(RandomFeatures features, double tau, std::shared_ptr<const bayesid::Kernel> kernel, Rbd rbd,
           std::shared_ptr<const RbdRegressor> regressor, std::shared_ptr<const bayesid::Kernel> rbd_prior,
           std::optional<Locations> locations, bool shared_pi = true, VectorXd scale = {}, VectorXd out_scale = {})
      : features_(std::move(features)),
        tau_(tau),
        kernel_(std::move(kernel)),
        rbd_(rbd),
        regressor_(std::move(regressor)),
        rbd_prior_(std::move(rbd_prior)),
        locations_(std::move(locations)),
        coupled_(rbd == Rbd::kernel && !shared_pi),
        scale_(std::move(scale)),
        out_scale_(std::move(out_scale)) {}

  Index dim(const Dataset& data) const override {
    return features_.dim() + (coupled_ ? regressor_->dim(layout(data)) : 0);
  }
  // One row already has a posterior (the prior regularises); `ml` with sigma2=ls needs more.
  // The record's columns are checked here, before any work (the pipeline asks this first;
  // a stream asks it of an empty shape, so no sample count is checked here).
  Index min_samples(const Dataset& data) const override {
    if (regressor_) (void)layout(data);
    return 1;
  }
  // A static map: row t needs sample t only — or, with derivative-free locations, the M before it.
  Index history(const Dataset&) const override { return locations_ ? locations_->lags() : 0; }

  // At the spec's τ (and the filters' starting coefficients): regression_at the prior's initial η.
  bayesid::Regression regression(const Dataset& data, Index output) const override {
    return regression_at(data, output, initial_eta());
  }
  bayesid::Regression regression_at(const Dataset& data, Index output, const VectorXd& eta) const override {
    check(data);
    check_eta(eta);
    MatrixXd phi = phi_at(data, eta, nullptr, nullptr);
    VectorXd y = data.y.col(output);
    if (out_scale_.size() > 0) y /= out_scale_(output);
    if (rbd_ == Rbd::none) return {std::move(phi), std::move(y), {}};
    auto psi = rbd_psi(data, output);
    if (coupled_) return {joined(psi.front(), phi), std::move(y), {}};
    return {std::move(phi), std::move(y), std::move(psi.front())};
  }
  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    return statistics_at(data, output, prior(data).initial(), nullptr);
  }
  bool shares_outputs(const Dataset&) const override { return !coupled_; }
  bool regressors_depend_on_hyperparameters() const override { return true; }

  bayesid::Stats statistics_at(const Dataset& data, Index output, const VectorXd& eta,
                               std::vector<bayesid::Stats>* derivatives) const override {
    check(data);
    check_eta(eta);
    const Index t = tau_index();
    if (coupled_ && output == all_outputs)
      throw std::logic_error("rff(rbd=kernel, pi=per_output) does not share its outputs");
    // Φ and ∂Φ/∂τ in buffers kept per thread (ml calls this about a hundred times).
    thread_local MatrixXd phi, dphi;
    thread_local std::vector<MatrixXd> dlocations;
    phi_into(data, eta, phi, derivatives ? &dphi : nullptr, derivatives ? &dlocations : nullptr);
    const MatrixXd Y = scaled_outputs(data, output);
    std::vector<MatrixXd> psi;
    if (rbd_ != Rbd::none) psi = rbd_psi(data, output);
    if (coupled_) {
      // Φ_k = [Ψ_k, Φ(τ)]: Ψ_k does not move with τ.
      phi = joined(psi.front(), phi);
      if (derivatives) dphi = joined(MatrixXd::Zero(data.samples(), psi.front().cols()), dphi);
      psi.clear();
    }
    bayesid::Stats s = bayesid::Stats::shared(phi, Y, psi);
    if (derivatives) {
      // τ's and the filters' directions reuse the storage of the caller's vector; the
      // kernels' hyperparameters (and SP's π) do not move Φ: empty statistics.
      derivatives->resize(static_cast<std::size_t>(eta.size()));
      const std::size_t moved = 1 + (locations_ ? dlocations.size() : 0);
      for (std::size_t j = 0; j < derivatives->size(); ++j)
        if (j < static_cast<std::size_t>(t) || j >= static_cast<std::size_t>(t) + moved) (*derivatives)[j] = bayesid::Stats();
      direction_into(phi, dphi, Y, psi, (*derivatives)[static_cast<std::size_t>(t)]);
      for (std::size_t i = 0; locations_ && i < dlocations.size(); ++i)
        direction_into(phi, dlocations[i], Y, psi, (*derivatives)[static_cast<std::size_t>(t + 1) + i]);
    }
    return s;
  }

  // The rows behind statistics_at (plugin API 13) for ml's gradient: Φ(η), Y, Ψ_k and ∂Φ/∂τ,
  // ∂Φ/∂h of every filter coefficient. Not for pi=per_output (Φ_k = [Ψ_k, Φ] per channel).
  bool rows_at(const Dataset& data, Index output, const VectorXd& eta, bayesid::Stats& stats,
               bayesid::RowDirections& rows) const override {
    if (coupled_) return false;
    check(data);
    check_eta(eta);
    const Index t = tau_index();
    rows.dphi.resize(static_cast<std::size_t>(eta.size()));
    thread_local std::vector<MatrixXd> dlocations;
    phi_into(data, eta, rows.phi, &rows.dphi[static_cast<std::size_t>(t)], locations_ ? &dlocations : nullptr);
    for (std::size_t j = 0; j < rows.dphi.size(); ++j) {
      const bool moves = j == static_cast<std::size_t>(t) ||
                         (locations_ && j > static_cast<std::size_t>(t) && j <= static_cast<std::size_t>(t) + dlocations.size());
      if (!moves) rows.dphi[j].resize(0, 0);
    }
    for (std::size_t i = 0; locations_ && i < dlocations.size(); ++i)
      std::swap(rows.dphi[static_cast<std::size_t>(t + 1) + i], dlocations[i]);  // (their storage comes back next call)
    rows.y = scaled_outputs(data, output);
    rows.psi.clear();
    if (rbd_ != Rbd::none) rows.psi = rbd_psi(data, output);
    stats = bayesid::Stats::shared(rows.phi, rows.y, rows.psi);
    return true;
  }

  bayesid::Prior prior(const Dataset& data) const override {
    bayesid::Prior p;
    if (coupled_) p.add_block(rbd_prior_, regressor_->dim(layout(data)), "rbd.");
    else if (rbd_ == Rbd::kernel) p.add_mean_prior(rbd_prior_, "rbd.");  // SPK, one π: π ~ N(0, K_π) integrated out
    p.add_block(kernel_, features_.dim());
    p.add_hyperparameters({bayesid::Hyper{.name = "tau",
                                          .lower = tau_ * 1e-3,
                                          .upper = tau_ * 1e3,
                                          .initial = tau_,
                                          .log = true,
                                          .magnitude = false,
                                          .doc = "width (length scale) of the Gaussian kernel the features approximate",
                                          .grid = {tau_ / 4, tau_, tau_ * 4}}});
    if (locations_) p.add_hyperparameters(locations_->hyperparameters());
    if (rbd_ != Rbd::none && !coupled_) {
      const VectorXd pi = least_squares(data);
      if (rbd_ == Rbd::ls) {
        p.set_fixed_mean(pi);
      } else {
        std::vector<bayesid::Hyper> hypers;
        for (Index i = 0; i < pi.size(); ++i)
          hypers.push_back(bayesid::Hyper{.name = fmt::format("pi{}", i + 1),
                                          .lower = -HUGE_VAL,
                                          .upper = HUGE_VAL,
                                          .initial = pi(i),
                                          .log = false,
                                          .magnitude = false,
                                          .doc = rbd_ == Rbd::kernel
                                                     ? "base inertial parameter, E[π | Y] at ml's optimum (its prior "
                                                       "rbd_prior integrated out; starts at least squares)"
                                                     : "base inertial parameter of the RBD mean (starts at least squares)",
                                          .grid = {pi(i)}});
        const Index first = p.add_hyperparameters(hypers);
        p.set_mean_from_hyperparameters(first, pi.size());
      }
    }
    return p;
  }
  // predict/simulate use the spec's τ and, for SP and SP2, no mean (predict sees neither η
  // nor the estimation record; validation uses regression_at and the prior's mean).
  VectorXd predict(const VectorXd& theta, const Dataset& data, Index output) const override {
    VectorXd y = regression(data, output).phi * theta;
    if (out_scale_.size() > 0) y *= out_scale_(output);  // the record's units
    return y;
  }
  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index output) const override {
    return predict(theta, data, output);
  }
  VectorXd output_scales(const Dataset& data) const override {
    check_output_scale(out_scale_, data, "rff");  // (a stream asks it of an empty shape)
    return out_scale_;
  }
  void report(const VectorXd&, const Dataset& data, nlohmann::json& out) const override {
    if (rbd_ == Rbd::ls) {
      const VectorXd pi = least_squares(data);
      out["pi_ls"] = std::vector<double>(pi.data(), pi.data() + pi.size());
    }
  }

  /// π̂_LS of SP2 (and SP's start): least squares of every output on its Ψ_k.
  VectorXd least_squares(const Dataset& data) const {
    return RbdRegressor::least_squares(rbd_psi(data, all_outputs), scaled_outputs(data, all_outputs));
  }

 private:
  /// η's τ is positive and finite (and η has the coordinates the model reads).
  void check_eta(const VectorXd& eta) const {
    const Index t = tau_index();
    if (eta.size() < t + 1 + (locations_ ? locations_->count() : 0)) throw std::logic_error("rff: η is too short");
    if (!(eta(t) > 0) || !std::isfinite(eta(t)))
      throw bayesid::NumericalError(fmt::format("rff: the width tau = {} is not positive and finite", eta(t)), "rff");
  }
  /// The prior's initial η without building the prior (SP's would solve least squares):
  /// the kernels' initial values, τ, the filters' starting coefficients (and SP's π, which
  /// Φ does not read, left 0).
  VectorXd initial_eta() const {
    std::vector<double> e;
    if (rbd_ == Rbd::kernel)
      for (const auto& h : rbd_prior_->hyperparameters()) e.push_back(h.initial);
    for (const auto& h : kernel_->hyperparameters()) e.push_back(h.initial);
    e.push_back(tau_);
    if (locations_)
      for (const auto& h : locations_->hyperparameters()) e.push_back(h.initial);
    return Eigen::Map<const VectorXd>(e.data(), static_cast<Index>(e.size()));
  }
  /// Φ at η's τ (and, with derivative-free locations, η's filter coefficients, which follow τ
  /// in η) and, when the pointers are non-null, ∂Φ/∂τ and ∂Φ/∂h of every location
  /// hyperparameter h.
  MatrixXd phi_at(const Dataset& data, const VectorXd& eta, MatrixXd* dtau, std::vector<MatrixXd>* dloc) const {
    MatrixXd phi;
    phi_into(data, eta, phi, dtau, dloc);
    return phi;
  }
  /// Φ(η) into `phi` (and ∂Φ/∂τ, ∂Φ/∂h into *dtau, *dloc), reusing their storage.
  void phi_into(const Dataset& data, const VectorXd& eta, MatrixXd& phi, MatrixXd* dtau,
                std::vector<MatrixXd>* dloc) const {
    const Index t = tau_index();
    const double tau = eta(t);
    // The angles (N × d) and their derivatives in buffers kept per thread, like Φ.
    thread_local MatrixXd a, da;
    const MatrixXd omega = frequencies(data.u.cols());
    a.resize(data.samples(), omega.rows());
    if (!locations_) {
      a.noalias() = data.u * omega.transpose();
      features_.angles_into(a, tau, phi, dtau);
      return;
    }
    const VectorXd h = eta.segment(t + 1, locations_->count());
    std::vector<MatrixXd> dc;
    const MatrixXd C = locations_->coefficients(h, dloc ? &dc : nullptr);
    a.noalias() = locations_->map(data.u, C) * omega.transpose();
    features_.angles_into(a, tau, phi, dtau);
    if (!phi.allFinite())
      throw bayesid::NumericalError("rff: the derivative-free features are not finite at these filter coefficients",
                                    "rff");
    if (dloc) {
      dloc->resize(dc.size());
      for (std::size_t i = 0; i < dc.size(); ++i) {
        da.resize(data.samples(), omega.rows());
        da.noalias() = locations_->map(data.u, dc[i]) * omega.transpose();
        features_.along_into(phi, da, tau, (*dloc)[i]);
      }
    }
  }
  /// ω_1..ω_d (rows) for `inputs` record inputs, each feature's column j (of input j, or of
  /// feature f of joint j with derivative-free locations) divided by scale_(j): the angles
  /// ωᵀ(x ⊘ s) of the scaled inputs at no extra cost per row (the location maps are linear).
  MatrixXd frequencies(Index inputs) const {
    const Index k = locations_ ? locations_->features() : 1;
    MatrixXd omega = features_.frequencies(k * inputs);
    if (scale_.size() == inputs)
      for (Index f = 0; f < k; ++f)
        omega.middleCols(f * inputs, inputs).array().rowwise() /= scale_.transpose().array();
    return omega;
  }
  Index tau_index() const {
    Index h = static_cast<Index>(kernel_->hyperparameters().size());
    if (rbd_ == Rbd::kernel) h += static_cast<Index>(rbd_prior_->hyperparameters().size());
    return h;
  }
  static MatrixXd joined(const MatrixXd& a, const MatrixXd& b) {
    MatrixXd out(a.rows(), a.cols() + b.cols());
    out << a, b;
    return out;
  }
  RbdRegressor::Layout layout(const Dataset& data) const { return regressor_->layout(data, who()); }
  /// Ψ_k of output `output`, or of every output for all_outputs.
  /// With output_scale, Ψ_k / s_k (π stays in the robot's units).
  std::vector<MatrixXd> rbd_psi(const Dataset& data, Index output) const {
    check_output_scale(out_scale_, data, "rff");
    auto psi = regressor_->psi(data, layout(data));
    if (out_scale_.size() > 0)
      for (std::size_t k = 0; k < psi.size(); ++k) psi[k] /= out_scale_(static_cast<Index>(k));
    if (output == all_outputs) return psi;
    return {std::move(psi[static_cast<std::size_t>(output)])};
  }
  /// The outputs the model is of: y_k / s_k (every column for all_outputs, else column `output`).
  MatrixXd scaled_outputs(const Dataset& data, Index output) const {
    check_output_scale(out_scale_, data, "rff");
    MatrixXd Y = output == all_outputs ? data.y : MatrixXd(data.y.col(output));
    if (out_scale_.size() > 0) {
      if (output == all_outputs) Y.array().rowwise() /= out_scale_.transpose().array();
      else Y /= out_scale_(output);
    }
    return Y;
  }
  std::string who() const {
    static const char* names[] = {"rff", "rff(rbd=mean)", "rff(rbd=ls)", "rff(rbd=kernel)"};
    return names[static_cast<int>(rbd_)];
  }
  void check(const Dataset& data) const {
    if (data.inputs() < 1)
      throw bayesid::DataError("rff needs at least one input column (the input locations x)", data.source);
    if (data.samples() < 1) throw bayesid::DataError("rff needs at least one sample; the record has none", data.source);
    if (regressor_) (void)layout(data);
    if (scale_.size() != 0 && scale_.size() != data.inputs())
      throw bayesid::DataError(fmt::format("rff(scale=[…]) divides {} inputs, but the record has {} ({}): give one "
                                           "scale per input column, in the record's order",
                                           scale_.size(), data.inputs(), fmt::join(data.input_names, ", ")),
                               data.source);
    check_output_scale(out_scale_, data, "rff");
    if (locations_)
      for (const std::string& name : data.input_names)
        if (is_derivative_name(name))
          throw bayesid::DataError(
              fmt::format("rff(locations={}) builds its features from joint positions alone; the record's input '{}' "
                          "looks like a numerical derivative (give the positions only, e.g. --input q1,q2,...)",
                          locations_->kind() == Locations::Kind::fva ? "fva" : "fsf", name),
              data.source);
  }
  /// dq<digits> or ddq<digits>: the arm datasets' velocity and acceleration columns.
  static bool is_derivative_name(const std::string& name) {
    const std::size_t skip = name.rfind("ddq", 0) == 0 ? 3 : name.rfind("dq", 0) == 0 ? 2 : 0;
    if (skip == 0 || name.size() == skip) return false;
    return name.find_first_not_of("0123456789", skip) == std::string::npos;
  }

  RandomFeatures features_;
  double tau_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
  Rbd rbd_;
  std::shared_ptr<const RbdRegressor> regressor_;
  std::shared_ptr<const bayesid::Kernel> rbd_prior_;
  std::optional<Locations> locations_;
  bool coupled_;  ///< SPK with one π per output channel (θ_k = [π; α_k]); else π (if any) is one for every output
  VectorXd scale_;  ///< per-input divisors of the features' inputs (empty: none); the RBD part reads the raw inputs
  VectorXd out_scale_;  ///< per-output divisors s_k (empty: none): the model is of y_k/s_k, Ψ_k/s_k
};

/// P (thesis eq. 6.6, 6.22–6.24): y_k = Ψ_kπ + e_k, π ~ N(0, K(η)) (diag: γ²I) — one π, the
/// robot's, for every output (stacks_outputs, plugin API 9: the statistics of the stacked
/// rows [Ψ_1; …; Ψ_m], one σ²), or with pi=per_output one π per output channel. bias=true adds
/// a constant per output (an F/T sensor's offset): θ = [π; b_1; …; b_m], output k's rows
/// [Ψ_k, e_kᵀ] (per output: [Ψ_k, 1]), with the same prior.
class RbdModel final : public bayesid::Model {
 public:
  RbdModel(std::shared_ptr<const RbdRegressor> regressor, std::shared_ptr<const bayesid::Kernel> kernel, bool shared_pi,
           bool bias, VectorXd out_scale = {})
      : regressor_(std::move(regressor)),
        kernel_(std::move(kernel)),
        shared_pi_(shared_pi),
        bias_(bias),
        out_scale_(std::move(out_scale)) {}

  bool stacks_outputs(const Dataset&) const override { return shared_pi_; }
  // The stacked statistics from one pass of the regressor (the default would build Ψ m times).
  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    auto psi = rows(data);
    if (output != all_outputs) {
      return bayesid::Stats::from_regression({std::move(psi[static_cast<std::size_t>(output)]), y_of(data, output), {}});
    }
    if (!shared_pi_) throw std::logic_error("rbd(pi=per_output) has no statistics of every output at once");
    bayesid::Stats s(psi.front().cols());
    double yy = 0.0;
    for (std::size_t k = 0; k < psi.size(); ++k) {
      const VectorXd y = y_of(data, static_cast<Index>(k));
      bayesid::dense::gram_lower(psi[k], s.R, 1.0, 1.0);  // R += Ψ_kᵀΨ_k
      s.r.noalias() += psi[k].transpose() * y;
      yy += y.squaredNorm();
    }
    bayesid::dense::symmetrize_lower(s.R);
    s.yy = yy;
    s.n = static_cast<double>(data.y.size());
    return s;
  }

  Index dim(const Dataset& data) const override {
    return regressor_->dim(layout(data)) + (bias_ ? (shared_pi_ ? data.outputs() : 1) : 0);
  }
  Index min_samples(const Dataset& data) const override {
    (void)layout(data);
    return 1;
  }
  Index history(const Dataset&) const override { return 0; }
  bayesid::Regression regression(const Dataset& data, Index output) const override {
    auto psi = rows(data);
    return {std::move(psi[static_cast<std::size_t>(output)]), y_of(data, output), {}};
  }
  bayesid::Prior prior(const Dataset& data) const override {
    bayesid::Prior p;
    p.add_block(kernel_, dim(data));
    return p;
  }
  VectorXd predict(const VectorXd& theta, const Dataset& data, Index output) const override {
    VectorXd y = regression(data, output).phi * theta;
    if (out_scale_.size() > 0) y *= out_scale_(output);  // the record's units
    return y;
  }
  VectorXd output_scales(const Dataset& data) const override {
    check_output_scale(out_scale_, data, "rbd");
    return out_scale_;
  }
  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index output) const override {
    return predict(theta, data, output);
  }

 private:
  RbdRegressor::Layout layout(const Dataset& data) const { return regressor_->layout(data, "rbd"); }
  /// Every output's rows: Ψ_k, and with bias its constant (column p + k, or p per output);
  /// with output_scale the whole row over s_k (θ = [π; b] stays in the record's units).
  std::vector<MatrixXd> rows(const Dataset& data) const {
    check_output_scale(out_scale_, data, "rbd");
    auto psi = regressor_->psi(data, layout(data));
    const Index extra = bias_ ? (shared_pi_ ? data.outputs() : 1) : 0;
    for (std::size_t k = 0; k < psi.size(); ++k) {
      MatrixXd& P = psi[k];
      if (bias_) {
        const Index p = P.cols();
        P.conservativeResize(Eigen::NoChange, p + extra);
        P.rightCols(extra).setZero();
        P.col(p + (shared_pi_ ? static_cast<Index>(k) : 0)).setOnes();
      }
      if (out_scale_.size() > 0) P /= out_scale_(static_cast<Index>(k));
    }
    return psi;
  }
  /// Output k as the model sees it: y_k / s_k.
  VectorXd y_of(const Dataset& data, Index k) const {
    VectorXd y = data.y.col(k);
    if (out_scale_.size() > 0) y /= out_scale_(k);
    return y;
  }
  std::shared_ptr<const RbdRegressor> regressor_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
  bool shared_pi_;
  bool bias_;
  VectorXd out_scale_;  ///< per-output divisors s_k (empty: none)
};

void add_output_scale(bayesid::Schema& schema) {
  using namespace bayesid;
  schema.add(param::list("output_scale", Type::real,
                         "one positive divisor s_k per output column: the model is of y_k/s_k (one σ² then weighs "
                         "outputs of different units alike, e.g. each output's RMS on the tuning samples), an RBD "
                         "part's rows Ψ_k/s_k (π stays in the robot's units); θ, σ² and the variances are those of "
                         "y_k/s_k, predictions and rls's errors in the record's units. Absent: the outputs as they are")
                 .in(Range::closed(1, 10000))
                 .opt());
}

/// output_scale= weighs outputs that share one σ²: with pi=per_output each channel has its own.
void refuse_output_scale_per_output(const bayesid::Config& c) {
  if (c.has("output_scale"))
    c.fail("output_scale", "output_scale= weighs outputs that share one σ² (pi=shared); with pi=per_output each output "
                           "channel has its own σ², and dividing its y_k changes nothing but that σ²'s units");
}

void add_robot_params(bayesid::Schema& schema) {
  using namespace bayesid;
  schema.add(param::string("robot", "a bundled robot (bayesid robot list) whose RBD regressor ψᵀ gives the mean/kernel")
                 .def_spec("'icub-right-arm'"));
  schema.add(param::string("urdf", "a URDF file instead of a bundled robot ('' : use robot)").def_spec("''"));
  schema.add(param::string("sensor", "the F/T sensor link for wrench outputs fx..mz; '' for the robot's default (iCub: "
                                     "r_upper_arm, as the arm dataset), 'none' for joint torques only")
                 .def_spec("''"));
}

std::shared_ptr<const RbdRegressor> make_regressor(const bayesid::Config& c) {
  try {
    return std::make_shared<const RbdRegressor>(c.string("robot"), c.string("urdf"), c.string("sensor"));
  } catch (const bayesid::DataError& e) {
    c.fail(c.string("urdf").empty() ? "sensor" : "urdf", e.what());
  }
}

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "rff",
                "random Fourier features of the Gaussian kernel: the NP model y_k = φ(x)ᵀα_k + e_k shared by every "
                "output (thesis eq. 6.17–6.18, 6.26–6.29) and, with rbd=, the semiparametric SP, SP2, SPK (6.30–6.42)");
  schema.describe(
      "φ(x) = d^{-1/2}[cos(ω_jᵀx/τ), sin(ω_jᵀx/τ)]_{j=1..d} ∈ R^{2d} with ω_j ~ N(0, I) drawn once from `seed` and x "
      "the inputs of the current row (a static map). φ(x)ᵀφ(x') approximates exp(−‖x − x'‖²/(2τ²)). Every output "
      "has α_k ~ N(0, ρ²I) with the prior `kernel` (diag: ρ² = lambda) and one noise variance, so `ml` tunes ρ², τ "
      "(and σ²) on the joint evidence from one factorisation, with the exact gradient through Φ(τ); NP-ML is "
      "'rff(d=200) | ml | eb'. `tau` is τ's starting value; ml searches it in [tau/1000, 1000·tau] from the grid "
      "{tau/4, tau, 4·tau}. One τ serves every input: give inputs of comparable scale, or scale=[s_1, …, s_n] (the "
      "features see x_j/s_j; e.g. the inputs' standard deviations on the first samples). One σ² serves every output: "
      "give outputs of comparable scale, or output_scale=[s_1, …, s_m] (the model of y_k/s_k; e.g. each output's RMS "
      "on the tuning samples). rbd=mean (SP): the RBD mean "
      "ψ(x)ᵀπ with the base parameters π as hyperparameters pi1..pip (start: least squares); rbd=ls (SP2): π by "
      "least squares first, the features on the residuals; rbd=kernel (SPK): the prior rbd_prior on π (diag: γ² "
      "= rbd.lambda) beside ρ²I on α, one π for every output (pi=shared): π ~ N(0, γ²I) is integrated out of the "
      "evidence, pi1..pip are E[π | Y] at ml's optimum, and rls updates π with every sample; pi=per_output: θ_k = "
      "[π; α_k] per output channel. The RBD models read inputs q1..qn, dq1..dqn, ddq1..ddqn and "
      "outputs tau1..taun or fx, fy, fz, mx, my, mz (the arm dataset's names). Derivative-free locations (§6.4, "
      "NP only): every input is a joint position q_j and x̃(s) = (C ⊗ I)[q(s); …; q(s − M)], k causal filters of "
      "the last M positions per joint, the first the position itself. locations=fva: the filters α1(z − 1)/(z − β1) "
      "and α2(z − 2 + z⁻¹)/(z − β2) (eq. 6.58–6.59), hyperparameters alpha1, beta1, alpha2, beta2; locations=fsf: "
      "free coefficients r2_0..rk_M (eq. 6.60). Both start at the low-passed differences (β0 = 0.5) scaled to q̇, "
      "q̈ in units of ts (FSF's features 4..k at zero), and ml tunes them with ρ², τ through the exact ∂Φ/∂h. Before the record's first "
      "sample q is held at its first value. NP-ML-FVA is 'rff(d=200, locations=fva, lags=10, ts=0.05) | ml | eb'.");
  schema.add(param::integer("d", "number of random frequencies (c = 2d features, +1 with bias)").def(100).in(
      Range::closed(1, 20000)));
  schema.add(param::integer("seed", "seed of the frequencies ω_1..ω_d ~ N(0, I)").def(1).in(Range::at_least(0)));
  schema.add(param::real("tau", "kernel width τ (length scale, units of the inputs): the starting value of the "
                                "hyperparameter 'tau'")
                 .def(1.0)
                 .in(Range::above(0.0)));
  schema.add(param::boolean("bias", "add a constant regressor (prior variance from the same kernel)").def(false));
  schema.add(param::list("scale", Type::real,
                         "one positive divisor per input column: the features see x_j/s_j (e.g. each input's "
                         "standard deviation on the training samples), so one τ can serve inputs of different "
                         "units; the RBD part (rbd=) reads the raw inputs. Absent: the inputs as they are")
                 .in(Range::closed(1, 10000))
                 .opt());
  add_output_scale(schema);
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of each α_k (diag: ρ²I)").def_spec("diag"));
  schema.add(param::enumeration("rbd", {"none", "mean", "ls", "kernel"},
                                "the RBD part: none (NP), mean (SP, π a hyperparameter), ls (SP2, π by least squares), "
                                "kernel (SPK, π in θ with the prior rbd_prior)")
                 .def_spec("none"));
  add_robot_params(schema);
  schema.add(param::component("rbd_prior", Kind::kernel, "rbd=kernel: prior covariance of π (diag: γ²I)").def_spec("diag"));
  schema.add(param::enumeration("pi", {"shared", "per_output"},
                                "rbd=kernel: shared (one π for every output, the thesis' SPK: π integrated out of the "
                                "joint evidence) or per_output (θ_k = [π; α_k] per output channel)")
                 .opt());
  schema.add(param::enumeration("locations", {"x", "fva", "fsf"},
                                "input locations: x (the record's inputs as they are), or derivative-free features of "
                                "the joint positions (thesis §6.4): fva (velocity/acceleration-like filters, η = α1, "
                                "β1, α2, β2) or fsf (structure-free filters, (k − 1)(M + 1) coefficients)")
                 .def_spec("x"));
  schema.add(param::integer("lags", "locations=fva|fsf: M, the past positions each feature filters (default 10)")
                 .in(Range::closed(1, 200))
                 .opt());
  schema.add(param::integer("features", "locations=fsf: k, features per joint, the first the position (default 3)")
                 .in(Range::closed(2, 10))
                 .opt());
  schema.add(param::real("ts", "locations=fva|fsf: sampling time of the record; the filters start as q̇, q̈ in its units "
                               "(default 1)")
                 .in(Range::above(0.0))
                 .opt());
  schema.provide("model");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    const double tau = c.real("tau");
    if (!std::isfinite(tau) || !(tau > 0)) c.fail("tau", fmt::format("tau={} must be positive and finite", tau));
    const std::string mode = c.string("rbd");
    const Rbd rbd = mode == "mean" ? Rbd::mean : mode == "ls" ? Rbd::ls : mode == "kernel" ? Rbd::kernel : Rbd::none;
    const std::string where = c.string("locations");
    std::optional<Locations> locations;
    if (where == "x") {
      for (const char* name : {"lags", "features", "ts"})
        if (c.has(name)) c.fail(name, fmt::format("{}= applies to locations=fva or locations=fsf", name));
    } else {
      if (rbd != Rbd::none)
        c.fail("locations", "derivative-free locations are for the nonparametric model (rbd=none): the RBD part needs "
                            "the physical q, q̇, q̈ (thesis §6.4, footnote 2)");
      if (where == "fva" && c.has("features"))
        c.fail("features", "locations=fva has k = 3 features by definition (q, q̇-like, q̈-like); features= is for fsf");
      const double ts = c.has("ts") ? c.real("ts") : 1.0;
      if (!std::isfinite(ts)) c.fail("ts", "ts must be finite");
      locations.emplace(where == "fva" ? Locations::Kind::fva : Locations::Kind::fsf,
                        c.has("lags") ? static_cast<Index>(c.integer("lags")) : 10,
                        c.has("features") ? static_cast<Index>(c.integer("features")) : 3, ts);
    }
    if (c.has("pi") && rbd != Rbd::kernel) c.fail("pi", "pi= applies to rbd=kernel (SP and SP2 have one π for every output)");
    const bool shared_pi = !c.has("pi") || c.string("pi") == "shared";
    VectorXd scale = positive_list(c, "scale");
    if (rbd == Rbd::kernel && !shared_pi) refuse_output_scale_per_output(c);
    std::shared_ptr<const RbdRegressor> regressor;
    if (rbd != Rbd::none) regressor = make_regressor(c);
    return std::make_unique<RffModel>(
        RandomFeatures(static_cast<Index>(c.integer("d")), static_cast<std::uint64_t>(c.integer("seed")),
                       c.boolean("bias")),
        tau, c.make<Kernel>("kernel"), rbd, std::move(regressor), c.make<Kernel>("rbd_prior"), std::move(locations),
        shared_pi, std::move(scale), positive_list(c, "output_scale"));
  });

  Schema p(Kind::model, "rbd",
           "the parametric rigid-body-dynamics model P: y_k = ψ_k(x)ᵀπ + e_k in base parameters, π ~ N(0, K), one π "
           "for every output (thesis eq. 6.6, 6.22–6.24)");
  p.describe(
      "The RBD regressor ψᵀ (joint torques tau1..taun, or the F/T sensor wrench fx, fy, fz, mx, my, mz) of a bundled "
      "robot or URDF from the inputs q1..qn, dq1..dqn, ddq1..ddqn; π are the base parameters of that regressor. "
      "One π serves every output (pi=shared, the default): the rows Ψ_k(x)ᵀ of the m outputs are stacked into one "
      "regression with one σ², so every output's channel reports the same θ = π̂ and the joint evidence; "
      "pi=per_output fits each output channel on its own. One σ² serves the stacked rows, so give outputs of "
      "comparable scale (forces and moments in N and N·m are not: the forces then decide π), or output_scale=[s_1, …, "
      "s_m]: the rows of output k over s_k (π stays the robot's, σ² is that of y_k/s_k). bias=true adds a "
      "constant per output (an F/T sensor's offset) to θ. P is 'rbd | ml | eb' (γ² and σ² by ML, π̂ the posterior "
      "mean), 'rbd | ls', or online 'rbd | ml(samples=1000) | rls' (the m rows of a sample update one factor).");
  add_robot_params(p);
  p.add(param::component("kernel", Kind::kernel, "prior covariance of π (diag: γ²I)").def_spec("diag"));
  p.add(param::enumeration("pi", {"shared", "per_output"},
                           "shared: one π for every output, the robot's (the stacked regression, eq. 6.22–6.24); "
                           "per_output: one π per output channel, each with its own γ², σ²")
            .def_spec("shared"));
  p.add(param::boolean("bias", "a constant per output beside ψᵀπ (an F/T sensor's offset), with the prior of π").def(
      false));
  add_output_scale(p);
  p.provide("model");
  registry.add<Model>(p, [](const Config& c) -> std::unique_ptr<Model> {
    if (c.string("pi") != "shared") refuse_output_scale_per_output(c);
    return std::make_unique<RbdModel>(make_regressor(c), c.make<Kernel>("kernel"), c.string("pi") == "shared",
                                      c.boolean("bias"), positive_list(c, "output_scale"));
  });
}

}  // namespace

BAYESID_PLUGIN("rff", "0.1.0", register_components)
