// Several outputs through the pipeline (plugin API 5): a model that shares its regressors
// and prior across the outputs (the `linear` plugin, φᵀ ⊗ I) runs one workspace — ml tunes
// the joint evidence, which equals the sum of the single-output evidences, and eb's θ_k
// equal each output's own posterior at the joint η — and the truth applies per output.
#include <bayesid/error.hpp>
#include <bayesid/study.hpp>
#include <bayesid/testing.hpp>

#include "common.hpp"
#include "support.hpp"

using namespace stages_test;
using bayesid::Dataset;
namespace fs = std::filesystem;

namespace {

// y_k = A_k u + b_k + noise, three outputs of two inputs (a static map).
Dataset static_record(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "static-record";
  d.input_names = {"u1", "u2"};
  d.output_names = {"y1", "y2", "y3"};
  d.u.resize(N, 2);
  d.y.resize(N, 3);
  const double A[3][3] = {{1.0, -0.5, 0.2}, {0.3, 0.8, -1.0}, {-0.7, 0.1, 0.5}};
  for (Index t = 0; t < N; ++t) {
    d.u(t, 0) = normal(rng);
    d.u(t, 1) = normal(rng);
    for (Index k = 0; k < 3; ++k)
      d.y(t, k) = A[k][0] * d.u(t, 0) + A[k][1] * d.u(t, 1) + A[k][2] + 0.2 * normal(rng);
  }
  return d;
}

}  // namespace

TEST_CASE("linear | ml | eb on three outputs: one workspace, the joint evidence is the sum over outputs") {
  const Dataset data = static_record(300, 21);
  const nlohmann::json r = run("linear | ml | eb", data);
  CHECK(r["shared_outputs"].get<bool>());
  REQUIRE(r["outputs"].size() == 3);
  const auto m = model("linear");
  const bayesid::Prior prior = m->prior(data);
  const VectorXd eta = eta_of(r["outputs"][0], prior);
  const double sigma2 = r["outputs"][0]["sigma2"].get<double>();
  // σ² = the pooled least-squares variance of the three outputs.
  const bayesid::Stats joint = m->statistics(data, bayesid::Model::all_outputs);
  CHECK(joint.outputs() == 3);
  CHECK(sigma2 == doctest::Approx(bayesid::least_squares(joint).sigma2).epsilon(1e-12));
  double sum = 0.0;
  for (Index k = 0; k < 3; ++k) {
    const nlohmann::json& c = r["outputs"][static_cast<std::size_t>(k)];
    CAPTURE(k);
    CHECK(c["output"] == data.output_names[static_cast<std::size_t>(k)]);
    CHECK_FALSE(c.contains("g"));       // a static map: no impulse response
    CHECK_FALSE(c.contains("evidence"));  // the joint one is at the top level
    CHECK(eta_of(c, prior) == eta);       // one η for every output
    const bayesid::Stats sk = m->statistics(data, k);
    bayesid::MarginalLikelihood ml(sk, prior);
    sum += ml.evaluate(eta, sigma2, false).value;
    // θ_k is output k's own posterior mean at the joint η, with its standard deviations.
    const bayesid::Posterior post = ml.posterior(eta, sigma2, true);
    const VectorXd theta = vec(c["theta"]);
    REQUIRE(theta.size() == 3);
    CHECK((theta - post.mean).norm() <= 1e-9 * post.mean.norm());
    CHECK((vec(c["theta_std"]) - post.covariance.diagonal().cwiseSqrt()).norm() <= 1e-9);
  }
  CHECK(r["evidence"].get<double>() == doctest::Approx(sum).epsilon(1e-10));
  // ml's optimum is the joint one: the joint evidence does not decrease along λ.
  bayesid::MarginalLikelihood ml(joint, prior);
  const double at = ml.evaluate(eta, sigma2, false).value;
  for (double f : {0.8, 1.25}) CHECK(ml.evaluate(eta * f, sigma2, false).value >= at - 1e-9 * std::abs(at));
  // The shared run's θ_k are those of fitting each output alone at the same η and σ².
  for (Index k = 0; k < 3; ++k) {
    Dataset one = data;
    one.y = data.y.col(k);
    one.output_names = {data.output_names[static_cast<std::size_t>(k)]};
    bayesid::RunOptions o;
    const nlohmann::json rk = run(fmt::format("linear | fixed(lambda={}, sigma2={}) | eb", num(eta(0)), num(sigma2)), one, o);
    CHECK((vec(rk["theta"]) - vec(r["outputs"][static_cast<std::size_t>(k)]["theta"])).norm() <= 1e-9);
  }
}

