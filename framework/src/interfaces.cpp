// Key functions of the plugin interfaces (so their vtables live in libbayesid.so)
// and the workspace stages share.
#include "bayesid/interfaces.hpp"
#include "bayesid/error.hpp"

#include <limits>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace bayesid {

Kernel::~Kernel() = default;

bool TridiagonalInverse::representable(double max_magnitude) const {
  const auto bounded = [&](const Eigen::VectorXd& v) {
    return v.allFinite() && (v.size() == 0 || v.cwiseAbs().maxCoeff() <= max_magnitude);
  };
  if (!bounded(diag) || !bounded(sub) || !std::isfinite(logdet) || !bounded(dlogdet)) return false;
  if (diag.size() > 0 && diag.minCoeff() < 1.0 / max_magnitude) return false;
  for (const auto& v : ddiag)
    if (!bounded(v)) return false;
  for (const auto& v : dsub)
    if (!bounded(v)) return false;
  return true;
}
bool Kernel::tridiagonal_inverse(Eigen::Index, const Eigen::VectorXd&, TridiagonalInverse&) const { return false; }
Model::~Model() = default;
Optimizer::~Optimizer() = default;
bool Optimizer::solves_least_squares() const { return false; }
OptimizeResult Optimizer::minimize_least_squares(const LeastSquaresObjective&, const Eigen::VectorXd&) const {
  throw PluginError("this optimizer does not solve least-squares problems (use optimizer=ceres)");
}
OutputErrorModel::~OutputErrorModel() = default;
Sampler::~Sampler() = default;
Stage::~Stage() = default;
ImpulseUncertainty::~ImpulseUncertainty() = default;
DatasetGenerator::~DatasetGenerator() = default;
Metric::~Metric() = default;

Regression Model::regression_at(const Dataset& data, Eigen::Index output, const Eigen::VectorXd&) const {
  return regression(data, output);
}

namespace {
// The regression of a model that stacks its outputs (API 9): [Φ_1; …; Φ_m]θ = [y_1; …; y_m].
Regression stacked_rows(const Model& model, const Dataset& data) {
  std::vector<Regression> parts;
  Eigen::Index rows = 0;
  for (Eigen::Index k = 0; k < data.outputs(); ++k) {
    parts.push_back(model.regression(data, k));
    rows += parts.back().phi.rows();
  }
  Regression stacked;
  stacked.phi.resize(rows, parts.front().phi.cols());
  stacked.y.resize(rows);
  Eigen::Index at = 0;
  for (const Regression& p : parts) {
    if (p.phi.cols() != stacked.phi.cols() || p.psi.cols() > 0)
      throw std::logic_error("bayesid::Model: a model that stacks its outputs gave regressors of another width (or a "
                             "mean)");
    stacked.phi.middleRows(at, p.phi.rows()) = p.phi;
    stacked.y.segment(at, p.y.size()) = p.y;
    at += p.phi.rows();
  }
  return stacked;
}
}  // namespace

Stats Model::statistics(const Dataset& data, Eigen::Index output) const {
  if (output != all_outputs) return Stats::from_regression(regression(data, output));
  const Eigen::Index m = data.outputs();
  // One θ for every output (API 9): the statistics of the stacked rows [Φ_1; …; Φ_m].
  if (stacks_outputs(data)) return Stats::from_regression(stacked_rows(*this, data));
  // Every output at once (a model that shares_outputs): Φ of output 0, each output's y and Ψ.
  Regression first = regression(data, 0);
  Eigen::MatrixXd Y(first.y.size(), m);
  std::vector<Eigen::MatrixXd> psi;
  Y.col(0) = first.y;
  if (first.psi.cols() > 0) psi.push_back(first.psi);
  for (Eigen::Index k = 1; k < m; ++k) {
    Regression rk = regression(data, k);
    if (rk.phi.rows() != first.phi.rows() || rk.phi.cols() != first.phi.cols() || rk.phi != first.phi ||
        rk.psi.cols() != first.psi.cols())
      throw std::logic_error("bayesid::Model::statistics: a model that shares its outputs gave output " +
                             std::to_string(k) + " another regressor than output 0");
    Y.col(k) = rk.y;
    if (rk.psi.cols() > 0) psi.push_back(std::move(rk.psi));
  }
  return Stats::shared(first.phi, Y, psi);
}

