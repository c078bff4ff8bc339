// The second-order stable spline kernel (Pillonetto & De Nicolao 2010), the integrated
// Wiener process covariance under the time change t = β^k:
//     K(i, j) = λ (β^{i+j+max(i,j)} / 2 − β^{3 max(i,j)} / 6),   i, j = 1..n,   λ ≥ 0, 0 ≤ β ≤ 1.
// Its inverse is full (DESIGN.md §9), so it has no tridiagonal_inverse: the numerical
// core takes the generic dense path.
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using bayesid::Hyper;
using Eigen::Index;

class SsKernel final : public bayesid::Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{.name = "lambda", .lower = 0.0, .upper = HUGE_VAL, .initial = 1.0, .log = true, .magnitude = true,
                  .doc = "scale λ of the impulse-response variance"},
            Hyper{.name = "beta", .lower = 0.0, .upper = 1.0, .initial = 0.9, .log = false, .magnitude = false,
                  .doc = "decay rate β of the impulse response (time change t = β^k)",
                  .grid = {0.6, 0.8, 0.9, 0.95, 0.98}}};
  }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    const double lambda = eta(0);
    const auto p = powers(n, eta(1));
    K.resize(n, n);
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) {
        const Index m = std::max(i, j) + 1, s = i + j + 2;  // 1-based max(i,j) and i+j
        K(i, j) = lambda * (p(s + m) / 2.0 - p(3 * m) / 6.0);
      }
  }

  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    const double lambda = eta(0);
    const auto p = powers(n, eta(1));
    dK.resize(2);
    for (auto& d : dK) d.resize(n, n);  // keeps the caller's storage across calls
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) {
        const Index m = std::max(i, j) + 1, s = i + j + 2;
        const double a = static_cast<double>(s + m), b = static_cast<double>(3 * m);
        dK[0](i, j) = p(s + m) / 2.0 - p(3 * m) / 6.0;
        // ∂/∂β: λ ((s+m) β^{s+m−1} / 2 − 3m β^{3m−1} / 6); exponents are ≥ 2, so β = 0 is fine
        dK[1](i, j) = lambda * (a * p(s + m - 1) / 2.0 - b * p(3 * m - 1) / 6.0);
      }
  }

 private:
  // p(k) = β^k for k = 0..3n, in per-thread storage (valid until the next call): the
  // evidence loop calls this kernel thousands of times and must not allocate (core.hpp).
  // The storage only grows (blocks of different sizes share it).
  static Eigen::VectorBlock<Eigen::VectorXd> powers(Index n, double beta) {
    thread_local Eigen::VectorXd storage;
    if (storage.size() < 3 * n + 1) storage.resize(3 * n + 1);
    auto p = storage.head(3 * n + 1);
    double x = 1.0;
    for (Index k = 0; k <= 3 * n; ++k) {
      p(k) = x;
      x *= beta;
    }
    return p;
  }
};

void register_components(bayesid::Registry& registry) {
  bayesid::Schema schema(bayesid::Kind::kernel, "ss",
                         "second-order stable spline K(i,j) = λ(β^{i+j+max(i,j)}/2 − β^{3max(i,j)}/6)");
  schema.describe(
      "The second-order stable spline kernel of Pillonetto & De Nicolao (2010): the covariance of an "
      "integrated Wiener process observed at times β^k, giving smooth, exponentially decaying impulse "
      "responses. Hyperparameters: lambda ≥ 0 (scale), 0 ≤ beta ≤ 1 (decay). Its inverse is full, so the "
      "evidence takes the generic dense path.");
  registry.add<bayesid::Kernel>(schema, [](const bayesid::Config&) { return std::make_unique<SsKernel>(); });
}

}  // namespace

BAYESID_PLUGIN("ss", "0.1.0", register_components)
