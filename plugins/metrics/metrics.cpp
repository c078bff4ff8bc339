// The starting metrics of `bayesid study` (docs/studies.md): how one run is scored.
//
//   fit          impulse-response fit, thesis eq. (3.27): 100 (1 − ‖g − ĝ‖₂ / ‖g‖₂),
//                against the record's truth g(1..L). ĝ is the result's "g": when it is
//                shorter than the truth it is extended by zeros (the estimate says
//                nothing past its length — exactly the FIR model), when longer it is cut
//                to L. Several inputs: the mean of the per-input fits. Needs a truth.
//   validation   the simulation fit on the record's validation part (the held-out rows
//                of --split, or a validation record): 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖),
//                as MATLAB's compare; the pipeline computed it (result "validation").
//   time         the run's total seconds (result "timing.total").
//   evaluations  objective evaluations of the tuning stage (result "diagnostics.evaluations").
//
// A multi-output result (result "outputs") is scored by the mean over its channels
// for fit and validation, the sum for evaluations.
#include <fmt/format.h>

#include <bayesid/metrics.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using bayesid::MetricInput;
using nlohmann::json;

// The channels of a result: itself, or each entry of "outputs".
std::vector<const json*> channels(const json& result) {
  std::vector<const json*> out;
  if (result.contains("outputs") && result["outputs"].is_array())
    for (const auto& c : result["outputs"]) out.push_back(&c);
  else
    out.push_back(&result);
  return out;
}

Eigen::VectorXd to_vector(const json& array) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(array.size()));
  for (std::size_t i = 0; i < array.size(); ++i) v(static_cast<Eigen::Index>(i)) = array[i].get<double>();
  return v;
}

class FitMetric final : public bayesid::Metric {
 public:
  bool supports(const MetricInput& in) const override {
    if (in.truth.size() == 0) return false;
    for (const json* c : channels(in.result))
      if (!c->contains("g")) return false;
    return true;
  }
  double score(const MetricInput& in) const override {
    const auto list = channels(in.result);
    double total = 0.0;
    int count = 0;
    // The truth is of the first output (what a generator or NNN.truth.csv knows), or one
    // block of nu columns per output (RunOptions::truth): then each output is scored.
    const Eigen::Index nu = in.data.inputs() > 0 ? in.data.inputs() : in.truth.cols();
    const bool per_output = list.size() > 1 && in.truth.cols() == nu * static_cast<Eigen::Index>(list.size());
    for (std::size_t k = 0; k < (per_output ? list.size() : 1); ++k) {
      const Eigen::MatrixXd truth = per_output ? Eigen::MatrixXd(in.truth.middleCols(static_cast<Eigen::Index>(k) * nu, nu))
                                               : in.truth;
      total += score_channel((*list[k])["g"], truth, in, count);
    }
    return total / count;
  }

 private:
  static double score_channel(const json& g, const Eigen::MatrixXd& truth, const MetricInput& in, int& count) {
    double total = 0.0;
    const Eigen::Index nu = truth.cols();
    for (Eigen::Index i = 0; i < nu; ++i) {
      const json* column = nullptr;
      if (g.is_array() && nu == 1) column = &g;
      else if (g.is_object() && static_cast<std::size_t>(i) < in.data.input_names.size() &&
               g.contains(in.data.input_names[static_cast<std::size_t>(i)]))
        column = &g[in.data.input_names[static_cast<std::size_t>(i)]];
      if (!column)
        throw bayesid::DataError(fmt::format("fit: the estimate has no impulse response for input {} of {}", i + 1, nu));
      const Eigen::VectorXd estimate = to_vector(*column);
      const Eigen::Index L = truth.rows();
      Eigen::VectorXd ghat = Eigen::VectorXd::Zero(L);
      const Eigen::Index common = std::min(L, estimate.size());
      ghat.head(common) = estimate.head(common);
      total += bayesid::impulse_fit(truth.col(i), ghat);
      ++count;
    }
    return total;
  }
};

