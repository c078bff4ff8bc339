// "Particle" confidence sets in impulse-response space (thesis §3.4) and their scores.
//
// The stage asks the uncertainty the estimate left on the workspace
// (bayesid::ImpulseUncertainty: pem → asymp 3.20 / lik 3.21, eb → 3.22, fbs → 3.18)
// for `particles` impulse responses g⁽ⁱ⁾ ∈ S_α, converts them to the user's units
// (g from input i scales by b / a_i, Workspace::scaling) and reports
//
//   the elementwise band   g̲(j) = min_i g⁽ⁱ⁾(j),  ḡ(j) = max_i g⁽ⁱ⁾(j)   (for plots),
//   the size  I₂ = Σ_j ḡ(j) − g̲(j)                                           (3.29),
//   with a truth g, the coverage  I₁ = min_i ‖g⁽ⁱ⁾ − g‖₂ / ‖g‖₂               (3.28),
//
// over lags 1..L, L = the truth's length when there is one (the model's impulse
// response extends by its own dynamics, or by zeros for FIR), else the model's natural
// length; several inputs are stacked (input 0 first) for the norms and the sum.
// The metrics `coverage` and `size` read those two numbers from the result, so
// `bayesid study` scores them like `fit`.
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <limits>

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using nlohmann::json;

class ConfidenceStage final : public bayesid::Stage {
 public:
  ConfidenceStage(double alpha, Index particles, std::string method)
      : alpha_(alpha), particles_(particles), method_(std::move(method)) {}

  void run(bayesid::Workspace& ws) const override {
    const auto start = std::chrono::steady_clock::now();
    if (!ws.uncertainty) {
      if (ws.model().impulse_length() <= 0)
        throw bayesid::UsageError(
            "confidence: the model has no impulse response, and the sets of §3.4 live in impulse-response space "
            "(use a model with one: fir, arx, oe, ...)");
      if (ws.output() == bayesid::Model::all_outputs)
        throw bayesid::UsageError(
            "confidence: the outputs share one estimate (θ stacks every output's), which has no single impulse "
            "response to build a set for");
      throw bayesid::UsageError(
          "confidence: the estimate before it left no distribution to build a set from (eb(covariance=false) keeps no "
          "posterior covariance, and eb warns when its covariance is not positive definite; use eb, fbs or pem)");
    }
    const std::vector<std::string> methods = ws.uncertainty->methods();
    std::string method = method_;
    if (method == "auto") {
      if (methods.empty()) throw bayesid::UsageError("confidence: the estimate before it supports no set construction");
      method = methods.front();
    } else if (std::find(methods.begin(), methods.end(), method) == methods.end()) {
      std::string list;
      for (const auto& m : methods) list += (list.empty() ? "" : ", ") + m;
      throw bayesid::UsageError(fmt::format("confidence: method={} does not apply to this estimate (it supports: {})",
                                            method, list));
    }
    const bayesid::Model& model = ws.model();
    const Index nu = ws.data().inputs();
    const Index length = ws.truth && ws.truth->rows() > 0 ? ws.truth->rows() : model.impulse_length();
    if (ws.truth && ws.truth->cols() != nu)
      throw bayesid::DataError(fmt::format("the true impulse response has {} column(s) but the data have {} input(s)",
                                           ws.truth->cols(), nu));
    json construction = json::object();
    MatrixXd set = ws.uncertainty->particles(method, alpha_, particles_, length, ws.rng(), construction);
    if (set.rows() != length * nu || set.cols() < 1)
      throw std::logic_error(fmt::format("confidence: the estimate returned a {}×{} set, not {} rows", set.rows(),
                                         set.cols(), length * nu));
    for (Index i = 0; i < nu; ++i)
      if (ws.scaling.inputs.size() > i) set.middleRows(i * length, length) *= ws.scaling.output / ws.scaling.inputs(i);
    if (!set.allFinite()) throw bayesid::NumericalError("a particle of the confidence set is not finite", "confidence");

    const VectorXd lower = set.rowwise().minCoeff();
    const VectorXd upper = set.rowwise().maxCoeff();
    json out = {{"method", method},
                {"alpha", alpha_},
                {"particles", set.cols()},
                {"length", length},
                {"lower", columns(lower, length, ws.data())},
                {"upper", columns(upper, length, ws.data())},
                {"size", (upper - lower).sum()}};
    if (ws.truth) {
      // The workspace holds the truth in the stages' units (as pem's oracle compares it);
      // the set is in the user's: convert it back the same way.
      MatrixXd truth = *ws.truth;
      for (Index i = 0; i < nu; ++i)
        if (ws.scaling.inputs.size() > i) truth.col(i) *= ws.scaling.output / ws.scaling.inputs(i);
      const VectorXd g = truth.reshaped();
      const double norm = g.norm();
      if (!(norm > 0))
        throw bayesid::DataError("confidence: the true impulse response is zero, so the coverage index (3.28) is undefined");
      out["coverage"] = (set.colwise() - g).colwise().norm().minCoeff() / norm;
    }
    ws.result["confidence"] = std::move(out);
    ws.diagnostics["confidence"] = std::move(construction);
    ws.add_time("confidence", bayesid::seconds_since(start));
  }

