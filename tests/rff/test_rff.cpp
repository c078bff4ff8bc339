// The random-feature model `rff` (thesis §6.3.1–6.3.2, eq. 6.17–6.18, 6.26–6.29): the feature
// inner product against the Gaussian kernel it approximates, ∂Stats/∂τ and the evidence's τ
// gradient against central finite differences, the shared fit against per-output fits, NP-ML
// through the CLI, and the spec errors of bad parameters.
#include <fmt/format.h>

#include <bayesid/core.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/testing.hpp>
#include <doctest/doctest.h>
#include <nlohmann/json.hpp>
#include <algorithm>
#include <limits>
#include <random>

#include "pipeline_support.hpp"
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

// y_k = f_k(u) + noise: two outputs of a smooth static map of two inputs.
Dataset static_map(Index N, std::uint64_t seed, double noise = 0.05) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset d;
  d.source = "static-map";
  d.input_names = {"u1", "u2"};
  d.output_names = {"y1", "y2"};
  d.u.resize(N, 2);
  d.y.resize(N, 2);
  for (Index t = 0; t < N; ++t) {
    const double a = normal(rng), b = normal(rng);
    d.u(t, 0) = a;
    d.u(t, 1) = b;
    d.y(t, 0) = std::sin(a) + 0.5 * b * b + noise * normal(rng);
    d.y(t, 1) = std::cos(a + b) - 0.3 * a + noise * normal(rng);
  }
  return d;
}

double rel(double a, double b) { return std::abs(a - b) / std::max({std::abs(a), std::abs(b), 1e-300}); }

std::string num(double x) { return fmt::format("{:.17g}", x); }

// A two-input, two-output record as the CLI reads it (u1, u2, y1, y2).
void write_csv(const fs::path& file, const Dataset& data) {
  std::string csv = "u1,u2,y1,y2\n";
  for (Index t = 0; t < data.samples(); ++t)
    csv += fmt::format("{},{},{},{}\n", num(data.u(t, 0)), num(data.u(t, 1)), num(data.y(t, 0)), num(data.y(t, 1)));
  bayesid::test::write_file(file, csv);
}

}  // namespace

TEST_CASE("φ(x)ᵀφ(x') tends to exp(−‖x − x'‖²/(2τ²)) like 1/√d, and φ(x)ᵀφ(x) = 1") {
  const Dataset data = static_map(40, 3);
  const double tau = 0.8;
  MatrixXd K(40, 40);
  for (Index i = 0; i < 40; ++i)
    for (Index j = 0; j < 40; ++j) K(i, j) = std::exp(-(data.u.row(i) - data.u.row(j)).squaredNorm() / (2 * tau * tau));
  std::vector<double> errors;
  for (const int d : {50, 800, 12800}) {
    const MatrixXd phi = make_model(fmt::format("rff(d={}, seed=7, tau={})", d, tau))->regression(data, 0).phi;
    REQUIRE(phi.cols() == 2 * d);
    const MatrixXd approx = phi * phi.transpose();
    CHECK((approx.diagonal().array() - 1.0).abs().maxCoeff() <= 1e-12);  // cos² + sin²
    errors.push_back(std::sqrt((approx - K).squaredNorm() / (40.0 * 40.0)));
  }
  CAPTURE(errors[0]);
  CAPTURE(errors[1]);
  CAPTURE(errors[2]);
  // 16× the features: the error should shrink about 4× (1/√d); allow 2×..10×.
  for (std::size_t i = 0; i + 1 < errors.size(); ++i) {
    CHECK(errors[i + 1] < errors[i] / 2.0);
    CHECK(errors[i + 1] > errors[i] / 10.0);
  }
  CHECK(errors.back() < 0.03);
  // The frequencies are a function of the seed: another seed, other features.
  const MatrixXd a = make_model("rff(d=10, seed=1)")->regression(data, 0).phi, b = make_model("rff(d=10, seed=2)")->regression(data, 0).phi;
  CHECK((a - make_model("rff(d=10, seed=1)")->regression(data, 0).phi).norm() == 0.0);
  CHECK((a - b).norm() > 0.1);
}

