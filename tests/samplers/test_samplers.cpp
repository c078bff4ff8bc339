// The `rwmh` and `am` sampler plugins, loaded through the registry and run by the
// library's driver (mcmc::sample), on analytic targets with fixed seeds: correlated and
// badly scaled Gaussians, a banana, a box-truncated Gaussian, a Gamma scale in log
// coordinates. Sample means and covariances must lie within the Monte Carlo error the
// chains' own ESS predicts, marginals must pass a Kolmogorov–Smirnov test against the
// exact CDF, and the diagnostics (acceptance, R̂, Raftery–Lewis) must say what they
// should. Also: `bayesid check sampler` for both, and a stuck sampler failing it.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <boost/math/distributions/gamma.hpp>
#include <boost/math/distributions/normal.hpp>
#include <bayesid/error.hpp>
#include <bayesid/mcmc.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/testing.hpp>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "support.hpp"

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
namespace mcmc = bayesid::mcmc;

namespace {

constexpr double inf = HUGE_VAL;

std::shared_ptr<bayesid::Sampler> make(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  return registry.create<bayesid::Sampler>(*registry.bind_text(spec, bayesid::Kind::sampler));
}

bayesid::Target gaussian(const VectorXd& mu, const MatrixXd& S) {
  const MatrixXd P = S.llt().solve(MatrixXd::Identity(S.rows(), S.cols()));
  bayesid::Target t;
  t.dim = mu.size();
  t.lower = VectorXd::Constant(t.dim, -inf);
  t.upper = VectorXd::Constant(t.dim, inf);
  t.log_density = [mu, P](const VectorXd& x) { return -0.5 * (x - mu).dot(P * (x - mu)); };
  return t;
}

MatrixXd correlated(const VectorXd& sd, double rho) {
  const Index d = sd.size();
  MatrixXd S(d, d);
  for (Index i = 0; i < d; ++i)
    for (Index j = 0; j < d; ++j) S(i, j) = sd(i) * sd(j) * std::pow(rho, std::abs(static_cast<double>(i - j)));
  return S;
}

/// sup |F_n − F| of a sample against a CDF.
double ks_distance(VectorXd x, const std::function<double(double)>& cdf) {
  std::sort(x.data(), x.data() + x.size());
  const double n = static_cast<double>(x.size());
  double d = 0.0;
  for (Index i = 0; i < x.size(); ++i) {
    const double f = cdf(x(i));
    d = std::max({d, std::abs(f - static_cast<double>(i) / n), std::abs(static_cast<double>(i + 1) / n - f)});
  }
  return d;
}

// Kolmogorov's asymptotic bound: P(√n D > c) ≈ 2 exp(−2c²), so c = sqrt(−ln(α/2)/2); for
// a Markov chain n is its effective sample size (the empirical CDF's variance grows
// by the same integrated autocorrelation as a mean's, to first order). α = 0.001.
const double ks_critical = std::sqrt(-std::log(0.001 / 2) / 2);

struct Moments {
  VectorXd mean;
  MatrixXd cov;
};
Moments moments(const MatrixXd& draws) {
  Moments m;
  m.mean = draws.colwise().mean().transpose();
  const MatrixXd c = draws.rowwise() - m.mean.transpose();
  m.cov = c.transpose() * c / (static_cast<double>(draws.rows()) - 1);
  return m;
}

/// Means within 4.5 and covariances within 5 Monte Carlo standard errors (Gaussian
/// formulas: se(x̄_j) = σ_j/√ESS_j, se(Ĉ_jk) = sqrt((Σ_jj Σ_kk + Σ_jk²)/ESS)).
void check_moments(const mcmc::ChainSet& set, const VectorXd& mu, const MatrixXd& S) {
  const Moments m = moments(set.pooled());
  const Index d = mu.size();
  VectorXd ess(d);
  for (Index j = 0; j < d; ++j) ess(j) = set.diagnostics["ess"][set.names[static_cast<std::size_t>(j)]].get<double>();
  INFO("ESS: " << ess.transpose());
  CHECK(ess.minCoeff() > 300);
  for (Index j = 0; j < d; ++j) {
    CAPTURE(j);
    const double se = std::sqrt(S(j, j) / ess(j));
    CHECK(std::abs(m.mean(j) - mu(j)) < 4.5 * se);
    for (Index k = 0; k <= j; ++k) {
      CAPTURE(k);
      const double e = std::min(ess(j), ess(k));
      const double se_c = std::sqrt((S(j, j) * S(k, k) + S(j, k) * S(j, k)) / e);
      CHECK(std::abs(m.cov(j, k) - S(j, k)) < 5 * se_c);
    }
  }
}

void check_ks(const mcmc::ChainSet& set, Index j, const std::function<double(double)>& cdf) {
  const double ess = set.diagnostics["ess"][set.names[static_cast<std::size_t>(j)]].get<double>();
  const double d = ks_distance(set.pooled().col(j), cdf);
  INFO("coordinate " << j << ": D = " << d << ", ESS = " << ess);
  CHECK(std::sqrt(ess) * d < ks_critical);
}

double normal_cdf(double x, double mu, double sd) { return boost::math::cdf(boost::math::normal_distribution<>(mu, sd), x); }

mcmc::SampleOptions fixed(long draws, long burn_in, int chains, std::uint64_t seed) {
  mcmc::SampleOptions o;
  o.draws = draws;
  o.burn_in = burn_in;
  o.chains = chains;
  o.seed = seed;
  return o;
}

const char* const both[] = {"rwmh", "am"};

}  // namespace

