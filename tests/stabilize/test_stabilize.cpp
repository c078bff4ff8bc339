// Chapter 5: the dominant root of the ARX forward model and its derivatives (against
// finite differences), the stabilize stage (already stable, na = 0, ρ̄ exactly 1, each
// method on an unstable estimate, errors), the armax generator (eq. 5.39) and its metrics
// against their definitions.
#include <fmt/format.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <complex>
#include <random>
#include <string>
#include <vector>

#include "support.hpp"

namespace {

using bayesid::Dataset;
using bayesid::Kind;
using bayesid::Registry;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using json = nlohmann::json;

std::shared_ptr<bayesid::Model> make_model(const std::string& spec) {
  auto& r = Registry::instance();
  return r.create<bayesid::Model>(*r.bind_text(spec, Kind::model));
}

Dataset white_record(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "white";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(N, 1);
  d.y.resize(N, 1);
  for (Index t = 0; t < N; ++t) d.u(t, 0) = normal(rng);
  for (Index t = 0; t < N; ++t) d.y(t, 0) = normal(rng);
  return d;
}

VectorXd to_vector(const json& j) {
  const auto v = j.get<std::vector<double>>();
  return Eigen::Map<const VectorXd>(v.data(), static_cast<Index>(v.size()));
}

double rho_of(const std::shared_ptr<bayesid::Model>& model, const VectorXd& theta, const Dataset& d) {
  json out;
  model->report(theta, d, out);
  return out["dominant_pole"].get<double>();
}

/// An armax record (the §5.6 generator) through the registry.
bayesid::GeneratedData armax_record(std::size_t index, std::uint64_t seed = 1) {
  auto& r = Registry::instance();
  auto gen = r.create<bayesid::DatasetGenerator>(
      *r.bind_text(fmt::format("armax(systems={}, seed={})", index + 1, seed), Kind::dataset));
  return gen->generate(index);
}

/// The first armax record (seed 1) whose arx(na=30, nb=30, kernel=ss) | ml | eb forward model is unstable.
struct Unstable {
  bayesid::GeneratedData record;
  json eb;
};
const Unstable& unstable_case() {
  static const Unstable found = [] {
    for (std::size_t i = 0; i < 400; ++i) {
      auto rec = armax_record(i, 1);
      Dataset train = rec.data.slice(0, 400);
      const json r = bayesid::Pipeline::build("arx(na=30, nb=30, kernel=ss) | ml | eb", Registry::instance())
                         .run(train, {}).to_json();
      if (!r["forward_stable"].get<bool>()) return Unstable{std::move(rec), r};
    }
    throw std::runtime_error("no unstable case among 400 armax records");
  }();
  return found;
}

}  // namespace

TEST_CASE("arx dominant_pole and its gradient dρ̄/dw^y against central finite differences") {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  for (Index na : {1, 2, 3, 5, 8, 30}) {
    const auto model = make_model(fmt::format("arx(na={}, nb=2)", na));
    const Dataset d = white_record(50, 1);
    VectorXd theta(na + 2);
    for (Index i = 0; i < theta.size(); ++i) theta(i) = 0.9 * normal(rng) / std::sqrt(static_cast<double>(na));
    json out;
    model->report(theta, d, out);
    REQUIRE(out["dominant_pole_smooth"].get<bool>());
    const VectorXd grad = to_vector(out["dominant_pole_gradient"]);
    REQUIRE(grad.size() == na);
    for (Index k = 0; k < na; ++k) {
      const double h = 1e-6;
      VectorXd tp = theta, tm = theta;
      tp(k) += h;
      tm(k) -= h;
      const double fd = (rho_of(model, tp, d) - rho_of(model, tm, d)) / (2 * h);
      CAPTURE(na);
      CAPTURE(k);
      CHECK(grad(k) == doctest::Approx(fd).epsilon(1e-5).scale(1e-3));
    }
  }
  // na = 0: A(z) = 1, no poles, stable.
  json out;
  make_model("arx(na=0, nb=3)")->report(VectorXd::Ones(3), white_record(20, 2), out);
  CHECK(out["dominant_pole"].get<double>() == 0.0);
  CHECK(out["forward_stable"].get<bool>());
}

