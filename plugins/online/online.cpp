// Online Empirical Bayes (thesis chapter 4): Algorithm 2 with a one-step hyperparameter
// update per chunk of `every` samples, and the forgetting schemes of §4.3.
//
// The stream (one per run, Stage::stream) keeps the sufficient statistics S = (R, r, yy)
// of everything seen, a buffer of the last samples the next rows need (the model's
// history, plus the window), the current η, σ² and the step rule's memory — O(n²) in all,
// independent of the stream's length. Per chunk:
//
//  1–3  S ← γ^T S + the chunk's rows (Model::append_statistics, O(T·n) for FIR by the shift
//       structure); a window also removes the rows that leave it (a downdate).
//  5    σ² = weighted RSS / (rows − n) from the least-squares fit of S (Alg. 8 step 5).
//  6    one step on f(η) = −2 log p(Y | η, σ²) from the previous η (Algorithm 3):
//         z = Π_Ω(η − B ∇f),  Δ = z − η,  Armijo backtracking on η + sΔ (c = 1e-4, δ = 0.4),
//       with B from
//         sgp   α D: D = diag(d_j), d_λ = clamp(λ / V_λ, d_min, d_max) (eq. 4.20–4.22) from
//               the split ∇f = V − U (V = ∂ log det Σ_Y, Evidence::d_logdet); bounded
//               shape hyperparameters d = (x − lo)/V when ∇f > 0, (hi − x)/U otherwise
//               (Bonettini et al. 2015, §4.2); α by the scaled Barzilai–Borwein
//               alternation (Algorithm 4, τ ← 0.9τ / 1.1τ)                     Alg. 5
//         bb    α I, α by Algorithm 4                                           Alg. 4
//         bfgs  the BFGS inverse-Hessian update (B₀ = (rᵀw / wᵀw) I at the first pair;
//               pairs with rᵀw ≤ 0 skipped)                                     Alg. 6
//         opt   sgp iterated to convergence (relative change < tol) on the same chunk,
//               warm-started from the previous η (the thesis's OPT)
//       where r = η⁽ⁱ⁾ − η⁽ⁱ⁻¹⁾, w = ∇f_new(η⁽ⁱ⁾) − ∇f_old(η⁽ⁱ⁻¹⁾): the gradient the previous
//       update computed is reused, so a step costs one evidence+gradient evaluation and
//       one evaluation per Armijo trial.
//         em    one E step (posterior P = σ²(R + σ²K⁻¹)⁻¹, ĝ) and one M step: for each
//               scale λ of K = λK_β the closed form λ = tr(K_β⁻¹(P + ĝĝᵀ)) / n (4.31),
//               the shape hyperparameters by Brent's search of the profile
//               n log λ(β) + log det K_β (Algorithm 7, eq. 4.27–4.29); with a
//               tridiagonal K⁻¹ only the band of P + ĝĝᵀ is formed.
//         em1   λ = ĝᵀK_β⁻¹ĝ / n, em2 = (4.31) (§4.2.3; hyper=scale only).
//  7    θ = (R + σ²K⁻¹)⁻¹ r at the new η.
//
// hyper=scale moves only the scale hyperparameters (Hyper::magnitude), the others stay
// where the initial fit put them (Table 4.1, right half).
//
// Forgetting (which noise model each option uses):
//   none      Y = Φg + E, E ~ N(0, σ²I)                                            (4.1)
//   ff        fixed γ̄, weighted rows Q̄Y = Q̄Φg + E (4.42): S = Σ γ̄^{k−t}·(row t),
//             σ² = weighted RSS/(k − n), f = (4.45) (no − ln det Γ term: γ̄ is data)
//   estimate  γ a hyperparameter, E_γ ~ N(0, σ²Γ_k⁻¹) (4.50): f(η, γ) = (4.52) with
//             its − ln det Γ_k term, ∂f/∂γ from MarginalLikelihood::derivative along
//             ∂S/∂γ (kept recursively: ∂S' = γ^T ∂S + Tγ^{T−1} S + ∂chunk). Trial γ in
//             the step evaluates S + (γ' − γ)∂S (first order; |Δγ| ≤ 0.01 per update); γ's
//             step is Newton on f's γ section (gamma_step), η's α comes from η's own BB pair;
//             an accepted γ weights the next chunks, the past rows keep the weights of
//             the γ in force when they were added — the recursion of Algorithm 9.
//   window    the last N_w rows, unweighted (Algorithm 10): add the chunk, remove the
//             rows that leave the window.
//
// A step that fails numerically (an evaluation throws, a non-finite number) is rejected
// with a warning: the previous η stays, no NaN reaches an update.
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <bayesid/dense.hpp>
#include <bayesid/metrics.hpp>
#include <bayesid/plugin.hpp>
#include <boost/math/tools/minima.hpp>
#include <cmath>
#include <limits>
#include <optional>

namespace {

using bayesid::Dataset;
using bayesid::Evidence;
using bayesid::Stats;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

enum class Update { sgp, bb, bfgs, em, em1, em2, opt };
enum class Forget { none, ff, estimate, window };

struct Options {
  Index every = 10;
  Index init = 300;
  Update update = Update::sgp;
  bool scale_only = false;
  Forget forget = Forget::none;
  double gamma = 1.0;
  Index window = 0;
  double tol = 1e-9;
  int max_iterations = 500;
  bool reuse = true;  // false: every evaluation and θ through MarginalLikelihood afresh (the reference path)
  std::string update_name, forget_name;
};

constexpr double kArmijoC = 1e-4, kArmijoDelta = 0.4;
constexpr int kMaxBacktracks = 8;  // 0.4^8 ≈ 7e-4: below that the step is not worth its evaluations
constexpr double kAlphaMin = 1e-5, kAlphaMax = 1e5;  // Algorithm 4's bounds on α
constexpr double kDMin = 1e-10, kDMax = 1e10;        // SGP's bounds on the scaling (4.22)
constexpr double kGammaLower = 0.5;                  // the box of an estimated γ: [0.5, 1]
constexpr double kGammaStep = 0.01;                  // at most this change of γ per update
constexpr int kEmBrentBits = 24;                     // EM's shape search: |Δx| ≈ 2⁻²³|x|
constexpr std::uintmax_t kEmBrentIterations = 60;

double clamp(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }

class OnlineStream final : public bayesid::StageStream {
 public:
  OnlineStream(const Options& o, bayesid::Workspace& ws) : o_(o), model_(ws.model()) {
    const Dataset& shape = ws.data();
    buffer_.source = shape.source;
    buffer_.input_names = shape.input_names;
    buffer_.output_names = {shape.output_names.at(static_cast<std::size_t>(ws.output()))};
    buffer_.ts = shape.ts;
    buffer_.u.resize(0, shape.inputs());
    buffer_.y.resize(0, 1);
    prior_ = model_.prior(shape);
    hypers_ = prior_.hyperparameters();
    h_ = static_cast<Index>(hypers_.size());
    c_ = model_.dim(shape);
    history_ = model_.history(shape);
    S_ = Stats(c_);
    dS_ = Stats(c_);
    trial_ = Stats(c_);
    ml_ = std::make_unique<bayesid::MarginalLikelihood>(S_, prior_);
    ml_trial_ = std::make_unique<bayesid::MarginalLikelihood>(trial_, prior_);
    e_ = prior_.initial();
    for (auto& slot : slots_) slot.eta = e_, slot.mean.resize(c_);
    for (Index j = 0; j < h_; ++j)
      if (!o_.scale_only || hypers_[static_cast<std::size_t>(j)].magnitude) free_.push_back(j);
    if (free_.empty() && o_.forget != Forget::estimate)
      throw bayesid::SpecError("online(hyper=scale): the prior has no scale hyperparameter to update", "", 0);
    gamma_ = o_.forget == Forget::none || o_.forget == Forget::window ? 1.0 : o_.gamma;
    d_ = static_cast<Index>(free_.size()) + (o_.forget == Forget::estimate ? 1 : 0);
    lower_.resize(d_);
    upper_.resize(d_);
    for (Index i = 0; i < static_cast<Index>(free_.size()); ++i) {
      lower_(i) = hypers_[static_cast<std::size_t>(free_[static_cast<std::size_t>(i)])].lower;
      upper_(i) = hypers_[static_cast<std::size_t>(free_[static_cast<std::size_t>(i)])].upper;
    }
    if (o_.forget == Forget::estimate) {
      lower_(d_ - 1) = kGammaLower;
      upper_(d_ - 1) = 1.0;
    }
    updates_ = nlohmann::json::array();
  }

