// The MCMC numerics of bayesid/mcmc.hpp against closed forms: ESS of AR(1) chains,
// split-R̂ by hand and on agreeing/separated chains, Raftery–Lewis against its
// published N_min and its formula on a two-state chain of known transition
// probabilities, the recursive covariance (3.15) against the batch formula and Haario's
// recursion, the finite-difference Hessian, log coordinates and the η priors.
#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <bayesid/error.hpp>
#include <bayesid/mcmc.hpp>
#include <cmath>
#include <random>

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
namespace mcmc = bayesid::mcmc;

namespace {
VectorXd ar1(double phi, Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  VectorXd x(n);
  x(0) = normal(rng) / std::sqrt(1 - phi * phi);
  for (Index t = 1; t < n; ++t) x(t) = phi * x(t - 1) + normal(rng);
  return x;
}
}  // namespace

TEST_CASE("ess: AR(1) chains against N(1 − φ)/(1 + φ), i.i.d. against N, a stuck chain is 1") {
  const Index n = 200000;
  for (double phi : {0.0, 0.5, 0.9}) {
    CAPTURE(phi);
    const VectorXd x = ar1(phi, n, 11);
    const double exact = static_cast<double>(n) * (1 - phi) / (1 + phi);
    // The estimator's own error is about sqrt(4·window/N) relative (window ≈ a few τ):
    // under 5 % here; 12 % (monotone) and 20 % (batch means, noisier) are > 2.5 of it.
    CHECK(std::abs(mcmc::ess_monotone(x) / exact - 1) < 0.12);
    CHECK(std::abs(mcmc::ess_batch_means(x) / exact - 1) < 0.2);
  }
  CHECK(mcmc::ess_monotone(VectorXd::Constant(500, 2.0)) == 1.0);
  CHECK(mcmc::ess_batch_means(VectorXd::Constant(500, 2.0)) == 1.0);
}

TEST_CASE("autocorrelation: the FFT result equals the direct biased estimator") {
  const VectorXd x = ar1(0.7, 257, 3);
  const VectorXd rho = mcmc::autocorrelation(x);
  const VectorXd c = x.array() - x.mean();
  const double c0 = c.squaredNorm();
  for (Index k : {0, 1, 2, 7, 100, 256}) {
    const double direct = c.head(257 - k).dot(c.tail(257 - k)) / c0;
    CHECK(rho(k) == doctest::Approx(direct).epsilon(1e-10));
  }
}

TEST_CASE("split_rhat: the formula by hand, ≈ 1 for chains of one law, > 1.1 for separated or drifting ones") {
  // Halves {1,2} {3,4} {2,3} {4,5}: B = 10/3, W = 1/2, R̂ = sqrt((W/2 + B/2)/W).
  VectorXd a(4), b(4);
  a << 1, 2, 3, 4;
  b << 2, 3, 4, 5;
  CHECK(mcmc::split_rhat({a, b}) == doctest::Approx(std::sqrt((0.25 + 5.0 / 3.0) / 0.5)).epsilon(1e-12));
  std::vector<VectorXd> same, apart;
  for (std::uint64_t c = 0; c < 4; ++c) {
    same.push_back(ar1(0.5, 5000, 100 + c));
    apart.push_back(ar1(0.5, 5000, 200 + c).array() + (c == 3 ? 2.0 : 0.0));
  }
  CHECK(std::abs(mcmc::split_rhat(same) - 1) < 0.01);
  CHECK(mcmc::split_rhat(apart) > 1.1);
  // One chain that drifts: the split halves disagree even with two chains.
  VectorXd drift = ar1(0.5, 5000, 300);
  for (Index t = 0; t < drift.size(); ++t) drift(t) += 3.0 * static_cast<double>(t) / 5000.0;
  CHECK(mcmc::split_rhat({drift, ar1(0.5, 5000, 301).array() + 1.5}) > 1.1);
  CHECK_THROWS_AS((void)mcmc::split_rhat({a}), std::invalid_argument);
}

