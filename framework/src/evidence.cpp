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
#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "prior_scratch.hpp"

namespace bayesid {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

constexpr double log_2pi = 1.8378770664093454835606594728112;  // log(2π)

// X = L⁻¹ for lower-triangular L, by recursive blocking so that the work is
// BLAS-3 products (n³/3 flops): inv([A 0; B C]) = [A⁻¹ 0; −C⁻¹BA⁻¹ C⁻¹].
// `work` (at least n/2+1 square) holds the product BA⁻¹; the recursive calls are done
// with it before it is written, so one workspace serves every level.
void lower_inverse(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> X, Eigen::Ref<MatrixXd> work) {
  const Index n = L.rows();
  if (n <= 48) {
    X.setIdentity();
    L.triangularView<Eigen::Lower>().solveInPlace(X);
    X.triangularView<Eigen::StrictlyUpper>().setZero();
    return;
  }
  const Index n1 = n / 2, n2 = n - n1;
  lower_inverse(L.topLeftCorner(n1, n1), X.topLeftCorner(n1, n1), work);
  lower_inverse(L.bottomRightCorner(n2, n2), X.bottomRightCorner(n2, n2), work);
  auto tmp = work.topLeftCorner(n2, n1);
  tmp.noalias() = L.bottomLeftCorner(n2, n1) * X.topLeftCorner(n1, n1).triangularView<Eigen::Lower>();
  tmp = -tmp;  // (negating the product below instead would make Eigen evaluate it into a temporary)
  X.bottomLeftCorner(n2, n1).noalias() = X.bottomRightCorner(n2, n2).triangularView<Eigen::Lower>() * tmp;
  X.topRightCorner(n1, n2).setZero();
}

// Σ_i a_i d_i + 2 Σ_i b_i s_i: the trace of a symmetric matrix with band (a, b)
// against a symmetric tridiagonal matrix (d, s).
double band_dot(const VectorXd& a, const VectorXd& b, const VectorXd& d, const VectorXd& s) {
  return a.dot(d) + 2.0 * b.dot(s);
}

// xᵀ T x for the symmetric tridiagonal T = (d, s).
double tridiagonal_form(const VectorXd& x, const VectorXd& d, const VectorXd& s) {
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
  explicit Buffers(Index c, Index h)
      : eta(h), M(c, c), Linv(c, c), work(c / 2 + 1, c / 2 + 1), zdiag(c), zsub(std::max<Index>(c - 1, 0)), alpha(c) {}
  void size_generic(Index c) {
    for (MatrixXd* x : {&K, &Lt, &RL, &S, &X, &Q, &Cinv}) x->resize(c, c);
    for (VectorXd* x : {&d, &w, &v, &u, &bvec, &vp, &tmp}) x->resize(c);
    // Constructed in place (GCC 12 at -O2 reports the move-assignment of a fresh
    // decomposition as a use of its uninitialised members).
    ldlt.emplace(c);
    llt.emplace(c);
  }
  VectorXd eta;     // the evaluation point, copied (callers may pass a segment)
  TridiagonalInverse tri;
  Prior::Scratch prior;
  MatrixXd M;       // σ²T + R, then its Cholesky factor (lower)
  MatrixXd Linv;    // L⁻¹
  MatrixXd work;    // lower_inverse's workspace
  VectorXd zdiag, zsub, alpha;
  // generic path
  MatrixXd K, Lt, RL, S, X, Q, Cinv;
  VectorXd d, w, v, u, bvec, vp, tmp;
  std::vector<MatrixXd> dK;
  std::optional<Eigen::LDLT<MatrixXd>> ldlt;
  std::optional<Eigen::LLT<MatrixXd>> llt;
};

MarginalLikelihood::MarginalLikelihood(const Stats& stats, const Prior& prior)
    : stats_(&stats), prior_(&prior) {
  if (stats.dim() != prior.dim())
    throw std::invalid_argument(fmt::format("bayesid::MarginalLikelihood: statistics of dimension {} but a prior of "
                                            "dimension {}",
                                            stats.dim(), prior.dim()));
  buffers_ = std::make_unique<Buffers>(stats.dim(), prior.hyper_count());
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
  if (force_generic_ || !fast(eta, sigma2, gradient, out)) generic(eta, sigma2, gradient, out);
  if (!std::isfinite(out.value) || (gradient && (!out.d_eta.allFinite() || !std::isfinite(out.d_sigma2))))
    throw NumericalError(fmt::format("the marginal likelihood is not finite at this η (σ² = {})", sigma2), "evidence");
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
  Eigen::LLT<Eigen::Ref<MatrixXd>, Eigen::Lower> llt(b.M);
  if (llt.info() != Eigen::Success) return false;
  double logdet_m = 0;
  for (Index i = 0; i < c; ++i) logdet_m += std::log(b.M(i, i));
  logdet_m *= 2;
  b.alpha = st.r;
  llt.solveInPlace(b.alpha);
  const double quad = std::max(0.0, st.yy - st.r.dot(b.alpha));
  out.fast_path = true;
  out.value = st.n * log_2pi - st.logdet_w + (st.n - static_cast<double>(c)) * std::log(sigma2) + b.tri.logdet +
              logdet_m + quad / sigma2;
  if (!gradient) return true;

  // Band of M⁻¹ = L⁻ᵀL⁻¹ from L⁻¹: Z_ii = ‖L⁻¹ e_i‖², Z_{i+1,i} = (L⁻¹e_{i+1})·(L⁻¹e_i).
  lower_inverse(b.M, b.Linv, b.work);
  for (Index i = 0; i < c; ++i) b.zdiag(i) = b.Linv.col(i).tail(c - i).squaredNorm();
  for (Index i = 0; i + 1 < c; ++i) b.zsub(i) = b.Linv.col(i + 1).tail(c - i - 1).dot(b.Linv.col(i).tail(c - i - 1));

  const Index h = prior_->hyper_count();
  out.d_eta.resize(h);
  out.d_logdet.resize(h);
  for (Index j = 0; j < h; ++j) {
    const auto& dd = b.tri.ddiag[static_cast<std::size_t>(j)];
    const auto& ds = b.tri.dsub[static_cast<std::size_t>(j)];
    out.d_logdet(j) = b.tri.dlogdet(j) + sigma2 * band_dot(b.zdiag, b.zsub, dd, ds);
    out.d_eta(j) = out.d_logdet(j) + tridiagonal_form(b.alpha, dd, ds);
  }
  out.d_sigma2 = (st.n - static_cast<double>(c)) / sigma2 + band_dot(b.zdiag, b.zsub, b.tri.diag, b.tri.sub) +
                 tridiagonal_form(b.alpha, b.tri.diag, b.tri.sub) / sigma2 - quad / (sigma2 * sigma2);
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

  b.RL.noalias() = st.R * b.Lt;
  b.S.noalias() = b.Lt.transpose() * b.RL;
  b.S.diagonal().array() += sigma2;
  Eigen::LLT<MatrixXd>& llt = *b.llt;
  llt.compute(b.S);
  if (llt.info() != Eigen::Success) throw NumericalError("σ²I + LᵀRL is not positive definite", "evidence");
  const MatrixXd& C = llt.matrixLLT();
  double logdet_s = 0;
  for (Index i = 0; i < c; ++i) logdet_s += std::log(C(i, i));
  logdet_s *= 2;
  b.w.noalias() = b.Lt.transpose() * st.r;
  b.v = b.w;
  llt.matrixL().solveInPlace(b.v);
  const double quad = std::max(0.0, st.yy - b.v.squaredNorm());
  out.value = st.n * log_2pi - st.logdet_w + (st.n - static_cast<double>(c)) * std::log(sigma2) + logdet_s + quad / sigma2;
  if (!gradient) return;

  // Q = ΦᵀΣ⁻¹Φ = (R − RL̃ S⁻¹ L̃ᵀR)/σ²,  bvec = ΦᵀΣ⁻¹Y = (r − RL̃ u)/σ²,  u = S⁻¹L̃ᵀr.
  b.u = b.w;
  llt.solveInPlace(b.u);
  b.X = b.RL.transpose();
  llt.matrixL().solveInPlace(b.X);  // C⁻¹ L̃ᵀR
  b.Q = st.R;
  b.Q.noalias() -= b.X.transpose() * b.X;
  b.Q /= sigma2;
  b.bvec = st.r;
  b.bvec.noalias() -= b.RL * b.u;
  b.bvec /= sigma2;
  prior_->gradient(eta, b.dK, b.prior);
  const Index h = prior_->hyper_count();
  out.d_eta.resize(h);
  out.d_logdet.resize(h);
  for (Index j = 0; j < h; ++j) {
    const MatrixXd& dK = b.dK[static_cast<std::size_t>(j)];
    b.tmp.noalias() = dK * b.bvec;
    out.d_logdet(j) = b.Q.cwiseProduct(dK).sum();
    out.d_eta(j) = out.d_logdet(j) - b.bvec.dot(b.tmp);
  }
  // ∂/∂σ²: tr(Σ⁻¹W⁻¹) − YᵀΣ⁻¹W⁻¹Σ⁻¹Y, with tr(S⁻¹) = ‖C⁻¹‖²_F and v' = L̃u.
  lower_inverse(C, b.Cinv, b.work);
  const double trace_sinv = b.Cinv.squaredNorm();
  b.vp.noalias() = b.Lt * b.u;
  b.tmp.noalias() = st.R * b.vp;
  const double resid = std::max(0.0, st.yy - 2.0 * st.r.dot(b.vp) + b.vp.dot(b.tmp));
  out.d_sigma2 = (st.n - static_cast<double>(c) + sigma2 * trace_sinv) / sigma2 - resid / (sigma2 * sigma2);
}

Posterior MarginalLikelihood::posterior(const VectorXd& eta, double sigma2, bool covariance) {
  check(eta, sigma2);
  Buffers& b = *buffers_;
  const Stats& st = *stats_;
  const Index c = st.dim();
  Posterior post;
  if (!force_generic_ && prior_->tridiagonal_inverse(eta, b.tri, b.prior)) {
    b.M = st.R;
    b.M.diagonal() += sigma2 * b.tri.diag;
    if (c > 1) b.M.diagonal(-1) += sigma2 * b.tri.sub;
    Eigen::LLT<Eigen::Ref<MatrixXd>, Eigen::Lower> llt(b.M);
    if (llt.info() == Eigen::Success) {
      post.mean = llt.solve(st.r);  // (R + σ²K⁻¹)⁻¹ r, eq. (2.59)
      if (covariance) {
        lower_inverse(b.M, b.Linv, b.work);
        post.covariance.noalias() = sigma2 * (b.Linv.transpose() * b.Linv);  // σ² M⁻¹
      }
      if (!post.mean.allFinite()) throw NumericalError("the posterior mean is not finite", "posterior");
      return post;
    }
  }
  // Generic: mean = L̃ S⁻¹ L̃ᵀ r, covariance = σ² L̃ S⁻¹ L̃ᵀ (valid for singular K too).
  Evidence scratch;
  generic(eta, sigma2, false, scratch);
  const Eigen::LLT<MatrixXd>& llt = *b.llt;  // of b.S, from generic()
  const VectorXd u = llt.solve(b.Lt.transpose() * st.r);
  post.mean = b.Lt * u;
  if (covariance) {
    const MatrixXd A = llt.matrixL().solve(b.Lt.transpose());  // C⁻¹ L̃ᵀ
    post.covariance.noalias() = sigma2 * (A.transpose() * A);
  }
  if (!post.mean.allFinite()) throw NumericalError("the posterior mean is not finite", "posterior");
  return post;
}

double MarginalLikelihood::derivative(const Stats& direction, const VectorXd& eta, double sigma2) {
  check(eta, sigma2);
  if (direction.dim() != stats_->dim())
    throw std::invalid_argument("bayesid::MarginalLikelihood::derivative: a direction of another dimension");
  Buffers& b = *buffers_;
  Evidence scratch;
  generic(eta, sigma2, false, scratch);  // leaves L̃ (b.Lt), the Cholesky of S (b.llt), w = L̃ᵀr (b.w)
  const Eigen::LLT<MatrixXd>& llt = *b.llt;
  const VectorXd u = llt.solve(b.w);
  const MatrixXd A = b.Lt.transpose() * direction.R * b.Lt;  // L̃ᵀ dR L̃
  const double dlogdet_s = llt.solve(A).trace();
  const double dquad = direction.yy - 2.0 * u.dot(b.Lt.transpose() * direction.r) + u.dot(A * u);
  const double d = -direction.logdet_w + dlogdet_s + dquad / sigma2;
  if (!std::isfinite(d)) throw NumericalError("the derivative of the marginal likelihood is not finite", "evidence");
  return d;
}

double naive_evidence(const Regression& regression, const MatrixXd& K, double sigma2) {
  const Index N = regression.y.size();
  MatrixXd sigma = regression.phi * K * regression.phi.transpose();
  sigma.diagonal().array() += sigma2;
  Eigen::LLT<MatrixXd> llt(sigma);
  if (llt.info() != Eigen::Success) throw NumericalError("Σ_Y is not positive definite", "naive evidence");
  double logdet = 0;
  for (Index i = 0; i < N; ++i) logdet += std::log(llt.matrixLLT()(i, i));
  logdet *= 2;
  return static_cast<double>(N) * log_2pi + logdet + regression.y.dot(llt.solve(regression.y));
}

LeastSquares least_squares(const Stats& stats) {
  Eigen::CompleteOrthogonalDecomposition<MatrixXd> cod(stats.R);
  LeastSquares ls;
  ls.rank = cod.rank();
  const double dof = stats.n - static_cast<double>(ls.rank);
  if (!(dof > 0))
    throw NumericalError(fmt::format("no residual degrees of freedom for the noise variance ({} rows, {} parameters)",
                                     stats.n, ls.rank),
                         "least squares");
  ls.theta = cod.solve(stats.r);
  // ‖Y − Φθ‖² = yy − 2rᵀθ + θᵀRθ (not yy − rᵀθ, which assumes θ solves Rθ = r exactly)
  const double rss = stats.yy - 2.0 * stats.r.dot(ls.theta) + ls.theta.dot(stats.R * ls.theta);
  ls.sigma2 = rss / dof;
  if (!ls.theta.allFinite() || !std::isfinite(ls.sigma2))
    throw NumericalError("the least-squares solution is not finite (are the data finite and of moderate size?)",
                         "least squares");
  // From the statistics the residual is a difference of terms of size yy: its rounding
  // error is a few ε·yy (growing like √N with the sums in R, r, yy; measured ≤ 3ε at
  // N = 500 and ≤ 12ε at N = 20000 on noise-free FIR data). A residual below 2ε√N·yy
  // cannot be told from zero, so noise-free data are an exact fit, not a tiny σ².
  const double resolvable = 2.0 * std::numeric_limits<double>::epsilon() * std::sqrt(std::max(1.0, stats.n)) * stats.yy;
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
