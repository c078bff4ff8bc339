// The semiparametric inverse-dynamics models of thesis §6.3.2 in plugins/rff: P (`rbd`), SP
// (`rff(rbd=mean)`), SP2 (`rff(rbd=ls)`), SPK (`rff(rbd=kernel)`). Proposition 6.3.1 as a
// relation (SPK → SP as γ → ∞; the evidences differ by p log γ² + log det(ΨᵀR⁻¹Ψ), eq. 6.48),
// SP2's π̂ against an independent least-squares solve, the evidence's π and τ gradients of SP
// against central differences, P on noise-free simulated data, every thesis label from one
// spec string through the CLI on a short `arm` record, and the one-line data errors.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/rbd/chain.hpp>
#include <bayesid/registry.hpp>
#include <doctest/doctest.h>
#include <nlohmann/json.hpp>
#include <algorithm>
#include <map>
#include <random>

#include "pipeline_support.hpp"
#include "rows_check.hpp"
#include "support.hpp"

using bayesid::Dataset;
using bayesid::Model;
using bayesid::Stats;
using bayesid::test::make_model;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
namespace fs = std::filesystem;

namespace {

Dataset arm_record(const std::string& spec) {
  Dataset d = bayesid::test::generate(spec);
  // Keep the measured state (q, dq, ddq: the first 12 columns of the 4-DOF arm).
  d.u = MatrixXd(d.u.leftCols(12));
  d.input_names.resize(12);
  return d;
}

// A pendulum about a horizontal axis: one joint, three base parameters (inertia, two first moments).
const char* kPendulum = R"(<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.3 0 0.05"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
</robot>)";

// N samples of the pendulum: torque = RBD + a smooth unmodelled part + noise.
Dataset pendulum(Index N, std::uint64_t seed, const fs::path& urdf) {
  const auto chain = bayesid::rbd::Chain::from_file(urdf);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "pendulum";
  d.input_names = {"q1", "dq1", "ddq1"};
  d.output_names = {"tau1"};
  d.u.resize(N, 3);
  d.y.resize(N, 1);
  for (Index s = 0; s < N; ++s) {
    VectorXd q(1), dq(1), ddq(1);
    q << 2.0 * unit(rng);
    dq << 2.0 * unit(rng);
    ddq << 2.0 * unit(rng);
    d.u.row(s) << q(0), dq(0), ddq(0);
    d.y(s, 0) = (chain.regressor(q, dq, ddq) * chain.standard())(0) + 0.3 * std::sin(2.0 * q(0)) * dq(0) +
                0.02 * normal(rng);
  }
  return d;
}

}  // namespace

