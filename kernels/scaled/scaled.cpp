// A kernel times a fixed positive factor: K(η) = f · K_base(η), f > 0 not a hyperparameter
// (e.g. to put one block's prior on another scale while sharing its hyperparameters).
// The banded inverse, when the base has one, transforms as
//     K⁻¹ = K_base⁻¹ / f,   log det K = log det K_base + n log f,
// and the derivatives of K⁻¹ scale by 1/f while those of log det K are unchanged.
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using bayesid::Hyper;
using bayesid::Kernel;
using Eigen::Index;

// Same range rule as the kernels with a closed-form inverse (see kernels/tc/tc.cpp):
// the scaled entries must stay within [1e-150, 1e150] in magnitude.
constexpr double kMaxMagnitude = 1e150;


class ScaledKernel final : public Kernel {
 public:
  ScaledKernel(std::shared_ptr<const Kernel> base, double factor) : base_(std::move(base)), factor_(factor) {}

  std::vector<Hyper> hyperparameters() const override { return base_->hyperparameters(); }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    base_->matrix(n, eta, K);
    K *= factor_;
  }

  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    base_->gradient(n, eta, dK);
    for (auto& d : dK) d *= factor_;
  }

  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, bayesid::TridiagonalInverse& out) const override {
    if (!base_->tridiagonal_inverse(n, eta, out)) return false;
    const double inv = 1.0 / factor_;
    out.diag *= inv;
    out.sub *= inv;
    for (auto& v : out.ddiag) v *= inv;
    for (auto& v : out.dsub) v *= inv;
    out.logdet += static_cast<double>(n) * std::log(factor_);
    return out.representable(kMaxMagnitude);
  }

 private:
  std::shared_ptr<const Kernel> base_;
  double factor_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::kernel, "scaled", "a kernel times a fixed factor: K = factor · K_base");
  schema.describe(
      "Multiplies the covariance of `kernel` by a fixed, positive `factor` that is not tuned; the "
      "hyperparameters are exactly those of the base kernel. When the base kernel has a tridiagonal "
      "inverse, so does the scaled one (K⁻¹ / factor).");
  schema.add(param::component("kernel", Kind::kernel, "the base kernel").def_spec("tc"));
  schema.add(param::real("factor", "the fixed positive factor multiplying the base covariance")
                 .def(1.0)
                 .in(Range::above(0.0)));
  registry.add<Kernel>(schema, [](const Config& c) -> std::unique_ptr<Kernel> {
    return std::make_unique<ScaledKernel>(c.make<Kernel>("kernel"), c.real("factor"));
  });
}

}  // namespace

BAYESID_PLUGIN("scaled", "0.1.0", register_components)