TEST_CASE("Φ is d^{-1/2}[cos(ωᵀx/τ), sin(ωᵀx/τ)] to rounding, and a row's features have the same bits wherever it stands") {
  // The model evaluates the trigonometry 4 (or 2) angles at a time (plugins/rff/trig.hpp,
  // glibc's libmvec), the last few of a column padded into one vector. The reference here is
  // the scalar libm; the frequencies are drawn as the plugin documents (ω_j ~ N(0, I), row by
  // row from mt19937_64(seed)).
  const Index N = 7, d = 5;  // 7 rows: a padded tail for 4 and for 2 lanes
  const Dataset data = static_map(N, 11);
  const double tau = 0.37;
  const MatrixXd phi = make_model(fmt::format("rff(d={}, seed=9, tau={})", d, tau))->regression(data, 0).phi;
  std::mt19937_64 rng(9);
  std::normal_distribution<double> normal;
  MatrixXd omega(d, 2);
  for (Index j = 0; j < d; ++j)
    for (Index i = 0; i < 2; ++i) omega(j, i) = normal(rng);
  double worst = 0;
  for (Index t = 0; t < N; ++t)
    for (Index j = 0; j < d; ++j) {
      const double a = data.u.row(t).dot(omega.row(j)) / tau, s = 1.0 / std::sqrt(static_cast<double>(d));
      worst = std::max({worst, std::abs(phi(t, j) - s * std::cos(a)), std::abs(phi(t, d + j) - s * std::sin(a))});
    }
  CAPTURE(worst);
  CHECK(worst <= 4 * std::numeric_limits<double>::epsilon());  // |φ| ≤ d^{-1/2}: a few ulp
  // One row alone (the padded path only) and the same row among the others: the same bits.
  const auto model = make_model(fmt::format("rff(d={}, seed=9, tau={})", d, tau));
  for (Index t = 0; t < N; ++t) {
    const MatrixXd one = model->regression(data.slice(t, 1), 0).phi;
    CHECK((one.row(0) - phi.row(t)).cwiseAbs().maxCoeff() == 0.0);
  }
}

TEST_CASE("∂Stats/∂τ against central finite differences, with and without bias, one and all outputs") {
  const Dataset data = static_map(60, 4);
  for (const bool bias : {false, true}) {
    const auto m = make_model(fmt::format("rff(d=15, seed=3, tau=1.5, bias={})", bias));
    const bayesid::Prior prior = m->prior(data);
    REQUIRE(prior.hyper_count() == 2);
    CHECK(prior.hyperparameters()[1].name == "tau");
    VectorXd eta = prior.initial();
    eta(1) = 1.3;
    for (const Index output : {Model::all_outputs, Index{1}}) {
      CAPTURE(bias);
      CAPTURE(output);
      std::vector<Stats> dirs;
      const Stats s = m->statistics_at(data, output, eta, &dirs);
      REQUIRE(dirs.size() == 2);
      CHECK(dirs[0].dim() == 0);  // Φ does not depend on λ
      const Stats& ds = dirs[1];
      const double h = 1e-5;
      VectorXd up = eta, down = eta;
      up(1) += h;
      down(1) -= h;
      const Stats su = m->statistics_at(data, output, up, nullptr), sd = m->statistics_at(data, output, down, nullptr);
      const MatrixXd dR = (su.R - sd.R) / (2 * h);
      const VectorXd dr = (su.r - sd.r) / (2 * h);
      CHECK((ds.R - dR).norm() <= 1e-7 * dR.norm());
      CHECK((ds.r - dr).norm() <= 1e-7 * dr.norm());
      CHECK(ds.yy == 0.0);
      if (output == Model::all_outputs) {
        REQUIRE(s.outputs() == 2);
        const MatrixXd drm = (su.r_more - sd.r_more) / (2 * h);
        CHECK((ds.r_more - drm).norm() <= 1e-7 * drm.norm());
      } else {
        CHECK(s.outputs() == 1);
      }
    }
    // statistics() is statistics_at the prior's initial η.
    const Stats a = m->statistics(data, Model::all_outputs), b = m->statistics_at(data, Model::all_outputs, prior.initial(), nullptr);
    CHECK((a.R - b.R).norm() == 0.0);
  }
}