TEST_CASE("Proposition 6.3.1: SPK's estimate tends to SP's as γ → ∞ (ρ, σ, τ fixed), the evidences differ by "
          "p log γ² + log det(ΨᵀR⁻¹Ψ) (6.47–6.48)") {
  const fs::path dir = bayesid::test::temp_dir("sp-prop");
  bayesid::test::write_file(dir / "p.urdf", kPendulum);
  const Dataset data = pendulum(80, 3, dir / "p.urdf");
  const std::string robot = fmt::format("urdf='{}', d=15, seed=2, tau=1.5", (dir / "p.urdf").string());
  const auto sp = make_model("rff(rbd=mean, " + robot + ")");
  const auto spk = make_model("rff(rbd=kernel, pi=per_output, " + robot + ")");
  const auto spk1 = make_model("rff(rbd=kernel, " + robot + ")");  // one π for every output: π integrated out
  const double rho2 = 0.7, tau = 1.5, sigma2 = 0.05;
  // The naive quantities of the proof: R = ρ²ΦΦᵀ + σ²I (N × N), π̂_WLS (6.45).
  const bayesid::Regression reg = sp->regression(data, 0);
  const MatrixXd& Phi = reg.phi;
  const MatrixXd& Psi = reg.psi;
  const Index N = data.samples(), p = Psi.cols(), c = Phi.cols();
  REQUIRE(p == 3);  // I_yy + m c_x², m c_x, m c_z (about the joint)
  REQUIRE(spk->dim(data) == p + c);
  const MatrixXd Rn = rho2 * Phi * Phi.transpose() + sigma2 * MatrixXd::Identity(N, N);
  const Eigen::LLT<MatrixXd> llt(Rn);
  const MatrixXd RiPsi = llt.solve(Psi);
  const MatrixXd G = Psi.transpose() * RiPsi;
  const VectorXd pi_wls = G.ldlt().solve(RiPsi.transpose() * reg.y);
  const double logdet_G = std::log(G.determinant());

  // SP at π̂_WLS: the profile optimum (zero π gradient), α̂ its posterior mean.
  const bayesid::Prior prior_sp = sp->prior(data);
  REQUIRE(prior_sp.hyper_count() == 2 + p);
  VectorXd eta_sp(2 + p);
  eta_sp << rho2, tau, pi_wls;
  const Stats s_sp = sp->statistics_at(data, 0, eta_sp, nullptr);
  bayesid::MarginalLikelihood f_sp(s_sp, prior_sp);
  const bayesid::Evidence e_sp = f_sp.evaluate(eta_sp, sigma2, true);
  CHECK(e_sp.d_eta.tail(p).norm() < 1e-6 * (1.0 + std::abs(e_sp.value)));
  const VectorXd alpha_sp = f_sp.posterior(eta_sp, sigma2, false).mean;

  const bayesid::Prior prior_k = spk->prior(data);
  REQUIRE(prior_k.hyper_count() == 3);  // rbd.lambda (γ²), lambda (ρ²), tau
  double last_pi = HUGE_VAL, last_alpha = HUGE_VAL, last_gap = HUGE_VAL;
  for (const double gamma2 : {1e2, 1e4, 1e6, 1e8}) {
    CAPTURE(gamma2);
    VectorXd eta(3);
    eta << gamma2, rho2, tau;
    const Stats s = spk->statistics_at(data, 0, eta, nullptr);
    bayesid::MarginalLikelihood f(s, prior_k);
    const VectorXd theta = f.posterior(eta, sigma2, false).mean;
    const double dpi = (theta.head(p) - pi_wls).norm() / pi_wls.norm();
    const double dalpha = (theta.tail(c) - alpha_sp).norm() / alpha_sp.norm();
    const double gap = std::abs(f.evaluate(eta, sigma2, false).value - e_sp.value - p * std::log(gamma2) - logdet_G);
    CHECK(dpi < last_pi);
    CHECK(dalpha < last_alpha);
    CHECK(gap < last_gap);
    last_pi = dpi;
    last_alpha = dalpha;
    last_gap = gap;
  }
  CHECK(last_pi < 1e-5);
  CHECK(last_alpha < 1e-5);
  CHECK(last_gap < 1e-5);

  // SPK with π in the prior's mean (pi=shared, Prior::add_mean_prior): on one output the same
  // model as θ = [π; α]. At π = E[π | Y] (the per-output posterior's π block) its value is that
  // evidence and its α the same posterior mean; as γ → ∞ it tends to SP in the same way.
  const bayesid::Prior prior_1 = spk1->prior(data);
  REQUIRE(prior_1.hyper_count() == 3 + p);  // rbd.lambda, lambda, tau, pi1..pip
  REQUIRE(prior_1.has_mean_prior());
  REQUIRE(spk1->dim(data) == c);
  last_gap = HUGE_VAL;
  for (const double gamma2 : {1.0, 1e2, 1e4, 1e6, 1e8}) {
    CAPTURE(gamma2);
    VectorXd eta(3);
    eta << gamma2, rho2, tau;
    const Stats s = spk->statistics_at(data, 0, eta, nullptr);
    bayesid::MarginalLikelihood f(s, prior_k);
    const VectorXd theta = f.posterior(eta, sigma2, false).mean;
    VectorXd eta_1(3 + p);
    eta_1 << gamma2, rho2, tau, theta.head(p);
    const Stats s1 = spk1->statistics_at(data, 0, eta_1, nullptr);
    bayesid::MarginalLikelihood f1(s1, prior_1);
    const bayesid::Evidence e1 = f1.evaluate(eta_1, sigma2, true);
    const double joint = f.evaluate(eta, sigma2, false).value;
    CHECK(std::abs(e1.value - joint) <= 1e-9 * std::abs(joint));
    CHECK(e1.d_eta.tail(p).norm() <= 1e-6 * (1.0 + std::abs(e1.value)));  // stationary in π there
    const VectorXd alpha_1 = f1.posterior(eta_1, sigma2, false).mean;
    CHECK((alpha_1 - theta.tail(c)).norm() <= 1e-8 * theta.tail(c).norm());
    const double gap = std::abs(e1.value - e_sp.value - p * std::log(gamma2) - logdet_G);
    if (gamma2 > 1.0) CHECK(gap < last_gap);
    last_gap = gap;
  }
  CHECK(last_gap < 1e-5);
}

