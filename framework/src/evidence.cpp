// The marginal likelihood −2 log p(Y | η, σ²), its gradient and the posterior, from
// c×c factorisations of the sufficient statistics (DESIGN.md §2, §9; thesis eq.
// 2.46–2.59, 4.12–4.13; Chen & Ljung 2013). Derivations: docs/algorithms.md.
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <optional>
#include <limits>
#include <numbers>

#include "bayesid/core.hpp"
#include "bayesid/dense.hpp"
#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "prior_scratch.hpp"

namespace bayesid {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

constexpr double log_2pi = 1.8378770664093454835606594728112;  // log(2π)

// Σ_i a_i d_i + 2 Σ_i b_i s_i: the trace of a symmetric matrix with band (a, b)
// against a symmetric tridiagonal matrix (d, s).
double band_dot(const VectorXd& a, const VectorXd& b, const VectorXd& d, const VectorXd& s) {
  return a.dot(d) + 2.0 * b.dot(s);
}

// xᵀ T x for the symmetric tridiagonal T = (d, s).
double tridiagonal_form(const Eigen::Ref<const VectorXd>& x, const VectorXd& d, const VectorXd& s) {
  const Index n = x.size();
  double q = x.cwiseAbs2().dot(d);
  if (n > 1) q += 2.0 * s.dot(x.head(n - 1).cwiseProduct(x.tail(n - 1)));
  return q;
}

}  // namespace

// Every c- and c×c-sized buffer of both paths, sized once (at construction, the
// generic path's at its first use), so
// that an evaluation allocates nothing after the first call (the first call lets
// the kernels size their outputs: TridiagonalInverse, K, ∂K). Eigen's products and
// factorisations then run in place; their packing buffers are on the stack up to
// EIGEN_STACK_ALLOCATION_LIMIT (128 KiB: c ≲ 120 for one c×c panel), beyond which
// Eigen allocates them per product (O(1) allocations against O(c³) flops).
struct MarginalLikelihood::Buffers {
  // The generic path's buffers are sized on its first use (most priors never need it).
  explicit Buffers(Index c, Index h, Index m, Index p)
      : eta(h), M(c, c), Linv(c, c), zdiag(c), zsub(std::max<Index>(c - 1, 0)), alpha(c, m),
        rt(c, m), yyt(m), beta(p), jacobian(p, h), dbeta(p), gbeta(p) {}
  void size_generic(Index c) {
    const Index m = rt.cols();
    for (MatrixXd* x : {&K, &Lt, &RL, &S, &X, &Q, &Cinv}) x->resize(c, c);
    for (MatrixXd* x : {&w, &v, &u, &bvec, &vp}) x->resize(c, m);
    for (VectorXd* x : {&d, &tmp}) x->resize(c);
    // Constructed in place (GCC 12 at -O2 reports the move-assignment of a fresh
    // decomposition as a use of its uninitialised members).
    ldlt.emplace(c);
  }
  VectorXd eta;     // the evaluation point, copied (callers may pass a segment)
  TridiagonalInverse tri;
  Prior::Scratch prior;
  MatrixXd M;       // σ²T + R, then its Cholesky factor (lower; dense::cholesky_lower)
  MatrixXd Linv;    // L⁻¹
  VectorXd zdiag, zsub;
  MatrixXd alpha;   // M⁻¹ r̃_k, one column per output (the posterior means)
  // The outputs' right-hand sides with the mean taken out: r̃_k = r_k − ΦᵀWΨ_kβ and
  // ỹ_kᵀWỹ_k (prepare()); β(η), ∂β/∂η, ∂value/∂β, G_kβ.
  MatrixXd rt;
  VectorXd yyt, beta;
  MatrixXd jacobian;
  VectorXd dbeta, gbeta;
  // generic path (w, v, u, bvec, vp: one column per output); S = σ²I + L̃ᵀRL̃, then its
  // Cholesky factor C (lower)
  MatrixXd K, Lt, RL, S, X, Q, Cinv;
  MatrixXd w, v, u, bvec, vp;
  VectorXd d, tmp;
  std::vector<MatrixXd> dK;
  std::optional<Eigen::LDLT<MatrixXd>> ldlt;
  // direction_term's factors: the fast path's (M⁻¹ = Z = L⁻ᵀL⁻¹ and α) when `fast_factors`,
  // else the generic path's (L̃, the Cholesky of S, u). `sigma2`: the last evaluate()'s σ².
  bool fast_factors = false;
  MatrixXd Z;
  double sigma2 = 0.0;
  // The mean prior's terms (Prior::add_mean_prior; mean_prior()): Ξ = (R + σ²K⁻¹)⁻¹ (or
  // L̃S⁻¹L̃ᵀ), Zm = ΞC with C = [ΦᵀWΨ_1 … ΦᵀWΨ_m] (c × pm), Vm = (C − RZm)/σ² = [ΦᵀΣ_Y⁻¹Ψ_k],
  // G = Σ_kΨ_kᵀΣ_Y⁻¹Ψ_k, K_β and K_β⁻¹, H = K_β⁻¹ + G and H⁻¹, b = K_β⁻¹β, Wm = [Z_kH⁻¹].
  MatrixXd mpZ, mpV, mpW, mpG, mpK, mpKinv, mpH, mpHinv, mpOmega;
  VectorXd mpb;
  std::vector<MatrixXd> mpdK;
};

MarginalLikelihood::MarginalLikelihood(const Stats& stats, const Prior& prior)
    : stats_(&stats), prior_(&prior) {
  if (stats.dim() != prior.dim())
    throw std::invalid_argument(fmt::format("bayesid::MarginalLikelihood: statistics of dimension {} but a prior of "
                                            "dimension {}",
                                            stats.dim(), prior.dim()));
  if (stats.mean_dim() != prior.mean_dim())
    throw std::invalid_argument(fmt::format("bayesid::MarginalLikelihood: statistics with {} mean regressors but a "
                                            "prior with a mean of {} coefficients",
                                            stats.mean_dim(), prior.mean_dim()));
  if (prior.has_mean_prior() && prior.mean_dim() == 0)
    throw std::invalid_argument("bayesid::MarginalLikelihood: a prior on the mean's coefficients without a mean");
  buffers_ = std::make_unique<Buffers>(stats.dim(), prior.hyper_count(), stats.outputs(), stats.mean_dim());
}

