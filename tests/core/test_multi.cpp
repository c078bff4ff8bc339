// Plugin API 5's core (docs/algorithms.md, "Several outputs and a mean"): m outputs that
// share Φ and the prior against the naive per-output formula (the sum of single-output
// evidences, gradients by finite differences), a mean Ψβ(η) of the data against the naive
// N×N evidence of y − Ψβ, a prior mixing a parametric and an input-space block (thesis
// eq. 6.39) with Proposition 6.3.1 as a closed form, and regressors that depend on a
// hyperparameter (MarginalLikelihood::evaluate with directions ∂Stats/∂τ) against finite
// differences of the evidence with the statistics rebuilt at each τ.
#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <cmath>
#include <random>

#include "support.hpp"
#include "test_kernels.hpp"

using namespace bayesid;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

Hyper hyper(std::string name, double lower, double upper, double initial = 0.0, bool log = false, bool magnitude = false) {
  Hyper h;
  h.name = std::move(name);
  h.lower = lower;
  h.upper = upper;
  h.initial = initial;
  h.log = log;
  h.magnitude = magnitude;
  return h;
}

// K = λI with its closed-form (diagonal, so tridiagonal) inverse: the ρ²I and γ²I of ch. 6.
class ScaledIdentity final : public Kernel {
 public:
  explicit ScaledIdentity(std::string name) : name_(std::move(name)) {}
  std::vector<Hyper> hyperparameters() const override {
    return {hyper(name_, 0.0, 1e12, 1.0, false, true)};
  }
  void matrix(Index n, const VectorXd& eta, MatrixXd& K) const override { K = eta(0) * MatrixXd::Identity(n, n); }
  void gradient(Index n, const VectorXd&, std::vector<MatrixXd>& dK) const override {
    dK.resize(1);
    dK[0].setIdentity(n, n);
  }
  bool tridiagonal_inverse(Index n, const VectorXd& eta, TridiagonalInverse& out) const override {
    const double l = eta(0);
    if (!(l > 0)) return false;
    out.diag.setConstant(n, 1.0 / l);
    out.sub.setZero(std::max<Index>(n - 1, 0));
    out.logdet = static_cast<double>(n) * std::log(l);
    out.ddiag.assign(1, VectorXd::Constant(n, -1.0 / (l * l)));
    out.dsub.assign(1, VectorXd::Zero(std::max<Index>(n - 1, 0)));
    out.dlogdet = VectorXd::Constant(1, static_cast<double>(n) / l);
    return true;
  }

 private:
  std::string name_;
};

MatrixXd gaussian(Index rows, Index cols, std::mt19937_64& rng, double scale = 1.0) {
  std::normal_distribution<double> g;
  MatrixXd m(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) m(i, j) = scale * g(rng);
  return m;
}

double rel(double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); }

// Central differences of f at x in every coordinate, step h·max(1, |x_j|).
VectorXd fd(const std::function<double(const VectorXd&)>& f, const VectorXd& x, double h = 1e-6) {
  return test::finite_difference(f, x, h);
}

// |a − b| ≤ tol·max(1, |b|), plus (for finite differences of a value f) the rounding
// floor of central differences, a few ε|f|/h = 1e-9·|f| at h = 1e-6.
void check_close(const VectorXd& a, const VectorXd& b, double tol, double value = 0.0) {
  REQUIRE(a.size() == b.size());
  for (Index j = 0; j < a.size(); ++j) {
    CAPTURE(j);
    CAPTURE(a(j));
    CAPTURE(b(j));
    CHECK(std::abs(a(j) - b(j)) <= tol * std::max(1.0, std::abs(b(j))) + 1e-9 * std::abs(value));
  }
}

// y_k = Φθ_k + e_k, k = 1..m, with θ_k drawn per output.
struct Shared {
  MatrixXd phi, Y;
  std::vector<MatrixXd> psi;  // per output (empty: no mean)
};

Shared shared_problem(Index N, Index c, Index m, Index p, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Shared s;
  s.phi = gaussian(N, c, rng);
  const MatrixXd theta = gaussian(c, m, rng, 0.5);
  s.Y = s.phi * theta + gaussian(N, m, rng, 0.3);
  if (p > 0) {
    const VectorXd beta = gaussian(p, 1, rng);
    for (Index k = 0; k < m; ++k) {
      s.psi.push_back(gaussian(N, p, rng));
      s.Y.col(k) += s.psi.back() * beta;
    }
  }
  return s;
}

}  // namespace