bool Model::shares_outputs(const Dataset&) const { return false; }
bool Model::stacks_outputs(const Dataset&) const { return false; }
bool Model::regressors_depend_on_hyperparameters() const { return false; }
bool Model::rows_at(const Dataset&, Eigen::Index, const Eigen::VectorXd&, Stats&, RowDirections&) const {
  return false;
}

Stats Model::statistics_at(const Dataset& data, Eigen::Index output, const Eigen::VectorXd&,
                           std::vector<Stats>* derivatives) const {
  if (derivatives) derivatives->clear();
  return statistics(data, output);
}

Eigen::MatrixXd Model::impulse_response(const Eigen::VectorXd&, const Dataset& data, Eigen::Index) const {
  throw DataError("this model has no impulse response (a static map: no true impulse response or 'g' applies)",
                  data.source);
}
Eigen::Index Model::impulse_length() const { return 0; }

void Model::report(const Eigen::VectorXd&, const Dataset&, nlohmann::json&) const {}
bool Model::theta_scale(const Dataset&, const Eigen::VectorXd&, double, Eigen::VectorXd&) const { return false; }
Eigen::VectorXd Model::output_scales(const Dataset&) const { return {}; }
void Stage::check(const Model&, const Dataset&) const {}
std::unique_ptr<StageStream> Stage::stream(Workspace&) const { return nullptr; }
StageStream::~StageStream() = default;

Eigen::Index Model::history(const Dataset&) const { return -1; }

Regression stream_rows(const Model& model, const Dataset& buffer, Eigen::Index origin, Eigen::Index output,
                       Eigen::Index first, Eigen::Index end) {
  if (origin < 0 || first < origin || end < first || end - origin > buffer.samples())
    throw std::invalid_argument("bayesid::stream_rows: samples outside the buffer");
  const Eigen::Index h = model.history(buffer);
  if (origin > 0 && (h < 0 || first - origin < h))
    throw std::invalid_argument("bayesid::stream_rows: the buffer does not reach back far enough for these rows");
  // Only the h samples of past that the rows need, and at least the samples regression()
  // accepts (ARX: na + nb + 1; the whole buffer when h < 0): rls over a record pushed at once
  // calls this per block, and the regression of the buffer from its start made that quadratic
  // in the record's length (P over 12000 samples: 10 s, 6 Ψ per sample).
  const Eigen::Index need = std::max<Eigen::Index>(h + (end - first), model.min_samples(buffer));
  const Eigen::Index start = h >= 0 ? std::max<Eigen::Index>(0, end - origin - need) : 0;
  Regression all = model.regression(buffer.slice(start, end - origin - start), output);
  const Eigen::Index m = std::min(end - first, all.y.size());
  Regression rows;
  rows.phi = all.phi.bottomRows(m);
  rows.y = all.y.tail(m);
  if (all.psi.cols() > 0) rows.psi = all.psi.bottomRows(m);
  return rows;
}

void Model::append_statistics(const Dataset& buffer, Eigen::Index origin, Eigen::Index output, Eigen::Index first,
                              Eigen::Index end, double gamma, double weight, Stats& stats) const {
  if (end == first) return;
  const Regression rows = stream_rows(*this, buffer, origin, output, first, end);
  const Eigen::Index m = rows.y.size();
  if (m == 0) return;
  Eigen::VectorXd w(m);
  w(m - 1) = std::abs(weight);
  for (Eigen::Index i = m - 2; i >= 0; --i) w(i) = w(i + 1) * gamma;
  const Eigen::MatrixXd phi_w = w.cwiseSqrt().asDiagonal() * rows.phi;
  const Eigen::VectorXd y_w = w.cwiseSqrt().asDiagonal() * rows.y;
  if (weight > 0) stats.add(phi_w, y_w, 1.0);
  else stats.remove(phi_w, y_w, 1.0);
  // add/remove counted unit weights: log det W gains Σ log w_t.
  const double logw = w.array().log().sum();
  stats.logdet_w += weight > 0 ? logw : -logw;
}

