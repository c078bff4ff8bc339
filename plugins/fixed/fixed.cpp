// Set the hyperparameters by hand: fixed(lambda=2, beta=0.9[, sigma2=0.1]).
// Names are those of the model's prior (bayesid plugins KERNEL lists them; with
// several blocks they are prefixed, e.g. y.lambda, u.beta). σ² not given: the
// low-bias least-squares estimate.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

namespace {

using bayesid::Dataset;
using Eigen::Index;

class FixedStage final : public bayesid::Stage {
 public:
  explicit FixedStage(bayesid::Config config) : config_(std::move(config)) {}

  // Names, ranges and completeness need only the prior's hyperparameters, which depend on
  // the number of inputs, not on the data: checked when the pipeline is built.
  void check(const bayesid::Model& model, const Dataset& shape) const override {
    std::vector<bayesid::Hyper> hypers;
    try {
      hypers = model.prior(shape).hyperparameters();
    } catch (const bayesid::DataError&) {
      return;  // a prior that needs the data: checked when the stage runs
    }
    (void)resolve(hypers);
  }

  void run(bayesid::Workspace& ws) const override {
    const Resolved r = resolve(ws.prior().hyperparameters());
    // The values are in the user's units; the workspace may be normalised (Workspace::scaling).
    Eigen::VectorXd eta = r.eta;
    for (Index j = 0; j < eta.size(); ++j) eta(j) /= ws.hyper_factor(j);
    ws.eta = eta;
    ws.sigma2 = r.sigma2 ? *r.sigma2 / (ws.scaling.output * ws.scaling.output) : bayesid::least_squares(ws.stats()).sigma2;
    ws.diagnostics["fixed"] = {{"sigma2", r.sigma2 ? "given" : "ls"}};
  }

 private:
  struct Resolved {
    Eigen::VectorXd eta;
    std::optional<double> sigma2;
  };

  Resolved resolve(const std::vector<bayesid::Hyper>& hypers) const {
    std::vector<std::string> names;
    for (const auto& h : hypers) names.push_back(h.name);
    const auto known = [&] {
      std::string s;
      for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
      return s.empty() ? std::string("none") : s;
    };
    Resolved out;
    out.eta.resize(static_cast<Index>(hypers.size()));
    std::vector<bool> given(hypers.size(), false);
    for (const auto& [name, value] : config_.extras) {
      const double x = value.as_real();
      if (name == "sigma2") {
        if (!(x > 0)) config_.fail_at(value.where, "sigma2 must be positive");
        out.sigma2 = x;
        continue;
      }
      const auto it = std::find(names.begin(), names.end(), name);
      if (it == names.end())
        config_.fail_at(value.where, fmt::format("the prior has no hyperparameter '{}' (it has {}; or sigma2)", name,
                                                 known()));
      const auto j = static_cast<std::size_t>(it - names.begin());
      if (!(x >= hypers[j].lower && x <= hypers[j].upper))
        config_.fail_at(value.where, fmt::format("{} = {} is outside its range [{}, {}]", name, x, hypers[j].lower,
                                                 hypers[j].upper));
      out.eta(static_cast<Index>(j)) = x;
      given[j] = true;
    }
    std::vector<std::string> missing;
    for (std::size_t j = 0; j < hypers.size(); ++j)
      if (!given[j]) missing.push_back(hypers[j].name);
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
      config_.fail("", fmt::format("fixed must set every hyperparameter of the prior; missing: {}", list));
    }
    return out;
  }

  bayesid::Config config_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "fixed", "set the hyperparameters by hand, e.g. fixed(lambda=2, beta=0.9)");
  schema.describe(
      "Takes one named real per hyperparameter of the model's prior (names as the kernel lists them, prefixed "
      "y./u./u1. ... when the model has several blocks) and optionally sigma2; without sigma2 the noise variance "
      "is the least-squares residual variance.");
  schema.accept_open_reals();
  schema.need("model").provide("hyperparameters");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> { return std::make_unique<FixedStage>(c); });
}

}  // namespace

BAYESID_PLUGIN("fixed", "0.1.0", register_components)