TEST_CASE("m outputs sharing Φ: one factorisation gives the sum of the single-output evidences and gradients") {
  const Index N = 50, c = 7, m = 4;
  const Shared sp = shared_problem(N, c, m, 0, 11);
  const Stats stats = Stats::shared(sp.phi, sp.Y);
  CHECK(stats.outputs() == m);
  for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
    Prior prior;
    prior.add_block(kernel, c);
    MarginalLikelihood joint(stats, prior);
    const VectorXd eta = Eigen::Vector2d(0.9, 0.6);
    for (bool generic : {false, true}) {
      CAPTURE(generic);
      joint.force_generic(generic);
      const double sigma2 = 0.2;
      const Evidence e = joint.evaluate(eta, sigma2, true);
      // The naive reference: each output alone, the N×N formula and its own core evaluation.
      MatrixXd K;
      prior.matrix(eta, K);
      double naive = 0.0, single = 0.0, single_ds = 0.0;
      VectorXd single_grad = VectorXd::Zero(eta.size());
      for (Index k = 0; k < m; ++k) {
        naive += naive_evidence(Regression{sp.phi, sp.Y.col(k)}, K, sigma2);
        const Stats sk = stats.output(k);
        MarginalLikelihood one(sk, prior);
        one.force_generic(generic);
        const Evidence ek = one.evaluate(eta, sigma2, true);
        single += ek.value;
        single_grad += ek.d_eta;
        single_ds += ek.d_sigma2;
      }
      CHECK(rel(e.value, naive) <= 1e-9);
      CHECK(rel(e.value, single) <= 1e-11);
      check_close(e.d_eta, single_grad, 1e-9);
      CHECK(rel(e.d_sigma2, single_ds) <= 1e-9);
      // and against finite differences of the naive sum
      const auto f = [&](const VectorXd& x) {
        MatrixXd Kx;
        prior.matrix(x, Kx);
        double v = 0.0;
        for (Index k = 0; k < m; ++k) v += naive_evidence(Regression{sp.phi, sp.Y.col(k)}, Kx, sigma2);
        return v;
      };
      check_close(e.d_eta, fd(f, eta), 1e-6, e.value);
      const double h = 1e-6;
      const double ds = (joint.evaluate(eta, sigma2 + h, false).value - joint.evaluate(eta, sigma2 - h, false).value) /
                        (2 * h);
      CHECK(rel(e.d_sigma2, ds) <= 1e-6);
    }
  }
}

TEST_CASE("m outputs: the posterior stacks the per-output posteriors, least squares pools σ²") {
  const Index N = 40, c = 5, m = 3;
  const Shared sp = shared_problem(N, c, m, 0, 12);
  const Stats stats = Stats::shared(sp.phi, sp.Y);
  Prior prior;
  prior.add_block(test::ar1_kernel(), c);
  MarginalLikelihood joint(stats, prior);
  const VectorXd eta = Eigen::Vector2d(1.1, 0.5);
  for (bool generic : {false, true}) {
    joint.force_generic(generic);
    const Posterior post = joint.posterior(eta, 0.3, true);
    REQUIRE(post.mean.size() == c * m);
    REQUIRE(post.covariance.rows() == c);
    for (Index k = 0; k < m; ++k) {
      const Stats sk = stats.output(k);
      MarginalLikelihood one(sk, prior);
      const Posterior pk = one.posterior(eta, 0.3, true);
      check_close(post.mean.segment(k * c, c), pk.mean, 1e-10);
      CHECK((post.covariance - pk.covariance).norm() <= 1e-10 * pk.covariance.norm());
    }
  }
  const LeastSquares ls = least_squares(stats);
  REQUIRE(ls.theta.size() == c * m);
  double rss = 0.0;
  for (Index k = 0; k < m; ++k) {
    const VectorXd tk = sp.phi.colPivHouseholderQr().solve(sp.Y.col(k));
    check_close(ls.theta.segment(k * c, c), tk, 1e-9);
    rss += (sp.Y.col(k) - sp.phi * tk).squaredNorm();
  }
  CHECK(rel(ls.sigma2, rss / static_cast<double>(m * (N - c))) <= 1e-10);
  // add/remove are single-output operations
  Stats copy = stats;
  CHECK_THROWS_AS(copy.add(sp.phi.topRows(1), sp.Y.col(0).head(1)), std::logic_error);
  copy.scale(0.5);
  CHECK(rel(copy.yy_of(2), 0.5 * stats.yy_of(2)) <= 1e-15);
}

