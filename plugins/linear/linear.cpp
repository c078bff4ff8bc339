// The static linear map y_k(t) = φ(t)ᵀθ_k + e_k(t), φ(t) = [u_1(t), …, u_nu(t), 1], shared by
// every output (thesis eq. 6.25–6.29 with φ(x) the inputs themselves: φ(x)ᵀ ⊗ I). The
// smallest model that runs the core's shared-output path from a spec string: one c×c
// factorisation serves all outputs (`linear | ml | eb` on the six F/T outputs of `arm`
// tunes one λ on the joint evidence). A static map has no impulse response.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

namespace {

using bayesid::Dataset;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

class LinearModel final : public bayesid::Model {
 public:
  LinearModel(bool bias, std::shared_ptr<const bayesid::Kernel> kernel) : bias_(bias), kernel_(std::move(kernel)) {}

  Index dim(const Dataset& data) const override { return data.inputs() + (bias_ ? 1 : 0); }
  Index min_samples(const Dataset& data) const override { return dim(data) + 1; }

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check(data);
    return {phi(data), data.y.col(output), {}};
  }
  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    check(data);
    if (output == all_outputs) return bayesid::Stats::shared(phi(data), data.y);  // Φ once for every output
    return bayesid::Stats::from_regression({phi(data), data.y.col(output), {}});
  }
  bool shares_outputs(const Dataset&) const override { return true; }
  bayesid::Prior prior(const Dataset& data) const override {
    bayesid::Prior p;
    p.add_block(kernel_, dim(data));
    return p;
  }
  VectorXd predict(const VectorXd& theta, const Dataset& data, Index) const override { return phi(data) * theta; }
  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index) const override { return phi(data) * theta; }

 private:
  MatrixXd phi(const Dataset& data) const {
    MatrixXd f(data.samples(), dim(data));
    f.leftCols(data.inputs()) = data.u;
    if (bias_) f.col(data.inputs()).setOnes();
    return f;
  }
  void check(const Dataset& data) const {
    if (data.samples() < min_samples(data))
      throw bayesid::DataError(fmt::format("linear with {} input{} needs at least {} samples; the record has {}",
                                           data.inputs(), data.inputs() == 1 ? "" : "s", min_samples(data),
                                           data.samples()),
                               data.source);
  }

  bool bias_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "linear",
                "static linear map y_k = [u; 1]ᵀθ_k + e_k shared by every output (φᵀ ⊗ I, thesis eq. 6.25–6.29)");
  schema.describe(
      "Each output is the same linear function class of the inputs at the same instant (no dynamics, no impulse "
      "response): θ_k ∈ R^{nu+1} per output with one prior `kernel` and one noise variance for all of them, so "
      "`ml` tunes the joint evidence from one factorisation and `eb` gives every θ_k (result 'outputs').");
  schema.add(param::boolean("bias", "add a constant regressor").def(true));
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of each θ_k").def_spec("diag"));
  schema.provide("model");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    return std::make_unique<LinearModel>(c.boolean("bias"), c.make<Kernel>("kernel"));
  });
}

}  // namespace

BAYESID_PLUGIN("linear", "0.1.0", register_components)
