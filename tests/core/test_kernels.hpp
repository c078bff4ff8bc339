// Kernels defined inside the core tests, so that the numerical core is tested
// independently of the kernel plugins: an AR(1) kernel with a closed-form tridiagonal
// inverse (exercises the fast path) and a squared-exponential kernel (generic path).
#pragma once

#include <bayesid/interfaces.hpp>
#include <memory>

namespace bayesid::test {

/// K(i, j) = λ ρ^|i−j|, λ ≥ 0, −1 ≤ ρ ≤ 1; K⁻¹ tridiagonal when λ > 0, |ρ| < 1.
std::shared_ptr<const Kernel> ar1_kernel();
/// K(i, j) = λ exp(−(i−j)² / (2ℓ²)), λ ≥ 0, ℓ ∈ [0.1, 50]; no tridiagonal inverse.
std::shared_ptr<const Kernel> se_kernel();

}  // namespace bayesid::test