TEST_CASE("bayesid check sampler: rwmh and am conform, a stuck sampler does not") {
  for (const char* name : both) {
    CAPTURE(name);
    const auto v = bayesid::testing::check_sampler(*make(name));
    CHECK_MESSAGE(v.empty(), bayesid::testing::describe(v));
    const auto cli = bayesid::test::run_cli({"check", "sampler", name});
    INFO(cli.out << cli.err);
    CHECK(cli.code == 0);
  }
  // A sampler whose chain never moves: the moments cannot be right and the ESS says so.
  class Stuck final : public bayesid::Sampler {
   public:
    bayesid::SamplerState start(const bayesid::Target& t, const VectorXd& x0, std::uint64_t seed) const override {
      bayesid::SamplerState s;
      s.x = x0;
      s.log_density = t.log_density(x0);
      s.proposal = MatrixXd::Identity(t.dim, t.dim);
      s.rng.seed(seed);
      return s;
    }
    void advance(const bayesid::Target&, bayesid::SamplerState& s, Eigen::Ref<MatrixXd> draws, Eigen::Ref<VectorXd> lp,
                 bool) const override {
      for (Index i = 0; i < draws.rows(); ++i) {
        ++s.steps;
        draws.row(i) = s.x.transpose();
        lp(i) = s.log_density;
      }
    }
  };
  const auto v = bayesid::testing::check_sampler(Stuck());
  const auto has = [&](const std::string& p) {
    return std::any_of(v.begin(), v.end(), [&](const auto& x) { return x.property == p; });
  };
  CHECK(has("ess"));
  CHECK(has("acceptance"));
  CHECK(has("rhat"));
}

TEST_CASE("samplers: a correlated 4-D Gaussian (ρ = 0.9): moments within the ESS error, marginals pass KS, R̂ ≈ 1") {
  const VectorXd mu = (VectorXd(4) << 1.0, -1.0, 0.0, 3.0).finished();
  const MatrixXd S = correlated(VectorXd::Ones(4), 0.9);
  const bayesid::Target t = gaussian(mu, S);
  for (const char* name : both) {
    CAPTURE(name);
    const auto set = mcmc::sample(*make(name), t, mu + VectorXd::Ones(4), fixed(30000, 3000, 4, 17));
    check_moments(set, mu, S);
    for (Index j = 0; j < 4; ++j) check_ks(set, j, [&](double x) { return normal_cdf(x, mu(j), 1.0); });
    for (const auto& [coordinate, r] : set.diagnostics["rhat"].items()) {
      CAPTURE(coordinate);
      CHECK(r.get<double>() < 1.02);
    }
    CHECK(set.warnings().empty());
  }
  // The KS test can fail: the same draws against a CDF shifted by 0.1 σ.
  const auto set = mcmc::sample(*make("am"), t, mu, fixed(30000, 3000, 2, 18));
  const double ess = set.diagnostics["ess"]["x1"].get<double>();
  CHECK(std::sqrt(ess) * ks_distance(set.pooled().col(0), [&](double x) { return normal_cdf(x, mu(0) + 0.1, 1.0); }) >
        ks_critical);
}