TEST_CASE("the evidence's τ gradient through Φ(τ) against central finite differences of the value") {
  const Dataset data = static_map(80, 5);
  const auto m = make_model("rff(d=20, seed=2, tau=1)");
  const bayesid::Prior prior = m->prior(data);
  for (const double tau : {0.4, 1.0, 2.5}) {
    VectorXd eta(2);
    eta << 0.7, tau;
    const double sigma2 = 0.02;
    std::vector<Stats> dirs;
    Stats live = m->statistics_at(data, Model::all_outputs, eta, &dirs);
    bayesid::MarginalLikelihood ml(live, prior);
    bayesid::Evidence ev;
    ml.evaluate(eta, sigma2, dirs, ev);
    const auto value = [&](const VectorXd& x) {
      const Stats s = m->statistics_at(data, Model::all_outputs, x, nullptr);
      bayesid::MarginalLikelihood f(s, prior);
      return f.evaluate(x, sigma2, false).value;
    };
    CAPTURE(tau);
    for (Index j = 0; j < 2; ++j) {
      const double h = 1e-5 * eta(j);
      VectorXd up = eta, down = eta;
      up(j) += h;
      down(j) -= h;
      const double fd = (value(up) - value(down)) / (2 * h);
      CAPTURE(j);
      CHECK(rel(ev.d_eta(j), fd) <= 1e-6);
    }
    CHECK(rel(ev.value, value(eta)) <= 1e-12);
  }
}

TEST_CASE("rff | fixed | eb on two outputs equals each output fitted alone at the same η, σ²") {
  const Dataset data = static_map(150, 6);
  const std::string fixed = "fixed(lambda=0.5, tau=1.2, sigma2=0.01)";
  const auto pipeline = bayesid::Pipeline::build("rff(d=25, seed=4) | " + fixed + " | eb", bayesid::Registry::instance());
  const nlohmann::json r = pipeline.run(data).to_json();
  REQUIRE(r["shared_outputs"].get<bool>());
  REQUIRE(r["outputs"].size() == 2);
  double sum = 0.0;
  for (Index k = 0; k < 2; ++k) {
    Dataset one = data;
    one.y = data.y.col(k);
    one.output_names = {data.output_names[static_cast<std::size_t>(k)]};
    const nlohmann::json rk = pipeline.run(one).to_json();
    sum += rk["evidence"].get<double>();
    const nlohmann::json& ck = rk.contains("outputs") ? rk["outputs"][0] : rk;
    const VectorXd a = json_vector(r["outputs"][static_cast<std::size_t>(k)]["theta"]);
    const VectorXd b = json_vector(ck["theta"]);
    CAPTURE(k);
    REQUIRE(a.size() == 50);
    CHECK((a - b).norm() <= 1e-10 * b.norm());
    CHECK((json_vector(r["outputs"][static_cast<std::size_t>(k)]["theta_std"]) - json_vector(ck["theta_std"])).norm() <=
          1e-10 * json_vector(ck["theta_std"]).norm());
  }
  // The joint evidence is the sum of the single-output ones (one factorisation for both).
  CHECK(r["evidence"].get<double>() == doctest::Approx(sum).epsilon(1e-10));

}

TEST_CASE("NP-ML from one spec string through the CLI: ml tunes ρ², τ on the joint evidence of every output") {
  const fs::path dir = bayesid::test::temp_dir("rff-cli");
  const Dataset data = static_map(300, 8);
  write_csv(dir / "d.csv", data);
  const auto res = bayesid::test::run_cli({"fit", "--spec", "rff(d=40, seed=1, tau=1) | ml | eb", "--data",
                                           (dir / "d.csv").string(), "--input", "u1,u2", "--output", "y1,y2", "--out",
                                           (dir / "r.json").string()});
  CAPTURE(res.err);
  REQUIRE(res.code == 0);
  const nlohmann::json r = nlohmann::json::parse(bayesid::test::read_file(dir / "r.json"));
  CHECK(r["shared_outputs"].get<bool>());
  REQUIRE(r["outputs"].size() == 2);
  CHECK(r["spec"].get<std::string>().find("rff(d=40, seed=1, tau=1") == 0);
  const nlohmann::json& h = r["outputs"][0]["hyperparameters"];
  const double tau = h["tau"].get<double>(), lambda = h["lambda"].get<double>();
  CHECK(tau > 0.0);
  CHECK(r["outputs"][1]["hyperparameters"]["tau"].get<double>() == tau);
  // ml's optimum: the joint evidence is no better at nearby τ (rebuilt with the model).
  const auto m = make_model("rff(d=40, seed=1, tau=1)");
  const bayesid::Prior prior = m->prior(data);
  const double sigma2 = r["outputs"][0]["sigma2"].get<double>();
  const auto value = [&](double t) {
    VectorXd eta(2);
    eta << lambda, t;
    const Stats s = m->statistics_at(data, Model::all_outputs, eta, nullptr);
    bayesid::MarginalLikelihood f(s, prior);
    return f.evaluate(eta, sigma2, false).value;
  };
  const double at = value(tau);
  CHECK(at == doctest::Approx(r["evidence"].get<double>()).epsilon(1e-9));
  for (const double f : {0.9, 1.1}) CHECK(value(tau * f) >= at - 1e-6 * std::abs(at));
  // The smooth map is learnt: the residual variance is near the noise's 0.05².
  CHECK(sigma2 < 4 * 0.05 * 0.05);
}

