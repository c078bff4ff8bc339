// The marginal likelihood against the naive N×N definition (eq. 2.46), its gradient
// against central finite differences, the fast (tridiagonal K⁻¹) path against the
// generic one, and the posterior against eq. (2.52)–(2.53).
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <cmath>
#include <random>
#include <fmt/format.h>

#include "support.hpp"
#include "test_kernels.hpp"

using namespace bayesid;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

struct Problem {
  Regression reg;
  Stats stats;
  Prior prior;
};

// y = Φθ + e with a decaying θ, u white: a small FIR problem.
Problem fir_problem(Index N, Index n, std::shared_ptr<const Kernel> kernel, std::uint64_t seed, int blocks = 1,
                    bool shared = false) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  std::vector<LaggedSignal> signals;
  for (int b = 0; b < blocks; ++b) {
    VectorXd u(N);
    for (Index t = 0; t < N; ++t) u(t) = g(rng);
    signals.push_back({u, n});
  }
  Problem p;
  VectorXd y = VectorXd::Zero(N);
  const Regression tmp = lagged_regression(signals, y, 0);
  VectorXd theta(tmp.phi.cols());
  for (Index k = 0; k < theta.size(); ++k) theta(k) = std::pow(0.7, static_cast<double>(k % n)) * (k % 2 ? 1 : -1);
  y = tmp.phi * theta;
  for (Index t = 0; t < N; ++t) y(t) += 0.5 * g(rng);
  p.reg = lagged_regression(signals, y, 0);
  p.stats = lagged_statistics(signals, y, 0);
  p.prior.add_block(kernel, n, blocks > 1 ? "u1." : "");
  for (int b = 1; b < blocks; ++b) {
    if (shared) p.prior.add_shared_block(0, n);
    else p.prior.add_block(kernel, n, fmt::format("u{}.", b + 1));
  }
  return p;
}

double rel(double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); }

void check_gradient(MarginalLikelihood& ml, const VectorXd& eta, double sigma2) {
  const Evidence e = ml.evaluate(eta, sigma2, true);
  const VectorXd numeric = test::finite_difference([&](const VectorXd& x) { return ml.evaluate(x, sigma2, false).value; },
                                                   eta, 1e-6);
  for (Index j = 0; j < eta.size(); ++j) {
    CAPTURE(j);
    CHECK(std::abs(e.d_eta(j) - numeric(j)) <= 1e-6 * std::max(1.0, std::abs(numeric(j))));
  }
  const double h = 1e-6 * sigma2;
  const double ds = (ml.evaluate(eta, sigma2 + h, false).value - ml.evaluate(eta, sigma2 - h, false).value) / (2 * h);
  CHECK(std::abs(e.d_sigma2 - ds) <= 1e-6 * std::max(1.0, std::abs(ds)));
}

}  // namespace

TEST_CASE("evidence equals the naive N×N formula (2.46), on both paths") {
  for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
    Problem p = fir_problem(60, 8, kernel, 3);
    MarginalLikelihood ml(p.stats, p.prior);
    for (const VectorXd& eta : {VectorXd(Eigen::Vector2d(0.7, 0.6)), VectorXd(Eigen::Vector2d(3.0, 0.95)),
                                VectorXd(Eigen::Vector2d(0.01, 0.2))}) {
      if (eta(1) > 50) continue;
      VectorXd e = eta;
      if (kernel == p.prior.blocks()[0].kernel && e(1) < 0.1) e(1) = 0.5;
      MatrixXd K;
      p.prior.matrix(e, K);
      for (double sigma2 : {0.05, 0.3, 4.0}) {
        const double naive = naive_evidence(p.reg, K, sigma2);
        ml.force_generic(false);
        const Evidence fast = ml.evaluate(e, sigma2);
        ml.force_generic(true);
        const Evidence generic = ml.evaluate(e, sigma2);
        CHECK(rel(fast.value, naive) <= 1e-9);
        CHECK(rel(generic.value, naive) <= 1e-9);
        CHECK_FALSE(generic.fast_path);
      }
    }
  }
}

TEST_CASE("the AR(1) test kernel takes the fast path and both paths agree on value and gradient") {
  Problem p = fir_problem(80, 12, test::ar1_kernel(), 4);
  MarginalLikelihood ml(p.stats, p.prior);
  const VectorXd eta = Eigen::Vector2d(1.3, 0.8);
  const Evidence fast = ml.evaluate(eta, 0.4);
  CHECK(fast.fast_path);
  ml.force_generic(true);
  const Evidence generic = ml.evaluate(eta, 0.4);
  CHECK(rel(fast.value, generic.value) <= 1e-10);
  for (Index j = 0; j < 2; ++j) CHECK(std::abs(fast.d_eta(j) - generic.d_eta(j)) <= 1e-8 * std::max(1.0, std::abs(generic.d_eta(j))));
  CHECK(std::abs(fast.d_sigma2 - generic.d_sigma2) <= 1e-8 * std::max(1.0, std::abs(generic.d_sigma2)));
}

