// The `fbs` stage (thesis Algorithm 1, eq. 3.13–3.18) through Pipeline::build and the
// real plugins: the posterior mean of θ and η against a naive quadrature reference
// (N×N evidence and dense posterior on a grid of η) on a tiny case; for large N the η
// posterior sits at the ML estimate and the FBS g at EB's; the set (3.18); poor mixing
// as a warning; spec errors.
#include <Eigen/Dense>
#include <bayesid/error.hpp>
#include <bayesid/plugin.hpp>
#include <cmath>

#include "../stages/common.hpp"
#include "support.hpp"

using namespace stages_test;

namespace {

bayesid::RunOptions seeded(std::uint64_t seed) {
  bayesid::RunOptions o;
  o.seed = seed;
  return o;
}

double min_ess(const nlohmann::json& result) {
  double m = 1e300;
  for (const auto& [name, v] : result["diagnostics"]["fbs"]["ess"].items()) m = std::min(m, v.get<double>());
  return m;
}

}  // namespace

TEST_CASE("fbs: posterior means of θ and η match a naive quadrature of p(η|Y) (tiny TC case)") {
  const Index n = 6;
  const bayesid::Dataset data = fir_record(damped(n, 0.8), 200, 0.5, 11);
  const nlohmann::json r =
      run("fir(n=6, kernel=tc) | ml | fbs(draws=20000, burn_in=2000, chains=2, prior=uniform)", data, seeded(3));
  const double sigma2 = r["sigma2"].get<double>();

  // Reference: p(η|Y) ∝ p(Y|η) (uniform prior) on a grid in (log λ, β) over fbs's box, with the Jacobian λ,
  // from the N×N evidence (2.46); posterior of θ at each η by the dense closed form (2.59).
  auto m = model("fir(n=6, kernel=tc)");
  const bayesid::Regression reg = m->regression(data, 0);
  const bayesid::Prior prior = m->prior(data);
  const double lam_hat = r["hyperparameters"]["lambda"].get<double>();
  const int G = 120;
  std::vector<double> logw;
  std::vector<VectorXd> means;
  std::vector<double> lams, betas;
  for (int a = 0; a < G; ++a)
    for (int b = 0; b < G; ++b) {
      // fbs samples the unbounded scale λ on [0, scale_max·λ̂] = [0, 100 λ̂] (its default)
      const double lam = lam_hat * std::exp(-7.0 + (7.0 + std::log(100.0)) * (a + 0.5) / G);
      const double beta = (b + 0.5) / G;
      const VectorXd eta = (VectorXd(2) << lam, beta).finished();
      MatrixXd K;
      prior.matrix(eta, K);
      const double e = bayesid::naive_evidence(reg, K, sigma2);
      logw.push_back(-0.5 * e + std::log(lam));
      const MatrixXd A = reg.phi.transpose() * reg.phi + sigma2 * K.inverse();
      means.push_back(A.inverse() * (reg.phi.transpose() * reg.y));
      lams.push_back(lam);
      betas.push_back(beta);
    }
  const double top = *std::max_element(logw.begin(), logw.end());
  double total = 0, beta_mean = 0, beta2 = 0;
  VectorXd theta_mean = VectorXd::Zero(n), theta2 = VectorXd::Zero(n);
  for (std::size_t i = 0; i < logw.size(); ++i) {
    const double w = std::exp(logw[i] - top);
    total += w;
    beta_mean += w * betas[i];
    beta2 += w * betas[i] * betas[i];
    theta_mean += w * means[i];
    theta2 += w * means[i].cwiseProduct(means[i]);
  }
  beta_mean /= total;
  theta_mean /= total;
  const double beta_sd = std::sqrt(beta2 / total - beta_mean * beta_mean);
  const double ess = min_ess(r);
  CAPTURE(ess);
  REQUIRE(ess > 500);
  // Monte Carlo error of a posterior mean: sd / √ESS; 5 of them (and the grid's own error).
  const auto& post = r["eta_posterior"];
  // β is bounded: its posterior mean within 5 Monte Carlo errors (sd/√ESS).
  CHECK(std::abs(post["beta"]["mean"].get<double>() - beta_mean) <= 5 * beta_sd / std::sqrt(ess) + 0.01 * beta_sd);
  // λ has a heavy right tail (p(Y|λ) ~ λ^(−n/2)): compare medians through the reference CDF,
  // whose value at the sampled median is 1/2 within 5·(1/2)/√ESS and the grid's cell weight.
  const auto cdf = [&](const std::vector<double>& values, double x) {
    double below = 0;
    for (std::size_t i = 0; i < logw.size(); ++i)
      if (values[i] <= x) below += std::exp(logw[i] - top);
    return below / total;
  };
  for (const std::string name : {"lambda", "beta"}) {
    CAPTURE(name);
    const std::vector<double>& values = name == "lambda" ? lams : betas;
    CHECK(std::abs(cdf(values, post[name]["q50"].get<double>()) - 0.5) <= 2.5 / std::sqrt(ess) + 0.02);
    CHECK(std::abs(cdf(values, post[name]["q05"].get<double>()) - 0.05) <= 1.5 / std::sqrt(ess) + 0.02);
    CHECK(std::abs(cdf(values, post[name]["q95"].get<double>()) - 0.95) <= 1.5 / std::sqrt(ess) + 0.02);
  }
  // θ̂_FB (3.16) against ∫ μ(η) p(η|Y) dη; its sd (theta_std) bounds the draws' error.
  const VectorXd theta = vec(r["theta"]);
  const VectorXd sd = vec(r["theta_std"]);
  for (Index j = 0; j < n; ++j) {
    CAPTURE(j);
    CHECK(std::abs(theta(j) - theta_mean(j)) <= 5 * sd(j) / std::sqrt(ess));
  }
  CHECK(r["diagnostics"]["fbs"]["factorisations"].get<long>() < 40000);  // one per distinct η only
  CHECK(r["diagnostics"]["fbs"]["rhat"]["beta"].get<double>() < 1.05);
}