// The Gaussian prior β ~ N(0, K_β) on the mean's coefficients (Prior::add_mean_prior): from
// the factors of the path just taken (the fast path's Cholesky factor of M in b.M, or the
// generic path's L̃ and the Cholesky factor of S), with Ξ = (R + σ²K⁻¹)⁻¹ = L̃S⁻¹L̃ᵀ,
//   Σ_Y⁻¹ = (W − WΦΞΦᵀW)/σ²,   G = Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k = (1/σ²) Σ_k (Ψ_kᵀWΨ_k − C_kᵀZ_k),   Z_k = ΞC_k,
//   E = βᵀK_β⁻¹β + log det K_β + log det H,   H = K_β⁻¹ + G,
// and with `gradient` (docs/algorithms.md, "A Gaussian mean"), V_k = ΦᵀΣ_Y⁻¹Ψ_k = (C_k − RZ_k)/σ²:
//   ∂E/∂β = 2K_β⁻¹β (through ∂β/∂η),
//   ∂E/∂ξ_j = −bᵀ∂K_βb + tr(K_β⁻¹∂K_β) − tr(H⁻¹K_β⁻¹∂K_βK_β⁻¹),   b = K_β⁻¹β,
//   ∂E/∂η_j = −Σ_k tr(H⁻¹V_kᵀ∂K V_k)   (fast path: Σ_k tr(H⁻¹Z_kᵀ∂T Z_k), V_k = TZ_k),
//   ∂E/∂σ² = −tr(H⁻¹(G − Σ_k Z_kᵀV_k))/σ².
// The parts that flow through the regressors (Φ(τ)) are direction_term's. O(c²pm) a call.
void MarginalLikelihood::mean_prior(const VectorXd& eta, double sigma2, bool gradient, bool fast_path, Evidence& out) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim(), m = st.outputs(), p = st.mean_dim();
  const MatrixXd& C = st.mean_cross;
  if (fast_path) {
    b.mpZ = C;
    dense::cholesky_solve(b.M, b.mpZ);
  } else {
    b.mpV.noalias() = b.Lt.transpose() * C;
    dense::cholesky_solve(b.S, b.mpV);
    b.mpZ.noalias() = b.Lt * b.mpV;
  }
  b.mpG.setZero(p, p);
  for (Index k = 0; k < m; ++k) {
    b.mpG += st.mean_gram.middleCols(k * p, p);
    b.mpG.noalias() -= C.middleCols(k * p, p).transpose() * b.mpZ.middleCols(k * p, p);
  }
  b.mpG = (0.5 / sigma2) * (b.mpG + b.mpG.transpose()).eval();  // (eval: the transpose aliases)
  prior_->mean_prior_matrix(eta, b.mpK);
  const Eigen::LLT<MatrixXd> kllt(b.mpK);
  if (kllt.info() != Eigen::Success)
    throw NumericalError("the prior covariance of the mean's coefficients is not positive definite", "evidence");
  b.mpKinv = kllt.solve(MatrixXd::Identity(p, p));
  b.mpH = b.mpKinv + b.mpG;
  const Eigen::LLT<MatrixXd> hllt(b.mpH);
  if (hllt.info() != Eigen::Success)
    throw NumericalError("K_β⁻¹ + Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k is not positive definite", "evidence");
  b.mpHinv = hllt.solve(MatrixXd::Identity(p, p));
  b.mpb = kllt.solve(b.beta);
  double logdet = 0.0;
  for (Index i = 0; i < p; ++i)
    logdet += 2.0 * (std::log(kllt.matrixLLT()(i, i)) + std::log(hllt.matrixLLT()(i, i)));
  out.value += b.beta.dot(b.mpb) + logdet;
  b.mpW.resize(c, p * m);
  for (Index k = 0; k < m; ++k) b.mpW.middleCols(k * p, p).noalias() = b.mpZ.middleCols(k * p, p) * b.mpHinv;
  if (!gradient) return;

  out.d_eta.noalias() += b.jacobian.transpose() * (2.0 * b.mpb);
  // The mean prior's own hyperparameters ξ.
  prior_->mean_prior_gradient(eta, b.mpdK);
  const Prior::Group& g = prior_->mean_prior_group();
  for (Index j = g.first; j < g.first + g.count; ++j) {
    const MatrixXd& dK = b.mpdK[static_cast<std::size_t>(j)];
    const MatrixXd kdk = b.mpKinv * dK * b.mpKinv;
    const double ld = (b.mpKinv.cwiseProduct(dK)).sum() - (b.mpHinv.cwiseProduct(kdk)).sum();
    out.d_eta(j) += -b.mpb.dot(dK * b.mpb) + ld;
    out.d_logdet(j) += ld;
  }
  // θ's prior (K's hyperparameters).
  b.mpV = C;
  b.mpV.noalias() -= st.R * b.mpZ;
  b.mpV /= sigma2;
  const Index h = prior_->hyper_count();
  if (fast_path) {
    // Band of Ω' = Σ_k Z_kH⁻¹Z_kᵀ (row-wise dots of W_k = Z_kH⁻¹ with Z_k).
    VectorXd od = VectorXd::Zero(c), os = VectorXd::Zero(std::max<Index>(c - 1, 0));
    for (Index i = 0; i < c; ++i) od(i) = b.mpW.row(i).dot(b.mpZ.row(i));
    for (Index i = 0; i + 1 < c; ++i) os(i) = 0.5 * (b.mpW.row(i + 1).dot(b.mpZ.row(i)) + b.mpW.row(i).dot(b.mpZ.row(i + 1)));
    for (Index j = 0; j < h; ++j) {
      const double t = band_dot(od, os, b.tri.ddiag[static_cast<std::size_t>(j)], b.tri.dsub[static_cast<std::size_t>(j)]);
      out.d_eta(j) += t;
      out.d_logdet(j) += t;
    }
  } else {
    // Ω = Σ_k V_kH⁻¹V_kᵀ against ∂K (b.dK from generic()).
    b.mpOmega.setZero(c, c);
    for (Index k = 0; k < m; ++k)
      b.mpOmega.noalias() += b.mpV.middleCols(k * p, p) * b.mpHinv * b.mpV.middleCols(k * p, p).transpose();
    for (Index j = 0; j < h; ++j) {
      const MatrixXd& dK = b.dK[static_cast<std::size_t>(j)];
      if (dK.rows() != c) continue;
      const double t = -b.mpOmega.cwiseProduct(dK).sum();
      out.d_eta(j) += t;
      out.d_logdet(j) += t;
    }
  }
  MatrixXd dg = b.mpG;
  for (Index k = 0; k < m; ++k)
    dg.noalias() -= b.mpZ.middleCols(k * p, p).transpose() * b.mpV.middleCols(k * p, p);
  out.d_sigma2 += -b.mpHinv.cwiseProduct(dg).sum() / sigma2;
}

