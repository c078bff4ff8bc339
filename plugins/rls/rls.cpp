// Square-root recursive least squares (thesis §6.3.3, eq. 6.52–6.55), the online learner of
// the inverse-dynamics models: at the hyperparameters set before it (ml or fixed), θ̂_t is the
// posterior mean of θ given samples 1..t, updated one sample at a time in O(c²),
//     θ̂_t = θ̂_{t−1} + L_t (y_t − φ_tᵀθ̂_{t−1}),                            (6.52)
//     L_t = P_{t−1}φ_t / (γ + φ_tᵀP_{t−1}φ_t),                             (6.53)
//     P_t = (P_{t−1} − P_{t−1}φ_tφ_tᵀP_{t−1} / (γ + φ_tᵀP_{t−1}φ_t)) / γ,    (6.54)
// from θ̂_0 = 0 and P_0 = K(η)/σ² (6.55 with the prior, not I: then θ̂_N is exactly the
// batch posterior mean (R + σ²K⁻¹)⁻¹r of `eb` and σ²P_N its covariance when γ = 1). With a
// forgetting factor γ < 1 every past sample's weight, and the prior's, decays by γ per
// sample: P_N⁻¹ = γ^N P_0⁻¹ + Σ_t γ^{N−t} φ_tφ_tᵀ.
//
// The square-root (array) form (Björck 1996, Cholesky updating; Kailath, Sayed & Hassibi
// 2000, array algorithms): the state is the lower-triangular factor P = LLᵀ, never P. With v = Lᵀφ the
// (c+1)×(c+1) pre-array
//     [ √γ  vᵀ ]            [ √β   0  ]
//     [ 0   L  ]  · Q  =    [ k̄    L̃  ],   β = γ + vᵀv,  k̄ = Pφ/√β,  L̃L̃ᵀ = P − Pφφᵀ P/β,
// is brought to lower-triangular form by c Givens rotations of column 0 against columns
// c, c−1, …, 1 (in that order column 0 only ever holds rows j..c when it meets column j, so L
// stays triangular with positive diagonal: no fill, no square roots of differences). Then
// L_t = k̄/√β, L ← L̃/√γ. Cost per sample: v = Lᵀφ (c²), the rotations (3c²), the m
// predictions and updates (2cm): O(c²), and ONE factor serves every output of a model that
// shares its regressors (φᵀ ⊗ I, eq. 6.28): θ̂ is c × m, the gain is common. P is never
// downdated by subtraction, so it stays positive definite in floating point (the reason
// the thesis uses this form). Eigen's LLT::rankUpdate(x, −1/β) would be the same update as
// a Cholesky downdate, which can lose definiteness; the array form is written out here.
//
// The prediction errors e_t = y_t − φ_tᵀθ̂_{t−1} (one step ahead, before the update) are
// reported per sample, and with horizon=T the horizon index ε_t of (6.61), the relative
// squared error of θ̂_t's predictions ŷ_{t+s|t} = θ̂_tᵀφ_{t+s}, s = 1..T (HorizonIndex in
// sqrt_rls.hpp: a ring of the last T estimates, O(cTm) per sample).
//
// A model that stacks its outputs (P, `rbd`: one π for the m outputs, plugin API 9) has m rows
// per sample for its one θ: the m one-step errors come first, then m rank-one updates of the
// factor, the first with the forgetting factor (P_t⁻¹ = γP_{t−1}⁻¹ + Σ_k φ_kφ_kᵀ), and ε_t's
// predictions use each output's own rows (O(m c²) per sample).
//
// Regressor rows at η. A model whose regressors depend on hyperparameters (the random
// features' τ, the FVA/FSF filters) gives its rows at η through Model::regression_at
// (plugin API 7) on the block with `history` samples of past; other models through
// stream_rows(). A prior mean Ψ_kβ (SP: β = π from η, SP2: π̂ by least squares; eq. 6.30–6.37)
// is subtracted sample by sample: rls updates θ of y_k − Ψ_kβ = φᵀθ_k + e_k, and ε_t's
// denominator keeps the measured y. SP2's π̂ is least squares on data: an online learner
// may only use the first `mean_samples` samples (§6.5: the 1000 it is initialised on).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>

#include "sqrt_rls.hpp"

