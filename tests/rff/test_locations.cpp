// Derivative-free input locations of `rff` (thesis §6.4, eq. 6.57–6.60: locations=fva|fsf):
// FVA's features against the recursions of the filters (6.58) they truncate, FSF's start
// against FVA's, ∂Stats/∂h and the evidence's gradient through the filter coefficients
// against central differences, rls at η against eb's posterior (rows with M lags of
// history), NP-ML-FVA and NP-ML-FSF from one spec string through the CLI, the thesis's
// relation "NP-ML far worse than NP-ML-FVA right after the switch to XZ" on a short version of
// §6.5's protocol, and the bad inputs.
#include <fmt/format.h>

#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <doctest/doctest.h>
#include <nlohmann/json.hpp>
#include <random>
#include <tuple>

#include "pipeline_support.hpp"
#include "rows_check.hpp"
#include "support.hpp"

using bayesid::Dataset;
using bayesid::Model;
using bayesid::Stats;
using bayesid::test::json_vector;
using bayesid::test::make_model;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
namespace fs = std::filesystem;

namespace {

auto& registry() { return bayesid::Registry::instance(); }

// Two joints moving smoothly with a little measurement noise; outputs a smooth function of
// position, velocity and acceleration (an inverse-dynamics-like map).
Dataset joints(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "joints";
  d.input_names = {"q1", "q2"};
  d.output_names = {"y1", "y2"};
  d.u.resize(N, 2);
  d.y.resize(N, 2);
  const double h = 0.05;
  for (Index s = 0; s < N; ++s) {
    const double t = h * static_cast<double>(s);
    const double q1 = 0.6 * std::sin(1.3 * t) + 0.2, q2 = 0.4 * std::cos(0.9 * t + 0.5);
    const double dq1 = 0.6 * 1.3 * std::cos(1.3 * t), ddq2 = -0.4 * 0.81 * std::cos(0.9 * t + 0.5);
    d.u(s, 0) = q1 + 1e-3 * normal(rng);
    d.u(s, 1) = q2 + 1e-3 * normal(rng);
    d.y(s, 0) = std::sin(q1) + 0.5 * dq1 + 0.02 * normal(rng);
    d.y(s, 1) = q1 * q2 + 0.3 * ddq2 + 0.02 * normal(rng);
  }
  return d;
}

// η ± h e_j for a central difference in coordinate j, and h.
std::tuple<VectorXd, VectorXd, double> step(const VectorXd& eta, Index j) {
  const double h = 1e-6 * std::max(1.0, std::abs(eta(j)));
  VectorXd up = eta, down = eta;
  up(j) += h;
  down(j) -= h;
  return {up, down, h};
}

double rel(double a, double b) { return std::abs(a - b) / std::max({std::abs(a), std::abs(b), 1e-300}); }

// The prior's start moved: λ = 0.8, τ as given, each filter coefficient by 10–20%.
VectorXd off_start(const bayesid::Prior& prior) {
  VectorXd eta = prior.initial();
  eta(0) = 0.8;
  for (Index j = 2; j < eta.size(); ++j) eta(j) *= 1.0 + 0.1 * static_cast<double>(j % 3);
  return eta;
}

std::string csv_of(const Dataset& d, const std::vector<Index>& inputs) {
  std::string csv;
  for (const Index i : inputs) csv += d.input_names[static_cast<std::size_t>(i)] + ",";
  for (std::size_t k = 0; k < d.output_names.size(); ++k) csv += d.output_names[k] + (k + 1 < d.output_names.size() ? "," : "\n");
  for (Index t = 0; t < d.samples(); ++t) {
    for (const Index i : inputs) csv += fmt::format("{:.17g},", d.u(t, i));
    for (Index k = 0; k < d.outputs(); ++k) csv += fmt::format("{:.17g}{}", d.y(t, k), k + 1 < d.outputs() ? "," : "\n");
  }
  return csv;
}

}  // namespace

