// Derivative-free input locations (thesis §6.4, eq. 6.57–6.60): instead of x(s) = [q; q̇; q̈]
// with numerically differentiated q̇, q̈, the random features see
//     x̃(s) = R q(s⁻),   q(s⁻) = [q(s); q(s−1); …; q(s−M)],   R = C ⊗ I_n,
// k features per joint, each a causal FIR filter of the joint positions with the coefficients
// of one row of C (k × (M+1)); x̃ stacks feature 1 of every joint, then feature 2, … (the
// r_fᵀ ⊗ I_n rows of 6.60). C's entries are functions of hyperparameters that `ml` tunes with
// the rest, through the exact ∂Φ/∂h (rff.cpp):
//   fva  (6.58–6.59, k = 3): row 1 = [1, 0, …] (the positions), row 2 the backward
//        difference through the first-order low pass z/(z − β1), scaled by α1; row 3 the
//        second difference through z/(z − β2), scaled by α2:
//          C(2, 0) = α1,  C(2, t) = α1 β1^{t−1}(β1 − 1)                 (t ≥ 1)
//          C(3, 0) = α2,  C(3, 1) = α2(β2 − 2),  C(3, t) = α2 β2^{t−2}(β2 − 1)²  (t ≥ 2)
//        η = [α1, β1, α2, β2], independent of M.
//   fsf  (6.60): rows 2..k free (the (k − 1)(M + 1) hyperparameters r2_0 … rk_M); row 1 fixed
//        to [1, 0, …, 0] (positions are measured accurately).
// Starting values: feature f (order p = f − 1) starts as α(1 − z⁻¹)^p z/(z − β0) truncated at M
// lags, β0 = 0.5 and α = (1 − β0)/ts^p, so at low frequency the features start as q, q̇, q̈ in
// the units of the record's sampling time `ts` (the DC gain of z/(z − β) is 1/(1 − β)); for
// p = 1, 2 this is FVA's start. Features of order p ≥ 3 (FSF with k ≥ 4) start at zero: a jerk
// in units of ts³ would dominate the isotropic kernel's distances (at ts = 0.05 its gain is
// 4000), and the least-squares σ² at the start with it (σ² = 34 against 0.006 for k = 3 on the
// §6.5 arm: an optimum 45000 worse in −2 log p). At zero the k-feature model starts where the
// (k − 1)-feature one does, and ml turns the feature on if the evidence wants it.
//
// Before the record's first sample the positions are held at q(1) (the arm at rest where the
// record starts), so the first M rows have zero difference features, not a jump from 0.
#pragma once

#include <fmt/format.h>

#include <Eigen/Core>
#include <bayesid/core.hpp>
#include <cmath>
#include <vector>

namespace bayesid::rff {

class Locations {
 public:
  enum class Kind { fva, fsf };
  static constexpr double beta0 = 0.5;

  Locations(Kind kind, Eigen::Index lags, Eigen::Index features, double ts)
      : kind_(kind), lags_(lags), features_(kind == Kind::fva ? 3 : features), ts_(ts) {}

  [[nodiscard]] Kind kind() const noexcept { return kind_; }
  [[nodiscard]] Eigen::Index lags() const noexcept { return lags_; }
  /// k, features per joint.
  [[nodiscard]] Eigen::Index features() const noexcept { return features_; }
  /// Number of hyperparameters: 4 (fva) or (k − 1)(M + 1) (fsf).
  [[nodiscard]] Eigen::Index count() const noexcept { return kind_ == Kind::fva ? 4 : (features_ - 1) * (lags_ + 1); }

  /// The hyperparameters in η's order, with their boxes and starting values.
  [[nodiscard]] std::vector<Hyper> hyperparameters() const {
    std::vector<Hyper> out;
    if (kind_ == Kind::fva) {
      const auto alpha = [&](int p) {
        const double a0 = (1 - beta0) / std::pow(ts_, p);
        return Hyper{.name = fmt::format("alpha{}", p),
                     .lower = a0 * 1e-4,
                     .upper = a0 * 1e4,
                     .initial = a0,
                     .log = true,
                     .magnitude = false,
                     .doc = p == 1 ? "gain of the velocity-like feature (eq. 6.58; starts at (1 − β0)/ts)"
                                   : "gain of the acceleration-like feature (eq. 6.58; starts at (1 − β0)/ts²)",
                     .grid = {a0}};
      };
      const auto beta = [&](int p) {
        return Hyper{.name = fmt::format("beta{}", p),
                     .lower = 0.0,
                     .upper = 0.99,
                     .initial = beta0,
                     .log = false,
                     .magnitude = false,
                     .doc = fmt::format("pole of the low pass z/(z − β) of the {} feature (eq. 6.58)",
                                        p == 1 ? "velocity-like" : "acceleration-like"),
                     .grid = {beta0}};
      };
      out = {alpha(1), beta(1), alpha(2), beta(2)};
      return out;
    }
    for (Eigen::Index f = 1; f < features_; ++f) {
      const Eigen::VectorXd c0 = start_row(f);
      for (Eigen::Index l = 0; l <= lags_; ++l)
        out.push_back(Hyper{.name = fmt::format("r{}_{}", f + 1, l),
                            .lower = -HUGE_VAL,
                            .upper = HUGE_VAL,
                            .initial = c0(l),
                            .log = false,
                            .magnitude = false,
                            .doc = "coefficient of a structure-free feature (eq. 6.60): lag l of feature f",
                            .grid = {c0(l)}});
    }
    return out;
  }