// The mean prior's part of a direction (Φ moving): ∂E/∂s = tr(H⁻¹ ∂G), with
//   ∂G = (1/σ²) Σ_k [∂(Ψ_kᵀWΨ_k) − ∂C_kᵀZ_k − Z_kᵀ∂C_k + Z_kᵀ∂R Z_k]   (∂Ξ = −Ξ ∂R Ξ).
double MarginalLikelihood::mean_prior_direction(const Stats& direction, double sigma2) const {
  const Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index m = st.outputs(), p = st.mean_dim();
  double t = 0.0;
  if (direction.mean_gram.size() > 0)
    for (Index k = 0; k < m; ++k) t += b.mpHinv.cwiseProduct(direction.mean_gram.middleCols(k * p, p)).sum();
  if (direction.mean_cross.size() > 0) t -= 2.0 * direction.mean_cross.cwiseProduct(b.mpW).sum();
  const MatrixXd dRZ = direction.R * b.mpZ;
  t += dRZ.cwiseProduct(b.mpW).sum();
  return t / sigma2;
}

// r̃_k, ỹ_kᵀWỹ_k and (with `gradient`) ∂β/∂η into the buffers. Without a mean, r̃ = r.
void MarginalLikelihood::prepare(const VectorXd& eta, bool gradient) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index m = st.outputs(), p = st.mean_dim();
  if (st.r_more.cols() != m - 1 || st.yy_more.size() != m - 1 || b.rt.cols() != m || b.rt.rows() != st.dim())
    throw std::invalid_argument("bayesid::MarginalLikelihood: the statistics changed shape since construction");
  b.rt.col(0) = st.r;
  b.yyt(0) = st.yy;
  if (m > 1) {
    b.rt.rightCols(m - 1) = st.r_more;
    b.yyt.tail(m - 1) = st.yy_more;
  }
  if (p == 0) return;
  prior_->mean(eta, b.beta, gradient ? &b.jacobian : nullptr);
  for (Index k = 0; k < m; ++k) {
    b.rt.col(k).noalias() -= st.mean_cross.middleCols(k * p, p) * b.beta;
    b.gbeta.noalias() = st.mean_gram.middleCols(k * p, p) * b.beta;
    b.yyt(k) += b.beta.dot(b.gbeta) - 2.0 * st.mean_rhs.col(k).dot(b.beta);
  }
}

// ∂value/∂β = (1/σ²) Σ_k (2G_kβ − 2q_k + 2P_kᵀθ̂_k), θ̂_k = column k of `theta`; d_eta += Jᵀ ∂value/∂β.
void MarginalLikelihood::mean_gradient(const MatrixXd& theta, double sigma2, Evidence& out) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index m = st.outputs(), p = st.mean_dim();
  if (p == 0) return;
  b.dbeta.setZero();
  for (Index k = 0; k < m; ++k) {
    b.dbeta.noalias() += st.mean_gram.middleCols(k * p, p) * b.beta;
    b.dbeta -= st.mean_rhs.col(k);
    b.dbeta.noalias() += st.mean_cross.middleCols(k * p, p).transpose() * theta.col(k);
  }
  b.dbeta *= 2.0 / sigma2;
  out.d_eta.noalias() += b.jacobian.transpose() * b.dbeta;
}

MarginalLikelihood::~MarginalLikelihood() = default;

void MarginalLikelihood::check(const VectorXd& eta, double sigma2) const {
  if (eta.size() != prior_->hyper_count())
    throw NumericalError(fmt::format("{} hyperparameters given, the prior has {}", eta.size(), prior_->hyper_count()),
                         "evidence");
  if (!eta.allFinite()) throw NumericalError("non-finite hyperparameter", "evidence");
  if (!prior_->contains(eta)) throw NumericalError("hyperparameters outside their box", "evidence");
  if (!(sigma2 > 0) || !std::isfinite(sigma2))
    throw NumericalError(fmt::format("noise variance must be positive and finite, got {}", sigma2), "evidence");
  if (!(stats_->n > 0)) throw NumericalError("no data in the statistics", "evidence");
}

Evidence MarginalLikelihood::evaluate(const VectorXd& eta, double sigma2, bool gradient) {
  Evidence out;
  evaluate(eta, sigma2, gradient, out);
  return out;
}

