// Validation-set tuning of the hyperparameters (thesis §6.3.3, eq. 6.56; Camoriano et al.
// 2016; the hold-out validation of §2.4.3): the record's first `train` fraction of samples
// is the training set, the rest the validation set; for every η of a grid Ω the model is
// estimated on the training set — θ̂(η) the posterior mean (2.46) — and
// η̂ = argmin_{η ∈ Ω} MSE(η), the mean squared prediction error on the validation set.
// The stage leaves η̂ and σ̂² for `eb`, as `ml` does: NP-VS is `rff(d=200) | vs | eb`.
//
// σ² is not a grid coordinate: θ̂ depends on σ² and the variances of θ only through
// their ratios (the posterior mean is unchanged when σ² and every λ scale together), so
// σ² is the training set's least-squares estimate (Remark 2.4.1, as `ml`'s sigma2=ls) and
// the variance axes span the ratios. Without least squares (fewer training rows than
// coefficients) σ² is ȳ²/10, said in a warning.
//
// The validation rows keep their true past: their statistics are the record's minus the
// training rows' (a FIR's first validation regressors hold training samples, not zeros).
// Everything is done on sufficient statistics: with the validation set's R, r, yᵀy and
// (for a prior mean Ψβ) its cross products, the validation error of output k is
//   ‖y − Ψβ − Φθ‖² = yᵀy − 2rᵀθ + θᵀRθ − 2βᵀΨᵀy + 2βᵀ(ΦᵀΨ)ᵀθ + βᵀΨᵀΨβ,
// so a grid point costs one c×c factorisation (the posterior mean on the training
// statistics) and O(c²), not a pass over the rows. Statistics are rebuilt only when a
// hyperparameter that enters the regressors changes (the random features' τ: found from
// Model::statistics_at's ∂Stats/∂η), once per distinct value of those.
//
// The grid: `points` values per coordinate. A variance of θ (Hyper::magnitude: λ, ρ², γ²)
// log-spaced over [s/span, s·span], s = ȳ²N / tr(K₁R) over its blocks (K₁ the prior at unit
// variance): the scale at which the prior's output variance matches the data's (ȳ² the
// training outputs' mean square); a log hyperparameter (τ) over
// [initial/span, initial·span] inside its box; a bounded one (β of TC) at interior points
// of its box. A hyperparameter without a range (a mean's π: SP, thesis footnote 4) cannot
// be gridded: a spec error naming it (use ml, or rbd=ls for SP2-VS).
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <limits>
#include <map>

namespace {

using bayesid::Dataset;
using bayesid::Stats;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// Σ_k ‖y_k − Ψ_kβ − Φθ_k‖² over the outputs of `v` (θ stacks θ_1..θ_m).
double validation_sse(const Stats& v, const VectorXd& theta, const VectorXd& beta) {
  const Index c = v.dim(), m = v.outputs(), p = v.mean_dim();
  double sse = 0;
  for (Index k = 0; k < m; ++k) {
    const auto th = theta.segment(k * c, c);
    double e = v.yy_of(k) - 2.0 * v.r_of(k).dot(th) + th.dot(v.R * th);
    if (p > 0) {
      const auto cross = v.mean_cross.middleCols(k * p, p);  // ΦᵀΨ_k
      const auto gram = v.mean_gram.middleCols(k * p, p);    // Ψ_kᵀΨ_k
      e += -2.0 * beta.dot(v.mean_rhs.col(k)) + 2.0 * beta.dot(cross.transpose() * th) + beta.dot(gram * beta);
    }
    sse += e;
  }
  return sse;
}

// The statistics of the rows of `whole` that are not in `head` (its first rows): for a
// causal model the validation rows keep their true past (a FIR's first lags are the
// training samples, not zeros), as Pipeline's --split validation does.
Stats rows_after(const Stats& whole, const Stats& head) {
  Stats s = whole;
  s.R -= head.R;
  s.r -= head.r;
  s.yy -= head.yy;
  s.n -= head.n;
  s.logdet_w -= head.logdet_w;
  s.r_more -= head.r_more;
  s.yy_more -= head.yy_more;
  s.mean_cross -= head.mean_cross;
  s.mean_gram -= head.mean_gram;
  s.mean_rhs -= head.mean_rhs;
  return s;
}

std::vector<double> log_axis(double lo, double hi, int points) {
  std::vector<double> a;
  if (points == 1) return {std::sqrt(lo * hi)};
  for (int i = 0; i < points; ++i) a.push_back(lo * std::pow(hi / lo, static_cast<double>(i) / (points - 1)));
  return a;
}

class VsStage final : public bayesid::Stage {
 public:
  VsStage(double train, int points, double span, long max_points, long samples, bayesid::Config config)
      : train_(train),
        points_(points),
        span_(span),
        max_points_(max_points),
        samples_(samples),
        config_(std::move(config)) {}