TEST_CASE("a mean Ψβ(η) (eq. 6.30–6.31): the naive evidence of y − Ψβ, the β gradient, one and several outputs") {
  const Index N = 45, c = 6, p = 3;
  for (Index m : {1, 3}) {
    CAPTURE(m);
    const Shared sp = shared_problem(N, c, m, p, 13);
    const Stats stats = Stats::shared(sp.phi, sp.Y, sp.psi);
    REQUIRE(stats.mean_dim() == p);
    for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
      Prior prior;
      prior.add_block(kernel, c);
      const Index first = prior.add_hyperparameters({hyper("pi1", -1e3, 1e3, 0),
                                                     hyper("pi2", -1e3, 1e3, 0),
                                                     hyper("pi3", -1e3, 1e3, 0)},
                                                    "rbd.");
      CHECK(first == 2);
      CHECK(prior.hyperparameters()[3].name == "rbd.pi2");
      prior.set_mean_from_hyperparameters(first, p);
      MarginalLikelihood ml(stats, prior);
      VectorXd eta(5);
      eta << 0.8, 0.7, 0.3, -0.5, 1.2;
      const double sigma2 = 0.25;
      const auto naive = [&](const VectorXd& x) {
        MatrixXd K;
        prior.matrix(x, K);
        double v = 0.0;
        for (Index k = 0; k < m; ++k)
          v += naive_evidence(Regression{sp.phi, sp.Y.col(k), sp.psi[static_cast<std::size_t>(k)]}, K, sigma2,
                              x.tail(p));
        return v;
      };
      for (bool generic : {false, true}) {
        CAPTURE(generic);
        ml.force_generic(generic);
        const Evidence e = ml.evaluate(eta, sigma2, true);
        CHECK(rel(e.value, naive(eta)) <= 1e-9);
        // (differences of the core's value: the naive N×N Cholesky adds its own rounding)
        check_close(e.d_eta, fd([&](const VectorXd& x) { return ml.evaluate(x, sigma2, false).value; }, eta), 1e-6,
                    e.value);
        const double h = 1e-6;
        const double ds =
            (ml.evaluate(eta, sigma2 + h, false).value - ml.evaluate(eta, sigma2 - h, false).value) / (2 * h);
        CHECK(rel(e.d_sigma2, ds) <= 1e-6);
      }
      // A fixed β (SP2, eq. 6.34–6.35): the same value, no gradient through β.
      Prior fixed;
      fixed.add_block(kernel, c);
      fixed.set_fixed_mean(eta.tail(p));
      MarginalLikelihood mf(stats, fixed);
      const Evidence ef = mf.evaluate(eta.head(2), sigma2, true);
      CHECK(rel(ef.value, naive(eta)) <= 1e-9);
      check_close(ef.d_eta, ml.evaluate(eta, sigma2, true).d_eta.head(2), 1e-9);
    }
  }
  // Statistics with a mean need a prior with one (and the other way round).
  const Shared sp = shared_problem(20, 3, 1, 2, 14);
  const Stats with_mean = Stats::shared(sp.phi, sp.Y, sp.psi);
  Prior plain;
  plain.add_block(test::ar1_kernel(), 3);
  CHECK_THROWS_AS(MarginalLikelihood(with_mean, plain), std::invalid_argument);
}

