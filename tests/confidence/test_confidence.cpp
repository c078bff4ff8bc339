// The `confidence` stage and the `coverage` / `size` metrics (thesis §3.4, eq. 3.28–3.29):
// coverage, size and band against a hand-checked set given through a test
// ImpulseUncertainty (also in scaled units); the EB set (3.12, 3.22) — the fraction
// of draws inside the χ² ellipsoid and the ellipsoid's extent bounding the band; spec
// and usage errors; small fixed-seed versions of the §3.5 relations on the bank.
#include <boost/math/distributions/chi_squared.hpp>
#include <bayesid/error.hpp>
#include <bayesid/plugin.hpp>
#include <algorithm>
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

/// A fixed set of impulse responses (columns), whatever α and count.
class FixedSet final : public bayesid::ImpulseUncertainty {
 public:
  explicit FixedSet(MatrixXd set) : set_(std::move(set)) {}
  std::vector<std::string> methods() const override { return {"eb", "fbs"}; }
  MatrixXd particles(const std::string&, double, Index, Index length, std::mt19937_64&, nlohmann::json& d) const override {
    REQUIRE(length == set_.rows());
    d = {{"fixed", true}};
    return set_;
  }

 private:
  MatrixXd set_;
};

std::shared_ptr<bayesid::Stage> stage(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  return registry.create<bayesid::Stage>(*registry.bind_text(spec, bayesid::Kind::stage));
}

std::shared_ptr<bayesid::Metric> metric(const std::string& name) {
  auto& registry = bayesid::Registry::instance();
  return registry.create<bayesid::Metric>(*registry.bind_text(name, bayesid::Kind::metric));
}

bayesid::Dataset tiny() {
  bayesid::Dataset d;
  d.source = "tiny";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u = MatrixXd::Ones(5, 1);
  d.y = MatrixXd::Ones(5, 1);
  return d;
}

}  // namespace

TEST_CASE("confidence: coverage (3.28), size (3.29) and band of a hand-checked set, in the user's units") {
  const bayesid::Dataset data = tiny();
  // particles [1,0], [0,1], [2,2] in data() units; the user's units are ×2 (b/a = 4/2)
  MatrixXd set(2, 3);
  set << 1, 0, 2, 0, 1, 2;
  bayesid::Workspace ws(data, 0, 1);
  ws.set_model(model("fir(n=2)"));
  ws.scaling.inputs = VectorXd::Constant(1, 2.0);
  ws.scaling.output = 4.0;
  ws.scaling.theta = VectorXd::Constant(2, 2.0);
  ws.uncertainty = std::make_shared<FixedSet>(set);
  ws.truth = MatrixXd::Constant(2, 1, 1.0);  // the stages' units: [2, 2] in the user's
  stage("confidence(method=fbs)")->run(ws);
  const auto& c = ws.result["confidence"];
  // user particles [2,0], [0,2], [4,4]; distances to [2,2]: 2, 2, 2√2; ‖g‖ = 2√2
  CHECK(c["coverage"].get<double>() == doctest::Approx(1.0 / std::sqrt(2.0)).epsilon(1e-14));
  CHECK(c["size"].get<double>() == doctest::Approx(8.0));
  CHECK(vec(c["lower"]) == VectorXd::Zero(2));
  CHECK(vec(c["upper"]) == VectorXd::Constant(2, 4.0));
  CHECK(c["method"] == "fbs");
  CHECK(c["particles"] == 3);
  CHECK(ws.diagnostics["confidence"]["fixed"] == true);

  // method=auto takes the estimate's first method; the metrics read the result.
  bayesid::Workspace ws2(data, 0, 1);
  ws2.set_model(model("fir(n=2)"));
  ws2.uncertainty = std::make_shared<FixedSet>(set);
  ws2.truth = (MatrixXd(2, 1) << 1, 0).finished();
  stage("confidence")->run(ws2);
  CHECK(ws2.result["confidence"]["method"] == "eb");
  CHECK(ws2.result["confidence"]["coverage"].get<double>() == 0.0);  // the truth is a particle
  CHECK(ws2.result["confidence"]["size"].get<double>() == doctest::Approx(4.0));
  const MatrixXd truth = *ws2.truth;
  const bayesid::MetricInput in{ws2.result, data, truth, 0};
  CHECK(metric("coverage")->supports(in));
  CHECK(metric("coverage")->score(in) == 0.0);
  CHECK(metric("size")->score(in) == doctest::Approx(4.0));
  const nlohmann::json bare = {{"g", {1.0, 2.0}}};
  CHECK_FALSE(metric("coverage")->supports(bayesid::MetricInput{bare, data, truth, 0}));
  CHECK_FALSE(metric("size")->supports(bayesid::MetricInput{bare, data, truth, 0}));

  // A method the estimate does not support: a usage error naming what it supports.
  bayesid::Workspace ws3(data, 0, 1);
  ws3.set_model(model("fir(n=2)"));
  ws3.uncertainty = std::make_shared<FixedSet>(set);
  CHECK_THROWS_WITH_AS(stage("confidence(method=asymp)")->run(ws3), doctest::Contains("it supports: eb, fbs"),
                       bayesid::UsageError);
  CHECK_FALSE(ws3.result.contains("coverage"));
}