TEST_CASE("samplers: a badly scaled Gaussian (σ from 1e-3 to 1e3, ρ = 0.8) from the finite-difference Hessian") {
  const VectorXd sd = (VectorXd(3) << 1e-3, 1.0, 1e3).finished();
  const VectorXd mu = (VectorXd(3) << 5e-3, 2.0, -1e3).finished();
  const MatrixXd S = correlated(sd, 0.8);
  bayesid::Target t = gaussian(mu, S);
  t.mode = mu;
  for (const char* name : both) {
    CAPTURE(name);
    const auto set = mcmc::sample(*make(name), t, mu + 0.5 * sd, fixed(30000, 3000, 2, 23));
    CHECK(set.diagnostics["proposal"] == "hessian");
    check_moments(set, mu, S);
    for (Index j = 0; j < 3; ++j) check_ks(set, j, [&](double x) { return normal_cdf(x, mu(j), sd(j)); });
  }
}

TEST_CASE("samplers: a banana (x2 = u2 + b(u1² − a²)): mean, variance and the x1 marginal") {
  // u ~ N(0, diag(a², 1)); x = (u1, u2 + b(u1² − a²)), a unit Jacobian, so
  // E x = 0, var x1 = a², var x2 = 1 + 2b²a⁴, cov(x1, x2) = 0, x1 ~ N(0, a²) exactly.
  const double a = 2.0, b = 0.3;
  bayesid::Target t;
  t.dim = 2;
  t.lower = VectorXd::Constant(2, -inf);
  t.upper = VectorXd::Constant(2, inf);
  t.log_density = [=](const VectorXd& x) {
    const double u2 = x(1) - b * (x(0) * x(0) - a * a);
    return -0.5 * x(0) * x(0) / (a * a) - 0.5 * u2 * u2;
  };
  t.mode = (VectorXd(2) << 0.0, -b * a * a).finished();  // u = 0; the Hessian is positive definite there
  const MatrixXd S = (MatrixXd(2, 2) << a * a, 0.0, 0.0, 1 + 2 * b * b * a * a * a * a).finished();
  for (const char* name : both) {
    CAPTURE(name);
    const auto set = mcmc::sample(*make(name), t, VectorXd::Zero(2), fixed(60000, 5000, 2, 31));
    const Moments m = moments(set.pooled());
    const double e1 = set.diagnostics["ess"]["x1"].get<double>(), e2 = set.diagnostics["ess"]["x2"].get<double>();
    INFO("ESS " << e1 << " " << e2 << ", mean " << m.mean.transpose() << ", cov " << m.cov);
    CHECK(std::min(e1, e2) > 300);
    CHECK(std::abs(m.mean(0)) < 4.5 * a / std::sqrt(e1));
    CHECK(std::abs(m.mean(1)) < 4.5 * std::sqrt(S(1, 1) / e2));
    // x2 is not Gaussian (a χ² part): its variance's error uses the fourth moment,
    // var(x2²) ≤ E x2⁴ ≈ 3·(1 + 8b²a⁴ ...) — bounded generously by 8 S22².
    CHECK(std::abs(m.cov(0, 0) - S(0, 0)) < 5 * std::sqrt(2 / e1) * S(0, 0));
    CHECK(std::abs(m.cov(1, 1) - S(1, 1)) < 5 * std::sqrt(8 / e2) * S(1, 1));
    check_ks(set, 0, [&](double x) { return normal_cdf(x, 0.0, a); });
  }
}

TEST_CASE("samplers: a box-truncated Gaussian: draws inside, moments and marginals of the truncated law") {
  // N(0, I) on [−0.5, 2] × [0, 3]: independent truncated normals.
  bayesid::Target t;
  t.dim = 2;
  t.lower = (VectorXd(2) << -0.5, 0.0).finished();
  t.upper = (VectorXd(2) << 2.0, 3.0).finished();
  t.log_density = [](const VectorXd& x) { return -0.5 * x.squaredNorm(); };
  const boost::math::normal_distribution<> n01;
  VectorXd mean(2), var(2);
  for (Index j = 0; j < 2; ++j) {
    const double lo = t.lower(j), hi = t.upper(j);
    const double Z = boost::math::cdf(n01, hi) - boost::math::cdf(n01, lo);
    const double pl = boost::math::pdf(n01, lo), ph = boost::math::pdf(n01, hi);
    mean(j) = (pl - ph) / Z;
    var(j) = 1 + (lo * pl - hi * ph) / Z - mean(j) * mean(j);
  }
  for (const char* name : both) {
    CAPTURE(name);
    const auto set = mcmc::sample(*make(name), t, VectorXd::Constant(2, 0.5), fixed(40000, 3000, 2, 41));
    const MatrixXd draws = set.pooled();
    for (Index j = 0; j < 2; ++j) {
      CHECK(draws.col(j).minCoeff() >= t.lower(j));
      CHECK(draws.col(j).maxCoeff() <= t.upper(j));
    }
    check_moments(set, mean, MatrixXd(var.asDiagonal()));
    for (Index j = 0; j < 2; ++j) {
      const double lo = t.lower(j), hi = t.upper(j);
      const double Z = boost::math::cdf(n01, hi) - boost::math::cdf(n01, lo);
      check_ks(set, j, [&](double x) { return (boost::math::cdf(n01, x) - boost::math::cdf(n01, lo)) / Z; });
    }
  }
}