void MarginalLikelihood::evaluate(const Eigen::Ref<const VectorXd>& eta_in, double sigma2, bool gradient,
                                  Evidence& out) {
  Buffers& b = *buffers_;
  if (eta_in.size() != b.eta.size())
    throw NumericalError(fmt::format("{} hyperparameters given, the prior has {}", eta_in.size(), prior_->hyper_count()),
                         "evidence");
  last_fast_ = false;
  b.eta = eta_in;
  const VectorXd& eta = b.eta;
  check(eta, sigma2);
  out.value = 0.0;
  out.d_sigma2 = 0.0;
  out.fast_path = false;
  out.clamped = false;
  // Without a gradient d_eta keeps its storage (no reallocation when calls alternate)
  // but holds NaN, never a stale gradient.
  if (!gradient) {
    out.d_eta.setConstant(std::numeric_limits<double>::quiet_NaN());
    out.d_logdet.setConstant(std::numeric_limits<double>::quiet_NaN());
  }
  prepare(eta, gradient);
  if (force_generic_ || !fast(eta, sigma2, gradient, out)) generic(eta, sigma2, gradient, out);
  if (prior_->has_mean_prior()) mean_prior(eta, sigma2, gradient, out.fast_path, out);
  if (!std::isfinite(out.value) || (gradient && (!out.d_eta.allFinite() || !std::isfinite(out.d_sigma2))))
    throw NumericalError(fmt::format("the marginal likelihood is not finite at this η (σ² = {})", sigma2), "evidence");
  last_fast_ = out.fast_path;
  b.sigma2 = sigma2;
}

const MatrixXd* MarginalLikelihood::fast_path_mean() const noexcept { return last_fast_ ? &buffers_->alpha : nullptr; }

// β̂ = G⁻¹g (or (K_β⁻¹ + G/σ²)⁻¹g/σ² with a prior on β), from the factors of the path the value
// takes at η: G = Σ_k (Ψ_kᵀWΨ_k − C_kᵀΞC_k), g = Σ_k (Ψ_kᵀWy_k − C_kᵀΞr_k) (both × σ²).
void MarginalLikelihood::profile_mean(const Eigen::Ref<const VectorXd>& eta_in, double sigma2, VectorXd& beta) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim(), m = st.outputs(), p = st.mean_dim();
  if (p == 0) throw std::logic_error("bayesid::MarginalLikelihood::profile_mean: the statistics have no mean");
  last_fast_ = false;  // the factors below replace the last evaluate()'s α
  b.eta = eta_in;
  check(b.eta, sigma2);
  prepare(b.eta, false);
  Evidence scratch;
  const bool fast_path = !force_generic_ && fast(b.eta, sigma2, false, scratch);  // leaves the factor of M in b.M
  if (!fast_path) generic(b.eta, sigma2, false, scratch);                         // leaves L̃ and the factor of S
  MatrixXd X(c, p * m + m);
  X.leftCols(p * m) = st.mean_cross;
  X.col(p * m) = st.r;
  if (m > 1) X.rightCols(m - 1) = st.r_more;
  if (fast_path) {
    dense::cholesky_solve(b.M, X);  // Ξ = M⁻¹
  } else {
    MatrixXd V = b.Lt.transpose() * X;  // Ξ = L̃S⁻¹L̃ᵀ
    dense::cholesky_solve(b.S, V);
    X.noalias() = b.Lt * V;
  }
  MatrixXd G = MatrixXd::Zero(p, p);
  VectorXd g = VectorXd::Zero(p);
  for (Index k = 0; k < m; ++k) {
    const auto Ck = st.mean_cross.middleCols(k * p, p);
    G += st.mean_gram.middleCols(k * p, p);
    G.noalias() -= Ck.transpose() * X.middleCols(k * p, p);
    g += st.mean_rhs.col(k);
    g.noalias() -= Ck.transpose() * X.col(p * m + k);
  }
  G = (0.5 * (G + G.transpose())).eval();
  if (prior_->has_mean_prior()) {
    prior_->mean_prior_matrix(b.eta, b.mpK);
    const Eigen::LLT<MatrixXd> kllt(b.mpK);
    if (kllt.info() != Eigen::Success)
      throw NumericalError("the prior covariance of the mean's coefficients is not positive definite", "evidence");
    G /= sigma2;
    G += kllt.solve(MatrixXd::Identity(p, p));
    g /= sigma2;
  }
  const Eigen::LLT<MatrixXd> llt(G);
  if (llt.info() != Eigen::Success)
    throw NumericalError(fmt::format("the mean's {} coefficients are not identifiable from these data (Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k "
                                     "is not positive definite)",
                                     p),
                         "evidence");
  beta = llt.solve(g);
  if (!beta.allFinite()) throw NumericalError("the profiled mean's coefficients are not finite", "evidence");
}

bool MarginalLikelihood::fast(const VectorXd& eta, double sigma2, bool gradient, Evidence& out) {
  Buffers& b = *buffers_;
  if (!prior_->tridiagonal_inverse(eta, b.tri, b.prior)) return false;
  const Stats& st = *stats_;
  const Index c = st.dim();
  // M = σ²T + R (lower triangle suffices for the Cholesky).
  b.M = st.R;
  b.M.diagonal() += sigma2 * b.tri.diag;
  if (c > 1) b.M.diagonal(-1) += sigma2 * b.tri.sub;
  if (!dense::cholesky_lower(b.M)) return false;
  double logdet_m = 0;
  for (Index i = 0; i < c; ++i) logdet_m += std::log(b.M(i, i));
  logdet_m *= 2;
  const Index m = st.outputs();
  const double outputs = static_cast<double>(m);
  b.alpha = b.rt;
  dense::cholesky_solve(b.M, b.alpha);
  double quad = 0.0;
  for (Index k = 0; k < m; ++k) quad += std::max(0.0, b.yyt(k) - b.rt.col(k).dot(b.alpha.col(k)));
  out.fast_path = true;
  out.value = outputs * (st.n * log_2pi - st.logdet_w + (st.n - static_cast<double>(c)) * std::log(sigma2) +
                         b.tri.logdet + logdet_m) +
              quad / sigma2;
  if (!gradient) return true;

  // Band of M⁻¹ = L⁻ᵀL⁻¹ from L⁻¹: Z_ii = ‖L⁻¹ e_i‖², Z_{i+1,i} = (L⁻¹e_{i+1})·(L⁻¹e_i).
  dense::lower_inverse(b.M, b.Linv);
  for (Index i = 0; i < c; ++i) b.zdiag(i) = b.Linv.col(i).tail(c - i).squaredNorm();
  for (Index i = 0; i + 1 < c; ++i) b.zsub(i) = b.Linv.col(i + 1).tail(c - i - 1).dot(b.Linv.col(i).tail(c - i - 1));

  const Index h = prior_->hyper_count();
  out.d_eta.resize(h);
  out.d_logdet.resize(h);
  for (Index j = 0; j < h; ++j) {
    const auto& dd = b.tri.ddiag[static_cast<std::size_t>(j)];
    const auto& ds = b.tri.dsub[static_cast<std::size_t>(j)];
    out.d_logdet(j) = outputs * (b.tri.dlogdet(j) + sigma2 * band_dot(b.zdiag, b.zsub, dd, ds));
    out.d_eta(j) = out.d_logdet(j);
    for (Index k = 0; k < m; ++k) out.d_eta(j) += tridiagonal_form(b.alpha.col(k), dd, ds);
  }
  double alpha_t_alpha = 0.0;
  for (Index k = 0; k < m; ++k) alpha_t_alpha += tridiagonal_form(b.alpha.col(k), b.tri.diag, b.tri.sub);
  out.d_sigma2 = outputs * ((st.n - static_cast<double>(c)) / sigma2 + band_dot(b.zdiag, b.zsub, b.tri.diag, b.tri.sub)) +
                 alpha_t_alpha / sigma2 - quad / (sigma2 * sigma2);
  mean_gradient(b.alpha, sigma2, out);
  return true;
}