TEST_CASE("profile_mean (plugin API 13): the generalised least-squares β̂ of eq. 6.45 from the naive Σ_Y, where the value "
          "is stationary in β and minimal over it") {
  const Index N = 45, c = 6, p = 3;
  for (Index m : {1, 3}) {
    CAPTURE(m);
    const Shared sp = shared_problem(N, c, m, p, 31);
    const Stats stats = Stats::shared(sp.phi, sp.Y, sp.psi);
    for (auto kernel : {test::ar1_kernel(), test::se_kernel()}) {
      Prior prior;
      prior.add_block(kernel, c);
      const Index first =
          prior.add_hyperparameters({hyper("pi1", -1e3, 1e3, 0), hyper("pi2", -1e3, 1e3, 0), hyper("pi3", -1e3, 1e3, 0)});
      prior.set_mean_from_hyperparameters(first, p);
      VectorXd eta(5);
      eta << 0.8, 0.7, 0.3, -0.5, 1.2;  // β here is any value: profile_mean ignores it
      const double sigma2 = 0.25;
      // β̂ = (Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k)⁻¹ Σ_k Ψ_kᵀΣ_Y⁻¹y_k with Σ_Y = ΦKΦᵀ + σ²I.
      MatrixXd K;
      prior.matrix(eta, K);
      MatrixXd Sy = sp.phi * K * sp.phi.transpose();
      Sy.diagonal().array() += sigma2;
      const Eigen::LLT<MatrixXd> llt(Sy);
      MatrixXd G = MatrixXd::Zero(p, p);
      VectorXd g = VectorXd::Zero(p);
      for (Index k = 0; k < m; ++k) {
        const MatrixXd& psi = sp.psi[static_cast<std::size_t>(k)];
        G += psi.transpose() * llt.solve(psi);
        g += psi.transpose() * llt.solve(VectorXd(sp.Y.col(k)));
      }
      const VectorXd reference = G.ldlt().solve(g);
      MarginalLikelihood ml(stats, prior);
      for (bool generic : {false, true}) {
        CAPTURE(generic);
        ml.force_generic(generic);
        VectorXd beta;
        ml.profile_mean(eta, sigma2, beta);
        CHECK((beta - reference).norm() <= 1e-9 * std::max(1.0, reference.norm()));
        VectorXd at = eta;
        at.tail(p) = beta;
        const Evidence e = ml.evaluate(at, sigma2, true);
        if (generic) CHECK_FALSE(e.fast_path);  // (the AR(1) kernel takes the fast path otherwise, SE never)
        for (Index j = first; j < first + p; ++j) CHECK(std::abs(e.d_eta(j)) <= 1e-9 * std::abs(e.value));
        for (Index j = 0; j < p; ++j) {
          VectorXd off = at;
          off(first + j) += 0.01;
          CHECK(ml.evaluate(off, sigma2, false).value > e.value);
        }
        CHECK((ml.fast_path_mean() != nullptr) == e.fast_path);
      }
    }
  }
  // No mean: a logic error; a mean that the data cannot identify (Ψ = 0): a numerical error.
  const Shared plain = shared_problem(20, 3, 1, 0, 32);
  const Stats no_mean = Stats::shared(plain.phi, plain.Y, {});
  Prior none;
  none.add_block(test::ar1_kernel(), 3);
  MarginalLikelihood mn(no_mean, none);
  VectorXd beta;
  CHECK_THROWS_AS(mn.profile_mean(none.initial(), 0.5, beta), std::logic_error);
  const Stats zero_psi = Stats::shared(plain.phi, plain.Y, {MatrixXd::Zero(20, 2)});
  Prior with_mean;
  with_mean.add_block(test::ar1_kernel(), 3);
  with_mean.set_mean_from_hyperparameters(with_mean.add_hyperparameters({hyper("pi1", -1, 1), hyper("pi2", -1, 1)}), 2);
  MarginalLikelihood mz(zero_psi, with_mean);
  CHECK_THROWS_AS(mz.profile_mean(with_mean.initial(), 0.5, beta), NumericalError);
}

