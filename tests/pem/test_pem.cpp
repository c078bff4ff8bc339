// The output-error model `oe` and the `pem` stage: the analytic Jacobian against finite
// differences, the stability test against roots, recovery of a known second-order OE
// system (exact without noise, within the asymptotic std with noise), order selection,
// the confidence sets pem leaves (asymp: inside the χ² ellipsoid and stable; lik: above
// its likelihood threshold), bad input, and the CLI end to end.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/testing.hpp>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "oe/rational.hpp"
#include "pem.hpp"
#include "pipeline_support.hpp"
#include "support.hpp"

namespace {

using bayesid::Dataset;
using bayesid::OutputErrorOrder;
using bayesid::test::spec_error;
using bayesid::test::json_vector;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// The system of the tests: B = q⁻¹ + 0.5q⁻², F = 1 − 1.5q⁻¹ + 0.7q⁻² (poles 0.75 ± 0.37i).
const VectorXd b0 = (VectorXd(2) << 1.0, 0.5).finished();
const VectorXd f0 = (VectorXd(2) << -1.5, 0.7).finished();

Dataset record(Index n, double noise, std::uint64_t seed, double u_scale = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "<test>";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(n, 1);
  for (Index t = 0; t < n; ++t) d.u(t, 0) = u_scale * normal(rng);
  VectorXd y(n);
  bayesid::oe::filter(b0, f0, 1, d.u.col(0), y);
  for (Index t = 0; t < n; ++t) y(t) += noise * normal(rng);
  d.y = y;
  return d;
}

MatrixXd truth(Index length) { return bayesid::oe::impulse(b0, f0, 1, length); }

nlohmann::json fit(const std::string& spec, const Dataset& d, const MatrixXd& g = {}) {
  const auto p = bayesid::Pipeline::build(spec, bayesid::Registry::instance(), bayesid::Pipeline::shape());
  bayesid::RunOptions options;
  options.seed = 5;
  options.truth = g;
  return p.run(d, options).to_json();
}

}  // namespace

TEST_CASE("oe filtering and stability: the Schur–Cohn test agrees with the roots, reflection stabilises") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  int stable = 0, unstable = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Index n = 1 + trial % 6;
    VectorXd f(n);
    for (Index i = 0; i < n; ++i) f(i) = 1.5 * unit(rng);
    const double radius = bayesid::oe::spectral_radius(f);
    if (std::abs(radius - 1.0) < 1e-9) continue;
    CHECK(bayesid::oe::stable(f) == (radius < 1.0));
    (radius < 1.0 ? stable : unstable)++;
    const VectorXd g = bayesid::oe::stabilized(f);
    CHECK(bayesid::oe::stable(g));
    if (radius < 0.9999) CHECK((g - f).norm() == 0.0);  // a stable F is left alone
  }
  CHECK(stable > 50);
  CHECK(unstable > 50);
  // The roots of a product of known factors: (1 − 0.5q⁻¹)(1 − 2q⁻¹) → reflected 2 → 0.5.
  const VectorXd f = (VectorXd(2) << -2.5, 1.0).finished();
  CHECK_FALSE(bayesid::oe::stable(f));
  const VectorXd g = bayesid::oe::stabilized(f);
  CHECK(g(0) == doctest::Approx(-1.0));
  CHECK(g(1) == doctest::Approx(0.25));
  // The impulse response of B/F against the long-division recursion by hand.
  const VectorXd h = bayesid::oe::impulse(b0, f0, 1, 4);
  CHECK(h(0) == doctest::Approx(1.0));
  CHECK(h(1) == doctest::Approx(0.5 + 1.5));
  CHECK(h(2) == doctest::Approx(1.5 * 2.0 - 0.7 * 1.0));
  CHECK(h(3) == doctest::Approx(1.5 * h(2) - 0.7 * h(1)));
}

TEST_CASE("pem: the analytic Jacobian ψ by filtering agrees with finite differences") {
  const Dataset d = record(120, 0.1, 2);
  for (const OutputErrorOrder o : {OutputErrorOrder{2, 2, 1}, OutputErrorOrder{3, 2, 2}, OutputErrorOrder{1, 3, 1}}) {
    const bayesid::pem::Predictor p(d.u.col(0), d.y.col(0), o);
    VectorXd theta(o.nb + o.nf);
    for (Index j = 0; j < o.nb; ++j) theta(j) = 0.8 - 0.3 * static_cast<double>(j);
    const VectorXd fs = (VectorXd(3) << -1.2, 0.5, -0.05).finished();
    theta.tail(o.nf) = fs.head(o.nf);
    REQUIRE(bayesid::oe::stable(theta.tail(o.nf)));
    VectorXd r;
    MatrixXd J;
    REQUIRE(p.residuals(theta, r, &J));
    REQUIRE(J.rows() == 120);
    REQUIRE(J.cols() == o.nb + o.nf);
    for (Index t = 0; t < 120; t += 7) {
      const auto rt = [&](const VectorXd& x) {
        VectorXd rr;
        REQUIRE(p.residuals(x, rr, nullptr));
        return rr(t);
      };
      const VectorXd fd = bayesid::testing::finite_difference(rt, theta);
      for (Index j = 0; j < J.cols(); ++j) CHECK(bayesid::testing::close(J(t, j), fd(j), 1e-8));
    }
  }
}