TEST_CASE("FVA's input locations are the filters α1(z − 1)/(z − β1) and α2(z − 2 + z⁻¹)/(z − β2) of q (eq. 6.58)") {
  // With 80 lags and β ≤ 0.6 the truncated tail is below 0.6^78 ≈ 5e-18 of the filters' output.
  const Dataset data = joints(200, 1);
  const auto m = make_model("rff(d=7, seed=4, tau=2, locations=fva, lags=80)");
  const bayesid::Prior prior = m->prior(data);
  REQUIRE(prior.hyper_count() == 6);
  const std::vector<std::string> names = {"lambda", "tau", "alpha1", "beta1", "alpha2", "beta2"};
  for (std::size_t i = 0; i < names.size(); ++i) CHECK(prior.hyperparameters()[i].name == names[i]);
  CHECK(m->history(data) == 80);
  VectorXd eta(6);
  const double a1 = 3.0, b1 = 0.6, a2 = 7.0, b2 = 0.35, tau = 1.7;
  eta << 1.0, tau, a1, b1, a2, b2;
  // Φ at η from the statistics with Y = I (r = Φᵀ), as rls reads its rows.
  Dataset unit = data;
  unit.y = MatrixXd::Identity(data.samples(), data.samples());
  unit.output_names.clear();
  for (Index k = 0; k < data.samples(); ++k) unit.output_names.push_back(fmt::format("e{}", k + 1));
  const Stats s = m->statistics_at(unit, Model::all_outputs, eta, nullptr);
  MatrixXd phit(s.dim(), data.samples());
  phit.col(0) = s.r;
  phit.rightCols(data.samples() - 1) = s.r_more;
  // The reference: the recursions, started at rest (q held at q(1) before the record).
  const Index N = data.samples(), n = 2;
  MatrixXd x(N, 3 * n);
  for (Index j = 0; j < n; ++j) {
    double v = 0.0, a = 0.0;
    for (Index t = 0; t < N; ++t) {
      const double q0 = data.u(t, j), q1 = data.u(std::max<Index>(t - 1, 0), j), q2 = data.u(std::max<Index>(t - 2, 0), j);
      v = b1 * v + a1 * (q0 - q1);
      a = b2 * a + a2 * (q0 - 2 * q1 + q2);
      x(t, j) = q0;
      x(t, n + j) = v;
      x(t, 2 * n + j) = a;
    }
  }
  // ω ~ N(0, I_{3n}) from the seed, in the order rff draws them (row j: ω_j).
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal;
  MatrixXd omega(7, 3 * n);
  for (Index j = 0; j < 7; ++j)
    for (Index i = 0; i < 3 * n; ++i) omega(j, i) = normal(rng);
  const MatrixXd angles = x * omega.transpose() / tau;
  MatrixXd phi(N, 14);
  phi << angles.array().cos().matrix(), angles.array().sin().matrix();
  phi /= std::sqrt(7.0);
  CHECK((phit.transpose() - phi).cwiseAbs().maxCoeff() <= 1e-12);
}