namespace {

using bayesid::Dataset;
using bayesid::rls::SqrtRls;
using bayesid::Model;
using bayesid::Workspace;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

struct Options {
  double forget = 1.0;
  bool errors = true;
  Index horizon = 0;
  Index block = 64;
  Index mean_samples = 0;  ///< a fixed mean (SP2) from the first K samples (0: not given)
};

class RlsStream final : public bayesid::StageStream {
 public:
  RlsStream(const Options& o, Workspace& ws) : o_(o) {
    if (!ws.eta || !ws.sigma2)
      throw std::logic_error("rls: no hyperparameters in the workspace (the pipeline builder checks this)");
    const Model& model = ws.model();
    const Dataset& data = ws.data();
    shared_ = ws.output() == Model::all_outputs;
    stacked_ = shared_ && model.stacks_outputs(data);
    moving_ = model.regressors_depend_on_hyperparameters();
    eta_ = *ws.eta;
    mean_beta(ws);
    if (stacked_ && (mean_ || random_)) throw std::logic_error("rls: a model that stacks its outputs has no prior mean (API 9)");
    outputs_ = shared_ ? data.outputs() : 1;
    // A model of y_k/s_k (Model::output_scales, API 12): the record's outputs read here are
    // divided the same way, and the errors go back to the record's units.
    // (Empty when the model has none: no allocation here, and none of the work below.)
    if (const VectorXd s = model.output_scales(data); s.size() > 0) {
      if (s.size() != data.outputs() || !(s.array() > 0).all())
        throw std::logic_error("rls: the model's output scales do not match the record's outputs");
      out_scale_ = shared_ ? s : VectorXd::Constant(1, s(ws.output()));
    }
    history_ = model.history(data);
    model_min_ = model.min_samples(data);
    sigma2_ = *ws.sigma2;
    const bayesid::Prior& prior = ws.prior();
    MatrixXd K;
    prior.matrix(eta_, K);
    Eigen::LLT<MatrixXd> llt(K / sigma2_);
    if (llt.info() != Eigen::Success)
      throw bayesid::NumericalError("the prior covariance K(η) is not positive definite at these hyperparameters: "
                                    "square-root RLS starts from its Cholesky factor",
                                    "rls");
    // One θ column for a model that stacks its outputs (its m rows per sample update it); with
    // a Gaussian mean (SPK) the m outputs and the m·p columns of the mean regressors.
    const Index p = beta_.size();
    rls_.emplace(MatrixXd(llt.matrixL()), stacked_ ? 1 : random_ ? outputs_ * (1 + p) : outputs_, o_.forget);
    if (random_) {
      MatrixXd Kb;
      prior.mean_prior_matrix(eta_, Kb);
      const Eigen::LLT<MatrixXd> kllt(Kb);
      if (kllt.info() != Eigen::Success)
        throw bayesid::NumericalError("the prior covariance of the mean's coefficients is not positive definite", "rls");
      info_ = sigma2_ * kllt.solve(MatrixXd::Identity(p, p));  // S_0 = σ²K_β⁻¹, s_0 = 0
      info_rhs_ = VectorXd::Zero(p);
      pi_ = VectorXd::Zero(p);
      alpha_ = MatrixXd::Zero(rls_->factor().rows(), outputs_);
    }
    columns_ = data.inputs();
    sse_ = VectorXd::Zero(outputs_);
    // Stacked: ŷ_k = φ_kᵀθ̂ through the horizon index's rows [φ_1; …; φ_m] and estimates
    // blockdiag(θ̂, …, θ̂) (m c × m).
    if (o_.horizon > 0)
      horizon_.emplace(rls_->factor().rows() * (stacked_ ? outputs_ : 1) + (random_ ? outputs_ * p : 0), outputs_,
                       o_.horizon);
  }

