// Empirical Bayes hyperparameter tuning: η̂ = argmin −2 log p(Y | η, σ²) (thesis eq.
// 2.48, 4.7), with σ² either the low-bias least-squares estimate (Remark 2.4.1) or a
// hyperparameter. The objective and its gradient come from the numerical core
// (MarginalLikelihood): nothing in the optimiser loop touches the N data rows.
//
// Multi-start (in the spirit of Chen's rfir): the objective alone is evaluated on a
// small grid — each kernel's suggested values for its shape hyperparameters, and
// multiples of a data-driven scale for its magnitude hyperparameters (Hyper::magnitude)
// — and the gradient optimiser runs only from the best `starts` grid points; a run stops
// where it joins an earlier run's descent (basins.hpp). The best local optimum wins.
//
// Log coordinates (Hyper::log): a hyperparameter with a positive finite lower bound
// (a length-scale ℓ ∈ [1e-3, 1000]) is handed to the optimiser as z = log ℓ on
// [log lo, log hi], with ∂f/∂z = ℓ ∂f/∂ℓ, and a grid `ml` makes for it is geometric.
// (With lower bound 0 — a variance λ — the optimisers' box transforms already search
// log λ, e.g. Ceres' λ = exp(z).)
//
// check=true: before optimising, the gradient of the objective at the best grid point
// is compared with central finite differences (bayesid/testing.hpp); a mismatch is a
// PluginError naming the hyperparameter (usually a kernel's gradient() is wrong).
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <bayesid/testing.hpp>
#include <cctype>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>

#include "basins.hpp"

namespace {

using bayesid::Dataset;
using Eigen::Index;
using Eigen::VectorXd;

class MlStage final : public bayesid::Stage {
 public:
  MlStage(std::shared_ptr<const bayesid::Optimizer> optimizer, std::string optimizer_spec, bool sigma2_hyper,
          int starts, int max_grid, bool check, long samples, bool profile, bool basins)
      : optimizer_(std::move(optimizer)),
        optimizer_spec_(std::move(optimizer_spec)),
        sigma2_hyper_(sigma2_hyper),
        starts_(starts),
        max_grid_(max_grid),
        check_(check),
        samples_(samples),
        profile_(profile),
        basins_(basins) {}