TEST_CASE("FSF starts where FVA starts (k = 3), and its first feature is the position") {
  const Dataset data = joints(120, 2);
  const auto fva = make_model("rff(d=9, seed=5, locations=fva, lags=6, ts=0.05)");
  const auto fsf = make_model("rff(d=9, seed=5, locations=fsf, lags=6, ts=0.05)");
  const bayesid::Prior pf = fsf->prior(data);
  REQUIRE(pf.hyper_count() == 2 + 2 * 7);
  CHECK(pf.hyperparameters()[2].name == "r2_0");
  CHECK(pf.hyperparameters()[2 + 7 + 6].name == "r3_6");
  // r2_0 = (1 − β0)/ts: the velocity-like feature starts in rad/s at low frequency.
  CHECK(pf.initial()(2) == doctest::Approx(0.5 / 0.05));
  CHECK(pf.initial()(9) == doctest::Approx(0.5 / 0.0025));
  const MatrixXd a = fva->regression(data, 0).phi, b = fsf->regression(data, 0).phi;
  CHECK((a - b).cwiseAbs().maxCoeff() <= 1e-12);
  // k = 2 keeps q and the velocity-like feature: 2·2 location coordinates, 7 coefficients.
  const auto k2 = make_model("rff(d=9, seed=5, locations=fsf, lags=6, features=2, ts=0.05)");
  CHECK(k2->prior(data).hyper_count() == 2 + 7);
  // k = 4: the features of order ≥ 3 start at zero (a jerk in units of ts³ would swamp the
  // kernel's distances): rows 2 and 3 as for k = 3, row 4 off.
  const auto k4 = make_model("rff(d=9, seed=5, locations=fsf, lags=6, features=4, ts=0.05)");
  const bayesid::Prior p4 = k4->prior(data);
  REQUIRE(p4.hyper_count() == 2 + 3 * 7);
  CHECK(p4.hyperparameters()[2 + 14].name == "r4_0");
  CHECK((p4.initial().segment(2, 14) - pf.initial().segment(2, 14)).cwiseAbs().maxCoeff() == 0.0);
  CHECK(p4.initial().tail(7).cwiseAbs().maxCoeff() == 0.0);
}

TEST_CASE("∂Stats/∂h of every location hyperparameter and the evidence's gradient against central differences") {
  const Dataset data = joints(90, 3);
  for (const std::string spec : {"rff(d=6, seed=2, tau=1.5, locations=fva, lags=5, ts=0.1)",
                                 "rff(d=6, seed=2, tau=1.5, locations=fsf, lags=3, features=3, ts=0.1, bias=true)"}) {
    CAPTURE(spec);
    const auto m = make_model(spec);
    const bayesid::Prior prior = m->prior(data);
    const VectorXd eta = off_start(prior);
    std::vector<Stats> dirs;
    const Stats s = m->statistics_at(data, Model::all_outputs, eta, &dirs);
    REQUIRE(static_cast<Index>(dirs.size()) == eta.size());
    CHECK(dirs[0].dim() == 0);
    for (Index j = 1; j < eta.size(); ++j) {
      CAPTURE(j);
      const auto [up, down, h] = step(eta, j);
      const Stats su = m->statistics_at(data, Model::all_outputs, up, nullptr);
      const Stats sd = m->statistics_at(data, Model::all_outputs, down, nullptr);
      const MatrixXd dR = (su.R - sd.R) / (2 * h);
      const VectorXd dr = (su.r - sd.r) / (2 * h);
      REQUIRE(dirs[static_cast<std::size_t>(j)].dim() == s.dim());
      CHECK((dirs[static_cast<std::size_t>(j)].R - dR).norm() <= 1e-6 * std::max(dR.norm(), 1e-9));
      CHECK((dirs[static_cast<std::size_t>(j)].r - dr).norm() <= 1e-6 * std::max(dr.norm(), 1e-9));
    }
    // The evidence's gradient (the core's direction terms) against differences of its value.
    const double sigma2 = 0.01;
    bayesid::MarginalLikelihood ml(s, prior);
    bayesid::Evidence ev;
    ml.evaluate(eta, sigma2, dirs, ev);
    const auto value = [&](const VectorXd& x) {
      const Stats sx = m->statistics_at(data, Model::all_outputs, x, nullptr);
      bayesid::MarginalLikelihood f(sx, prior);
      return f.evaluate(x, sigma2, false).value;
    };
    for (Index j = 0; j < eta.size(); ++j) {
      CAPTURE(j);
      const auto [up, down, h] = step(eta, j);
      const double fd = (value(up) - value(down)) / (2 * h);
      CHECK(std::abs(ev.d_eta(j) - fd) <= 1e-5 * std::max(1.0, std::abs(fd)));
    }
    CHECK(rel(ev.value, value(eta)) <= 1e-12);
  }
}

