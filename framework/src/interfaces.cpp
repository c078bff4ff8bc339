// Key functions of the plugin interfaces (so their vtables live in libbayesid.so)
// and the workspace stages share.
#include "bayesid/interfaces.hpp"
#include "bayesid/error.hpp"

#include <limits>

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

Stats Model::statistics(const Dataset& data, Eigen::Index output) const {
  return Stats::from_regression(regression(data, output));
}

void Model::report(const Eigen::VectorXd&, const Dataset&, nlohmann::json&) const {}
bool Model::theta_scale(const Dataset&, const Eigen::VectorXd&, double, Eigen::VectorXd&) const { return false; }
void Stage::check(const Model&, const Dataset&) const {}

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
  if (!regression_) {
    const auto start = std::chrono::steady_clock::now();
    regression_ = model().regression(data(), output_);
    add_time("regressors", seconds_since(start));
  }
  return *regression_;
}

const Stats& Workspace::stats() {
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
