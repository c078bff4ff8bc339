// Square-root RLS (thesis eq. 6.52–6.55, the Cholesky form): the factor against the naive
// recursion (6.54), the final estimate against the batch posterior of `eb`, chunked streams
// against one push, and the stage rules.
#include <fmt/format.h>

#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <doctest/doctest.h>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "../../plugins/rls/sqrt_rls.hpp"
#include "pipeline_support.hpp"
#include "support.hpp"

using bayesid::Dataset;
using bayesid::Model;
using bayesid::test::json_vector;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

auto& registry() { return bayesid::Registry::instance(); }

Dataset static_map(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "static-map";
  d.input_names = {"u1", "u2"};
  d.output_names = {"y1", "y2", "y3"};
  d.u.resize(N, 2);
  d.y.resize(N, 3);
  for (Index t = 0; t < N; ++t) {
    const double a = normal(rng), b = normal(rng);
    d.u(t, 0) = a;
    d.u(t, 1) = b;
    d.y(t, 0) = std::sin(a) + 0.5 * b * b + 0.05 * normal(rng);
    d.y(t, 1) = std::cos(a + b) + 0.05 * normal(rng);
    d.y(t, 2) = a * b + 0.05 * normal(rng);
  }
  return d;
}

// y(t) = Σ_k 0.8^k cos(0.7k) u(t − k) + 0.1 e(t), k = 1..10.
Dataset fir_record(Index N, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "fir-record";
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(N, 1);
  d.y.resize(N, 1);
  for (Index t = 0; t < N; ++t) d.u(t, 0) = normal(rng);
  for (Index t = 0; t < N; ++t) {
    double y = 0.1 * normal(rng);
    for (Index k = 1; k <= 10 && k <= t; ++k) y += std::pow(0.8, k) * std::cos(0.7 * k) * d.u(t - k, 0);
    d.y(t, 0) = y;
  }
  return d;
}

// A second output −2y + 0.3u(t−1) beside y: a record that a per-output model (fir) fits one
// workspace per output.
Dataset two_outputs(Dataset d) {
  const VectorXd y = d.y.col(0);
  d.y.resize(d.samples(), 2);
  d.y.col(0) = y;
  d.y.col(1) = -2.0 * y;
  for (Index t = 1; t < d.samples(); ++t) d.y(t, 1) += 0.3 * d.u(t - 1, 0);
  d.output_names = {"y1", "y2"};
  return d;
}

// The stage's estimate after pushing `data` in chunks of the given sizes (the rest last).
VectorXd streamed(const std::string& model_spec, const Dataset& data, Index output, const VectorXd& eta, double sigma2,
                  const std::vector<Index>& chunks) {
  const auto model = registry().create<Model>(*registry().bind_text(model_spec, bayesid::Kind::model));
  const auto stage = registry().create<bayesid::Stage>(*registry().bind_text("rls", bayesid::Kind::stage));
  const Dataset shape = data.slice(0, 0);  // the workspace keeps a pointer to its record
  bayesid::Workspace ws(shape, output, 0);
  ws.set_model(model);
  ws.eta = eta;
  ws.sigma2 = sigma2;
  auto s = stage->stream(ws);
  REQUIRE(s);
  Index at = 0;
  for (Index n : chunks) {
    n = std::min(n, data.samples() - at);
    (void)s->push(ws, data.slice(at, n));
    at += n;
  }
  if (at < data.samples()) (void)s->push(ws, data.slice(at, data.samples() - at));
  (void)s->finish(ws);
  REQUIRE(ws.theta);
  return *ws.theta;
}

}  // namespace

TEST_CASE("the square-root update keeps L lower triangular with P = LLᵀ equal to the naive recursion (6.52–6.54)") {
  const Index c = 12, m = 3, N = 300;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  MatrixXd A(c, c);
  for (Index i = 0; i < c; ++i)
    for (Index j = 0; j < c; ++j) A(i, j) = normal(rng);
  const MatrixXd P0 = A * A.transpose() / c + MatrixXd::Identity(c, c);
  for (const double gamma : {1.0, 0.97}) {
    CAPTURE(gamma);
    Eigen::LLT<MatrixXd> llt(P0);
    bayesid::rls::SqrtRls rls(MatrixXd(llt.matrixL()), m, gamma);
    MatrixXd P = P0, theta = MatrixXd::Zero(c, m);
    VectorXd e(m);
    double worst_p = 0, worst_theta = 0;
    bool triangular = true, positive = true;
    for (Index t = 0; t < N; ++t) {
      VectorXd phi(c), y(m);
      for (Index i = 0; i < c; ++i) phi(i) = normal(rng);
      for (Index i = 0; i < m; ++i) y(i) = normal(rng);
      // The naive recursion (6.52)–(6.54) with forgetting.
      const VectorXd Pphi = P * phi;
      const double beta = gamma + phi.dot(Pphi);
      const VectorXd gain = Pphi / beta;
      const VectorXd naive_e = y - theta.transpose() * phi;
      theta += gain * naive_e.transpose();
      P = (P - Pphi * Pphi.transpose() / beta) / gamma;
      rls.update(phi, y, e);
      CHECK((e - naive_e).norm() <= 1e-9 * (1 + naive_e.norm()));
      const MatrixXd& L = rls.factor();
      triangular = triangular && L.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().norm() == 0.0;
      positive = positive && (L.diagonal().array() > 0).all();
      const MatrixXd LLt = L * L.transpose();
      worst_p = std::max(worst_p, (LLt - P).norm() / P.norm());
      worst_theta = std::max(worst_theta, (rls.theta() - theta).norm() / theta.norm());
    }
    CHECK(triangular);
    CHECK(positive);
    CHECK(worst_p <= 1e-9);
    CHECK(worst_theta <= 1e-9);
  }
}

