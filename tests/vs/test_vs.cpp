// Validation-set tuning (`vs`, thesis eq. 6.56): every grid point's validation error
// against the naive hold-out formula (N×N posterior mean, explicit predictions), the
// choice against the argmin, the statistics rebuilt once per τ, NP-VS and SP2-VS from one
// spec string through the CLI, the thesis's relation (ML no worse than VS on short
// records), and the bad inputs.
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <bayesid/error.hpp>
#include <bayesid/metrics.hpp>
#include <cmath>
#include <doctest/doctest.h>
#include <filesystem>

#include "../stages/common.hpp"
#include "pipeline_support.hpp"
#include "support.hpp"

using namespace stages_test;
namespace fs = std::filesystem;

namespace {

// The hold-out error of θ̂ = KΦᵀ(ΦKΦᵀ + σ²I)⁻¹y (the N×N form of the posterior mean)
// trained on `train`, on the rows of `valid`; TC: K_ij = λ β^max(i,j), i, j = 1..n.
double naive_tc_mse(const bayesid::Regression& train, const bayesid::Regression& valid, double lambda, double beta,
                    double sigma2) {
  const Index n = train.phi.cols();
  MatrixXd K(n, n);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j) K(i, j) = lambda * std::pow(beta, static_cast<double>(std::max(i, j) + 1));
  MatrixXd S = train.phi * K * train.phi.transpose();
  S.diagonal().array() += sigma2;
  const VectorXd theta = K * train.phi.transpose() * S.ldlt().solve(train.y);
  return (valid.y - valid.phi * theta).squaredNorm() / static_cast<double>(valid.y.size());
}

// σ² of least squares, ‖y − Φθ_LS‖²/(N − n), by QR.
double naive_ls_sigma2(const bayesid::Regression& r) {
  const VectorXd theta = r.phi.colPivHouseholderQr().solve(r.y);
  return (r.y - r.phi * theta).squaredNorm() / static_cast<double>(r.phi.rows() - r.phi.cols());
}

bayesid::Dataset arm_record(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text(spec, bayesid::Kind::dataset);
  bayesid::Dataset d = registry.create<bayesid::DatasetGenerator>(*config)->generate(0).data;
  d.u = MatrixXd(d.u.leftCols(12));  // the measured state q, dq, ddq of the 4-DOF arm
  d.input_names.resize(12);
  return d;
}

}  // namespace

TEST_CASE("vs: every grid point's validation MSE is the naive hold-out error, and η̂ is their argmin (FIR, TC)") {
  // Output and input in odd units: the stage works normalised and reports in the user's.
  bayesid::Dataset d = fir_record(damped(12, 0.75), 260, 0.4, 71);
  d.u *= 3.7;
  d.y *= 1e-3;
  const nlohmann::json r = run("fir(n=12, kernel=tc) | vs(points=4, train=0.6) | eb", d);
  const nlohmann::json& info = r["diagnostics"]["vs"];
  CHECK(info["train_samples"] == 156);
  CHECK(info["validation_samples"] == 104);
  CHECK(info["grid_points"] == 16);
  CHECK(info["statistics_built"] == 1);  // nothing in Φ moves with λ, β
  const auto fir = bayesid::test::make_model("fir(n=12)");
  // The validation rows with their true past: rows 156.. of the whole record's regression
  // (their first lags are training samples, not zeros).
  const bayesid::Regression train = fir->regression(d.slice(0, 156), 0), whole = fir->regression(d, 0);
  bayesid::Regression valid;
  valid.phi = whole.phi.bottomRows(104);
  valid.y = whole.y.tail(104);
  CHECK(valid.phi.row(0).tail(11).norm() > 0);  // lags 2..12 reach into the training samples
  const double sigma2 = naive_ls_sigma2(train);
  CHECK(info["sigma2"].get<double>() == doctest::Approx(sigma2).epsilon(1e-9));
  CHECK(r["sigma2"].get<double>() == doctest::Approx(sigma2).epsilon(1e-9));
  REQUIRE(info["table"].size() == 16);
  double best = INFINITY;
  nlohmann::json argmin;
  for (const auto& row : info["table"]) {
    const double naive = naive_tc_mse(train, valid, row["lambda"].get<double>(), row["beta"].get<double>(), sigma2);
    CAPTURE(row.dump());
    CHECK(row["mse"].get<double>() == doctest::Approx(naive).epsilon(1e-8));
    if (naive < best) best = naive, argmin = row;
  }
  CHECK(r["hyperparameters"]["lambda"].get<double>() == doctest::Approx(argmin["lambda"].get<double>()).epsilon(1e-12));
  CHECK(r["hyperparameters"]["beta"].get<double>() == doctest::Approx(argmin["beta"].get<double>()).epsilon(1e-12));
  CHECK(r["validation_mse"].get<double>() == doctest::Approx(best).epsilon(1e-8));
  // vs(samples=K) splits only the first K samples: the same grid as vs on that prefix.
  const nlohmann::json part = run("fir(n=12, kernel=tc) | vs(points=4, train=0.6, samples=200) | eb", d);
  const nlohmann::json head = run("fir(n=12, kernel=tc) | vs(points=4, train=0.6) | eb", d.slice(0, 200));
  CHECK(part["diagnostics"]["vs"]["train_samples"] == 120);
  CHECK(part["hyperparameters"]["lambda"].get<double>() ==
        doctest::Approx(head["hyperparameters"]["lambda"].get<double>()).epsilon(1e-9));
  CHECK(part["validation_mse"].get<double>() == doctest::Approx(head["validation_mse"].get<double>()).epsilon(1e-9));
  CHECK_THROWS_AS((void)run("fir(n=12, kernel=tc) | vs(samples=300) | eb", d), bayesid::DataError);
  // The axes: β inside its box, λ over span^±1 in the user's units.
  const auto lam = info["axes"]["lambda"].get<std::vector<double>>();
  CHECK(lam.back() / lam.front() == doctest::Approx(1e6).epsilon(1e-9));
  for (const double b : info["axes"]["beta"].get<std::vector<double>>()) CHECK((b > 0 && b < 1));
}

