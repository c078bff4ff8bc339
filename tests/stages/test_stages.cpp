// The stages ml, eb and fixed through Pipeline::build and the real plugins: ml's
// optimum against a dense brute-force grid, σ² as a hyperparameter, the two optimizers
// against each other, boundary warnings, diagnostics and numerical failures; eb's
// posterior against the core and the naive closed form (2.59); fixed's checks.
#include <Eigen/Dense>
#include <bayesid/error.hpp>
#include <limits>
#include <optional>

#include "common.hpp"
#include "../../plugins/ml/basins.hpp"
#include "support.hpp"

using namespace stages_test;
using bayesid::Dataset;

namespace {

/// Statistics and prior of a model for a record, and the least-squares σ² (sigma2=ls).
struct Problem {
  std::shared_ptr<bayesid::Model> m;
  bayesid::Stats stats;
  bayesid::Prior prior;
  double sigma2_ls = 0;
  Problem(const std::string& model_spec, const Dataset& data)
      : m(model(model_spec)), stats(m->statistics(data, 0)), prior(m->prior(data)) {
    sigma2_ls = bayesid::least_squares(stats).sigma2;
  }
};

/// n points from lo to hi, evenly spaced (log-spaced when log is set).
std::vector<double> axis(double lo, double hi, int n, bool log = false) {
  std::vector<double> a;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / (n - 1);
    a.push_back(log ? std::exp(std::log(lo) + s * (std::log(hi) - std::log(lo))) : lo + s * (hi - lo));
  }
  return a;
}

/// The smallest −2 log p(Y | η, σ²_LS) over the product of the axes (η in prior order).
double grid_minimum(Problem& p, const std::vector<std::vector<double>>& axes, VectorXd* arg = nullptr) {
  bayesid::MarginalLikelihood ml(p.stats, p.prior);
  double best = std::numeric_limits<double>::infinity();
  std::vector<std::size_t> at(axes.size(), 0);
  VectorXd eta(static_cast<Index>(axes.size()));
  for (;;) {
    for (std::size_t j = 0; j < axes.size(); ++j) eta(static_cast<Index>(j)) = axes[j][at[j]];
    try {
      const double v = ml.evaluate(eta, p.sigma2_ls, false).value;
      if (v < best) {
        best = v;
        if (arg) *arg = eta;
      }
    } catch (const bayesid::NumericalError&) {
    }
    std::size_t j = 0;
    for (; j < axes.size(); ++j) {
      if (++at[j] < axes[j].size()) break;
      at[j] = 0;
    }
    if (j == axes.size()) break;
  }
  return best;
}

std::vector<std::string> warnings(const nlohmann::json& result) {
  return result.at("diagnostics").at("warnings").get<std::vector<std::string>>();
}

bool any_contains(const std::vector<std::string>& list, const std::string& part) {
  for (const auto& s : list)
    if (contains(s, part)) return true;
  return false;
}

void expect_spec_error(const std::string& spec, const Dataset& data, const std::string& offending,
                       const std::vector<std::string>& parts, std::size_t from = 0) {
  CAPTURE(spec);
  try {
    (void)run(spec, data);
    FAIL("no SpecError");
  } catch (const bayesid::SpecError& e) {
    CAPTURE(e.report());
    CHECK(e.spec() == spec);
    CHECK(e.position() == spec.find(offending, from));
    CHECK(e.length() == offending.size());
    for (const auto& part : parts) CHECK(contains(e.message(), part));
  }
}

}  // namespace

// ------------------------------------------------------------------ ml