  std::vector<nlohmann::json> push(bayesid::Workspace& ws, const Dataset& rows) override {
    const Index old = buffer_.samples();
    buffer_.u.conservativeResize(old + rows.samples(), Eigen::NoChange);
    buffer_.y.conservativeResize(old + rows.samples(), Eigen::NoChange);
    buffer_.u.bottomRows(rows.samples()) = rows.u;
    buffer_.y.bottomRows(rows.samples()) = rows.y;
    std::vector<nlohmann::json> out;
    while (true) {
      const Index available = origin_ + buffer_.samples() - k_;
      if (!initialised_) {
        if (origin_ + buffer_.samples() < o_.init) break;
        initialise(ws);
        out.push_back(record(ws, o_.init, 0.0, false));
        continue;
      }
      if (available < o_.every) break;
      out.push_back(update(ws, k_ + o_.every, false));
      trim();
    }
    return out;
  }

  std::vector<nlohmann::json> finish(bayesid::Workspace& ws) override {
    std::vector<nlohmann::json> out;
    const Index end = origin_ + buffer_.samples();
    bool partial = false;
    if (!initialised_) {
      // Fewer samples than init: the initial fit on what there is, when the model can.
      if (end < model_.min_samples(buffer_))
        throw bayesid::DataError(fmt::format("the stream ended after {} samples; online(init={}) needs {} and the "
                                             "model at least {}",
                                             end, o_.init, o_.init, model_.min_samples(buffer_)),
                                 buffer_.source);
      initialise(ws, end);
      out.push_back(record(ws, end, 0.0, true));
      ws.warn(fmt::format("online: the stream ended after {} samples, before init = {}: one fit on them", end, o_.init));
      partial = true;
    } else if (end > k_) {
      out.push_back(update(ws, end, true));
      partial = true;
    }
    // The estimate at the end, with its covariance (once, O(c³)).
    const bayesid::Posterior post = ml_->posterior(eta_, sigma2_, true);
    ws.eta = eta_;
    ws.sigma2 = sigma2_;
    ws.theta = post.mean;
    ws.covariance = post.covariance;
    ws.result["updates"] = updates_;
    ws.result["evidence"] = evidence_value(last_value_);
    // The rows of the final statistics (a window's, not the record's): the pipeline's unit
    // conversion of the evidence (2 n log b) and the reader need them.
    ws.result["evidence_rows"] = S_.n;
    nlohmann::json info = {{"update", o_.update_name},
                           {"hyper", o_.scale_only ? "scale" : "all"},
                           {"forget", o_.forget_name},
                           {"every", o_.every},
                           {"init", o_.init},
                           {"samples", end},
                           {"updates", updates_.size()},
                           {"rejected", rejected_},
                           {"partial_last_chunk", partial},
                           {"cumulative_seconds", cumulative_},
                           {"init_seconds", init_seconds_},
                           {"noise_model", noise_model()}};
    if (o_.forget == Forget::ff || o_.forget == Forget::estimate) info["gamma"] = gamma_;
    if (o_.forget == Forget::window) info["window"] = o_.window;
    if (o_.update == Update::opt) {
      info["unconverged"] = opt_unconverged_;
      if (opt_unconverged_ > 0)
        ws.warn(fmt::format("online(update=opt): {} of {} updates stopped at max_iterations = {} before the relative "
                            "change of η fell below tol = {:g}",
                            opt_unconverged_, updates_.size() - 1, o_.max_iterations, o_.tol));
    }
    ws.result["online"] = info;
    ws.diagnostics["online"] = info;
    return out;
  }

 private:
  std::string noise_model() const {
    switch (o_.forget) {
      case Forget::none: return "E ~ N(0, σ²I) (4.1)";
      case Forget::ff: return "fixed forgetting factor, weighted rows (4.42); σ² = weighted RSS/(k − n)";
      case Forget::estimate: return "noise variance σ²/γ^{k−t}, γ estimated (4.50)–(4.53)";
      case Forget::window: return "sliding window of the last N_w rows (Algorithm 10)";
    }
    return {};
  }

  // −2 log p as the forgetting option's model defines it: (4.45) has no − ln det Γ term.
  double evidence_value(double value) const { return o_.forget == Forget::ff ? value + S_.logdet_w : value; }

  // ---------------------------------------------------------------- statistics

  // Rows of samples [first, end) into S (with the forgetting of the option).
  void add_rows(Index first, Index end) {
    const Index m = end - first;
    if (m <= 0) return;
    if (o_.forget == Forget::estimate) {
      // ∂S/∂γ: ages grow by m, then the chunk's own rows (age m−1−i, derivative (m−1−i)γ^{m−2−i}).
      const double gm = std::pow(gamma_, static_cast<double>(m));
      const double dgm = static_cast<double>(m) * std::pow(gamma_, static_cast<double>(m - 1));
      dS_.R = gm * dS_.R + dgm * S_.R;
      dS_.r = gm * dS_.r + dgm * S_.r;
      dS_.yy = gm * dS_.yy + dgm * S_.yy;
      const bayesid::Regression rows = bayesid::stream_rows(model_, buffer_, origin_, 0, first, end);
      const Index mr = rows.y.size();
      VectorXd dw(mr);
      for (Index i = 0; i < mr; ++i) {
        const double age = static_cast<double>(mr - 1 - i);
        dw(i) = age == 0 ? 0.0 : age * std::pow(gamma_, age - 1.0);
      }
      dS_.R.noalias() += rows.phi.transpose() * dw.asDiagonal() * rows.phi;
      dS_.r.noalias() += rows.phi.transpose() * dw.cwiseProduct(rows.y);
      dS_.yy += dw.dot(rows.y.cwiseAbs2());
      age_sum_ += static_cast<double>(mr) * S_.n + static_cast<double>(mr) * static_cast<double>(mr - 1) / 2.0;
      S_.scale(gm);
      model_.append_statistics(buffer_, origin_, 0, first, end, gamma_, 1.0, S_);
      dS_.logdet_w = age_sum_ / gamma_;
      return;
    }
    if (o_.forget == Forget::ff) S_.scale(std::pow(gamma_, static_cast<double>(m)));
    model_.append_statistics(buffer_, origin_, 0, first, end, gamma_, 1.0, S_);
    if (o_.forget == Forget::window) {
      const Index lo = std::max(window_lo_, end - o_.window);
      if (lo > window_lo_) model_.append_statistics(buffer_, origin_, 0, window_lo_, lo, 1.0, -1.0, S_);
      window_lo_ = lo;
    }
  }