TEST_CASE("pem recovers a second-order OE system: exactly without noise, within the asymptotic std with noise") {
  SUBCASE("noise-free") {
    const auto r = fit("oe(nb=2, nf=2) | pem", record(400, 0.0, 3));
    const VectorXd theta = json_vector(r["theta"]);
    CHECK((theta.head(2) - b0).norm() < 1e-7);
    CHECK((theta.tail(2) - f0).norm() < 1e-7);
    CHECK(r["criterion"].get<double>() < 1e-14);
  }
  SUBCASE("noisy, with input and output far from unit scale (scale normalisation)") {
    int inside = 0, total = 0;
    for (std::uint64_t seed = 1; seed <= 8; ++seed) {
      Dataset d = record(500, 0.5, seed, 1.0);
      d.u *= 1e-3;  // b in the user's units is 1e3·b0
      const auto r = fit("oe(nb=2, nf=2) | pem", d, truth(50) * 1e3);
      const VectorXd theta = json_vector(r["theta"]), sd = json_vector(r["theta_std"]);
      VectorXd truth_theta(4);
      truth_theta << 1e3 * b0, f0;
      for (Index i = 0; i < 4; ++i) {
        ++total;
        if (std::abs(theta(i) - truth_theta(i)) <= 2.0 * sd(i)) ++inside;
        CHECK(std::abs(theta(i) - truth_theta(i)) <= 4.0 * sd(i));
      }
      CHECK(r["sigma2"].get<double>() == doctest::Approx(0.25).epsilon(0.2));
      CHECK(r["fit"].get<double>() > 90.0);
      CHECK(r["g"].size() == 100);
    }
    // ≈ 95% of the coordinates within two standard deviations: the std is neither far
    // too small nor far too large (32 coordinates; P(inside ≤ 24) < 1e-3 at 95%).
    CHECK(inside >= 25);
    CHECK(inside < total + 1);
  }
}

TEST_CASE("pem(select=bic) picks the true order on a clear case, aic and oracle report their curves") {
  const Dataset d = record(1000, 0.3, 21);
  const auto bic = fit("oe(orders=[1, 6]) | pem(select=bic)", d);
  CHECK(bic["order"]["nb"] == 2);
  CHECK(bic["diagnostics"]["pem"]["orders"].size() == 6);
  const auto& curve = bic["diagnostics"]["pem"]["orders"];
  // V_N does not grow with the order (each order starts from the previous one padded).
  for (std::size_t k = 1; k < curve.size(); ++k)
    CHECK(curve[k]["V"].get<double>() <= curve[k - 1]["V"].get<double>() * (1 + 1e-9));
  // θ in the family's layout: order 2 padded with zeros to order 6, b and f trimmed.
  const VectorXd theta = json_vector(bic["theta"]);
  REQUIRE(theta.size() == 12);
  CHECK(theta.segment(2, 4).norm() == 0.0);
  CHECK(theta.tail(4).norm() == 0.0);
  CHECK(bic["b"].size() == 2);
  CHECK(bic["f"].size() == 2);

  // The oracle keeps the order with the best impulse-response fit to the truth.
  const auto oracle = fit("oe(orders=[1, 6]) | pem(select=oracle)", d, truth(100));
  double best = -HUGE_VAL;
  std::int64_t arg = 0;
  for (const auto& c : oracle["diagnostics"]["pem"]["orders"])
    if (c["fit"].get<double>() > best) {
      best = c["fit"].get<double>();
      arg = c["nb"].get<std::int64_t>();
    }
  CHECK(oracle["order"]["nb"].get<std::int64_t>() == arg);
  CHECK(oracle["fit"].get<double>() == doctest::Approx(best).epsilon(1e-9));

  const auto aic = fit("oe(orders=[1, 6]) | pem(select=aic)", d);
  CHECK(aic["order"]["nb"].get<int>() >= 2);
}