  std::vector<nlohmann::json> push(Workspace& ws, const Dataset& rows) override {
    const auto start = std::chrono::steady_clock::now();
    const Index b = rows.samples();
    if (b == 0) return {};
    if (rows.inputs() != columns_ || (shared_ && rows.outputs() != outputs_))
      throw bayesid::DataError(fmt::format("rls: rows with {} inputs and {} outputs; the stream has {} and {}",
                                           rows.inputs(), rows.outputs(), columns_, shared_ ? outputs_ : 1),
                               rows.source);
    // A NaN or Inf would spread through θ̂ and L for ever: refuse the row, naming it.
    if (!rows.u.allFinite() || !rows.y.allFinite())
      for (Index t = 0; t < b; ++t)
        if (!rows.u.row(t).allFinite() || !rows.y.row(t).allFinite())
          throw bayesid::DataError(
              fmt::format("rls: sample {} of the stream is not finite (NaN or Inf)", origin_ + buffer_.samples() + t + 1),
              rows.source);
    if (mean_waiting_) {
      if (mean_head_.samples() == 0) mean_head_ = rows;
      else append(mean_head_, rows);
      if (mean_head_.samples() < o_.mean_samples) {
        seconds_ += bayesid::seconds_since(start);
        return {};
      }
      ws.model().prior(mean_head_.slice(0, o_.mean_samples)).mean(eta_, beta_, nullptr);
      if (!beta_.allFinite()) throw bayesid::NumericalError("the prior mean's coefficients are not finite", "rls");
      mean_ = true;
      mean_waiting_ = false;
      seconds_ += bayesid::seconds_since(start);
      const Dataset held = std::move(mean_head_);
      return push(ws, held);
    }
    // work = buffer (the last `history` samples) followed by the new rows.
    const Index hb = buffer_.samples();
    Dataset work = hb == 0 ? rows : buffer_;
    if (hb > 0) append(work, rows);
    const Index out_col = shared_ || rows.outputs() == 1 ? 0 : ws.output();
    const Index total = hb + b;
    // A model whose regression() needs more rows than a short stream has so far (FIR:
    // n + 1) waits until the buffer holds them; the pending samples are processed then.
    if (!moving_ && total < model_min_) {
      buffer_ = std::move(work);
      seconds_ += bayesid::seconds_since(start);
      return {};
    }
    VectorXd e = VectorXd::Zero(outputs_), eps(outputs_);
    const Index before = samples_;
    const std::size_t epsilon_before = epsilon_.size();
    for (Index s = processed_ - origin_; s < total; s += o_.block) {
      const Index n = std::min(o_.block, total - s);
      // c × n' and m × n' (twice: without the mean, as measured): the samples that have a
      // regressor, one column each
      MatrixXd phit, Yt, Pt;
      if (stacked_) {
        update_stacked(ws, work, s, s + n, eps, e);
        continue;
      }
      if (random_) {
        update_random(ws, work, s, s + n, out_col, eps, e);
        continue;
      }
      rows_at(ws, work, origin_, s, s + n, out_col, phit, Yt, Pt);
      for (Index i = 0; i < phit.cols(); ++i) {
        if (horizon_ && horizon_->observe(phit.col(i), Yt.col(i), Pt.col(i), eps))
          epsilon_.push_back(std::vector<double>(eps.data(), eps.data() + eps.size()));
        rls_->update(phit.col(i), Yt.col(i), e);
        if (horizon_) horizon_->store(rls_->theta());
        sse_ += e.cwiseAbs2();
        if (o_.errors) errors_.push_back(std::vector<double>(e.data(), e.data() + e.size()));
        ++samples_;
      }
    }
    processed_ = origin_ + total;
    // Keep the last `history` samples (all of them for a model that needs the whole record),
    // and enough for the model's regression() to accept the buffer and one new sample.
    const Index keep = history_ < 0 ? total : std::min(std::max(history_, model_min_ - 1), total);
    origin_ += total - keep;
    buffer_ = work.slice(total - keep, keep);
    const double seconds = bayesid::seconds_since(start);
    seconds_ += seconds;
    // One update per push: samples updated so far, the latest one-step prediction errors
    // (user units) and ε_t, and the times (a stream's live view; the series are in the result).
    nlohmann::json update = {{"samples", samples_}, {"rows", b}, {"seconds", seconds}, {"cumulative_seconds", seconds_}};
    if (samples_ > before) {
      const VectorXd user = (out_scale_.size() > 0 ? VectorXd(e.cwiseProduct(out_scale_)) : e) * ws.scaling.output;
      update["errors"] = std::vector<double>(user.data(), user.data() + user.size());
    }
    if (!epsilon_.empty() && epsilon_.size() > epsilon_before) update["epsilon"] = epsilon_.back();
    return {std::move(update)};
  }

