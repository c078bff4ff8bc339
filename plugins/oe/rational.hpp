// Rational transfer functions B(q)/F(q) of the output-error model (thesis eq. 3.1):
// filtering, impulse responses, and the stability of F. Header-only, shared by the
// `oe` model and the `pem` stage (plugins/pem includes it as "oe/rational.hpp").
//
//   B(q) = b₁q^{−nk} + … + b_nb q^{−nk−nb+1},   F(q) = 1 + f₁q^{−1} + … + f_nf q^{−nf},
//   ŷ(t) = Σ_j b_j u(t−nk−j+1) − Σ_i f_i ŷ(t−i)      (zero initial conditions: the
//   signals are 0 before t = 0, as MATLAB's `oe` with InitialCondition='zero').
//
// Stability of F by the Schur–Cohn (Jury) step-down recursion: F has all its roots
// strictly inside the unit disc iff every reflection coefficient of the recursion has
// modulus < 1 — O(nf²), no root finding. Roots (for reflecting an unstable F into the
// disc, 1/z̄ for |z| > 1) come from the eigenvalues of the companion matrix.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <vector>

namespace bayesid::oe {

using Eigen::Index;
using Eigen::VectorXd;

/// ŷ = B/F x over the samples of x (zero initial conditions).
inline void filter(const Eigen::Ref<const VectorXd>& b, const Eigen::Ref<const VectorXd>& f, Index nk,
                   const Eigen::Ref<const VectorXd>& x, Eigen::Ref<VectorXd> y) {
  const Index n = x.size(), nb = b.size(), nf = f.size();
  for (Index t = 0; t < n; ++t) {
    double s = 0.0;
    for (Index j = 0; j < nb; ++j) {
      const Index lag = t - nk - j;
      if (lag < 0) break;
      s += b(j) * x(lag);
    }
    for (Index i = 0; i < nf && i < t; ++i) s -= f(i) * y(t - i - 1);
    y(t) = s;
  }
}

/// w = x / F (the all-pole part alone), zero initial conditions; w may alias x.
inline void inverse_filter(const Eigen::Ref<const VectorXd>& f, const Eigen::Ref<const VectorXd>& x,
                           Eigen::Ref<VectorXd> w) {
  const Index n = x.size(), nf = f.size();
  for (Index t = 0; t < n; ++t) {
    double s = x(t);
    for (Index i = 0; i < nf && i < t; ++i) s -= f(i) * w(t - i - 1);
    w(t) = s;
  }
}

/// The impulse response g(1..length) of B/F (g(k): the coefficient of q^{−k}).
inline VectorXd impulse(const Eigen::Ref<const VectorXd>& b, const Eigen::Ref<const VectorXd>& f, Index nk,
                        Index length) {
  VectorXd delta = VectorXd::Zero(length + 1), y(length + 1);
  delta(0) = 1.0;
  filter(b, f, nk, delta, y);
  return y.tail(length);
}

/// Whether every root of F(z) = 1 + f₁z^{−1} + … lies in |z| < radius (Schur–Cohn
/// step-down on F(radius·z)). An empty f (nf = 0) is stable.
inline bool stable(const Eigen::Ref<const VectorXd>& f, double radius = 1.0) {
  const Index n = f.size();
  if (n == 0) return true;
  if (!f.allFinite()) return false;
  std::vector<double> a(static_cast<std::size_t>(n + 1));
  a[0] = 1.0;
  double r = 1.0;
  for (Index i = 1; i <= n; ++i) {
    r /= radius;
    a[static_cast<std::size_t>(i)] = f(i - 1) * r;  // coefficients of F(radius·z)
  }
  std::vector<double> next(a.size());
  for (Index k = n; k >= 1; --k) {
    const double kk = a[static_cast<std::size_t>(k)];
    if (!(std::abs(kk) < 1.0)) return false;
    const double d = 1.0 - kk * kk;
    for (Index i = 0; i < k; ++i)
      next[static_cast<std::size_t>(i)] =
          (a[static_cast<std::size_t>(i)] - kk * a[static_cast<std::size_t>(k - i)]) / d;
    std::copy(next.begin(), next.begin() + k, a.begin());
  }
  return true;
}

/// The roots of F(z) (z^nf F(z) = z^nf + f₁z^{nf−1} + … + f_nf): companion eigenvalues.
inline std::vector<std::complex<double>> roots(const Eigen::Ref<const VectorXd>& f) {
  const Index n = f.size();
  if (n == 0) return {};
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(n, n);
  c.row(0) = -f.transpose();
  for (Index i = 1; i < n; ++i) c(i, i - 1) = 1.0;
  Eigen::EigenSolver<Eigen::MatrixXd> es(c, false);
  std::vector<std::complex<double>> z;
  for (Index i = 0; i < n; ++i) z.push_back(es.eigenvalues()(i));
  return z;
}

/// The monic real polynomial with these roots (conjugate pairs), as f₁..f_n.
inline VectorXd from_roots(const std::vector<std::complex<double>>& z) {
  std::vector<std::complex<double>> p{1.0};
  for (const auto& r : z) {
    p.push_back(0.0);
    for (std::size_t i = p.size() - 1; i >= 1; --i) p[i] -= r * p[i - 1];
  }
  VectorXd f(static_cast<Index>(z.size()));
  for (Index i = 0; i < f.size(); ++i) f(i) = p[static_cast<std::size_t>(i + 1)].real();
  return f;
}

/// F with every root outside the disc of `radius` (< 1) reflected into it: z → 1/z̄
/// for |z| > 1 (the same |F(e^{iω})| up to a constant: the spectral factor MATLAB's
/// `oe` uses), then any root still at modulus ≥ radius pulled in to `radius`.
inline VectorXd stabilized(const Eigen::Ref<const VectorXd>& f, double radius = 0.9999) {
  if (stable(f, radius)) return f;
  std::vector<std::complex<double>> z = roots(f);
  for (auto& r : z) {
    if (!std::isfinite(r.real()) || !std::isfinite(r.imag())) r = 0.0;
    if (std::abs(r) > 1.0) r = 1.0 / std::conj(r);
    if (std::abs(r) >= radius) r *= radius / std::abs(r);
  }
  VectorXd out = from_roots(z);
  return out.allFinite() ? out : VectorXd::Zero(f.size());
}

/// The largest root modulus of F (0 for nf = 0).
inline double spectral_radius(const Eigen::Ref<const VectorXd>& f) {
  double m = 0.0;
  for (const auto& r : roots(f)) m = std::max(m, std::abs(r));
  return m;
}

}  // namespace bayesid::oe
