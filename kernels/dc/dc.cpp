// The DC (diagonal/correlated) kernel of Chen, Ohlsson & Ljung (2012), thesis eq. (3.26):
//     K(i, j) = c ρ^|i−j| λ^((i+j)/2),   i, j = 1..n,   c ≥ 0, 0 ≤ λ ≤ 1, −1 ≤ ρ ≤ 1.
// (The thesis' names: c is the scale, λ the decay, ρ the correlation of neighbouring lags.)
//
// Banded inverse (DESIGN.md §9). K = D T D with D = diag(√c λ^{k/2}) and T the AR(1)
// correlation T(i, j) = ρ^|i−j|, whose inverse is tridiagonal:
//     T⁻¹ = 1/(1−ρ²) · tridiag(−ρ; 1, 1+ρ², …, 1+ρ², 1; −ρ),   log det T = (n−1) log(1−ρ²)
// (for n = 1, T = T⁻¹ = 1). Hence
//     (K⁻¹)_kk = (T⁻¹)_kk / (c λ^k),   (K⁻¹)_{k+1,k} = −ρ/(1−ρ²) / (c λ^{k+½}),
//     log det K = n log c + n(n+1)/2 · log λ + (n−1) log(1−ρ²).
#include <bayesid/plugin.hpp>
#include <array>
#include <cmath>