TEST_CASE("a parametric block beside an input-space block (eq. 6.39) and Proposition 6.3.1 (SPK → SP as γ → ∞)") {
  // SPK: Φ = [Ψ, Φ_α], θ = [π; α], K = blockdiag(γ²I_p, ρ²I_c). SP: Φ_α with the mean Ψπ.
  const Index N = 60, c = 5, p = 3;
  const Shared sp = shared_problem(N, c, 1, p, 15);
  const MatrixXd& Psi = sp.psi[0];
  const VectorXd y = sp.Y.col(0);
  const double rho2 = 0.7, sigma2 = 0.15;
  MatrixXd both(N, p + c);
  both << Psi, sp.phi;
  const Stats spk_stats = Stats::from_regression(Regression{both, y});
  Prior spk;
  spk.add_block(std::make_shared<ScaledIdentity>("gamma2"), p, "rbd.");
  spk.add_block(std::make_shared<ScaledIdentity>("rho2"), c, "np.");
  CHECK(spk.hyperparameters()[0].name == "rbd.gamma2");
  MarginalLikelihood mk(spk_stats, spk);
  // The mixed prior against the naive N×N formula, value and gradient, both paths.
  const VectorXd eta_k = Eigen::Vector2d(2.0, rho2);
  MatrixXd K;
  spk.matrix(eta_k, K);
  const auto naive_k = [&](const VectorXd& x) {
    MatrixXd Kx;
    spk.matrix(x, Kx);
    return naive_evidence(Regression{both, y}, Kx, sigma2);
  };
  for (bool generic : {false, true}) {
    mk.force_generic(generic);
    const Evidence e = mk.evaluate(eta_k, sigma2, true);
    CHECK(e.fast_path == !generic);
    CHECK(rel(e.value, naive_k(eta_k)) <= 1e-9);
    check_close(e.d_eta, fd(naive_k, eta_k), 1e-6, e.value);
  }
  mk.force_generic(false);

  // SP: the mean Ψπ with π as hyperparameters.
  const Stats sp_stats = Stats::shared(sp.phi, sp.Y, sp.psi);
  Prior spm;
  spm.add_block(std::make_shared<ScaledIdentity>("rho2"), c, "np.");
  const Index first = spm.add_hyperparameters(
      {hyper("p1", -1e6, 1e6, 0.0), hyper("p2", -1e6, 1e6, 0.0),
       hyper("p3", -1e6, 1e6, 0.0)},
      "rbd.");
  spm.set_mean_from_hyperparameters(first, p);
  MarginalLikelihood mm(sp_stats, spm);
  // π̂_WLS (6.45) with R = ρ²ΦΦᵀ + σ²I, the minimiser of SP's evidence over π: its gradient vanishes there.
  MatrixXd Rn = rho2 * sp.phi * sp.phi.transpose();
  Rn.diagonal().array() += sigma2;
  const Eigen::LLT<MatrixXd> R_llt(Rn);
  const MatrixXd RiPsi = R_llt.solve(Psi);
  const MatrixXd G = Psi.transpose() * RiPsi;
  const VectorXd pi_wls = G.ldlt().solve(RiPsi.transpose() * y);
  VectorXd eta_m(1 + p);
  eta_m << rho2, pi_wls;
  const Evidence at_wls = mm.evaluate(eta_m, sigma2, true);
  for (Index j = 1; j <= p; ++j) CHECK(std::abs(at_wls.d_eta(j)) <= 1e-8 * std::max(1.0, std::abs(at_wls.value)));
  // L_K − L_m(π̂) − log det(I + γ²ΨᵀR⁻¹Ψ) → 0 as γ → ∞ (6.47), and α̂ of SPK → α̂ of SP.
  const Posterior post_sp = mm.posterior(eta_m, sigma2, false);
  double previous = HUGE_VAL;
  for (double gamma2 : {1e2, 1e4, 1e6}) {
    CAPTURE(gamma2);
    const VectorXd eta_g = Eigen::Vector2d(gamma2, rho2);
    const double lk = mk.evaluate(eta_g, sigma2, false).value;
    MatrixXd I_plus = gamma2 * G;
    I_plus.diagonal().array() += 1.0;
    const Eigen::LLT<MatrixXd> ip(I_plus);
    double logdet = 0.0;
    for (Index i = 0; i < p; ++i) logdet += 2.0 * std::log(ip.matrixLLT()(i, i));
    const double gap = std::abs(lk - at_wls.value - logdet);
    CHECK(gap < previous);
    previous = gap;
    const Posterior post_k = mk.posterior(eta_g, sigma2, false);
    const VectorXd alpha_k = post_k.mean.tail(c);
    if (gamma2 >= 1e6) {
      CHECK(gap <= 1e-4);
      CHECK((alpha_k - post_sp.mean).norm() <= 1e-4 * post_sp.mean.norm());
      CHECK((post_k.mean.head(p) - pi_wls).norm() <= 1e-4 * pi_wls.norm());
    }
  }
}

namespace {

// Random-feature-like regressors φ_j(x) = cos(w_j x / τ + b_j) with the width τ a
// hyperparameter (outside K), and their derivative ∂φ_j/∂τ = sin(w_j x/τ + b_j) w_j x / τ².
struct Features {
  VectorXd x, w, b;
  MatrixXd phi(double tau) const {
    MatrixXd f(x.size(), w.size());
    for (Index j = 0; j < w.size(); ++j)
      f.col(j) = ((w(j) / tau) * x.array() + b(j)).cos().matrix();
    return f;
  }
  MatrixXd dphi(double tau) const {
    MatrixXd f(x.size(), w.size());
    for (Index j = 0; j < w.size(); ++j)
      f.col(j) = (((w(j) / tau) * x.array() + b(j)).sin() * (w(j) / (tau * tau)) * x.array()).matrix();
    return f;
  }
};

// ∂Stats/∂τ for Stats::shared(Φ(τ), Y, Ψ): dR = dΦᵀΦ + ΦᵀdΦ, dr_k = dΦᵀy_k, d(ΦᵀΨ_k) = dΦᵀΨ_k.
Stats stats_direction(const MatrixXd& phi, const MatrixXd& dphi, const MatrixXd& Y, const std::vector<MatrixXd>& psi) {
  Stats d(phi.cols());
  d.R = dphi.transpose() * phi;
  d.R += d.R.transpose().eval();
  const MatrixXd dr = dphi.transpose() * Y;
  d.r = dr.col(0);
  if (Y.cols() > 1) d.r_more = dr.rightCols(Y.cols() - 1);
  if (!psi.empty()) {
    const Index p = psi[0].cols();
    d.mean_cross.resize(phi.cols(), p * Y.cols());
    for (Index k = 0; k < Y.cols(); ++k)
      d.mean_cross.middleCols(k * p, p) = dphi.transpose() * psi[static_cast<std::size_t>(k)];
  }
  return d;
}

}  // namespace