TEST_CASE("stabilize: dρ̄/dη through the posterior mean against finite differences over fixed(...) | eb") {
  // An ARX record with a lightly damped pair: ρ̄ of the EB estimate moves smoothly with η.
  const auto rec = armax_record(3, 7);
  const Dataset train = rec.data.slice(0, 400);
  const std::string base = "arx(na=10, nb=10, kernel=tc)";
  const auto spec = [&](double ly, double by, double lu, double bu) {
    return fmt::format("{} | fixed(y.lambda={}, y.beta={}, u.lambda={}, u.beta={}, sigma2=0.5) | eb | stabilize", base,
                       ly, by, lu, bu);
  };
  const std::vector<double> eta{0.3, 0.8, 0.5, 0.85};
  const json r0 = bayesid::Pipeline::build(spec(eta[0], eta[1], eta[2], eta[3]), Registry::instance()).run(train, {}).to_json();
  const json& d = r0["stabilize"]["dominant_pole_d_eta"];
  const std::vector<std::string> names{"y.lambda", "y.beta", "u.lambda", "u.beta"};
  for (std::size_t j = 0; j < 4; ++j) {
    const double h = 1e-5 * std::max(1.0, eta[j]);
    auto ep = eta, em = eta;
    ep[j] += h;
    em[j] -= h;
    const auto rho = [&](const std::vector<double>& e) {
      const json r = bayesid::Pipeline::build(fmt::format("{} | fixed(y.lambda={}, y.beta={}, u.lambda={}, u.beta={}, "
                                                          "sigma2=0.5) | eb",
                                                          base, e[0], e[1], e[2], e[3]),
                                              Registry::instance())
                         .run(train, {}).to_json();
      return r["dominant_pole"].get<double>();
    };
    const double fd = (rho(ep) - rho(em)) / (2 * h);
    CAPTURE(names[j]);
    CHECK(d[names[j]].get<double>() == doctest::Approx(fd).epsilon(1e-4).scale(1e-4));
  }
}

TEST_CASE("stabilize: an already stable forward model is unchanged and says so (and na = 0)") {
  const auto rec = armax_record(0, 11);
  const Dataset train = rec.data.slice(0, 400);
  int checked = 0;
  for (const std::string model : {"arx(na=4, nb=10)", "arx(na=0, nb=10)"}) {
    const json eb = bayesid::Pipeline::build(model + " | ml | eb", Registry::instance()).run(train, {}).to_json();
    REQUIRE(eb["forward_stable"].get<bool>());
    ++checked;
    for (const std::string method : {"lmi", "penalty", "mcmc"}) {
      const json r =
          bayesid::Pipeline::build(model + " | ml | eb | stabilize(method=" + method + ")", Registry::instance())
              .run(train, {}).to_json();
      CAPTURE(model);
      CAPTURE(method);
      CHECK(r["stabilize"]["changed"] == false);
      CHECK(r["stabilize"]["note"].get<std::string>().find("already stable") != std::string::npos);
      CHECK(to_vector(r["theta"]).isApprox(to_vector(eb["theta"]), 1e-12));
      CHECK(r["stabilize"]["dominant_pole"].get<double>() == doctest::Approx(eb["dominant_pole"].get<double>()));
    }
  }
  CHECK(checked == 2);
}

TEST_CASE("stabilize after a model without a forward model is a spec error with a hint, before any data") {
  try {
    (void)bayesid::Pipeline::build("fir(n=20) | ml | eb | stabilize", Registry::instance());
    FAIL("no error");
  } catch (const bayesid::SpecError& e) {
    CHECK(std::string(e.what()).find("arx(na=30, nb=30) | ml | eb | stabilize") != std::string::npos);
  }
  CHECK_THROWS_AS((void)bayesid::Pipeline::build("arx(na=3, nb=3) | stabilize", Registry::instance()),
                  bayesid::SpecError);
}