TEST_CASE("raftery_lewis: N_min = 3746 (Raftery & Lewis 1992), i.i.d. needs N_min, a two-state chain its formula") {
  CHECK(mcmc::raftery_lewis_minimum() == 3746);
  mcmc::RafteryLewisOptions median;
  median.q = 0.5;
  median.r = 0.0125;
  // Φ⁻¹(0.975)² · 0.25 / 0.0125² = 6146.6
  CHECK(mcmc::raftery_lewis_minimum(median) == 6147);
  {
    std::mt19937_64 rng(5);
    std::normal_distribution<double> normal;
    VectorXd x(40000);
    for (Index t = 0; t < x.size(); ++t) x(t) = normal(rng);
    const mcmc::RafteryLewis r = mcmc::raftery_lewis(x);
    CHECK(r.thin == 1);
    CHECK(r.burn_in <= 3);
    CHECK(std::abs(static_cast<double>(r.draws) / 3746.0 - 1) < 0.06);  // α̂ + β̂ ≈ 1, α̂β̂ ≈ q(1−q)
    CHECK(r.dependence == doctest::Approx(1.0).epsilon(0.07));
    CHECK(r.enough);
  }
  {
    // S_t a two-state Markov chain with P(0→1) = a, P(1→0) = b, P(S = 1) = a/(a+b) = q;
    // x_t < 0 exactly when S_t = 1, so Z_t = S_t and the exact figures are the formula's.
    const double a = 0.05, b = 0.45;
    mcmc::RafteryLewisOptions o;
    o.q = a / (a + b);
    o.r = 0.01;
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(0, 1);
    VectorXd x(400000);
    int s = 0;
    for (Index t = 0; t < x.size(); ++t) {
      s = s == 0 ? (u(rng) < a ? 1 : 0) : (u(rng) < b ? 0 : 1);
      x(t) = s == 1 ? -1 - u(rng) : u(rng);
    }
    const mcmc::RafteryLewis r = mcmc::raftery_lewis(x, o);
    const double phi = 1.959963984540054;
    const double nstar = (2 - a - b) * a * b / std::pow(a + b, 3) * (phi / o.r) * (phi / o.r);
    const double mstar = std::ceil(std::log(o.epsilon * (a + b) / std::max(a, b)) / std::log(std::abs(1 - a - b)));
    CHECK(r.thin == 1);
    CHECK(std::abs(static_cast<double>(r.draws) / nstar - 1) < 0.08);
    CHECK(static_cast<double>(r.burn_in) == doctest::Approx(mstar).epsilon(0.2));
  }
  // Strong dependence: I = (M + N)/N_min well above 5, the figure R&L flag.
  CHECK(mcmc::raftery_lewis(ar1(0.99, 100000, 4)).dependence > 5);
}

TEST_CASE("RunningMoments: the recursion equals the batch mean and covariance, and Haario's (3.15) for fixed s_d") {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> normal;
  const Index d = 3, n = 500;
  MatrixXd X(n, d);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < d; ++j) X(i, j) = normal(rng) * (j + 1) + 0.5 * (j == 2 ? X(i, 0) : 0.0) + 10;
  bayesid::RunningMoments m;
  // Haario et al. (2001): Π_{t+1} = (t−1)/t Π_t + s/t (t x̄_{t−1}x̄_{t−1}ᵀ − (t+1) x̄_t x̄_tᵀ + x_t x_tᵀ + εI),
  // in their indexing (points x_0..x_t); started at t = 1 with Π_1 = s(cov(x_0, x_1) + εI).
  const double s = 2.4 * 2.4 / d, eps = 1e-3;
  MatrixXd haario;
  VectorXd mean_prev;
  for (Index i = 0; i < n; ++i) {
    const VectorXd x = X.row(i).transpose();
    const VectorXd before = m.mean;
    m.add(x);
    if (i == 1) haario = mcmc::adaptive_covariance(m, s, eps);
    if (i >= 2) {
      const double t = static_cast<double>(i);
      haario = (t - 1) / t * haario +
               s / t * (t * before * before.transpose() - (t + 1) * m.mean * m.mean.transpose() + x * x.transpose() +
                        eps * MatrixXd::Identity(d, d));
    }
  }
  const VectorXd mean = X.colwise().mean().transpose();
  const MatrixXd C = (X.rowwise() - mean.transpose()).transpose() * (X.rowwise() - mean.transpose()) / (n - 1.0);
  CHECK(m.count == n);
  CHECK((m.mean - mean).norm() < 1e-12 * mean.norm());
  CHECK((m.covariance - C).norm() < 1e-10 * C.norm());
  const MatrixXd ours = mcmc::adaptive_covariance(m, s, eps);
  CHECK((ours - s * (C + eps * MatrixXd::Identity(d, d))).norm() < 1e-10 * C.norm());
  CHECK((ours - haario).norm() < 1e-8 * C.norm());
}

