// template_gain_error — an out-of-tree bayesid metric plugin, written as a template to copy.
//
// Scores one run by the relative error of the estimated static gain, in percent:
//
//     100 · |Σ_k ĝ(k) − Σ_k g(k)| / |Σ_k g(k)|        (lower is better)
//
// against the record's true impulse response g (a generator's truth, or NNN.truth.csv),
// for a single-input, single-output result with an impulse response "g". A metric says
// in supports() whether a run has what it needs; `bayesid study` then scores every run
// that supports it (`--metric template_gain_error`), and `bayesid check metric
// template_gain_error` runs it on real fits, with and without a truth.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

class GainError final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    return in.truth.cols() == 1 && in.truth.rows() > 0 && in.result.contains("g") && in.result["g"].is_array();
  }

  double score(const bayesid::MetricInput& in) const override {
    double estimate = 0.0;
    for (const auto& v : in.result["g"]) estimate += v.get<double>();
    const double truth = in.truth.col(0).sum();
    // A true gain of 0 has no relative error: say so instead of returning inf.
    if (!(std::abs(truth) > 0))
      throw bayesid::DataError("template_gain_error: the true static gain is 0, its relative error is undefined");
    return 100.0 * std::abs(estimate - truth) / std::abs(truth);
  }
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::metric, "template_gain_error", "relative error of the static gain, % (metric template)");
  schema.describe("100 |sum g_hat - sum g| / |sum g| against the record's true impulse response; single input and "
                  "output. Built out of tree from bayesid's examples/plugin-templates/metric.");
  registry.add<Metric>(schema, [](const Config&) -> std::unique_ptr<Metric> { return std::make_unique<GainError>(); });
}

}  // namespace

BAYESID_PLUGIN("template_gain_error", "0.1.0", register_components)