TEST_CASE("SP2's π̂ is the least-squares estimate of the RBD model, and SP starts there") {
  const Dataset data = arm_record("arm(samples=120, seed=4)");
  const auto sp2 = make_model("rff(d=10, rbd=ls)");
  const auto sp = make_model("rff(d=10, rbd=mean)");
  // The reference: the stacked RBD regressor in base parameters, solved by Householder QR.
  const auto chain = bayesid::rbd::Chain::from_file(bayesid::rbd::robot_file("icub-right-arm"));
  const Index sensor = chain.link_index("r_upper_arm");
  const bayesid::rbd::BaseParameters base = bayesid::rbd::base_parameters(chain, sensor);
  const Index N = data.samples(), p = base.rank;
  MatrixXd W(6 * N, p);
  VectorXd y(6 * N);
  for (Index s = 0; s < N; ++s) {
    const VectorXd q = data.u.row(s).segment(0, 4).transpose(), dq = data.u.row(s).segment(4, 4).transpose(),
                   ddq = data.u.row(s).segment(8, 4).transpose();
    W.middleRows(6 * s, 6) = base.columns(chain.sensor_regressor(sensor, q, dq, ddq));
    y.segment(6 * s, 6) = data.y.row(s).transpose();
  }
  const VectorXd pi_ref = W.colPivHouseholderQr().solve(y);
  const bayesid::Prior prior = sp2->prior(data);
  REQUIRE(prior.mean_dim() == p);
  VectorXd beta;
  prior.mean(prior.initial(), beta, nullptr);
  CHECK((W * beta - W * pi_ref).norm() <= 1e-8 * (W * pi_ref).norm());
  CHECK((beta - pi_ref).norm() <= 1e-6 * pi_ref.norm());
  // SP2 does not tune π; SP has it among the hyperparameters, starting at the same π̂.
  CHECK(prior.hyper_count() == 2);
  const bayesid::Prior prior_sp = sp->prior(data);
  REQUIRE(prior_sp.hyper_count() == 2 + p);
  CHECK((prior_sp.initial().tail(p) - pi_ref).norm() <= 1e-6 * pi_ref.norm());
  // The mean regressors of output k are rows k of the stacked regressor.
  const Stats st = sp2->statistics(data, Model::all_outputs);
  REQUIRE(st.outputs() == 6);
  REQUIRE(st.mean_dim() == p);
  MatrixXd W0(N, p);
  for (Index s = 0; s < N; ++s) W0.row(s) = W.row(6 * s);
  CHECK((st.mean_gram.leftCols(p) - W0.transpose() * W0).norm() <= 1e-9 * (W0.transpose() * W0).norm());
}

TEST_CASE("SP's evidence: the gradient with respect to π and τ against central differences (six outputs)") {
  const Dataset data = arm_record("arm(samples=60, seed=5)");
  const auto sp = make_model("rff(d=8, rbd=mean, tau=2)");
  const bayesid::Prior prior = sp->prior(data);
  const Index h = prior.hyper_count();
  VectorXd eta = prior.initial();
  eta(0) = 0.5;
  eta(1) = 2.5;
  for (Index j = 2; j < h; ++j) eta(j) *= 1.0 + 0.05 * std::sin(static_cast<double>(j));  // off the LS point
  const double sigma2 = 0.3;
  const auto value = [&](const VectorXd& e) {
    const Stats s = sp->statistics_at(data, Model::all_outputs, e, nullptr);
    bayesid::MarginalLikelihood f(s, prior);
    return f.evaluate(e, sigma2, false).value;
  };
  std::vector<Stats> directions;
  const Stats s = sp->statistics_at(data, Model::all_outputs, eta, &directions);
  REQUIRE(directions.size() == static_cast<std::size_t>(h));
  CHECK(directions[1].dim() == s.dim());
  CHECK(directions[1].mean_cross.cols() == s.mean_cross.cols());
  bayesid::MarginalLikelihood f(s, prior);
  bayesid::Evidence e;
  f.evaluate(eta, sigma2, directions, e);
  for (Index j = 1; j < h; ++j) {
    CAPTURE(j);
    const double step = 1e-5 * std::max(1.0, std::abs(eta(j)));
    VectorXd a = eta, b = eta;
    a(j) += step;
    b(j) -= step;
    const double fd = (value(a) - value(b)) / (2.0 * step);
    CHECK(e.d_eta(j) == doctest::Approx(fd).epsilon(1e-5).scale(1e-3 * std::abs(e.value) * 1e-3));
  }
}

