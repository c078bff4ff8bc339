#pragma once
// The dense kernels of the numerical core (DESIGN.md §2): the c×c Cholesky factorisation
// and triangular inverse that every evidence evaluation, posterior and online update
// costs, through LAPACK/BLAS — OpenBLAS, which picks the CPU's own kernels (AVX2, AVX-512)
// at run time. Eigen's portable ones are 2–2.5× slower at the sizes of this project's
// priors (c = 50…400; docs/architecture.md, "Dense kernels"). Anything O(c²) stays in
// Eigen.
#include <Eigen/Core>
#include <string>

namespace bayesid::dense {

// A = LLᵀ: the lower triangle of A is overwritten by L (the strict upper triangle is neither
// read nor written). False when A is not numerically positive definite or holds a NaN; A's
// lower triangle is then partly overwritten.
[[nodiscard]] bool cholesky_lower(Eigen::Ref<Eigen::MatrixXd> A) noexcept;

// X = L⁻¹ for the lower-triangular L (its strict upper triangle is not read); X's strict
// upper triangle is set to zero. X is c×c and must not overlap L; X = L (in place) is
// allowed through lower_inverse_in_place.
void lower_inverse(const Eigen::Ref<const Eigen::MatrixXd>& L, Eigen::Ref<Eigen::MatrixXd> X) noexcept;
void lower_inverse_in_place(Eigen::Ref<Eigen::MatrixXd> L) noexcept;

// B ← (LLᵀ)⁻¹B from the factor of cholesky_lower, and B ← L⁻¹B (L's strict upper triangle
// is not read).
void cholesky_solve(const Eigen::Ref<const Eigen::MatrixXd>& L, Eigen::Ref<Eigen::MatrixXd> B) noexcept;
void lower_solve(const Eigen::Ref<const Eigen::MatrixXd>& L, Eigen::Ref<Eigen::MatrixXd> B) noexcept;

// Z = LᵀL, the whole symmetric matrix, for the lower-triangular L (its strict upper
// triangle is not read): M⁻¹ = L⁻ᵀL⁻¹ from X = L⁻¹. Z must not overlap L.
void lower_gram(const Eigen::Ref<const Eigen::MatrixXd>& L, Eigen::Ref<Eigen::MatrixXd> Z) noexcept;

// Products over the N rows of a regressor (the statistics R = ΦᵀWΦ, r = ΦᵀWY and their
// derivatives): C's lower triangle ← α AᵀA + β C (syrk), C ← α AᵀB + β C (gemm), C's
// lower triangle ← α (AᵀB + BᵀA) + β C (syr2k). A and B have the same rows; C is not read
// when β = 0. symmetrize_lower copies the lower triangle onto the upper one.
void gram_lower(const Eigen::Ref<const Eigen::MatrixXd>& A, Eigen::Ref<Eigen::MatrixXd> C, double alpha = 1.0,
                double beta = 0.0) noexcept;
void cross_product(const Eigen::Ref<const Eigen::MatrixXd>& A, const Eigen::Ref<const Eigen::MatrixXd>& B,
                   Eigen::Ref<Eigen::MatrixXd> C, double alpha = 1.0, double beta = 0.0) noexcept;
// C ← α AB + β C (gemm without transposes; C is not read when β = 0): the rows times a c × c
// matrix (MarginalLikelihood's ΦΞ).
void product(const Eigen::Ref<const Eigen::MatrixXd>& A, const Eigen::Ref<const Eigen::MatrixXd>& B,
             Eigen::Ref<Eigen::MatrixXd> C, double alpha = 1.0, double beta = 0.0) noexcept;
void symmetric_cross_lower(const Eigen::Ref<const Eigen::MatrixXd>& A, const Eigen::Ref<const Eigen::MatrixXd>& B,
                           Eigen::Ref<Eigen::MatrixXd> C, double alpha = 1.0, double beta = 0.0) noexcept;
void symmetrize_lower(Eigen::Ref<Eigen::MatrixXd> C) noexcept;

// The library behind these kernels, as it reports itself ("OpenBLAS 0.3.21 DYNAMIC_ARCH …
// Zen SINGLE_THREADED"), for benchmarks and `bayesid version`.
[[nodiscard]] std::string backend();

}  // namespace bayesid::dense