TEST_CASE("rls with forget=1 ends at eb's posterior mean and covariance: rff with shared outputs and fir with one") {
  struct Case {
    std::string model, fixed;
    Dataset data;
  };
  const std::vector<Case> cases = {
      {"rff(d=20, seed=3)", "fixed(lambda=0.5, tau=1.2, sigma2=0.01)", static_map(300, 1)},
      {"rff(d=10, seed=3, bias=true)", "fixed(lambda=2, tau=0.7, sigma2=0.05)", static_map(120, 2)},
      {"fir(n=10, kernel=tc)", "fixed(lambda=1, beta=0.8, sigma2=0.01)", fir_record(300, 3)},
      {"fir(n=10, kernel=tc)", "fixed(lambda=1, beta=0.8, sigma2=0.01)", two_outputs(fir_record(300, 7))}};
  for (const auto& c : cases) {
    CAPTURE(c.model);
    const nlohmann::json a = bayesid::Pipeline::build(c.model + " | " + c.fixed + " | rls", registry()).run(c.data).to_json();
    const nlohmann::json b = bayesid::Pipeline::build(c.model + " | " + c.fixed + " | eb", registry()).run(c.data).to_json();
    const bool shared = a.contains("shared_outputs");
    const Index m = c.data.outputs();
    for (Index k = 0; k < m; ++k) {
      CAPTURE(k);
      const nlohmann::json& ra = m > 1 ? a["outputs"][static_cast<std::size_t>(k)] : a;
      const nlohmann::json& rb = m > 1 ? b["outputs"][static_cast<std::size_t>(k)] : b;
      const VectorXd ta = json_vector(ra["theta"]), tb = json_vector(rb["theta"]);
      CHECK((ta - tb).norm() <= 1e-9 * tb.norm());
      const VectorXd sa = json_vector(ra["theta_std"]), sb = json_vector(rb["theta_std"]);
      CHECK((sa - sb).norm() <= 1e-9 * sb.norm());
      const nlohmann::json& rls = ra["rls"];
      CHECK(rls["samples"].get<Index>() == c.data.samples());
      CHECK(rls["rms_error"].size() == static_cast<std::size_t>(shared ? m : 1));
      // The series are in diagnostics.rls, once for all outputs (one column each).
      const nlohmann::json& diagnostics = shared || m == 1 ? a["diagnostics"] : ra["diagnostics"];
      const auto errors = diagnostics["rls"]["errors"].get<std::vector<std::vector<double>>>();
      REQUIRE(static_cast<Index>(errors.size()) == c.data.samples());
      REQUIRE(static_cast<Index>(errors[0].size()) == (shared ? m : 1));
      // θ̂_0 = 0: the first one-step-ahead error is the first output itself.
      CHECK(errors[0][static_cast<std::size_t>(shared ? k : 0)] == doctest::Approx(c.data.y(0, k)).epsilon(1e-12));
    }
  }
}

TEST_CASE("rls: a stream pushed in chunks equals one push (static map and a model with history)") {
  const Dataset data = static_map(230, 4);
  VectorXd eta(2);
  eta << 0.5, 1.1;
  const VectorXd one = streamed("rff(d=15, seed=2)", data, Model::all_outputs, eta, 0.02, {});
  REQUIRE(one.size() == 30 * 3);
  for (const std::vector<Index>& chunks : {std::vector<Index>{1, 1, 7, 64, 65, 3}, std::vector<Index>{100}})
    CHECK((streamed("rff(d=15, seed=2)", data, Model::all_outputs, eta, 0.02, chunks) - one).norm() <= 1e-12 * one.norm());
  // A NaN sample is a DataError naming it, not a silent NaN estimate.
  {
    Dataset bad = data;
    bad.y(41, 1) = std::nan("");
    CHECK_THROWS_WITH_AS(streamed("rff(d=15, seed=2)", bad, Model::all_outputs, eta, 0.02, {30, 30}),
                         doctest::Contains("sample 42 of the stream is not finite"), bayesid::DataError);
  }
  const Dataset fir = fir_record(200, 5);
  VectorXd eta_fir(2);
  eta_fir << 1.0, 0.8;
  const VectorXd f1 = streamed("fir(n=10, kernel=tc)", fir, 0, eta_fir, 0.01, {});
  const VectorXd f2 = streamed("fir(n=10, kernel=tc)", fir, 0, eta_fir, 0.01, {1, 3, 5, 9, 64, 2});
  CHECK((f1 - f2).norm() <= 1e-12 * f1.norm());
}