TEST_CASE("P on noise-free simulated arm data predicts the wrench of new states (base parameters)") {
  const auto chain = bayesid::rbd::Chain::from_file(bayesid::rbd::robot_file("icub-right-arm"));
  const Index sensor = chain.link_index("r_upper_arm");
  const VectorXd pi = chain.standard();
  const auto record = [&](Index N, std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    Dataset d;
    d.source = "noise-free";
    for (const char* pre : {"q", "dq", "ddq"})
      for (int j = 1; j <= 4; ++j) d.input_names.push_back(fmt::format("{}{}", pre, j));
    d.output_names = {"fx", "fy", "fz", "mx", "my", "mz"};
    d.u.resize(N, 12);
    d.y.resize(N, 6);
    for (Index s = 0; s < N; ++s) {
      for (Index i = 0; i < 12; ++i) d.u(s, i) = (i < 4 ? 1.5 : 2.0) * unit(rng);
      const VectorXd x = d.u.row(s).transpose();
      d.y.row(s) = (chain.sensor_regressor(sensor, x.segment(0, 4), x.segment(4, 4), x.segment(8, 4)) * pi).transpose();
    }
    return d;
  };
  const Dataset train = record(200, 1), test = record(50, 2);
  const auto p = make_model("rbd(robot='icub-right-arm')");
  for (Index k = 0; k < 6; ++k) {
    CAPTURE(k);
    // A vague prior (γ² = 1e4) and a tiny σ²: the posterior mean is least squares.
    const Stats s = p->statistics(train, k);
    const bayesid::Prior prior = p->prior(train);
    bayesid::MarginalLikelihood f(s, prior);
    const VectorXd theta = f.posterior(VectorXd::Constant(1, 1e4), 1e-6, false).mean;
    const VectorXd predicted = p->predict(theta, test, k);
    CHECK((predicted - test.y.col(k)).norm() <= 1e-6 * test.y.col(k).norm());
  }
  // One π for the six outputs (the stacked rows) fits them too; with a constant offset per
  // output (an F/T sensor's) only bias=true does, and it finds the offsets.
  const VectorXd offset = (VectorXd(6) << 0.7, -0.4, 0.2, 0.05, -0.03, 0.01).finished();
  Dataset shifted = train, shifted_test = test;
  shifted.y.rowwise() += offset.transpose();
  shifted_test.y.rowwise() += offset.transpose();
  const auto biased = make_model("rbd(robot='icub-right-arm', bias=true)");
  const Index p17 = p->dim(train);
  REQUIRE(biased->dim(train) == p17 + 6);
  CHECK(make_model("rbd(robot='icub-right-arm', pi=per_output, bias=true)")->dim(train) == p17 + 1);
  const bayesid::Regression r2 = biased->regression(train, 2);
  CHECK(r2.phi.col(p17 + 2).isOnes());
  CHECK(r2.phi.col(p17 + 1).isZero());
  const auto fit = [&](const std::string& spec, const Dataset& d) {
    return bayesid::test::json_vector(
        bayesid::Pipeline::build(spec + " | ls", bayesid::Registry::instance()).run(d).to_json()["outputs"][0]["theta"]);
  };
  const VectorXd shared = fit("rbd(robot='icub-right-arm')", train);
  const VectorXd with_bias = fit("rbd(robot='icub-right-arm', bias=true)", shifted);
  CHECK((with_bias.tail(6) - offset).norm() <= 1e-6 * offset.norm());
  const VectorXd without = fit("rbd(robot='icub-right-arm')", shifted);
  for (Index k = 0; k < 6; ++k) {
    CAPTURE(k);
    CHECK((p->predict(shared, test, k) - test.y.col(k)).norm() <= 1e-6 * test.y.col(k).norm());
    CHECK((biased->predict(with_bias, shifted_test, k) - shifted_test.y.col(k)).norm() <=
          1e-6 * shifted_test.y.col(k).norm());
  }
  double worst = 0;  // without the offsets' columns the shifted record is not fitted
  for (Index k = 0; k < 6; ++k)
    worst = std::max(worst, (p->predict(without, shifted_test, k) - shifted_test.y.col(k)).norm() /
                                shifted_test.y.col(k).norm());
  CHECK(worst > 1e-3);
}

TEST_CASE("every thesis label of §6.3 is one spec string through the CLI on a short arm record") {
  const fs::path dir = bayesid::test::temp_dir("sp-cli");
  const Dataset data = arm_record("arm(samples=150, seed=2)");
  std::string csv;
  for (std::size_t i = 0; i < data.input_names.size(); ++i) csv += data.input_names[i] + ",";
  csv += "fx,fy,fz,mx,my,mz\n";
  for (Index t = 0; t < data.samples(); ++t) {
    for (Index i = 0; i < data.inputs(); ++i) csv += fmt::format("{:.17g},", data.u(t, i));
    for (Index i = 0; i < 6; ++i) csv += fmt::format("{:.17g}{}", data.y(t, i), i < 5 ? "," : "\n");
  }
  bayesid::test::write_file(dir / "arm.csv", csv);
  const std::string inputs = "q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4";
  struct Label {
    const char* name;
    const char* spec;
    bool shared;
  };
  const Label labels[] = {{"P", "rbd(robot='icub-right-arm') | ml | eb", true},
                          {"NP-ML", "rff(d=10, tau=3) | ml | eb", true},
                          {"SP-ML", "rff(d=10, tau=3, rbd=mean, robot='icub-right-arm') | ml | eb", true},
                          {"SP2-ML", "rff(d=10, tau=3, rbd=ls, robot='icub-right-arm') | ml | eb", true},
                          {"SPK-ML", "rff(d=10, tau=3, rbd=kernel, robot='icub-right-arm') | ml | eb", true},
                          {"SPK-ML per output", "rff(d=10, tau=3, rbd=kernel, pi=per_output, robot='icub-right-arm') | ml | eb",
                           false}};
  std::map<std::string, double> evidence;
  for (const Label& label : labels) {
    CAPTURE(label.name);
    const auto res = bayesid::test::run_cli({"fit", "--spec", label.spec, "--data", (dir / "arm.csv").string(),
                                             "--input", inputs, "--output", "fx,fy,fz,mx,my,mz", "--out",
                                             (dir / "r.json").string()});
    CAPTURE(res.err);
    REQUIRE(res.code == 0);
    const nlohmann::json r = nlohmann::json::parse(bayesid::test::read_file(dir / "r.json"));
    REQUIRE(r["outputs"].size() == 6);
    CHECK(r.value("shared_outputs", false) == label.shared);
    for (const auto& channel : r["outputs"]) {
      CHECK(channel["sigma2"].get<double>() > 0.0);
      CHECK(channel.contains("theta"));
    }
    if (label.shared) evidence[label.name] = r["evidence"].get<double>();
  }
  // SP2 is SP with π held at π̂_LS, where SP's search starts: SP's optimum is no worse.
  CHECK(evidence["SP-ML"] <= evidence["SP2-ML"] + 1e-9 * std::abs(evidence["SP2-ML"]));
}

