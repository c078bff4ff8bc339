// The LMI stabilisation of thesis §5.3, problem (5.13)–(5.14), as a semidefinite
// programme for DSDP (Benson & Ye's dual-scaling interior-point solver, Debian's
// libdsdp-dev).
//
// Chilali & Gahinet (1996): every eigenvalue of Q lies in the disc |z| ≤ r iff some
// P = Pᵀ ⪰ 0 (≠ 0) gives M(Q, P) = [[rP, QP], [(QP)ᵀ, rP]] ⪰ 0 (eq. 5.11 with r = 1).
// Q is the companion matrix of A(z) (first row w^y, ones on the subdiagonal: this
// code's convention, the transpose-and-flip of the thesis' Ψ, with the same
// eigenvalues), so QP has first row ψᵀ with ψ = P w^y and rows 2..n equal to rows
// 1..n−1 of P (the J P of eq. 5.12): M is linear in (ψ, P) — the parametrisation of
// Miller & de Callafon (2013). Tr P = n fixes the scale (and keeps P away from 0).
// The quadratic objective ‖ψ − P w̃‖² enters through its epigraph: minimise t subject
// to the Schur-complement LMI [[t, dᵀ], [d, I]] ⪰ 0, d = ψ − P w̃ (⟺ t ≥ ‖d‖²).
// The estimate is then w^y = P⁻¹ψ (5.14), whose companion matrix has its eigenvalues
// in |z| ≤ r.
//
// DSDP's form is the dual  max bᵀy  s.t.  C − Σ_i y_i A_i ⪰ 0  (per block). Our LMIs
// read F₀ + Σ_i y_i F_i ⪰ 0, so C = F₀ and A_i = −F_i; b = −e_t. Variables: y₁ = t,
// y₂..y_{n+1} = ψ, then P_ij (i ≥ j) in row order except P_nn, which is eliminated by
// the trace: P_nn = n − Σ_{i<n} P_ii. Matrices are stored packed lower triangular
// (entry (i, j), i ≥ j, at i(i+1)/2 + j; DSDP does not copy them, so the arrays live
// until DSDPDestroy).
#include "lmi.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <complex>
#include <bayesid/error.hpp>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <vector>

extern "C" {
#include <dsdp/dsdp5.h>
}

namespace bayesid_stabilize {
namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

const char* stop_reason_name(DSDPTerminationReason r) {
  switch (r) {
    case DSDP_CONVERGED: return "converged";
    case DSDP_INFEASIBLE_START: return "infeasible start";
    case DSDP_SMALL_STEPS: return "small steps";
    case DSDP_INDEFINITE_SCHUR_MATRIX: return "indefinite Schur matrix";
    case DSDP_MAX_IT: return "maximum iterations";
    case DSDP_NUMERICAL_ERROR: return "numerical error";
    case DSDP_UPPERBOUND: return "objective bound reached";
    case DSDP_USER_TERMINATION: return "user termination";
    case CONTINUE_ITERATING: return "still iterating";
  }
  return "unknown";
}

const char* solution_type_name(DSDPSolutionType t) {
  switch (t) {
    case DSDP_PDUNKNOWN: return "unknown";
    case DSDP_PDFEASIBLE: return "primal and dual feasible";
    case DSDP_UNBOUNDED: return "dual unbounded, primal infeasible";
    case DSDP_INFEASIBLE: return "dual infeasible";
  }
  return "unknown";
}

/// One affine symmetric matrix F₀ + Σ y_i F_i, entries accumulated per variable.
class AffineBlock {
 public:
  AffineBlock(int size, int variables) : size_(size), terms_(static_cast<std::size_t>(variables) + 1) {}
  /// Adds coef to entry (i, j) of F_var (var 0: the constant F₀); symmetric: (i, j) and (j, i).
  void add(int var, int i, int j, double coef) {
    if (coef == 0.0) return;
    if (i < j) std::swap(i, j);
    terms_[static_cast<std::size_t>(var)][i * (i + 1) / 2 + j] += coef;
  }
  int size() const { return size_; }
  /// Hands the block to DSDP: var 0 → C = F₀, var i → A_i = −F_i.
  void install(SDPCone cone, int block) {
    index_.resize(terms_.size());
    value_.resize(terms_.size());
    for (std::size_t v = 0; v < terms_.size(); ++v) {
      for (const auto& [k, c] : terms_[v]) {
        if (c == 0.0) continue;
        index_[v].push_back(k);
        value_[v].push_back(v == 0 ? c : -c);
      }
      if (index_[v].empty()) continue;
      const int info = SDPConeSetASparseVecMat(cone, block, static_cast<int>(v), size_, 1.0, 0, index_[v].data(),
                                               value_[v].data(), static_cast<int>(index_[v].size()));
      if (info != 0) throw bayesid::NumericalError(fmt::format("lmi: DSDP refused the data of block {} (code {})", block, info));
    }
  }