class ValidationMetric final : public bayesid::Metric {
 public:
  bool supports(const MetricInput& in) const override {
    for (const json* c : channels(in.result))
      if (!c->contains("validation")) return false;
    return true;
  }
  double score(const MetricInput& in) const override {
    const auto list = channels(in.result);
    double total = 0.0;
    for (const json* c : list) total += (*c)["validation"]["simulation_fit"].get<double>();
    return total / static_cast<double>(list.size());
  }
};

class TimeMetric final : public bayesid::Metric {
 public:
  bool supports(const MetricInput& in) const override {
    return in.result.contains("timing") && in.result["timing"].contains("total");
  }
  double score(const MetricInput& in) const override { return in.result["timing"]["total"].get<double>(); }
};

class EvaluationsMetric final : public bayesid::Metric {
 public:
  bool supports(const MetricInput& in) const override {
    for (const json* c : channels(in.result))
      if (!c->contains("diagnostics") || !(*c)["diagnostics"].contains("evaluations")) return false;
    return true;
  }
  double score(const MetricInput& in) const override {
    double total = 0.0;
    for (const json* c : channels(in.result)) total += (*c)["diagnostics"]["evaluations"].get<double>();
    return total;
  }
};

// The streaming stages' own time: the cumulative seconds of their updates after the
// initial fit (online and rpem record it), summed over the channels.
class UpdateSecondsMetric final : public bayesid::Metric {
 public:
  bool supports(const MetricInput& in) const override {
    for (const json* c : channels(in.result))
      if (!section(*c)) return false;
    return true;
  }
  double score(const MetricInput& in) const override {
    double total = 0.0;
    for (const json* c : channels(in.result)) total += (*section(*c))["cumulative_seconds"].get<double>();
    return total;
  }

 private:
  static const json* section(const json& c) {
    for (const char* name : {"online", "rpem"})
      if (c.contains(name) && c[name].is_object() && c[name].contains("cumulative_seconds")) return &c[name];
    return nullptr;
  }
};

template <class M>
void add(bayesid::Registry& registry, const char* name, const char* summary, const char* doc) {
  bayesid::Schema schema(bayesid::Kind::metric, name, summary);
  schema.describe(doc);
  registry.add<bayesid::Metric>(schema, [](const bayesid::Config&) -> std::unique_ptr<bayesid::Metric> {
    return std::make_unique<M>();
  });
}

void register_components(bayesid::Registry& registry) {
  add<FitMetric>(registry, "fit", "impulse-response fit against the truth, thesis eq. (3.27), in %",
                 "100 (1 − ‖g − ĝ‖ / ‖g‖) over the truth's length g(1..L); a shorter estimate is extended by "
                 "zeros. Several inputs: the mean of the per-input fits. Needs a record with a truth.");
  add<ValidationMetric>(registry, "validation", "simulation fit on the record's validation part, in %",
                        "100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖) of the simulated output on the held-out rows (--split) "
                        "or the validation record. Needs a validation part.");
  add<TimeMetric>(registry, "time", "the run's total seconds (the pipeline's timing.total)",
                  "Wall-clock seconds of the pipeline run, statistics to estimate; the study's own overhead "
                  "(generating or reading the record, scoring, writing) is recorded apart in runs.jsonl.");
  add<UpdateSecondsMetric>(registry, "update_seconds",
                           "a stream's cumulative update seconds after its initial fit (thesis Tables 4.1, 4.3)",
                           "online.cumulative_seconds (or rpem's) of the result: the updates' own time, without the "
                           "initial fit on the first init samples and without reading the record; summed over "
                           "channels. Needs a streaming stage (online, rpem).");
  add<EvaluationsMetric>(registry, "evaluations", "objective evaluations of the tuning stage",
                         "diagnostics.evaluations of the result (ml: every evaluation, multi-start grid included).");
}

}  // namespace

BAYESID_PLUGIN("metrics", "0.1.0", register_components)