  // Keep only the samples the next rows (and the window's downdates) need.
  void trim() {
    if (history_ < 0) return;
    Index keep_from = k_ - history_ - model_.min_samples(buffer_);
    if (o_.forget == Forget::window) keep_from = window_lo_ - history_ - model_.min_samples(buffer_);
    keep_from = std::max<Index>(keep_from, 0);
    const Index drop = keep_from - origin_;
    // Shift only when half the buffer is dead (amortised O(1) per sample).
    if (drop <= 0 || drop < buffer_.samples() / 2) return;
    const Index rest = buffer_.samples() - drop;
    buffer_.u = buffer_.u.bottomRows(rest).eval();
    buffer_.y = buffer_.y.bottomRows(rest).eval();
    origin_ += drop;
  }

  // σ² = weighted RSS / (rows − n) from S (Algorithm 2/8 step 5): RSS = yy − ‖L⁻¹r‖² with
  // R = LLᵀ — the square of the last pivot of the bordered Gram matrix [R r; rᵀ yy], computed
  // as its Cholesky factorisation would, without factorising size c + 1 (at c = 80, 81 costs
  // OpenBLAS 9.5 µs against 7.6). The rank-revealing least squares of the core when R is
  // singular or the RSS is lost to rounding.
  double noise_variance(const Stats& S) {
    const double dof = S.n - static_cast<double>(c_);
    if (dof > 0) {
      G_.resize(c_, c_);
      G_.triangularView<Eigen::Lower>() = S.R;
      if (bayesid::dense::cholesky_lower(G_)) {
        w_ls_ = S.r;
        bayesid::dense::lower_solve(G_, w_ls_);
        const double rss = S.yy - w_ls_.squaredNorm();
        if (std::isfinite(rss) && rss > 1e-14 * S.yy) return rss / dof;
      }
    }
    return bayesid::least_squares(S).sigma2;
  }

  // ---------------------------------------------------------------- objective

  // η with the free coordinates z placed in it (γ, when estimated, is the last of z).
  void place(const VectorXd& z, VectorXd& e) const {
    for (Index i = 0; i < static_cast<Index>(free_.size()); ++i) e(free_[static_cast<std::size_t>(i)]) = z(i);
  }

  // −2 log p at (e, σ²) on `stats` (S_ or trial_) through the core's MarginalLikelihood;
  // when it took the fast path its α (MarginalLikelihood::fast_path_mean, the posterior
  // mean there) is remembered, in slot 0 after a gradient evaluation and in slot 1
  // otherwise. Throws NumericalError as MarginalLikelihood does.
  void evaluate(bayesid::MarginalLikelihood& ml, const Stats& stats, const VectorXd& e, bool gradient) {
    ml.evaluate(e, sigma2_, gradient, ev_);
    const MatrixXd* alpha = o_.reuse ? ml.fast_path_mean() : nullptr;
    if (!alpha) return;
    Slot& slot = slots_[gradient ? 0 : 1];
    slot.eta = e;
    slot.sigma2 = sigma2_;
    slot.stats = &stats;
    slot.mean = alpha->col(0);
    slot.valid = true;
  }

  // θ = (R + σ²K⁻¹)⁻¹r at (η, σ²) on S_ (Algorithm 2 step 7): the α of an evaluation of
  // this step at exactly that point when there is one (no factorisation), else afresh.
  void posterior_mean(VectorXd& theta) {
    if (o_.reuse)
      for (const Slot& slot : slots_)
        if (slot.valid && slot.stats == &S_ && slot.sigma2 == sigma2_ && slot.eta == eta_) {
          theta = slot.mean;
          return;
        }
    theta = ml_->posterior(eta_, sigma2_, false).mean;
  }
  void forget_slots() {
    for (Slot& slot : slots_) slot.valid = false;
  }
  void z_into(VectorXd& z) const {
    z.resize(d_);
    for (Index i = 0; i < static_cast<Index>(free_.size()); ++i) z(i) = eta_(free_[static_cast<std::size_t>(i)]);
    if (o_.forget == Forget::estimate) z(d_ - 1) = gamma_;
  }

  // f(z) and (optionally) ∇f over the free coordinates, and the split V of ∇f.
  double objective(const VectorXd& z, VectorXd* grad, VectorXd* split_v) {
    e_ = eta_;
    place(z, e_);
    const VectorXd& e = e_;
    bayesid::MarginalLikelihood* ml = ml_.get();
    const Stats* stats = &S_;
    if (o_.forget == Forget::estimate && z(d_ - 1) != gamma_) {
      const double dg = z(d_ - 1) - gamma_;
      trial_.R = S_.R + dg * dS_.R;
      trial_.r = S_.r + dg * dS_.r;
      trial_.yy = S_.yy + dg * dS_.yy;
      trial_.n = S_.n;
      trial_.logdet_w = age_sum_ * std::log(z(d_ - 1));
      ml = ml_trial_.get();
      stats = &trial_;
    }
    ++evaluations_;
    evaluate(*ml, *stats, e, grad != nullptr);
    if (grad) {
      grad->resize(d_);
      if (split_v) split_v->resize(d_);
      for (Index i = 0; i < static_cast<Index>(free_.size()); ++i) {
        (*grad)(i) = ev_.d_eta(free_[static_cast<std::size_t>(i)]);
        if (split_v) (*split_v)(i) = ev_.d_logdet(free_[static_cast<std::size_t>(i)]);
      }
      if (o_.forget == Forget::estimate) {
        (*grad)(d_ - 1) = ml->derivative(dS_, e, sigma2_);
        if (split_v) (*split_v)(d_ - 1) = std::numeric_limits<double>::quiet_NaN();
      }
      if (!grad->allFinite()) throw bayesid::NumericalError("non-finite gradient", "online");
    }
    return ev_.value;
  }

  // Accept z: η, and (estimate) γ. The statistics keep the weights their rows were added
  // with (Algorithm 9: the next chunks use the new γ; S stays a positive combination of
  // rows, whereas moving it along ∂S/∂γ, accumulated over many updates, can make R
  // indefinite). The first-order move is used only to evaluate trial points.
  void accept(const VectorXd& z) {
    place(z, eta_);
    if (o_.forget == Forget::estimate && z(d_ - 1) != gamma_) {
      gamma_ = z(d_ - 1);
      S_.logdet_w = age_sum_ * std::log(gamma_);
      dS_.logdet_w = age_sum_ / gamma_;
    }
  }

  // SGP's diagonal scaling D (4.22 and its box analogue), from the split ∇f = V − U.
  void sgp_scaling(const VectorXd& z, const VectorXd& g, const VectorXd& v, VectorXd& dvec) const {
    dvec.resize(d_);
    for (Index i = 0; i < d_; ++i) {
      const double lo = lower_(i), hi = upper_(i);
      double di = 1.0;
      if (std::isfinite(v(i))) {
        const double V = v(i), U = V - g(i);  // ∇f = V − U
        if (!std::isfinite(hi)) {
          di = V > 0 ? (z(i) - lo) / V : kDMax;  // (4.22): λ / V_λ
        } else if (g(i) >= 0) {
          di = V > 0 ? (z(i) - lo) / V : (z(i) - lo) / std::max(std::abs(g(i)), 1e-300);
        } else {
          di = U > 0 ? (hi - z(i)) / U : (hi - z(i)) / std::max(std::abs(g(i)), 1e-300);
        }
      } else {  // no split (γ): the distance to the bound the gradient points at
        const double room = g(i) >= 0 ? z(i) - lo : hi - z(i);
        di = room / std::max(std::abs(g(i)), 1e-300);
      }
      dvec(i) = clamp(std::isfinite(di) ? di : kDMax, kDMin, kDMax);
    }
  }