  void check(const bayesid::Model& model, const Dataset& shape) const override {
    // The grid's shape needs only the prior (no rows): a hyperparameter that cannot be
    // gridded, or a grid beyond max_points, is an error before any work.
    bayesid::Prior prior;
    try {
      prior = model.prior(shape);
    } catch (const bayesid::DataError&) {
      return;  // a prior that needs the data (rff(rbd=ls)'s least squares): checked when the stage runs
    } catch (const bayesid::NumericalError&) {
      return;
    }
    double total = 1;
    for (const auto& hy : prior.hyperparameters()) {
      if (!griddable(hy))
        config_.fail("", fmt::format("vs cannot grid the hyperparameter '{}': it has no range (a mean's "
                                     "coefficient); tune it with ml, or estimate the mean by least squares first "
                                     "(rff(…, rbd=ls): SP2-VS)",
                                     hy.name));
      total *= points_;
    }
    if (total > static_cast<double>(max_points_))
      config_.fail("points", fmt::format("vs: {} hyperparameters at {} points each is a grid of {:.3g} points, more "
                                         "than max_points = {}: fewer points, or ml",
                                         prior.hyper_count(), points_, total, max_points_));
  }

  void run(bayesid::Workspace& ws) const override {
    const auto start_time = std::chrono::steady_clock::now();
    const bayesid::Model& model = ws.model();
    const Dataset& record = ws.data();
    if (samples_ > record.samples())
      throw bayesid::DataError(fmt::format("vs(samples={}) tunes on the first {} samples; the record has {}", samples_,
                                           samples_, record.samples()),
                               record.source);
    // samples=K: the split of the first K samples (the later stages see the whole record).
    const Dataset head = samples_ > 0 ? record.slice(0, samples_) : Dataset();
    const Dataset& data = samples_ > 0 ? head : record;
    check(model, data);
    const Index N = data.samples(), n_train = static_cast<Index>(std::floor(train_ * static_cast<double>(N)));
    const Index n_valid = N - n_train;
    const Index need = model.min_samples(data);
    if (n_train < need || n_valid < 1)
      throw bayesid::DataError(fmt::format("vs(train={}) splits the {} samples into {} for training and {} for "
                                           "validation; the model needs at least {} to train and validation at "
                                           "least 1",
                                           train_, N, n_train, n_valid, need),
                               data.source);
    const Dataset training = data.slice(0, n_train);
    const bayesid::Prior prior = model.prior(training);
    const auto hypers = prior.hyperparameters();
    const Index h = static_cast<Index>(hypers.size());
    const Index out = ws.output();

    // Which hyperparameters enter the regressors (∂Stats/∂η_j ≠ 0): statistics per value.
    const VectorXd eta0 = prior.initial();
    std::vector<Stats> derivatives;
    const bool moving = model.regressors_depend_on_hyperparameters();
    Stats train0 = moving ? model.statistics_at(training, out, eta0, &derivatives) : model.statistics(training, out);
    std::vector<bool> in_phi(static_cast<std::size_t>(h), false);
    for (Index j = 0; j < h && j < static_cast<Index>(derivatives.size()); ++j) {
      const Stats& dj = derivatives[static_cast<std::size_t>(j)];
      in_phi[static_cast<std::size_t>(j)] = dj.R.size() > 0 && dj.R.norm() > 0;
    }

    // The axes.
    const Index m = train0.outputs();
    double y2 = 0;  // the training outputs' mean square
    for (Index k = 0; k < m; ++k) y2 += train0.yy_of(k);
    y2 /= std::max(1.0, train0.n * static_cast<double>(m));
    if (!(y2 > 0) || !std::isfinite(y2)) y2 = 1.0;
    std::vector<std::vector<double>> axes(static_cast<std::size_t>(h));
    std::vector<bool> spanned(static_cast<std::size_t>(h), true);  // an axis of span^±1, or the box's interior
    for (Index j = 0; j < h; ++j) {
      const auto& hy = hypers[static_cast<std::size_t>(j)];
      std::vector<double> axis;
      if (hy.magnitude) {
        const double s = magnitude_scale(prior, hypers, j, train0, y2);
        axis = log_axis(s / span_, s * span_, points_);
      } else if (hy.log && hy.lower > 0) {
        axis = log_axis(std::max(hy.initial / span_, hy.lower), std::min(hy.initial * span_, hy.upper), points_);
      } else {
        spanned[static_cast<std::size_t>(j)] = false;
        for (int i = 0; i < points_; ++i) axis.push_back(hy.lower + (hy.upper - hy.lower) * (i + 0.5) / points_);
      }
      for (double& x : axis) x = std::clamp(x, hy.lower, hy.upper);
      axes[static_cast<std::size_t>(j)] = axis;
    }
    double sigma2 = y2 / 10.0;
    try {
      const bayesid::LeastSquares ls = bayesid::least_squares(train0);
      if (std::isfinite(ls.sigma2) && ls.sigma2 > 0) sigma2 = ls.sigma2;
      else throw bayesid::NumericalError("no residual", "vs");
    } catch (const bayesid::NumericalError&) {
      ws.warn(fmt::format("vs: least squares is not available on the {} training samples (σ² of the grid: ȳ²/10 = {:.4g})",
                          n_train, y2 / 10.0 * ws.scaling.output * ws.scaling.output));
    }

    // Walk the grid in odometer order with the regressor coordinates outermost, so that
    // the statistics are rebuilt once per distinct value of them.
    std::vector<Index> order;
    for (Index j = 0; j < h; ++j)
      if (!in_phi[static_cast<std::size_t>(j)]) order.push_back(j);
    for (Index j = 0; j < h; ++j)
      if (in_phi[static_cast<std::size_t>(j)]) order.push_back(j);
    std::vector<std::size_t> at(static_cast<std::size_t>(h), 0);
    std::size_t total = 1;
    for (const auto& a : axes) total *= a.size();

    Stats train = train0, valid;
    VectorXd phi_key;  // the values of the regressor coordinates the statistics are at
    bool have_stats = false;
    double best_mse = std::numeric_limits<double>::infinity();
    VectorXd best_eta;
    long failed = 0, rebuilt = 0;
    nlohmann::json table = nlohmann::json::array();
    VectorXd eta(h), beta;
    bayesid::MarginalLikelihood ml(train, prior);  // reads `train` as it is rebuilt in place
    for (std::size_t point = 0; point < total; ++point) {
      for (Index j = 0; j < h; ++j) eta(j) = axes[static_cast<std::size_t>(j)][at[static_cast<std::size_t>(j)]];
      VectorXd key(h);
      for (Index j = 0; j < h; ++j) key(j) = in_phi[static_cast<std::size_t>(j)] ? eta(j) : 0.0;
      if (!have_stats || key != phi_key) {
        if (moving) train = model.statistics_at(training, out, eta, nullptr);
        valid = rows_after(moving ? model.statistics_at(data, out, eta, nullptr) : model.statistics(data, out), train);
        phi_key = key;
        have_stats = true;
        ++rebuilt;
      }
      if (prior.mean_dim() > 0) prior.mean(eta, beta, nullptr);
      double mse = std::numeric_limits<double>::quiet_NaN();
      try {
        const VectorXd theta = ml.posterior(eta, sigma2, false).mean;
        mse = validation_sse(valid, theta, beta) / (valid.n * static_cast<double>(m));
      } catch (const bayesid::NumericalError&) {
      }
      if (!std::isfinite(mse)) {
        ++failed;
      } else if (mse < best_mse) {
        best_mse = mse;
        best_eta = eta;
      }
      if (total <= kTableLimit) {
        nlohmann::json row = nlohmann::json::object();
        for (Index j = 0; j < h; ++j) row[hypers[static_cast<std::size_t>(j)].name] = eta(j) * ws.hyper_factor(j);
        row["mse"] = std::isfinite(mse) ? nlohmann::json(mse * ws.scaling.output * ws.scaling.output) : nullptr;
        table.push_back(row);
      }
      // Next grid point (odometer over `order`: the regressor coordinates change slowest).
      for (const Index j : order) {
        auto& a = at[static_cast<std::size_t>(j)];
        if (++a < axes[static_cast<std::size_t>(j)].size()) break;
        a = 0;
      }
    }
    if (!std::isfinite(best_mse))
      throw bayesid::NumericalError("the validation error could not be evaluated at any grid point", "vs");
    ws.eta = best_eta;
    ws.sigma2 = sigma2;
    // A choice at the end of an axis (of 3 or more values) says the validation error may
    // be smaller beyond the grid: said, with the axis in the user's units.
    for (Index j = 0; j < h; ++j) {
      const auto& a = axes[static_cast<std::size_t>(j)];
      if (a.size() < 3) continue;
      const bool low = best_eta(j) == a.front(), high = best_eta(j) == a.back();
      if (!low && !high) continue;
      const auto& hy = hypers[static_cast<std::size_t>(j)];
      const double f = ws.hyper_factor(j);
      const bool at_box = high ? a.back() >= hy.upper : a.front() <= hy.lower;
      const char* hint = !spanned[static_cast<std::size_t>(j)] ? " (the grid spans the box: more vs(points=…) reach closer to its bound)"
                         : at_box ? " (the grid ends at the hyperparameter's bound)"
                                  : " (a wider vs(span=…) reaches further)";
      ws.warn(fmt::format("vs: {} = {:.6g} is the {} value of its grid ({} values over [{:.6g}, {:.6g}]): the "
                          "validation error may be smaller beyond it{}",
                          hy.name, best_eta(j) * f, high ? "largest" : "smallest", a.size(), a.front() * f,
                          a.back() * f, hint));
    }
    const double out2 = ws.scaling.output * ws.scaling.output;
    nlohmann::json axes_json = nlohmann::json::object();
    for (Index j = 0; j < h; ++j) {
      std::vector<double> a = axes[static_cast<std::size_t>(j)];
      for (double& x : a) x *= ws.hyper_factor(j);
      axes_json[hypers[static_cast<std::size_t>(j)].name] = a;
    }
    nlohmann::json info = {{"samples", N},
                           {"train_samples", n_train},
                           {"validation_samples", n_valid},
                           {"grid_points", total},
                           {"failed_points", failed},
                           {"statistics_built", rebuilt},
                           {"validation_mse", best_mse * out2},
                           {"sigma2", sigma2 * out2},
                           {"axes", axes_json}};
    if (total <= kTableLimit) info["table"] = std::move(table);
    ws.diagnostics["vs"] = info;
    // (a shared workspace's result is copied to every output: the joint MSE stays in diagnostics.vs)
    if (ws.output() != bayesid::Model::all_outputs) ws.result["validation_mse"] = best_mse * out2;
    ws.add_time("tuning", bayesid::seconds_since(start_time));
  }