TEST_CASE("ml finds the global optimum: no point of a dense (lambda, beta) or (c, lambda, rho) grid is better") {
  // Small problems where the grid can be dense: n = 20 lags, N = 150 rows. For the
  // scale the grid spans twelve decades around the LS scale, shapes cover their box.
  struct Case {
    std::string model_spec;
    Dataset data;
  };
  std::vector<Case> cases;
  for (std::size_t i = 0; i < 3; ++i) {
    cases.push_back({"fir(n=20, kernel=tc)", bank_record("bank(systems=3, N=150, seed=11)", i).data});
    cases.push_back({"fir(n=20, kernel=dc)", bank_record("bank(systems=3, N=150, seed=11)", i).data});
  }
  cases.push_back({"fir(n=20, kernel=tc)", fir_record(damped(20, 0.9), 150, 1.0, 5)});
  cases.push_back({"fir(n=20, kernel=dc)", fir_record(damped(20, 0.6), 150, 0.3, 6)});
  for (auto& c : cases) {
    CAPTURE(c.model_spec);
    Problem p(c.model_spec, c.data);
    const bool dc = contains(c.model_spec, "dc");
    const double scale = bayesid::least_squares(p.stats).theta.cwiseAbs2().maxCoeff();
    std::vector<std::vector<double>> axes;
    axes.push_back(axis(scale * 1e-8, scale * 1e4, dc ? 36 : 90, true));
    axes.push_back(axis(0.02, 0.995, dc ? 36 : 90));
    if (dc) axes.push_back(axis(-0.98, 0.98, 25));
    VectorXd arg;
    const double grid = grid_minimum(p, axes, &arg);
    const nlohmann::json r = run(c.model_spec + " | ml", c.data);
    const double found = r["evidence"].get<double>();
    MESSAGE(c.model_spec << ": ml " << num(found) << ", grid " << num(grid) << " at " << arg.transpose());
    // The grid's best point is some point of the box, so the global minimum is at most it.
    CHECK(found <= grid + 1e-9 * std::abs(grid));
    // And the reported evidence is the evidence at the reported η.
    bayesid::MarginalLikelihood ml(p.stats, p.prior);
    CHECK(ml.evaluate(eta_of(r, p.prior), p.sigma2_ls, false).value == doctest::Approx(found).epsilon(1e-12));
    CHECK(r["sigma2"].get<double>() == doctest::Approx(p.sigma2_ls).epsilon(1e-14));
  }
}

TEST_CASE("ml(sigma2=hyper) tunes sigma2: a stationary point in sigma2, and no worse evidence than sigma2=ls") {
  for (std::size_t i = 0; i < 3; ++i) {
    const Dataset data = bank_record("bank(systems=3, N=300, seed=3)", i).data;
    for (const std::string& kernel : std::vector<std::string>{"tc", "dc"}) {
      const std::string m = "fir(n=40, kernel=" + kernel + ")";
      CAPTURE(m);
      Problem p(m, data);
      const nlohmann::json hyper = run(m + " | ml(sigma2=hyper)", data);
      const nlohmann::json ls = run(m + " | ml(sigma2=ls)", data);
      CHECK(hyper["diagnostics"]["ml"]["sigma2"] == "hyper");
      CHECK(ls["diagnostics"]["ml"]["sigma2"] == "ls");
      const double s2 = hyper["sigma2"].get<double>();
      // σ² really was tuned: not the LS value it starts from.
      CHECK(s2 != p.sigma2_ls);
      bayesid::MarginalLikelihood ml(p.stats, p.prior);
      const bayesid::Evidence at = ml.evaluate(eta_of(hyper, p.prior), s2, true);
      CHECK(at.value == doctest::Approx(hyper["evidence"].get<double>()).epsilon(1e-12));
      // Stationarity in σ² (it is interior: (0, ∞)): σ²·∂f/∂σ² is a sum of terms of size N
      // ((N − c) and the residual term, eq. 4.12), which cancel at the optimum.
      const double n = p.stats.n;
      MESSAGE(m << ": sigma2 hyper " << s2 << " vs ls " << p.sigma2_ls << ", sigma2*df/dsigma2 = " << s2 * at.d_sigma2
                << ", evidence hyper " << num(hyper["evidence"].get<double>()) << " ls "
                << num(ls["evidence"].get<double>()));
      CHECK(std::abs(s2 * at.d_sigma2) < 1e-4 * n);
      // It optimises over a superset (σ² free), from a grid that contains σ²_LS.
      CHECK(hyper["evidence"].get<double>() <= ls["evidence"].get<double>() + 1e-9 * std::abs(ls["evidence"].get<double>()));
    }
  }
}