TEST_CASE("rls(horizon=T): ε_t of (6.61) equals the naive sums over θ̂_t's predictions of samples t+1..t+T") {
  const Dataset data = static_map(90, 6);
  const Index T = 7, m = 3;
  const nlohmann::json r = bayesid::Pipeline::build(
                               "rff(d=10, seed=3, tau=1.2) | fixed(lambda=0.5, tau=1.2, sigma2=0.01) | rls(horizon=7)",
                               registry())
                               .run(data).to_json();
  // Naive: every θ̂_t from the recursion, then the sums of (6.61) directly.
  const auto model = registry().create<Model>(*registry().bind_text("rff(d=10, seed=3, tau=1.2)", bayesid::Kind::model));
  const MatrixXd phi = model->regression(data, 0).phi;  // Φ at the spec's τ = the fixed τ
  const Index c = phi.cols();
  bayesid::rls::SqrtRls rls(MatrixXd::Identity(c, c) * std::sqrt(0.5 / 0.01), m, 1.0);
  std::vector<MatrixXd> thetas;
  VectorXd e(m);
  for (Index t = 0; t < data.samples(); ++t) {
    rls.update(phi.row(t).transpose(), data.y.row(t).transpose(), e);
    thetas.push_back(rls.theta());
  }
  for (Index k = 0; k < m; ++k) {
    CAPTURE(k);
    const nlohmann::json& out = r["outputs"][static_cast<std::size_t>(k)]["rls"];
    CHECK(out["horizon"].get<Index>() == T);
    CHECK(out["outputs"][static_cast<std::size_t>(k)] == data.output_names[static_cast<std::size_t>(k)]);
    const auto eps = r["diagnostics"]["rls"]["epsilon"].get<std::vector<std::vector<double>>>();
    REQUIRE(static_cast<Index>(eps.size()) == data.samples() - T);
    double worst = 0, mean = 0;
    for (Index t = 0; t + T < data.samples(); ++t) {
      double num = 0, den = 0;
      for (Index s = 1; s <= T; ++s) {
        const double y = data.y(t + s, k);
        const double d = y - phi.row(t + s).dot(thetas[static_cast<std::size_t>(t)].col(k));
        num += d * d;
        den += y * y;
      }
      worst = std::max(worst, std::abs(eps[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] - num / den) / (num / den));
      mean += num / den / static_cast<double>(data.samples() - T);
    }
    CHECK(worst <= 1e-9);
    CHECK(out["epsilon_mean"][static_cast<std::size_t>(k)].get<double>() == doctest::Approx(mean).epsilon(1e-9));
  }
}

TEST_CASE("rls(horizon=T) on a record of T samples or fewer: no ε_t, no mean of it, and a warning that says so") {
  const Dataset data = static_map(40, 6);
  const nlohmann::json r = bayesid::Pipeline::build(
                               "rff(d=10, seed=3, tau=1.2) | fixed(lambda=0.5, tau=1.2, sigma2=0.01) | rls(horizon=40)",
                               registry())
                               .run(data).to_json();
  const nlohmann::json& out = r["outputs"][0]["rls"];
  CHECK(out["epsilon_count"] == 0);
  CHECK_FALSE(out.contains("epsilon_mean"));  // a mean over nothing is no score (it was printed as 0)
  CHECK(r["diagnostics"]["rls"]["epsilon"].empty());
  bool warned = false;
  for (const auto& w : r["diagnostics"]["warnings"]) warned |= w.get<std::string>().find("no ε_t") != std::string::npos;
  CHECK(warned);
}

TEST_CASE("rls: the stage rules and bad parameters are spec errors") {
  for (const std::string spec : {"rff | rls", "rff | ml | eb | rls", "rff | ml | rls(forget=0)",
                                 "rff | ml | rls(forget=1.5)", "rff | ml | rls(forget=-0.5)",
                                 "rff | ml | rls(horizon=-1)"}) {
    CAPTURE(spec);
    CHECK_THROWS_AS((void)bayesid::Pipeline::build(spec, registry()), bayesid::SpecError);
  }
  for (const std::string spec : {"rff | ml | rls(forget=0.99)", "rff(d=200, seed=1, tau=1) | ml | rls(horizon=25)",
                                 "rff(d=200) | fixed(lambda=1, tau=2, sigma2=0.01) | rls(forget=0.999)"}) {
    CAPTURE(spec);
    CHECK_NOTHROW((void)bayesid::Pipeline::build(spec, registry()));
  }
  const auto res = bayesid::test::run_cli({"fit", "--spec", "rff | ml | rls(forget=2)", "--data", "/nonexistent.csv"});
  CHECK(res.code == 2);
}

namespace {

Dataset arm80() {
  Dataset d = bayesid::test::generate("arm(samples=80, seed=3)");
  d.u = MatrixXd(d.u.leftCols(12));
  d.input_names.resize(12);
  return d;
}

std::vector<VectorXd> thetas(const nlohmann::json& r) {
  std::vector<VectorXd> out;
  for (const auto& o : r["outputs"]) out.push_back(json_vector(o["theta"]));
  return out;
}

}  // namespace