 private:
  static constexpr std::size_t kTableLimit = 2000;  // diagnostics.vs.table up to this many points

  static bool griddable(const bayesid::Hyper& hy) {
    if (hy.magnitude) return true;
    if (hy.log && hy.lower > 0 && std::isfinite(hy.lower)) return true;
    return std::isfinite(hy.lower) && std::isfinite(hy.upper);
  }

  // The value s of a variance hyperparameter at which its blocks' prior output variance
  // equals the outputs' energy: tr(s·K₁ R) = ȳ²N over the group's blocks, K₁ the prior at
  // unit variances (the other hyperparameters at their initial values).
  static double magnitude_scale(const bayesid::Prior& prior, const std::vector<bayesid::Hyper>& hypers, Index j,
                                const Stats& s, double y2) {
    VectorXd unit = prior.initial();
    for (Index i = 0; i < unit.size(); ++i)
      if (hypers[static_cast<std::size_t>(i)].magnitude) unit(i) = 1.0;
    MatrixXd K;
    prior.matrix(unit, K);
    for (std::size_t gi = 0; gi < prior.groups().size(); ++gi) {
      const auto& g = prior.groups()[gi];
      if (j < g.first || j >= g.first + g.count) continue;
      double trace = 0;  // tr(K₁ R) over the group's blocks
      for (const auto& b : prior.blocks())
        if (b.group == static_cast<int>(gi))
          trace += K.block(b.offset, b.offset, b.size, b.size).cwiseProduct(s.R.block(b.offset, b.offset, b.size, b.size)).sum();
      if (trace > 0 && std::isfinite(trace)) return y2 * s.n / trace;
    }
    return 1.0;
  }