TEST_CASE("rows_at (plugin API 13): the evidence's gradient from the rows equals the one from ∂Stats/∂η_j, both paths") {
  const Dataset data = joints(90, 4);
  for (const std::string spec : {"rff(d=6, seed=2, tau=1.5)", "rff(d=6, seed=2, tau=1.5, locations=fva, lags=5, ts=0.1)",
                                 "rff(d=6, seed=2, tau=1.5, locations=fsf, lags=3, features=3, ts=0.1, bias=true)"}) {
    CAPTURE(spec);
    const auto m = make_model(spec);
    const bayesid::Prior prior = m->prior(data);
    const VectorXd eta = off_start(prior);
    for (const Index output : {Model::all_outputs, Index{1}}) {
      CAPTURE(output);
      const bayesid::RowDirections rows = bayesid::test::check_rows_match_stats(*m, data, output, prior, eta, 0.01);
      CHECK(rows.dphi[0].size() == 0);  // λ does not move Φ
      for (std::size_t j = 1; j < rows.dphi.size(); ++j) CHECK(rows.dphi[j].rows() == data.samples());
    }
  }
}

TEST_CASE("rls over derivative-free locations ends at eb's posterior mean (rows with M lags of history)") {
  const Dataset data = joints(260, 4);
  const std::string model = "rff(d=8, seed=3, locations=fva, lags=7, ts=0.05)";
  const std::string fixed = "fixed(lambda=0.5, tau=2, alpha1=9, beta1=0.4, alpha2=150, beta2=0.6, sigma2=0.001)";
  const nlohmann::json a = bayesid::Pipeline::build(model + " | " + fixed + " | rls", registry()).run(data).to_json();
  const nlohmann::json b = bayesid::Pipeline::build(model + " | " + fixed + " | eb", registry()).run(data).to_json();
  for (std::size_t k = 0; k < 2; ++k) {
    const VectorXd ta = json_vector(a["outputs"][k]["theta"]), tb = json_vector(b["outputs"][k]["theta"]);
    CHECK((ta - tb).norm() <= 1e-8 * tb.norm());
  }
}

TEST_CASE("NP-ML-FVA and NP-ML-FSF from one spec string through the CLI, and their bad inputs") {
  const fs::path dir = bayesid::test::temp_dir("rff-locations");
  const Dataset arm = bayesid::test::generate("arm(samples=200, seed=3)");
  REQUIRE(arm.input_names[0] == "q1");
  REQUIRE(arm.input_names[4] == "dq1");
  bayesid::test::write_file(dir / "arm.csv", csv_of(arm, {0, 1, 2, 3, 4}));
  const std::string data = (dir / "arm.csv").string(), out = (dir / "r.json").string();
  for (const char* spec : {"rff(d=10, tau=3, locations=fva, lags=5, ts=0.05) | ml | eb",
                           "rff(d=10, tau=3, locations=fsf, lags=3, features=2, ts=0.05) | ml(starts=1) | eb"}) {
    CAPTURE(spec);
    const auto res = bayesid::test::run_cli({"fit", "--spec", spec, "--data", data, "--input", "q1,q2,q3,q4", "--output",
                                             "fx,fy,fz,mx,my,mz", "--out", out});
    CAPTURE(res.err);
    REQUIRE(res.code == 0);
    const nlohmann::json r = nlohmann::json::parse(bayesid::test::read_file(dir / "r.json"));
    REQUIRE(r["outputs"].size() == 6);
    CHECK(r["shared_outputs"].get<bool>());
    const auto& hyper = r["outputs"][0]["hyperparameters"];
    CHECK(hyper.contains("tau"));
    CHECK((hyper.contains("beta2") || hyper.contains("r2_3")));
    CHECK(std::isfinite(r["evidence"].get<double>()));
  }
  struct Bad {
    const char* spec;
    const char* input;
    int code;
    const char* message;
  };
  const Bad bad[] = {
      {"rff(lags=5) | ml | eb", "q1,q2,q3,q4", 2, "lags= applies to locations=fva or locations=fsf"},
      {"rff(ts=0.05) | ml | eb", "q1,q2,q3,q4", 2, "ts= applies to"},
      {"rff(locations=fva, features=4) | ml | eb", "q1,q2,q3,q4", 2, "k = 3 features by definition"},
      {"rff(locations=fsf, features=1) | ml | eb", "q1,q2,q3,q4", 2, "features"},
      {"rff(locations=fsf, lags=0) | ml | eb", "q1,q2,q3,q4", 2, "lags"},
      {"rff(locations=fva, rbd=ls, robot='icub-right-arm') | ml | eb", "q1,q2,q3,q4", 2, "nonparametric model"},
      {"rff(locations=fva) | ml | eb", "q1,q2,q3,q4,dq1", 3, "input 'dq1' looks like a numerical derivative"},
      {"rff(rbd=mean, pi=per_output, robot='icub-right-arm') | ml | eb", "q1,q2,q3,q4", 2, "pi= applies to rbd=kernel"},
      {"rff(rbd=kernel, pi=both, robot='icub-right-arm') | ml | eb", "q1,q2,q3,q4", 2, "pi"},
  };
  for (const Bad& b : bad) {
    CAPTURE(b.spec);
    const auto res = bayesid::test::run_cli({"fit", "--spec", b.spec, "--data", data, "--input", b.input, "--output",
                                             "fx,fy,fz,mx,my,mz", "--out", out});
    CHECK(res.code == b.code);
    CHECK(res.err.find(b.message) != std::string::npos);
    CAPTURE(res.err);
  }
}