TEST_CASE("samplers: a Gamma(3, 1) scale in log coordinates keeps its law (the Jacobian), natural coordinates too") {
  bayesid::Target t;
  t.dim = 1;
  t.lower = VectorXd::Zero(1);
  t.upper = VectorXd::Constant(1, inf);
  t.log_density = [](const VectorXd& x) { return 2 * std::log(x(0)) - x(0); };
  const boost::math::gamma_distribution<> g(3.0, 1.0);
  for (bool log : {true, false}) {
    t.log = {log};
    for (const char* name : both) {
      CAPTURE(name);
      CAPTURE(log);
      const auto set = mcmc::sample(*make(name), t, VectorXd::Constant(1, 1.0), fixed(40000, 3000, 2, 51));
      check_moments(set, VectorXd::Constant(1, 3.0), MatrixXd::Constant(1, 1, 3.0));
      check_ks(set, 0, [&](double x) { return boost::math::cdf(g, x); });
      // The recorded log density is the stated one in natural coordinates, not the transformed one.
      const MatrixXd d = set.pooled();
      const VectorXd lp = set.pooled_log_density();
      for (Index i = 0; i < d.rows(); i += 997) CHECK(lp(i) == doctest::Approx(t.log_density(d.row(i).transpose())));
    }
  }
}

TEST_CASE("am: the acceptance is tuned toward its target, rwmh keeps the scale it is given") {
  const MatrixXd S = correlated(VectorXd::Constant(3, 2.0), 0.5);
  const bayesid::Target t = gaussian(VectorXd::Zero(3), S);
  for (double target : {0.2, 0.4}) {
    CAPTURE(target);
    const auto set = mcmc::sample(*make(fmt::format("am(acceptance={})", target)), t, VectorXd::Zero(3),
                                  fixed(20000, 5000, 1, 61));
    CHECK(set.chains[0].acceptance == doctest::Approx(target).epsilon(0.15));
  }
  // rwmh with the target's own covariance: a smaller scale accepts more.
  bayesid::Target given = t;
  given.covariance = S;
  const auto small = mcmc::sample(*make("rwmh(scale=0.01)"), given, VectorXd::Zero(3), fixed(20000, 0, 1, 62));
  const auto large = mcmc::sample(*make("rwmh(scale=20)"), given, VectorXd::Zero(3), fixed(20000, 0, 1, 62));
  CHECK(small.diagnostics["proposal"] == "given");
  CHECK(small.chains[0].acceptance > 0.85);
  CHECK(large.chains[0].acceptance < 0.2);
  CHECK(std::exp(small.chains[0].state.log_scale) == doctest::Approx(0.01));
}

TEST_CASE("samplers: chain length and burn-in by Raftery–Lewis applied twice") {
  const MatrixXd S = correlated(VectorXd::Ones(2), 0.7);
  const bayesid::Target t = gaussian(VectorXd::Zero(2), S);
  for (const char* name : both) {
    CAPTURE(name);
    mcmc::SampleOptions o;
    o.chains = 2;
    o.seed = 71;
    const auto set = mcmc::sample(*make(name), t, VectorXd::Ones(2), o);
    const auto& rl = set.diagnostics["raftery_lewis"];
    INFO(set.diagnostics.dump());
    CHECK(rl["pilot"] == 3746);
    const long burn = set.diagnostics["burn_in"].get<long>();
    const long draws = set.chains[0].draws.rows();
    // The kept run covers what the second application asked for, after at least its burn-in.
    CHECK(burn >= rl["second"]["burn_in"].get<long>());
    CHECK(draws >= rl["second"]["draws"].get<long>());
    CHECK(rl["second"]["dependence"].get<double>() > 1);
    check_moments(set, VectorXd::Zero(2), S);
  }
  // A given burn-in overrides M; a given draws is a lower bound.
  mcmc::SampleOptions o;
  o.burn_in = 100;
  o.draws = 50000;
  o.seed = 72;
  const auto set = mcmc::sample(*make("am"), t, VectorXd::Ones(2), o);
  CHECK(set.diagnostics["burn_in"] == 100);
  CHECK(set.chains[0].draws.rows() >= 50000);
}