void MarginalLikelihood::generic(const VectorXd& eta, double sigma2, bool gradient, Evidence& out) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim();
  if (b.S.rows() != c) b.size_generic(c);
  prior_->matrix(eta, b.K, b.prior);
  // K = L̃L̃ᵀ with L̃ = Pᵀ L D^{1/2} from the pivoted LDLᵀ; pivots below c·ε·max are
  // rounding noise of a (numerically) singular K and are set to zero.
  b.ldlt->compute(b.K);
  VectorXd& d = b.d;
  d = b.ldlt->vectorD();
  const double dmax = d.size() ? d.maxCoeff() : 0.0;
  const double floor = static_cast<double>(c) * std::numeric_limits<double>::epsilon() * std::max(dmax, 0.0);
  for (Index i = 0; i < c; ++i)
    if (!(d(i) > floor)) {
      out.clamped = out.clamped || d(i) != 0.0;
      d(i) = 0.0;
    }
  b.Lt = b.ldlt->matrixL();
  d = d.cwiseSqrt();
  b.Lt = b.Lt * d.asDiagonal();
  b.Lt = b.ldlt->transpositionsP().transpose() * b.Lt;

  dense::cross_product(st.R, b.Lt, b.RL);  // R L̃ (= RᵀL̃: R is symmetric)
  dense::cross_product(b.Lt, b.RL, b.S);   // L̃ᵀ R L̃
  b.S.diagonal().array() += sigma2;
  if (!dense::cholesky_lower(b.S)) throw NumericalError("σ²I + LᵀRL is not positive definite", "evidence");
  const MatrixXd& C = b.S;  // the factor, lower
  double logdet_s = 0;
  for (Index i = 0; i < c; ++i) logdet_s += std::log(C(i, i));
  logdet_s *= 2;
  const Index m = st.outputs();
  const double outputs = static_cast<double>(m);
  b.w.noalias() = b.Lt.transpose() * b.rt;
  b.v = b.w;
  dense::lower_solve(C, b.v);
  double quad = 0.0;
  for (Index k = 0; k < m; ++k) quad += std::max(0.0, b.yyt(k) - b.v.col(k).squaredNorm());
  out.value = outputs * (st.n * log_2pi - st.logdet_w + (st.n - static_cast<double>(c)) * std::log(sigma2) + logdet_s) +
              quad / sigma2;
  if (!gradient) return;

  // Q = ΦᵀΣ⁻¹Φ = (R − RL̃ S⁻¹ L̃ᵀR)/σ²,  bvec = ΦᵀΣ⁻¹Y = (r − RL̃ u)/σ²,  u = S⁻¹L̃ᵀr.
  b.u = b.w;
  dense::cholesky_solve(C, b.u);
  b.X = b.RL.transpose();
  dense::lower_solve(C, b.X);  // C⁻¹ L̃ᵀR
  b.Q = st.R;
  dense::cross_product(b.X, b.X, b.Q, -1.0, 1.0);
  b.Q /= sigma2;
  b.bvec = b.rt;
  b.bvec.noalias() -= b.RL * b.u;
  b.bvec /= sigma2;
  prior_->gradient(eta, b.dK, b.prior);
  const Index h = prior_->hyper_count();
  out.d_eta.resize(h);
  out.d_logdet.resize(h);
  for (Index j = 0; j < h; ++j) {
    const MatrixXd& dK = b.dK[static_cast<std::size_t>(j)];
    out.d_logdet(j) = outputs * b.Q.cwiseProduct(dK).sum();
    out.d_eta(j) = out.d_logdet(j);
    for (Index k = 0; k < m; ++k) {
      b.tmp.noalias() = dK * b.bvec.col(k);
      out.d_eta(j) -= b.bvec.col(k).dot(b.tmp);
    }
  }
  // ∂/∂σ²: tr(Σ⁻¹W⁻¹) − YᵀΣ⁻¹W⁻¹Σ⁻¹Y, with tr(S⁻¹) = ‖C⁻¹‖²_F and v' = L̃u.
  dense::lower_inverse(C, b.Cinv);
  const double trace_sinv = b.Cinv.squaredNorm();
  b.vp.noalias() = b.Lt * b.u;  // the posterior means θ̂_k
  double resid = 0.0;
  for (Index k = 0; k < m; ++k) {
    b.tmp.noalias() = st.R * b.vp.col(k);
    resid += std::max(0.0, b.yyt(k) - 2.0 * b.rt.col(k).dot(b.vp.col(k)) + b.vp.col(k).dot(b.tmp));
  }
  out.d_sigma2 = outputs * (st.n - static_cast<double>(c) + sigma2 * trace_sinv) / sigma2 - resid / (sigma2 * sigma2);
  mean_gradient(b.vp, sigma2, out);
}

