// The TC (tuned/correlated, first-order stable spline) kernel, thesis eq. (4.40):
//     K(i, j) = λ min(β^i, β^j) = λ β^max(i, j),   i, j = 1..n,   λ ≥ 0, 0 ≤ β ≤ 1.
//
// Banded inverse (DESIGN.md §9). K is the covariance of a backward random walk,
// g(k) = g(k+1) + w(k) with independent increments of variance
//     D_k = λ (β^k − β^{k+1})  (k < n),   D_n = λ β^n,
// so K(i, j) = Σ_{k ≥ max(i,j)} D_k, i.e. K = U D Uᵀ with U the upper-triangular matrix
// of ones. U⁻¹ = B is bidiagonal (1 on the diagonal, −1 on the superdiagonal), hence
//     K⁻¹ = Bᵀ D⁻¹ B:  (K⁻¹)_11 = 1/D_1,  (K⁻¹)_ii = 1/D_i + 1/D_{i−1},  (K⁻¹)_{i,i+1} = −1/D_i,
//     log det K = Σ_k log D_k.
#include <bayesid/plugin.hpp>
#include <array>
#include <cmath>

namespace {

using bayesid::Hyper;
using Eigen::Index;

// The closed form is accurate entry by entry whatever the condition number of K: every
// entry is exp(−log D_k) with log D_k = log λ + k log β + log1p(−β), so its relative
// error is about |log D_k|·ε (below 1e-13 in the accepted range) even when K itself is
// numerically singular (where the dense path needs jitter). The only reason to decline is range:
// the numerical core multiplies these entries by σ², adds R, factorises and forms
// products with their derivatives, so every returned magnitude must stay well inside
// double range. We accept when every entry of K⁻¹ and of its derivatives is at most
// kMaxMagnitude, every diagonal entry at least 1/kMaxMagnitude, and all are finite.
// 1e150 leaves 10^158 of headroom for those operations (e.g. λ = 1, β = 0.5 is
// accepted up to n = 487, β = 0.9 up to n = 3173, β = 0.01 up to n = 73).
constexpr double kMaxMagnitude = 1e150;

// Per-thread scratch vectors that only grow: scratch(slot, n) is the first n entries
// of one, so that the evidence loop, which calls this kernel thousands of times (with
// blocks of different sizes), allocates nothing (core.hpp).
Eigen::VectorBlock<Eigen::VectorXd> scratch(std::size_t slot, Index n) {
  thread_local std::array<Eigen::VectorXd, 4> vectors;
  Eigen::VectorXd& v = vectors[slot];
  if (v.size() < n) v.resize(n);
  return v.head(n);
}


class TcKernel final : public bayesid::Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{.name = "lambda", .lower = 0.0, .upper = HUGE_VAL, .initial = 1.0, .log = true, .magnitude = true,
                  .doc = "scale λ of the impulse-response variance"},
            Hyper{.name = "beta", .lower = 0.0, .upper = 1.0, .initial = 0.9, .log = false, .magnitude = false,
                  .doc = "decay rate β of the impulse response", .grid = {0.6, 0.8, 0.9, 0.95, 0.98}}};
  }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    const double lambda = eta(0), beta = eta(1);
    const auto p = powers(n, beta);
    K.resize(n, n);
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) K(i, j) = lambda * p(std::max(i, j));
  }

  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    const double lambda = eta(0), beta = eta(1);
    const auto p = powers(n, beta);
    // d/dβ β^k = k β^(k-1); β^(k-1) is p(k-2) for k ≥ 2 and 1 for k = 1.
    auto dp = scratch(1, n);
    for (Index k = 1; k <= n; ++k) dp(k - 1) = static_cast<double>(k) * (k == 1 ? 1.0 : p(k - 2));
    dK.resize(2);
    for (auto& d : dK) d.resize(n, n);  // keeps the caller's storage across calls
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) {
        const Index m = std::max(i, j);
        dK[0](i, j) = p(m);
        dK[1](i, j) = lambda * dp(m);
      }
  }

  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, bayesid::TridiagonalInverse& out) const override {
    const double lambda = eta(0), beta = eta(1);
    // Singular (or not a covariance) unless λ > 0, β > 0 and, when n ≥ 2, β < 1
    // (β = 1 makes every increment but the last vanish; for n = 1, K = λβ).
    if (n < 1 || !(lambda > 0.0) || !(beta > 0.0) || !(beta < 1.0 || (n == 1 && beta == 1.0))) return false;
    if (!std::isfinite(lambda)) return false;
    const double log_lambda = std::log(lambda), log_beta = std::log(beta);
    const double log_1mb = n > 1 ? std::log1p(-beta) : 0.0;
    // inv(k-1) = 1/D_k and its logarithmic derivatives ∂ log D_k / ∂β.
    auto inv = scratch(0, n);
    auto dlog_beta = scratch(1, n);
    double logdet = 0.0;
    for (Index k = 1; k <= n; ++k) {
      const bool last = k == n;
      const double kd = static_cast<double>(k);
      const double log_d = log_lambda + kd * log_beta + (last ? 0.0 : log_1mb);
      logdet += log_d;
      inv(k - 1) = std::exp(-log_d);
      dlog_beta(k - 1) = kd / beta - (last ? 0.0 : 1.0 / (1.0 - beta));
    }
    // ∂(1/D_k)/∂λ = −(1/D_k)/λ,  ∂(1/D_k)/∂β = −(1/D_k) ∂ log D_k/∂β.
    auto dinv_lambda = scratch(2, n);
    dinv_lambda = -inv / lambda;
    auto dinv_beta = scratch(3, n);
    dinv_beta = -inv.cwiseProduct(dlog_beta);

    // diag_i = 1/D_i + 1/D_{i−1}, sub_i = −1/D_i (the map is linear, so it applies to derivatives too)
    auto assemble = [n](const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::VectorXd& diag, Eigen::VectorXd& sub) {
      diag = v;
      diag.tail(n - 1) += v.head(n - 1);
      sub = -v.head(n - 1);
    };
    out.ddiag.resize(2);  // keeps the caller's storage across calls
    out.dsub.resize(2);
    assemble(inv, out.diag, out.sub);
    assemble(dinv_lambda, out.ddiag[0], out.dsub[0]);
    assemble(dinv_beta, out.ddiag[1], out.dsub[1]);
    out.logdet = logdet;
    const double nd = static_cast<double>(n);
    out.dlogdet.resize(2);
    out.dlogdet(0) = nd / lambda;
    // Σ_k k/β − (n−1)/(1−β)
    out.dlogdet(1) = nd * (nd + 1.0) / (2.0 * beta) - (n > 1 ? (nd - 1.0) / (1.0 - beta) : 0.0);
    return out.representable(kMaxMagnitude);
  }

 private:
  // p(k-1) = β^k for k = 1..n (per-thread storage, valid until the next call)
  static Eigen::VectorBlock<Eigen::VectorXd> powers(Index n, double beta) {
    auto p = scratch(0, n);
    double x = 1.0;
    for (Index k = 0; k < n; ++k) p(k) = (x *= beta);
    return p;
  }
};

void register_components(bayesid::Registry& registry) {
  bayesid::Schema schema(bayesid::Kind::kernel, "tc", "TC kernel K(i,j) = λ·min(β^i, β^j) (thesis eq. 4.40)");
  schema.describe(
      "The tuned/correlated kernel of Chen, Ohlsson & Ljung (2012), also the first-order stable spline. "
      "Hyperparameters: lambda ≥ 0 (scale), 0 ≤ beta ≤ 1 (exponential decay of the impulse response). "
      "K⁻¹ is tridiagonal in closed form (a backward random walk with increment variances λ(β^k − β^{k+1})), "
      "used by the fast evidence path when λ > 0 and 0 < β < 1.");
  registry.add<bayesid::Kernel>(schema, [](const bayesid::Config&) { return std::make_unique<TcKernel>(); });
}

}  // namespace

BAYESID_PLUGIN("tc", "0.1.0", register_components)