TEST_CASE("ml(samples=K) tunes on the first K samples, and the stages after it see the whole record") {
  // The thesis §6.5 protocol: η from the initialisation set, θ from everything.
  const VectorXd g = damped(20, 0.8);
  const Dataset d = fir_record(g, 1000, 0.5, 91);
  const nlohmann::json part = run("fir(n=20, kernel=tc) | ml(samples=300) | eb", d);
  const nlohmann::json head = run("fir(n=20, kernel=tc) | ml | eb", d.slice(0, 300));
  for (const char* name : {"lambda", "beta"})
    CHECK(part["hyperparameters"][name].get<double>() ==
          doctest::Approx(head["hyperparameters"][name].get<double>()).epsilon(1e-5));
  CHECK(part["sigma2"].get<double>() == doctest::Approx(head["sigma2"].get<double>()).epsilon(1e-9));
  // ml's value is the prefix's (diagnostics.ml, user units); "evidence" is eb's, of the record.
  CHECK(part["diagnostics"]["ml"]["evidence"].get<double>() ==
        doctest::Approx(head["evidence"].get<double>()).epsilon(1e-7));
  CHECK(part["diagnostics"]["ml"]["samples"] == 300);
  // eb used all 1000 samples: θ is fixed(η̂) | eb's on the whole record, not the prefix's.
  const nlohmann::json fixed =
      run(fmt::format("fir(n=20, kernel=tc) | fixed(lambda={:.17g}, beta={:.17g}, sigma2={:.17g}) | eb",
                      part["hyperparameters"]["lambda"].get<double>(), part["hyperparameters"]["beta"].get<double>(),
                      part["sigma2"].get<double>()),
          d);
  const VectorXd a = vec(part["g"]), b = vec(fixed["g"]), c = vec(head["g"]);
  CHECK((a - b).norm() <= 1e-9 * b.norm());
  CHECK((a - c).norm() > 1e-3 * c.norm());
  // samples beyond the record, or too few for the model: data errors before the work.
  CHECK_THROWS_AS((void)run("fir(n=20, kernel=tc) | ml(samples=2000) | eb", d), bayesid::DataError);
  CHECK_THROWS_AS((void)run("fir(n=20, kernel=tc) | ml(samples=10) | eb", d), bayesid::DataError);
  // samples ≥ N is the whole record.
  const nlohmann::json all = run("fir(n=20, kernel=tc) | ml(samples=1000) | eb", d);
  CHECK(all["evidence"].get<double>() == run("fir(n=20, kernel=tc) | ml | eb", d)["evidence"].get<double>());
}

TEST_CASE("ml with ceres and with ipopt reach the same optimum on bank records, tc and dc") {
  const std::string bank = "bank(systems=5, N=400, seed=2)";
  for (std::size_t i = 0; i < 5; ++i) {
    const Dataset data = bank_record(bank, i).data;
    for (const std::string& kernel : std::vector<std::string>{"tc", "dc"}) {
      const std::string m = "fir(n=50, kernel=" + kernel + ")";
      CAPTURE(i);
      CAPTURE(m);
      const nlohmann::json c = run(m + " | ml(optimizer=ceres)", data);
      const nlohmann::json p = run(m + " | ml(optimizer=ipopt)", data);
      const double ec = c["evidence"].get<double>(), ep = p["evidence"].get<double>();
      CHECK(std::abs(ec - ep) <= 1e-6 * std::abs(ec));
      CHECK(contains(c["diagnostics"]["optimizer"].get<std::string>(), "ceres"));
      CHECK(contains(p["diagnostics"]["optimizer"].get<std::string>(), "ipopt"));
      if (std::abs(ec - ep) > 1e-6 * std::abs(ec)) MESSAGE("ceres " << c.dump() << "\nipopt " << p.dump());
    }
  }
}

TEST_CASE("ml warns when a scale ends at 0: an output orthogonal to every regressor") {
  // y = e − Φ Φ⁺ e: noise with no component along any regressor column, so r = ΦᵀY = 0
  // and every prior variance only adds to log det Σ_Y: the evidence is smallest at K = 0.
  const Dataset base = fir_record(VectorXd::Zero(1), 400, 1.0, 99);
  const auto fir30 = model("fir(n=30)");
  const bayesid::Regression reg = fir30->regression(base, 0);
  Dataset data = base;
  data.y.col(0) = reg.y - reg.phi * reg.phi.colPivHouseholderQr().solve(reg.y);
  CHECK((reg.phi.transpose() * data.y.col(0)).norm() < 1e-10 * data.y.norm());
  for (const std::string& opt : std::vector<std::string>{"ceres", "ipopt"})
    for (const std::string& kernel : std::vector<std::string>{"tc", "dc"}) {
      const std::string spec = "fir(n=30, kernel=" + kernel + ") | ml(optimizer=" + opt + ") | eb";
      CAPTURE(spec);
      const nlohmann::json r = run(spec, data);
      const auto w = warnings(r);
      MESSAGE(spec << ": " << r["hyperparameters"].dump() << " warnings " << nlohmann::json(w).dump());
      const std::string scale = kernel == "tc" ? "lambda" : "c";
      CHECK(any_contains(w, "ml: " + scale + " is 0 at the optimum"));
      // The estimate is then zero: the posterior mean is the prior mean.
      CHECK(vec(r["g"]).norm() < 1e-6 * data.y.norm() / std::sqrt(400.0));
    }
}