TEST_CASE("pem's confidence sets: asymp inside the χ² ellipsoid and stable, lik above its likelihood threshold") {
  const Dataset d = record(300, 0.5, 8);
  auto& registry = bayesid::Registry::instance();
  // Through the plugin, as `confidence` will call it.
  bayesid::Workspace ws(d, 0, 1);
  ws.set_model(registry.create<bayesid::Model>(*registry.bind_text("oe(nb=2, nf=2)", bayesid::Kind::model)));
  const auto stage = registry.create<bayesid::Stage>(*registry.bind_text("pem", bayesid::Kind::stage));
  stage->run(ws);
  REQUIRE(ws.uncertainty);
  CHECK(ws.uncertainty->methods() == std::vector<std::string>{"asymp", "lik"});
  std::mt19937_64 rng(4);
  nlohmann::json diag;
  const MatrixXd g = ws.uncertainty->particles("asymp", 0.9, 400, 60, rng, diag);
  REQUIRE(g.rows() == 60);
  REQUIRE(g.cols() == 400);
  CHECK(g.allFinite());
  const double outside = diag["outside_ellipsoid"].get<double>() / diag["drawn"].get<double>();
  CHECK(outside == doctest::Approx(0.1).epsilon(0.5));  // 10% of N(θ̂, Σ̂) lies outside the 90% ellipsoid
  CHECK(diag["kept"] == 400);
  CHECK_THROWS_AS((void)ws.uncertainty->particles("eb", 0.9, 10, 60, rng, diag), bayesid::NumericalError);

  // Directly, with θ: every asymp particle inside the ellipsoid and stable.
  const VectorXd theta = *ws.theta;
  const MatrixXd cov = *ws.covariance;
  const auto predictor = std::make_shared<bayesid::pem::Predictor>(d.u.col(0), d.y.col(0), OutputErrorOrder{2, 2, 1});
  const auto sampler = registry.create<bayesid::Sampler>(*registry.bind_text("rwmh", bayesid::Kind::sampler));
  const bayesid::pem::Uncertainty u(predictor, theta, cov, *ws.sigma2, sampler);
  const double radius = boost::math::quantile(boost::math::chi_squared(4.0), 0.9);
  CHECK(u.chi2_radius(0.9) == doctest::Approx(radius));
  const MatrixXd ta = u.theta_particles("asymp", 0.9, 500, rng, diag);
  for (Index k = 0; k < ta.cols(); ++k) {
    CHECK(u.mahalanobis(ta.col(k)) <= radius * (1 + 1e-12));
    CHECK(bayesid::oe::stable(ta.col(k).tail(2)));
  }

  // lik: the α fraction of the chain with the highest likelihood. Every particle is at
  // or above the threshold, and for a nearly linear model the threshold approaches the
  // likelihood-ratio bound −χ²_d(α)/2 relative to the maximum.
  const MatrixXd tl = u.theta_particles("lik", 0.9, 300, rng, diag);
  const double ll_max = u.log_likelihood(theta), threshold = diag["log_likelihood_threshold"].get<double>();
  for (Index k = 0; k < tl.cols(); ++k) CHECK(u.log_likelihood(tl.col(k)) - ll_max >= threshold - 1e-9);
  CHECK(threshold == doctest::Approx(-radius / 2).epsilon(0.3));
  CHECK(diag["acceptance"]["mean"].get<double>() > 0.05);
  const MatrixXd gl = ws.uncertainty->particles("lik", 0.9, 100, 60, rng, diag);
  CHECK(gl.allFinite());
}

TEST_CASE("oe and pem refuse bad input before any work") {
  CHECK(spec_error("oe(orders=[5, 2]) | pem(select=bic)").find("lo <= hi") != std::string::npos);
  CHECK(spec_error("oe(orders=[0, 2]) | pem(select=bic)").find("at least 1") != std::string::npos);
  CHECK(spec_error("oe(nb=2) | pem").find("nb and nf") != std::string::npos);
  CHECK(spec_error("oe(nb=2, nf=2, orders=[1, 2]) | pem").find("not both") != std::string::npos);
  CHECK(spec_error("oe(orders=[1, 3]) | pem").find("select=bic") != std::string::npos);
  CHECK(spec_error("oe(nb=2, nf=2) | pem(optimizer=ipopt)").find("does not solve least-squares") != std::string::npos);
  for (const char* s : {"oe(nb=2, nf=2) | ml", "oe(nb=2, nf=2) | ls", "oe(nb=2, nf=2) | fixed(sigma2=1)"}) {
    const std::string e = spec_error(s);
    CAPTURE(s);
    CHECK(e.find("output-error") != std::string::npos);
    CHECK(e.find("'pem'") != std::string::npos);
  }
  CHECK(spec_error("fir(n=10) | pem").find("output_error") != std::string::npos);

  // oracle without a truth: a usage error before any fit.
  CHECK_THROWS_AS(fit("oe(orders=[1, 3]) | pem(select=oracle)", record(200, 0.1, 1)), bayesid::UsageError);
  // Orders beyond what N supports: order 30 needs 91 rows.
  try {
    (void)fit("oe(orders=[2, 30]) | pem(select=bic)", record(80, 0.1, 1));
    FAIL("no error");
  } catch (const bayesid::DataError& e) {
    CHECK(std::string(e.what()).find("needs at least 91 samples") != std::string::npos);
  }
}

