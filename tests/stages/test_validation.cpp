// Goodness-of-fit metrics against their naive formulas, the pipeline's validation
// (--split, --validate) and --detrend through the real CLI, and the CLI contract of
// the batch-identification issue: simulate a bank, fit one record, the result fields.
#include <bayesid/error.hpp>
#include <bayesid/metrics.hpp>
#include <filesystem>
#include <set>

#include "common.hpp"
#include "support.hpp"

using namespace stages_test;
using bayesid::Dataset;
using bayesid::test::CliResult;
using bayesid::test::run_cli;
using bayesid::test::temp_dir;
namespace fs = std::filesystem;

namespace {

fs::path write_record(const fs::path& file, const Dataset& d, const std::string& header = "u,y") {
  std::string text = header + "\n";
  for (Index t = 0; t < d.samples(); ++t) text += num(d.u(t, 0)) + "," + num(d.y(t, 0)) + "\n";
  bayesid::test::write_file(file, text);
  return file;
}

nlohmann::json ok(const CliResult& r) {
  INFO("stderr: " << r.err);
  REQUIRE(r.code == 0);
  return nlohmann::json::parse(r.out);
}

/// Exit `code` with one line on stderr; returns it.
std::string fails(const CliResult& r, int code) {
  INFO("stdout: " << r.out);
  INFO("stderr: " << r.err);
  CHECK(r.code == code);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  return r.err;
}

double naive_fit(const VectorXd& g, const VectorXd& ghat) {
  double e = 0, s = 0;
  for (Index i = 0; i < g.size(); ++i) {
    e += (g(i) - ghat(i)) * (g(i) - ghat(i));
    s += g(i) * g(i);
  }
  return 100.0 * (1.0 - std::sqrt(e) / std::sqrt(s));
}

double naive_cod(const VectorXd& y, const VectorXd& yhat) {
  double e = 0, s = 0;
  for (Index i = 0; i < y.size(); ++i) {
    e += (y(i) - yhat(i)) * (y(i) - yhat(i));
    s += y(i) * y(i);
  }
  return 100.0 * (1.0 - std::sqrt(e / s));
}

double naive_nrmse(const VectorXd& y, const VectorXd& yhat) {
  double mean = 0;
  for (Index i = 0; i < y.size(); ++i) mean += y(i);
  mean /= static_cast<double>(y.size());
  double e = 0, s = 0;
  for (Index i = 0; i < y.size(); ++i) {
    e += (y(i) - yhat(i)) * (y(i) - yhat(i));
    s += (y(i) - mean) * (y(i) - mean);
  }
  return 100.0 * (1.0 - std::sqrt(e) / std::sqrt(s));
}

VectorXd noisy(const VectorXd& x, double scale, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  VectorXd out = x;
  for (Index i = 0; i < x.size(); ++i) out(i) += scale * normal(rng);
  return out;
}

}  // namespace

// ------------------------------------------------------------------ metrics

TEST_CASE("impulse_fit (3.27), cod (5.40) and nrmse_fit equal their naive formulas") {
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    const VectorXd y = noisy(VectorXd::Constant(50, 1.5), 1.0, seed);  // a mean: COD and NRMSE differ
    const VectorXd yhat = noisy(y, 0.3 * static_cast<double>(seed + 1), seed + 100);
    CHECK(bayesid::impulse_fit(y, yhat) == doctest::Approx(naive_fit(y, yhat)).epsilon(1e-13));
    CHECK(bayesid::cod(y, yhat) == doctest::Approx(naive_cod(y, yhat)).epsilon(1e-13));
    CHECK(bayesid::nrmse_fit(y, yhat) == doctest::Approx(naive_nrmse(y, yhat)).epsilon(1e-13));
  }
  const VectorXd y = noisy(VectorXd::Constant(30, 2.0), 1.0, 9);
  // Perfect estimates score 100; the zero estimate scores 0 (fit, COD); the mean scores 0 (NRMSE).
  CHECK(bayesid::impulse_fit(y, y) == 100.0);
  CHECK(bayesid::cod(y, y) == 100.0);
  CHECK(bayesid::nrmse_fit(y, y) == 100.0);
  CHECK(bayesid::impulse_fit(y, VectorXd::Zero(30)) == doctest::Approx(0.0).scale(1.0));
  CHECK(bayesid::cod(y, VectorXd::Zero(30)) == doctest::Approx(0.0).scale(1.0));
  CHECK(bayesid::nrmse_fit(y, VectorXd::Constant(30, y.mean())) == doctest::Approx(0.0).scale(1.0));
  // An estimate of the wrong sign is worse than none: the fit goes negative.
  CHECK(bayesid::impulse_fit(y, -y) == doctest::Approx(-100.0));
}