TEST_CASE("shared outputs: stages that need the rows of one output say so, a static map refuses a truth") {
  const Dataset data = static_record(100, 22);
  try {
    (void)run("linear | ls", data);
    FAIL("expected a DataError");
  } catch (const bayesid::DataError& e) {
    CHECK(contains(e.what(), "it shares its regressors across them"));
  }
  bayesid::RunOptions o;
  o.truth = MatrixXd::Ones(5, 2);
  try {
    (void)run("linear | ml | eb", data, o);
    FAIL("expected a DataError");
  } catch (const bayesid::DataError& e) {
    CHECK(contains(e.what(), "this model has no impulse response"));
  }
}

TEST_CASE("--truth with several outputs: one block of columns per output, or the first output's") {
  // y1 = g1 * u + e, y2 = g2 * u + e: both outputs get a fit against their own truth.
  const VectorXd g1 = damped(10, 0.7), g2 = damped(10, 0.5, -2.0);
  const Dataset a = fir_record(g1, 400, 0.05, 23), b = fir_record(g2, 400, 0.05, 23);
  Dataset d = a;
  d.y.resize(a.samples(), 2);
  d.y.col(0) = a.y.col(0);
  d.y.col(1) = b.y.col(0);  // the same input (same seed) through g2
  REQUIRE((a.u - b.u).norm() == 0.0);
  d.output_names = {"y1", "y2"};
  bayesid::RunOptions o;
  o.truth.resize(10, 2);
  o.truth << g1, g2;
  const nlohmann::json r = run("fir(n=10, kernel=tc) | ml | eb", d, o);
  REQUIRE(r["outputs"].size() == 2);
  for (std::size_t k = 0; k < 2; ++k) {
    CAPTURE(k);
    REQUIRE(r["outputs"][k].contains("fit"));
    CHECK(r["outputs"][k]["fit"].get<double>() > 90.0);
  }
  // The metric scores each output against its block.
  auto& registry = bayesid::Registry::instance();
  const auto fit = registry.create<bayesid::Metric>(*registry.bind_text("fit", bayesid::Kind::metric));
  const bayesid::MetricInput in{r, d, o.truth, 0};
  CHECK(fit->score(in) == doctest::Approx(0.5 * (r["outputs"][0]["fit"].get<double>() +
                                                  r["outputs"][1]["fit"].get<double>())));
  // One block: the first output's only (as before API 5).
  o.truth = g1;
  const nlohmann::json r1 = run("fir(n=10, kernel=tc) | ml | eb", d, o);
  CHECK(r1["outputs"][0].contains("fit"));
  CHECK_FALSE(r1["outputs"][1].contains("fit"));
  o.truth = MatrixXd::Ones(10, 3);
  CHECK_THROWS_AS((void)run("fir(n=10, kernel=tc) | ml | eb", d, o), bayesid::DataError);
}