  // Algorithm 4 (with the scaling D of SGP; D = I for bb): α and τ ← 0.9τ / 1.1τ.
  double bb_alpha(Eigen::Ref<const VectorXd> r, Eigen::Ref<const VectorXd> w, Eigen::Ref<const VectorXd> dvec) {
    const auto dinv_r = r.cwiseQuotient(dvec);
    const auto d_w = w.cwiseProduct(dvec);
    const double rw = dinv_r.dot(w), rdw = r.dot(d_w), dw2 = d_w.squaredNorm();
    const bool one = rw > 0, two = rdw > 0 && dw2 > 0;  // the curvature each rule sees along r
    // Neither rule sees positive curvature (online, w mixes the gradients of two objectives, so
    // this happens): not α_max, which would throw the step across the box, but the last
    // accepted α·s.
    if (!one && !two) return alpha0_;
    const double a1 = one ? clamp(dinv_r.squaredNorm() / rw, kAlphaMin, kAlphaMax) : kAlphaMax;  // rᵀD⁻¹D⁻¹r / rᵀD⁻¹w
    const double a2 = two ? clamp(rdw / dw2, kAlphaMin, kAlphaMax) : kAlphaMax;                   // rᵀDw / wᵀDDw
    // One rule blind: the other one (Bonettini, Zanella & Zanni 2009 set the blind one to
    // α_max, which the alternation then passes over). With a scaling D they differ in sign
    // near an optimum: D⁻¹H is not symmetric, so rᵀD⁻¹Hr < 0 < rᵀDHr for a positive definite H
    // when β has converged and λ has not. Clamping the negative ratio to α_min instead froze
    // SGP: that α became the remembered α·s, the later pairs were too short to show curvature,
    // and OPT crept on at α = 1e-5 for its 500 iterations.
    if (!one) return a2;
    if (!two) return a1;
    if (a2 / a1 <= tau_) {
      tau_ *= 0.9;
      return a2;
    }
    tau_ *= 1.1;
    return a1;
  }

  // Δγ of an estimated forgetting factor: the Newton step −g_γ/h on f's γ section through
  // z, with h = ∂²f/∂γ² by central differences of ∂f/∂γ at γ ± δ (δ = 10⁻³(1 − γ), one-sided
  // below 1; two evaluations of the same statistics that the step's trials use), or
  // kGammaStep toward descent where h ≤ 0; at most kGammaStep and inside (γ_min, 1].
  double gamma_step(const VectorXd& z, double g) {
    const Index e = d_ - 1;
    const double gamma = z(e);
    const double delta = std::max(1e-3 * (1.0 - gamma), 1e-9);
    const auto slope_at = [&](double at) {
      probe_z_ = z;
      probe_z_(e) = at;
      (void)objective(probe_z_, &probe_g_, nullptr);
      return probe_g_(e);
    };
    double h = std::numeric_limits<double>::quiet_NaN();
    try {
      h = gamma + delta <= 1.0 ? (slope_at(gamma + delta) - slope_at(gamma - delta)) / (2 * delta)
                               : (g - slope_at(gamma - delta)) / delta;
    } catch (const bayesid::NumericalError&) {
      // where the evidence cannot be evaluated: the fixed step below
    }
    double step = std::isfinite(h) && h > 0 ? -g / h : (g > 0 ? -kGammaStep : kGammaStep);
    step = clamp(step, -kGammaStep, kGammaStep);
    return clamp(step, lower_(e) - gamma, 1.0 - gamma);
  }

  // One projected step (Algorithm 3) from z_ with gradient g (f = f0). Returns the accepted
  // step length (0: no decrease found), updating z, f0 and the memory.
  double gradient_step(VectorXd& z, double& f0, VectorXd& g, const VectorXd& v, Update rule) {
    const bool have_pair = has_prev_;
    // Members as scratch (sized once: no allocation per step).
    VectorXd &r = r_, &w = w_, &direction = direction_;  // direction = B ∇f
    if (have_pair) {
      r = z - z_prev_;
      w = g - g_prev_;
    }
    double alpha = 1.0;
    if (rule == Update::bfgs) {
      if (B_.rows() != d_) B_ = MatrixXd::Identity(d_, d_);
      if (have_pair) {
        const double rw = r.dot(w);
        if (rw > 1e-12 * r.norm() * w.norm() && rw > 0) {
          if (!bfgs_scaled_) {
            B_ = (rw / w.squaredNorm()) * MatrixXd::Identity(d_, d_);
            bfgs_scaled_ = true;
          }
          const double rho = 1.0 / rw;
          const MatrixXd I = MatrixXd::Identity(d_, d_);
          B_ = (I - rho * r * w.transpose()) * B_ * (I - rho * w * r.transpose()) + rho * r * r.transpose();
        }
      }
      direction = B_ * g;
    } else {
      VectorXd& dvec = dvec_;
      if (rule == Update::bb) dvec.setOnes(d_);
      else sgp_scaling(z, g, v, dvec);
      // An estimated γ is not in the Barzilai–Borwein pair: its gradient grows like k² with
      // the stream (the − ln det Γ_k term) and changes with every chunk, so w's γ entry
      // measures the new data, not curvature, and α from it sat on α_min (η frozen). The η
      // block takes α from its own pair; γ takes a Newton step (gamma_step).
      const Index e = o_.forget == Forget::estimate ? d_ - 1 : d_;
      alpha = have_pair && r.head(e).squaredNorm() > 0 ? bb_alpha(r.head(e), w.head(e), dvec.head(e)) : alpha0_;
      direction = alpha * dvec.cwiseProduct(g);
      if (e < d_) direction(e) = -gamma_step(z, g(e));
    }
    z_old_ = z;
    g_old_ = g;
    const VectorXd &z_old = z_old_, &g_old = g_old_;
    // Π_Ω onto the box, kept off its faces: a scale with lower bound 0 falls at most 1000-fold
    // per step and a bounded coordinate stays 1e-6 of its span inside, so that no step lands
    // on λ = 0 (K = 0, where the scaling λ/V_λ of (4.22) vanishes and SGP could never leave).
    VectorXd& target = target_;
    target = z - direction;
    for (Index i = 0; i < d_; ++i) {
      double lo = lower_(i), hi = upper_(i);
      if (std::isfinite(lo) && std::isfinite(hi)) {
        lo += 1e-6 * (hi - lo);
        hi -= o_.forget == Forget::estimate && i == d_ - 1 ? 0.0 : 1e-6 * (upper_(i) - lower_(i));
      } else if (lo == 0.0) {
        lo = 1e-3 * z(i);
      }
      target(i) = clamp(target(i), std::min(lo, z(i)), std::max(hi, z(i)));
    }
    VectorXd& delta = delta_;
    delta = target - z;
    if (o_.forget == Forget::estimate) delta(d_ - 1) = clamp(delta(d_ - 1), -kGammaStep, kGammaStep);
    const double slope = g.dot(delta);
    // The memory (r, w) is the last pair of points where a step was taken from; without a
    // pair, α starts from the last accepted α·s (÷10 after a failed search).
    const auto remember = [&](double s) {
      z_prev_ = z_old;
      g_prev_ = g_old;
      has_prev_ = true;
      alpha0_ = std::clamp(alpha * s, kAlphaMin, kAlphaMax);
    };
    if (!(delta.squaredNorm() > 0) || !(slope < 0)) {
      remember(1.0);
      return 0.0;
    }
    double s = 1.0;
    for (int it = 0; it < kMaxBacktracks; ++it, s *= kArmijoDelta) {
      VectorXd& trial = trial_z_;
      trial = z + s * delta;
      double ft;
      try {
        ft = objective(trial, nullptr, nullptr);
      } catch (const bayesid::NumericalError&) {
        continue;  // outside where the evidence can be evaluated: shorten the step
      }
      if (std::isfinite(ft) && ft <= f0 + kArmijoC * s * slope) {
        remember(s);
        z = trial;
        f0 = ft;
        return s;
      }
    }
    alpha0_ = std::max(alpha0_ * 0.1, kAlphaMin);
    return 0.0;
  }