 private:
  // A stacked vector (input 0 first) as the result's "g" is written: an array for one
  // input, else an object by input name.
  static json columns(const VectorXd& v, Index length, const bayesid::Dataset& data) {
    const auto column = [&](Index i) {
      return std::vector<double>(v.data() + i * length, v.data() + (i + 1) * length);
    };
    if (data.inputs() == 1) return column(0);
    json out = json::object();
    for (Index i = 0; i < data.inputs(); ++i) out[data.input_names[static_cast<std::size_t>(i)]] = column(i);
    return out;
  }

  double alpha_;
  Index particles_;
  std::string method_;
};

// The channels of a result: itself, or each entry of "outputs".
std::vector<const json*> channels(const json& result) {
  std::vector<const json*> out;
  if (result.contains("outputs") && result["outputs"].is_array())
    for (const auto& c : result["outputs"]) out.push_back(&c);
  else
    out.push_back(&result);
  return out;
}

/// A number of result["confidence"], the mean over the output channels.
class ConfidenceMetric final : public bayesid::Metric {
 public:
  explicit ConfidenceMetric(std::string key) : key_(std::move(key)) {}
  bool supports(const bayesid::MetricInput& in) const override {
    for (const json* c : channels(in.result))
      if (!c->contains("confidence") || !(*c)["confidence"].contains(key_) || !(*c)["confidence"][key_].is_number())
        return false;
    return true;
  }
  double score(const bayesid::MetricInput& in) const override {
    const auto list = channels(in.result);
    double total = 0.0;
    for (const json* c : list) total += (*c)["confidence"][key_].get<double>();
    return total / static_cast<double>(list.size());
  }

 private:
  std::string key_;
};

// The most draws a set may need (particles/α; fbs keeps each draw's θ until it ranks them): the
// default 2000 particles down to α = 1e-3.
constexpr double kMaxDraws = 2e6;

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "confidence",
                "α-level particle confidence set in impulse-response space (§3.4): band, size (3.29), coverage (3.28)");
  schema.describe(
      "Builds the set S_α from the uncertainty the estimate before it left: method=eb after eb (draws of the "
      "Gaussian posterior inside the χ² ellipsoid, 3.12/3.22), fbs after fbs (the α-fraction of highest mixture "
      "density, 3.18), asymp or lik after pem (3.20, 3.21); auto takes the estimate's own. The result's "
      "'confidence' has the method, alpha, the number of particles, the elementwise band 'lower'/'upper' (user "
      "units, lags 1..L with L the truth's length when --truth is given, else the model's) and 'size' = Σ (upper − "
      "lower) (3.29); with --truth also 'coverage' = min over the set of ‖g⁽ⁱ⁾ − g‖/‖g‖ (3.28; lower is better). "
      "diagnostics.confidence has the construction's figures (draws made, kept, χ² quantile, ...).");
  schema.add(param::real("alpha", "the probability level α of the set").def(0.95).in(Range{0.0, 1.0, true, true}));
  schema.add(param::integer("particles", "impulse responses in the set").def(2000).in(Range::closed(2, 1e6)));
  schema.add(param::enumeration("method", {"auto", "asymp", "lik", "eb", "fbs"},
                                "set construction: auto = the estimate's default; asymp, lik (pem), eb, fbs")
                 .def_spec("auto"));
  schema.need("model").need("estimate").need("uncertainty");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    // Every construction keeps about the α fraction of what it draws (eb: the χ² ellipsoid; fbs,
    // lik: the highest densities), so it draws about particles/α: bound that before any work.
    const double alpha = c.real("alpha"), particles = static_cast<double>(c.integer("particles"));
    if (particles / alpha > kMaxDraws)
      c.fail("alpha", fmt::format("alpha={:g} with particles={:g} would draw about {:.2g} impulse responses "
                                  "(particles/alpha; at most {:.0e}): raise alpha or lower particles",
                                  alpha, particles, particles / alpha, kMaxDraws));
    return std::make_unique<ConfidenceStage>(alpha, static_cast<Index>(particles), c.string("method"));
  });

  Schema coverage(Kind::metric, "coverage", "coverage index I₁ of the confidence set, eq. (3.28): lower is better");
  coverage.describe(
      "min over the particles g⁽ⁱ⁾ of the set of ‖g⁽ⁱ⁾ − g‖₂/‖g‖₂ against the record's truth, as the confidence stage "
      "computed it (result confidence.coverage). Needs '| confidence' in the estimator and a truth.");
  registry.add<Metric>(coverage, [](const Config&) -> std::unique_ptr<Metric> {
    return std::make_unique<ConfidenceMetric>("coverage");
  });
  Schema size(Kind::metric, "size", "size index I₂ of the confidence set, eq. (3.29): Σ_j max_i g⁽ⁱ⁾(j) − min_i g⁽ⁱ⁾(j)");
  size.describe("The area of the elementwise band of the set, as the confidence stage computed it (result "
                "confidence.size, user units). Needs '| confidence' in the estimator.");
  registry.add<Metric>(size, [](const Config&) -> std::unique_ptr<Metric> {
    return std::make_unique<ConfidenceMetric>("size");
  });
}

}  // namespace

BAYESID_PLUGIN("confidence", "0.1.0", register_components)