TEST_CASE("rls updates the semiparametric models: SP, SP2 and SPK end at eb's posterior mean (forget = 1)") {
  const Dataset d = arm80();
  auto& reg = registry();
  const std::string robot = ", robot='icub-right-arm')";
  // SP (π from η), SPK with one π per output (rows [Ψ_k, Φ(τ)] at η): the same η from ml for both runs.
  for (const std::string rbd : {"mean", "kernel, pi=per_output"}) {
    const std::string model = "rff(d=4, tau=3, rbd=" + rbd + robot + " | ml(starts=1, grid=1)";
    CAPTURE(model);
    const auto a = thetas(bayesid::Pipeline::build(model + " | rls", reg).run(d).to_json());
    const auto b = thetas(bayesid::Pipeline::build(model + " | eb", reg).run(d).to_json());
    REQUIRE(a.size() == 6);
    for (std::size_t k = 0; k < 6; ++k) CHECK((a[k] - b[k]).norm() <= 1e-8 * b[k].norm());
  }
  // SP2: the mean from all samples is eb's; from the first K it is SP's with π = π̂_LS of those K.
  const std::string fixed = " | fixed(lambda=0.3, tau=3, sigma2=0.01)";
  const std::string sp2 = "rff(d=4, tau=3, rbd=ls" + robot;
  const auto all = thetas(bayesid::Pipeline::build(sp2 + fixed + " | rls(mean_samples=80)", reg).run(d).to_json());
  const auto eb = thetas(bayesid::Pipeline::build(sp2 + fixed + " | eb", reg).run(d).to_json());
  for (std::size_t k = 0; k < 6; ++k) CHECK((all[k] - eb[k]).norm() <= 1e-8 * eb[k].norm());
  const auto model = reg.create<Model>(*reg.bind_text(sp2, bayesid::Kind::model));
  VectorXd beta;
  model->prior(d.slice(0, 40)).mean(VectorXd::Zero(2), beta, nullptr);
  std::string pis;
  for (Index i = 0; i < beta.size(); ++i) pis += fmt::format(", pi{}={:.17g}", i + 1, beta(i));
  const auto head = thetas(bayesid::Pipeline::build(sp2 + fixed + " | rls(mean_samples=40)", reg).run(d).to_json());
  const auto sp = thetas(bayesid::Pipeline::build("rff(d=4, tau=3, rbd=mean" + robot + " | fixed(lambda=0.3, tau=3" +
                                                      pis + ", sigma2=0.01) | rls",
                                                  reg)
                             .run(d)
                             .to_json());
  for (std::size_t k = 0; k < 6; ++k) {
    CHECK((head[k] - sp[k]).norm() <= 1e-8 * sp[k].norm());
    CHECK((head[k] - all[k]).norm() > 1e-6 * all[k].norm());  // the prefix's π̂ is another mean
  }
  // What rls refuses: SP2 without mean_samples (it would use samples it has not seen), more
  // samples than the record, and mean_samples on a model whose mean is not fixed by data.
  const auto fails = [&](const std::string& spec, const char* message) {
    CAPTURE(spec);
    try {
      (void)bayesid::Pipeline::build(spec, reg).run(d);
      FAIL("no error");
    } catch (const bayesid::Error& e) {
      CHECK(std::string(e.what()).find(message) != std::string::npos);
      CAPTURE(e.what());
    }
  };
  fails(sp2 + fixed + " | rls", "give rls(mean_samples=K)");
  fails(sp2 + fixed + " | rls(mean_samples=81)", "the record has 80 samples");
  fails("rff(d=4, tau=3, rbd=mean" + robot + " | ml(starts=1, grid=1) | rls(mean_samples=10)", "comes from the hyperparameters");
  fails("rff(d=4, tau=3)" + fixed + " | rls(mean_samples=10)", "has no mean");
}