TEST_CASE("vs says when its choice is at the end of an axis: β of a flat g at the top of the box's grid") {
  // g(k) = 0.3 for k = 1..30: TC explains it best with β → 1, beyond the grid's last β.
  const bayesid::Dataset flat = fir_record(VectorXd::Constant(30, 0.3), 400, 0.1, 7);
  const nlohmann::json r = run("fir(n=30, kernel=tc) | vs(points=4) | eb", flat);
  const auto betas = r["diagnostics"]["vs"]["axes"]["beta"].get<std::vector<double>>();
  REQUIRE(betas.size() == 4);
  CHECK(r["hyperparameters"]["beta"].get<double>() == betas.back());
  std::string all;
  for (const auto& w : r["diagnostics"]["warnings"]) all += w.get<std::string>() + "\n";
  MESSAGE(all);
  CHECK(all.find(fmt::format("vs: beta = {:.6g} is the largest value of its grid (4 values over", betas.back())) !=
        std::string::npos);
  CHECK(all.find("more vs(points=…)") != std::string::npos);
  // A fast-decaying g on a short record, the grid's defaults: an interior choice, nothing said.
  const nlohmann::json d = run("fir(n=40, kernel=tc) | vs | eb", fir_record(damped(40, 0.6), 150, 0.5, 7));
  const auto b = d["diagnostics"]["vs"]["axes"]["beta"].get<std::vector<double>>();
  const double chosen = d["hyperparameters"]["beta"].get<double>();
  CHECK((chosen > b.front() && chosen < b.back()));
  CHECK(d["diagnostics"]["warnings"].empty());
}

TEST_CASE("vs on random features: statistics once per τ, the validation MSE of a τ column against the naive one") {
  const bayesid::Dataset d = arm_record("arm(samples=140, seed=3)");
  const nlohmann::json r = run("rff(d=8, tau=3) | vs(points=3, span=10) | eb", d);
  const nlohmann::json& info = r["diagnostics"]["vs"];
  CHECK(info["grid_points"] == 9);  // ρ² and τ
  CHECK(info["statistics_built"] == 3);
  REQUIRE(r["outputs"].size() == 6);
  const double sigma2 = info["sigma2"].get<double>();
  // The τ = 3 column (the middle of its axis) against Φ(3) built by the model itself.
  const auto rff = bayesid::test::make_model("rff(d=8, tau=3)");
  const Index n_train = info["train_samples"].get<Index>();
  int checked = 0;
  for (const auto& row : info["table"]) {
    if (std::abs(row["tau"].get<double>() - 3.0) > 1e-12 * 3.0) continue;
    const double rho2 = row["lambda"].get<double>();  // ρ² of (6.26): the diag kernel's λ
    double sse = 0, rows = 0;
    for (Index k = 0; k < 6; ++k) {
      const bayesid::Regression t = rff->regression(d.slice(0, n_train), k);
      const bayesid::Regression v = rff->regression(d.slice(n_train, d.samples() - n_train), k);
      MatrixXd A = t.phi.transpose() * t.phi;
      A.diagonal().array() += sigma2 / rho2;
      const VectorXd theta = A.llt().solve(t.phi.transpose() * t.y);
      sse += (v.y - v.phi * theta).squaredNorm();
      rows += static_cast<double>(v.y.size());
    }
    CHECK(row["mse"].get<double>() == doctest::Approx(sse / rows).epsilon(1e-8));
    ++checked;
  }
  CHECK(checked == 3);
}