  std::vector<nlohmann::json> finish(Workspace& ws) override {
    if (mean_waiting_)
      throw bayesid::DataError(fmt::format("rls(mean_samples={}): the record has {} samples", o_.mean_samples,
                                           mean_head_.samples()),
                               ws.data().source);
    if (samples_ == 0)
      throw bayesid::DataError(fmt::format("rls: the stream ended after {} sample{}, before its first update (the "
                                           "model needs {})",
                                           buffer_.samples(), buffer_.samples() == 1 ? "" : "s", model_min_),
                               ws.data().source);
    const MatrixXd& L = rls_->factor();
    ws.theta = (random_ ? alpha_ : rls_->theta()).reshaped();  // θ_1..θ_m stacked
    MatrixXd P = L.triangularView<Eigen::Lower>() * L.transpose();
    if (random_) {
      // α̂_k = u_k − X_kπ̂ with π | samples ~ N(π̂, σ²S⁻¹): π integrated out, each output has its
      // own Cov(α_k) = σ²(P + X_kS⁻¹X_kᵀ) — the m blocks stacked (m·c × c) for m > 1 (API 11).
      const Index m = outputs_, p = pi_.size(), c = P.rows();
      const MatrixXd Sinv = info_.llt().solve(MatrixXd::Identity(p, p));
      const MatrixXd& theta = rls_->theta();
      MatrixXd cov(c * m, c);
      for (Index k = 0; k < m; ++k) {
        const auto X = theta.middleCols(m + k * p, p);
        auto block = cov.middleRows(k * c, c);
        block = P;
        block.noalias() += X * Sinv * X.transpose();
        block = (0.5 * sigma2_ * (block + block.transpose())).eval();
      }
      ws.covariance = std::move(cov);
    } else {
      ws.covariance = sigma2_ * P;
    }
    ws.uncertainty.reset();
    const VectorXd unit = (out_scale_.size() > 0 ? out_scale_ : VectorXd::Ones(outputs_)) * ws.scaling.output;  // errors in the user's units
    const VectorXd rms = (sse_ / static_cast<double>(samples_)).cwiseSqrt().cwiseProduct(unit);
    // The summary goes with the estimate (every output's channel); the per-sample series
    // go once into diagnostics.rls, one column per output in order — a shared run copies
    // the stages' result fields into each of its m output channels, and m copies of an
    // N × m series would be m² columns of JSON.
    nlohmann::json summary = {{"samples", samples_},
                              {"forget", o_.forget},
                              {"outputs", names(ws)},
                              {"rms_error", std::vector<double>(rms.data(), rms.data() + rms.size())}};
    nlohmann::json diag = {{"factor", "lower-triangular P = LLᵀ, Givens array form"},
                           {"dim", L.rows()},
                           {"outputs", outputs_},
                           {"regressors_at_eta", moving_}};
    if (o_.errors) {
      if (!unit.isOnes())
        for (auto& row : errors_)
          for (std::size_t k = 0; k < row.size(); ++k) row[k] *= unit(static_cast<Index>(k));
      diag["errors"] = errors_;
    }
    if (o_.horizon > 0) {
      VectorXd mean = VectorXd::Zero(outputs_);
      for (const auto& row : epsilon_) mean += Eigen::Map<const VectorXd>(row.data(), outputs_);
      if (!epsilon_.empty()) mean /= static_cast<double>(epsilon_.size());
      summary["horizon"] = o_.horizon;
      summary["epsilon_count"] = epsilon_.size();
      // A mean over no horizon is no score (not 0): absent, and said.
      if (!epsilon_.empty())
        summary["epsilon_mean"] = std::vector<double>(mean.data(), mean.data() + mean.size());
      else
        ws.warn(fmt::format("rls(horizon={}): the stream ended before a whole horizon after a prediction ({} samples): "
                            "no ε_t",
                            o_.horizon, samples_));
      diag["epsilon"] = epsilon_;
    }
    if (random_) {
      // π̂_N = E[π | samples 1..N] goes back into η (the mean's coefficients, as ml leaves them at
      // its optimum), with its posterior standard deviations √diag(σ²S⁻¹).
      ws.eta->segment(ws.prior().mean_offset(), pi_.size()) = pi_;
      const VectorXd sd = (sigma2_ * info_.llt().solve(MatrixXd::Identity(pi_.size(), pi_.size()))).diagonal().cwiseSqrt();
      summary["pi"] = std::vector<double>(pi_.data(), pi_.data() + pi_.size());
      summary["pi_std"] = std::vector<double>(sd.data(), sd.data() + sd.size());
    }
    ws.result["rls"] = std::move(summary);
    ws.diagnostics["rls"] = std::move(diag);
    ws.add_time("rls", seconds_);
    return {};
  }

 private:
  static void append(Dataset& to, const Dataset& rows) {
    const Index old = to.samples();
    to.u.conservativeResize(old + rows.samples(), Eigen::NoChange);
    to.y.conservativeResize(old + rows.samples(), Eigen::NoChange);
    to.u.bottomRows(rows.samples()) = rows.u;
    to.y.bottomRows(rows.samples()) = rows.y;
  }