TEST_CASE("confidence: the EB set keeps the draws inside the χ² ellipsoid (fraction α) and the band within its extent") {
  const Index n = 8;
  const bayesid::Dataset data = fir_record(damped(n, 0.6), 200, 0.5, 21);
  for (const double alpha : {0.5, 0.9}) {
    CAPTURE(alpha);
    const nlohmann::json r = run(fmt::format("fir(n=8, kernel=tc) | ml | eb | confidence(alpha={}, particles=4000)", alpha),
                                 data, seeded(2));
    const auto& d = r["diagnostics"]["confidence"];
    const double drawn = d["drawn"].get<double>();
    CHECK(d["kept"].get<long>() == 4000);
    CHECK(d["dof"].get<long>() == n);
    const double q = boost::math::quantile(boost::math::chi_squared(static_cast<double>(n)), alpha);
    CHECK(d["chi2_quantile"].get<double>() == doctest::Approx(q).epsilon(1e-12));
    // kept/drawn estimates α: binomial error √(α(1−α)/drawn), 4 of them
    CHECK(std::abs(4000.0 / drawn - alpha) <= 4 * std::sqrt(alpha * (1 - alpha) / drawn));
    // The ellipsoid's extent along coordinate j is √(q Σ_jj): the band stays inside it
    // and, with 4000 particles, reaches most of the way.
    const VectorXd theta = vec(r["theta"]), sd = vec(r["theta_std"]);
    const VectorXd lo = vec(r["confidence"]["lower"]), hi = vec(r["confidence"]["upper"]);
    for (Index j = 0; j < n; ++j) {
      CAPTURE(j);
      CHECK(hi(j) <= theta(j) + std::sqrt(q) * sd(j) * (1 + 1e-9));
      CHECK(lo(j) >= theta(j) - std::sqrt(q) * sd(j) * (1 + 1e-9));
      CHECK(hi(j) - theta(j) >= 0.5 * std::sqrt(q) * sd(j));
    }
  }
}

TEST_CASE("confidence: the band is in the user's units (y × 1024 gives the band × 1024)") {
  const bayesid::Dataset data = fir_record(damped(10, 0.6), 300, 0.5, 4);
  bayesid::Dataset scaled = data;
  scaled.y *= 1024.0;
  const std::string spec = "fir(n=10, kernel=dc) | ml | eb | confidence(particles=300)";
  const nlohmann::json a = run(spec, data, seeded(9)), b = run(spec, scaled, seeded(9));
  CHECK((vec(b["confidence"]["upper"]) - 1024.0 * vec(a["confidence"]["upper"])).norm() <=
        1e-9 * vec(b["confidence"]["upper"]).norm());
  CHECK(b["confidence"]["size"].get<double>() == doctest::Approx(1024.0 * a["confidence"]["size"].get<double>()));
}