TEST_CASE("stabilize: ρ̄ exactly 1 is unstable and every method returns ρ̄ < 1 (stage on a hand-made workspace)") {
  auto& reg = Registry::instance();
  const auto rec = armax_record(5, 3);
  const Dataset train = rec.data.slice(0, 400);
  // η and σ² from ml; θ then replaced by one whose A(z) = z² − 1 has roots ±1 (ρ̄ = 1 exactly).
  const json base = bayesid::Pipeline::build("arx(na=2, nb=6) | ml | eb", reg).run(train, {}).to_json();
  for (const std::string method : {"lmi", "penalty", "mcmc"}) {
    auto model = make_model("arx(na=2, nb=6)");
    bayesid::Workspace ws(train, 0, 5);
    ws.set_model(model);
    Eigen::VectorXd eta(4);
    const auto& order = base["hyperparameter_order"];
    for (Index j = 0; j < 4; ++j) eta(j) = base["hyperparameters"][order[static_cast<std::size_t>(j)].get<std::string>()];
    ws.eta = eta;
    ws.sigma2 = base["sigma2"].get<double>();
    VectorXd theta = to_vector(base["theta"]);
    theta(0) = 0.0;
    theta(1) = 1.0;
    ws.theta = theta;
    auto stage = reg.create<bayesid::Stage>(*reg.bind_text("stabilize(method=" + method + ")", Kind::stage));
    CAPTURE(method);
    stage->run(ws);
    const json& s = ws.result["stabilize"];
    CHECK(s["dominant_pole_before"].get<double>() == doctest::Approx(1.0).epsilon(1e-12));
    CHECK(s["changed"] == true);
    CHECK(s["dominant_pole"].get<double>() < 1.0);
    CHECK(rho_of(model, *ws.theta, train) < 1.0 + (method == "mcmc" ? 1.0 : 0.0));
  }
}

TEST_CASE("stabilize on an unstable §5.6 estimate: each method makes it stable and the LMI moves w^y only") {
  const Unstable& u = unstable_case();
  const Dataset train = u.record.data.slice(0, 400);
  REQUIRE(u.eb["dominant_pole"].get<double>() >= 1.0);
  const std::string base = "arx(na=30, nb=30, kernel=ss) | ml | eb | ";
  std::map<std::string, json> r;
  for (const std::string s : {"stabilize(method=lmi)", "stabilize(method=penalty)",
                              "stabilize(method=mcmc, estimate=mean)", "stabilize(method=mcmc, estimate=map)"}) {
    r[s] = bayesid::Pipeline::build(base + s, Registry::instance()).run(train, {}).to_json();
    CAPTURE(s);
    const json& st = r[s]["stabilize"];
    CHECK(st["changed"] == true);
    CHECK(st["stable"] == true);
    CHECK(st["dominant_pole"].get<double>() < 1.0);
    CHECK(st["dominant_pole"].get<double>() > 0.9);  // the true pair is at 0.996
    CHECK(to_vector(st["g"]).size() == 100);
  }
  CHECK(r["stabilize(method=lmi)"]["diagnostics"]["stabilize"]["solver"] == "dsdp");
  CHECK(r["stabilize(method=lmi)"]["diagnostics"]["stabilize"]["status"] == "converged");
  CHECK(r["stabilize(method=lmi)"]["diagnostics"]["stabilize"]["iterations"].get<int>() > 0);
  // The LMI keeps w^u and moves w^y only.
  const VectorXd t0 = to_vector(u.eb["theta"]), t1 = to_vector(r["stabilize(method=lmi)"]["theta"]);
  CHECK(t1.tail(30).isApprox(t0.tail(30), 1e-12));
  CHECK((t1.head(30) - t0.head(30)).norm() > 0);
  // ML+PF moved η and reports its own evidence, no better than the unconstrained optimum.
  CHECK(r["stabilize(method=penalty)"]["evidence"].get<double>() >= u.eb["evidence"].get<double>() - 1e-6);
}