TEST_CASE("samplers: extend resumes a chain exactly, diagnostics follow") {
  const bayesid::Target t = gaussian(VectorXd::Zero(2), correlated(VectorXd::Ones(2), 0.5));
  for (const char* name : both) {
    CAPTURE(name);
    const auto sampler = make(name);
    auto whole = mcmc::sample(*sampler, t, VectorXd::Ones(2), fixed(6000, 500, 2, 81));
    auto part = mcmc::sample(*sampler, t, VectorXd::Ones(2), fixed(2000, 500, 2, 81));
    mcmc::extend(*sampler, t, part, 4000);
    CHECK(part.pooled() == whole.pooled());
    CHECK(part.diagnostics["ess"] == whole.diagnostics["ess"]);
    CHECK(part.chains[1].acceptance == doctest::Approx(whole.chains[1].acceptance));
  }
}

TEST_CASE("samplers: bad starts and targets are NumericalErrors, a poorly mixing chain is warned about") {
  const bayesid::Target t = gaussian(VectorXd::Zero(2), MatrixXd::Identity(2, 2));
  bayesid::Target boxed = t;
  boxed.lower = VectorXd::Zero(2);
  boxed.upper = VectorXd::Ones(2);
  CHECK_THROWS_AS((void)mcmc::sample(*make("rwmh"), boxed, VectorXd::Constant(2, 2.0), fixed(10, 0, 1, 1)),
                  bayesid::NumericalError);
  bayesid::Target zero = t;
  zero.log_density = [](const VectorXd&) { return -inf; };
  CHECK_THROWS_AS((void)mcmc::sample(*make("am"), zero, VectorXd::Zero(2), fixed(10, 0, 1, 1)), bayesid::NumericalError);
  bayesid::Target neg = t;
  neg.log = {true, false};
  CHECK_THROWS_AS((void)mcmc::sample(*make("am"), neg, VectorXd::Ones(2), fixed(10, 0, 1, 1)), bayesid::NumericalError);
  // A tiny proposal: the chain barely moves; the diagnostics carry a warning, no NaN.
  bayesid::Target given = t;
  given.covariance = 1e-10 * MatrixXd::Identity(2, 2);
  const auto set = mcmc::sample(*make("rwmh"), given, VectorXd::Zero(2), fixed(2000, 0, 2, 3));
  const auto w = set.warnings();
  CHECK(std::any_of(w.begin(), w.end(), [](const std::string& s) { return s.find("effective sample size") != std::string::npos; }));
  CHECK(set.diagnostics.dump().find("NaN") == std::string::npos);
}

TEST_CASE("am: adapts away from a poor initial proposal (Π₀ a thousand times too small), rwmh does not") {
  const VectorXd sd = (VectorXd(3) << 10.0, 1.0, 0.1).finished();
  const MatrixXd S = correlated(sd, 0.8);
  bayesid::Target t = gaussian(VectorXd::Zero(3), S);
  t.covariance = 1e-3 * MatrixXd(sd.cwiseProduct(sd).asDiagonal());
  const auto am = mcmc::sample(*make("am"), t, VectorXd::Zero(3), fixed(40000, 10000, 2, 91));
  check_moments(am, VectorXd::Zero(3), S);
  CHECK(am.chains[0].acceptance == doctest::Approx(0.3).epsilon(0.15));
  // The same fixed proposal without adaptation mixes far worse.
  const auto rw = mcmc::sample(*make("rwmh"), t, VectorXd::Zero(3), fixed(40000, 10000, 2, 91));
  CHECK(rw.diagnostics["ess"]["x1"].get<double>() < 0.2 * am.diagnostics["ess"]["x1"].get<double>());
}