// With a Gaussian prior on the mean's coefficients β (Prior::add_mean_prior) the posterior
// of θ_k given β is N(Ξ(r_k − C_kβ), σ²Ξ) and β | Y ~ N(β̂, H⁻¹), so integrating β out
//   Cov(θ_k | Y) = σ²Ξ + Z_kH⁻¹Z_kᵀ,   Z_k = ΞC_k   (the slope of the mean in β is −Z_k),
// which differs per output: `cov` (σ²Ξ on entry, from the path just taken) becomes that one
// for m = 1 and the m blocks stacked (mc × c) for m > 1. Z_k and H⁻¹ are mean_prior()'s.
void MarginalLikelihood::mean_prior_covariance(const VectorXd& eta, double sigma2, bool fast_path, MatrixXd& cov) {
  Buffers& b = *buffers_;
  const Index c = stats_->dim(), m = stats_->outputs(), p = stats_->mean_dim();
  Evidence scratch;
  mean_prior(eta, sigma2, false, fast_path, scratch);  // b.mpZ = [Z_k], b.mpW = [Z_kH⁻¹]
  const MatrixXd conditional = cov;
  cov.resize(c * m, c);
  for (Index k = 0; k < m; ++k) {
    auto block = cov.middleRows(k * c, c);
    block = conditional;
    block.noalias() += b.mpW.middleCols(k * p, p) * b.mpZ.middleCols(k * p, p).transpose();
    block = (0.5 * (block + block.transpose())).eval();
  }
}

Posterior MarginalLikelihood::posterior(const VectorXd& eta, double sigma2, bool covariance) {
  check(eta, sigma2);
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim(), m = st.outputs();
  prepare(eta, false);
  Posterior post;
  // θ̂_1..θ̂_m stacked (column-major c × m is exactly that).
  const auto stacked = [&](const MatrixXd& A) { return VectorXd(Eigen::Map<const VectorXd>(A.data(), c * m)); };
  if (!force_generic_ && prior_->tridiagonal_inverse(eta, b.tri, b.prior)) {
    b.M = st.R;
    b.M.diagonal() += sigma2 * b.tri.diag;
    if (c > 1) b.M.diagonal(-1) += sigma2 * b.tri.sub;
    if (dense::cholesky_lower(b.M)) {
      MatrixXd mean = b.rt;  // (not b.alpha: fast_path_mean() keeps the last evaluate()'s)
      dense::cholesky_solve(b.M, mean);
      post.mean = stacked(mean);  // (R + σ²K⁻¹)⁻¹ r, eq. (2.59), per output
      if (covariance) {
        dense::lower_inverse(b.M, b.Linv);
        post.covariance.resize(c, c);
        dense::lower_gram(b.Linv, post.covariance);  // M⁻¹ = L⁻ᵀL⁻¹
        post.covariance *= sigma2;                   // σ² M⁻¹
        if (prior_->has_mean_prior()) mean_prior_covariance(eta, sigma2, true, post.covariance);
      }
      if (!post.mean.allFinite()) throw NumericalError("the posterior mean is not finite", "posterior");
      return post;
    }
  }
  // Generic: mean = L̃ S⁻¹ L̃ᵀ r, covariance = σ² L̃ S⁻¹ L̃ᵀ (valid for singular K too).
  Evidence scratch;
  generic(eta, sigma2, false, scratch);
  MatrixXd u = b.Lt.transpose() * b.rt;
  dense::cholesky_solve(b.S, u);  // b.S: the Cholesky factor of S, from generic()
  post.mean = stacked(b.Lt * u);
  if (covariance) {
    MatrixXd A = b.Lt.transpose();
    dense::lower_solve(b.S, A);  // C⁻¹ L̃ᵀ
    post.covariance.noalias() = sigma2 * (A.transpose() * A);
    if (prior_->has_mean_prior()) mean_prior_covariance(eta, sigma2, false, post.covariance);
  }
  if (!post.mean.allFinite()) throw NumericalError("the posterior mean is not finite", "posterior");
  return post;
}

double MarginalLikelihood::derivative(const Stats& direction, const VectorXd& eta, double sigma2) {
  check(eta, sigma2);
  Buffers& b = *buffers_;
  prepare(eta, true);
  Evidence scratch;
  // The fast path's factors when K⁻¹ is tridiagonal (O(c³/3) for the Cholesky of M, L⁻¹
  // and Z), else the generic path's. fast() rewrites α: fast_path_mean() stays valid only
  // when this is the last evaluate()'s point (then α is the same).
  const bool same_point = eta == b.eta && sigma2 == b.sigma2;
  if (!force_generic_ && fast(eta, sigma2, true, scratch)) {
    last_fast_ = last_fast_ && same_point;
    b.fast_factors = true;
    b.Z.resize(b.Linv.rows(), b.Linv.cols());
    dense::lower_gram(b.Linv, b.Z);  // M⁻¹ = L⁻ᵀL⁻¹
  } else {
    generic(eta, sigma2, false, scratch);  // leaves L̃ (b.Lt), the Cholesky factor of S (b.S), w = L̃ᵀr̃ (b.w)
    b.fast_factors = false;
    b.u = b.w;
    dense::cholesky_solve(b.S, b.u);
  }
  if (prior_->has_mean_prior()) mean_prior(eta, sigma2, false, b.fast_factors, scratch);
  return direction_term(direction, sigma2);
}