TEST_CASE("NP-VS and SP2-VS are one spec string each through the CLI, and vs refuses SP (its π has no range)") {
  const fs::path dir = bayesid::test::temp_dir("vs-cli");
  const bayesid::Dataset data = arm_record("arm(samples=150, seed=2)");
  std::string csv;
  for (const auto& name : data.input_names) csv += name + ",";
  csv += "fx,fy,fz,mx,my,mz\n";
  for (Index t = 0; t < data.samples(); ++t) {
    for (Index i = 0; i < data.inputs(); ++i) csv += fmt::format("{:.17g},", data.u(t, i));
    for (Index i = 0; i < 6; ++i) csv += fmt::format("{:.17g}{}", data.y(t, i), i < 5 ? "," : "\n");
  }
  bayesid::test::write_file(dir / "arm.csv", csv);
  const std::vector<std::string> io = {"--data", (dir / "arm.csv").string(), "--input",
                                       "q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4", "--output",
                                       "fx,fy,fz,mx,my,mz"};
  const auto fit = [&](const std::string& spec) {
    std::vector<std::string> args = {"fit", "--spec", spec};
    args.insert(args.end(), io.begin(), io.end());
    return bayesid::test::run_cli(args);
  };
  for (const std::string spec : {"rff(d=10, tau=3) | vs(points=3) | eb",
                                 "rff(d=10, tau=3, rbd=ls, robot='icub-right-arm') | vs(points=3) | eb"}) {
    CAPTURE(spec);
    const auto res = fit(spec);
    CAPTURE(res.err);
    REQUIRE(res.code == 0);
    const nlohmann::json r = nlohmann::json::parse(res.out);
    REQUIRE(r["outputs"].size() == 6);
    CHECK(r["diagnostics"]["vs"]["validation_mse"].get<double>() > 0);
    CHECK(r["diagnostics"]["vs"]["grid_points"] == 9);
    for (const auto& channel : r["outputs"]) CHECK(channel.contains("theta"));
  }
  // SP's π has no range to grid: one line, exit 2, naming it.
  const auto sp = fit("rff(d=10, tau=3, rbd=mean, robot='icub-right-arm') | vs | eb");
  CHECK(sp.code == 2);
  CHECK(sp.err.find("spec error: vs cannot grid the hyperparameter 'pi1'") == 0);
}

TEST_CASE("on short records ML tunes no worse than VS (thesis §6.5: VS is worse in the first seconds)") {
  // Eight FIR records of 150 samples: the mean impulse-response fit of ml | eb is at least
  // that of vs | eb, which gives up 30 % of the samples to validation.
  double ml = 0, vs = 0;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    const VectorXd g = damped(20, 0.8);
    const bayesid::Dataset d = fir_record(g, 150, 0.5, 100 + seed);
    bayesid::RunOptions o;
    o.truth = g;
    ml += run("fir(n=20, kernel=tc) | ml | eb", d, o)["fit"].get<double>();
    vs += run("fir(n=20, kernel=tc) | vs | eb", d, o)["fit"].get<double>();
  }
  CHECK(ml / 8 >= vs / 8);
}

TEST_CASE("vs: bad parameters and records are one clear error before the work") {
  using bayesid::test::spec_error;
  CHECK(spec_error("fir(n=5, kernel=tc) | vs(points=0) | eb").find("points") != std::string::npos);
  CHECK(spec_error("fir(n=5, kernel=tc) | vs(train=1) | eb").find("train") != std::string::npos);
  CHECK(spec_error("fir(n=5, kernel=tc) | vs(span=0.5) | eb").find("span") != std::string::npos);
  CHECK(spec_error("fir(n=5, kernel=tc) | vs(points=20, max_points=100) | eb").find("max_points") !=
        std::string::npos);
  CHECK(spec_error("fir(n=5, kernel=tc) | vs | eb") == "no spec error");
  // Too few samples to train the model: a data error naming the split.
  const bayesid::Dataset d = fir_record(damped(10), 40, 0.1, 3);
  try {
    (void)run("fir(n=30, kernel=tc) | vs | eb", d);
    FAIL("no error");
  } catch (const bayesid::DataError& e) {
    CHECK(std::string(e.what()).find("vs(train=0.7)") != std::string::npos);
  }
}