TEST_CASE("fast_path_mean is the posterior mean after a fast evaluation and absent after a generic one") {
  Problem p = fir_problem(80, 12, test::ar1_kernel(), 4);
  MarginalLikelihood ml(p.stats, p.prior);
  const VectorXd eta = Eigen::Vector2d(1.3, 0.8);
  CHECK(ml.fast_path_mean() == nullptr);  // nothing evaluated yet
  for (bool gradient : {false, true}) {
    CAPTURE(gradient);
    const Evidence e = ml.evaluate(eta, 0.4, gradient);
    REQUIRE(e.fast_path);
    const Eigen::MatrixXd* alpha = ml.fast_path_mean();
    REQUIRE(alpha != nullptr);
    REQUIRE(alpha->cols() == 1);
    // (R + σ²K⁻¹)⁻¹r from the naive formula, and the core's own posterior.
    MatrixXd K;
    p.prior.matrix(eta, K);
    const VectorXd naive = (p.stats.R + 0.4 * K.inverse()).ldlt().solve(p.stats.r);
    CHECK((alpha->col(0) - naive).norm() <= 1e-9 * naive.norm());
    CHECK((alpha->col(0) - ml.posterior(eta, 0.4, false).mean).norm() <= 1e-12 * naive.norm());
  }
  ml.force_generic(true);
  CHECK_FALSE(ml.evaluate(eta, 0.4).fast_path);
  CHECK(ml.fast_path_mean() == nullptr);
  // A failed evaluation leaves none either.
  ml.force_generic(false);
  (void)ml.evaluate(eta, 0.4);
  REQUIRE(ml.fast_path_mean() != nullptr);
  CHECK_THROWS_AS((void)ml.evaluate(eta, -1.0), bayesid::NumericalError);
  CHECK(ml.fast_path_mean() == nullptr);
}

TEST_CASE("evidence gradient matches central finite differences (η and σ²), both paths, several blocks") {
  for (int blocks : {1, 2}) {
    for (bool shared : {false, true}) {
      if (blocks == 1 && shared) continue;
      for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
        Problem p = fir_problem(70, 6, kernel, 9, blocks, shared);
        MarginalLikelihood ml(p.stats, p.prior);
        VectorXd eta(p.prior.hyper_count());
        for (Index j = 0; j < eta.size(); j += 2) {
          eta(j) = 0.8 + 0.3 * static_cast<double>(j);
          eta(j + 1) = 0.6;
        }
        for (bool generic : {false, true}) {
          CAPTURE(blocks);
          CAPTURE(shared);
          CAPTURE(generic);
          ml.force_generic(generic);
          check_gradient(ml, eta, 0.35);
        }
      }
    }
  }
}

TEST_CASE("weighted statistics (forgetting) give the evidence of Σ_Y = ΦKΦᵀ + σ²W⁻¹") {
  Problem p = fir_problem(50, 5, test::ar1_kernel(), 21);
  const double gamma = 0.97;
  Stats weighted(5);
  VectorXd w(50);
  for (Index t = 0; t < 50; ++t) {
    weighted.scale(gamma);
    weighted.add(p.reg.phi.row(t), p.reg.y.segment(t, 1));
  }
  for (Index t = 0; t < 50; ++t) w(t) = std::pow(gamma, static_cast<double>(49 - t));
  const VectorXd eta = Eigen::Vector2d(0.9, 0.5);
  const double sigma2 = 0.3;
  MatrixXd K;
  p.prior.matrix(eta, K);
  MatrixXd sigma = p.reg.phi * K * p.reg.phi.transpose();
  sigma.diagonal() += sigma2 * w.cwiseInverse();
  Eigen::LLT<MatrixXd> llt(sigma);
  const double naive = 50 * std::log(2 * M_PI) + 2 * llt.matrixLLT().diagonal().array().log().sum() +
                       p.reg.y.dot(llt.solve(p.reg.y));
  MarginalLikelihood ml(weighted, p.prior);
  CHECK(rel(ml.evaluate(eta, sigma2).value, naive) <= 1e-9);
  ml.force_generic(true);
  CHECK(rel(ml.evaluate(eta, sigma2).value, naive) <= 1e-9);
}