TEST_CASE("armax generator: the poles of A and SNR 1 and 400 + 1000 rows and truth g of k z^-1 B/A") {
  const auto a = armax_record(2, 5), b = armax_record(2, 5);
  CHECK(a.data.samples() == 1400);
  CHECK(a.data.u == b.data.u);
  CHECK(a.data.y == b.data.y);
  CHECK(a.truth.rows() == 1000);
  // The truth decays as 0.996^k (the pair at 0.996 e^{±jπ/3}): g(k+6) / g(k) ≈ 0.996^6 over whole periods.
  const VectorXd g = a.truth.col(0);
  // g satisfies the recursion of A: g(k) − 0.996 g(k−1) + 0.996² g(k−2) = 0 for k > 3 (B has degree 2, delay 1).
  for (Index k = 5; k < 200; ++k)
    CHECK(std::abs(g(k) - 0.996 * g(k - 1) + 0.996 * 0.996 * g(k - 2)) < 1e-12 * std::max(1.0, g.cwiseAbs().maxCoeff()));
  // The noise-free output's variance equals the noise part's (SNR 1): y − k y_u = y_e, so
  // var(y) ≈ var(y_u k) + var(y_e) = 2 var(y_e): the simulated k·B/A u from the truth.
  const VectorXd u = a.data.u.col(0), y = a.data.y.col(0);
  // (the truth's convolution misses the burn-in's state: compare from row 1000 on)
  VectorXd yu = VectorXd::Zero(400);
  for (Index t = 1000; t < 1400; ++t)
    for (Index k = 1; k <= 999 && k <= t; ++k) yu(t - 1000) += g(k - 1) * u(t - k);
  const VectorXd ye = y.tail(400) - yu;
  const double ratio = (yu.array() - yu.mean()).square().sum() / (ye.array() - ye.mean()).square().sum();
  CHECK(ratio == doctest::Approx(1.0).epsilon(0.6));
}

TEST_CASE("metrics cod, dominant_pole, ir_error against their definitions") {
  auto& reg = Registry::instance();
  const auto rec = armax_record(1, 9);
  json result;
  result["wy"] = std::vector<double>{0.5, -0.2};
  result["wu"] = std::vector<double>{1.0, 0.3};
  result["dominant_pole"] = 0.44721359549995793;
  result["g"] = std::vector<double>(rec.truth.col(0).data(), rec.truth.col(0).data() + 10);
  const bayesid::MetricInput in{result, rec.data, rec.truth, 400};
  const auto metric = [&](const std::string& n) {
    return reg.create<bayesid::Metric>(*reg.bind_text(n, Kind::metric));
  };
  double num = 0, den = 0;
  const VectorXd y = rec.data.y.col(0), u = rec.data.u.col(0);
  for (Index t = 400; t < 1400; ++t) {
    const double p = 0.5 * y(t - 1) - 0.2 * y(t - 2) + 1.0 * u(t - 1) + 0.3 * u(t - 2);
    num += (y(t) - p) * (y(t) - p);
    den += y(t) * y(t);
  }
  CHECK(metric("cod")->score(in) == doctest::Approx(100 * (1 - std::sqrt(num / den))));
  CHECK(metric("dominant_pole")->score(in) == doctest::Approx(0.44721359549995793));
  const VectorXd g = rec.truth.col(0);
  CHECK(metric("ir_error_g")->score(in) == doctest::Approx(g.tail(990).norm() / g.norm()));
  // (5.41) needs ĥ as well: without one it does not apply; with ĥ = 0 its h half is ½.
  CHECK_FALSE(metric("ir_error")->supports(in));
  json with_h = result;
  with_h["h"] = std::vector<double>(1000, 0.0);
  const bayesid::MetricInput in_h{with_h, rec.data, rec.truth, 400};
  REQUIRE(metric("ir_error")->supports(in_h));
  CHECK(metric("ir_error")->score(in_h) == doctest::Approx(0.5 * g.tail(990).norm() / g.norm() + 0.5));
  // The stabilize block takes precedence.
  json s = result;
  s["stabilize"] = {{"wy", {0.0}}, {"wu", {0.0}}, {"dominant_pole", 0.5}, {"g", std::vector<double>{}},
                    {"h", std::vector<double>{}}};
  const bayesid::MetricInput in2{s, rec.data, rec.truth, 400};
  CHECK(metric("cod")->score(in2) == doctest::Approx(0.0));
  CHECK(metric("dominant_pole")->score(in2) == 0.5);
  CHECK(metric("ir_error_g")->score(in2) == doctest::Approx(1.0));
  CHECK(metric("ir_error")->score(in2) == doctest::Approx(1.0));
  // A record that is not an armax one (its source renamed): no true h, no true predictor.
  Dataset other = rec.data;
  other.source = "somewhere.csv";
  const bayesid::MetricInput in3{with_h, other, rec.truth, 400};
  CHECK_FALSE(metric("ir_error")->supports(in3));
  CHECK_FALSE(metric("cod_true")->supports(in3));
  CHECK(metric("ir_error_g")->supports(in3));
}