TEST_CASE("ml's boundary warnings do not depend on the output's units") {
  // Scaling y by s scales the optimal λ by s² and changes nothing else: a small λ in small
  // units is not "0". A clear system (fit well above 0) must not warn in any units.
  const Dataset data = fir_record(damped(30, 0.85), 400, 0.5, 21);
  std::optional<std::vector<std::string>> reference;
  for (const double s : {1.0, 1e-5, 1e5}) {
    Dataset scaled = data;
    scaled.y *= s;
    const nlohmann::json r = run("fir(n=30, kernel=tc) | ml | eb", scaled);
    CAPTURE(s);
    CHECK(r["hyperparameters"]["lambda"].get<double>() > 0);
    CHECK(!any_contains(warnings(r), "is 0 at the optimum"));
    CHECK(r["hyperparameters"]["beta"].get<double>() ==
          doctest::Approx(run("fir(n=30, kernel=tc) | ml | eb", data)["hyperparameters"]["beta"].get<double>())
              .epsilon(1e-4));
    if (!reference) reference = warnings(r);
    CHECK(warnings(r) == *reference);
  }
}

TEST_CASE("ml warns when a shape hyperparameter ends on its bound: beta to 1 for a flat g, to 0 for a lag-1 g") {
  // g(k) = 0.3 for k = 1..30: a TC prior that does not decay (β → 1, K = λ·11ᵀ) explains it best.
  const Dataset flat = fir_record(VectorXd::Constant(30, 0.3), 400, 0.1, 7);
  // g = δ(k − 1): all prior variance on the first lag (β → 0 with λβ fixed).
  VectorXd delta = VectorXd::Zero(30);
  delta(0) = 1.0;
  const Dataset first = fir_record(delta, 400, 0.1, 7);
  for (const std::string& opt : std::vector<std::string>{"ceres", "ipopt"}) {
    const std::string spec = "fir(n=30, kernel=tc) | ml(optimizer=" + opt + ")";
    CAPTURE(spec);
    const nlohmann::json r1 = run(spec, flat);
    MESSAGE(spec << " flat g: " << r1["hyperparameters"].dump() << " warnings " << r1["diagnostics"]["warnings"].dump());
    CHECK(r1["hyperparameters"]["beta"].get<double>() >= 1 - 2e-6);  // ceres holds it the start margin inside
    CHECK(any_contains(warnings(r1), "ml: beta = "));
    CHECK(any_contains(warnings(r1), "is on the boundary of its range [0, 1]"));
    CHECK(!any_contains(warnings(r1), "lambda"));

    const nlohmann::json r0 = run(spec, first);
    MESSAGE(spec << " lag-1 g: " << r0["hyperparameters"].dump() << " warnings " << r0["diagnostics"]["warnings"].dump());
    // The optimum is a corner at infinity (β → 0, λ → ∞ with λβ ≈ g(1)²): Ceres reaches the
    // bound; Ipopt stops on the way there (and says it did not converge).
    CHECK(r0["hyperparameters"]["beta"].get<double>() < 1e-3);
    if (opt == "ceres") CHECK(any_contains(warnings(r0), "is on the boundary of its range [0, 1]"));
    else CHECK(!warnings(r0).empty());
  }
}

TEST_CASE("ml says when the best run ran out of iterations, and points at the limit rather than the kernel") {
  const Dataset data = fir_record(damped(20), 300, 0.5, 8);
  for (const std::string& opt : std::vector<std::string>{"ceres(max_iterations=2)", "ipopt(max_iterations=2)"}) {
    CAPTURE(opt);
    const nlohmann::json r = run("fir(n=30, kernel=tc) | ml(optimizer=" + opt + ") | eb", data);
    CHECK_FALSE(r["diagnostics"]["converged"].get<bool>());
    CHECK(any_contains(warnings(r), "it used the optimizer's iteration limit"));
    CHECK(any_contains(warnings(r), "max_iterations=1000"));
    CHECK(!any_contains(warnings(r), "kernel gradient"));
  }
  // Converged: nothing said.
  CHECK(!any_contains(warnings(run("fir(n=30, kernel=tc) | ml | eb", data)), "convergence"));
}