  // SGP to convergence from z (init and update=opt). Returns the iterations.
  int converge(double& f0) {
    VectorXd &z = z_, &g = g_, &v = v_;
    z_into(z);
    f0 = objective(z, &g, &v);
    int it = 0;
    for (; it < o_.max_iterations; ++it) {
      before_ = z;
      const VectorXd& before = before_;
      const double s = gradient_step(z, f0, g, v, Update::sgp);
      accept(z);
      if (s == 0.0) break;
      const double change = (z - before).norm() / std::max(before.norm(), 1e-300);
      if (change < o_.tol) break;
      f0 = objective(z, &g, &v);
    }
    return it;
  }

  // ---------------------------------------------------------------- EM (Algorithm 7)

  // The E step's second moments C = P + ĝĝᵀ (em, em2) or ĝĝᵀ (em1), P = σ²M⁻¹, M = R + σ²K⁻¹.
  // With a tridiagonal K⁻¹ the M step reads only C's band: tr(K⁻¹C) = Σ T_ii C_ii + 2 Σ
  // T_{i+1,i} C_{i+1,i}; so em_moments forms the band alone (P's band from L⁻¹ as the
  // evidence's gradient does, no c × c product), and `full` only when a kernel without that
  // inverse asks for it (at the current η or at a trial point of the search).
  struct Moments {
    VectorXd diag, sub;  // C_ii, C_{i+1,i}
    MatrixXd full;       // C, once formed
    bool has_full = false;
    bool second = true;  // P included
  };

  void em_moments(Update rule) {
    Moments& C = mom_;
    C.second = rule != Update::em1;
    C.has_full = false;
    C.diag.resize(c_);
    C.sub.resize(std::max<Index>(c_ - 1, 0));
    if (S_.mean_dim() == 0 && !prior_.has_mean_prior() && prior_.tridiagonal_inverse(eta_, tri_)) {
      em_M_ = S_.R;
      em_M_.diagonal() += sigma2_ * tri_.diag;
      if (c_ > 1) em_M_.diagonal(-1) += sigma2_ * tri_.sub;
      if (bayesid::dense::cholesky_lower(em_M_)) {
        em_mean_ = S_.r;
        bayesid::dense::cholesky_solve(em_M_, em_mean_);
        const auto g = em_mean_.col(0);
        C.diag = g.cwiseAbs2();
        for (Index i = 0; i + 1 < c_; ++i) C.sub(i) = g(i + 1) * g(i);
        if (C.second) {
          em_Linv_.resize(c_, c_);
          bayesid::dense::lower_inverse(em_M_, em_Linv_);  // Z = M⁻¹ = L⁻ᵀL⁻¹
          for (Index i = 0; i < c_; ++i) C.diag(i) += sigma2_ * em_Linv_.col(i).tail(c_ - i).squaredNorm();
          for (Index i = 0; i + 1 < c_; ++i)
            C.sub(i) += sigma2_ * em_Linv_.col(i + 1).tail(c_ - i - 1).dot(em_Linv_.col(i).tail(c_ - i - 1));
        }
        if (!g.allFinite() || !C.diag.allFinite() || !C.sub.allFinite())
          throw bayesid::NumericalError("a non-finite posterior in the EM step", "online");
        return;
      }
    }
    const bayesid::Posterior post = ml_->posterior(eta_, sigma2_, C.second);
    C.full = post.mean * post.mean.transpose();
    if (C.second) C.full += post.covariance;
    C.has_full = true;
    C.diag = C.full.diagonal();
    if (c_ > 1) C.sub = C.full.diagonal(-1);
  }

  // C whole (for a kernel without a tridiagonal inverse): from the band path's factor.
  const MatrixXd& em_full(Moments& C) {
    if (!C.has_full) {
      const auto g = em_mean_.col(0);
      C.full.resize(c_, c_);
      if (C.second) {
        bayesid::dense::lower_gram(em_Linv_, C.full);
        C.full *= sigma2_;
      } else {
        C.full.setZero();
      }
      C.full.noalias() += g * g.transpose();
      C.has_full = true;
    }
    return C.full;
  }

  // Q(η) = log det K + tr(K⁻¹ C) over the prior: tridiagonal K⁻¹ when the kernels have it
  // (O(c), C's band), else a Cholesky of K.
  double em_q(const VectorXd& eta, Moments& C) {
    if (prior_.tridiagonal_inverse(eta, tri_)) {
      double t = tri_.diag.dot(C.diag);
      if (c_ > 1) t += 2.0 * tri_.sub.dot(C.sub);
      return tri_.logdet + t;
    }
    prior_.matrix(eta, K_);
    Eigen::LLT<MatrixXd> llt(K_);
    if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
    const MatrixXd& L = llt.matrixLLT();
    return 2.0 * L.diagonal().array().log().sum() + llt.solve(em_full(C)).trace();
  }

  // For each free scale hyperparameter, its closed form given the rest: with K = λK_β,
  // Q is minimised at λ = tr(K_β⁻¹ C_group) / n_group = λ₀ · tr(K(λ₀)⁻¹ C) / n over the group.
  void em_scales(VectorXd& eta, Moments& C) {
    for (std::size_t gi = 0; gi < prior_.groups().size(); ++gi) {
      const auto& grp = prior_.groups()[gi];
      for (Index j = grp.first; j < grp.first + grp.count; ++j) {
        if (!hypers_[static_cast<std::size_t>(j)].magnitude) continue;
        if (std::find(free_.begin(), free_.end(), j) == free_.end()) continue;
        // tr(K_β⁻¹ C) over the group's blocks at λ₀ = current value
        const double lam0 = std::max(eta(j), 1e-300);
        VectorXd e = eta;
        e(j) = lam0;
        Index size = 0;
        for (const auto& b : prior_.blocks())
          if (b.group == static_cast<int>(gi)) size += b.size;
        // Q restricted to the group's blocks: log det K + tr(K⁻¹ C_group) (other blocks add constants).
        const double trace_at = em_trace(e, C, static_cast<int>(gi));
        const double lam = std::clamp(lam0 * trace_at / static_cast<double>(size), hypers_[static_cast<std::size_t>(j)].lower,
                                      hypers_[static_cast<std::size_t>(j)].upper);
        eta(j) = lam;
      }
    }
  }
  // tr(K⁻¹ C_g), C_g = C on the blocks of prior group g and zero elsewhere. With a
  // tridiagonal K⁻¹ (block diagonal: no coupling across blocks) O(c) over the group's
  // blocks; else a Cholesky of K against the masked C.
  double em_trace(const VectorXd& eta, Moments& C, int group) {
    if (prior_.tridiagonal_inverse(eta, tri_)) return group_trace(C, group);
    const MatrixXd& full = em_full(C);
    MatrixXd Cg = MatrixXd::Zero(c_, c_);
    for (const auto& b : prior_.blocks())
      if (b.group == group) Cg.block(b.offset, b.offset, b.size, b.size) = full.block(b.offset, b.offset, b.size, b.size);
    prior_.matrix(eta, K_);
    Eigen::LLT<MatrixXd> llt(K_);
    if (llt.info() != Eigen::Success) throw bayesid::NumericalError("the kernel is singular in the EM step", "online");
    return llt.solve(Cg).trace();
  }