TEST_CASE("hessian: central differences against the analytic Hessian, also at a bound") {
  const auto f = [](const VectorXd& x) { return x(0) * x(0) * x(1) + std::exp(x(1)) + 3 * x(0) * x(2) * x(2); };
  VectorXd x(3);
  x << 0.7, -0.3, 1.2;
  MatrixXd exact(3, 3);
  exact << 2 * x(1), 2 * x(0), 3 * 2 * x(2), 2 * x(0), std::exp(x(1)), 0, 6 * x(2), 0, 6 * x(0);
  const VectorXd inf = VectorXd::Constant(3, HUGE_VAL);
  const MatrixXd H = mcmc::hessian(f, x, -inf, inf);
  CHECK((H - exact).cwiseAbs().maxCoeff() < 1e-5);
  // On a quadratic the centre may move inward and the result is still exact.
  const auto q = [](const VectorXd& y) { return 2 * y(0) * y(0) + y(0) * y(1) + 0.5 * y(1) * y(1); };
  const MatrixXd Hq = mcmc::hessian(q, VectorXd::Zero(2), VectorXd::Zero(2), VectorXd::Ones(2));
  CHECK(Hq(0, 0) == doctest::Approx(4).epsilon(1e-5));
  CHECK(Hq(0, 1) == doctest::Approx(1).epsilon(1e-5));
  CHECK(Hq(1, 1) == doctest::Approx(1).epsilon(1e-5));
}

TEST_CASE("initial_proposal: the inverse Hessian at the mode of a Gaussian, the given covariance, the box otherwise") {
  MatrixXd S(2, 2);
  S << 4e-6, 1.8e-3, 1.8e-3, 1.0;  // σ = (2e-3, 1), correlation 0.9
  const MatrixXd P = S.llt().solve(MatrixXd::Identity(2, 2));
  bayesid::Target t;
  t.dim = 2;
  t.lower = VectorXd::Constant(2, -HUGE_VAL);
  t.upper = VectorXd::Constant(2, HUGE_VAL);
  t.log_density = [P](const VectorXd& x) { return -0.5 * x.dot(P * x); };
  t.mode = VectorXd::Zero(2);
  std::string note;
  const MatrixXd pi = mcmc::initial_proposal(t, VectorXd::Ones(2), &note);
  CHECK(note == "hessian");
  CHECK((pi - S).cwiseQuotient(S).cwiseAbs().maxCoeff() < 1e-4);
  t.covariance = MatrixXd::Identity(2, 2);
  CHECK(mcmc::initial_proposal(t, VectorXd::Zero(2), &note) == MatrixXd::Identity(2, 2));
  CHECK(note == "given");
  t.covariance.reset();
  t.log_density = [](const VectorXd& x) { return x.squaredNorm(); };  // convex: no Gaussian shape
  t.lower = VectorXd::Zero(2);
  t.upper = VectorXd::Constant(2, 10.0);
  t.mode = VectorXd::Constant(2, 5.0);
  const MatrixXd box = mcmc::initial_proposal(t, VectorXd::Constant(2, 5.0), &note);
  CHECK(note == "box");
  CHECK(box(0, 0) == doctest::Approx(1.0));
  CHECK(box(0, 1) == 0.0);
}

TEST_CASE("sampling_target: log coordinates carry the Jacobian, the box and covariance are mapped") {
  bayesid::Target t;
  t.dim = 2;
  t.lower = (VectorXd(2) << 0.0, -1.0).finished();
  t.upper = (VectorXd(2) << 100.0, 1.0).finished();
  t.log = {true, false};
  t.log_density = [](const VectorXd& x) { return -x(0) + 2 * std::log(x(0)) - x(1) * x(1); };
  t.covariance = (MatrixXd(2, 2) << 4.0, 1.0, 1.0, 1.0).finished();
  const VectorXd x0 = (VectorXd(2) << 2.0, 0.5).finished();
  const bayesid::Target s = mcmc::sampling_target(t, x0);
  CHECK(s.lower(0) == -HUGE_VAL);
  CHECK(s.upper(0) == doctest::Approx(std::log(100.0)));
  const VectorXd z = mcmc::to_sampling(t, x0);
  CHECK(z(0) == doctest::Approx(std::log(2.0)));
  CHECK(mcmc::to_natural(t, z)(0) == doctest::Approx(2.0));
  CHECK(s.log_density(z) == doctest::Approx(t.log_density(x0) + std::log(2.0)));
  CHECK((*s.covariance)(0, 0) == doctest::Approx(1.0));  // 4 / 2²
  CHECK((*s.covariance)(0, 1) == doctest::Approx(0.5));
  CHECK(s.names == std::vector<std::string>{"x1", "x2"});
  t.lower(0) = -1;
  CHECK_THROWS_AS((void)mcmc::sampling_target(t, x0), bayesid::NumericalError);
}