namespace {

using bayesid::Hyper;
using Eigen::Index;

// See kernels/tc/tc.cpp: the closed form is accurate entry by entry (exp of sums of
// logs) whatever the condition number of K; we decline only when a returned magnitude
// (an entry of K⁻¹ or of a derivative) exceeds kMaxMagnitude, a diagonal entry falls
// below 1/kMaxMagnitude, or anything is not finite (e.g. c = 1, λ = 0.5 is accepted up
// to n = 487, λ = 0.9 up to n = 3196).
constexpr double kMaxMagnitude = 1e150;

// Per-thread scratch vectors that only grow: scratch(slot, n) is the first n entries
// of one, so that the evidence loop, which calls this kernel thousands of times (with
// blocks of different sizes), allocates nothing (core.hpp).
Eigen::VectorBlock<Eigen::VectorXd> scratch(std::size_t slot, Index n) {
  thread_local std::array<Eigen::VectorXd, 2> vectors;
  Eigen::VectorXd& v = vectors[slot];
  if (v.size() < n) v.resize(n);
  return v.head(n);
}


class DcKernel final : public bayesid::Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{.name = "c", .lower = 0.0, .upper = HUGE_VAL, .initial = 1.0, .log = true, .magnitude = true,
                  .doc = "scale c of the impulse-response variance"},
            Hyper{.name = "lambda", .lower = 0.0, .upper = 1.0, .initial = 0.9, .log = false, .magnitude = false,
                  .doc = "decay λ: the variance of g(k) is c·λ^k", .grid = {0.6, 0.8, 0.9, 0.95, 0.98}},
            Hyper{.name = "rho", .lower = -1.0, .upper = 1.0, .initial = 0.5, .log = false, .magnitude = false,
                  .doc = "correlation ρ between neighbouring impulse-response coefficients",
                  .grid = {-0.5, 0.2, 0.6, 0.9}}};
  }

  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    const double c = eta(0), lambda = eta(1), rho = eta(2);
    const auto h = half_powers(n, lambda);  // h(k) = λ^{k/2}, k = 0..2n
    const auto r = powers(n, rho);          // r(k) = ρ^k, k = 0..n−1
    K.resize(n, n);
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) K(i, j) = c * r(std::abs(i - j)) * h(i + j + 2);
  }

  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    const double c = eta(0), lambda = eta(1), rho = eta(2);
    const auto h = half_powers(n, lambda);
    const auto r = powers(n, rho);
    dK.resize(3);
    for (auto& d : dK) d.resize(n, n);  // keeps the caller's storage across calls
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < n; ++i) {
        const Index d = std::abs(i - j), s = i + j + 2;  // |i−j| and i+j for 1-based lags
        // ∂/∂c: ρ^d λ^{s/2};  ∂/∂λ: c ρ^d (s/2) λ^{s/2−1};  ∂/∂ρ: c d ρ^{d−1} λ^{s/2}
        dK[0](i, j) = r(d) * h(s);
        dK[1](i, j) = c * r(d) * 0.5 * static_cast<double>(s) * h(s - 2);
        dK[2](i, j) = d == 0 ? 0.0 : c * static_cast<double>(d) * r(d - 1) * h(s);
      }
  }

  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, bayesid::TridiagonalInverse& out) const override {
    const double c = eta(0), lambda = eta(1), rho = eta(2);
    // Singular (or not a covariance) unless c > 0, 0 < λ ≤ 1 and, when n ≥ 2, |ρ| < 1.
    if (n < 1 || !(c > 0.0) || !std::isfinite(c) || !(lambda > 0.0) || !(lambda <= 1.0)) return false;
    if (!(std::abs(rho) <= 1.0) || (n > 1 && !(std::abs(rho) < 1.0))) return false;
    const double nd = static_cast<double>(n);
    const double log_c = std::log(c), log_lambda = std::log(lambda);

    // T⁻¹ entries and their ρ-derivatives, s = 1/(1−ρ²), ds/dρ = 2ρs²:
    //   end diagonal s → 2ρs²,  interior (1+ρ²)s → 4ρs²,  off-diagonal −ρs → −(1+ρ²)s².
    double t_end = 1.0, t_mid = 1.0, t_off = 0.0, dt_end = 0.0, dt_mid = 0.0, dt_off = 0.0;
    double logdet_t = 0.0, dlogdet_t = 0.0;
    if (n > 1) {
      const double one_m_r2 = (1.0 - rho) * (1.0 + rho);  // accurate near |ρ| = 1
      const double s = 1.0 / one_m_r2;
      t_end = s;
      t_mid = (1.0 + rho * rho) * s;
      t_off = -rho * s;
      dt_end = 2.0 * rho * s * s;
      dt_mid = 4.0 * rho * s * s;
      dt_off = -(1.0 + rho * rho) * s * s;
      logdet_t = (nd - 1.0) * std::log(one_m_r2);
      dlogdet_t = -2.0 * rho * (nd - 1.0) * s;
    }

    out.diag.resize(n);
    out.sub.resize(n - 1);
    out.ddiag.resize(3);  // keeps the caller's storage across calls
    out.dsub.resize(3);
    for (auto& v : out.ddiag) v.resize(n);
    for (auto& v : out.dsub) v.resize(n - 1);
    for (Index k = 1; k <= n; ++k) {
      const double kd = static_cast<double>(k);
      const double w = std::exp(-(log_c + kd * log_lambda));  // 1/(c λ^k)
      const bool end = k == 1 || k == n;
      const double t = end ? t_end : t_mid, dt = end ? dt_end : dt_mid;
      const Index i = k - 1;
      out.diag(i) = w * t;
      out.ddiag[0](i) = -w * t / c;
      out.ddiag[1](i) = -kd * w * t / lambda;
      out.ddiag[2](i) = w * dt;
      if (k < n) {
        const double ws = std::exp(-(log_c + (kd + 0.5) * log_lambda));  // 1/(c λ^{k+½})
        out.sub(i) = ws * t_off;
        out.dsub[0](i) = -ws * t_off / c;
        out.dsub[1](i) = -(kd + 0.5) * ws * t_off / lambda;
        out.dsub[2](i) = ws * dt_off;
      }
    }
    out.logdet = nd * log_c + 0.5 * nd * (nd + 1.0) * log_lambda + logdet_t;
    out.dlogdet.resize(3);
    out.dlogdet << nd / c, 0.5 * nd * (nd + 1.0) / lambda, dlogdet_t;
    return out.representable(kMaxMagnitude);
  }

 private:
  // h(k) = λ^{k/2} for k = 0..2n: even k by repeated multiplication, odd k as λ^{(k−1)/2}·√λ.
  // (Both return per-thread storage, valid until the next call.)
  static Eigen::VectorBlock<Eigen::VectorXd> half_powers(Index n, double lambda) {
    auto h = scratch(0, 2 * n + 1);
    const double root = std::sqrt(lambda);
    double x = 1.0;
    for (Index k = 0; k <= n; ++k) {
      h(2 * k) = x;
      if (2 * k + 1 <= 2 * n) h(2 * k + 1) = x * root;
      x *= lambda;
    }
    return h;
  }
  // r(k) = ρ^k for k = 0..n−1 (ρ^0 = 1, also for ρ = 0)
  static Eigen::VectorBlock<Eigen::VectorXd> powers(Index n, double rho) {
    auto r = scratch(1, n);
    double x = 1.0;
    for (Index k = 0; k < n; ++k) {
      r(k) = x;
      x *= rho;
    }
    return r;
  }
};

void register_components(bayesid::Registry& registry) {
  bayesid::Schema schema(bayesid::Kind::kernel, "dc", "DC kernel K(i,j) = c·ρ^|i−j|·λ^((i+j)/2) (thesis eq. 3.26)");
  schema.describe(
      "The diagonal/correlated kernel of Chen, Ohlsson & Ljung (2012). Hyperparameters, in this order: "
      "c ≥ 0 (scale), 0 ≤ lambda ≤ 1 (exponential decay: Var g(k) = c·λ^k), −1 ≤ rho ≤ 1 (correlation of "
      "neighbouring coefficients). With rho = √lambda it is the TC kernel with lambda_tc = c, beta = lambda. "
      "K = D·T·D with T the AR(1) correlation ρ^|i−j|, so K⁻¹ is tridiagonal in closed form; the fast "
      "evidence path uses it when c > 0, λ > 0 and |ρ| < 1.");
  registry.add<bayesid::Kernel>(schema, [](const bayesid::Config&) { return std::make_unique<DcKernel>(); });
}

}  // namespace

BAYESID_PLUGIN("dc", "0.1.0", register_components)
