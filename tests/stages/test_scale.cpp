// Scale invariance (issue 6, docs/algorithms.md "Scale invariance"): multiplying u by a
// and y by b, a and b from 1e-150 to 1e150, changes the estimates only by the matching
// factors (g by b/a, λ and c by (b/a)², σ² by b², −2 log p(Y) by 2 N log b) and the fit
// indices not at all — for ls, ml + eb (σ² = ls or hyper), fixed, FIR with several inputs
// and ARX; and with no spurious "exact fit" warning or failure.
#include <doctest/doctest.h>

#include <bayesid/error.hpp>

#include "common.hpp"

using namespace stages_test;

namespace {

bayesid::Dataset scaled(bayesid::Dataset d, const VectorXd& a, double b) {
  for (Index i = 0; i < d.inputs(); ++i) d.u.col(i) *= a(i);
  d.y *= b;
  return d;
}

double rel(double x, double y) { return std::abs(x - y) / std::max(std::abs(y), 1e-300); }

std::string warnings(const nlohmann::json& r) { return r["diagnostics"]["warnings"].dump(); }

// r (on data scaled by a, b) against r0 (unscaled): every field converted by its factor.
void check_converted(const nlohmann::json& r, const nlohmann::json& r0, const VectorXd& theta_factor,
                     const std::map<std::string, double>& hyper_factor, double b, double n_rows) {
  const VectorXd t = vec(r["theta"]), t0 = vec(r0["theta"]);
  REQUIRE(t.size() == t0.size());
  // The normalised problems differ only by rounding, but an optimiser stops within its
  // tolerance: θ agrees to 1e-6 of its norm (exactly, up to rounding, without tuning).
  CHECK((t.cwiseQuotient(theta_factor) - t0).norm() < 1e-6 * t0.norm());
  if (r0.contains("theta_std")) {
    const VectorXd s = vec(r["theta_std"]), s0 = vec(r0["theta_std"]);
    CHECK((s.cwiseQuotient(theta_factor) - s0).norm() < 1e-6 * s0.norm());
  }
  CHECK(rel(r["sigma2"].get<double>() / (b * b), r0["sigma2"].get<double>()) < 1e-7);
  if (r0.contains("hyperparameters"))
    for (const auto& [name, v0] : r0["hyperparameters"].items()) {
      CAPTURE(name);
      const double f = hyper_factor.count(name) ? hyper_factor.at(name) : 1.0;
      CHECK(rel(r["hyperparameters"][name].get<double>() / f, v0.get<double>()) < 1e-5);
    }
  if (r0.contains("evidence"))
    CHECK(std::abs(r["evidence"].get<double>() - 2 * n_rows * std::log(b) - r0["evidence"].get<double>()) <
          1e-6 * std::max(1.0, std::abs(r0["evidence"].get<double>())));
  if (r0.contains("fit")) CHECK(std::abs(r["fit"].get<double>() - r0["fit"].get<double>()) < 1e-6);
  if (r0.contains("validation"))
    for (const char* k : {"cod", "prediction_fit", "simulation_fit"})
      CHECK(std::abs(r["validation"][k].get<double>() - r0["validation"][k].get<double>()) < 1e-6);
  CHECK(warnings(r) == warnings(r0));
}

}  // namespace

TEST_CASE("FIR: ls, ml + eb, ml(sigma2=hyper) + eb and fixed + eb are invariant under u·a, y·b") {
  const VectorXd g = damped(20);
  const bayesid::Dataset data = fir_record(g, 400, 0.2, 11);
  const double factors[] = {1e-150, 1e-100, 3.7e-7, 1.0, 1e50, 1e150};
  for (const std::string spec : {"fir(n=20) | ls", "fir(n=20, kernel=tc) | ml | eb", "fir(n=20, kernel=dc) | ml | eb",
                                 "fir(n=20, kernel=tc) | ml(sigma2=hyper) | eb"}) {
    CAPTURE(spec);
    bayesid::RunOptions options;
    options.validate_from = 300;
    options.truth = g;
    const nlohmann::json r0 = run(spec, data, options);
    for (const double a : factors)
      for (const double b : factors) {
        // g scales by b/a and λ by (b/a)²: keep both inside the range of a double.
        if (std::abs(std::log10(b / a)) > 150) continue;
        CAPTURE(a);
        CAPTURE(b);
        bayesid::RunOptions o = options;
        o.truth = g * (b / a);
        const nlohmann::json r = run(spec, scaled(data, VectorXd::Constant(1, a), b), o);
        const double f = b / a;
        // The scale hyperparameter: λ of TC, c of DC (whose λ is a decay rate, unit-free).
        const char* scale_name = spec.find("dc") != std::string::npos ? "c" : "lambda";
        check_converted(r, r0, VectorXd::Constant(20, f), {{scale_name, f * f}}, b, 300);
      }
  }
}

TEST_CASE("fixed takes its hyperparameters in the user's units: the same estimate at every scale") {
  const bayesid::Dataset data = fir_record(damped(15), 300, 0.1, 12);
  const nlohmann::json r0 = run("fir(n=15) | fixed(lambda=2, beta=0.8, sigma2=0.01) | eb", data);
  for (const double s : {1e-120, 1e-3, 1e90}) {
    CAPTURE(s);
    // u·s and y·s: g is unchanged, so are λ, and σ² scales by s².
    const nlohmann::json r =
        run(fmt::format("fir(n=15) | fixed(lambda=2, beta=0.8, sigma2={}) | eb", 0.01 * s * s),
            scaled(data, VectorXd::Constant(1, s), s));
    check_converted(r, r0, VectorXd::Ones(15), {}, s, 300);
  }
}