TEST_CASE("pem: an overparameterised order on noise-free data warns, never NaN") {
  // Order 4 for a second-order system without noise: pole-zero cancellations make the
  // Jacobian singular at the optimum; the result stays finite and says so.
  const auto r = fit("oe(nb=4, nf=4) | pem", record(300, 0.0, 6));
  CHECK(json_vector(r["theta"]).allFinite());
  if (!r.contains("theta_std")) {
    REQUIRE(r["diagnostics"].contains("warnings"));
    CHECK(r["diagnostics"]["warnings"].dump().find("rank") != std::string::npos);
  }
  const VectorXd g = json_vector(r["g"]);
  const VectorXd g0 = truth(100);
  CHECK((g - g0).norm() < 1e-4 * g0.norm());
}

TEST_CASE("bayesid fit with oe | pem end to end, on a file and on bank-generated data with --truth") {
  const auto dir = bayesid::test::temp_dir("pem-cli");
  const Dataset d = record(300, 0.2, 9);
  std::string csv = "u,y\n";
  for (Index t = 0; t < d.samples(); ++t) csv += fmt::format("{},{}\n", d.u(t, 0), d.y(t, 0));
  bayesid::test::write_file(dir / "data.csv", csv);
  const auto r = bayesid::test::run_cli({"fit", "--spec", "oe(nb=2, nf=2) | pem", "--data", (dir / "data.csv").string(),
                                         "--out", (dir / "fit.json").string()});
  CAPTURE(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(bayesid::test::read_file(dir / "fit.json"));
  CHECK((json_vector(j["theta"]).tail(2) - f0).norm() < 0.05);
  CHECK(j["order"]["nf"] == 2);
  CHECK(j["theta_std"].size() == 4);

  const auto sim = bayesid::test::run_cli({"simulate", "--spec", "bank(systems=1, N=500, seed=3, order=3)", "--out",
                                           (dir / "bank").string()});
  CAPTURE(sim.err);
  REQUIRE(sim.code == 0);
  const auto o = bayesid::test::run_cli({"fit", "--spec", "oe(orders=[1, 8]) | pem(select=oracle)", "--data",
                                         (dir / "bank" / "001.csv").string(), "--truth",
                                         (dir / "bank" / "001.truth.csv").string(), "--out",
                                         (dir / "oracle.json").string()});
  CAPTURE(o.err);
  REQUIRE(o.code == 0);
  const auto oj = nlohmann::json::parse(bayesid::test::read_file(dir / "oracle.json"));
  CHECK(oj["fit"].get<double>() > 50.0);
  CHECK(oj["diagnostics"]["pem"]["select"] == "oracle");

  // The same without --truth: one line, exit code 2.
  const auto bad = bayesid::test::run_cli({"fit", "--spec", "oe(orders=[1, 8]) | pem(select=oracle)", "--data",
                                           (dir / "bank" / "001.csv").string()});
  CHECK(bad.code == 2);
  CHECK(bad.err.find("--truth") != std::string::npos);
  // oe | ml: a spec error with a caret, exit code 2.
  const auto ml = bayesid::test::run_cli({"fit", "--spec", "oe(nb=2, nf=2) | ml | eb", "--data",
                                          (dir / "data.csv").string()});
  CHECK(ml.code == 2);
  CHECK(ml.err.find('^') != std::string::npos);
  // The listing documents every parameter.
  const auto listing = bayesid::test::run_cli({"plugins", "pem"});
  CHECK(listing.code == 0);
  for (const char* p : {"select", "optimizer", "restarts", "sampler"}) CHECK(listing.out.find(p) != std::string::npos);
  const auto oe = bayesid::test::run_cli({"plugins", "oe"});
  for (const char* p : {"nb", "nf", "nk", "orders"}) CHECK(oe.out.find(p) != std::string::npos);
}