TEST_CASE("the thesis's §6.5 relation in small: right after the switch to XZ, NP-ML is far worse than NP-ML-FVA") {
  // η on the first 1000 XY samples, rls over 2000 XY samples, then 300 XZ samples; d = 50.
  Dataset xy = bayesid::test::generate("arm(samples=2000, trajectory=xy, seed=1)");
  const Dataset xz = bayesid::test::generate("arm(samples=300, trajectory=xz, seed=2)");
  REQUIRE(xy.input_names[11] == "ddq4");
  xy.u.conservativeResize(2300, Eigen::NoChange);
  xy.y.conservativeResize(2300, Eigen::NoChange);
  xy.u.bottomRows(300) = xz.u;
  xy.y.bottomRows(300) = xz.y;
  const auto columns = [](const Dataset& d, Index inputs) {
    Dataset out = d;
    out.u = MatrixXd(d.u.leftCols(inputs));
    out.input_names.resize(static_cast<std::size_t>(inputs));
    return out;
  };
  // Mean ε^F and ε^T (6.61, T = 25) over the first 300 − T XZ samples.
  const auto transient = [&](const std::string& spec, Index inputs) {
    const nlohmann::json r = bayesid::Pipeline::build(spec, registry()).run(columns(xy, inputs)).to_json();
    const auto eps = r["diagnostics"]["rls"]["epsilon"].get<std::vector<std::vector<double>>>();
    double f = 0, t = 0;
    for (std::size_t s = 1999; s < eps.size(); ++s) {
      f += (eps[s][0] + eps[s][1] + eps[s][2]) / 3;
      t += (eps[s][3] + eps[s][4] + eps[s][5]) / 3;
    }
    const double n = static_cast<double>(eps.size() - 1999);
    return std::pair{f / n, t / n};
  };
  const auto [np_f, np_t] = transient("rff(d=50, tau=3) | ml(samples=1000) | rls(horizon=25)", 12);
  const auto [fva_f, fva_t] = transient("rff(d=50, tau=3, locations=fva, ts=0.05) | ml(samples=1000) | rls(horizon=25)", 4);
  CAPTURE(np_f);
  CAPTURE(np_t);
  CAPTURE(fva_f);
  CAPTURE(fva_t);
  CHECK(np_f > 1.5 * fva_f);  // 4.9× here
  CHECK(np_t > 1.5 * fva_t);  // 2.5× here
}