  // tr(K⁻¹C) over the blocks of prior group g, from the tridiagonal K⁻¹ in tri_ and C's band.
  double group_trace(const Moments& C, int group) const {
    double t = 0.0;
    for (const auto& b : prior_.blocks()) {
      if (b.group != group) continue;
      t += tri_.diag.segment(b.offset, b.size).dot(C.diag.segment(b.offset, b.size));
      if (b.size > 1) t += 2.0 * tri_.sub.segment(b.offset, b.size - 1).dot(C.sub.segment(b.offset, b.size - 1));
    }
    return t;
  }

  // A free scale hyperparameter and its prior group (K_g = λ K̃_g), for em_profile.
  struct EmScale {
    Index j;
    int group;
    double size;
  };
  // The free scales, one per group at most; empty optional when a group has several.
  std::optional<std::vector<EmScale>> em_scale_list() const {
    std::vector<EmScale> out;
    for (std::size_t gi = 0; gi < prior_.groups().size(); ++gi) {
      const auto& grp = prior_.groups()[gi];
      int found = 0;
      for (Index j = grp.first; j < grp.first + grp.count; ++j) {
        if (!hypers_[static_cast<std::size_t>(j)].magnitude) continue;
        if (std::find(free_.begin(), free_.end(), j) == free_.end()) continue;
        if (++found > 1) return std::nullopt;
        Index size = 0;
        for (const auto& b : prior_.blocks())
          if (b.group == static_cast<int>(gi)) size += b.size;
        out.push_back({j, static_cast<int>(gi), static_cast<double>(size)});
      }
    }
    return out;
  }

  // The profile Q(β) = Q at the scales' closed form: em_scales, then em_q. With a
  // tridiagonal K⁻¹ and one free scale per group, one K⁻¹ at the current scales λ⁰ serves
  // both (half the kernel evaluations): λ_g = λ⁰_g t_g / n_g with t_g = tr(K(λ⁰)⁻¹C) over
  // group g, log det K(λ) = log det K(λ⁰) + Σ_g n_g log(λ_g/λ⁰_g) and
  // tr(K(λ)⁻¹C) = tr(K(λ⁰)⁻¹C) + Σ_g t_g (λ⁰_g/λ_g − 1). Otherwise the two steps.
  double em_profile(VectorXd& e, Moments& C, const std::optional<std::vector<EmScale>>& scales) {
    bool closed = scales.has_value();
    if (closed)
      for (const EmScale& sc : *scales) closed = closed && e(sc.j) > 0;
    if (!closed || !prior_.tridiagonal_inverse(e, tri_)) {
      em_scales(e, C);
      return em_q(e, C);
    }
    double logdet = tri_.logdet;
    double trace = tri_.diag.dot(C.diag);
    if (c_ > 1) trace += 2.0 * tri_.sub.dot(C.sub);
    for (const EmScale& sc : *scales) {
      const auto& hy = hypers_[static_cast<std::size_t>(sc.j)];
      const double t = group_trace(C, sc.group), lam0 = e(sc.j);
      const double lam = std::clamp(lam0 * t / sc.size, hy.lower, hy.upper);
      logdet += sc.size * std::log(lam / lam0);
      trace += t * (lam0 / lam - 1.0);
      e(sc.j) = lam;
    }
    return logdet + trace;
  }

  void em_step(Update rule) {
    em_moments(rule);
    Moments& C = mom_;
    VectorXd eta = eta_;
    const std::optional<std::vector<EmScale>> scales = em_scale_list();
    // Shape hyperparameters (em, hyper=all): Brent's minimisation of the profile on the
    // box (Boost.Math; about 12 profile evaluations where a golden section took 40),
    // coordinate-wise; the minimiser is kept only when it does not raise Q.
    if (rule == Update::em)
      for (Index j : free_) {
        const auto& hy = hypers_[static_cast<std::size_t>(j)];
        if (hy.magnitude || !std::isfinite(hy.lower) || !std::isfinite(hy.upper)) continue;
        const auto profile = [&](double x) {
          VectorXd e = eta;
          e(j) = x;
          try {
            return em_profile(e, C, scales);
          } catch (const bayesid::NumericalError&) {
            return std::numeric_limits<double>::infinity();
          }
        };
        const double span = hy.upper - hy.lower;
        std::uintmax_t iterations = kEmBrentIterations;
        const auto [best, f_best] = boost::math::tools::brent_find_minima(profile, hy.lower + 1e-6 * span,
                                                                           hy.upper - 1e-6 * span, kEmBrentBits, iterations);
        if (std::isfinite(f_best) && f_best <= profile(eta(j))) eta(j) = best;
      }
    em_scales(eta, C);
    if (!eta.allFinite() || !prior_.contains(eta)) throw bayesid::NumericalError("the EM step left the box", "online");
    eta_ = eta;
  }

  // ---------------------------------------------------------------- updates

  void initialise(bayesid::Workspace& ws, Index end = -1) {
    const auto start = std::chrono::steady_clock::now();
    if (end < 0) end = o_.init;
    // As the batch path refuses (the pipeline's estimation-row checks): a signal that is zero
    // over the initial fit's rows.
    const auto refuse_zero = [&](const MatrixXd& columns, const std::vector<std::string>& names, const char* what,
                                 const char* why) {
      for (Index i = 0; i < columns.cols(); ++i)
        if (columns.col(i).head(end).cwiseAbs().maxCoeff() == 0.0)
          throw bayesid::DataError(fmt::format("{} '{}' is zero in each of the first {} samples (the initial fit's): {}",
                                               what, names[static_cast<std::size_t>(i)], end, why),
                                   buffer_.source);
    };
    refuse_zero(buffer_.u, buffer_.input_names, "input", "the data carry no information about the system");
    refuse_zero(buffer_.y, buffer_.output_names, "output", "there is nothing to identify");
    add_rows(0, end);
    forget_slots();
    k_ = end;
    window_lo_ = 0;
    if (o_.forget == Forget::window && end > o_.window) {
      model_.append_statistics(buffer_, origin_, 0, 0, end - o_.window, 1.0, -1.0, S_);
      window_lo_ = end - o_.window;
    }
    sigma2_ = noise_variance(S_);
    // Start: the prior's initial η with each scale at the best of a few multiples of
    // max θ²_LS (the data's size), then SGP to convergence (Algorithm 2's initial fit).
    eta_ = prior_.initial();
    const bayesid::LeastSquares ls = bayesid::least_squares(S_);
    const double scale = std::max(ls.theta.cwiseAbs2().maxCoeff(), 1e-300);
    double best = std::numeric_limits<double>::infinity();
    VectorXd best_eta = eta_;
    for (double mult : {0.01, 0.1, 1.0, 10.0}) {
      VectorXd e = eta_;
      for (Index j = 0; j < h_; ++j)
        if (hypers_[static_cast<std::size_t>(j)].magnitude)
          e(j) = clamp(mult * scale, hypers_[static_cast<std::size_t>(j)].lower, hypers_[static_cast<std::size_t>(j)].upper);
      try {
        const double v = ml_->evaluate(e, sigma2_, false).value;
        if (v < best) best = v, best_eta = e;
      } catch (const bayesid::NumericalError&) {
      }
    }
    if (!std::isfinite(best))
      throw bayesid::NumericalError("the marginal likelihood could not be evaluated on the initial samples", "online");
    eta_ = best_eta;
    // The initial fit moves every hyperparameter (also with hyper=scale: β is fixed there).
    const std::vector<Index> saved = free_;
    const Index saved_d = d_;
    const VectorXd saved_lo = lower_, saved_hi = upper_;
    free_.clear();
    for (Index j = 0; j < h_; ++j) free_.push_back(j);
    d_ = h_;
    lower_.resize(d_);
    upper_.resize(d_);
    for (Index j = 0; j < h_; ++j) lower_(j) = hypers_[static_cast<std::size_t>(j)].lower, upper_(j) = hypers_[static_cast<std::size_t>(j)].upper;
    const Forget forget = o_.forget;
    if (forget == Forget::estimate) o_.forget = Forget::ff;  // γ fixed (at its start) during the fit
    double f0 = 0;
    init_iterations_ = converge(f0);
    o_.forget = forget;
    free_ = saved;
    d_ = saved_d;
    lower_ = saved_lo;
    upper_ = saved_hi;
    has_prev_ = false;
    tau_ = 0.5;
    last_value_ = f0;
    posterior_mean(theta_);
    initialised_ = true;
    init_seconds_ = bayesid::seconds_since(start);  // not in cumulative_seconds: that counts the updates
    ws.diagnostics["online_init"] = {{"samples", end}, {"iterations", init_iterations_}};
    if (init_iterations_ >= o_.max_iterations)
      ws.warn(fmt::format("online: the initial fit stopped at max_iterations = {} before the relative change of η fell "
                          "below tol = {:g}; the updates start from there (raise max_iterations, or tol)",
                          o_.max_iterations, o_.tol));
  }