TEST_CASE("rff | ml on no more rows than features: a data error naming the record (exit 3), not a numerical one, and sigma2=hyper fits") {
  const fs::path dir = bayesid::test::temp_dir("rff-short");
  write_csv(dir / "short.csv", static_map(12, 8));
  const auto fit = [&](const std::string& spec) {
    return bayesid::test::run_cli({"fit", "--spec", spec, "--data", (dir / "short.csv").string(), "--input", "u1,u2",
                                   "--output", "y1,y2"});
  };
  const auto ls = fit("rff(d=10, seed=1) | ml | eb");  // c = 20 regressors for 12 rows
  CAPTURE(ls.err);
  CHECK(ls.code == 3);
  CHECK(ls.err.find("short.csv") != std::string::npos);
  CHECK(ls.err.find("12 rows for 20 regressors") != std::string::npos);
  CHECK(ls.err.find("sigma2=hyper") != std::string::npos);
  CHECK(std::count(ls.err.begin(), ls.err.end(), '\n') == 1);
  const auto hyper = fit("rff(d=10, seed=1) | ml(sigma2=hyper) | eb");
  CAPTURE(hyper.err);
  CHECK(hyper.code == 0);
}

TEST_CASE("ml says when τ ends on its bound: a linear map's evidence grows toward the flat kernel, a curved one's does not") {
  // y = 0.7 u1 − 0.4 u2 + noise: the features' linear limit (τ → ∞ with ρ²/τ² fixed: cos ≈ 1,
  // sin(ωᵀx/τ) ≈ ωᵀx/τ) explains it best, so the evidence still improves at τ's upper bound.
  Dataset linear = static_map(300, 9);
  for (Index t = 0; t < linear.samples(); ++t) {
    linear.y(t, 0) = 0.7 * linear.u(t, 0) - 0.4 * linear.u(t, 1) + 1e-3 * std::sin(17.0 * t);
    linear.y(t, 1) = -0.2 * linear.u(t, 0) + 0.9 * linear.u(t, 1) + 1e-3 * std::cos(13.0 * t);
  }
  const auto pipeline = bayesid::Pipeline::build("rff(d=30, seed=2, tau=1) | ml | eb", bayesid::Registry::instance());
  const auto warnings = [](const nlohmann::json& r) {
    std::string all;
    for (const auto& w : r["diagnostics"]["warnings"]) all += w.get<std::string>() + "\n";
    return all;
  };
  const nlohmann::json flat = pipeline.run(linear).to_json();
  const nlohmann::json& h = flat["outputs"][0]["hyperparameters"];
  MESSAGE("linear map: " << h.dump() << " " << warnings(flat));
  // Within 1% of the bound (in log τ, the optimiser's coordinate): said, with the range in user units.
  const std::string w = warnings(flat);
  CHECK(w.find("ml: tau = ") != std::string::npos);
  CHECK(w.find("is on the boundary of its range") != std::string::npos);
  const auto open = w.find("range [", w.find("ml: tau = "));
  REQUIRE(open != std::string::npos);
  const double upper = std::stod(w.substr(w.find(", ", open) + 2));
  CHECK(std::abs(std::log(h["tau"].get<double>() / upper)) <= 1e-2);

  // The curved map of static_map: an interior τ, no warning about it.
  const nlohmann::json curved = pipeline.run(static_map(300, 9)).to_json();
  MESSAGE("curved map: " << curved["outputs"][0]["hyperparameters"].dump() << " " << warnings(curved));
  CHECK(warnings(curved).find("tau") == std::string::npos);
}