TEST_CASE("ml diagnostics: optimizer, iterations, evaluations, converged at the top, the runs in diagnostics.ml") {
  const Dataset data = fir_record(damped(20), 300, 0.5, 8);
  const nlohmann::json r = run("fir(n=30, kernel=dc) | ml(optimizer=ipopt, starts=3, basins=false) | eb", data);
  const nlohmann::json& d = r["diagnostics"];
  INFO(d.dump(2));
  REQUIRE(d.contains("optimizer"));
  CHECK(d["optimizer"].get<std::string>().rfind("ipopt(", 0) == 0);
  // The recorded optimizer spec is the canonical one of the pipeline's spec.
  CHECK(contains(r["spec"].get<std::string>(), "optimizer=" + d["optimizer"].get<std::string>()));
  CHECK(d["iterations"].get<int>() > 0);
  CHECK(d["evaluations"].get<int>() > d["iterations"].get<int>());
  CHECK(d["converged"].is_boolean());
  CHECK(d["warnings"].is_array());
  const nlohmann::json& ml = d["ml"];
  CHECK(ml["starts"] == 3);
  CHECK(ml["grid_points"].get<int>() >= 3);
  CHECK(ml["evaluations"] == d["evaluations"]);
  CHECK(ml["iterations"] == d["iterations"]);
  REQUIRE(ml["runs"].is_array());
  REQUIRE(ml["runs"].size() == 3);
  int iterations = 0;
  double best = std::numeric_limits<double>::infinity();
  for (const auto& run_j : ml["runs"]) {
    CHECK(run_j["start"].size() == 3);  // c, lambda, rho
    CHECK(run_j["value"].get<double>() <= run_j["start_value"].get<double>());
    iterations += run_j["iterations"].get<int>();
    best = std::min(best, run_j["value"].get<double>());
  }
  CHECK(iterations == d["iterations"].get<int>());
  // The reported evidence is the best run's value (re-evaluated at the optimum).
  CHECK(r["evidence"].get<double>() == doctest::Approx(best).epsilon(1e-10));
  // The runs started from the best grid points, best first.
  CHECK(ml["runs"][0]["start_value"].get<double>() <= ml["runs"][1]["start_value"].get<double>());
  CHECK(r["timing"]["tuning"].get<double>() >= 0);
  CHECK(r["timing"]["statistics"].get<double>() >= 0);
}

TEST_CASE("joining a descent: points within 1% in every coordinate, by the coordinate's kind") {
  using bayesid::ml::near;
  const double inf = std::numeric_limits<double>::infinity();
  // log τ (a logarithm: 1% of τ), λ ≥ 0 (a variance: 1% of λ), β ∈ [0, 1] (1% of the box), x free.
  const VectorXd lower = (VectorXd(4) << std::log(1e-3), 0.0, 0.0, -inf).finished();
  const VectorXd upper = (VectorXd(4) << std::log(1e3), inf, 1.0, inf).finished();
  const std::vector<bool> in_log = {true, false, false, false};
  const VectorXd a = (VectorXd(4) << 2.0, 1e6, 0.9, 0.3).finished();
  CHECK(near(a, a, lower, upper, in_log));
  const auto moved = [&](Index j, double by) {
    VectorXd b = a;
    b(j) += by;
    return b;
  };
  CHECK(near(a, moved(0, 0.009), lower, upper, in_log));
  CHECK(!near(a, moved(0, 0.011), lower, upper, in_log));
  CHECK(near(a, moved(1, 0.9e4), lower, upper, in_log));
  CHECK(!near(a, moved(1, 1.2e4), lower, upper, in_log));
  CHECK(near(a, moved(2, 0.009), lower, upper, in_log));
  CHECK(!near(a, moved(2, 0.011), lower, upper, in_log));
  CHECK(near(a, moved(3, 0.009), lower, upper, in_log));  // max(1, |x|) = 1
  CHECK(!near(a, moved(3, 0.011), lower, upper, in_log));
  CHECK(!near(a, moved(3, std::nan("")), lower, upper, in_log));
}

TEST_CASE("ml(basins=true) stops a run where it joins an earlier run's descent: the same optimum, fewer evaluations") {
  const Dataset data = fir_record(damped(20), 300, 0.5, 8);
  const nlohmann::json all = run("fir(n=30, kernel=dc) | ml(starts=3, basins=false) | eb", data);
  const nlohmann::json some = run("fir(n=30, kernel=dc) | ml(starts=3) | eb", data);
  const nlohmann::json& runs = some["diagnostics"]["ml"]["runs"];
  INFO(some["diagnostics"].dump(2));
  REQUIRE(runs.size() == 3);
  int joined = 0;
  for (const auto& r : runs) {
    if (r.contains("joined")) {
      ++joined;
      CHECK(contains(r["joined"].get<std::string>(), "'s descent after "));
    }
    CHECK(r.contains("value") == !r.contains("joined"));
  }
  CHECK(!runs[0].contains("joined"));
  CHECK(joined >= 1);
  CHECK(some["diagnostics"]["ml"]["joined"] == joined);
  CHECK(some["diagnostics"]["ml"]["evaluations"].get<int>() < all["diagnostics"]["ml"]["evaluations"].get<int>());
  CHECK(some["evidence"].get<double>() == doctest::Approx(all["evidence"].get<double>()).epsilon(1e-8));
  for (const char* name : {"c", "lambda", "rho"})
    CHECK(some["hyperparameters"][name].get<double>() ==
          doctest::Approx(all["hyperparameters"][name].get<double>()).epsilon(1e-3));
}