  /// C (k × (M+1)) at the hyperparameters h (count() of them) and, when `dc` is non-null,
  /// ∂C/∂h_i for every i.
  [[nodiscard]] Eigen::MatrixXd coefficients(const Eigen::VectorXd& h, std::vector<Eigen::MatrixXd>* dc) const {
    const Eigen::Index M = lags_;
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(features_, M + 1);
    C(0, 0) = 1.0;
    if (dc) dc->assign(static_cast<std::size_t>(count()), Eigen::MatrixXd::Zero(features_, M + 1));
    if (kind_ == Kind::fsf) {
      for (Eigen::Index f = 1; f < features_; ++f)
        for (Eigen::Index l = 0; l <= M; ++l) {
          const Eigen::Index i = (f - 1) * (M + 1) + l;
          C(f, l) = h(i);
          if (dc) (*dc)[static_cast<std::size_t>(i)](f, l) = 1.0;
        }
      return C;
    }
    const double a1 = h(0), b1 = h(1), a2 = h(2), b2 = h(3);
    // Row 2: α1 [1, (β1 − 1), β1(β1 − 1), …].
    C(1, 0) = a1;
    for (Eigen::Index t = 1; t <= M; ++t) C(1, t) = a1 * std::pow(b1, t - 1) * (b1 - 1);
    // Row 3: α2 [1, β2 − 2, (β2 − 1)², β2(β2 − 1)², …].
    C(2, 0) = a2;
    if (M >= 1) C(2, 1) = a2 * (b2 - 2);
    for (Eigen::Index t = 2; t <= M; ++t) C(2, t) = a2 * std::pow(b2, t - 2) * (b2 - 1) * (b2 - 1);
    if (dc) {
      auto& da1 = (*dc)[0];
      auto& db1 = (*dc)[1];
      auto& da2 = (*dc)[2];
      auto& db2 = (*dc)[3];
      da1.row(1) = C.row(1) / a1;
      da2.row(2) = C.row(2) / a2;
      // ∂/∂β of β^{t−1}(β − 1) = (t − 1)β^{t−2}(β − 1) + β^{t−1}
      for (Eigen::Index t = 1; t <= M; ++t)
        db1(1, t) = a1 * ((t >= 2 ? static_cast<double>(t - 1) * std::pow(b1, t - 2) * (b1 - 1) : 0.0) + std::pow(b1, t - 1));
      // ∂/∂β of (β − 2) = 1;  of β^{t−2}(β − 1)² = (t − 2)β^{t−3}(β − 1)² + 2β^{t−2}(β − 1)
      if (M >= 1) db2(2, 1) = a2;
      for (Eigen::Index t = 2; t <= M; ++t)
        db2(2, t) = a2 * ((t >= 3 ? static_cast<double>(t - 2) * std::pow(b2, t - 3) * (b2 - 1) * (b2 - 1) : 0.0) +
                          2 * std::pow(b2, t - 2) * (b2 - 1));
    }
    return C;
  }

  /// X̃ (N × k·n) of the positions q (N × n) for the coefficients C: column f·n + j is
  /// Σ_l C(f, l) q_j(s − l), q held at its first row before the record.
  [[nodiscard]] Eigen::MatrixXd map(const Eigen::MatrixXd& q, const Eigen::MatrixXd& C) const {
    const Eigen::Index N = q.rows(), n = q.cols();
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(N, features_ * n);
    for (Eigen::Index l = 0; l <= lags_; ++l) {
      bool any = false;
      for (Eigen::Index f = 0; f < features_; ++f) any = any || C(f, l) != 0.0;
      if (!any || N == 0) continue;
      const Eigen::MatrixXd ql = lagged(q, l);
      for (Eigen::Index f = 0; f < features_; ++f)
        if (C(f, l) != 0.0) x.middleCols(f * n, n) += C(f, l) * ql;
    }
    return x;
  }

  /// q(s − l) of every row s (N × n), held at q's first row before the record.
  [[nodiscard]] static Eigen::MatrixXd lagged(const Eigen::MatrixXd& q, Eigen::Index l) {
    const Eigen::Index N = q.rows();
    Eigen::MatrixXd out(N, q.cols());
    const Eigen::Index held = std::min(l, N);
    for (Eigen::Index s = 0; s < held; ++s) out.row(s) = q.row(0);
    if (N > l) out.bottomRows(N - l) = q.topRows(N - l);
    return out;
  }

 private:
  /// Row f (0-based, order p = f) of the starting C: α(1 − z⁻¹)^p/(1 − β0 z⁻¹), M + 1 terms;
  /// zero for p ≥ 3 (see the file comment).
  [[nodiscard]] Eigen::VectorXd start_row(Eigen::Index p) const {
    if (p >= 3) return Eigen::VectorXd::Zero(lags_ + 1);
    Eigen::VectorXd diff = Eigen::VectorXd::Zero(p + 1);  // (1 − z⁻¹)^p
    diff(0) = 1.0;
    for (Eigen::Index k = 0; k < p; ++k)
      for (Eigen::Index i = k + 1; i >= 1; --i) diff(i) -= diff(i - 1);
    const double alpha = (1 - beta0) / std::pow(ts_, static_cast<double>(p));
    Eigen::VectorXd c = Eigen::VectorXd::Zero(lags_ + 1);
    for (Eigen::Index l = 0; l <= lags_; ++l) {
      double v = 0.0;
      for (Eigen::Index i = 0; i <= std::min(l, p); ++i) v += diff(i) * std::pow(beta0, static_cast<double>(l - i));
      c(l) = alpha * v;
    }
    return c;
  }

  Kind kind_;
  Eigen::Index lags_;
  Eigen::Index features_;
  double ts_;
};

}  // namespace bayesid::rff