TEST_CASE("validation scores rff at the tuned τ (regression_at): the same as a run whose spec starts at τ̂") {
  const fs::path dir = bayesid::test::temp_dir("rff-split");
  const Dataset data = static_map(300, 9);
  write_csv(dir / "d.csv", data);
  const auto fit = [&](const std::string& spec) {
    const auto res = bayesid::test::run_cli({"fit", "--spec", spec, "--data", (dir / "d.csv").string(), "--input",
                                             "u1,u2", "--output", "y1,y2", "--split", "0.7", "--out",
                                             (dir / "r.json").string()});
    CAPTURE(res.err);
    REQUIRE(res.code == 0);
    return nlohmann::json::parse(bayesid::test::read_file(dir / "r.json"));
  };
  // A far start (τ = 0.05): ml moves τ a long way; the held-out rows must see Φ(τ̂).
  const nlohmann::json tuned = fit("rff(d=30, seed=2, tau=0.05) | ml | eb");
  const nlohmann::json& h = tuned["outputs"][0]["hyperparameters"];
  const double tau = h["tau"].get<double>(), lambda = h["lambda"].get<double>();
  const double sigma2 = tuned["outputs"][0]["sigma2"].get<double>();
  CHECK(tau > 0.2);
  const nlohmann::json same = fit(fmt::format("rff(d=30, seed=2, tau={}) | fixed(lambda={}, tau={}, sigma2={}) | eb",
                                              num(tau), num(lambda), num(tau), num(sigma2)));
  for (std::size_t k = 0; k < 2; ++k) {
    CAPTURE(k);
    const auto& a = tuned["outputs"][k]["validation"];
    const auto& b = same["outputs"][k]["validation"];
    CHECK(a["prediction_fit"].get<double>() == doctest::Approx(b["prediction_fit"].get<double>()).epsilon(1e-9));
    CHECK(a["simulation_fit"].get<double>() == doctest::Approx(a["prediction_fit"].get<double>()).epsilon(1e-12));
    // the smooth map, learnt (Φ at the spec's τ = 0.05 would be a different, nearly white regressor)
    CHECK(a["prediction_fit"].get<double>() > 50.0);
  }
}

TEST_CASE("bayesid check: rff and rls pass the conformance checks of their kinds") {
  for (const auto& args : {std::vector<std::string>{"check", "model", "rff(d=20)"},
                           std::vector<std::string>{"check", "model", "rff(d=5, bias=true, tau=0.3)"},
                           std::vector<std::string>{"check", "model", "rff(d=5, locations=fva, lags=3)"},
                           std::vector<std::string>{"check", "model", "rff(d=5, locations=fsf, lags=2, features=4)"},
                           std::vector<std::string>{"check", "stage", "rls(forget=0.99, horizon=5)"}}) {
    const auto res = bayesid::test::run_cli(args);
    CAPTURE(args[2]);
    CAPTURE(res.out);
    CAPTURE(res.err);
    CHECK(res.code == 0);
  }
}

namespace {
// A model that forwards everything to another (rff): the tests' doubles override a part.
class Forwarding : public bayesid::Model {
 public:
  explicit Forwarding(std::shared_ptr<const Model> m) : m_(std::move(m)) {}
  Index dim(const Dataset& d) const override { return m_->dim(d); }
  Index min_samples(const Dataset& d) const override { return m_->min_samples(d); }
  bool shares_outputs(const Dataset& d) const override { return m_->shares_outputs(d); }
  bool regressors_depend_on_hyperparameters() const override { return true; }
  bayesid::Regression regression(const Dataset& d, Index o) const override { return m_->regression(d, o); }
  bayesid::Regression regression_at(const Dataset& d, Index o, const VectorXd& e) const override {
    return m_->regression_at(d, o, e);
  }
  Stats statistics(const Dataset& d, Index o) const override { return m_->statistics(d, o); }
  Stats statistics_at(const Dataset& d, Index o, const VectorXd& e, std::vector<Stats>* s) const override {
    return m_->statistics_at(d, o, e, s);
  }
  bool rows_at(const Dataset& d, Index o, const VectorXd& e, Stats& s, bayesid::RowDirections& rows) const override {
    return m_->rows_at(d, o, e, s, rows);
  }
  bayesid::Prior prior(const Dataset& d) const override { return m_->prior(d); }
  VectorXd predict(const VectorXd& t, const Dataset& d, Index o) const override { return m_->predict(t, d, o); }
  VectorXd simulate(const VectorXd& t, const Dataset& d, Index o) const override { return m_->simulate(t, d, o); }
  Index impulse_length() const override { return m_->impulse_length(); }

