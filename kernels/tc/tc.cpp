// The TC (tuned/correlated, first-order stable spline) kernel, thesis eq. (4.40):
//     K(i, j) = λ min(β^i, β^j) = λ β^max(i, j),   i, j = 1..n,   λ ≥ 0, 0 ≤ β ≤ 1.
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using bayesid::Hyper;

class TcKernel final : public bayesid::Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{"lambda", 0.0, HUGE_VAL, 1.0, true, "scale λ of the impulse-response variance"},
            Hyper{"beta", 0.0, 1.0, 0.9, false, "decay rate β of the impulse response"}};
  }

  void matrix(Eigen::Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    const double lambda = eta(0), beta = eta(1);
    Eigen::VectorXd p = powers(n, beta);
    K.resize(n, n);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i) K(i, j) = lambda * p(std::max(i, j));
  }

  void gradient(Eigen::Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    const double lambda = eta(0), beta = eta(1);
    Eigen::VectorXd p = powers(n, beta);
    // d/dβ β^k = k β^(k-1); β^(k-1) is p(k-2) for k ≥ 2 and 1 for k = 1.
    Eigen::VectorXd dp(n);
    for (Eigen::Index k = 1; k <= n; ++k) dp(k - 1) = static_cast<double>(k) * (k == 1 ? 1.0 : p(k - 2));
    dK.assign(2, Eigen::MatrixXd(n, n));
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i) {
        const Eigen::Index m = std::max(i, j);
        dK[0](i, j) = p(m);
        dK[1](i, j) = lambda * dp(m);
      }
  }

 private:
  // p(k-1) = β^k for k = 1..n
  static Eigen::VectorXd powers(Eigen::Index n, double beta) {
    Eigen::VectorXd p(n);
    double x = 1.0;
    for (Eigen::Index k = 0; k < n; ++k) p(k) = (x *= beta);
    return p;
  }
};

void register_components(bayesid::Registry& registry) {
  bayesid::Schema schema(bayesid::Kind::kernel, "tc", "TC kernel K(i,j) = λ·min(β^i, β^j) (thesis eq. 4.40)");
  schema.describe(
      "The tuned/correlated kernel of Chen, Ohlsson & Ljung (2012), also the first-order stable spline. "
      "Hyperparameters: lambda ≥ 0 (scale), 0 ≤ beta ≤ 1 (exponential decay of the impulse response).");
  registry.add<bayesid::Kernel>(schema, [](const bayesid::Config&) { return std::make_unique<TcKernel>(); });
}

}  // namespace

BAYESID_PLUGIN("tc", "0.1.0", register_components)