TEST_CASE("regressors that depend on a hyperparameter (τ of random features): the gradient through Φ(τ)") {
  const Index N = 40, d = 6, p = 2;
  std::mt19937_64 rng(16);
  Features feat;
  feat.x = gaussian(N, 1, rng);
  feat.w = gaussian(d, 1, rng);
  feat.b = gaussian(d, 1, rng);
  for (Index m : {1, 3}) {
    for (bool with_mean : {false, true}) {
      CAPTURE(m);
      CAPTURE(with_mean);
      const MatrixXd Y = gaussian(N, m, rng);
      std::vector<MatrixXd> psi;
      if (with_mean)
        for (Index k = 0; k < m; ++k) psi.push_back(gaussian(N, p, rng));
      Prior prior;
      prior.add_block(std::make_shared<ScaledIdentity>("rho2"), d);
      const Index tau_index = prior.add_hyperparameters({hyper("tau", 0.1, 10, 1, true)});
      if (with_mean) {
        const Index first = prior.add_hyperparameters(
            {hyper("pi1", -10, 10, 0.0), hyper("pi2", -10, 10, 0.0)});
        prior.set_mean_from_hyperparameters(first, p);
      }
      VectorXd eta(prior.hyper_count());
      eta(0) = 0.6;
      eta(tau_index) = 1.3;
      if (with_mean) eta.tail(p) << 0.4, -0.7;
      const double sigma2 = 0.3;
      // The evidence with the statistics rebuilt at η (what ml does with such a model).
      const auto value = [&](const VectorXd& x) {
        const Stats s = Stats::shared(feat.phi(x(tau_index)), Y, psi);
        MarginalLikelihood ml(s, prior);
        return ml.evaluate(x, sigma2, false).value;
      };
      Stats live = Stats::shared(feat.phi(eta(tau_index)), Y, psi);
      MarginalLikelihood ml(live, prior);
      std::vector<Stats> directions(static_cast<std::size_t>(prior.hyper_count()));
      directions[static_cast<std::size_t>(tau_index)] =
          stats_direction(feat.phi(eta(tau_index)), feat.dphi(eta(tau_index)), Y, psi);
      for (bool generic : {false, true}) {
        CAPTURE(generic);
        ml.force_generic(generic);
        Evidence e;
        ml.evaluate(eta, sigma2, directions, e);
        check_close(e.d_eta, fd(value, eta), 1e-6, e.value);
        // derivative() alone is the τ part.
        const Evidence without = ml.evaluate(eta, sigma2, true);
        CHECK(rel(e.d_eta(tau_index) - without.d_eta(tau_index),
                  ml.derivative(directions[static_cast<std::size_t>(tau_index)], eta, sigma2)) <= 1e-10);
      }
    }
  }
}

TEST_CASE("Prior::add_hyperparameters: names, order, boxes, blocks first") {
  Prior prior;
  prior.add_block(test::ar1_kernel(), 4);
  prior.add_hyperparameters({hyper("tau", 0.5, 2.0, 1.0)}, "features.");
  CHECK(prior.hyper_count() == 3);
  CHECK(prior.hyperparameters().back().name == "features.tau");
  CHECK(prior.initial()(2) == 1.0);
  VectorXd eta(3);
  eta << 1.0, 0.5, 3.0;
  CHECK_FALSE(prior.contains(eta));
  eta(2) = 1.5;
  CHECK(prior.contains(eta));
  // ∂K/∂τ = 0 and K is the kernel's
  std::vector<MatrixXd> dK;
  prior.gradient(eta, dK);
  REQUIRE(dK.size() == 3);
  CHECK(dK[2].norm() == 0.0);
  MatrixXd K, K1;
  prior.matrix(eta, K);
  test::ar1_kernel()->matrix(4, eta.head(2), K1);
  CHECK((K - K1).norm() == 0.0);
  CHECK_THROWS_AS(prior.add_block(test::ar1_kernel(), 2), std::logic_error);
  CHECK_THROWS_AS(prior.add_hyperparameters({hyper("Bad", 0.0, 1.0, 0.0)}), PluginError);
  CHECK_THROWS_AS(prior.add_hyperparameters({hyper("tau", 0.0, 1.0, 0.0)}, "features."), PluginError);
  CHECK_THROWS_AS(prior.mean(eta, eta, nullptr), std::logic_error);
}