const Eigen::MatrixXd* Workspace::truth_at(Eigen::Index k) const {
  const Eigen::MatrixXd* g = truth ? &*truth : nullptr;
  for (const auto& t : truths)
    if (t.from <= k) g = &t.g;
  return g;
}

double Workspace::hyper_theta_factor(Eigen::Index j) {
  if (scaling.theta.size() == 0) return 1.0;
  const Prior& p = prior();
  const auto hypers = p.hyperparameters();
  if (j < 0 || j >= static_cast<Eigen::Index>(hypers.size())) return 1.0;
  // A variance of θ (Hyper::magnitude: λ of TC/SS/diag, c of DC) converts with the units of
  // θ; a log-searched length scale has no units of θ.
  if (!hypers[static_cast<std::size_t>(j)].magnitude) return 1.0;
  for (const auto& b : p.blocks()) {
    const auto& g = p.groups()[static_cast<std::size_t>(b.group)];
    if (j >= g.first && j < g.first + g.count && b.size > 0) return std::abs(scaling.theta(b.offset));
  }
  return 1.0;
}

double Workspace::hyper_factor(Eigen::Index j) {
  const double f = hyper_theta_factor(j);
  return f * f;
}

Workspace::Workspace(const Dataset& data, Eigen::Index output, std::uint64_t seed)
    : data_(&data), output_(output), seed_(seed), rng_(seed) {
  diagnostics["warnings"] = nlohmann::json::array();
}

void Workspace::set_model(std::shared_ptr<const Model> model) {
  model_ = std::move(model);
  regression_.reset();
  stats_.reset();
  stats_eta_.reset();
  prior_.reset();
  eta.reset();
  sigma2.reset();
  theta.reset();
  covariance.reset();
}

const Model& Workspace::model() const {
  if (!model_) throw std::logic_error("bayesid::Workspace: no model in this pipeline");
  return *model_;
}

const Regression& Workspace::regression() {
  if (output_ == Model::all_outputs && !regression_ && model().stacks_outputs(data())) {
    const auto start = std::chrono::steady_clock::now();
    regression_ = stacked_rows(model(), data());
    add_time("regressors", seconds_since(start));
  }
  if (output_ == Model::all_outputs && !regression_)
    throw DataError("this stage works on the rows of one output, but the model runs one workspace for every output "
                    "(it shares its regressors across them, or stacks them for one θ): use ml, fixed and eb",
                    data().source);
  if (!regression_) {
    const auto start = std::chrono::steady_clock::now();
    regression_ = model().regression(data(), output_);
    add_time("regressors", seconds_since(start));
  }
  return *regression_;
}

const Stats& Workspace::stats() {
  if (model().regressors_depend_on_hyperparameters()) {
    const Eigen::VectorXd at = eta ? *eta : prior().initial();
    if (!stats_ || !stats_eta_ || stats_eta_->size() != at.size() || *stats_eta_ != at) {
      const auto start = std::chrono::steady_clock::now();
      stats_ = model().statistics_at(data(), output_, at, nullptr);
      stats_eta_ = at;
      add_time("statistics", seconds_since(start));
    }
    return *stats_;
  }
  if (!stats_) {
    const auto start = std::chrono::steady_clock::now();
    stats_ = model().statistics(data(), output_);
    add_time("statistics", seconds_since(start));
  }
  return *stats_;
}

const Prior& Workspace::prior() {
  if (!prior_) prior_ = model().prior(data());
  return *prior_;
}

void Workspace::warn(const std::string& message) { diagnostics["warnings"].push_back(message); }

void Workspace::add_time(const std::string& phase, double seconds) {
  timing[phase] = timing.value(phase, 0.0) + seconds;
}

}  // namespace bayesid