 private:
  int size_;
  std::vector<std::map<int, double>> terms_;
  std::vector<std::vector<int>> index_;
  std::vector<std::vector<double>> value_;
};

struct DsdpHandle {
  DSDP dsdp = nullptr;
  ~DsdpHandle() {
    if (dsdp) DSDPDestroy(dsdp);
  }
};

void call(int info, const char* what) {
  if (info != 0) throw bayesid::NumericalError(fmt::format("lmi: DSDP failed in {} (code {})", what, info));
}

}  // namespace

LmiResult lmi_projection(const VectorXd& wt, double radius, double p_min, double gap_tolerance, int max_iterations) {
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(wt.size());
  if (n == 0) throw std::logic_error("lmi_projection: na = 0 has nothing to project");
  // Variable numbering (1-based, as DSDP's).
  const int t_var = 1;
  const auto psi_var = [](int k) { return 2 + k; };
  std::vector<int> p_index(static_cast<std::size_t>(n * n), -1);
  int m = 1 + n;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) {
      if (i == n - 1 && j == n - 1) continue;
      p_index[static_cast<std::size_t>(i * n + j)] = p_index[static_cast<std::size_t>(j * n + i)] = ++m;
    }
  // coef · P_ab added to entry (i, j) of a block, with the trace elimination of P_nn.
  const auto add_p = [&](AffineBlock& block, int i, int j, int a, int b, double coef) {
    if (a == n - 1 && b == n - 1) {
      block.add(0, i, j, coef * n);
      for (int k = 0; k < n - 1; ++k) block.add(p_index[static_cast<std::size_t>(k * n + k)], i, j, -coef);
    } else {
      block.add(p_index[static_cast<std::size_t>(a * n + b)], i, j, coef);
    }
  };
  // Block 0: the region LMI [[rP, QP], [(QP)ᵀ, rP]] ⪰ 0 (2n × 2n).
  AffineBlock region(2 * n, m);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b <= a; ++b) {
      add_p(region, a, b, a, b, radius);
      add_p(region, n + a, n + b, a, b, radius);
    }
  // Off-diagonal block X = QP at rows 0..n−1, columns n..2n−1: lower-triangle entry (n+b, a) = X_ab.
  for (int b = 0; b < n; ++b) {
    region.add(psi_var(b), n + b, 0, 1.0);                               // X_0b = ψ_b
    for (int a = 1; a < n; ++a) add_p(region, n + b, a, a - 1, b, 1.0);  // X_ab = P_{a−1, b}
  }
  // Block 1: the epigraph [[t, dᵀ], [d, I]] ⪰ 0, d = ψ − P w̃ ((n+1) × (n+1)).
  AffineBlock epigraph(n + 1, m);
  epigraph.add(t_var, 0, 0, 1.0);
  for (int k = 0; k < n; ++k) {
    epigraph.add(psi_var(k), k + 1, 0, 1.0);
    for (int j = 0; j < n; ++j) add_p(epigraph, k + 1, 0, k, j, -wt(j));
    epigraph.add(0, k + 1, k + 1, 1.0);
  }

  // Block 2: P − p_min·I ⪰ 0. (5.13) asks P ⪰ 0 only; but ‖ψ − P w̃‖² = ‖P(w − w̃)‖² can then
  // be driven toward 0 by a P that degenerates along w − w̃ (the infimum is not attained and
  // the interior-point method stalls: DSDP's "indefinite Schur matrix"). A floor on P's
  // eigenvalues (Tr P = n: their mean is 1) keeps the minimum attained and P̂⁻¹ well defined.
  AffineBlock floor(n, m);
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b <= a; ++b) add_p(floor, a, b, a, b, 1.0);
    floor.add(0, a, a, -p_min);
  }

  DsdpHandle h;
  call(DSDPCreate(m, &h.dsdp), "DSDPCreate");
  SDPCone cone = nullptr;
  call(DSDPCreateSDPCone(h.dsdp, 3, &cone), "DSDPCreateSDPCone");
  call(SDPConeSetBlockSize(cone, 0, region.size()), "SDPConeSetBlockSize");
  call(SDPConeSetBlockSize(cone, 1, epigraph.size()), "SDPConeSetBlockSize");
  call(SDPConeSetBlockSize(cone, 2, floor.size()), "SDPConeSetBlockSize");
  region.install(cone, 0);
  epigraph.install(cone, 1);
  floor.install(cone, 2);
  call(DSDPSetDualObjective(h.dsdp, t_var, -1.0), "DSDPSetDualObjective");
  // A feasible start helps the dual-scaling method: P = I (Tr P = n), ψ = 0 (Q nilpotent),
  // t = ‖w̃‖² + 1.
  call(DSDPSetY0(h.dsdp, t_var, wt.squaredNorm() + 1.0), "DSDPSetY0");
  for (int k = 0; k < n - 1; ++k) call(DSDPSetY0(h.dsdp, p_index[static_cast<std::size_t>(k * n + k)], 1.0), "DSDPSetY0");
  call(DSDPSetGapTolerance(h.dsdp, gap_tolerance), "DSDPSetGapTolerance");
  call(DSDPSetMaxIts(h.dsdp, max_iterations), "DSDPSetMaxIts");
  call(DSDPSetStandardMonitor(h.dsdp, 0), "DSDPSetStandardMonitor");
  call(DSDPSetup(h.dsdp), "DSDPSetup");
  const int solve_info = DSDPSolve(h.dsdp);
  DSDPTerminationReason reason = CONTINUE_ITERATING;
  DSDPSolutionType type = DSDP_PDUNKNOWN;
  int iterations = 0;
  double gap = 0.0, dobj = 0.0;
  DSDPStopReason(h.dsdp, &reason);
  DSDPGetSolutionType(h.dsdp, &type);
  DSDPGetIts(h.dsdp, &iterations);
  DSDPGetDualityGap(h.dsdp, &gap);
  DSDPGetDObjective(h.dsdp, &dobj);
  LmiResult out;
  out.diagnostics = {{"solver", "dsdp"},
                     {"status", stop_reason_name(reason)},
                     {"solution_type", solution_type_name(type)},
                     {"iterations", iterations},
                     {"duality_gap", gap},
                     {"variables", m},
                     {"blocks", {2 * n, n + 1, n}},
                     {"p_min", p_min}};
  // DSDP may stop on numerical trouble (short steps, an indefinite Schur matrix) at the end
  // of the path, at a point that is primal and dual feasible with a small gap: accepted when
  // the gap is within sqrt(gap_tolerance) of the objective's scale (diagnostics say so).
  const bool stalled = reason == DSDP_SMALL_STEPS || reason == DSDP_INDEFINITE_SCHUR_MATRIX;
  const bool near = stalled && type == DSDP_PDFEASIBLE && std::isfinite(gap) &&
                    std::abs(gap) <= std::sqrt(gap_tolerance) * (1.0 + std::abs(dobj));
  if (solve_info != 0 || type != DSDP_PDFEASIBLE || (reason != DSDP_CONVERGED && !near))
    throw bayesid::NumericalError(fmt::format("lmi: DSDP did not solve problem (5.13): status '{}', solution '{}' after "
                                              "{} iterations, duality gap {:.3g} (code {})",
                                              stop_reason_name(reason), solution_type_name(type), iterations, gap,
                                              solve_info));
  if (near) out.diagnostics["accepted"] = "near-optimal point at a numerical stop";
  std::vector<double> y(static_cast<std::size_t>(m));
  call(DSDPGetY(h.dsdp, y.data(), m), "DSDPGetY");
  const auto Y = [&](int var) { return y[static_cast<std::size_t>(var - 1)]; };
  out.psi.resize(n);
  for (int k = 0; k < n; ++k) out.psi(k) = Y(psi_var(k));
  out.P.resize(n, n);
  double trace = 0.0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) {
      if (i == n - 1 && j == n - 1) continue;
      out.P(i, j) = out.P(j, i) = Y(p_index[static_cast<std::size_t>(i * n + j)]);
      if (i == j) trace += out.P(i, i);
    }
  out.P(n - 1, n - 1) = n - trace;
  const Eigen::LLT<MatrixXd> llt(out.P);
  if (llt.info() != Eigen::Success || !out.P.allFinite())
    throw bayesid::NumericalError(fmt::format("lmi: DSDP returned a P̂ that is not positive definite (status '{}'): "
                                              "w^y = P̂⁻¹ψ̂ (5.14) is undefined",
                                              stop_reason_name(reason)));
  out.wy = llt.solve(out.psi);
  out.objective = (out.psi - out.P * wt).squaredNorm();
  out.diagnostics["objective"] = out.objective;
  out.diagnostics["dual_objective"] = dobj;
  out.diagnostics["p_condition"] = [&] {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(out.P, Eigen::EigenvaluesOnly);
    return es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
  }();
  out.diagnostics["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

namespace {

/// w of Π (z − λ) over `roots` (a set closed under conjugation): the coefficients c of
/// z^k + c₁z^(k−1) + … are real up to rounding, and w(j) = −c_j.
VectorXd poly_of(const std::vector<std::complex<double>>& roots) {
  std::vector<std::complex<double>> c(1, 1.0);
  for (const auto& z : roots) {
    c.push_back(0.0);
    for (std::size_t k = c.size() - 1; k >= 1; --k) c[k] -= z * c[k - 1];
  }
  VectorXd w(static_cast<Index>(roots.size()));
  for (Index j = 0; j < w.size(); ++j) w(j) = -c[static_cast<std::size_t>(j + 1)].real();
  return w;
}

}  // namespace

RootSplit split_roots(const VectorXd& wy, double threshold) {
  const Index na = wy.size();
  RootSplit out;
  if (na == 0) return out;
  Eigen::VectorXcd roots;
  if (na == 1) {
    roots = Eigen::VectorXcd::Constant(1, wy(0));
  } else {
    MatrixXd companion = MatrixXd::Zero(na, na);
    companion.row(0) = wy.transpose();
    companion.bottomLeftCorner(na - 1, na - 1).setIdentity();
    roots = Eigen::EigenSolver<MatrixXd>(companion, false).eigenvalues();
  }
  // The modulus that decides, equal for the two roots of a conjugate pair (rounding may
  // make them differ): each complex root with Im > 0 is paired with the nearest unused
  // root of Im < 0.
  std::vector<double> modulus(static_cast<std::size_t>(na));
  std::vector<bool> paired(static_cast<std::size_t>(na), false);
  for (Index i = 0; i < na; ++i) modulus[static_cast<std::size_t>(i)] = std::abs(roots(i));
  for (Index i = 0; i < na; ++i) {
    if (roots(i).imag() <= 0.0 || paired[static_cast<std::size_t>(i)]) continue;
    Index best = -1;
    for (Index j = 0; j < na; ++j)
      if (j != i && !paired[static_cast<std::size_t>(j)] && roots(j).imag() < 0.0 &&
          (best < 0 || std::abs(roots(j) - std::conj(roots(i))) < std::abs(roots(best) - std::conj(roots(i)))))
        best = j;
    if (best < 0) continue;
    paired[static_cast<std::size_t>(i)] = paired[static_cast<std::size_t>(best)] = true;
    const double m = std::max(modulus[static_cast<std::size_t>(i)], modulus[static_cast<std::size_t>(best)]);
    modulus[static_cast<std::size_t>(i)] = modulus[static_cast<std::size_t>(best)] = m;
  }
  std::vector<std::complex<double>> u, s;
  for (Index i = 0; i < na; ++i) (modulus[static_cast<std::size_t>(i)] >= threshold ? u : s).push_back(roots(i));
  out.unstable = poly_of(u);
  out.stable = poly_of(s);
  return out;
}

VectorXd multiply(const VectorXd& w1, const VectorXd& w2) {
  // Coefficients a = [1, −w]: (a₁ * a₂)(j), then back to w.
  const Index n1 = w1.size(), n2 = w2.size();
  VectorXd a1(n1 + 1), a2(n2 + 1), a = VectorXd::Zero(n1 + n2 + 1);
  a1 << 1.0, -w1;
  a2 << 1.0, -w2;
  for (Index i = 0; i <= n1; ++i)
    for (Index j = 0; j <= n2; ++j) a(i + j) += a1(i) * a2(j);
  return -a.tail(n1 + n2);
}

LmiResult lmi_projection_factor(const VectorXd& wt, double radius, double threshold, double p_min, double gap_tolerance,
                                int max_iterations) {
  const auto start = std::chrono::steady_clock::now();
  if (!(threshold < radius)) throw std::logic_error("lmi_projection_factor: the threshold must lie below the radius");
  const RootSplit split = split_roots(wt, threshold);
  if (split.unstable.size() == 0)
    throw std::logic_error("lmi_projection_factor: no root of modulus >= threshold (the forward model is stable)");
  LmiResult out = lmi_projection(split.unstable, radius, p_min, gap_tolerance, max_iterations);
  out.wy = multiply(out.wy, split.stable);
  out.diagnostics["scope"] = "factor";
  out.diagnostics["factor_degree"] = split.unstable.size();
  out.diagnostics["threshold"] = threshold;
  out.diagnostics["factor_residual"] = (multiply(split.unstable, split.stable) - wt).norm();
  out.diagnostics["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace bayesid_stabilize
