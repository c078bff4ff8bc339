// The dominant root of the ARX forward model's denominator and its derivative
// (thesis eq. 5.7 and §5.4): A(z) = z^na − Σ_{k=1..na} w^y(k) z^(na−k), ρ̄ = max |roots of A|.
//
// The roots are the eigenvalues of the companion matrix C (first row w^y, ones on the
// subdiagonal), computed by Eigen's real Schur decomposition. The derivative is the
// perturbation of a simple eigenvalue, which for a companion matrix has a closed form:
// with right and left eigenvectors v_i = λ^(na−1−i), u_0 = 1, u_(j+1) = λu_j − w_(j+1),
//     ∂λ/∂w^y(k) = u_0 v_(k−1) / (uᵀv) = λ^(na−k) / A'(λ),
// which is also what the implicit function theorem gives for A(λ; w) = 0 (∂A/∂w(k) =
// −λ^(na−k)). Then ∂ρ̄/∂w = Re(conj(λ) ∂λ/∂w) / |λ|: the same for both roots of a
// conjugate pair. Where the dominant root is multiple (A'(λ) = 0) or two roots of
// different argument share the largest modulus, ρ̄ is not differentiable; `smooth`
// says so and the gradient is that of one of them (a subgradient's worth).
//
// Header-only, shared by the arx model (its result) and the stabilize stage (its
// inner loops); both live in this repository and are built with the same Eigen.
#pragma once

#include <Eigen/Eigenvalues>
#include <cmath>
#include <complex>

namespace bayesid_arx {

struct DominantRoot {
  double radius = 0.0;             ///< ρ̄ (0 when na = 0: A(z) = 1 has no roots)
  std::complex<double> root = 0.0; ///< a root of largest modulus (Im ≥ 0 of a pair)
  Eigen::VectorXd gradient;        ///< ∂ρ̄/∂w^y (na; empty unless asked for)
  bool smooth = true;              ///< ρ̄ is differentiable at w^y (see above)
};

/// ρ̄ of A(z) built from w^y, and ∂ρ̄/∂w^y when `with_gradient`.
inline DominantRoot dominant_root(const Eigen::Ref<const Eigen::VectorXd>& wy, bool with_gradient) {
  DominantRoot out;
  const Eigen::Index na = wy.size();
  if (with_gradient) out.gradient = Eigen::VectorXd::Zero(na);
  if (na == 0) return out;
  Eigen::VectorXcd roots;
  if (na == 1) {
    roots = Eigen::VectorXcd::Constant(1, wy(0));
  } else {
    Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(na, na);
    companion.row(0) = wy.transpose();
    companion.bottomLeftCorner(na - 1, na - 1).setIdentity();
    roots = Eigen::EigenSolver<Eigen::MatrixXd>(companion, false).eigenvalues();
  }
  Eigen::Index best = 0;
  for (Eigen::Index i = 1; i < na; ++i)
    if (std::abs(roots(i)) > std::abs(roots(best)) ||
        (std::abs(roots(i)) == std::abs(roots(best)) && roots(i).imag() > roots(best).imag()))
      best = i;
  const std::complex<double> lambda = roots(best);
  out.root = lambda;
  out.radius = std::abs(lambda);
  // Another root of (nearly) the same modulus that is not lambda's conjugate: a kink.
  const double tol = 1e-9 * std::max(1.0, out.radius);
  for (Eigen::Index i = 0; i < na; ++i) {
    if (i == best) continue;
    const bool conjugate = std::abs(roots(i) - std::conj(lambda)) <= tol && std::abs(lambda.imag()) > tol;
    if (!conjugate && std::abs(std::abs(roots(i)) - out.radius) <= tol) out.smooth = false;
  }
  if (!with_gradient || out.radius == 0.0) {
    if (out.radius == 0.0) out.smooth = false;
    return out;
  }
  // A'(λ) = na λ^(na−1) − Σ_k (na−k) w(k) λ^(na−k−1), by Horner's rule on A and A' together.
  std::complex<double> a = 1.0, da = 0.0;
  for (Eigen::Index k = 1; k <= na; ++k) {
    da = da * lambda + a;
    a = a * lambda - wy(k - 1);
  }
  if (std::abs(da) <= 1e-12 * std::max(1.0, std::pow(out.radius, static_cast<double>(na - 1)))) out.smooth = false;
  // λ^(na−k) for k = na..1, then ∂ρ̄/∂w(k) = Re(conj(λ) λ^(na−k) / A'(λ)) / |λ|.
  std::complex<double> power = 1.0;
  const std::complex<double> scale = std::conj(lambda) / (da * out.radius);
  for (Eigen::Index k = na; k >= 1; --k) {
    out.gradient(k - 1) = (scale * power).real();
    power *= lambda;
  }
  if (!out.gradient.allFinite()) {
    out.gradient.setZero();
    out.smooth = false;
  }
  return out;
}

}  // namespace bayesid_arx