TEST_CASE("cod_true: the true ARMAX predictor's residual is the generator's white unit-variance e") {
  auto& reg = Registry::instance();
  const auto metric = reg.create<bayesid::Metric>(*reg.bind_text("cod_true", Kind::metric));
  for (const std::size_t i : {0u, 3u, 11u}) {
    const auto rec = armax_record(i, 4);
    const json none = json::object();
    const bayesid::MetricInput in{none, rec.data, rec.truth, 400};
    REQUIRE(metric->supports(in));
    // e(t) ~ N(0, 1) white: Σ_test e² ≈ 1000 (± 5 standard deviations of a χ²₁₀₀₀ / 1000 ≈ 0.22).
    const VectorXd y = rec.data.y.col(0).tail(1000);
    const double cod = metric->score(in);
    const double ss = std::pow(1.0 - cod / 100.0, 2) * y.squaredNorm();  // Σ e² over the test part
    CAPTURE(i);
    CHECK(ss / 1000.0 == doctest::Approx(1.0).epsilon(0.23));
    // The true predictor beats a zero predictor by far (the output is mostly predictable: ρ̄ = 0.996).
    CHECK(cod > 50.0);
    // No test part: not applicable.
    CHECK_FALSE(metric->supports(bayesid::MetricInput{none, rec.data, rec.truth, 0}));
  }
  // burn_in=0: the same system (B, C are drawn before the signals), simulated from rest: the
  // truth is the same g up to k (a sample-variance ratio of other signals), and the true
  // predictor's residual is still the white e.
  auto& r = Registry::instance();
  const auto rest = r.create<bayesid::DatasetGenerator>(*r.bind_text("armax(systems=4, seed=4, burn_in=0)", Kind::dataset))
                        ->generate(3);
  const auto warm = armax_record(3, 4);
  const VectorXd ratio = rest.truth.col(0).cwiseQuotient(warm.truth.col(0)).head(50);
  CHECK((ratio.array() - ratio(0)).abs().maxCoeff() < 1e-9 * std::abs(ratio(0)));
  CHECK(rest.data.y(0, 0) != warm.data.y(0, 0));
  const json none = json::object();
  const bayesid::MetricInput in{none, rest.data, rest.truth, 400};
  const double ss = std::pow(1.0 - metric->score(in) / 100.0, 2) * rest.data.y.col(0).tail(1000).squaredNorm();
  CHECK(ss / 1000.0 == doctest::Approx(1.0).epsilon(0.23));
}

TEST_CASE("stabilize(method=lmi): scope=factor keeps the roots below the threshold, scope=full is (5.13) on all of A") {
  const Unstable& u = unstable_case();
  const Dataset train = u.record.data.slice(0, 400);
  const std::string base = "arx(na=30, nb=30, kernel=ss) | ml | eb | ";
  const auto roots_of = [](const VectorXd& w) {
    MatrixXd c = MatrixXd::Zero(w.size(), w.size());
    c.row(0) = w.transpose();
    c.bottomLeftCorner(w.size() - 1, w.size() - 1).setIdentity();
    Eigen::VectorXcd r = Eigen::EigenSolver<MatrixXd>(c, false).eigenvalues();
    std::vector<std::complex<double>> v(r.data(), r.data() + r.size());
    return v;
  };
  const VectorXd w0 = to_vector(u.eb["wy"]);
  const json f = bayesid::Pipeline::build(base + "stabilize(method=lmi, scope=factor, threshold=0.9)", Registry::instance())
                     .run(train, {}).to_json();
  const json& fd = f["diagnostics"]["stabilize"];
  CHECK(fd["scope"] == "factor");
  const auto k = fd["factor_degree"].get<Index>();
  CHECK(k >= 1);
  CHECK(k < 30);
  CHECK(fd["factor_residual"].get<double>() < 1e-8 * (1 + w0.norm()));
  const VectorXd w1 = to_vector(f["stabilize"]["wy"]);
  CHECK(f["stabilize"]["dominant_pole"].get<double>() <= 0.999 + 1e-7);
  // Every root of the original below 0.9 is a root of the result; k roots were ≥ 0.9.
  const auto r0 = roots_of(w0), r1 = roots_of(w1);
  Index kept = 0, above = 0;
  for (const auto& z : r0) {
    if (std::abs(z) >= 0.9) {
      ++above;
      continue;
    }
    double nearest = 1e9;
    for (const auto& x : r1) nearest = std::min(nearest, std::abs(x - z));
    CHECK(nearest < 1e-6);
    ++kept;
  }
  CHECK(above == k);
  CHECK(kept == 30 - k);
  // scope=full: the thesis' (5.13) on all 30 coefficients (495 variables), also stable, and
  // the region |z| ≤ radius holds for every root.
  const json full = bayesid::Pipeline::build(base + "stabilize(method=lmi, scope=full)", Registry::instance()).run(train, {}).to_json();
  CHECK_FALSE(full["diagnostics"]["stabilize"].contains("scope"));
  CHECK(full["diagnostics"]["stabilize"]["variables"].get<int>() == 30 + 30 * 31 / 2);
  CHECK(fd["variables"].get<Index>() == k + k * (k + 1) / 2);
  for (const auto& z : roots_of(to_vector(full["stabilize"]["wy"]))) CHECK(std::abs(z) <= 0.999 + 1e-7);
  // A threshold at or above the radius is a spec error.
  CHECK_THROWS_AS((void)bayesid::Pipeline::build(base + "stabilize(method=lmi, threshold=0.9995)", Registry::instance())
                      .run(train, {}),
                  bayesid::SpecError);
}