TEST_CASE("rls learns SPK's one π with α online: the joint posterior of [π; α_1; …; α_6], every θ̂_t, ε_t, forgetting") {
  // y_k = Ψ_kπ + Φα_k + e_k, π ~ N(0, γ²I), α_k ~ N(0, ρ²I): the naive posterior of the whole
  // θ = [π; α_1; …; α_m] (p + m·c) with rows [Ψ_k, e_kᵀ ⊗ Φ], at every t.
  const Dataset d = arm80();
  auto& reg = registry();
  const std::string model_spec = "rff(d=4, tau=3, rbd=kernel, robot='icub-right-arm')";
  const auto model = reg.create<Model>(*reg.bind_text(model_spec, bayesid::Kind::model));
  const Index m = 6, p = model->prior(d).mean_dim(), N = d.samples(), T = 5;
  REQUIRE(p > 0);
  REQUIRE(model->shares_outputs(d));
  const double gamma2 = 2.0, rho2 = 0.5, sigma2 = 0.02;
  std::string fixed = fmt::format(" | fixed(rbd.lambda={}, lambda={}, tau=3", gamma2, rho2);
  for (Index i = 0; i < p; ++i) fixed += fmt::format(", pi{}=0", i + 1);
  fixed += fmt::format(", sigma2={})", sigma2);
  const nlohmann::json a = bayesid::Pipeline::build(model_spec + fixed + " | rls(horizon=5)", reg).run(d).to_json();
  std::vector<MatrixXd> psi;
  MatrixXd phi;
  for (Index k = 0; k < m; ++k) {
    const bayesid::Regression r = model->regression(d, k);
    psi.push_back(r.psi);
    phi = r.phi;
  }
  const Index c = phi.cols(), n = p + m * c;
  const auto row = [&](Index t, Index k) {
    VectorXd z = VectorXd::Zero(n);
    z.head(p) = psi[static_cast<std::size_t>(k)].row(t).transpose();
    z.segment(p + k * c, c) = phi.row(t).transpose();
    return z;
  };
  const auto naive = [&](double gamma) {
    std::vector<VectorXd> out;
    MatrixXd M = MatrixXd::Zero(n, n);
    M.diagonal().head(p).setConstant(sigma2 / gamma2);
    M.diagonal().tail(m * c).setConstant(sigma2 / rho2);
    VectorXd r = VectorXd::Zero(n);
    for (Index t = 0; t < N; ++t) {
      M *= gamma;
      r *= gamma;
      for (Index k = 0; k < m; ++k) {
        const VectorXd z = row(t, k);
        M += z * z.transpose();
        r += z * d.y(t, k);
      }
      out.push_back(M.ldlt().solve(r));
    }
    return out;
  };
  const auto theta_t = naive(1.0);
  const VectorXd& last = theta_t.back();
  const auto ta = thetas(a);
  REQUIRE(ta.size() == 6);
  for (Index k = 0; k < m; ++k) {
    const VectorXd want = last.segment(p + k * c, c);
    CHECK((ta[static_cast<std::size_t>(k)] - want).norm() <= 1e-8 * want.norm());
  }
  const VectorXd pi = json_vector(a["outputs"][0]["rls"]["pi"]);
  CHECK((pi - last.head(p)).norm() <= 1e-8 * last.head(p).norm());
  // π̂_N goes back into η (the hyperparameters every channel reports).
  CHECK(a["outputs"][3]["hyperparameters"]["pi1"].get<double>() == doctest::Approx(pi(0)).epsilon(1e-12));
  // π's posterior standard deviations: √diag of σ² times the π block of the naive inverse.
  MatrixXd M = MatrixXd::Zero(n, n);
  M.diagonal().head(p).setConstant(sigma2 / gamma2);
  M.diagonal().tail(m * c).setConstant(sigma2 / rho2);
  for (Index t = 0; t < N; ++t)
    for (Index k = 0; k < m; ++k) M += row(t, k) * row(t, k).transpose();
  const MatrixXd joint_cov = sigma2 * M.ldlt().solve(MatrixXd::Identity(n, n));
  const VectorXd sd = joint_cov.diagonal().head(p).cwiseSqrt();
  CHECK((json_vector(a["outputs"][0]["rls"]["pi_std"]) - sd).norm() <= 1e-8 * sd.norm());
  // Each output's α_k standard deviations, π integrated out (API 11): the α_k block of the
  // same inverse, its own per output through Ψ_k (σ²P alone is π-conditional and shared).
  for (Index k = 0; k < m; ++k) {
    CAPTURE(k);
    const VectorXd want = joint_cov.block(p + k * c, p + k * c, c, c).diagonal().cwiseSqrt();
    const VectorXd got = json_vector(a["outputs"][static_cast<std::size_t>(k)]["theta_std"]);
    CHECK((got - want).norm() <= 1e-7 * want.norm());
  }
  // The batch posterior (eb, the core's Posterior with β integrated out) has the same ones.
  const nlohmann::json batch = bayesid::Pipeline::build(model_spec + fixed + " | eb", reg).run(d).to_json();
  for (Index k = 0; k < m; ++k) {
    CAPTURE(k);
    const VectorXd want = joint_cov.block(p + k * c, p + k * c, c, c).diagonal().cwiseSqrt();
    const VectorXd got = json_vector(batch["outputs"][static_cast<std::size_t>(k)]["theta_std"]);
    CHECK((got - want).norm() <= 1e-7 * want.norm());
  }
  // Every one-step error y_k(t) − [ψ_k(t); φ(t)]ᵀθ̂_{t−1} and every ε_t of (6.61).
  const auto errors = a["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  const auto eps = a["diagnostics"]["rls"]["epsilon"].get<std::vector<std::vector<double>>>();
  REQUIRE(static_cast<Index>(errors.size()) == N);
  REQUIRE(static_cast<Index>(eps.size()) == N - T);
  double worst_e = 0, worst_eps = 0;
  for (Index k = 0; k < m; ++k) {
    const double scale = std::max(1e-12, d.y.col(k).cwiseAbs().maxCoeff());
    CHECK(errors[0][static_cast<std::size_t>(k)] == doctest::Approx(d.y(0, k)).epsilon(1e-12));  // θ̂_0 = 0
    for (Index t = 1; t < N; ++t) {
      const double e = d.y(t, k) - row(t, k).dot(theta_t[static_cast<std::size_t>(t - 1)]);
      worst_e = std::max(worst_e, std::abs(errors[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] - e) / scale);
    }
    for (Index t = 0; t + T < N; ++t) {
      double num = 0, den = 0;
      for (Index s = 1; s <= T; ++s) {
        const double y = d.y(t + s, k), r = y - row(t + s, k).dot(theta_t[static_cast<std::size_t>(t)]);
        num += r * r;
        den += y * y;
      }
      worst_eps = std::max(worst_eps, std::abs(eps[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] - num / den) /
                                          (num / den));
    }
  }
  CHECK(worst_e <= 1e-8);
  CHECK(worst_eps <= 1e-7);
  // Forgetting: every sample's weight (and the prior's, π's block included) decays by γ.
  const nlohmann::json f = bayesid::Pipeline::build(model_spec + fixed + " | rls(forget=0.95)", reg).run(d).to_json();
  const VectorXd want = naive(0.95).back();
  CHECK((json_vector(f["outputs"][0]["rls"]["pi"]) - want.head(p)).norm() <= 1e-7 * want.head(p).norm());
  CHECK((thetas(f)[2] - want.segment(p + 2 * c, c)).norm() <= 1e-7 * want.segment(p + 2 * c, c).norm());
  // ml's optimum over (γ², ρ², τ, π, σ²) has π = E[π | Y] at its (γ², ρ², τ, σ²): the naive joint
  // posterior there, with the rows at the tuned τ.
  {
    const nlohmann::json r = bayesid::Pipeline::build(model_spec + " | ml(starts=1, grid=1) | eb", reg).run(d).to_json();
    const auto& o = r["outputs"][0];
    VectorXd eta(3 + p);
    for (Index j = 0; j < eta.size(); ++j)
      eta(j) = o["hyperparameters"][o["hyperparameter_order"][static_cast<std::size_t>(j)].get<std::string>()].get<double>();
    const double s2 = o["sigma2"].get<double>();
    MatrixXd Mm = MatrixXd::Zero(n, n);
    Mm.diagonal().head(p).setConstant(s2 / eta(0));
    Mm.diagonal().tail(m * c).setConstant(s2 / eta(1));
    VectorXd rhs = VectorXd::Zero(n);
    for (Index k = 0; k < m; ++k) {
      const bayesid::Regression rk = model->regression_at(d, k, eta);
      MatrixXd rows = MatrixXd::Zero(N, n);
      rows.leftCols(p) = rk.psi;
      rows.middleCols(p + k * c, c) = rk.phi;
      Mm += rows.transpose() * rows;
      rhs += rows.transpose() * d.y.col(k);
    }
    const VectorXd post = Mm.ldlt().solve(rhs);
    CAPTURE(o["hyperparameters"].dump());
    CHECK((eta.tail(p) - post.head(p)).norm() <= 1e-4 * post.head(p).norm());
    CHECK((json_vector(o["theta"]) - post.segment(p, c)).norm() <= 1e-4 * post.segment(p, c).norm());
  }
  // A Gaussian mean is learnt, not taken from samples.
  try {
    (void)bayesid::Pipeline::build(model_spec + fixed + " | rls(mean_samples=10)", reg).run(d);
    FAIL("no error");
  } catch (const bayesid::Error& e) {
    CHECK(std::string(e.what()).find("learnt online") != std::string::npos);
  }
}

TEST_CASE("rls updates P's one π with the six rows of every sample: eb's posterior, the weighted closed form, ε_t") {
  const Dataset d = arm80();
  auto& reg = registry();
  const std::string fixed = "rbd(robot='icub-right-arm') | fixed(lambda=4, sigma2=0.02)";
  const double lambda = 4.0, sigma2 = 0.02;
  const nlohmann::json a = bayesid::Pipeline::build(fixed + " | rls(horizon=5)", reg).run(d).to_json();
  const nlohmann::json b = bayesid::Pipeline::build(fixed + " | eb", reg).run(d).to_json();
  CHECK(a["stacked_outputs"] == true);
  const auto ta = thetas(a), tb = thetas(b);
  REQUIRE(ta.size() == 6);
  for (std::size_t k = 0; k < 6; ++k) {
    CHECK((ta[k] - tb[k]).norm() <= 1e-9 * tb[k].norm());
    CHECK((ta[k] - ta[0]).norm() == 0.0);  // one π
    const VectorXd sa = json_vector(a["outputs"][k]["theta_std"]), sb = json_vector(b["outputs"][k]["theta_std"]);
    CHECK((sa - sb).norm() <= 1e-9 * sb.norm());
  }
  // Naive: θ̂_t = (σ²/λ I + Σ_{s≤t} γ^{t−s} Σ_k ψ_k(s)ψ_k(s)ᵀ)⁻¹ Σ_{s≤t} γ^{t−s} Σ_k ψ_k(s)y_k(s) (forgetting
  // the prior too: γ^t σ²/λ I), every θ̂_t, then the one-step errors and ε_t of (6.61).
  const auto model = reg.create<Model>(*reg.bind_text("rbd(robot='icub-right-arm')", bayesid::Kind::model));
  std::vector<MatrixXd> psi;
  for (Index k = 0; k < 6; ++k) psi.push_back(model->regression(d, k).phi);
  const Index p = psi[0].cols(), N = d.samples(), T = 5;
  const auto naive = [&](double gamma) {
    std::vector<VectorXd> out;
    MatrixXd M = MatrixXd::Identity(p, p) * (sigma2 / lambda);
    VectorXd r = VectorXd::Zero(p);
    for (Index t = 0; t < N; ++t) {
      M *= gamma;
      r *= gamma;
      for (Index k = 0; k < 6; ++k) {
        M += psi[static_cast<std::size_t>(k)].row(t).transpose() * psi[static_cast<std::size_t>(k)].row(t);
        r += psi[static_cast<std::size_t>(k)].row(t).transpose() * d.y(t, k);
      }
      out.push_back(M.ldlt().solve(r));
    }
    return out;
  };
  const auto theta_t = naive(1.0);
  const auto errors = a["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  const auto eps = a["diagnostics"]["rls"]["epsilon"].get<std::vector<std::vector<double>>>();
  REQUIRE(static_cast<Index>(errors.size()) == N);
  REQUIRE(static_cast<Index>(eps.size()) == N - T);
  double worst_e = 0, worst_eps = 0;
  for (Index k = 0; k < 6; ++k) {
    const auto& P = psi[static_cast<std::size_t>(k)];
    CHECK(errors[0][static_cast<std::size_t>(k)] == doctest::Approx(d.y(0, k)).epsilon(1e-12));  // θ̂_0 = 0
    for (Index t = 1; t < N; ++t) {
      const double e = d.y(t, k) - P.row(t).dot(theta_t[static_cast<std::size_t>(t - 1)]);
      worst_e = std::max(worst_e, std::abs(errors[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] - e) /
                                      std::max(1e-12, d.y.col(k).cwiseAbs().maxCoeff()));
    }
    for (Index t = 0; t + T < N; ++t) {
      double num = 0, den = 0;
      for (Index s = 1; s <= T; ++s) {
        const double y = d.y(t + s, k), r = y - P.row(t + s).dot(theta_t[static_cast<std::size_t>(t)]);
        num += r * r;
        den += y * y;
      }
      worst_eps = std::max(worst_eps, std::abs(eps[static_cast<std::size_t>(t)][static_cast<std::size_t>(k)] - num / den) /
                                          (num / den));
    }
  }
  CHECK(worst_e <= 1e-8);
  CHECK(worst_eps <= 1e-8);
  // Forgetting once per sample, not once per row: the six rows of a sample weigh the same.
  const VectorXd forgot = thetas(bayesid::Pipeline::build(fixed + " | rls(forget=0.97)", reg).run(d).to_json())[0];
  const VectorXd want = naive(0.97).back();
  CHECK((forgot - want).norm() <= 1e-8 * want.norm());
  // pi=per_output: one factor per output channel, each its own π (as before API 9).
  const auto sep = thetas(bayesid::Pipeline::build("rbd(robot='icub-right-arm', pi=per_output) | fixed(lambda=4, "
                                                   "sigma2=0.02) | rls",
                                                   reg)
                              .run(d)
                              .to_json());
  CHECK((sep[0] - sep[1]).norm() > 1e-3 * sep[0].norm());
}

namespace {

// A stream of `data` pushed in chunks of the given sizes (then one row at a time), and the
// updates it printed.
struct Streamed {
  nlohmann::json result;
  std::vector<nlohmann::json> updates;
};

Streamed stream_pipeline(const std::string& spec, const Dataset& data, const std::vector<Index>& chunks) {
  const auto pipeline = bayesid::Pipeline::build(spec, registry(), data.slice(0, 0));
  bayesid::PipelineStream stream(pipeline, data.slice(0, 0));
  Streamed s;
  Index at = 0;
  for (Index n : chunks) {
    n = std::min(n, data.samples() - at);
    for (auto& u : stream.push(data.slice(at, n))) s.updates.push_back(std::move(u));
    at += n;
  }
  for (; at < data.samples(); ++at)
    for (auto& u : stream.push(data.slice(at, 1))) s.updates.push_back(std::move(u));
  s.result = stream.finish().to_json();
  return s;
}

std::string csv_text(const Dataset& d) {
  std::string text;
  for (const auto& n : d.input_names) text += n + ",";
  for (std::size_t k = 0; k < d.output_names.size(); ++k) text += d.output_names[k] + (k + 1 < d.output_names.size() ? "," : "\n");
  for (Index t = 0; t < d.samples(); ++t) {
    for (Index i = 0; i < d.inputs(); ++i) text += fmt::format("{:.17g},", d.u(t, i));
    for (Index k = 0; k < d.outputs(); ++k) text += fmt::format("{:.17g}{}", d.y(t, k), k + 1 < d.outputs() ? "," : "\n");
  }
  return text;
}

}  // namespace

TEST_CASE("a stream 'MODEL | ml(samples=K) | rls' tunes on the first K samples and equals the batch run") {
  // Shared outputs (one factor for all three), row by row after the first chunks.
  const Dataset data = static_map(260, 8);
  const std::string spec = "rff(d=12, seed=2, tau=1) | ml(samples=120, starts=1) | rls(horizon=5)";
  const nlohmann::json batch = bayesid::Pipeline::build(spec, registry()).run(data).to_json();
  const Streamed s = stream_pipeline(spec, data, {50, 30});
  REQUIRE(s.result["shared_outputs"] == true);
  CHECK(s.result["data"]["stream"] == true);
  CHECK(s.result["data"]["samples"] == 260);
  // Nothing until the K samples are in: one update for the first 120, then one per push.
  REQUIRE(s.updates.size() == 1 + (260 - 120));
  CHECK(s.updates.front()["samples"] == 120);
  CHECK(s.updates.back()["samples"] == 260);
  const auto errors = s.result["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  REQUIRE(errors.size() == 260);
  for (std::size_t i = 1; i < s.updates.size(); ++i) {
    const auto& u = s.updates[i];
    CHECK(u["rows"] == 1);
    CHECK(u["errors"].get<std::vector<double>>() == errors[u["samples"].get<std::size_t>() - 1]);
    CHECK(u["cumulative_seconds"].get<double>() >= u["seconds"].get<double>());
  }
  CHECK(s.updates.back()["epsilon"].get<std::vector<double>>() ==
        s.result["diagnostics"]["rls"]["epsilon"].back().get<std::vector<double>>());
  CHECK(!s.result.contains("evidence"));  // ml's is of the first 120 samples, as in the batch run
  for (std::size_t k = 0; k < 3; ++k) {
    CAPTURE(k);
    const auto& a = s.result["outputs"][k];
    const auto& b = batch["outputs"][k];
    CHECK(a["output"] == data.output_names[k]);
    const VectorXd ta = json_vector(a["theta"]), tb = json_vector(b["theta"]);
    CHECK((ta - tb).norm() <= 1e-9 * tb.norm());
    for (const auto& [name, value] : b["hyperparameters"].items())
      CHECK(a["hyperparameters"][name].get<double>() == doctest::Approx(value.get<double>()).epsilon(1e-9));
  }
  const auto eb = batch["diagnostics"]["rls"]["errors"].get<std::vector<std::vector<double>>>();
  double worst = 0;
  for (std::size_t t = 0; t < eb.size(); ++t)
    for (std::size_t k = 0; k < 3; ++k) worst = std::max(worst, std::abs(errors[t][k] - eb[t][k]));
  CHECK(worst <= 1e-9);

  // A model with one workspace per output (fir): one stream per output, each in its own
  // units from the first K samples; its updates say which output they are.
  const Dataset two = two_outputs(fir_record(300, 9));
  const std::string fir = "fir(n=10, kernel=tc) | ml(samples=150) | rls";
  const nlohmann::json fb = bayesid::Pipeline::build(fir, registry()).run(two).to_json();
  const Streamed fs = stream_pipeline(fir, two, {100, 100});
  REQUIRE(fs.result["outputs"].size() == 2);
  CHECK(fs.updates.size() == 2 * (1 + 300 - 200));
  CHECK(fs.updates.front()["output"] == "y1");
  CHECK(fs.updates.back()["output"] == "y2");
  for (std::size_t k = 0; k < 2; ++k) {
    CAPTURE(k);
    const VectorXd ta = json_vector(fs.result["outputs"][k]["theta"]), tb = json_vector(fb["outputs"][k]["theta"]);
    CHECK((ta - tb).norm() <= 1e-6 * tb.norm());
    CHECK(fs.result["outputs"][k]["rls"]["samples"] == 300);
  }
}

TEST_CASE("streams with batch stages: what they refuse, and the same stream through bayesid online") {
  const Dataset data = static_map(160, 10);
  // A batch stage that would see the whole record; a last stage that does not stream; the
  // stream ending before the batch stages have their samples.
  {
    const auto p = bayesid::Pipeline::build("rff(d=6, seed=1) | ml | rls", registry(), data.slice(0, 0));
    CHECK_THROWS_WITH_AS((void)std::make_unique<bayesid::PipelineStream>(p, data.slice(0, 0)), doctest::Contains("ml(samples=1000)"),
                         bayesid::SpecError);
  }
  {
    const auto p = bayesid::Pipeline::build("rff(d=6, seed=1) | ml(samples=50) | eb", registry(), data.slice(0, 0));
    bayesid::PipelineStream s(p, data.slice(0, 0));
    CHECK(s.push(data.slice(0, 49)).empty());
    CHECK_THROWS_WITH_AS((void)s.push(data.slice(49, 1)), doctest::Contains("does not stream"), bayesid::SpecError);
  }
  {
    const auto p = bayesid::Pipeline::build("rff(d=6, seed=1) | ml(samples=50) | rls", registry(), data.slice(0, 0));
    bayesid::PipelineStream s(p, data.slice(0, 0));
    (void)s.push(data.slice(0, 20));
    CHECK_THROWS_WITH_AS((void)s.finish(), doctest::Contains("run on the first 50"), bayesid::DataError);
  }
  // SP2 with fixed η streams from the first row: rls holds back the mean_samples rows its
  // π̂ comes from, then processes them; the same θ as the batch run.
  {
    const Dataset arm = arm80();
    const std::string sp2 = "rff(d=4, tau=3, rbd=ls, robot='icub-right-arm') | fixed(lambda=0.3, tau=3, sigma2=0.01) | ";
    const auto batch = thetas(bayesid::Pipeline::build(sp2 + "rls(mean_samples=40)", registry()).run(arm).to_json());
    const Streamed st = stream_pipeline(sp2 + "rls(mean_samples=40)", arm, {});
    const auto streamed_thetas = thetas(st.result);
    REQUIRE(streamed_thetas.size() == 6);
    for (std::size_t k = 0; k < 6; ++k) CHECK((streamed_thetas[k] - batch[k]).norm() <= 1e-10 * batch[k].norm());
    CHECK(st.updates.size() == 80 - 40 + 1);  // nothing until the 40 rows are in
    // A stream that ends before them says so.
    const auto p = bayesid::Pipeline::build(sp2 + "rls(mean_samples=40)", registry(), arm.slice(0, 0));
    bayesid::PipelineStream s(p, arm.slice(0, 0));
    (void)s.push(arm.slice(0, 30));
    CHECK_THROWS_WITH_AS((void)s.finish(), doctest::Contains("rls(mean_samples=40): the record has 30 samples"),
                         bayesid::DataError);
  }
  // The CLI: one line per row after the first 100, then the result; equal to `fit`.
  const auto dir = bayesid::test::temp_dir("rls_online");
  bayesid::test::write_file(dir / "map.csv", csv_text(data));
  const std::string spec = "rff(d=6, seed=1) | ml(samples=100, starts=1) | rls";
  const std::vector<std::string> io = {"--data", (dir / "map.csv").string(), "--input", "u1,u2", "--output", "y1,y2,y3"};
  std::vector<std::string> args = {"online", "--spec", spec};
  args.insert(args.end(), io.begin(), io.end());
  const auto on = bayesid::test::run_cli(args);
  REQUIRE_MESSAGE(on.code == 0, on.err);
  std::vector<nlohmann::json> v;
  std::istringstream in(on.out);
  for (std::string line; std::getline(in, line);) v.push_back(nlohmann::json::parse(line));
  REQUIRE(v.size() == 1 + (160 - 100) + 1);
  CHECK(v[0]["samples"] == 100);
  CHECK(v[v.size() - 2]["samples"] == 160);
  args = {"fit", "--spec", spec, "--out", (dir / "fit.json").string()};
  args.insert(args.end(), io.begin(), io.end());
  const auto fit = bayesid::test::run_cli(args);
  REQUIRE_MESSAGE(fit.code == 0, fit.err);
  const nlohmann::json f = nlohmann::json::parse(bayesid::test::read_file(dir / "fit.json"));
  for (std::size_t k = 0; k < 3; ++k) {
    const VectorXd a = json_vector(v.back()["outputs"][k]["theta"]), b = json_vector(f["outputs"][k]["theta"]);
    CHECK((a - b).norm() <= 1e-9 * b.norm());
  }
  // A NaN row: a data error naming its line (line 1 is the header).
  std::string text = csv_text(data);
  const std::size_t at = text.find('\n', text.find('\n') + 1) + 1;  // line 3 = sample 2
  text.insert(at, "nan,0,0,0,0\n");
  bayesid::test::write_file(dir / "bad.csv", text);
  args = {"online", "--spec", spec, "--data", (dir / "bad.csv").string(), "--input", "u1,u2", "--output", "y1,y2,y3"};
  const auto bad = bayesid::test::run_cli(args);
  CHECK(bad.code == 3);
  CHECK_MESSAGE(bad.err.find("bad.csv:3") != std::string::npos, bad.err);
}

TEST_CASE("a stream of P 'rbd | ml(samples=K) | rls' has one π for every output and equals the batch run") {
  const Dataset d = arm80();
  const std::string spec = "rbd(robot='icub-right-arm') | ml(samples=40) | rls(horizon=5)";
  const nlohmann::json batch = bayesid::Pipeline::build(spec, registry()).run(d).to_json();
  const Streamed s = stream_pipeline(spec, d, {30, 10});
  CHECK(s.result["stacked_outputs"] == true);
  REQUIRE(s.result["outputs"].size() == 6);
  CHECK(s.updates.size() == 1 + (80 - 40));  // one workspace for the six outputs
  const auto tb = thetas(batch), ts = thetas(s.result);
  for (std::size_t k = 0; k < 6; ++k) CHECK((ts[k] - tb[k]).norm() <= 1e-9 * tb[k].norm());
  CHECK(s.updates.back()["errors"].size() == 6);
}
