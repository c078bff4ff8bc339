// Random Fourier features of the Gaussian kernel (thesis eq. 6.15–6.18), shared by the
// models of this plugin (rff.cpp: NP, SP, SP2, SPK). See the top of rff.cpp for the
// formulas, the limit kernel and ∂φ/∂τ.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <random>

#include "trig.hpp"

namespace bayesid::rff {

class RandomFeatures {
 public:
  RandomFeatures(Eigen::Index d, std::uint64_t seed, bool bias) : d_(d), seed_(seed), bias_(bias) {}

  /// c = 2d (+1 with the bias).
  [[nodiscard]] Eigen::Index dim() const noexcept { return 2 * d_ + (bias_ ? 1 : 0); }

  /// Φ(τ) (N × c) of the rows of x (N × n_x) and, when `dphi` is non-null, ∂Φ/∂τ.
  [[nodiscard]] Eigen::MatrixXd operator()(const Eigen::MatrixXd& x, double tau, Eigen::MatrixXd* dphi) const {
    Eigen::MatrixXd phi;
    into(x, tau, phi, dphi);
    return phi;
  }
  /// The same into `phi` (and *dphi), which keep their storage when already N × c: ml
  /// evaluates the statistics about a hundred times, and at N = 1000, c = 400 each fresh
  /// Φ is 3.2 MB of new pages (page faults cost as much as the trigonometry).
  void into(const Eigen::MatrixXd& x, double tau, Eigen::MatrixXd& phi, Eigen::MatrixXd* dphi) const {
    thread_local Eigen::MatrixXd a;
    a.noalias() = x * frequencies(x.cols()).transpose();
    angles_into(a, tau, phi, dphi);
  }

  /// Φ(τ) from the angles a_j = ω_jᵀx of every row (N × d) and, when `dphi` is non-null,
  /// ∂Φ/∂τ.
  [[nodiscard]] Eigen::MatrixXd of_angles(const Eigen::MatrixXd& a, double tau, Eigen::MatrixXd* dphi) const {
    Eigen::MatrixXd phi;
    angles_into(a, tau, phi, dphi);
    return phi;
  }
  void angles_into(const Eigen::MatrixXd& a, double tau, Eigen::MatrixXd& phi, Eigen::MatrixXd* dphi) const {
    const double s = scale();
    const Eigen::Index N = a.rows(), c = dim();
    phi.resize(N, c);
    if (dphi) dphi->resize(N, c);
    // Column-major, the cosine block Φ[:, 0:d] and the sine block Φ[:, d:2d] are each N·d
    // contiguous values, in the order of the angles a: one call fills both (trig.hpp: libmvec,
    // 4 angles a vector, so one streamed row's d angles are d/4 calls, not d padded ones).
    scaled_cos_sin(a.data(), static_cast<std::size_t>(N * d_), tau, s, phi.data(), phi.col(d_).data());
    if (dphi) {
      // ∂Φ/∂τ straight from Φ (no N × d temporaries).
      const Eigen::Index nd = N * d_;
      const double* aa = a.data();
      const double* pc = phi.data();
      const double* ps = phi.col(d_).data();
      double* dc = dphi->data();
      double* ds = dphi->col(d_).data();
      for (Eigen::Index i = 0; i < nd; ++i) {
        dc[i] = ps[i] * (aa[i] / (tau * tau));
        ds[i] = -pc[i] * (aa[i] / (tau * tau));
      }
    }
    if (bias_) phi.col(2 * d_).setOnes();
    if (dphi && bias_) dphi->col(2 * d_).setZero();
  }

  /// ∂Φ along a direction of the angles: Φ = of_angles(a, τ) and `da` = ∂a/∂h (N × d) give
  /// ∂Φ/∂h = [−sin(a/τ) ∘ da/τ, cos(a/τ) ∘ da/τ]·d^{-1/2} (the bias column does not move).
  [[nodiscard]] Eigen::MatrixXd along(const Eigen::MatrixXd& phi, const Eigen::MatrixXd& da, double tau) const {
    Eigen::MatrixXd dphi;
    along_into(phi, da, tau, dphi);
    return dphi;
  }
  /// The same into `dphi`, reusing its storage.
  void along_into(const Eigen::MatrixXd& phi, const Eigen::MatrixXd& da, double tau, Eigen::MatrixXd& dphi) const {
    dphi.resize(phi.rows(), dim());
    dphi.leftCols(d_).array() = -phi.middleCols(d_, d_).array() * da.array() / tau;
    dphi.middleCols(d_, d_).array() = phi.leftCols(d_).array() * da.array() / tau;
    if (bias_) dphi.col(2 * d_).setZero();
  }

  /// ω_1..ω_d ~ N(0, I_nx) (rows), a function of (seed, nx) only.
  [[nodiscard]] Eigen::MatrixXd frequencies(Eigen::Index nx) const {
    std::mt19937_64 rng(seed_);
    std::normal_distribution<double> normal;
    Eigen::MatrixXd omega(d_, nx);
    for (Eigen::Index j = 0; j < d_; ++j)
      for (Eigen::Index i = 0; i < nx; ++i) omega(j, i) = normal(rng);
    return omega;
  }

 private:
  [[nodiscard]] double scale() const noexcept { return 1.0 / std::sqrt(static_cast<double>(d_)); }

  Eigen::Index d_;
  std::uint64_t seed_;
  bool bias_;
};

}  // namespace bayesid::rff