 private:
  std::shared_ptr<const Model> m_;
};

// rff with rows_at's ∂Φ/∂τ 1% off: check_model must name it.
class SkewedRows final : public Forwarding {
 public:
  using Forwarding::Forwarding;
  bool rows_at(const Dataset& d, Index o, const VectorXd& e, Stats& s, bayesid::RowDirections& rows) const override {
    if (!Forwarding::rows_at(d, o, e, s, rows)) return false;
    rows.dphi[1] *= 1.01;  // τ
    return true;
  }
};
}  // namespace

TEST_CASE("check_model compares rows_at with statistics_at (plugin API 13): rff conforms, a wrong ∂Φ/∂τ is named") {
  const Dataset data = static_map(80, 6);
  const std::shared_ptr<const Model> rff = make_model("rff(d=8, seed=3, tau=0.9)");
  const auto good = bayesid::testing::check_model(*rff, data);
  CHECK_MESSAGE(good.empty(), bayesid::testing::describe(good));
  const auto bad = bayesid::testing::check_model(SkewedRows(rff), data);
  REQUIRE(bad.size() == 1);
  CHECK(bad.front().property == "rows_at");
  CHECK(bad.front().hyperparameter == "tau");
}

TEST_CASE("bad rff parameters are one-line spec errors (exit 2) before any data are read") {
  for (const std::string spec : {"rff(d=0) | ml | eb", "rff(d=100000) | ml | eb", "rff(tau=0) | ml | eb",
                                 "rff(tau=-1) | ml | eb", "rff(seed=-1) | ml | eb", "rff(d=1.5) | ml | eb"}) {
    CAPTURE(spec);
    const auto res = bayesid::test::run_cli({"fit", "--spec", spec, "--data", "/nonexistent/data.csv"});
    CHECK(res.code == 2);
    CHECK(res.err.find("spec") != std::string::npos);
    CHECK(res.err.find("nonexistent") == std::string::npos);
  }
  CHECK_THROWS_AS((void)bayesid::Pipeline::build("rff(tau=1e999) | ml | eb", bayesid::Registry::instance()),
                  bayesid::SpecError);
}

TEST_CASE("rff(scale=[s]) is rff on the inputs x ⊘ s: Φ, the statistics and ∂Stats/∂τ, with and without locations") {
  const Dataset data = static_map(50, 9);
  Dataset divided = data;
  const VectorXd s = (VectorXd(2) << 0.25, 3.0).finished();
  for (Index j = 0; j < 2; ++j) divided.u.col(j) /= s(j);
  for (const std::string extra : {"", ", locations=fva, lags=4, ts=0.1", ", locations=fsf, features=2, lags=3"}) {
    CAPTURE(extra);
    const auto scaled = make_model(fmt::format("rff(d=12, seed=5, tau=0.8, scale=[0.25, 3]{})", extra));
    const auto plain = make_model(fmt::format("rff(d=12, seed=5, tau=0.8{})", extra));
    VectorXd eta = plain->prior(divided).initial();
    eta(1) = 1.1;  // τ
    std::vector<Stats> ds, dp;
    const Stats a = scaled->statistics_at(data, Model::all_outputs, eta, &ds);
    const Stats b = plain->statistics_at(divided, Model::all_outputs, eta, &dp);
    CHECK((a.R - b.R).norm() <= 1e-12 * b.R.norm());
    CHECK((a.r_more - b.r_more).norm() <= 1e-12 * b.r_more.norm());
    REQUIRE(ds.size() == dp.size());
    for (std::size_t i = 1; i < ds.size(); ++i) {
      CAPTURE(i);
      CHECK((ds[i].R - dp[i].R).norm() <= 1e-11 * dp[i].R.norm());
      CHECK((ds[i].r - dp[i].r).norm() <= 1e-11 * std::max(1.0, dp[i].r.norm()));
    }
    const auto ra = scaled->regression_at(data, 1, eta), rb = plain->regression_at(divided, 1, eta);
    CHECK((ra.phi - rb.phi).norm() <= 1e-12 * rb.phi.norm());
    // The scale changes the model: without it the same η gives other features.
    const auto rc = plain->regression_at(data, 1, eta);
    CHECK((ra.phi - rc.phi).norm() > 1e-3 * rc.phi.norm());
  }
}