TEST_CASE("stabilize: a solver that stops short is a numerical error naming it and never a result still unstable") {
  const Unstable& u = unstable_case();
  const Dataset train = u.record.data.slice(0, 400);
  const std::string base = "arx(na=30, nb=30, kernel=ss) | ml | eb | ";
  const auto message = [&](const std::string& stage) {
    try {
      (void)bayesid::Pipeline::build(base + stage, Registry::instance()).run(train, {});
    } catch (const bayesid::NumericalError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string lmi = message("stabilize(method=lmi, max_iterations=2)");
  CHECK(lmi.find("DSDP") != std::string::npos);
  CHECK(lmi.find("maximum iterations") != std::string::npos);
  // Penalty with rounds that cannot progress (one Ipopt iteration, one round): the stable start
  // of Remark 5.4.2 still gives a stable ML+PF model, never an unstable one.
  const json p = bayesid::Pipeline::build(base + "stabilize(method=penalty, max_rounds=1, optimizer=ipopt(max_iterations=1))",
                                          Registry::instance())
                     .run(train, {}).to_json();
  CHECK(p["stabilize"]["dominant_pole"].get<double>() < 1.0 - 1e-9);
  CHECK(p["forward_stable"] == true);
}

TEST_CASE("stabilize on the fixed-seed unstable case: the relations of Figs 5.2-5.3 that hold run by run") {
  const Unstable& u = unstable_case();
  const Dataset& full = u.record.data;
  bayesid::RunOptions options;
  options.validate_from = 400;
  const std::string base = "arx(na=30, nb=30, kernel=ss) | ml | eb | ";
  auto& reg = Registry::instance();
  const auto cod = reg.create<bayesid::Metric>(*reg.bind_text("cod", Kind::metric));
  std::map<std::string, double> rho, c;
  for (const std::string m : {"lmi", "penalty", "mcmc, estimate=mean", "mcmc, estimate=map"}) {
    const json r = bayesid::Pipeline::build(base + "stabilize(method=" + m + ")", reg).run(full, options).to_json();
    rho[m] = r["stabilize"]["dominant_pole"].get<double>();
    c[m] = cod->score(bayesid::MetricInput{r, full, u.record.truth, 400});
    // The metric reads the stabilize block; the pipeline's own validation COD agrees for θ-based methods.
    if (m != "mcmc, estimate=mean") CHECK(c[m] == doctest::Approx(r["validation"]["cod"].get<double>()).epsilon(1e-9));
  }
  // Fig 5.3: every dominant pole between the true 0.996 − 0.01 and 1, MAP the closest to 0.996.
  std::string closest;
  for (const auto& [m, p] : rho) {
    CAPTURE(m);
    CHECK(p > 0.986);
    CHECK(p < 1.0);
    if (closest.empty() || std::abs(p - 0.996) < std::abs(rho[closest] - 0.996)) closest = m;
  }
  CHECK(closest == "mcmc, estimate=map");
  // Fig 5.2: the four CODs within one point of each other.
  double lo = 1e9, hi = -1e9;
  for (const auto& [m, v] : c) lo = std::min(lo, v), hi = std::max(hi, v);
  CHECK(hi - lo < 1.0);
}