  double train_;
  int points_;
  double span_;
  long max_points_;
  long samples_;
  bayesid::Config config_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "vs",
                "tune the hyperparameters on a validation set: η̂ = argmin over a grid of the validation MSE (eq. 6.56)");
  schema.describe(
      "Hold-out validation (thesis §2.4.3, §6.3.3): the first `train` fraction of the samples trains, the rest "
      "validates. For every grid point η the posterior mean θ̂(η) on the training set predicts the "
      "validation set; the point with the least mean squared error is kept for eb (NP-VS: 'rff(d=200) | vs | eb'; "
      "SP2-VS: 'rff(d=200, rbd=ls, robot=…) | vs | eb'). Each coordinate has `points` values: variances of θ "
      "(λ, ρ², γ²) log-spaced over span^±1 around the scale that matches the prior's output variance to the "
      "data's, log hyperparameters (τ) over span^±1 around their initial value, bounded "
      "ones (β) inside their box; σ² is the training set's least-squares estimate (θ̂ depends on the ratios of σ² "
      "and the variances only). A mean's coefficients (SP's π) have no range: an error (use ml). Works on "
      "sufficient statistics (one c×c factorisation per point; statistics rebuilt per value of τ). Reports "
      "'validation_mse'; diagnostics.vs has the split, the axes, and the MSE of every point (up to 2000); "
      "diagnostics.warnings says when the choice is at the end of an axis (the error may be smaller beyond it).");
  schema.add(param::real("train", "fraction of the samples (the first ones) used for training; the rest validates")
                 .def(0.7)
                 .in(Range{0.0, 1.0, true, true}));
  schema.add(param::integer("points", "grid values per hyperparameter").def(7).in(Range::closed(1, 100)));
  schema.add(param::real("span", "each log axis spans [centre/span, centre·span]").def(1000.0).in(Range{1.0, 1e12, false, false}));
  schema.add(param::integer("max_points", "refuse grids with more points than this").def(100000).in(
      Range::closed(1, 100000000)));
  schema.add(param::integer("samples", "split only the first this many samples (0: the whole record); the later "
                                       "stages see the whole record (thesis §6.5's initialisation set)")
                 .def(0)
                 .in(Range::closed(0, 1000000000000)));
  schema.need("model").provide("hyperparameters");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<VsStage>(c.real("train"), static_cast<int>(c.integer("points")), c.real("span"),
                                     static_cast<long>(c.integer("max_points")), static_cast<long>(c.integer("samples")), c);
  });
}

}  // namespace

BAYESID_PLUGIN("vs", "0.1.0", register_components)
