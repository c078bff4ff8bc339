// template_ridge — an out-of-tree bayesid stage plugin, written as a template to copy.
//
// Ridge regression from the sufficient statistics:
//
//     θ̂ = (R + α I)⁻¹ r,   R = ΦᵀΦ, r = ΦᵀY   (a Cholesky solve, never an inverse),
//
// the posterior mean of θ under the prior θ ~ N(0, (σ²/α) I). A stage reads and writes
// the Workspace: the model, its lazily built statistics, and the estimate. Its schema
// says what it needs before it ("model") and what it provides ("estimate"); the pipeline
// builder refuses `template_ridge` without a model before any data are read, and
// `bayesid check stage template_ridge` verifies the promise.
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

class RidgeStage final : public bayesid::Stage {
 public:
  explicit RidgeStage(double alpha) : alpha_(alpha) {}

  void run(bayesid::Workspace& ws) const override {
    const bayesid::Stats& s = ws.stats();  // built once per run, shared by the stages
    const Eigen::Index c = s.dim();
    Eigen::MatrixXd A = s.R;
    A.diagonal().array() += alpha_;
    const Eigen::LLT<Eigen::MatrixXd> llt(A);
    if (llt.info() != Eigen::Success)
      throw bayesid::NumericalError("R + αI is not positive definite (α too small for this data?)", "template_ridge");
    Eigen::VectorXd theta = llt.solve(s.r);
    // σ²: the residual variance ‖Y − Φθ‖² / N from the statistics.
    const double rss = s.yy - 2 * theta.dot(s.r) + theta.dot(s.R * theta);
    const double sigma2 = std::max(rss, 0.0) / s.n;
    if (!theta.allFinite() || !(sigma2 > 0))
      throw bayesid::NumericalError("the ridge estimate is not finite or fits the data exactly", "template_ridge");
    ws.theta = std::move(theta);
    ws.covariance = sigma2 * llt.solve(Eigen::MatrixXd::Identity(c, c));
    ws.sigma2 = sigma2;
    ws.diagnostics["template_ridge"] = {{"alpha", alpha_}, {"rss", rss}};
  }

 private:
  double alpha_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "template_ridge", "ridge regression θ = (ΦᵀΦ + αI)⁻¹ΦᵀY (stage template)");
  schema.describe("Estimates θ of the model before it from its sufficient statistics. Built out of tree from "
                  "bayesid's examples/plugin-templates/stage.");
  schema.add(param::real("alpha", "ridge penalty α (> 0)").def(1.0).in(Range::above(0.0)));
  schema.need("model").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<RidgeStage>(c.real("alpha"));
  });
}

}  // namespace

BAYESID_PLUGIN("template_ridge", "0.1.0", register_components)