// The derivative along `direction` from the generic path's factors (b.Lt, b.S) and
// u_k = S⁻¹L̃ᵀr̃_k (b.u), β in b.beta:
//   −m d log det W + m tr(S⁻¹L̃ᵀdRL̃) + Σ_k (dỹỹ_k − 2u_kᵀL̃ᵀdr̃_k + u_kᵀL̃ᵀdRL̃u_k)/σ²,
//   dr̃_k = dr_k − dP_kβ,  dỹỹ_k = dyy_k − 2dq_kᵀβ + βᵀdG_kβ (empty members: 0).
// With the fast path's factors (b.fast_factors): K invertible gives L̃S⁻¹L̃ᵀ = (σ²K⁻¹ + R)⁻¹
// = M⁻¹ = Z and L̃u_k = α_k, so the same expression is
//   −m d log det W + m Σ_ij Z_ij dR_ij + Σ_k (dỹỹ_k − 2α_kᵀdr̃_k + α_kᵀdRα_k)/σ²: O(c²) a direction.
double MarginalLikelihood::direction_term(const Stats& direction, double sigma2) {
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim(), m = st.outputs(), p = st.mean_dim();
  if (direction.dim() != c || direction.R.rows() != c || direction.R.cols() != c)
    throw std::invalid_argument("bayesid::MarginalLikelihood::derivative: a direction of another dimension");
  if ((direction.r_more.size() > 0 && direction.r_more.cols() != m - 1) ||
      (direction.mean_cross.size() > 0 && (p == 0 || direction.mean_cross.cols() != p * m)))
    throw std::invalid_argument("bayesid::MarginalLikelihood::derivative: a direction of another shape");
  const double outputs = static_cast<double>(m);
  MatrixXd A;
  double d = 0.0;
  if (b.fast_factors) {
    d = outputs * (-direction.logdet_w + b.Z.cwiseProduct(direction.R).sum());
  } else {
    A.noalias() = b.Lt.transpose() * direction.R * b.Lt;  // L̃ᵀ dR L̃
    MatrixXd SA = A;
    dense::cholesky_solve(b.S, SA);
    d = outputs * (-direction.logdet_w + SA.trace());
  }
  VectorXd dr(c);
  for (Index k = 0; k < m; ++k) {
    double dyy = 0.0;
    if (k == 0) {
      dr = direction.r;
      dyy = direction.yy;
    } else {
      if (direction.r_more.size() > 0) dr = direction.r_more.col(k - 1);
      else dr.setZero();
      if (direction.yy_more.size() > 0) dyy = direction.yy_more(k - 1);
    }
    if (p > 0) {
      if (direction.mean_cross.size() > 0) dr.noalias() -= direction.mean_cross.middleCols(k * p, p) * b.beta;
      if (direction.mean_rhs.size() > 0) dyy -= 2.0 * direction.mean_rhs.col(k).dot(b.beta);
      if (direction.mean_gram.size() > 0) dyy += b.beta.dot(direction.mean_gram.middleCols(k * p, p) * b.beta);
    }
    if (b.fast_factors) {
      const auto a = b.alpha.col(k);
      d += (dyy - 2.0 * a.dot(dr) + a.dot(direction.R * a)) / sigma2;
    } else {
      const auto u = b.u.col(k);
      d += (dyy - 2.0 * u.dot(b.Lt.transpose() * dr) + u.dot(A * u)) / sigma2;
    }
  }
  if (prior_->has_mean_prior()) d += mean_prior_direction(direction, sigma2);
  if (!std::isfinite(d)) throw NumericalError("the derivative of the marginal likelihood is not finite", "evidence");
  return d;
}

void MarginalLikelihood::evaluate(const Eigen::Ref<const VectorXd>& eta, double sigma2,
                                  const std::vector<Stats>& directions, Evidence& out) {
  evaluate(eta, sigma2, true, out);
  bool any = false;
  for (const Stats& d : directions) any = any || d.dim() > 0;
  if (!any) return;
  if (static_cast<Index>(directions.size()) != prior_->hyper_count())
    throw std::invalid_argument(fmt::format("bayesid::MarginalLikelihood::evaluate: {} directions for {} "
                                            "hyperparameters",
                                            directions.size(), prior_->hyper_count()));
  Buffers& b = *buffers_;
  // The factors direction_term reads (b.rt, b.beta are current): the fast path's, just
  // computed with the gradient (L⁻¹, α), or the generic path's.
  b.fast_factors = out.fast_path;
  if (b.fast_factors) {
    b.Z.resize(b.Linv.rows(), b.Linv.cols());
    dense::lower_gram(b.Linv, b.Z);  // M⁻¹ = L⁻ᵀL⁻¹
  } else {
    Evidence scratch;
    generic(b.eta, sigma2, false, scratch);
    b.u = b.w;
    dense::cholesky_solve(b.S, b.u);
  }
  for (std::size_t j = 0; j < directions.size(); ++j)
    if (directions[j].dim() > 0) {
      const double t = direction_term(directions[j], sigma2);
      out.d_eta(static_cast<Index>(j)) += t;
      // Φ(η) moves the data part: log det W is fixed, so only the log det S part of the
      // term belongs to d_logdet; it is not split here (d_logdet keeps K's and the mean's).
    }
  if (!out.d_eta.allFinite()) throw NumericalError("the marginal likelihood's gradient is not finite", "evidence");
}