  void run(bayesid::Workspace& ws) const override {
    const auto start_time = std::chrono::steady_clock::now();
    // samples=K: tune on the first K samples only (thesis §6.5: η from the initialisation
    // set, then rls over the record); the later stages see the whole record.
    const bayesid::Model& model = ws.model();
    const Dataset& record = ws.data();
    if (samples_ > record.samples())
      throw bayesid::DataError(fmt::format("ml(samples={}) tunes on the first {} samples; the record has {}", samples_,
                                           samples_, record.samples()),
                               record.source);
    const bool prefix = samples_ > 0 && samples_ < record.samples();
    const Dataset head = prefix ? record.slice(0, samples_) : Dataset();
    const Dataset& data = prefix ? head : record;
    if (prefix && samples_ < model.min_samples(data))
      throw bayesid::DataError(fmt::format("ml(samples={}): the model needs at least {} samples", samples_,
                                           model.min_samples(data)),
                               record.source);
    std::optional<bayesid::Prior> own_prior;
    std::optional<bayesid::Stats> own_stats;
    if (prefix) {
      own_prior = model.prior(data);
      own_stats = model.regressors_depend_on_hyperparameters()
                      ? model.statistics_at(data, ws.output(), own_prior->initial(), nullptr)
                      : model.statistics(data, ws.output());
    }
    const bayesid::Stats& stats = prefix ? *own_stats : ws.stats();
    const bayesid::Prior& prior = prefix ? *own_prior : ws.prior();
    const auto hypers = prior.hyperparameters();
    const Index h = static_cast<Index>(hypers.size());
    const Index d = h + (sigma2_hyper_ ? 1 : 0);

    // Least squares: the noise variance (sigma2=ls) and the data-driven scales.
    bayesid::LeastSquares ls;
    try {
      ls = bayesid::least_squares(stats);
    } catch (const bayesid::NumericalError& e) {
      // No more rows than regressors: the record is too short for sigma2=ls (a data error,
      // like a record shorter than a model's min_samples), not a numerical failure.
      if (!sigma2_hyper_ && stats.n <= static_cast<double>(stats.dim()))
        throw bayesid::DataError(fmt::format("ml(sigma2=ls): {} rows for {} regressors: too few samples for the "
                                             "least-squares noise variance ({}), or sigma2=hyper to estimate it as a "
                                             "hyperparameter",
                                             stats.n, stats.dim(), e.what()),
                                 record.source);
      if (!sigma2_hyper_)
        throw bayesid::NumericalError(fmt::format("{} (with sigma2=hyper the noise variance is estimated as a "
                                                  "hyperparameter instead)",
                                                  e.what()),
                                      "ml");
      ls.theta = VectorXd::Zero(stats.dim());
      ls.sigma2 = stats.yy / std::max(1.0, stats.n);
      ws.warn("ml: least squares is not available (too few rows or an exact fit); σ² starts at yᵀy/N");
    }

    bayesid::Objective objective;
    objective.dim = d;
    objective.lower.resize(d);
    objective.upper.resize(d);
    for (Index j = 0; j < h; ++j) {
      objective.lower(j) = hypers[static_cast<std::size_t>(j)].lower;
      objective.upper(j) = hypers[static_cast<std::size_t>(j)].upper;
    }
    if (sigma2_hyper_) {
      objective.lower(h) = 0.0;
      objective.upper(h) = std::numeric_limits<double>::infinity();
    }
    // Regressors that depend on η (the random features' width τ, plugin API 5): the
    // statistics are rebuilt at each evaluation point (in place, so `ml` keeps reading
    // them) and the gradient gains the part through Φ (MarginalLikelihood::evaluate with
    // the directions ∂Stats/∂η_j).
    const bool moving = model.regressors_depend_on_hyperparameters();
    bayesid::Stats live = stats;
    std::vector<bayesid::Stats> directions;
    bayesid::MarginalLikelihood ml(moving ? live : stats, prior);
    int evaluations = 0;
    bool fast_path = false;
    bayesid::Evidence ev;  // reused: the evaluation allocates nothing after the first call
    // Profiling (profile=true): a mean whose coefficients are a block of η (SP's and SPK's π,
    // Prior::set_mean_from_hyperparameters) enters the value quadratically, so its minimum over
    // that block is closed-form (MarginalLikelihood::profile_mean: β̂ = G⁻¹g, thesis eq.
    // 6.45, or the posterior mean under SPK's prior on π). The optimiser then sees only the
    // other hyperparameters, and the value it minimises is the profile likelihood (6.46), whose
    // gradient is the joint one's at β̂ (∂value/∂β = 0 there). x is the full point; with
    // `profile` its β block is replaced by β̂ at x's other entries.
    const Index mean_first = prior.mean_offset(), mean_count = prior.mean_dim();
    const bool profiled = profile_ && mean_first >= 0 && mean_count > 0;
    VectorXd beta_hat;
    bayesid::RowDirections rows;
    bool rows_offered = true;  // until the model says it does not
    // The regressors move with some hyperparameters only (rff: τ and the FVA/FSF filter, not
    // ρ², γ², π or σ²), and the optimiser often changes only the others: ρ² along a line
    // search, everything once τ is held at its bound, the profiled π, the grid's points that
    // share a τ. The statistics (and rows, or ∂Stats) last built are kept with the point they
    // were built at and reused where the moving hyperparameters are the same, bit for bit.
    // Which ones move is learnt from the first rows or directions (0 × 0 where Φ does not
    // move with η_j); until then every entry counts.
    struct Held {
      std::vector<bool> moves;  // empty: not known yet (every entry counts)
      std::optional<VectorXd> at;  // where `live` was built
      bool rows = false, directions = false;  // `rows` / `directions` were built with it
      [[nodiscard]] bool holds(const VectorXd& x) const {
        if (!at) return false;
        for (Index j = 0; j < at->size(); ++j)
          if ((moves.empty() || moves[static_cast<std::size_t>(j)]) && (*at)(j) != x(j)) return false;
        return true;
      }
      // `live` rebuilt at eta, with the rows or the directions or neither; `moving(j)`: whether
      // they say Φ moves with η_j (learnt once).
      void built(const VectorXd& eta, bool with_rows, bool with_directions,
                 const std::function<bool(std::size_t)>& moving) {
        if (moves.empty() && (with_rows || with_directions))
          for (Index j = 0; j < eta.size(); ++j) moves.push_back(moving(static_cast<std::size_t>(j)));
        at = eta;
        rows = with_rows;
        directions = with_directions;
      }
    } held;
    const auto evaluate_at = [&](VectorXd& x, VectorXd* gradient, bool profile) {
      ++evaluations;
      const double sigma2 = sigma2_hyper_ ? x(h) : ls.sigma2;
      // The statistics at x (a mean's coefficients do not move the regressors, so they are
      // also those at x with β̂ in place). The gradient through Φ: from the rows when the model
      // gives them (Model::rows_at, API 13: one N × c × c product for τ and every filter
      // coefficient together), else from ∂Stats/∂η_j.
      // (The first evaluation asks for rows even without a gradient: they say which η_j move Φ.)
      bool by_rows = false;
      if (moving) {
        if (rows_offered && (gradient || held.moves.empty()) && !(held.rows && held.holds(x))) {
          rows_offered = model.rows_at(data, ws.output(), x.head(h), live, rows);
          if (rows_offered)
            held.built(x.head(h), true, false,
                       [&](std::size_t j) { return rows.dphi.size() > j && rows.dphi[j].size() > 0; });
        }
        by_rows = gradient && rows_offered && held.rows && held.holds(x);
        if (gradient && !by_rows && !(held.directions && held.holds(x))) {
          live = model.statistics_at(data, ws.output(), x.head(h), &directions);
          held.built(x.head(h), false, true,
                     [&](std::size_t j) { return directions.size() > j && directions[j].dim() > 0; });
        } else if (!gradient && !held.holds(x)) {
          live = model.statistics_at(data, ws.output(), x.head(h), nullptr);
          held.built(x.head(h), false, false, [](std::size_t) { return true; });
        }
      }
      if (profile) {
        ml.profile_mean(x.head(h), sigma2, beta_hat);
        x.segment(mean_first, mean_count) = beta_hat;
      }
      if (by_rows) ml.evaluate(x.head(h), sigma2, rows, ev);
      else if (moving && gradient) ml.evaluate(x.head(h), sigma2, directions, ev);
      else ml.evaluate(x.head(h), sigma2, gradient != nullptr, ev);
      fast_path = ev.fast_path;
      if (gradient) {
        gradient->resize(d);
        gradient->head(h) = ev.d_eta;
        if (sigma2_hyper_) (*gradient)(h) = ev.d_sigma2;
      }
      return ev.value;
    };
    objective.evaluate = [&](const VectorXd& x, VectorXd* gradient) {
      VectorXd full = x;
      return evaluate_at(full, gradient, false);
    };
    // What the grid, the gradient check and the optimiser see: the coordinates `free` of the
    // full point (all of them unless profiled); the profiled block of a point they hand back
    // is filled in by expand() and a final profile.
    std::vector<Index> free;
    for (Index j = 0; j < d; ++j)
      if (!profiled || j < mean_first || j >= mean_first + mean_count) free.push_back(j);
    const Index df = static_cast<Index>(free.size());
    VectorXd base(d);
    base.head(h) = prior.initial();
    if (sigma2_hyper_) base(h) = ls.sigma2;
    const auto expand = [&](const VectorXd& z) {
      VectorXd x = base;
      for (Index i = 0; i < df; ++i) x(free[static_cast<std::size_t>(i)]) = z(i);
      return x;
    };
    const auto restrict_to_free = [&](const VectorXd& x) {
      VectorXd z(df);
      for (Index i = 0; i < df; ++i) z(i) = x(free[static_cast<std::size_t>(i)]);
      return z;
    };
    bayesid::Objective opt = objective;
    std::vector<std::string> names;  // of opt's coordinates
    for (const Index j : free) names.push_back(j < h ? hypers[static_cast<std::size_t>(j)].name : "sigma2");
    if (profiled) {
      opt.dim = df;
      opt.lower = restrict_to_free(objective.lower);
      opt.upper = restrict_to_free(objective.upper);
      opt.evaluate = [&](const VectorXd& z, VectorXd* gradient) {
        VectorXd x = expand(z), full_gradient;
        const double v = evaluate_at(x, gradient ? &full_gradient : nullptr, true);
        if (gradient) *gradient = restrict_to_free(full_gradient);
        return v;
      };
    }

    // The grid: one axis per coordinate, then (at most max_grid of) their product.
    std::vector<std::vector<double>> full_axes = grid_axes(prior, hypers, ls);
    if (sigma2_hyper_) full_axes.push_back({ls.sigma2});
    std::vector<std::vector<double>> axes;
    for (const Index j : free) axes.push_back(full_axes[static_cast<std::size_t>(j)]);
    std::vector<std::pair<double, VectorXd>> scored;
    for (const VectorXd& x : grid_points(axes, ws.rng())) {
      try {
        const double v = opt.evaluate(x, nullptr);
        if (std::isfinite(v)) scored.emplace_back(v, x);
      } catch (const bayesid::NumericalError&) {
        // a grid point where the evidence cannot be evaluated is simply not a start
      }
    }
    const int grid_evaluations = evaluations;
    if (scored.empty())
      throw bayesid::NumericalError("the marginal likelihood could not be evaluated at any grid point", "ml");
    std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    if (check_) check_gradient(opt, scored.front().second, names);

    // What the optimiser sees: log coordinates z = log x for log hyperparameters with a
    // positive finite lower bound, x itself otherwise.
    std::vector<bool> in_log(static_cast<std::size_t>(df), false);
    for (Index i = 0; i < df; ++i) {
      const Index j = free[static_cast<std::size_t>(i)];
      if (j >= h) continue;
      const auto& hy = hypers[static_cast<std::size_t>(j)];
      in_log[static_cast<std::size_t>(i)] = hy.log && hy.lower > 0 && std::isfinite(hy.lower);
    }
    // exp(log hi) can round above hi: clamp, so that every evaluation stays in the box.
    const auto to_x = [in_log, lo = opt.lower, hi = opt.upper](const VectorXd& z) {
      VectorXd x = z;
      for (Index j = 0; j < z.size(); ++j)
        if (in_log[static_cast<std::size_t>(j)]) x(j) = std::clamp(std::exp(z(j)), lo(j), hi(j));
      return x;
    };
    const auto to_z = [in_log](const VectorXd& x) {
      VectorXd z = x;
      for (Index j = 0; j < x.size(); ++j)
        if (in_log[static_cast<std::size_t>(j)]) z(j) = std::log(x(j));
      return z;
    };
    bayesid::Objective search = opt;
    search.lower = to_z(opt.lower);
    search.upper = to_z(opt.upper);
    search.evaluate = [&opt, &in_log, to_x](const VectorXd& z, VectorXd* gradient) {
      const VectorXd x = to_x(z);
      const double v = opt.evaluate(x, gradient);
      if (gradient)
        for (Index j = 0; j < z.size(); ++j)
          if (in_log[static_cast<std::size_t>(j)]) (*gradient)(j) *= x(j);
      return v;
    };

    // Diagnostics and warnings speak the user's units: the workspace may hold a normalised
    // record (Workspace::scaling), whose −2 log p(Y) differs by 2 n log b and whose η, σ²
    // differ by the hyperparameters' factors.
    const double out_scale = ws.scaling.output;
    const double shift = 2.0 * stats.n * std::log(out_scale);
    // (of opt's coordinates: a run's start omits the profiled block)
    const auto user_point = [&](const VectorXd& x) {
      VectorXd y = x;
      for (Index i = 0; i < df; ++i) {
        const Index j = free[static_cast<std::size_t>(i)];
        y(i) *= j < h ? ws.hyper_factor(j) : out_scale * out_scale;
      }
      return to_json(y);
    };
    nlohmann::json runs = nlohmann::json::array();
    // Runs that end within rounding of each other (1e-9 relative) found the same optimum:
    // the one that reports convergence is kept, not one that ran into its iteration cap in
    // the flat bottom of the valley a hair lower.
    const auto better = [](const bayesid::OptimizeResult& a, const bayesid::OptimizeResult& b) {
      const double tie = 1e-9 * std::max(1.0, std::abs(b.value));
      if (a.converged != b.converged && std::abs(a.value - b.value) <= tie) return a.converged;
      return a.value < b.value;
    };
    std::optional<bayesid::OptimizeResult> best;
    int iterations = 0;
    const std::size_t count = std::min<std::size_t>(static_cast<std::size_t>(starts_), scored.size());
    // The converged runs' descents so far, in the optimiser's coordinates: the points each
    // evaluated that improved on all its earlier ones (its iterates, but for rejected trial
    // points). A later run whose next point comes within 1% of one of them continues that
    // descent (basins.hpp): the objective stops it there, through the optimiser (which
    // rethrows what is not a NumericalError, Objective's contract).
    struct Finished {
      std::size_t run;
      std::vector<VectorXd> descent;
    };
    std::vector<Finished> finished;
    struct Joined {
      std::size_t run;
    };
    std::vector<VectorXd> descent;  // of the run in progress
    double lowest = HUGE_VAL;  // of the run in progress
    int run_evaluations = 0;
    bayesid::Objective watched = search;
    watched.evaluate = [&](const VectorXd& z, VectorXd* gradient) {
      if (basins_)
        for (const Finished& f : finished)
          for (const VectorXd& p : f.descent)
            if (bayesid::ml::near(z, p, search.lower, search.upper, in_log)) throw Joined{f.run};
      ++run_evaluations;
      const double v = search.evaluate(z, gradient);
      if (v < lowest) {
        lowest = v;
        descent.push_back(z);
      }
      return v;
    };
    int joined = 0;
    for (std::size_t i = 0; i < count; ++i) {
      bayesid::OptimizeResult r;
      descent.clear();
      lowest = HUGE_VAL;
      run_evaluations = 0;
      try {
        r = optimizer_->minimize(watched, to_z(scored[i].second));
        r.x = to_x(r.x);
      } catch (const bayesid::NumericalError& e) {
        runs.push_back({{"start", user_point(scored[i].second)}, {"failed", e.what()}});
        continue;
      } catch (const Joined& j) {
        ++joined;
        runs.push_back({{"start", user_point(scored[i].second)},
                        {"start_value", scored[i].first + shift},
                        {"joined", fmt::format("run {}'s descent after {} evaluations: it would go on to that "
                                               "optimum",
                                               j.run + 1, run_evaluations)}});
        continue;
      }
      iterations += r.iterations;
      runs.push_back({{"start", user_point(scored[i].second)},
                      {"start_value", scored[i].first + shift},
                      {"value", r.value + shift},
                      {"iterations", r.iterations},
                      {"converged", r.converged}});
      // Guard against an optimiser that reports a point worse than its start.
      if (!(r.value <= scored[i].first) || !r.x.allFinite()) {
        r.x = scored[i].second;
        r.value = scored[i].first;
      }
      if (r.converged) finished.push_back({i, std::move(descent)});
      if (!best || better(r, *best)) best = r;
    }
    if (!best) throw bayesid::NumericalError("every optimisation run failed", "ml");

    // The full optimum, re-evaluated: the reported evidence belongs to the reported η. The
    // profiled block is β̂ at the others (one more profile, on the statistics at the optimum).
    VectorXd best_x = expand(best->x);
    if (moving && !held.holds(best_x))
      live = model.statistics_at(data, ws.output(), best_x.head(h), nullptr);
    if (profiled) {
      ml.profile_mean(best_x.head(h), sigma2_hyper_ ? best_x(h) : ls.sigma2, beta_hat);
      best_x.segment(mean_first, mean_count) = beta_hat;
    }
    ws.eta = best_x.head(h);
    ws.sigma2 = sigma2_hyper_ ? best_x(h) : ls.sigma2;
    const bayesid::Evidence at = ml.evaluate(*ws.eta, *ws.sigma2, false);
    // With samples=K the value is the prefix's: in diagnostics.ml (user units), not the
    // record's "evidence" (eb, after, gives that).
    if (!prefix) ws.result["evidence"] = at.value;

    // Hyperparameters that end on their bounds. A scale (λ, c) with lower bound 0 has
    // units (those of θ²), so "at 0" is judged relative to the data: its blocks' prior
    // variance K_ii times the information R_ii / σ² they get from the data is negligible,
    // i.e. the posterior of those blocks is pinned to 0 by the prior (the same for y and
    // 10⁴·y). Every other hyperparameter — a kernel's shape (β), and those outside K (the
    // features' τ, FVA/FSF's filter coefficients) — is judged in the optimiser's
    // coordinates: log x for a log hyperparameter, where the box transform flattens toward
    // a bound and the optimiser stops short of it (τ = 999.1 of [0.001, 1000] when the
    // evidence still grows toward the bound): within 1% of b (|log x − log b| ≤ 0.01);
    // otherwise within 2e-6·max(1, |b|) of b (ceres holds a coordinate at a bound where a
    // start on it is moved, 1e-6·max(1, |b|) inside).
    Eigen::MatrixXd K;
    prior.matrix(*ws.eta, K);
    const auto& groups = prior.groups();
    std::vector<double> influence(hypers.size(), -1.0);  // of the scales with lower bound 0
    for (std::size_t gi = 0; gi < groups.size(); ++gi) {
      const auto& g = groups[gi];
      double most = 0;  // max over the group's coefficients of K_ii R_ii / σ²
      for (const auto& b : prior.blocks())
        if (b.group == static_cast<int>(gi))
          most = std::max(most, (K.diagonal().segment(b.offset, b.size).array() *
                                 (moving ? live : stats).R.diagonal().segment(b.offset, b.size).array())
                                        .maxCoeff() /
                                    *ws.sigma2);
      if (prior.has_mean_prior() && &g == &prior.mean_prior_group()) {
        // The mean's prior (SPK's π ~ N(0, γ²I)): K_β,ii times the information Σ_k (Ψ_kᵀWΨ_k)_ii / σ².
        const bayesid::Stats& st = moving ? live : stats;
        Eigen::MatrixXd Kb;
        prior.mean_prior_matrix(*ws.eta, Kb);
        const Index p = prior.mean_dim();
        Eigen::VectorXd info = Eigen::VectorXd::Zero(p);
        for (Index k = 0; k < st.outputs(); ++k) info += st.mean_gram.middleCols(k * p, p).diagonal();
        most = (Kb.diagonal().array() * info.array()).maxCoeff() / *ws.sigma2;
      }
      for (Index j = g.first; j < g.first + g.count; ++j) influence[static_cast<std::size_t>(j)] = most;
    }
    std::vector<std::string> on_bound;
    for (Index j = 0; j < h; ++j) {
      const auto& hy = hypers[static_cast<std::size_t>(j)];
      const double x = (*ws.eta)(j);
      const double factor = ws.hyper_factor(j);  // to the user's units
      if (hy.magnitude && hy.lower == 0.0 && influence[static_cast<std::size_t>(j)] >= 0) {
        const double most = influence[static_cast<std::size_t>(j)];
        if (most <= 1e-6)
          ws.warn(fmt::format("ml: {} is 0 at the optimum ({} = {:.3g}, prior variance × information / σ² = "
                              "{:.3g}): the prior forces that block of θ to zero",
                              hy.name, hy.name, x * factor, most));
        continue;
      }
      const bool logarithmic = in_log[static_cast<std::size_t>(j)];
      const auto near = [&](double bound) {
        if (!std::isfinite(bound)) return false;
        if (logarithmic) return std::abs(std::log(x) - std::log(bound)) <= 1e-2;
        return std::abs(x - bound) <= 2e-6 * std::max(1.0, std::abs(bound));
      };
      if (near(hy.lower) || near(hy.upper))
        on_bound.push_back(fmt::format("{} = {:.6g} is on the boundary of its range [{:.6g}, {:.6g}]", hy.name,
                                       x * factor, hy.lower * factor, hy.upper * factor));
    }
    // One line each, or one line for many (FSF has (k − 1)(M + 1) filter coefficients).
    if (on_bound.size() <= 3) {
      for (const std::string& line : on_bound) ws.warn("ml: " + line);
    } else {
      std::string all;
      for (const std::string& line : on_bound) all += (all.empty() ? "" : "; ") + line;
      ws.warn(fmt::format("ml: {} hyperparameters end on a bound of their range (the optimum may lie beyond): {}",
                          on_bound.size(), all));
    }
    // σ² as a hyperparameter has the bound 0, reached only when the data are fitted exactly
    // (the evidence is unbounded below there); judged relative to the output power yᵀy/N.
    if (sigma2_hyper_ && *ws.sigma2 <= 1e-12 * stats.yy / std::max(1.0, stats.n))
      ws.warn(fmt::format("ml: sigma2 = {:.3g} is 0 at the optimum relative to the output power yᵀy/N = {:.3g}: "
                          "the data are fitted exactly (noise-free?) and the evidence has no minimum",
                          *ws.sigma2 * out_scale * out_scale, stats.yy / std::max(1.0, stats.n) * out_scale * out_scale));
    if (!best->converged) {
      // Out of iterations (OptimizeResult::iteration_limit, API 9): many hyperparameters in a
      // long valley (FSF's), not a bug.
      if (best->iteration_limit)
        ws.warn(fmt::format("ml: the best run did not report convergence ({}): it used the optimizer's iteration "
                            "limit ({} iterations over {} hyperparameters); allow more, e.g. "
                            "ml(optimizer=ceres(max_iterations=1000)), or start nearer (the spec's starting values)",
                            best->message, best->iterations, d));
      else
        ws.warn(fmt::format("ml: the best run did not report convergence ({}); a wrong kernel gradient is a common "
                            "cause: test the model's kernel with `bayesid check kernel SPEC`, or tune with ml(check=true)",
                            best->message));
    }

    // The summary the result format promises at the top of diagnostics, details in diagnostics.ml.
    ws.diagnostics["optimizer"] = optimizer_spec_;
    ws.diagnostics["iterations"] = iterations;
    ws.diagnostics["evaluations"] = evaluations;
    ws.diagnostics["converged"] = best->converged;
    ws.diagnostics["ml"] = {{"optimizer", optimizer_spec_},
                            {"sigma2", sigma2_hyper_ ? "hyper" : "ls"},
                            {"grid_points", grid_evaluations},
                            {"starts", count},
                            {"joined", joined},  // runs stopped on an earlier run's descent (basins=true)
                            {"profiled", profiled ? mean_count : Index{0}},  // coefficients profiled out
                            {"iterations", iterations},
                            {"evaluations", evaluations},
                            {"converged", best->converged},
                            {"message", best->message},
                            {"fast_path", at.fast_path || fast_path},
                            {"ls_rank", ls.rank},
                            {"runs", runs}};
    if (prefix) {
      ws.diagnostics["ml"]["samples"] = samples_;
      ws.diagnostics["ml"]["evidence"] = at.value + shift;
    }
    ws.add_time("tuning", bayesid::seconds_since(start_time));
  }