TEST_CASE("eta priors: uniform in natural coordinates, log-uniform on the log hyperparameters") {
  std::vector<bayesid::Hyper> h(2);
  h[0].name = "lambda";
  h[0].upper = 100.0;
  h[0].log = true;
  h[1].name = "beta";
  const VectorXd eta = (VectorXd(2) << 4.0, 0.3).finished();
  using mcmc::EtaPrior;
  CHECK(mcmc::log_eta_prior(EtaPrior::uniform, h, eta) == 0.0);
  CHECK(mcmc::log_eta_prior(EtaPrior::log_uniform, h, eta) == doctest::Approx(-std::log(4.0)));
  CHECK(mcmc::log_eta_prior(EtaPrior::uniform, h, (VectorXd(2) << 4.0, 1.5).finished()) == -HUGE_VAL);
  CHECK(mcmc::log_eta_prior(EtaPrior::log_uniform, h, (VectorXd(2) << 0.0, 0.5).finished()) == -HUGE_VAL);
  CHECK(mcmc::eta_prior_from_string("log_uniform") == EtaPrior::log_uniform);
  CHECK(mcmc::to_string(EtaPrior::uniform) == "uniform");
  CHECK_THROWS_AS((void)mcmc::eta_prior_from_string("flat"), std::invalid_argument);
  // p(η|Y) ∝ p(Y|η) p(η): names, box, log flags only where Hyper::log.
  const auto loglik = [](const VectorXd& e) { return -e.squaredNorm(); };
  const bayesid::Target t = mcmc::hyperparameter_target(h, loglik, EtaPrior::log_uniform, true);
  CHECK(t.names == std::vector<std::string>{"lambda", "beta"});
  CHECK(t.log == std::vector<bool>{true, false});
  CHECK(t.upper(0) == 100.0);
  CHECK(t.log_density(eta) == doctest::Approx(-std::log(4.0) - eta.squaredNorm()));
  CHECK(t.log_density((VectorXd(2) << 4.0, 2.0).finished()) == -HUGE_VAL);
  CHECK(mcmc::hyperparameter_target(h, loglik, EtaPrior::uniform, false).log == std::vector<bool>{false, false});
}

TEST_CASE("SamplerState: JSON text round trip keeps the engine, a malformed state is a DataError") {
  bayesid::SamplerState s;
  s.x = (VectorXd(2) << 0.1, 1.0 / 3.0).finished();
  s.log_density = -1.25;
  s.proposal = (MatrixXd(2, 2) << 2.0, 0.1, 0.1, 1.0).finished();
  s.log_scale = std::log(2.88);
  s.moments.add(s.x);
  s.moments.add(s.x * 2);
  s.steps = 7;
  s.accepted = 3;
  s.rng.seed(42);
  s.rng.discard(1000);
  const bayesid::SamplerState r = bayesid::SamplerState::from_json(nlohmann::json::parse(s.to_json().dump()));
  CHECK(r.x == s.x);
  CHECK(r.proposal == s.proposal);
  CHECK(r.log_scale == s.log_scale);
  CHECK(r.moments.covariance == s.moments.covariance);
  CHECK(r.steps == 7);
  auto e1 = s.rng, e2 = r.rng;
  CHECK(e1() == e2());
  nlohmann::json bad = s.to_json();
  bad["proposal"] = {{1.0}};
  CHECK_THROWS_AS((void)bayesid::SamplerState::from_json(bad), bayesid::DataError);
  bad = s.to_json();
  bad.erase("rng");
  CHECK_THROWS_AS((void)bayesid::SamplerState::from_json(bad), bayesid::DataError);
}