TEST_CASE("bayesid fit runs the shared path from a spec string") {
  const fs::path dir = bayesid::test::temp_dir("shared-fit");
  const Dataset data = static_record(200, 24);
  std::string csv = "u1,u2,y1,y2,y3\n";
  for (Index t = 0; t < data.samples(); ++t)
    csv += fmt::format("{},{},{},{},{}\n", num(data.u(t, 0)), num(data.u(t, 1)), num(data.y(t, 0)), num(data.y(t, 1)),
                       num(data.y(t, 2)));
  bayesid::test::write_file(dir / "d.csv", csv);
  const auto res = bayesid::test::run_cli({"fit", "--spec", "linear | ml | eb", "--data", (dir / "d.csv").string(),
                                           "--input", "u1,u2", "--output", "y1,y2,y3", "--out",
                                           (dir / "r.json").string()});
  CAPTURE(res.err);
  REQUIRE(res.code == 0);
  const nlohmann::json r = nlohmann::json::parse(bayesid::test::read_file(dir / "r.json"));
  CHECK(r["shared_outputs"].get<bool>());
  CHECK(r["outputs"].size() == 3);
  CHECK(r["spec"].get<std::string>().find("linear(bias=true, kernel=diag)") == 0);
}

namespace {

// A toy model with one θ for every output (Model::stacks_outputs, API 9): output k's rows are
// [u1, (k + 1)·u2], y_k = Φ_kθ + e_k. The SDK's defaults build its statistics and rows.
class StackedToy : public bayesid::Model {
 public:
  Index dim(const Dataset&) const override { return 2; }
  Index min_samples(const Dataset&) const override { return 1; }
  bayesid::Regression regression(const Dataset& d, Index output) const override {
    MatrixXd phi(d.samples(), 2);
    phi.col(0) = d.u.col(0);
    phi.col(1) = static_cast<double>(output + 1) * d.u.col(1);
    return {std::move(phi), d.y.col(output)};
  }
  bool stacks_outputs(const Dataset&) const override { return true; }
  bayesid::Prior prior(const Dataset&) const override { return {}; }
  VectorXd predict(const VectorXd& theta, const Dataset& d, Index output) const override {
    return regression(d, output).phi * theta;
  }
  VectorXd simulate(const VectorXd& theta, const Dataset& d, Index output) const override {
    return predict(theta, d, output);
  }
};

}  // namespace

TEST_CASE("a model that stacks its outputs: the default statistics and the workspace's rows are the stacked ones") {
  const Dataset data = static_record(50, 23);
  auto toy = std::make_shared<const StackedToy>();
  MatrixXd A(150, 2);
  VectorXd y(150);
  for (Index k = 0; k < 3; ++k) {
    A.middleRows(50 * k, 50) = toy->regression(data, k).phi;
    y.segment(50 * k, 50) = data.y.col(k);
  }
  const bayesid::Stats s = toy->statistics(data, bayesid::Model::all_outputs);
  CHECK(s.outputs() == 1);
  CHECK(s.n == 150.0);
  CHECK((s.R - A.transpose() * A).norm() <= 1e-12 * s.R.norm());
  CHECK((s.r - A.transpose() * y).norm() <= 1e-12 * s.r.norm());
  CHECK(s.yy == doctest::Approx(y.squaredNorm()).epsilon(1e-14));
  // One output at a time is still that output's own statistics.
  CHECK(toy->statistics(data, 1).n == 50.0);
  bayesid::Workspace ws(data, bayesid::Model::all_outputs, 0);
  ws.set_model(toy);
  const bayesid::Regression& rows = ws.regression();
  CHECK(rows.phi == A);
  CHECK(rows.y == y);
  CHECK(ws.stats().R == s.R);
  // bayesid check model's conformance run agrees, and catches statistics that are one output's.
  CHECK(bayesid::testing::check_model(*toy, data).empty());
  struct OneOutputOnly final : StackedToy {
    bayesid::Stats statistics(const Dataset& d, Index output) const override {
      return StackedToy::statistics(d, output == bayesid::Model::all_outputs ? 0 : output);
    }
  };
  const auto violations = bayesid::testing::check_model(OneOutputOnly{}, data);
  REQUIRE(!violations.empty());
  CHECK(violations.front().property == "stacks_outputs");
}
