// The ridge (diagonal) kernel K = λ I, λ ≥ 0: independent coefficients of equal variance,
// i.e. ridge regression / Tikhonov regularisation of the impulse response.
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using bayesid::Hyper;
using Eigen::Index;

// Decline the closed form when 1/λ or its derivative −1/λ² leaves [1e-150, 1e150]
// (see kernels/tc/tc.cpp for why that range).
constexpr double kMaxMagnitude = 1e150;

class DiagKernel final : public bayesid::Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{.name = "lambda", .lower = 0.0, .upper = HUGE_VAL, .initial = 1.0, .log = true, .magnitude = true,
                  .doc = "variance λ of every impulse-response coefficient"}};
  }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    K = eta(0) * Eigen::MatrixXd::Identity(n, n);
  }

  void gradient(Index n, const Eigen::VectorXd&, std::vector<Eigen::MatrixXd>& dK) const override {
    dK.resize(1);
    dK[0].setIdentity(n, n);
  }

  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, bayesid::TridiagonalInverse& out) const override {
    const double lambda = eta(0);
    if (n < 1 || !(lambda > 0.0) || !std::isfinite(lambda)) return false;
    const double inv = 1.0 / lambda, dinv = -inv * inv;
    if (!(inv <= kMaxMagnitude && inv >= 1.0 / kMaxMagnitude && std::abs(dinv) <= kMaxMagnitude)) return false;
    const double nd = static_cast<double>(n);
    out.diag = Eigen::VectorXd::Constant(n, inv);
    out.sub = Eigen::VectorXd::Zero(n - 1);
    out.logdet = nd * std::log(lambda);
    out.ddiag.resize(1);  // keeps the caller's storage across calls
    out.dsub.resize(1);
    out.ddiag[0].setConstant(n, dinv);
    out.dsub[0].setZero(n - 1);
    out.dlogdet = Eigen::VectorXd::Constant(1, nd * inv);
    return true;
  }
};

void register_components(bayesid::Registry& registry) {
  bayesid::Schema schema(bayesid::Kind::kernel, "diag", "ridge kernel K = λ·I");
  schema.describe(
      "Independent impulse-response coefficients of equal variance lambda ≥ 0 (ridge regression). "
      "It encodes no decay or smoothness; useful as a baseline and as a nugget term inside sum(...). "
      "K⁻¹ = I/λ is used by the fast evidence path when λ > 0.");
  registry.add<bayesid::Kernel>(schema, [](const bayesid::Config&) { return std::make_unique<DiagKernel>(); });
}

}  // namespace

BAYESID_PLUGIN("diag", "0.1.0", register_components)