TEST_CASE("ml with sigma2=ls on noise-free data (an exact least-squares fit) is a NumericalError, with sigma2=hyper a warning") {
  const Dataset data = fir_record(damped(10), 200, 0.0, 9);
  try {
    (void)run("fir(n=10) | ml | eb", data);
    FAIL("no NumericalError");
  } catch (const bayesid::NumericalError& e) {
    CHECK(contains(e.what(), "sigma2=hyper"));
  }
  // Through the CLI: exit 5, one line, nothing written.
  const auto dir = bayesid::test::temp_dir("stages-noise-free");
  std::string text = "u,y\n";
  for (Index t = 0; t < data.samples(); ++t) text += num(data.u(t, 0)) + "," + num(data.y(t, 0)) + "\n";
  bayesid::test::write_file(dir / "exact.csv", text);
  const auto out = dir / "result.json";
  const auto r = bayesid::test::run_cli(
      {"fit", "--spec", "fir(n=10) | ml | eb", "--data", (dir / "exact.csv").string(), "--out", out.string()});
  INFO(r.err);
  CHECK(r.code == 5);
  CHECK(r.err.rfind("numerical error: ", 0) == 0);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK(contains(r.err, "sigma2=hyper"));
  CHECK(!std::filesystem::exists(out));
  // With sigma2=hyper the run goes on, and says that σ² went to its bound 0.
  for (const std::string& opt : std::vector<std::string>{"ceres", "ipopt"}) {
    const nlohmann::json h = run("fir(n=10) | ml(sigma2=hyper, optimizer=" + opt + ") | eb", data);
    CAPTURE(opt);
    CHECK(any_contains(warnings(h), "least squares is not available"));
    CHECK(any_contains(warnings(h), "ml: sigma2 = "));
    CHECK(any_contains(warnings(h), "is 0 at the optimum relative to the output power"));
  }
  // Noisy data with sigma2=hyper: no such warning.
  CHECK(!any_contains(warnings(run("fir(n=10) | ml(sigma2=hyper) | eb", fir_record(damped(10), 200, 0.1, 9))), "sigma2 = "));
}

// ------------------------------------------------------------------ eb

TEST_CASE("eb theta is the posterior mean of the core and of the closed form (2.59), theta_std its standard deviations") {
  const Dataset data = fir_record(damped(15, 0.7), 120, 0.3, 12);
  for (const std::string& spec :
       std::vector<std::string>{"fir(n=15, kernel=tc) | ml | eb", "fir(n=15, kernel=dc) | ml(sigma2=hyper) | eb",
                                "fir(n=15, kernel=tc) | fixed(lambda=0.5, beta=0.8, sigma2=0.2) | eb",
                                "fir(n=15, kernel=ss, ic=drop) | fixed(lambda=3, beta=0.6) | eb",
                                "arx(na=3, nb=8, kernel=tc, kernel_u=dc) | ml | eb",
                                "arx(na=3, nb=8, prior=shared) | fixed(lambda=1, beta=0.7) | eb"}) {
    CAPTURE(spec);
    const nlohmann::json r = run(spec, data);
    const std::string model_spec = spec.substr(0, spec.find(" |"));
    Problem p(model_spec, data);
    const VectorXd eta = eta_of(r, p.prior);
    const double s2 = r["sigma2"].get<double>();
    const VectorXd theta = vec(r["theta"]);
    const VectorXd std = vec(r["theta_std"]);

    bayesid::MarginalLikelihood ml(p.stats, p.prior);
    const bayesid::Posterior post = ml.posterior(eta, s2, true);
    CHECK((theta - post.mean).norm() <= 1e-12 * post.mean.norm());
    CHECK((std - post.covariance.diagonal().cwiseSqrt()).norm() <= 1e-12 * std.norm());

    // The closed form with explicit matrices: θ̂ = (ΦᵀΦ + σ²K⁻¹)⁻¹ΦᵀY, Σ = σ²(ΦᵀΦ + σ²K⁻¹)⁻¹.
    const bayesid::Regression reg = p.m->regression(data, 0);
    MatrixXd K;
    p.prior.matrix(eta, K);
    const MatrixXd A = reg.phi.transpose() * reg.phi + s2 * K.inverse();
    const VectorXd naive = A.inverse() * (reg.phi.transpose() * reg.y);
    const MatrixXd cov = s2 * A.inverse();
    CHECK((theta - naive).norm() <= 1e-8 * naive.norm());
    CHECK((std - cov.diagonal().cwiseSqrt()).norm() <= 1e-8 * std.norm());
    // g is the model's impulse response of θ̂.
    CHECK((vec(r["g"]) - p.m->impulse_response(theta, data, p.m->impulse_length()).col(0)).norm() <= 1e-14);
    // eb reports the evidence at these hyperparameters.
    CHECK(r["evidence"].get<double>() == doctest::Approx(ml.evaluate(eta, s2, false).value).epsilon(1e-12));
  }
}