  // Samples [first, end) of `work` for a model that stacks its outputs (API 9): sample t has
  // the rows φ_k(t)ᵀ of every output k for the one θ; the one-step errors y_k − φ_kᵀθ̂_{t−1}
  // come before its m updates, of which the first forgets (SqrtRls::update).
  void update_stacked(Workspace& ws, const Dataset& work, Index first, Index end, VectorXd& eps, VectorXd& e) {
    const Model& model = ws.model();
    const Index m = outputs_, c = rls_->factor().rows();
    std::vector<MatrixXd> phi(static_cast<std::size_t>(m));
    Index rows = -1;
    for (Index k = 0; k < m; ++k) {
      const bayesid::Regression reg = regression_rows(model, work, origin_, first, end, k);
      if (rows >= 0 && reg.phi.rows() != rows)
        throw std::logic_error("rls: the outputs of a model that stacks them gave other row counts");
      rows = reg.phi.rows();
      phi[static_cast<std::size_t>(k)] = reg.phi.transpose();
    }
    const MatrixXd Yt = outputs_t(work, end - rows, rows);
    VectorXd stacked(m * c), scratch(1);
    MatrixXd blocks = MatrixXd::Zero(m * c, m);
    for (Index i = 0; i < rows; ++i) {
      const VectorXd theta = rls_->theta().col(0);
      for (Index k = 0; k < m; ++k) {
        const auto row = phi[static_cast<std::size_t>(k)].col(i);
        e(k) = Yt(k, i) - row.dot(theta);
        stacked.segment(k * c, c) = row;
      }
      if (horizon_ && horizon_->observe(stacked, Yt.col(i), eps))
        epsilon_.push_back(std::vector<double>(eps.data(), eps.data() + eps.size()));
      for (Index k = 0; k < m; ++k)
        rls_->update(phi[static_cast<std::size_t>(k)].col(i), Yt.col(i).segment(k, 1), scratch,
                     k == 0 ? rls_->forget() : 1.0);
      if (horizon_) {
        for (Index k = 0; k < m; ++k) blocks.block(k * c, k, c, 1) = rls_->theta();
        horizon_->store(blocks);
      }
      sse_ += e.cwiseAbs2();
      if (o_.errors) errors_.push_back(std::vector<double>(e.data(), e.data() + e.size()));
      ++samples_;
    }
  }