TEST_CASE("ml profiles SP's and SPK's π out (eq. 6.45–6.46): the joint optimum's evidence and π, with the optimiser "
          "over (ρ², τ[, γ²]) alone") {
  const Dataset data = arm_record("arm(samples=200, seed=3)");
  for (const std::string model : {"rff(d=10, tau=3, rbd=mean, robot='icub-right-arm')",
                                  "rff(d=10, tau=3, rbd=kernel, robot='icub-right-arm')"}) {
    CAPTURE(model);
    const auto run = [&](const std::string& ml) {
      return bayesid::Pipeline::build(model + " | " + ml + " | eb", bayesid::Registry::instance()).run(data).to_json();
    };
    const nlohmann::json profiled = run("ml"), joint = run("ml(profile=false)");
    const nlohmann::json& pd = profiled["diagnostics"]["ml"];
    CHECK(pd["profiled"].get<int>() == 17);  // the arm's sensor sees 17 base parameters
    CHECK(joint["diagnostics"]["ml"]["profiled"].get<int>() == 0);
    // A run's start lists the coordinates the optimiser sees: no π.
    const std::size_t others = model.find("kernel") != std::string::npos ? 3 : 2;  // ρ², τ (, γ²)
    CHECK(pd["runs"][0]["start"].size() == others);
    // The same optimum: the profile's minimum is the joint one's (the joint search stops a little
    // above it), and π agrees.
    const double ep = profiled["evidence"].get<double>(), ej = joint["evidence"].get<double>();
    CAPTURE(ep);
    CAPTURE(ej);
    CHECK(ep <= ej + 1e-9 * std::abs(ej));
    CHECK(ep >= ej - 1e-4 * std::abs(ej));
    const auto& hp = profiled["outputs"][0]["hyperparameters"];
    const auto& hj = joint["outputs"][0]["hyperparameters"];
    double worst = 0, size = 0;
    for (int i = 1; i <= 17; ++i) {
      const std::string name = fmt::format("pi{}", i);
      worst = std::max(worst, std::abs(hp[name].get<double>() - hj[name].get<double>()));
      size = std::max(size, std::abs(hj[name].get<double>()));
    }
    CAPTURE(worst);
    CHECK(worst <= 1e-2 * size);
  }
}

TEST_CASE("rows_at with a mean (SP's π in η, SP2's fixed π̂, SPK's π under its prior): the gradient from the rows "
          "equals ∂Stats/∂η_j's, and pi=per_output does not offer rows") {
  const Dataset data = arm_record("arm(samples=120, seed=4)");
  for (const std::string spec : {"rff(d=8, tau=3, rbd=mean, robot='icub-right-arm')",
                                 "rff(d=8, tau=3, rbd=ls, robot='icub-right-arm')",
                                 "rff(d=8, tau=3, rbd=kernel, robot='icub-right-arm')"}) {
    CAPTURE(spec);
    const auto m = make_model(spec);
    const bayesid::Prior prior = m->prior(data);
    VectorXd eta = prior.initial();
    const Index tau = prior.has_mean_prior() ? 2 : 1;  // SPK: γ², ρ², τ, π
    REQUIRE(prior.hyperparameters()[static_cast<std::size_t>(tau)].name == "tau");
    eta(tau) = 2.2;  // τ off its start
    if (prior.mean_offset() >= 0) eta.segment(prior.mean_offset(), prior.mean_dim()) *= 1.1;  // π off π̂_LS
    const bayesid::RowDirections rows = bayesid::test::check_rows_match_stats(*m, data, Model::all_outputs, prior, eta, 0.05);
    CHECK(rows.psi.size() == 6);
  }
  const auto per_output = make_model("rff(d=8, tau=3, rbd=kernel, pi=per_output, robot='icub-right-arm')");
  Stats s;
  bayesid::RowDirections rows;
  CHECK_FALSE(per_output->rows_at(data, 0, per_output->prior(data).initial(), s, rows));
}