TEST_CASE("metrics reject empty or mismatched vectors and undefined normalisations with a DataError") {
  const VectorXd a = VectorXd::Ones(5), b = VectorXd::Ones(4), none(0);
  for (const auto& f : {&bayesid::impulse_fit, &bayesid::cod, &bayesid::nrmse_fit}) {
    CHECK_THROWS_AS((void)f(a, b), bayesid::DataError);
    CHECK_THROWS_AS((void)f(none, none), bayesid::DataError);
  }
  CHECK_THROWS_WITH_AS((void)bayesid::impulse_fit(VectorXd::Zero(5), a), doctest::Contains("identically zero"),
                       bayesid::DataError);
  CHECK_THROWS_WITH_AS((void)bayesid::cod(VectorXd::Zero(5), a), doctest::Contains("identically zero"),
                       bayesid::DataError);
  CHECK_THROWS_WITH_AS((void)bayesid::nrmse_fit(VectorXd::Constant(5, 3.0), a), doctest::Contains("constant"),
                       bayesid::DataError);
  CHECK_NOTHROW((void)bayesid::cod(VectorXd::Constant(5, 3.0), a));  // COD is defined for a constant output
}

// ------------------------------------------------------------------ validation and detrend

TEST_CASE("--split holds out the last rows, --detrend records the estimation means and estimates on detrended data") {
  const fs::path dir = temp_dir("stages-split");
  const Dataset data = fir_record(damped(10), 400, 0.2, 31, 2.0, 5.0);
  const fs::path file = write_record(dir / "d.csv", data);
  const nlohmann::json j =
      ok(run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", file.string(), "--split", "0.6", "--detrend"}));
  CHECK(j["data"]["samples"] == 400);
  CHECK(j["data"]["estimation_rows"] == 240);
  const nlohmann::json& v = j["validation"];
  CHECK(v["rows"] == 160);
  CHECK(v["source"] == file.string());
  for (const char* key : {"cod", "prediction_fit", "simulation_fit"}) CHECK(v[key].is_number());
  CHECK(v["prediction_fit"].get<double>() == v["simulation_fit"].get<double>());  // FIR: predictor = simulator
  // The means of the estimation rows (the first 240), not of the whole record.
  const double u_mean = data.u.col(0).head(240).mean(), y_mean = data.y.col(0).head(240).mean();
  CHECK(j["data"]["detrend"]["u_mean"][0].get<double>() == doctest::Approx(u_mean).epsilon(1e-13));
  CHECK(j["data"]["detrend"]["y_mean"][0].get<double>() == doctest::Approx(y_mean).epsilon(1e-13));
  CHECK(u_mean != doctest::Approx(data.u.col(0).mean()).epsilon(1e-6));

  // The estimate is that of the detrended estimation rows, run in-process.
  Dataset manual = data.slice(0, 240);
  manual.u.array() -= u_mean;
  manual.y.array() -= y_mean;
  const nlohmann::json m = run("fir(n=10) | ls", manual);
  CHECK((vec(j["g"]) - vec(m["g"])).norm() <= 1e-10 * vec(m["g"]).norm());
  // The held-out rows are scored on the same detrending: the fits are those of the
  // in-process estimate over the detrended record.
  Dataset whole = data;
  whole.u.array() -= u_mean;
  whole.y.array() -= y_mean;
  const auto fir10 = model("fir(n=10)");
  const VectorXd sim = fir10->simulate(vec(m["theta"]), whole, 0).tail(160);
  CHECK(v["simulation_fit"].get<double>() == doctest::Approx(naive_nrmse(whole.y.col(0).tail(160), sim)).epsilon(1e-9));
  CHECK(v["cod"].get<double>() == doctest::Approx(naive_cod(whole.y.col(0).tail(160), sim)).epsilon(1e-9));
  // Without --detrend there is no detrend record.
  const nlohmann::json plain = ok(run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", file.string()}));
  CHECK(!plain["data"].contains("detrend"));
  CHECK(!plain.contains("validation"));
}

TEST_CASE("--split outside (0, 1) or together with --validate is a usage error, and a split leaving no rows a data error") {
  const fs::path dir = temp_dir("stages-split-errors");
  const fs::path file = write_record(dir / "d.csv", fir_record(damped(5), 100, 0.2, 32));
  for (const std::string& f : std::vector<std::string>{"0", "1", "1.5", "-0.2"}) {
    CAPTURE(f);
    const std::string e = fails(run_cli({"fit", "--spec", "fir(n=5) | ls", "--data", file.string(), "--split", f}), 2);
    CHECK(contains(e, "--split must be a fraction in (0, 1)"));
  }
  CHECK(contains(fails(run_cli({"fit", "--spec", "fir(n=5) | ls", "--data", file.string(), "--split", "0.5",
                                "--validate", file.string()}),
                       2),
                 "give one of them"));
  // 0.005 of 100 rows is no row at all.
  CHECK(contains(fails(run_cli({"fit", "--spec", "fir(n=5) | ls", "--data", file.string(), "--split", "0.005"}), 3),
                 "leaves no rows"));
}

TEST_CASE("--validate scores a separate record, and one without the data's columns is a data error") {
  const fs::path dir = temp_dir("stages-validate");
  const VectorXd g = damped(10);
  const fs::path est = write_record(dir / "est.csv", fir_record(g, 300, 0.2, 33));
  const Dataset val_data = fir_record(g, 150, 0.2, 34);
  const fs::path val = write_record(dir / "val.csv", val_data);
  const nlohmann::json j =
      ok(run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", est.string(), "--validate", val.string()}));
  CHECK(j["validation"]["rows"] == 150);
  CHECK(j["validation"]["source"] == val.string());
  CHECK(!j["data"].contains("estimation_rows"));
  // Scored from zero initial conditions over the whole validation record.
  const VectorXd sim = model("fir(n=10)")->simulate(vec(j["theta"]), val_data, 0);
  CHECK(j["validation"]["simulation_fit"].get<double>() ==
        doctest::Approx(naive_nrmse(val_data.y.col(0), sim)).epsilon(1e-9));

  const fs::path other = write_record(dir / "other.csv", val_data, "a,y");
  const std::string e = fails(
      run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", est.string(), "--validate", other.string()}), 3);
  CHECK(contains(e, other.string()));
  CHECK(contains(e, "'u'"));
  // In-process: a validation record with other inputs than the estimation record.
  Dataset two = val_data;
  two.u.conservativeResize(Eigen::NoChange, 2);
  two.u.col(1).setOnes();
  two.input_names = {"u", "v"};
  bayesid::RunOptions options;
  options.validation = two;
  CHECK_THROWS_WITH_AS((void)run("fir(n=10) | ls", fir_record(g, 300, 0.2, 33), options),
                       doctest::Contains("other inputs/outputs"), bayesid::DataError);
}

TEST_CASE("validation of a FIR with the true g on noise-free data scores 100") {
  const fs::path dir = temp_dir("stages-perfect");
  const VectorXd g = damped(10);
  const fs::path file = write_record(dir / "d.csv", fir_record(g, 300, 0.0, 35));
  const fs::path val = write_record(dir / "v.csv", fir_record(g, 200, 0.0, 36));
  for (const auto& extra : std::vector<std::vector<std::string>>{{"--split", "0.5"}, {"--validate", val.string()}}) {
    std::vector<std::string> args{"fit", "--spec", "fir(n=10) | ls", "--data", file.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    const nlohmann::json j = ok(run_cli(args));
    // Least squares on noise-free data recovers g to rounding.
    CHECK((vec(j["g"]) - g).norm() < 1e-10);
    for (const char* key : {"cod", "prediction_fit", "simulation_fit"}) {
      CAPTURE(key);
      CHECK(j["validation"][key].get<double>() == doctest::Approx(100.0).epsilon(1e-9));
    }
  }
}

// ------------------------------------------------------------------ the CLI contract

TEST_CASE("CLI contract: simulate a bank, fit fir(n=100, kernel=dc) | ml(optimizer=ceres) | eb with --truth") {
  const fs::path dir = temp_dir("stages-contract");
  const fs::path bank = dir / "bank";
  const CliResult sim =
      run_cli({"simulate", "--spec", "bank(systems=20, N=500, snr=1, band=0.8, seed=1)", "--out", bank.string()});
  INFO(sim.err);
  REQUIRE(sim.code == 0);
  std::set<std::string> files;
  for (const auto& e : fs::directory_iterator(bank)) files.insert(e.path().filename().string());
  CHECK(files.size() == 41);  // 20 records, 20 truths, spec.txt
  CHECK(files.count("001.csv") == 1);
  CHECK(files.count("020.truth.csv") == 1);

  const std::string spec = "fir(n=100, kernel=dc) | ml(optimizer=ceres) | eb";
  const std::vector<std::string> args{"fit", "--spec", spec, "--data", (bank / "001.csv").string(),
                                      "--truth", (bank / "001.truth.csv").string()};
  const nlohmann::json j = ok(run_cli(args));
  // The canonical spec, which builds back to the same pipeline.
  const std::string canonical = j["spec"].get<std::string>();
  CHECK(canonical == build(spec).canonical());
  CHECK(build(canonical).canonical() == canonical);
  CHECK(canonical.rfind("fir(n=100, kernel=dc, ic=zero) | ml(optimizer=ceres(", 0) == 0);
  CHECK(j["seed"] == 0);
  // Hyperparameters by name, σ², the impulse response, the evidence, the fit against the truth.
  CHECK(j["hyperparameters"].size() == 3);
  for (const char* name : {"c", "lambda", "rho"}) CHECK(j["hyperparameters"][name].is_number());
  CHECK(j["sigma2"].get<double>() > 0);
  REQUIRE(j["g"].size() == 100);
  CHECK(j["evidence"].is_number());
  const bayesid::Table truth = bayesid::read_table(bank / "001.truth.csv");
  CHECK(j["fit"].get<double>() == doctest::Approx(bayesid::impulse_fit(truth.values.col(0), vec(j["g"]))).epsilon(1e-12));
  // Timings of the phases and the whole run.
  for (const char* phase : {"statistics", "tuning", "total"}) {
    CAPTURE(phase);
    CHECK(j["timing"][phase].get<double>() >= 0);
  }
  CHECK(j["timing"]["total"].get<double>() >= j["timing"]["tuning"].get<double>());
  // The optimiser's summary at the top of diagnostics.
  const nlohmann::json& d = j["diagnostics"];
  CHECK(contains(d["optimizer"].get<std::string>(), "ceres"));
  CHECK(d["iterations"].get<int>() > 0);
  CHECK(d["evaluations"].get<int>() > 0);
  CHECK(d["converged"].is_boolean());
  CHECK(d["warnings"].is_array());

  // --out writes the same result (timings aside) into the file, whole, and nothing beside it.
  const fs::path out_dir = dir / "results";
  fs::create_directories(out_dir);
  std::vector<std::string> to_file = args;
  to_file.insert(to_file.end(), {"--out", (out_dir / "001.json").string()});
  const CliResult written = run_cli(to_file);
  REQUIRE(written.code == 0);
  CHECK(written.out.empty());
  nlohmann::json from_file = nlohmann::json::parse(bayesid::test::read_file(out_dir / "001.json"));
  nlohmann::json from_stdout = j;
  from_file.erase("timing");
  from_stdout.erase("timing");
  from_file["diagnostics"].erase("timing");
  CHECK(from_file == from_stdout);
  std::vector<std::string> beside;
  for (const auto& e : fs::directory_iterator(out_dir)) beside.push_back(e.path().filename().string());
  CHECK(beside == std::vector<std::string>{"001.json"});
}