  // Samples [first, end) of `work` for a mean with a Gaussian prior (SPK, one π: y_k = Ψ_kπ + Φα_k + e_k,
  // π ~ N(0, K_π), α_k ~ N(0, K)). The information form of the joint posterior of [π; α_1; …; α_m]
  // has blocks that share the factor of the α's: with B_t = γB_{t−1} + φφᵀ (P = B⁻¹ = LLᵀ, the one
  // factor), u_k = B⁻¹b_k and X_k = B⁻¹Q_kᵀ are the rls estimates of y_k and of the p columns of
  // Ψ_k on φ (the extra columns of the one factor), and the Schur complement onto π follows
  //     S_t = γS_{t−1} + κ Σ_k δ_kδ_kᵀ,   s_t = γs_{t−1} + κ Σ_k δ_k ε_k,   κ = γ/(γ + φᵀP_{t−1}φ),
  // with ε_k = y_k − φᵀu_k and δ_k = ψ_k − X_kᵀφ those columns' one-step errors; then
  // π̂_t = S_t⁻¹s_t and α̂_k = u_k − X_kπ̂_t (docs/algorithms.md, "SPK online"). O(c² + c·m·p + p³) a sample.
  void update_random(Workspace& ws, const Dataset& work, Index first, Index end, Index out_col, VectorXd& eps,
                     VectorXd& e) {
    const Model& model = ws.model();
    const Index m = outputs_, p = pi_.size(), c = rls_->factor().rows();
    MatrixXd phit, Yt;
    std::vector<MatrixXd> psit(static_cast<std::size_t>(m));
    Index rows = -1;
    for (Index k = 0; k < m; ++k) {
      const bayesid::Regression reg = regression_rows(model, work, origin_, first, end, shared_ ? k : out_col);
      if (reg.psi.cols() != p || (rows >= 0 && reg.phi.rows() != rows))
        throw std::logic_error("rls: the model's mean regressors do not match its prior mean or its rows");
      if (k == 0) {
        rows = reg.phi.rows();
        phit = reg.phi.transpose();
        Yt = shared_ ? outputs_t(work, end - rows, rows) : MatrixXd(reg.y.transpose());
      }
      psit[static_cast<std::size_t>(k)] = reg.psi.transpose();
    }
    VectorXd z(m * (1 + p)), err(m * (1 + p)), zrow(c + m * p);
    MatrixXd blocks = MatrixXd::Zero(c + m * p, m);
    const double gamma = rls_->forget();
    for (Index i = 0; i < rows; ++i) {
      const auto phi = phit.col(i);
      for (Index k = 0; k < m; ++k)
        e(k) = Yt(k, i) - psit[static_cast<std::size_t>(k)].col(i).dot(pi_) - phi.dot(alpha_.col(k));
      if (horizon_) {
        zrow.head(c) = phi;
        for (Index k = 0; k < m; ++k) zrow.segment(c + k * p, p) = psit[static_cast<std::size_t>(k)].col(i);
        if (horizon_->observe(zrow, Yt.col(i), eps)) epsilon_.push_back(std::vector<double>(eps.data(), eps.data() + eps.size()));
      }
      z.head(m) = Yt.col(i);
      for (Index k = 0; k < m; ++k) z.segment(m + k * p, p) = psit[static_cast<std::size_t>(k)].col(i);
      rls_->update(phi, z, err);
      const double kappa = gamma / rls_->last_beta();
      info_ *= gamma;
      info_rhs_ *= gamma;
      for (Index k = 0; k < m; ++k) {
        const auto d = err.segment(m + k * p, p);
        info_.noalias() += kappa * d * d.transpose();
        info_rhs_ += (kappa * err(k)) * d;
      }
      const Eigen::LLT<MatrixXd> llt(info_);
      if (llt.info() != Eigen::Success)
        throw bayesid::NumericalError("rls: the information matrix of π lost definiteness", "rls");
      pi_ = llt.solve(info_rhs_);
      const MatrixXd& theta = rls_->theta();
      for (Index k = 0; k < m; ++k) alpha_.col(k).noalias() = theta.col(k) - theta.middleCols(m + k * p, p) * pi_;
      if (horizon_) {
        blocks.topRows(c) = alpha_;
        for (Index k = 0; k < m; ++k) blocks.block(c + k * p, k, p, 1) = pi_;
        horizon_->store(blocks);
      }
      sse_ += e.cwiseAbs2();
      if (o_.errors) errors_.push_back(std::vector<double>(e.data(), e.data() + e.size()));
      ++samples_;
    }
  }

  // The output names the columns of the series follow.
  std::vector<std::string> names(const Workspace& ws) const {
    const auto& all = ws.data().output_names;
    if (shared_) return all;
    const auto k = static_cast<std::size_t>(ws.output());
    return {k < all.size() ? all[k] : std::string("y")};
  }

  // β of the prior mean Ψ_kβ (none: mean_ stays false). β(η) from the tuned η when the mean
  // moves with η (SP); a mean fixed by the data (SP2's π̂_LS, a zero Jacobian) from the prior
  // of the first mean_samples samples only.
  void mean_beta(Workspace& ws) {
    const bayesid::Prior& prior = ws.prior();
    if (prior.mean_dim() == 0) {
      if (o_.mean_samples > 0)
        throw bayesid::UsageError(fmt::format("rls(mean_samples={}): the model's prior has no mean to estimate", o_.mean_samples));
      return;
    }
    MatrixXd jacobian;
    prior.mean(eta_, beta_, &jacobian);
    if (prior.has_mean_prior()) {
      // SPK with one π: π ~ N(0, K_π) is estimated online with α (update_random).
      if (o_.mean_samples > 0)
        throw bayesid::UsageError(fmt::format("rls(mean_samples={}): the model's mean has a Gaussian prior and is "
                                              "learnt online (SPK: rff(rbd=kernel)), not from samples",
                                              o_.mean_samples));
      if (prior.mean_offset() < 0)
        throw std::logic_error("rls: a mean with a prior must come from the hyperparameters (set_mean_from_hyperparameters)");
      random_ = true;
      return;
    }
    const bool fixed = jacobian.isZero(0.0);
    if (fixed) {
      if (o_.mean_samples <= 0)
        throw bayesid::UsageError(
            "rls: the model's prior mean is fixed by least squares on the record (SP2: rff(rbd=ls)), and an online "
            "learner may not use samples it has not seen: give rls(mean_samples=K), the first K samples the mean "
            "may come from (§6.5: the 1000 the hyperparameters are tuned on)");
      const Dataset& data = ws.data();
      if (o_.mean_samples > data.samples()) {
        // A stream whose workspace has fewer samples (`MODEL | fixed(...) | rls` starts at
        // the first row): the first K rows are held back until they are in (push), the
        // mean taken from them, then they are processed as usual.
        mean_waiting_ = true;
        return;
      }
      ws.model().prior(data.slice(0, o_.mean_samples)).mean(eta_, beta_, nullptr);
    } else if (o_.mean_samples > 0) {
      throw bayesid::UsageError(fmt::format("rls(mean_samples={}): the model's prior mean comes from the "
                                            "hyperparameters (SP: rff(rbd=mean)), not from samples",
                                            o_.mean_samples));
    }
    if (!beta_.allFinite())
      throw bayesid::NumericalError("the prior mean's coefficients are not finite", "rls");
    mean_ = true;
  }