TEST_CASE("confidence: with --truth the result has coverage, over the truth's length") {
  const auto rec = bank_record("bank(systems=1, N=300, seed=3)", 0);
  bayesid::RunOptions o;
  o.seed = 1;
  o.truth = rec.truth;
  const nlohmann::json r = run("fir(n=50, kernel=dc) | ml | eb | confidence(particles=500)", rec.data, o);
  CHECK(r["confidence"]["length"].get<long>() == rec.truth.rows());
  const double cov = r["confidence"]["coverage"].get<double>();
  CHECK(cov > 0);
  CHECK(cov < 1.5);
  CHECK(vec(r["confidence"]["lower"]).size() == rec.truth.rows());
  CHECK_FALSE(run("fir(n=50, kernel=dc) | ml | eb | confidence(particles=50)", rec.data, seeded(1))["confidence"].contains(
      "coverage"));
}

TEST_CASE("confidence: spec errors before any work, usage errors when the estimate has no such set") {
  // no distribution before it
  CHECK_THROWS_WITH_AS((void)build("fir(n=10) | ls | confidence"), doctest::Contains("needs uncertainty"),
                       bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | confidence"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | eb | confidence(alpha=1.5)"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | eb | confidence(alpha=0)"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | eb | confidence(method=bootstrap)"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fir(n=10) | ml | eb | confidence(particles=1)"), bayesid::SpecError);
  const bayesid::Dataset data = fir_record(damped(10, 0.6), 200, 0.5, 4);
  CHECK_THROWS_WITH_AS((void)run("fir(n=10) | ml | eb | confidence(method=fbs)", data),
                       doctest::Contains("does not apply"), bayesid::UsageError);
  CHECK_THROWS_WITH_AS((void)run("fir(n=10) | ml | eb(covariance=false) | confidence", data),
                       doctest::Contains("no distribution"), bayesid::UsageError);
  // and from the CLI: exit code 2, one line
  const auto res = bayesid::test::run_cli({"explain", "fir(n=10) | ls | confidence"});
  CHECK(res.code == 2);
  CHECK(contains(res.err, "needs uncertainty"));
}

TEST_CASE("§3.5 in small: FBS sets at least as large as EB's, EB ≈ FBS in fit (bank, 6 systems, fixed seeds)") {
  // Medians, as the boxplots of Figs. 3.5 and 3.8 compare them: with 6 systems one record
  // whose p(η|Y) puts much mass on fast-decaying kernels (FBS fit far below EB's, a
  // genuine answer of the uniform prior) would decide a mean.
  std::vector<double> fit_diff, size_eb, size_fb;
  for (std::size_t i = 0; i < 6; ++i) {
    const auto rec = bank_record("bank(systems=6, N=250, seed=1)", i);
    bayesid::RunOptions o;
    o.seed = 7;
    o.truth = rec.truth;
    const nlohmann::json eb = run("fir(n=100, kernel=dc) | ml | eb | confidence(particles=1000)", rec.data, o);
    const nlohmann::json fb =
        run("fir(n=100, kernel=dc) | ml | fbs(draws=3000, burn_in=1000) | confidence(particles=1000)", rec.data, o);
    fit_diff.push_back(fb["fit"].get<double>() - eb["fit"].get<double>());
    size_eb.push_back(eb["confidence"]["size"].get<double>());
    size_fb.push_back(fb["confidence"]["size"].get<double>());
    CHECK(fb["confidence"]["coverage"].get<double>() > 0);
  }
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  CAPTURE(median(fit_diff));
  CHECK(std::abs(median(fit_diff)) <= 2.0);          // Table 3.1 / Fig. 3.5: EB ≈ FBS
  CHECK(median(size_fb) >= median(size_eb));         // Fig. 3.8: FBS also carries η's uncertainty
}

TEST_CASE("confidence: `bayesid check` passes for confidence, eb and fbs (the check provides and tests 'uncertainty')") {
  for (const char* name : {"confidence", "eb", "fbs(draws=200, burn_in=100)"}) {
    CAPTURE(name);
    const auto res = bayesid::test::run_cli({"check", "stage", name});
    CHECK(res.code == 0);
    CHECK(contains(res.out + res.err, "every property holds"));
  }
}