TEST_CASE("fbs: for large N the η posterior sits at the ML estimate and the FBS g at EB's") {
  const bayesid::Dataset data = fir_record(damped(30, 0.8), 3000, 0.3, 5);
  const nlohmann::json eb = run("fir(n=30, kernel=tc) | ml | eb", data, seeded(1));
  const nlohmann::json fb = run("fir(n=30, kernel=tc) | ml | fbs(draws=4000, burn_in=1000)", data, seeded(1));
  for (const char* name : {"lambda", "beta"}) {
    CAPTURE(name);
    const double hat = eb["hyperparameters"][name].get<double>();
    const auto& p = fb["eta_posterior"][name];
    CHECK(p["q05"].get<double>() <= hat);
    CHECK(hat <= p["q95"].get<double>());
  }
  const VectorXd g_eb = vec(eb["g"]), g_fb = vec(fb["g"]);
  CHECK((g_eb - g_fb).norm() <= 0.02 * g_eb.norm());
  CHECK(vec(fb["map"]["g"]).size() == 30);
  CHECK((vec(fb["map"]["g"]) - g_eb).norm() <= 0.2 * g_eb.norm());
  CHECK(fb["diagnostics"]["fbs"]["acceptance"]["mean"].get<double>() > 0.1);
}

TEST_CASE("fbs: the set (3.18) keeps the α-fraction of highest mixture density, and the chain is reproducible") {
  const bayesid::Dataset data = fir_record(damped(20, 0.7), 400, 0.5, 8);
  const std::string spec = "fir(n=20, kernel=dc) | ml | fbs(draws=1500, burn_in=300) | confidence(particles=400, alpha=0.9)";
  const nlohmann::json r = run(spec, data, seeded(4));
  const auto& d = r["diagnostics"]["confidence"];
  CHECK(d["kept"].get<long>() == 400);
  CHECK(d["drawn"].get<long>() == 445);  // ⌈400 / 0.9⌉
  CHECK(r["confidence"]["method"] == "fbs");
  CHECK(r["confidence"]["size"].get<double>() > 0);
  const VectorXd lo = vec(r["confidence"]["lower"]), hi = vec(r["confidence"]["upper"]), g = vec(r["g"]);
  CHECK((lo.array() <= hi.array()).all());
  // the FBS mean lies inside its own band
  CHECK((lo.array() <= g.array()).all());
  CHECK((g.array() <= hi.array()).all());
  const nlohmann::json again = run(spec, data, seeded(4));
  CHECK(again["g"] == r["g"]);
  CHECK(again["confidence"] == r["confidence"]);
  CHECK(run(spec, data, seeded(5))["g"] != r["g"]);
}

TEST_CASE("fbs: a chain that mixes poorly is a warning with the figures, never a NaN") {
  const bayesid::Dataset data = fir_record(damped(10, 0.7), 200, 0.5, 2);
  const nlohmann::json r = run("fir(n=10, kernel=tc) | ml | fbs(draws=30, burn_in=0)", data, seeded(1));
  bool warned = false;
  for (const auto& w : r["diagnostics"]["warnings"]) warned = warned || contains(w.get<std::string>(), "mixes poorly");
  CHECK(warned);
  CHECK(vec(r["g"]).allFinite());
}

TEST_CASE("fbs: log_uniform prior and log=false run, and the prior is recorded") {
  const bayesid::Dataset data = fir_record(damped(10, 0.7), 300, 0.5, 2);
  for (const char* spec : {"fir(n=10, kernel=tc) | ml | fbs(prior=log_uniform, draws=800, burn_in=200)",
                           "fir(n=10, kernel=tc) | ml | fbs(log=false, draws=800, burn_in=200)"}) {
    CAPTURE(spec);
    const nlohmann::json r = run(spec, data, seeded(1));
    CHECK(vec(r["theta"]).allFinite());
    CHECK(r["diagnostics"]["fbs"].contains("prior"));
  }
}

TEST_CASE("fbs: spec errors before any data") {
  CHECK_THROWS_AS((void)build("fir(n=10) | fbs"), bayesid::SpecError);                      // no hyperparameters
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | fbs(prior=flat)"), bayesid::SpecError);      // unknown prior
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | fbs(sampler=ceres)"), bayesid::SpecError);   // not a sampler
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | fbs(draws=1)"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | fbs | eb"), bayesid::SpecError);             // a second estimate
  CHECK_NOTHROW((void)build("fir(n=10) | ml | fbs(sampler=rwmh) | confidence"));
}