  // Every output of rows [from, from + rows) of `work`, one column per sample, as the model
  // sees them (y_k/s_k): a shared or stacked model's outputs beside its rows.
  MatrixXd outputs_t(const Dataset& work, Index from, Index rows) const {
    MatrixXd Yt = work.y.middleRows(from, rows).transpose();
    if (out_scale_.size() > 0) Yt.array().colwise() /= out_scale_.array();
    return Yt;
  }

  // The regression rows of samples [first, end) of `work` for output column `col`: at η from
  // the block with `history` samples of past before it, or the stream's rows.
  bayesid::Regression regression_rows(const Model& model, const Dataset& work, Index origin, Index first, Index end,
                                      Index col) const {
    if (!moving_) return bayesid::stream_rows(model, work, origin, col, origin + first, origin + end);
    const Index from = history_ < 0 ? 0 : std::max<Index>(0, first - history_), n = end - first;
    bayesid::Regression reg = model.regression_at(work.slice(from, end - from), col, eta_);
    if (reg.phi.rows() != end - from)
      throw std::logic_error("rls: a model whose rows depend on η gave another row count than its block");
    reg.phi = reg.phi.bottomRows(n).eval();
    reg.y = reg.y.tail(n).eval();
    if (reg.psi.cols() > 0) reg.psi = reg.psi.bottomRows(n).eval();
    return reg;
  }

  // The regressors and outputs of samples [first, end) of `work` (buffer row j is sample
  // origin + j of the stream), one column per sample: Φᵀ (c × n), Yt = (Y − Ψβ)ᵀ (m × n),
  // the outputs rls updates with, and Pt = Yᵀ as measured (ε_t's denominators).
  void rows_at(Workspace& ws, const Dataset& work, Index origin, Index first, Index end, Index out_col, MatrixXd& phit,
               MatrixXd& Yt, MatrixXd& Pt) const {
    const Model& model = ws.model();
    // One regression per output when a mean needs each output's Ψ_k; a shared model's Φ is
    // output 0's. Rows at η come from the block with `history` samples of past before it.
    const Index outputs = shared_ ? outputs_ : 1, visit = mean_ ? outputs : 1;
    Index rows = 0;
    for (Index k = 0; k < visit; ++k) {
      const Index col = shared_ ? k : out_col;
      const bayesid::Regression reg = regression_rows(model, work, origin, first, end, col);
      if (k == 0) {
        // Samples without a regressor (ic=drop's first n) are the earliest ones.
        rows = reg.phi.rows();
        phit = reg.phi.transpose();
        Yt = shared_ ? outputs_t(work, end - rows, rows) : MatrixXd(reg.y.transpose());
        Pt = Yt;
      }
      if (mean_) {
        if (reg.psi.cols() != beta_.size() || reg.psi.rows() != rows)
          throw std::logic_error("rls: the model's mean regressors do not match its prior mean or its rows");
        Yt.row(k) -= (reg.psi * beta_).transpose();
      }
    }
  }

  Options o_;
  bool shared_ = false, stacked_ = false, moving_ = false;
  Index outputs_ = 1, columns_ = 0, history_ = 0, model_min_ = 0, origin_ = 0, processed_ = 0, samples_ = 0;
  VectorXd eta_, beta_;
  bool mean_ = false;
  bool random_ = false;  ///< the mean has a Gaussian prior (SPK): π learnt online, update_random
  MatrixXd info_;        ///< S_t, the information of π (p × p, σ²-scaled like P's inverse)
  VectorXd info_rhs_;    ///< s_t
  VectorXd pi_;          ///< π̂_t = S_t⁻¹s_t
  MatrixXd alpha_;       ///< α̂_t, c × m
  bool mean_waiting_ = false;  ///< a fixed mean whose mean_samples rows are not all in yet
  Dataset mean_head_;          ///< those rows, held back
  double sigma2_ = 1.0;
  std::optional<SqrtRls> rls_;
  Dataset buffer_;
  VectorXd sse_ = VectorXd::Zero(0);
  VectorXd out_scale_;  // s_k of the model's outputs (empty: none)
  std::vector<std::vector<double>> errors_;
  std::optional<bayesid::rls::HorizonIndex> horizon_;
  std::vector<std::vector<double>> epsilon_;  // ε_t of t = 1..samples − T
  double seconds_ = 0.0;
};

class RlsStage final : public bayesid::Stage {
 public:
  explicit RlsStage(Options o) : o_(o) {}