TEST_CASE("two inputs at very different scales: each block converts by its own factor") {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  bayesid::Dataset d;
  d.source = "two-inputs";
  d.input_names = {"u1", "u2"};
  d.output_names = {"y"};
  const Index N = 500;
  d.u.resize(N, 2);
  d.y.resize(N, 1);
  for (Index t = 0; t < N; ++t) d.u(t, 0) = normal(rng), d.u(t, 1) = normal(rng);
  const VectorXd g1 = damped(10, 0.7), g2 = damped(10, 0.5, -2.0);
  for (Index t = 0; t < N; ++t) {
    double y = 0.1 * normal(rng);
    for (Index k = 1; k <= 10 && k <= t; ++k) y += g1(k - 1) * d.u(t - k, 0) + g2(k - 1) * d.u(t - k, 1);
    d.y(t, 0) = y;
  }
  const std::string spec = "fir(n=10, kernel=tc) | ml | eb";
  const nlohmann::json r0 = run(spec, d);
  VectorXd a(2);
  a << 1e-120, 1e80;
  const double b = 1e-30;
  const nlohmann::json r = run(spec, scaled(d, a, b));
  VectorXd f(20);
  f.head(10).setConstant(b / a(0));
  f.tail(10).setConstant(b / a(1));
  check_converted(r, r0, f, {{"u1.lambda", f(0) * f(0)}, {"u2.lambda", f(10) * f(10)}}, b, N);
}

TEST_CASE("ARX: w^y unchanged, w^u by b/a, and with a shared kernel a common scale") {
  // y(t) = 1.2 y(t−1) − 0.5 y(t−2) + u(t−1) + 0.5 u(t−2) + e(t): real output dynamics.
  bayesid::Dataset data = fir_record(damped(8), 400, 0.3, 21);
  {
    std::mt19937_64 rng(22);
    std::normal_distribution<double> normal;
    for (Index t = 0; t < data.samples(); ++t)
      data.y(t, 0) = 0.3 * normal(rng) + (t >= 1 ? 1.2 * data.y(t - 1, 0) + data.u(t - 1, 0) : 0.0) +
                     (t >= 2 ? -0.5 * data.y(t - 2, 0) + 0.5 * data.u(t - 2, 0) : 0.0);
  }
  {
    const std::string spec = "arx(na=3, nb=8) | ml | eb";
    const nlohmann::json r0 = run(spec, data);
    const double a = 1e-90, b = 1e40;
    const nlohmann::json r = run(spec, scaled(data, VectorXd::Constant(1, a), b));
    VectorXd f(11);
    f.head(3).setOnes();
    f.tail(8).setConstant(b / a);
    check_converted(r, r0, f, {{"u.lambda", (b / a) * (b / a)}}, b, 400);
  }
  {
    const std::string spec = "arx(na=3, nb=8, prior=shared) | ml | eb";
    const nlohmann::json r0 = run(spec, data);
    const double s = 1e-140;
    const nlohmann::json r = run(spec, scaled(data, VectorXd::Constant(1, s), s));
    check_converted(r, r0, VectorXd::Ones(11), {}, s, 400);
  }
}

TEST_CASE("data at 1e-300 are not 'fitted exactly', and a result beyond a double is a clear NumericalError") {
  const bayesid::Dataset data = fir_record(damped(10), 300, 0.1, 31);
  const nlohmann::json r0 = run("fir(n=10) | ml(sigma2=hyper) | eb", data);
  // u at 1e-300, y at 1e-150: g ~ 1e150 and λ ~ 1e300, σ² ~ 1e-302, all representable.
  const nlohmann::json r = run("fir(n=10) | ml(sigma2=hyper) | eb", scaled(data, VectorXd::Constant(1, 1e-300), 1e-150));
  CHECK(warnings(r).find("exactly") == std::string::npos);
  CHECK((vec(r["g"]) * 1e-150 - vec(r0["g"])).norm() < 1e-6 * vec(r0["g"]).norm());
  // y at 1e-300: σ² ~ 1e-602 has no double; said, not printed as 0.
  CHECK_THROWS_WITH_AS(run("fir(n=10) | ls", scaled(data, VectorXd::Constant(1, 1e-300), 1e-300)),
                       doctest::Contains("sigma2 would be about 1e-60"), bayesid::NumericalError);
  // u·1e-160, y·1e160: g ~ 1e320 cannot be represented either.
  CHECK_THROWS_WITH_AS(run("fir(n=10) | ls", scaled(data, VectorXd::Constant(1, 1e-160), 1e160)),
                       doctest::Contains("beyond the range of a double"), bayesid::NumericalError);
}

TEST_CASE("a coefficient an estimator drove to about 0 converts to the user's units without an error") {
  // λ = 1e-300 with β = 0.01: θ_k ~ λ β^k reaches subnormal numbers in the normalised units
  // (EM's λ → 0 in a stream did this); in u·16 units it is about 0 still, not "beyond the
  // range of a double" (which stays the error for a normal value pushed out of range).
  const bayesid::Dataset data = fir_record(damped(10), 300, 0.1, 33);
  const nlohmann::json r =
      run("fir(n=10, kernel=tc) | fixed(lambda=1e-300, beta=0.01, sigma2=1) | eb", scaled(data, VectorXd::Constant(1, 16.0), 1.0));
  const VectorXd g = vec(r["g"]);
  CHECK(g.allFinite());
  CHECK(g.cwiseAbs().maxCoeff() < 1e-290);
  CHECK(std::abs(g(9)) < 1e-307);  // subnormal or 0
}