void MarginalLikelihood::evaluate(const Eigen::Ref<const VectorXd>& eta, double sigma2, const RowDirections& rows,
                                  Evidence& out) {
  evaluate(eta, sigma2, true, out);
  bool any = false;
  for (const MatrixXd& d : rows.dphi) any = any || d.size() > 0;
  if (!any) return;
  const Stats& st = *stats_;
  const Index c = st.dim(), m = st.outputs(), p = st.mean_dim(), N = rows.phi.rows();
  if (static_cast<Index>(rows.dphi.size()) != prior_->hyper_count())
    throw std::invalid_argument(fmt::format("bayesid::MarginalLikelihood::evaluate: {} row directions for {} "
                                            "hyperparameters",
                                            rows.dphi.size(), prior_->hyper_count()));
  if (rows.phi.cols() != c || rows.y.rows() != N || rows.y.cols() != m ||
      (p > 0 && static_cast<Index>(rows.psi.size()) != m) || (p == 0 && !rows.psi.empty()))
    throw std::invalid_argument("bayesid::MarginalLikelihood::evaluate: rows of another shape than the statistics");
  for (const MatrixXd& d : rows.dphi)
    if (d.size() > 0 && (d.rows() != N || d.cols() != c))
      throw std::invalid_argument("bayesid::MarginalLikelihood::evaluate: a row direction of another shape");
  for (const MatrixXd& q : rows.psi)
    if (q.rows() != N || q.cols() != p)
      throw std::invalid_argument("bayesid::MarginalLikelihood::evaluate: mean regressors of another shape");
  Buffers& b = *buffers_;
  // Ξ and Θ from the path the value took: the fast path's M⁻¹ = L⁻ᵀL⁻¹ and α, or the generic
  // path's L̃S⁻¹L̃ᵀ and L̃u.
  MatrixXd Xi(c, c), Theta;
  if (out.fast_path) {
    dense::lower_gram(b.Linv, Xi);
    Theta = b.alpha;
  } else {
    Evidence scratch;
    generic(b.eta, sigma2, false, scratch);  // b.Lt, the factor of S (b.S), w = L̃ᵀr̃
    MatrixXd V = b.Lt.transpose();
    dense::lower_solve(b.S, V);  // C⁻¹L̃ᵀ
    Xi.noalias() = V.transpose() * V;
    b.u = b.w;
    dense::cholesky_solve(b.S, b.u);
    Theta.noalias() = b.Lt * b.u;
  }
  // B = m·ΦΞ − E Θᵀ/σ², E = Ỹ − ΦΘ; with a prior on the mean (SPK) its part tr(H⁻¹∂G) adds
  // (ΦQ − Σ_k Ψ_kW_kᵀ)/σ², Q = Σ_k W_kZ_kᵀ = Σ_k Z_kH⁻¹Z_kᵀ (mean_prior()'s Z_k, W_k = Z_kH⁻¹).
  MatrixXd E = rows.y;
  if (p > 0)
    for (Index k = 0; k < m; ++k) E.col(k).noalias() -= rows.psi[static_cast<std::size_t>(k)] * b.beta;
  E.noalias() -= rows.phi * Theta;
  Xi *= static_cast<double>(m);
  if (prior_->has_mean_prior()) Xi.noalias() += (1.0 / sigma2) * (b.mpW * b.mpZ.transpose());
  MatrixXd B(N, c);
  dense::product(rows.phi, Xi, B);
  B.noalias() -= (1.0 / sigma2) * (E * Theta.transpose());
  if (prior_->has_mean_prior())
    for (Index k = 0; k < m; ++k)
      B.noalias() -= (1.0 / sigma2) * (rows.psi[static_cast<std::size_t>(k)] * b.mpW.middleCols(k * p, p).transpose());
  for (std::size_t j = 0; j < rows.dphi.size(); ++j)
    if (rows.dphi[j].size() > 0) out.d_eta(static_cast<Index>(j)) += 2.0 * B.cwiseProduct(rows.dphi[j]).sum();
  if (!out.d_eta.allFinite()) throw NumericalError("the marginal likelihood's gradient is not finite", "evidence");
}

double naive_evidence(const Regression& regression, const MatrixXd& K, double sigma2, const VectorXd& beta) {
  const Index N = regression.y.size();
  VectorXd y = regression.y;
  if (beta.size() > 0) y -= regression.psi * beta;
  MatrixXd sigma = regression.phi * K * regression.phi.transpose();
  sigma.diagonal().array() += sigma2;
  Eigen::LLT<MatrixXd> llt(sigma);
  if (llt.info() != Eigen::Success) throw NumericalError("Σ_Y is not positive definite", "naive evidence");
  double logdet = 0;
  for (Index i = 0; i < N; ++i) logdet += std::log(llt.matrixLLT()(i, i));
  logdet *= 2;
  return static_cast<double>(N) * log_2pi + logdet + y.dot(llt.solve(y));
}

LeastSquares least_squares(const Stats& stats) {
  Eigen::CompleteOrthogonalDecomposition<MatrixXd> cod(stats.R);
  LeastSquares ls;
  ls.rank = cod.rank();
  const Index c = stats.dim(), m = stats.outputs();
  const double dof = stats.n - static_cast<double>(ls.rank);
  if (!(dof > 0))
    throw NumericalError(fmt::format("no residual degrees of freedom for the noise variance: {} rows, and the "
                                     "regressors span {} dimensions of {} (least squares fits them exactly; give more "
                                     "samples)",
                                     stats.n, ls.rank, c),
                         "least squares");
  ls.theta.resize(c * m);
  double rss = 0.0, yy = 0.0;
  for (Index k = 0; k < m; ++k) {
    const VectorXd theta = cod.solve(stats.r_of(k));
    ls.theta.segment(k * c, c) = theta;
    // ‖Y − Φθ‖² = yy − 2rᵀθ + θᵀRθ (not yy − rᵀθ, which assumes θ solves Rθ = r exactly)
    rss += stats.yy_of(k) - 2.0 * stats.r_of(k).dot(theta) + theta.dot(stats.R * theta);
    yy += stats.yy_of(k);
  }
  ls.sigma2 = rss / (dof * static_cast<double>(m));
  if (!ls.theta.allFinite() || !std::isfinite(ls.sigma2))
    throw NumericalError("the least-squares solution is not finite (are the data finite and of moderate size?)",
                         "least squares");
  // From the statistics the residual is a difference of terms of size yy: its rounding
  // error is a few ε·yy (growing like √N with the sums in R, r, yy; measured ≤ 3ε at
  // N = 500 and ≤ 12ε at N = 20000 on noise-free FIR data). A residual below 2ε√N·yy
  // cannot be told from zero, so noise-free data are an exact fit, not a tiny σ².
  const double resolvable = 2.0 * std::numeric_limits<double>::epsilon() * std::sqrt(std::max(1.0, stats.n)) * yy;
  if (!(rss > resolvable))
    throw NumericalError("the least-squares residual is zero: the data are fitted exactly (noise-free or too few "
                         "samples); the noise variance cannot be estimated from it",
                         "least squares");
  return ls;
}

double ls_noise_variance(const Stats& stats, Index* rank_out) {
  const LeastSquares ls = least_squares(stats);
  if (rank_out) *rank_out = ls.rank;
  return ls.sigma2;
}

}  // namespace bayesid