TEST_CASE("an RBD model on a record without the robot's columns is a one-line data error (exit 3)") {
  const fs::path dir = bayesid::test::temp_dir("sp-errors");
  bayesid::test::write_file(dir / "d.csv", "u1,u2,y1\n0.1,0.2,1\n0.3,0.1,2\n0.5,0.9,1.5\n0.2,0.4,1.1\n");
  bayesid::test::write_file(dir / "q.csv", "q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4,y1\n"
                                           "0,0,0,0,0,0,0,0,0,0,0,0,1\n1,1,1,1,1,1,1,1,1,1,1,1,2\n");
  struct Case {
    const char* spec;
    const char* file;
    const char* input;
    const char* says;
  };
  for (const Case& c : {Case{"rff(rbd=mean) | ml | eb", "d.csv", "u1,u2", "no input 'q1'"},
                        Case{"rbd | ml | eb", "d.csv", "u1,u2", "no input 'q1'"},
                        Case{"rff(rbd=kernel) | ml | eb", "q.csv", "q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4",
                             "output 'y1' is neither"}}) {
    CAPTURE(c.spec);
    const auto res = bayesid::test::run_cli({"fit", "--spec", c.spec, "--data", (dir / c.file).string(), "--input",
                                             c.input, "--output", "y1"});
    CAPTURE(res.err);
    CHECK(res.code == 3);
    CHECK(res.err.find(c.says) != std::string::npos);
    CHECK(std::count(res.err.begin(), res.err.end(), '\n') <= 1);
  }
  // An unknown sensor link is a spec error (exit 2) before any data are read.
  const auto res = bayesid::test::run_cli({"fit", "--spec", "rff(rbd=ls, sensor='hand') | ml | eb", "--data",
                                           "/nonexistent/d.csv"});
  CHECK(res.code == 2);
}

TEST_CASE("the documented spec strings of P, NP-ML, SP-ML, SP2-ML, SPK-ML build and print back canonically") {
  for (const std::string spec :
       {"rbd(robot='icub-right-arm') | ml | eb", "rff(d=200) | ml | eb",
        "rff(d=200, rbd=mean, robot='icub-right-arm') | ml | eb", "rff(d=200, rbd=ls, robot='icub-right-arm') | ml | eb",
        "rff(d=200, rbd=kernel, robot='icub-right-arm') | ml | eb",
        "rff(d=200, rbd=mean, robot='franka-panda', sensor='none') | ml(sigma2=hyper) | eb"}) {
    CAPTURE(spec);
    const auto pipeline = bayesid::Pipeline::build(spec, bayesid::Registry::instance());
    const auto again = bayesid::Pipeline::build(pipeline.canonical(), bayesid::Registry::instance());
    CHECK(again.canonical() == pipeline.canonical());
  }
}

TEST_CASE("P has one π for every output: the stacked regression's posterior, evidence and least squares") {
  // 40 samples of the arm, six wrench outputs: Ψ = [Ψ_1; …; Ψ_6] is 240 × p.
  const Dataset d = arm_record("arm(samples=40, seed=3)");
  const auto model = make_model("rbd(robot='icub-right-arm')");
  REQUIRE(model->stacks_outputs(d));
  CHECK(!make_model("rbd(robot='icub-right-arm', pi=per_output)")->stacks_outputs(d));
  const Index m = 6, N = d.samples(), p = model->dim(d);
  MatrixXd A(N * m, p);
  VectorXd y(N * m);
  for (Index k = 0; k < m; ++k) {
    const bayesid::Regression reg = model->regression(d, k);
    A.middleRows(k * N, N) = reg.phi;
    y.segment(k * N, N) = d.y.col(k);
  }
  // The model's statistics of every output are the stacked rows' (one pass of the regressor).
  const Stats s = model->statistics(d, Model::all_outputs);
  CHECK(s.outputs() == 1);
  CHECK(s.n == static_cast<double>(N * m));
  CHECK((s.R - A.transpose() * A).norm() <= 1e-12 * (A.transpose() * A).norm());
  CHECK((s.r - A.transpose() * y).norm() <= 1e-12 * (A.transpose() * y).norm());
  CHECK(s.yy == doctest::Approx(y.squaredNorm()).epsilon(1e-14));

  const double lambda = 4.0, sigma2 = 0.02;
  const nlohmann::json r = bayesid::Pipeline::build(fmt::format("rbd(robot='icub-right-arm') | fixed(lambda={}, "
                                                                "sigma2={}) | eb",
                                                                lambda, sigma2),
                                                    bayesid::Registry::instance())
                               .run(d)
                               .to_json();
  CHECK(r["shared_outputs"] == true);
  CHECK(r["stacked_outputs"] == true);
  REQUIRE(r["outputs"].size() == 6);
  // Naive: θ̂ = (ΨᵀΨ + σ²/λ I)⁻¹Ψᵀy, −2 log p = Nm log 2π + log det(λΨΨᵀ + σ²I) + yᵀ(λΨΨᵀ + σ²I)⁻¹y.
  MatrixXd M = A.transpose() * A;
  M.diagonal().array() += sigma2 / lambda;
  const VectorXd theta = M.ldlt().solve(A.transpose() * y);
  MatrixXd cov = lambda * A * A.transpose();
  cov.diagonal().array() += sigma2;
  const Eigen::LLT<MatrixXd> llt(cov);
  const double naive = static_cast<double>(N * m) * std::log(2 * M_PI) +
                       2 * llt.matrixLLT().diagonal().array().log().sum() + y.dot(llt.solve(y));
  CHECK(r["evidence"].get<double>() == doctest::Approx(naive).epsilon(1e-9));
  for (Index k = 0; k < m; ++k) {
    CAPTURE(k);
    const auto& channel = r["outputs"][static_cast<std::size_t>(k)];
    const VectorXd got = bayesid::test::json_vector(channel["theta"]);
    CHECK((got - theta).norm() <= 1e-9 * theta.norm());
    CHECK(channel["output"] == d.output_names[static_cast<std::size_t>(k)]);
    // Output k's predictions use its own rows: Ψ_kθ̂.
    const VectorXd predicted = model->predict(got, d, k);
    CHECK((predicted - A.middleRows(k * N, N) * theta).norm() <= 1e-9 * predicted.norm());
  }
  // ls on the stacked rows: the least-squares π of all 240 rows at once.
  const nlohmann::json l =
      bayesid::Pipeline::build("rbd(robot='icub-right-arm') | ls", bayesid::Registry::instance()).run(d).to_json();
  const VectorXd pi_ls = A.colPivHouseholderQr().solve(y);
  for (const auto& channel : l["outputs"])
    CHECK((bayesid::test::json_vector(channel["theta"]) - pi_ls).norm() <= 1e-8 * pi_ls.norm());
  // pi=per_output: each output alone, with its own π (not the stacked one).
  const nlohmann::json sep = bayesid::Pipeline::build(fmt::format("rbd(robot='icub-right-arm', pi=per_output) | "
                                                                  "fixed(lambda={}, sigma2={}) | eb",
                                                                  lambda, sigma2),
                                                      bayesid::Registry::instance())
                                 .run(d)
                                 .to_json();
  CHECK(!sep.contains("stacked_outputs"));
  for (Index k = 0; k < m; ++k) {
    const MatrixXd& Ak = A.middleRows(k * N, N);
    MatrixXd Mk = Ak.transpose() * Ak;
    Mk.diagonal().array() += sigma2 / lambda;
    const VectorXd tk = Mk.ldlt().solve(Ak.transpose() * d.y.col(k));
    const VectorXd got = bayesid::test::json_vector(sep["outputs"][static_cast<std::size_t>(k)]["theta"]);
    CHECK((got - tk).norm() <= 1e-9 * tk.norm());
    CHECK((got - theta).norm() > 1e-3 * theta.norm());
  }
}