  nlohmann::json update(bayesid::Workspace& ws, Index end, bool partial) {
    const auto start = std::chrono::steady_clock::now();
    const Index first = k_;
    const long evaluations_before = evaluations_;
    add_rows(first, end);
    forget_slots();
    k_ = end;
    eta_before_ = eta_;
    const VectorXd& eta_before = eta_before_;
    const double gamma_before = gamma_;
    double step = 0.0;
    bool accepted = true;
    try {
      sigma2_ = noise_variance(S_);
      switch (o_.update) {
        case Update::em:
        case Update::em1:
        case Update::em2:
          em_step(o_.update);
          step = 1.0;
          evaluate(*ml_, S_, eta_, false);
          last_value_ = ev_.value;
          break;
        case Update::opt: {
          double f0 = 0;
          if (converge(f0) >= o_.max_iterations) ++opt_unconverged_;
          last_value_ = f0;
          step = 1.0;
          break;
        }
        default: {
          VectorXd &z = z_, &g = g_, &v = v_;
          z_into(z);
          double f0 = objective(z, &g, &v);
          step = gradient_step(z, f0, g, v, o_.update);
          accept(z);
          last_value_ = f0;
        }
      }
      posterior_mean(theta_new_);
      if (!theta_new_.allFinite() || !eta_.allFinite() || !std::isfinite(sigma2_))
        throw bayesid::NumericalError("a non-finite estimate", "online");
      theta_.swap(theta_new_);
    } catch (const bayesid::NumericalError& e) {
      // Rejected: the previous η (and γ) stay; θ from them on the new statistics when it can be.
      accepted = false;
      ++rejected_;
      eta_ = eta_before;
      if (gamma_ != gamma_before) gamma_ = gamma_before;
      has_prev_ = false;
      if (!std::isfinite(sigma2_) || !(sigma2_ > 0)) sigma2_ = last_sigma2_;
      try {
        const VectorXd theta = ml_->posterior(eta_, sigma2_, false).mean;
        if (theta.allFinite()) theta_ = theta;
      } catch (const bayesid::NumericalError&) {
      }
      ws.warn(fmt::format("online: the update at k = {} failed ({}); the step was rejected and the previous "
                          "hyperparameters kept",
                          end, e.what()));
    }
    last_sigma2_ = sigma2_;
    const double seconds = bayesid::seconds_since(start);
    cumulative_ += seconds;
    nlohmann::json& u = record(ws, end, seconds, partial);  // the result's entry: the printed line is the same
    u["step"] = step;
    u["evaluations"] = evaluations_ - evaluations_before;
    if (!accepted) u["rejected"] = true;
    return u;
  }

  nlohmann::json& record(bayesid::Workspace& ws, Index k, double seconds, bool partial) {
    nlohmann::json eta = nlohmann::json::object();
    for (Index j = 0; j < h_; ++j) eta[hypers_[static_cast<std::size_t>(j)].name] = eta_(j) * ws.hyper_factor(j);
    const double out_scale = ws.scaling.output;
    nlohmann::json u = {{"k", k},
                        {"eta", eta},
                        {"sigma2", sigma2_ * out_scale * out_scale},
                        {"seconds", seconds},
                        {"cumulative_seconds", cumulative_}};
    if (o_.forget == Forget::ff || o_.forget == Forget::estimate) u["gamma"] = gamma_;
    if (partial) u["partial"] = true;
    if (k == k_ && updates_.empty()) u["init"] = true;
    if (const Eigen::MatrixXd* g = ws.truth_at(k)) {  // both in the stages' units
      const MatrixXd ghat = model_.impulse_response(theta_, buffer_, g->rows());
      if (g->cols() == ghat.cols()) {
        double fit = 0;
        for (Index i = 0; i < g->cols(); ++i) fit += bayesid::impulse_fit(g->col(i), ghat.col(i));
        u["fit"] = fit / static_cast<double>(g->cols());
      }
    }
    updates_.push_back(std::move(u));
    return updates_.back();
  }

  Options o_;  // a copy: the initial fit switches `forget` while it runs
  const bayesid::Model& model_;
  Dataset buffer_;
  Index origin_ = 0;  // buffer_ row j is sample origin_ + j
  Index k_ = 0;       // samples in the statistics
  Index window_lo_ = 0;
  Index c_ = 0, h_ = 0, d_ = 0, history_ = -1;
  bayesid::Prior prior_;
  std::vector<bayesid::Hyper> hypers_;
  std::vector<Index> free_;
  VectorXd lower_, upper_;
  Stats S_, dS_, trial_;
  double age_sum_ = 0;  // Σ (k − t) over the rows (estimate: log det Γ = age_sum_ log γ)
  std::unique_ptr<bayesid::MarginalLikelihood> ml_, ml_trial_;
  // The points of the last fast evaluations with and without a gradient, and their α.
  struct Slot {
    VectorXd eta, mean;
    double sigma2 = 0;
    const Stats* stats = nullptr;
    bool valid = false;
  };
  Slot slots_[2];
  VectorXd e_, theta_new_;
  Evidence ev_;
  MatrixXd G_;     // noise_variance's Cholesky factor of R
  MatrixXd w_ls_;  // and L⁻¹r
  VectorXd theta_;
  VectorXd eta_;
  double sigma2_ = 1.0, last_sigma2_ = 1.0, gamma_ = 1.0, last_value_ = 0.0;
  // step memory
  bool has_prev_ = false, bfgs_scaled_ = false;
  VectorXd z_prev_, g_prev_;
  // scratch of a step (members: sized once, no allocation per update)
  VectorXd z_, g_, v_, r_, w_, direction_, dvec_, z_old_, g_old_, target_, delta_, trial_z_, eta_before_, before_, probe_z_, probe_g_;
  MatrixXd B_;
  double tau_ = 0.5, alpha0_ = 1.0;
  // EM scratch
  bayesid::TridiagonalInverse tri_;
  MatrixXd K_, em_M_, em_mean_, em_Linv_;
  Moments mom_;
  bool initialised_ = false;
  int init_iterations_ = 0;
  long rejected_ = 0;
  long opt_unconverged_ = 0;  // update=opt: updates whose SGP stopped at max_iterations
  long evaluations_ = 0;  // evidence evaluations (with or without gradient) in all
  double cumulative_ = 0, init_seconds_ = 0;
  nlohmann::json updates_;
};

class OnlineStage final : public bayesid::Stage {
 public:
  OnlineStage(Options o, bayesid::Config config) : o_(std::move(o)), config_(std::move(config)) {}