 private:
  static nlohmann::json to_json(const VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

  // Per hyperparameter: for a magnitude, multiples ({0.01, 0.1, 1, 10} or its grid) of
  // the largest squared LS coefficient of its blocks (the prior variance of the leading
  // coefficients); otherwise the kernel's grid (absolute values), or points inside a
  // finite box (geometric for a log hyperparameter), or its initial value.
  static std::vector<std::vector<double>> grid_axes(const bayesid::Prior& prior, const std::vector<bayesid::Hyper>& hypers,
                                                    const bayesid::LeastSquares& ls) {
    std::vector<std::vector<double>> axes(hypers.size());
    const auto& groups = prior.groups();
    for (std::size_t gi = 0; gi < groups.size(); ++gi) {
      const auto& g = groups[gi];
      double scale = 0;
      for (const auto& b : prior.blocks())
        if (b.group == static_cast<int>(gi))
          scale = std::max(scale, ls.theta.segment(b.offset, b.size).cwiseAbs2().maxCoeff());
      if (!(scale > 0) || !std::isfinite(scale)) scale = 1.0;
      for (Index j = 0; j < g.count; ++j) {
        const auto idx = static_cast<std::size_t>(g.first + j);
        const bayesid::Hyper& hy = hypers[idx];
        std::vector<double> axis;
        if (hy.magnitude) {
          const std::vector<double> multiples = hy.grid.empty() ? std::vector<double>{0.01, 0.1, 1.0, 10.0} : hy.grid;
          for (double m : multiples) axis.push_back(m * scale);
        } else if (!hy.grid.empty()) {
          axis = hy.grid;
        } else if (hy.log && hy.lower > 0 && std::isfinite(hy.lower) && std::isfinite(hy.upper)) {
          for (double q : {0.2, 0.5, 0.8}) axis.push_back(hy.lower * std::pow(hy.upper / hy.lower, q));
        } else if (std::isfinite(hy.lower) && std::isfinite(hy.upper)) {
          for (double q : {0.2, 0.5, 0.8}) axis.push_back(hy.lower + q * (hy.upper - hy.lower));
        } else {
          axis.push_back(hy.initial);
        }
        // Keep the points inside the box.
        for (double& x : axis) x = std::clamp(x, hy.lower, hy.upper);
        std::sort(axis.begin(), axis.end());
        axis.erase(std::unique(axis.begin(), axis.end()), axis.end());
        axes[idx] = axis;
      }
    }
    // Hyperparameters outside K (Prior::add_hyperparameters: a mean's π, the features' τ):
    // their grid, or points inside a finite box, or the initial value.
    for (std::size_t idx = 0; idx < hypers.size(); ++idx) {
      if (!axes[idx].empty()) continue;
      const bayesid::Hyper& hy = hypers[idx];
      std::vector<double> axis = hy.grid;
      if (axis.empty() && !hy.magnitude && hy.log && hy.lower > 0 && std::isfinite(hy.lower) && std::isfinite(hy.upper))
        for (double q : {0.2, 0.5, 0.8}) axis.push_back(hy.lower * std::pow(hy.upper / hy.lower, q));
      if (axis.empty()) axis.push_back(hy.initial);
      for (double& x : axis) x = std::clamp(x, hy.lower, hy.upper);
      std::sort(axis.begin(), axis.end());
      axis.erase(std::unique(axis.begin(), axis.end()), axis.end());
      axes[idx] = axis;
    }
    return axes;
  }

  std::vector<VectorXd> grid_points(const std::vector<std::vector<double>>& axes, std::mt19937_64& rng) const {
    double total = 1;
    for (const auto& a : axes) total *= static_cast<double>(a.size());
    std::vector<VectorXd> points;
    const auto point = [&](auto pick) {
      VectorXd x(static_cast<Index>(axes.size()));
      for (std::size_t j = 0; j < axes.size(); ++j) x(static_cast<Index>(j)) = axes[j][pick(j)];
      return x;
    };
    if (total <= max_grid_) {
      // The full product, in odometer order.
      std::vector<std::size_t> at(axes.size(), 0);
      for (std::size_t n = 0; n < static_cast<std::size_t>(total); ++n) {
        points.push_back(point([&](std::size_t j) { return at[j]; }));
        for (std::size_t j = 0; j < axes.size(); ++j) {
          if (++at[j] < axes[j].size()) break;
          at[j] = 0;
        }
      }
    } else {
      // A seeded random subset of the product (the run's seed is in the result).
      for (int n = 0; n < max_grid_; ++n)
        points.push_back(point([&](std::size_t j) { return static_cast<std::size_t>(rng() % axes[j].size()); }));
    }
    return points;
  }

  // ml(check=true): ∂f/∂η by the core against central finite differences at x.
  void check_gradient(const bayesid::Objective& objective, const VectorXd& x, const std::vector<std::string>& names) const {
    VectorXd analytic;
    const double value = objective.evaluate(x, &analytic);
    const auto f = [&](const VectorXd& p) { return objective.evaluate(p, nullptr); };
    const VectorXd numeric = bayesid::testing::finite_difference(f, x, objective.lower, objective.upper);
    for (Index j = 0; j < x.size(); ++j) {
      const double a = analytic(j), n = numeric(j);
      if (bayesid::testing::close(a, n, bayesid::testing::gradient_tolerance(value, x(j)))) continue;
      const std::string& name = names[static_cast<std::size_t>(j)];
      throw bayesid::PluginError(fmt::format(
          "ml(check=true): the gradient of −2 log p(Y) with respect to {} is {:.6g}, central finite differences give "
          "{:.6g} (at {} = {:.6g}): the kernel's gradient() is probably wrong — test it with `bayesid check kernel SPEC` "
          "(SPEC: the model's kernel, e.g. 'tc')",
          name, a, n, name, x(j)));
    }
  }

  std::shared_ptr<const bayesid::Optimizer> optimizer_;
  std::string optimizer_spec_;
  bool sigma2_hyper_;
  int starts_;
  int max_grid_;
  bool check_;
  long samples_;
  bool profile_;
  bool basins_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "ml", "tune the hyperparameters by maximum marginal likelihood (Empirical Bayes, eq. 2.48)");
  schema.describe(
      "Minimises −2 log p(Y | η, σ²) over the prior's hyperparameter box with the given optimizer, from the "
      "best points of a small grid (multi-start). σ² is the low-bias least-squares estimate (sigma2=ls, N − n "
      "degrees of freedom) or a hyperparameter tuned with η (sigma2=hyper). Reports 'evidence' and 'hyperparameters'; "
      "diagnostics.ml has the grid size, iterations, evaluations, convergence and every run. diagnostics.warnings "
      "says when a hyperparameter that is not a scale ends on a bound of its range (a kernel's β, the features' τ, "
      "FVA/FSF's coefficients; a log one within 1% of it), when a scale is 0 relative to the data (its blocks' "
      "prior variance × information / σ² ≤ 1e-6: the prior forces them to zero), when sigma2=hyper goes to 0 "
      "(an exact fit) and when the best run did not converge.");
  schema.add(param::component("optimizer", Kind::optimizer, "the gradient-based optimiser").def_spec("ceres"));
  schema.add(param::enumeration("sigma2", {"ls", "hyper"},
                                "noise variance: ls = least-squares residual variance; hyper = tuned with η")
                 .def_spec("ls"));
  schema.add(param::integer("starts", "number of local optimisations, from the best grid points").def(2).in(
      Range::closed(1, 100)));
  schema.add(param::boolean("basins", "a run whose next point is within 1% (in every coordinate) of an iterate "
                                      "of an earlier converged run continues that descent and is stopped there "
                                      "(diagnostics.ml.runs says so); false: every run goes to its end")
                 .def(true));
  schema.add(param::integer("grid", "at most this many grid points are evaluated (a seeded random subset beyond)")
                 .def(200)
                 .in(Range::closed(1, 100000)));
  schema.add(param::boolean("check", "compare the evidence gradient with central finite differences at the start "
                                     "(a plugin error naming the hyperparameter when they disagree)")
                 .def(false));
  schema.add(param::integer("samples", "tune on the first this many samples only (0: the whole record); the "
                                       "later stages see the whole record (thesis §6.5: η from the initialisation "
                                       "set, then rls over the stream)")
                 .def(0)
                 .in(Range::closed(0, 1000000000000)));
  schema.add(param::boolean("profile", "a mean whose coefficients are hyperparameters (SP's and SPK's π) is "
                                       "profiled out: at every point its closed-form optimum (the generalised "
                                       "least-squares estimate, eq. 6.45, or SPK's posterior mean) and the optimiser "
                                       "over the rest (the profile likelihood, eq. 6.46); false: every "
                                       "hyperparameter jointly")
                 .def(true));
  schema.need("model").provide("hyperparameters");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<MlStage>(c.make<Optimizer>("optimizer"), c.component("optimizer").canonical(),
                                     c.string("sigma2") == "hyper", static_cast<int>(c.integer("starts")),
                                     static_cast<int>(c.integer("grid")), c.boolean("check"), c.integer("samples"),
                                     c.boolean("profile"), c.boolean("basins"));
  });
}

}  // namespace

BAYESID_PLUGIN("ml", "0.1.0", register_components)