TEST_CASE("output_scale=[s_k] (plugin API 12): the models of y_k/s_k — P's weighted stacked posterior, SP2's weighted "
          "least squares, NP on the divided record, rls's ε_t and errors in the record's units, validation") {
  const Dataset d = arm_record("arm(samples=60, seed=3)");
  const Index m = 6, N = d.samples();
  // Forces about 10 N, moments about 1 N·m: divisors of that order.
  const std::vector<double> s = {8.0, 4.0, 16.0, 0.5, 1.0, 0.25};
  const VectorXd sv = Eigen::Map<const VectorXd>(s.data(), m);
  const std::string list = fmt::format("[{}]", fmt::join(s, ", "));
  const double lambda = 4.0, sigma2 = 0.02;

  // P: θ̂ = (Σ_k Ψ_kᵀΨ_k/s_k² + σ²/λ I)⁻¹ Σ_k Ψ_kᵀy_k/s_k², the rows of the stacked regression over s_k.
  const auto plain = make_model("rbd(robot='icub-right-arm')");
  const Index p = plain->dim(d);
  MatrixXd A(N * m, p);
  VectorXd y(N * m);
  for (Index k = 0; k < m; ++k) {
    A.middleRows(k * N, N) = plain->regression(d, k).phi / s[static_cast<std::size_t>(k)];
    y.segment(k * N, N) = d.y.col(k) / s[static_cast<std::size_t>(k)];
  }
  MatrixXd M = A.transpose() * A;
  M.diagonal().array() += sigma2 / lambda;
  const VectorXd theta = M.ldlt().solve(A.transpose() * y);
  const nlohmann::json r =
      bayesid::Pipeline::build(fmt::format("rbd(robot='icub-right-arm', output_scale={}) | fixed(lambda={}, sigma2={}) | eb",
                                           list, lambda, sigma2),
                               bayesid::Registry::instance())
          .run(d)
          .to_json();
  const VectorXd got = bayesid::test::json_vector(r["outputs"][0]["theta"]);
  CHECK((got - theta).norm() <= 1e-9 * theta.norm());
  // Its predictions are in the record's units: Ψ_kθ̂ (π is the robot's, not scaled).
  const auto scaled = make_model(fmt::format("rbd(robot='icub-right-arm', output_scale={})", list));
  CHECK(scaled->output_scales(d) == sv);
  for (Index k = 0; k < m; ++k) {
    const VectorXd pred = scaled->predict(got, d, k);
    CHECK((pred - plain->regression(d, k).phi * got).norm() <= 1e-12 * pred.norm());
  }

  // SP2's π̂: least squares of the weighted stacked rows.
  const VectorXd pi_ls = A.colPivHouseholderQr().solve(y);
  const auto sp2 = make_model(fmt::format("rff(d=10, rbd=ls, output_scale={})", list));
  VectorXd beta;
  const bayesid::Prior prior = sp2->prior(d);
  prior.mean(prior.initial(), beta, nullptr);
  CHECK((A * beta - A * pi_ls).norm() <= 1e-8 * (A * pi_ls).norm());
  // SP2's statistics are of y_k/s_k with Ψ_k/s_k: the mean's cross products.
  const Stats st = sp2->statistics(d, Model::all_outputs);
  const Stats st_plain = make_model("rff(d=10, rbd=ls)")->statistics(d, Model::all_outputs);
  CHECK(st.yy == doctest::Approx(st_plain.yy / (s[0] * s[0])).epsilon(1e-12));
  CHECK((st.mean_gram.leftCols(p) - st_plain.mean_gram.leftCols(p) / (s[0] * s[0])).norm() <=
        1e-12 * st_plain.mean_gram.leftCols(p).norm());

  // NP: the model of y_k/s_k on the record is NP on the record with each output divided by s_k —
  // ml's η, σ², θ and evidence; rls's ε_t the same, its errors s_k times the divided run's.
  Dataset divided = d;
  for (Index k = 0; k < m; ++k) divided.y.col(k) /= s[static_cast<std::size_t>(k)];
  const std::string tail = " | ml(samples=40) | rls(horizon=5, errors=true)";
  const nlohmann::json a = bayesid::Pipeline::build(fmt::format("rff(d=10, seed=2, tau=3, output_scale={}){}", list, tail),
                                                    bayesid::Registry::instance())
                               .run(d)
                               .to_json();
  const nlohmann::json b =
      bayesid::Pipeline::build("rff(d=10, seed=2, tau=3)" + tail, bayesid::Registry::instance()).run(divided).to_json();
  const auto& ca = a["outputs"][0];
  const auto& cb = b["outputs"][0];
  CHECK(ca["sigma2"].get<double>() == doctest::Approx(cb["sigma2"].get<double>()).epsilon(1e-9));
  CHECK(ca["hyperparameters"]["tau"].get<double>() == doctest::Approx(cb["hyperparameters"]["tau"].get<double>()).epsilon(1e-9));
  for (Index k = 0; k < m; ++k) {
    CAPTURE(k);
    const auto& ra = a["outputs"][static_cast<std::size_t>(k)]["rls"];
    const auto& rb = b["outputs"][static_cast<std::size_t>(k)]["rls"];
    CHECK(ra["epsilon_mean"][static_cast<std::size_t>(k)].get<double>() ==
          doctest::Approx(rb["epsilon_mean"][static_cast<std::size_t>(k)].get<double>()).epsilon(1e-9));
    CHECK(ra["rms_error"][static_cast<std::size_t>(k)].get<double>() ==
          doctest::Approx(s[static_cast<std::size_t>(k)] * rb["rms_error"][static_cast<std::size_t>(k)].get<double>())
              .epsilon(1e-9));
  }
  const auto ea = a["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  const auto eb = b["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  REQUIRE(ea.size() == eb.size());
  for (Index k = 0; k < m; ++k)
    CHECK(ea.back()[static_cast<std::size_t>(k)] ==
          doctest::Approx(s[static_cast<std::size_t>(k)] * eb.back()[static_cast<std::size_t>(k)]).epsilon(1e-8));
  // Validation scores are ratios: the same on the record with output_scale as on the divided record.
  bayesid::RunOptions split;
  split.validate_from = 42;
  const nlohmann::json va = bayesid::Pipeline::build(fmt::format("rff(d=10, seed=2, tau=3, output_scale={}) | ml | eb", list),
                                                     bayesid::Registry::instance())
                                .run(d, split)
                                .to_json();
  const nlohmann::json vb =
      bayesid::Pipeline::build("rff(d=10, seed=2, tau=3) | ml | eb", bayesid::Registry::instance()).run(divided, split).to_json();
  for (Index k = 0; k < m; ++k)
    CHECK(va["outputs"][static_cast<std::size_t>(k)]["validation"]["prediction_fit"].get<double>() ==
          doctest::Approx(vb["outputs"][static_cast<std::size_t>(k)]["validation"]["prediction_fit"].get<double>())
              .epsilon(1e-8));

  // One divisor per output, positive: a data error naming the outputs, a spec error.
  CHECK_THROWS_AS((void)make_model("rff(d=10, output_scale=[1, 2])")->statistics(d, Model::all_outputs),
                  bayesid::DataError);
  CHECK_THROWS_AS((void)make_model("rbd(output_scale=[1, 2, 3])")->statistics(d, Model::all_outputs), bayesid::DataError);
  CHECK_THROWS_AS((void)make_model("rff(d=10, output_scale=[1, 0, 1, 1, 1, 1])"), bayesid::SpecError);
  // Per output channel (its own σ²) a divisor changes nothing but σ²'s units: refused.
  CHECK_THROWS_AS((void)make_model("rbd(pi=per_output, output_scale=[1, 2, 3, 4, 5, 6])"), bayesid::SpecError);
  CHECK_THROWS_AS((void)make_model("rff(d=10, rbd=kernel, pi=per_output, output_scale=[1, 2, 3, 4, 5, 6])"),
                  bayesid::SpecError);
}
