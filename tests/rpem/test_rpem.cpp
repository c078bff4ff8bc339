// The recursive prediction-error method `rpem` (plugins/rpem): with nf = 0 the recursion
// is RLS with forgetting, equal to the weighted, p0-regularised batch least squares; on a
// simulated OE system it converges to the true parameters (fixed order, γ = 1) and agrees
// with the batch pem; BIC picks the true order of a clear case and the oracle has the best
// fit; a stream pushed sample by sample equals one push; bad input.
#include <doctest/doctest.h>

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "oe/rational.hpp"
#include "pipeline_support.hpp"
#include "support.hpp"

namespace {

using bayesid::Dataset;
using bayesid::test::spec_error;
using bayesid::test::json_vector;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// B = q⁻¹ + 0.5q⁻², F = 1 − 1.5q⁻¹ + 0.7q⁻² (poles 0.75 ± 0.37i), as test_pem's.
const VectorXd b0 = (VectorXd(2) << 1.0, 0.5).finished();
const VectorXd f0 = (VectorXd(2) << -1.5, 0.7).finished();

// u white, y = B/F u + noise·e.
Dataset record(const VectorXd& b, const VectorXd& f, Index n, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "<test>";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(n, 1);
  for (Index t = 0; t < n; ++t) d.u(t, 0) = normal(rng);
  VectorXd y(n);
  bayesid::oe::filter(b, f, 1, d.u.col(0), y);
  for (Index t = 0; t < n; ++t) y(t) += noise * normal(rng);
  d.y = y;
  return d;
}

nlohmann::json run(const std::string& spec, const Dataset& d, const MatrixXd& g = {}) {
  const auto p = bayesid::Pipeline::build(spec, bayesid::Registry::instance(), bayesid::Pipeline::shape());
  bayesid::RunOptions options;
  options.truth = g;
  return p.run(d, options).to_json();
}

}  // namespace

TEST_CASE("rpem with nf = 0 is RLS with forgetting: the weighted, p0-regularised batch least squares") {
  // FIR data (F = 1): φ(t) = [u(t−1) … u(t−4)], P(t)⁻¹ = γ^t/p0 I + Σ γ^{t−s} φφᵀ exactly.
  const VectorXd b = (VectorXd(4) << 0.9, -0.4, 0.25, 0.1).finished();
  Dataset d = record(b, VectorXd(0), 400, 0.3, 3);
  // Unit RMS: the pipeline's normalisation (a power of two near the RMS) is then 1, so
  // the stage sees exactly these numbers (p0 is in the stage's units).
  d.u /= std::sqrt(d.u.squaredNorm() / 400.0);
  d.y /= std::sqrt(d.y.squaredNorm() / 400.0);
  const double gamma = 0.99, p0 = 10.0;
  const auto r = run(fmt::format("oe(nb=4, nf=0) | rpem(forget={}, p0={}, init=100, every=50)", gamma, p0), d);
  REQUIRE(r["diagnostics"]["scaling"]["output"].get<double>() == 1.0);  // see record(): no rescaling
  REQUIRE(r["diagnostics"]["scaling"]["inputs"][0].get<double>() == 1.0);
  const Index n = d.samples();
  MatrixXd A = std::pow(gamma, static_cast<double>(n)) / p0 * MatrixXd::Identity(4, 4);
  VectorXd rhs = VectorXd::Zero(4);
  for (Index t = 0; t < n; ++t) {
    VectorXd phi(4);
    for (Index j = 0; j < 4; ++j) phi(j) = t - 1 - j >= 0 ? d.u(t - 1 - j, 0) : 0.0;
    const double w = std::pow(gamma, static_cast<double>(n - 1 - t));
    A += w * phi * phi.transpose();
    rhs += w * phi * d.y(t, 0);
  }
  const VectorXd ref = A.ldlt().solve(rhs);
  const VectorXd theta = json_vector(r["theta"]);
  CHECK((theta - ref).norm() <= 1e-9 * ref.norm());
  CHECK(r["updates"].size() == 7);  // k = 100, 150, …, 400
  CHECK(r["updates"][0]["k"] == 100);
}