TEST_CASE("eb(covariance=false) gives the same theta and no theta_std") {
  const Dataset data = fir_record(damped(15), 200, 0.3, 13);
  const nlohmann::json with = run("fir(n=20) | fixed(lambda=1, beta=0.8) | eb", data);
  const nlohmann::json without = run("fir(n=20) | fixed(lambda=1, beta=0.8) | eb(covariance=false)", data);
  CHECK(with.contains("theta_std"));
  CHECK(!without.contains("theta_std"));
  CHECK((vec(with["theta"]) - vec(without["theta"])).norm() <= 1e-14 * vec(with["theta"]).norm());
}

// ------------------------------------------------------------------ fixed

TEST_CASE("fixed sets exactly the given hyperparameters, and sigma2 either as given or the LS estimate") {
  const Dataset data = fir_record(damped(10), 150, 0.3, 14);
  const nlohmann::json given = run("fir(n=12, kernel=dc) | fixed(c=0.75, lambda=0.625, rho=-0.3, sigma2=0.09) | eb", data);
  CHECK(given["hyperparameters"]["c"].get<double>() == 0.75);
  CHECK(given["hyperparameters"]["lambda"].get<double>() == 0.625);
  CHECK(given["hyperparameters"]["rho"].get<double>() == -0.3);
  CHECK(given["sigma2"].get<double>() == 0.09);
  CHECK(given["diagnostics"]["fixed"]["sigma2"] == "given");

  // Without sigma2: the low-bias LS estimate ‖Y − Φθ_LS‖²/(N − n), here from a QR solve of Φ.
  const nlohmann::json ls = run("fir(n=12) | fixed(beta=0.9, lambda=2) | eb", data);
  CHECK(ls["hyperparameters"]["lambda"].get<double>() == 2.0);
  CHECK(ls["hyperparameters"]["beta"].get<double>() == 0.9);
  CHECK(ls["diagnostics"]["fixed"]["sigma2"] == "ls");
  const bayesid::Regression reg = model("fir(n=12)")->regression(data, 0);
  const VectorXd theta_ls = reg.phi.colPivHouseholderQr().solve(reg.y);
  const double s2 = (reg.y - reg.phi * theta_ls).squaredNorm() / static_cast<double>(reg.phi.rows() - reg.phi.cols());
  CHECK(ls["sigma2"].get<double>() == doctest::Approx(s2).epsilon(1e-10));

  // ARX names are prefixed: y.* for w^y, u.* for w^u.
  const nlohmann::json arx =
      run("arx(na=2, nb=6) | fixed(y.lambda=0.5, y.beta=0.4, u.lambda=2, u.beta=0.85) | eb", data);
  CHECK(arx["hyperparameters"] ==
        nlohmann::json({{"y.lambda", 0.5}, {"y.beta", 0.4}, {"u.lambda", 2.0}, {"u.beta", 0.85}}));
}