TEST_CASE("rff(scale=…): a bad scale is a spec error, one per input or a data error naming the record's inputs") {
  for (const std::string spec : {"rff(scale=[1, 0]) | ml | eb", "rff(scale=[1, -2]) | ml | eb",
                                 "rff(scale=[]) | ml | eb", "rff(scale=2) | ml | eb", "rff(scale=[1, 1e999]) | ml | eb"}) {
    CAPTURE(spec);
    const auto res = bayesid::test::run_cli({"fit", "--spec", spec, "--data", "/nonexistent/data.csv"});
    CHECK(res.code == 2);
    CHECK(res.err.find("scale") != std::string::npos);
    CHECK(res.err.find("nonexistent") == std::string::npos);
  }
  const fs::path csv = bayesid::test::temp_dir("rff-scale") / "map.csv";
  write_csv(csv, static_map(40, 2));
  const auto res = bayesid::test::run_cli({"fit", "--spec", "rff(d=10, scale=[1, 2, 3]) | ml | eb", "--data", csv.string(),
                                           "--input", "u1,u2", "--output", "y1,y2"});
  CAPTURE(res.err);
  CHECK(res.code == 3);
  CHECK(res.err.find("divides 3 inputs, but the record has 2 (u1, u2)") != std::string::npos);
  CHECK(std::count(res.err.begin(), res.err.end(), '\n') == 1);
}

namespace {
// rff, counting the calls that build statistics (statistics_at, rows_at).
class CountingModel final : public Forwarding {
 public:
  using Forwarding::Forwarding;
  Stats statistics_at(const Dataset& d, Index o, const VectorXd& e, std::vector<Stats>* s) const override {
    ++built;
    return Forwarding::statistics_at(d, o, e, s);
  }
  bool rows_at(const Dataset& d, Index o, const VectorXd& e, Stats& s, bayesid::RowDirections& rows) const override {
    if (!offer_rows) return false;
    ++built;
    return Forwarding::rows_at(d, o, e, s, rows);
  }
  mutable int built = 0;
  bool offer_rows = true;  // false: ml takes ∂Stats from statistics_at
};
}  // namespace

TEST_CASE("ml rebuilds rff's statistics only where τ moved, and reports the evidence of its η (the statistics it keeps are never stale)") {
  // The linear map of the test above: τ ends on its bound, where the optimiser holds it and
  // moves ρ² alone; the grid's ρ² axis shares each τ. With rows (API 13) and with ∂Stats (a
  // model that offers no rows).
  Dataset linear = static_map(300, 9);
  for (Index t = 0; t < linear.samples(); ++t) {
    linear.y(t, 0) = 0.7 * linear.u(t, 0) - 0.4 * linear.u(t, 1) + 1e-3 * std::sin(17.0 * t);
    linear.y(t, 1) = -0.2 * linear.u(t, 0) + 0.9 * linear.u(t, 1) + 1e-3 * std::cos(13.0 * t);
  }
  for (const bool rows : {true, false}) {
    CAPTURE(rows);
    const auto model = std::make_shared<CountingModel>(make_model("rff(d=30, seed=2, tau=1)"));
    model->offer_rows = rows;
    bayesid::Workspace ws(linear, Model::all_outputs, 0);
    ws.set_model(model);
    const auto stage = bayesid::Registry::instance().create<bayesid::Stage>(
        *bayesid::Registry::instance().bind_text("ml", bayesid::Kind::stage));
    model->built = 0;
    stage->run(ws);
    const int evaluations = ws.diagnostics["ml"]["evaluations"].get<int>();
    MESSAGE(std::string(rows ? "rows" : "∂Stats") << ": " << model->built << " statistics for " << evaluations << " evaluations, "
                                       << ws.diagnostics["ml"]["message"].get<std::string>());
    CHECK(model->built < evaluations);
    REQUIRE(ws.eta);
    REQUIRE(ws.sigma2);
    const Stats at = model->statistics_at(linear, Model::all_outputs, *ws.eta, nullptr);
    const bayesid::Prior prior = model->prior(linear);
    bayesid::MarginalLikelihood fresh(at, prior);
    CHECK(rel(ws.result["evidence"].get<double>(), fresh.evaluate(*ws.eta, *ws.sigma2, false).value) <= 1e-10);
  }
}