TEST_CASE("rpem converges to the true parameters of a simulated OE system (fixed order, γ = 1) and to pem's") {
  const Dataset d = record(b0, f0, 4000, 0.2, 7);
  const auto r = run("oe(nb=2, nf=2) | rpem(forget=1)", d);
  const VectorXd theta = json_vector(r["theta"]);  // in the user's units
  VectorXd truth(4);
  truth << b0, f0;
  CAPTURE(theta.transpose());
  CHECK((theta - truth).cwiseAbs().maxCoeff() < 0.02);
  const auto p = run("oe(nb=2, nf=2) | pem", d);
  CHECK((theta - json_vector(p["theta"])).cwiseAbs().maxCoeff() < 0.02);
  // The fit of the impulse response along the updates rises to near 100.
  const auto r2 = run("oe(nb=2, nf=2) | rpem(forget=1)", d, bayesid::oe::impulse(b0, f0, 1, 50));
  const auto& ups = r2["updates"];
  CHECK(ups.front()["fit"].get<double>() < ups.back()["fit"].get<double>());
  CHECK(ups.back()["fit"].get<double>() > 97);
}

TEST_CASE("rpem order selection: BIC picks the true order of a clear case, the oracle the best fit") {
  const Dataset d = record(b0, f0, 3000, 0.1, 13);
  const MatrixXd g = bayesid::oe::impulse(b0, f0, 1, 60);
  const auto bic = run("oe(orders=[1, 5]) | rpem(select=bic)", d, g);
  CHECK(bic["order"]["nb"] == 2);
  CHECK(bic["updates"].back()["order"]["nb"] == 2);
  CHECK(bic["fit"].get<double>() > 95);
  const auto oracle = run("oe(orders=[1, 5]) | rpem(select=oracle)", d, g);
  // The oracle's fit is at least the BIC choice's at every update.
  const auto &a = oracle["updates"], &b = bic["updates"];
  REQUIRE(a.size() == b.size());
  for (std::size_t i = 0; i < a.size(); ++i) CHECK(a[i]["fit"].get<double>() >= b[i]["fit"].get<double>() - 1e-12);
  CHECK(oracle["rpem"]["select"] == "oracle");
  CHECK(oracle["rpem"]["cumulative_seconds"].get<double>() > 0);
}

TEST_CASE("rpem streams: sample by sample equals one push, a time-varying truth is used at each k") {
  const Dataset d = record(b0, f0, 700, 0.1, 17);
  const auto p = bayesid::Pipeline::build("oe(orders=[1, 3]) | rpem(select=bic, forget=0.99)", bayesid::Registry::instance());
  bayesid::RunOptions o;
  const MatrixXd g1 = bayesid::oe::impulse(b0, f0, 1, 40), g2 = 0.5 * g1;
  o.truths = {{1, g1}, {501, g2}};
  bayesid::PipelineStream whole(p, d.slice(0, 0), o), rows(p, d.slice(0, 0), o);
  const auto all = whole.push(d);
  std::vector<nlohmann::json> one;
  for (Index t = 0; t < d.samples(); ++t)
    for (auto& u : rows.push(d.slice(t, 1))) one.push_back(u);
  REQUIRE(all.size() == one.size());
  REQUIRE(all.size() == 41);  // k = 300, 310, …, 700
  for (std::size_t i = 0; i < all.size(); ++i) {
    CHECK(all[i]["k"] == one[i]["k"]);
    CHECK(all[i]["fit"].get<double>() == one[i]["fit"].get<double>());
  }
  // After k = 501 the truth is halved: the same estimate fits it far worse.
  CHECK(all[20]["k"] == 500);
  CHECK(all[21]["fit"].get<double>() < all[20]["fit"].get<double>() - 20);
  const nlohmann::json r = whole.finish().to_json();
  CHECK(r["updates"].size() == 41);
  CHECK(r["rpem"]["partial_last_chunk"] == false);
}

TEST_CASE("rpem: bad input") {
  CHECK(spec_error("fir(n=10) | rpem").find("oe") != std::string::npos);
  CHECK(spec_error("oe(orders=[1, 3]) | rpem").find("select") != std::string::npos);
  CHECK(spec_error("oe(nb=2, nf=2) | rpem(forget=0)").find("forget") != std::string::npos);
  CHECK(spec_error("oe(nb=2, nf=2) | rpem(forget=1.5)").find("forget") != std::string::npos);
  CHECK(spec_error("oe(nb=2, nf=2) | rpem(every=0)").find("every") != std::string::npos);
  const Dataset d = record(b0, f0, 400, 0.1, 19);
  CHECK_THROWS_AS(run("oe(orders=[1, 3]) | rpem(select=oracle)", d), bayesid::UsageError);
  Dataset bad = d;
  bad.y(123, 0) = std::nan("");
  CHECK_THROWS_AS(run("oe(nb=2, nf=2) | rpem", bad), bayesid::DataError);
}