TEST_CASE("a Gaussian prior on the mean's coefficients (add_mean_prior, SPK with one π for every output)") {
  // y_k = Ψ_kβ + Φ(τ)α_k + e_k, α_k ~ N(0, ρ²I), β ~ N(0, γ²I) shared by the m outputs. The core's
  // value at (η, β) minimised over β is −2 log p(Y | η) of the joint N·m × N·m covariance
  //   I_m ⊗ (ρ²ΦΦᵀ + σ²I) + [Ψ_1; …; Ψ_m] γ² [Ψ_1; …; Ψ_m]ᵀ,
  // reached at β = E[β | Y, η]; the gradient (β, γ², ρ², σ², τ through Φ) against finite differences.
  const Index N = 30, d = 5, p = 3;
  std::mt19937_64 rng(23);
  Features feat;
  feat.x = gaussian(N, 1, rng);
  feat.w = gaussian(d, 1, rng);
  feat.b = gaussian(d, 1, rng);
  for (Index m : {1, 3}) {
    CAPTURE(m);
    std::vector<MatrixXd> psi;
    for (Index k = 0; k < m; ++k) psi.push_back(gaussian(N, p, rng));
    const VectorXd beta_true = gaussian(p, 1, rng);
    MatrixXd Y = gaussian(N, m, rng, 0.4);
    for (Index k = 0; k < m; ++k) Y.col(k) += psi[static_cast<std::size_t>(k)] * beta_true;
    Prior prior;
    prior.add_mean_prior(std::make_shared<ScaledIdentity>("gamma2"), "rbd.");
    prior.add_block(std::make_shared<ScaledIdentity>("rho2"), d);
    const Index tau_index = prior.add_hyperparameters({hyper("tau", 0.1, 10, 1, true)});
    const Index first = prior.add_hyperparameters({hyper("pi1", -10, 10), hyper("pi2", -10, 10), hyper("pi3", -10, 10)});
    prior.set_mean_from_hyperparameters(first, p);
    REQUIRE(prior.hyper_count() == 6);
    CHECK(prior.hyperparameters()[0].name == "rbd.gamma2");
    CHECK(prior.dim() == d);
    const double gamma2 = 1.7, rho2 = 0.6, tau = 1.2, sigma2 = 0.25;

    // The naive joint evidence and E[β | Y] at (γ², ρ², τ, σ²).
    const auto naive = [&](double g2, double r2, double t, double s2, VectorXd* beta_mean) {
      const MatrixXd phi = feat.phi(t);
      MatrixXd Sy = r2 * phi * phi.transpose();
      Sy.diagonal().array() += s2;
      MatrixXd Psi(N * m, p), Sigma = MatrixXd::Zero(N * m, N * m);
      VectorXd y(N * m);
      for (Index k = 0; k < m; ++k) {
        Psi.middleRows(k * N, N) = psi[static_cast<std::size_t>(k)];
        Sigma.block(k * N, k * N, N, N) = Sy;
        y.segment(k * N, N) = Y.col(k);
      }
      Sigma += g2 * Psi * Psi.transpose();
      const Eigen::LLT<MatrixXd> llt(Sigma);
      double logdet = 0.0;
      for (Index i = 0; i < N * m; ++i) logdet += 2.0 * std::log(llt.matrixLLT()(i, i));
      if (beta_mean) *beta_mean = g2 * Psi.transpose() * llt.solve(y);  // cov(β, Y) Var(Y)⁻¹ Y
      return static_cast<double>(N * m) * std::log(2.0 * M_PI) + logdet + y.dot(llt.solve(y));
    };
    VectorXd beta_hat;
    const double reference = naive(gamma2, rho2, tau, sigma2, &beta_hat);
    VectorXd eta(6);
    eta << gamma2, rho2, tau, beta_hat;
    const auto value = [&](const VectorXd& x, double s2) {
      const Stats s = Stats::shared(feat.phi(x(tau_index)), Y, psi);
      MarginalLikelihood ml(s, prior);
      return ml.evaluate(x, s2, false).value;
    };
    Stats live = Stats::shared(feat.phi(tau), Y, psi);
    MarginalLikelihood ml(live, prior);
    std::vector<Stats> directions(6);
    directions[static_cast<std::size_t>(tau_index)] = stats_direction(feat.phi(tau), feat.dphi(tau), Y, psi);
    for (bool generic : {false, true}) {
      CAPTURE(generic);
      ml.force_generic(generic);
      Evidence e;
      ml.evaluate(eta, sigma2, directions, e);
      CHECK(e.fast_path == !generic);
      CHECK(rel(e.value, reference) <= 1e-10);
      // profile_mean gives E[β | Y] from any β (API 13).
      VectorXd profiled, moved = eta;
      moved.tail(p).setConstant(2.0);
      ml.profile_mean(moved, sigma2, profiled);
      CHECK((profiled - beta_hat).norm() <= 1e-9 * std::max(1.0, beta_hat.norm()));
      // At E[β | Y] the value is stationary in β; the rest against finite differences.
      for (Index j = first; j < first + p; ++j) CHECK(std::abs(e.d_eta(j)) <= 1e-8 * std::abs(e.value));
      check_close(e.d_eta, fd([&](const VectorXd& x) { return value(x, sigma2); }, eta), 1e-6, e.value);
      const auto in_sigma2 = [&](const VectorXd& s) { return value(eta, s(0)); };
      check_close(VectorXd::Constant(1, e.d_sigma2), fd(in_sigma2, VectorXd::Constant(1, sigma2)), 1e-6, e.value);
      // Away from E[β | Y] an upper bound of the marginal likelihood's −2 log (a minimum over β).
      VectorXd off = eta;
      off.tail(p) += VectorXd::Constant(p, 0.3);
      CHECK(ml.evaluate(off, sigma2, false).value > reference);
      // derivative() alone is the τ part, with the mean prior's.
      const Evidence without = ml.evaluate(eta, sigma2, true);
      CHECK(rel(e.d_eta(tau_index) - without.d_eta(tau_index),
                ml.derivative(directions[static_cast<std::size_t>(tau_index)], eta, sigma2)) <= 1e-10);
    }
    ml.force_generic(false);
    // The posterior of α_1..α_m with β integrated out (API 11): the α blocks of the joint
    // posterior of [β; α_1; …; α_m] under the prior blockdiag(γ²I, ρ²I, …, ρ²I), each output
    // its own covariance σ²Ξ + Z_kH⁻¹Z_kᵀ (at β = E[β | Y] the means are the marginal ones).
    {
      const MatrixXd phi = feat.phi(tau);
      const Index D = p + m * d;
      MatrixXd A = MatrixXd::Zero(N * m, D);
      VectorXd y(N * m), prior_var(D);
      for (Index k = 0; k < m; ++k) {
        A.block(k * N, 0, N, p) = psi[static_cast<std::size_t>(k)];
        A.block(k * N, p + k * d, N, d) = phi;
        y.segment(k * N, N) = Y.col(k);
      }
      prior_var.head(p).setConstant(gamma2);
      prior_var.tail(m * d).setConstant(rho2);
      MatrixXd H = A.transpose() * A / sigma2;
      H.diagonal() += prior_var.cwiseInverse();
      const MatrixXd joint = Eigen::LLT<MatrixXd>(H).solve(MatrixXd::Identity(D, D));
      const VectorXd joint_mean = joint * A.transpose() * y / sigma2;
      for (bool generic : {false, true}) {
        CAPTURE(generic);
        ml.force_generic(generic);
        const Posterior post = ml.posterior(eta, sigma2, true);
        REQUIRE(post.covariance.rows() == m * d);
        REQUIRE(post.covariance.cols() == d);
        for (Index k = 0; k < m; ++k) {
          CHECK((post.mean.segment(k * d, d) - joint_mean.segment(p + k * d, d)).norm() <= 1e-8 * joint_mean.norm());
          CHECK((post.covariance.middleRows(k * d, d) - joint.block(p + k * d, p + k * d, d, d)).norm() <=
                1e-8 * joint.norm());
        }
      }
      ml.force_generic(false);
    }
    // The mean prior must have a mean; a second prior is refused; it comes before extras.
    Prior bad;
    bad.add_mean_prior(std::make_shared<ScaledIdentity>("gamma2"));
    bad.add_block(std::make_shared<ScaledIdentity>("rho2"), d);
    CHECK_THROWS_AS(bad.add_mean_prior(std::make_shared<ScaledIdentity>("g2")), std::logic_error);
    const Stats plain = Stats::shared(feat.phi(tau), Y, {});
    CHECK_THROWS_AS(MarginalLikelihood(plain, bad), std::invalid_argument);
    Prior late;
    late.add_block(std::make_shared<ScaledIdentity>("rho2"), d);
    late.add_hyperparameters({hyper("tau", 0.1, 10, 1, true)});
    CHECK_THROWS_AS(late.add_mean_prior(std::make_shared<ScaledIdentity>("gamma2")), std::logic_error);
  }
}