  void check(const bayesid::Model& model, const Dataset& shape) const override {
    const Index need = model.min_samples(shape);
    if (o_.init < need)
      config_.fail("init", fmt::format("init = {} is too small for the model: it needs at least {} samples", o_.init, need));
    if (o_.forget == Forget::window) {
      const Index h = std::max<Index>(model.history(shape), 0);
      const Index wmin = std::max(need, h + 1);
      if (o_.window < wmin)
        config_.fail("window", fmt::format("window = {} is shorter than the model: it needs at least {} samples",
                                           o_.window, wmin));
    }
  }

  void run(bayesid::Workspace& ws) const override {
    // The whole record as one stream: the same code as `bayesid online`.
    const Dataset& data = ws.data();
    if (data.samples() < o_.init)
      throw bayesid::DataError(fmt::format("online(init={}) needs at least {} samples; the record has {}", o_.init,
                                           o_.init, data.samples()),
                               data.source);
    auto s = stream(ws);
    s->push(ws, data.output(ws.output()));
    s->finish(ws);
  }

  std::unique_ptr<bayesid::StageStream> stream(bayesid::Workspace& ws) const override {
    check(ws.model(), ws.data());
    return std::make_unique<OnlineStream>(o_, ws);
  }

 private:
  Options o_;
  bayesid::Config config_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "online",
                "online Empirical Bayes: a one-step hyperparameter update per chunk (thesis ch. 4, Algorithm 2)");
  schema.describe(
      "Fits the first `init` samples to convergence (SGP), then after every `every` samples updates the "
      "sufficient statistics (O(T·n) for FIR) and takes one step on −2 log p(Y | η): update=sgp (scaled gradient "
      "projection, Algorithms 3–5), bb (Barzilai–Borwein, D = I), bfgs (Algorithm 6), em (one E and M step, "
      "Algorithm 7), em1/em2 (the λ updates of §4.2.3, hyper=scale), opt (SGP to convergence, the OPT reference). "
      "hyper=scale moves only the scale hyperparameters (λ). forget: none; ff (fixed factor `gamma`, weighted rows, "
      "eq. 4.42–4.45, Algorithm 8); estimate (γ a hyperparameter from `gamma`, noise variance σ²/γ^{k−t}, "
      "eq. 4.50–4.53, Algorithm 9); window (the last `window` rows, Algorithm 10). The result has 'updates' (k, "
      "eta, sigma2, fit against the truth in force at k, seconds, cumulative_seconds, step, evaluations; gamma with "
      "ff/estimate) and 'online' (the run's settings and counts: updates, rejected, with opt unconverged — the "
      "updates whose SGP stopped at max_iterations, also said in a warning). Streams from `bayesid online`; over a "
      "file (`bayesid fit`) the record is one stream.");
  schema.add(param::integer("every", "chunk length T: samples between updates").def(10).in(Range::closed(1, 1000000)));
  schema.add(param::integer("init", "samples of the initial fit to convergence").def(300).in(Range::closed(1, 100000000)));
  schema.add(param::enumeration("update", {"sgp", "bb", "bfgs", "em", "em1", "em2", "opt"},
                                "the step per chunk: sgp, bb, bfgs, em, em1, em2 (hyper=scale), opt")
                 .def_spec("sgp"));
  schema.add(param::enumeration("hyper", {"all", "scale"}, "which hyperparameters move: all, or scale (λ only)")
                 .def_spec("all"));
  schema.add(param::enumeration("forget", {"none", "ff", "estimate", "window"},
                                "forgetting: none, ff (fixed gamma), estimate (gamma estimated from `gamma`), window")
                 .def_spec("none"));
  schema.add(param::real("gamma", "forgetting factor for ff, or the start of the estimated one (default 0.998 for ff, "
                                  "0.995 for estimate)")
                 .in(Range{0.0, 1.0, true, false})
                 .opt());
  schema.add(param::integer("window", "window length N_w for forget=window").def(800).in(Range::closed(1, 100000000)));
  schema.add(param::real("tol", "update=opt and the initial fit: stop at this relative change of η").def(1e-9).in(
      Range::above(0.0)));
  schema.add(param::integer("max_iterations", "update=opt and the initial fit: at most this many SGP iterations")
                 .def(500)
                 .in(Range::closed(1, 1000000)));
  schema.add(param::boolean("reuse", "keep the factorisations of a step's evaluations for θ (false: θ and every "
                                     "evaluation through the framework's MarginalLikelihood afresh, the reference "
                                     "path; the same numbers, slower)")
                 .def(true));
  schema.need("model").provide("hyperparameters").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    Options o;
    o.every = c.integer("every");
    o.init = c.integer("init");
    o.update_name = c.string("update");
    const std::string u = o.update_name;
    o.update = u == "sgp" ? Update::sgp : u == "bb" ? Update::bb : u == "bfgs" ? Update::bfgs : u == "em" ? Update::em
             : u == "em1" ? Update::em1 : u == "em2" ? Update::em2 : Update::opt;
    o.scale_only = c.string("hyper") == "scale";
    o.forget_name = c.string("forget");
    const std::string f = o.forget_name;
    o.forget = f == "ff" ? Forget::ff : f == "estimate" ? Forget::estimate : f == "window" ? Forget::window : Forget::none;
    if (c.has("gamma")) {
      if (o.forget != Forget::ff && o.forget != Forget::estimate)
        c.fail("gamma", "gamma is the forgetting factor of forget=ff or forget=estimate");
      o.gamma = c.real("gamma");
    } else {
      o.gamma = o.forget == Forget::estimate ? 0.995 : 0.998;
    }
    if (o.forget == Forget::estimate && o.gamma < kGammaLower)
      c.fail("gamma", fmt::format("forget=estimate starts γ at gamma={:g}, outside the box [{:g}, 1] of the estimated "
                                  "forgetting factor",
                                  o.gamma, kGammaLower));
    if (o.forget == Forget::ff || o.forget == Forget::estimate) {
      // The statistics scale by γ^m for a block of m rows (the initial fit's, then each chunk's):
      // a factor below the smallest double would erase them.
      const double rows = static_cast<double>(std::max(o.every, o.init));
      if (rows * std::log(o.gamma) < std::log(std::numeric_limits<double>::min()))
        c.fail("gamma", fmt::format("gamma={:g} weighs the statistics by γ^{:g} ≈ 1e{:.0f} over a block of {:g} rows "
                                    "(max of every and init), below the smallest double: choose γ nearer 1",
                                    o.gamma, rows, rows * std::log10(o.gamma), rows));
    }
    o.window = c.integer("window");
    o.tol = c.real("tol");
    o.max_iterations = static_cast<int>(c.integer("max_iterations"));
    o.reuse = c.boolean("reuse");
    if ((o.update == Update::em1 || o.update == Update::em2) && !o.scale_only)
      c.fail("update", "em1 and em2 update λ only (§4.2.3): add hyper=scale");
    if (o.update != Update::sgp && o.update != Update::bb && o.update != Update::bfgs && o.update != Update::opt &&
        o.forget == Forget::estimate)
      c.fail("forget", "an estimated forgetting factor needs a gradient step: update=sgp, bb, bfgs or opt");
    return std::make_unique<OnlineStage>(std::move(o), c);
  });
}

}  // namespace

BAYESID_PLUGIN("online", "0.1.0", register_components)