  void run(Workspace& ws) const override {
    auto s = stream(ws);
    const Dataset& data = ws.data();
    s->push(ws, ws.output() == Model::all_outputs || data.outputs() == 1 ? data : data.output(ws.output()));
    s->finish(ws);
  }

  std::unique_ptr<bayesid::StageStream> stream(Workspace& ws) const override {
    return std::make_unique<RlsStream>(o_, ws);
  }

 private:
  Options o_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "rls",
                "square-root recursive least squares at the tuned hyperparameters (thesis eq. 6.52–6.55, Cholesky "
                "form): θ̂_t sample by sample, O(c²) each");
  schema.describe(
      "Starts from the prior (θ̂_0 = 0, P_0 = K(η)/σ²) at the hyperparameters set before it (ml or fixed) and "
      "updates θ̂_t and the lower-triangular factor of P_t = LLᵀ with every sample (Givens rotations of the "
      "array form; one factor for every output of a shared model such as rff). With forget=1 the final θ̂ and "
      "σ²P equal eb's posterior mean and covariance. Reports 'rls': samples, outputs, rms_error per output and, "
      "with horizon=T, epsilon_mean per output; diagnostics.rls holds the series (one row per sample, one column "
      "per output): with errors=true 'errors', the one-step-ahead prediction errors y_t − φ_tᵀθ̂_{t−1}, and with "
      "horizon=T 'epsilon', the horizon index ε_t (6.61) of t = 1..N − T. NP-ML online: 'rff(d=200) | ml | rls(horizon=25)'. "
      "Rows that depend on η (random features, FVA/FSF filters) are taken at the tuned η; a prior mean Ψβ is "
      "subtracted sample by sample (SP: β = π from η; SP2: π̂ by least squares on the first mean_samples samples, "
      "rls(mean_samples=1000) in §6.5); SPK's π (a mean with a Gaussian prior) is learnt with α from every "
      "sample (one factor and a p × p information matrix of π; 'rls' reports pi and pi_std and η keeps π̂); P ('rbd', one π for every output) with "
      "the m rows of each sample, one factor. Streams: `bayesid online --spec "
      "'rff(d=200) | ml(samples=1000) | rls(horizon=25)'` tunes η once on the first 1000 samples and then prints "
      "one update per row: samples, rows, errors (the latest one-step errors per output), epsilon (the latest "
      "ε_t), seconds, cumulative_seconds.");
  schema.add(param::real("forget", "forgetting factor γ ∈ (0, 1] (1: no forgetting)").def(1.0).in(
      Range{0.0, 1.0, true, false}));
  schema.add(param::boolean("errors", "report the per-sample prediction errors (memory O(N·m))").def(true));
  schema.add(param::integer("horizon", "T of the horizon index ε_t (6.61): the relative squared error of θ̂_t's "
                                       "predictions of samples t+1..t+T, per output (0: none; T = 25 is one circle "
                                       "of §6.5)")
                 .def(0)
                 .in(Range::closed(0, 100000)));
  schema.add(param::integer("mean_samples", "a prior mean fixed by least squares (SP2: rff(rbd=ls)) is estimated from "
                                            "the first K samples only (required for such a model; §6.5: 1000); a stream holds those K "
                                            "rows back until they are in")
                 .in(Range::at_least(1))
                 .opt());
  schema.need("model").need("hyperparameters").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    Options o;
    o.forget = c.real("forget");
    if (!std::isfinite(o.forget)) c.fail("forget", "forget must be a finite number in (0, 1]");
    o.errors = c.boolean("errors");
    o.horizon = static_cast<Index>(c.integer("horizon"));
    if (c.has("mean_samples")) o.mean_samples = static_cast<Index>(c.integer("mean_samples"));
    return std::make_unique<RlsStage>(o);
  });
}

}  // namespace

BAYESID_PLUGIN("rls", "0.1.0", register_components)