TEST_CASE("fixed errors: unknown name (caret on it, the prior's names listed), missing names, out of range, bad sigma2") {
  const Dataset data = fir_record(damped(10), 150, 0.3, 15);
  // The caret is under the value of the offending argument (where a named real's place is kept).
  expect_spec_error("fir(n=12) | fixed(lamda=2, beta=0.9) | eb", data, "2",
                    {"no hyperparameter 'lamda'", "it has lambda, beta", "sigma2"}, 20);
  expect_spec_error("arx(na=2, nb=6) | fixed(y.lambda=1, y.beta=0.5, lambda=2, u.beta=0.8) | eb", data, "2",
                    {"no hyperparameter 'lambda'", "y.lambda, y.beta, u.lambda, u.beta"}, 48);
  expect_spec_error("fir(n=12, kernel=dc) | fixed(c=1) | eb", data, "fixed", {"missing: lambda, rho"});
  expect_spec_error("arx(na=2, nb=6) | fixed(y.lambda=1, u.beta=0.8) | eb", data, "fixed",
                    {"missing: y.beta, u.lambda"});
  expect_spec_error("fir(n=12) | fixed(lambda=2, beta=1.5) | eb", data, "1.5", {"beta = 1.5 is outside its range [0, 1]"});
  expect_spec_error("fir(n=12) | fixed(lambda=-1, beta=0.5) | eb", data, "-1", {"lambda = -1 is outside its range"});
  expect_spec_error("fir(n=12) | fixed(lambda=1, beta=0.5, sigma2=0) | eb", data, "0", {"sigma2 must be positive"},
                    std::string("fir(n=12) | fixed(lambda=1, beta=0.5, sigma2=").size());
  // Through the CLI: exit 2 and the three-line caret report.
  const auto dir = bayesid::test::temp_dir("stages-fixed");
  std::string text = "u,y\n";
  for (Index t = 0; t < data.samples(); ++t) text += num(data.u(t, 0)) + "," + num(data.y(t, 0)) + "\n";
  bayesid::test::write_file(dir / "d.csv", text);
  const std::string spec = "fir(n=12) | fixed(lamda=2, beta=0.9) | eb";
  const auto r = bayesid::test::run_cli({"fit", "--spec", spec, "--data", (dir / "d.csv").string()});
  CHECK(r.code == 2);
  CHECK(r.err == "spec error: the prior has no hyperparameter 'lamda' (it has lambda, beta; or sigma2)\n  " + spec +
                     "\n  " + std::string(spec.find("=2") + 1, ' ') + "^\n");
}

TEST_CASE("fixed at ml's optimum followed by eb equals ml followed by eb") {
  const Dataset data = bank_record("bank(systems=2, N=300, seed=4)", 1).data;
  for (const std::string& m : std::vector<std::string>{"fir(n=40, kernel=tc)", "fir(n=40, kernel=dc)",
                                                       "arx(na=4, nb=20, kernel_u=dc)"}) {
    CAPTURE(m);
    const nlohmann::json tuned = run(m + " | ml | eb", data);
    std::string args;
    for (const auto& [name, value] : tuned["hyperparameters"].items())
      args += (args.empty() ? "" : ", ") + name + "=" + num(value.get<double>());
    const nlohmann::json fixed = run(m + " | fixed(" + args + ") | eb", data);
    CHECK(fixed["hyperparameters"] == tuned["hyperparameters"]);
    CHECK(fixed["sigma2"].get<double>() == doctest::Approx(tuned["sigma2"].get<double>()).epsilon(1e-14));
    CHECK((vec(fixed["theta"]) - vec(tuned["theta"])).norm() <= 1e-12 * vec(tuned["theta"]).norm());
    CHECK((vec(fixed["theta_std"]) - vec(tuned["theta_std"])).norm() <= 1e-12 * vec(tuned["theta_std"]).norm());
    CHECK(fixed["evidence"].get<double>() == doctest::Approx(tuned["evidence"].get<double>()).epsilon(1e-14));
  }
}

// ------------------------------------------------------------------ pipeline needs

TEST_CASE("eb needs hyperparameters: fir | eb is a SpecError suggesting ml or fixed") {
  for (const std::string& spec : std::vector<std::string>{"fir(n=10) | eb", "fir(n=10) | ls | eb"}) {
    CAPTURE(spec);
    try {
      (void)build(spec);
      FAIL("no SpecError");
    } catch (const bayesid::SpecError& e) {
      CAPTURE(e.report());
      CHECK(contains(e.message(), "'eb' needs hyperparameters before it"));
      CHECK(contains(e.message(), "'ml'"));
      CHECK(contains(e.message(), "'fixed'"));
      CHECK(e.position() == spec.find("eb"));
      CHECK(e.length() == 2);
    }
  }
  // ml and fixed need a model; eb after either builds.
  CHECK_THROWS_AS((void)build("ml | eb"), bayesid::SpecError);
  CHECK_THROWS_AS((void)build("fixed(lambda=1) | eb"), bayesid::SpecError);
  CHECK_NOTHROW((void)build("fir(n=10) | fixed(lambda=1, beta=0.5) | eb"));
  CHECK_NOTHROW((void)build("fir(n=10) | ml | eb"));
}