TEST_CASE("posterior mean and covariance equal eq. (2.52)–(2.53)") {
  for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
    Problem p = fir_problem(40, 7, kernel, 17);
    const VectorXd eta = Eigen::Vector2d(1.1, 0.7);
    const double sigma2 = 0.25;
    MatrixXd K;
    p.prior.matrix(eta, K);
    MatrixXd sy = p.reg.phi * K * p.reg.phi.transpose();
    sy.diagonal().array() += sigma2;
    Eigen::LLT<MatrixXd> llt(sy);
    const VectorXd mean = K * p.reg.phi.transpose() * llt.solve(p.reg.y);
    const MatrixXd cov = K - K * p.reg.phi.transpose() * llt.solve(p.reg.phi * K);
    MarginalLikelihood ml(p.stats, p.prior);
    for (bool generic : {false, true}) {
      ml.force_generic(generic);
      const Posterior post = ml.posterior(eta, sigma2);
      CHECK((post.mean - mean).norm() <= 1e-9 * mean.norm());
      CHECK((post.covariance - cov).norm() <= 1e-9 * cov.norm());
    }
  }
}

TEST_CASE("a numerically singular kernel and rank-deficient data give finite evidence (generic path)") {
  // ρ = 1: K = λ 11ᵀ has rank 1; the closed-form inverse does not exist.
  Problem p = fir_problem(60, 6, test::ar1_kernel(), 5);
  MarginalLikelihood ml(p.stats, p.prior);
  const VectorXd eta = Eigen::Vector2d(0.8, 1.0);
  const Evidence e = ml.evaluate(eta, 0.3);
  CHECK_FALSE(e.fast_path);
  CHECK(std::isfinite(e.value));
  MatrixXd K;
  p.prior.matrix(eta, K);
  CHECK(rel(e.value, naive_evidence(p.reg, K, 0.3)) <= 1e-8);
  CHECK(ml.posterior(eta, 0.3).mean.allFinite());
  // Very long length scale: K is full but numerically rank 1.
  Problem q = fir_problem(60, 6, test::se_kernel(), 5);
  MarginalLikelihood mq(q.stats, q.prior);
  const Evidence eq = mq.evaluate(Eigen::Vector2d(1.0, 50.0), 0.3);
  CHECK(std::isfinite(eq.value));
  CHECK(eq.d_eta.allFinite());
  // Constant input: Φ has rank 1 (columns equal after the first rows).
  std::vector<LaggedSignal> sig{{VectorXd::Ones(40), 5}};
  const VectorXd y = VectorXd::LinSpaced(40, 0, 1);
  const Stats st = lagged_statistics(sig, y, 5);
  Prior prior;
  prior.add_block(test::ar1_kernel(), 5);
  MarginalLikelihood mc(st, prior);
  const Evidence ec = mc.evaluate(Eigen::Vector2d(1.0, 0.5), 0.1);
  CHECK(std::isfinite(ec.value));
  CHECK(ec.d_eta.allFinite());
  CHECK(rel(ec.value, naive_evidence(lagged_regression(sig, y, 5), [&] {
              MatrixXd k;
              prior.matrix(Eigen::Vector2d(1.0, 0.5), k);
              return k;
            }(), 0.1)) <= 1e-9);
}

TEST_CASE("bad hyperparameters and noise variances are NumericalErrors, never NaN") {
  Problem p = fir_problem(30, 4, test::ar1_kernel(), 1);
  MarginalLikelihood ml(p.stats, p.prior);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(1.0, 0.5), 0.0), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(1.0, 0.5), -1.0), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(1.0, 0.5), NAN), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(-1.0, 0.5), 1.0), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(1.0, 1.5), 1.0), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector2d(NAN, 0.5), 1.0), NumericalError);
  CHECK_THROWS_AS((void)ml.evaluate(Eigen::Vector3d(1.0, 0.5, 1.0), 1.0), NumericalError);
  // λ = 0 (the prior says θ = 0) is a legitimate boundary point.
  const Evidence zero = ml.evaluate(Eigen::Vector2d(0.0, 0.5), 1.0);
  CHECK(std::isfinite(zero.value));
}

TEST_CASE("the least-squares noise variance equals RSS/(N − n) of the QR solution") {
  Problem p = fir_problem(100, 10, test::ar1_kernel(), 8);
  const VectorXd theta = p.reg.phi.colPivHouseholderQr().solve(p.reg.y);
  const double expected = (p.reg.y - p.reg.phi * theta).squaredNorm() / (100 - 10);
  Index rank = 0;
  CHECK(rel(ls_noise_variance(p.stats, &rank), expected) <= 1e-9);
  CHECK(rank == 10);
  // No degrees of freedom left.
  Stats tiny = Stats::from_regression({p.reg.phi.middleRows(20, 10), p.reg.y.segment(20, 10)});
  CHECK_THROWS_AS((void)ls_noise_variance(tiny), NumericalError);
}
