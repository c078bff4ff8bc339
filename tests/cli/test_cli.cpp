// The `bayesid` command, run as a real process (bayesid::test::run_cli): exit codes,
// one-line errors on stderr, the plugin listing, explain, and fit end to end on data
// generated here from known FIR systems.
#include <fmt/format.h>

#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "support.hpp"

namespace fs = std::filesystem;
using bayesid::test::CliResult;
using bayesid::test::fixture_dir;
using bayesid::test::read_file;
using bayesid::test::run_cli;
using bayesid::test::temp_dir;
using bayesid::test::write_file;

namespace {

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

/// The run failed with `code` and exactly one line on stderr (returned).
std::string one_line_error(const CliResult& r, int code) {
  INFO("stdout: " << r.out);
  INFO("stderr: " << r.err);
  CHECK(r.code == code);
  CHECK(!r.err.empty());
  CHECK(r.err.back() == '\n');
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  return r.err;
}

/// A spec error: three lines on stderr — the message, the spec, a caret line under
/// `offending` (its first occurrence in `spec` at or after `from`).
void check_spec_error(const CliResult& r, const std::string& spec, const std::string& offending,
                      const std::string& message_part, std::size_t from = 0) {
  INFO("stderr: " << r.err);
  CHECK(r.code == 2);
  const auto l = lines(r.err);
  REQUIRE(l.size() == 3);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 3);
  CHECK(l[0].rfind("spec error: ", 0) == 0);
  CHECK(contains(l[0], message_part));
  CHECK(l[1] == "  " + spec);
  const std::size_t at = spec.find(offending, from);
  REQUIRE(at != std::string::npos);
  CHECK(l[2] == std::string(2 + at, ' ') + std::string(offending.size(), '^'));
}

/// A SISO FIR system y(t) = Σ_{k=1..n} g(k) u(t−k) + e(t), white Gaussian u and e.
struct FirSystem {
  Eigen::VectorXd g;
  Eigen::VectorXd u, y;
};

Eigen::VectorXd true_g(Eigen::Index n, double decay, double gain) {
  Eigen::VectorXd g(n);
  for (Eigen::Index k = 1; k <= n; ++k)
    g(k - 1) = gain * std::pow(decay, static_cast<double>(k)) * std::cos(0.7 * static_cast<double>(k));
  return g;
}

Eigen::VectorXd filter(const Eigen::VectorXd& g, const Eigen::VectorXd& u) {
  Eigen::VectorXd y = Eigen::VectorXd::Zero(u.size());
  for (Eigen::Index t = 0; t < u.size(); ++t)
    for (Eigen::Index k = 1; k <= g.size() && k <= t; ++k) y(t) += g(k - 1) * u(t - k);
  return y;
}

constexpr double noise_std = 0.1;
constexpr Eigen::Index samples = 600;
constexpr Eigen::Index order = 10;

FirSystem make_system(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  FirSystem s;
  s.g = true_g(order, 0.7, 1.0);
  s.u.resize(samples);
  for (Eigen::Index t = 0; t < samples; ++t) s.u(t) = normal(rng);
  s.y = filter(s.g, s.u);
  for (Eigen::Index t = 0; t < samples; ++t) s.y(t) += noise_std * normal(rng);
  return s;
}

std::string num(double x) { return fmt::format("{:.17g}", x); }

/// CSV with header t,u,y.
fs::path write_csv(const fs::path& file, const FirSystem& s) {
  std::string text = "t,u,y\n";
  for (Eigen::Index t = 0; t < s.u.size(); ++t) text += fmt::format("{},{},{}\n", t, num(s.u(t)), num(s.y(t)));
  write_file(file, text);
  return file;
}

// With white unit-variance input, cov ĝ ≈ σ²/N · I (thesis eq. 2.53 with Φ'Φ ≈ N I):
// each coefficient's standard error is σ/√N ≈ 0.1/√600 ≈ 0.004. Allow five of them
// (for 10 coefficients a 5σ miss has probability ~6e-6), and also check each error
// against the standard error the stage itself reports.
constexpr double coefficient_tolerance = 5.0 * noise_std / 24.49;  // √600 = 24.49

void check_estimate(const nlohmann::json& g_json, const Eigen::VectorXd& truth, const nlohmann::json* theta_std) {
  const auto g = g_json.get<std::vector<double>>();
  REQUIRE(g.size() == static_cast<std::size_t>(truth.size()));
  for (std::size_t k = 0; k < g.size(); ++k) {
    const double err = std::abs(g[k] - truth(static_cast<Eigen::Index>(k)));
    CHECK_MESSAGE(err < coefficient_tolerance, "g(" << k + 1 << ") = " << g[k] << ", truth " << truth(k));
    if (theta_std) {
      const double se = (*theta_std)[k].get<double>();
      CHECK(se > 0.5 * noise_std / 24.49);
      CHECK(se < 2.0 * noise_std / 24.49);
      CHECK(err < 5 * se);
    }
  }
}

std::vector<fs::path> files_in(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename());
  std::sort(out.begin(), out.end());
  return out;
}

std::string ragged_csv() { return "t,u,y\n0,1,2\n1,0.5,0.25\n2,0.1\n3,1,1\n"; }

}  // namespace

// ------------------------------------------------------------------ general

TEST_CASE("--version prints the version and the plugin API") {
  for (const char* flag : {"--version", "-V", "version"}) {
    const auto r = run_cli({flag});
    CHECK(r.code == 0);
    CHECK(r.out == fmt::format("bayesid {} (plugin API {})\n", bayesid::version(), bayesid::plugin_api_version));
    CHECK(r.err.empty());
  }
}

TEST_CASE("help lists the commands and the exit codes, and help fit describes fit") {
  const auto r = run_cli({"help"});
  CHECK(r.code == 0);
  CHECK(r.err.empty());
  for (const char* c : {"fit", "explain", "plugins", "simulate", "help"}) CHECK(contains(r.out, fmt::format("  {} ", c)));
  CHECK(contains(r.out, "2 usage or spec error, 3 data error, 4 plugin error"));
  CHECK(contains(r.out, "5 numerical error, 6 output error"));
  CHECK(contains(r.out, "7 out of memory"));

  const auto f = run_cli({"help", "fit"});
  CHECK(f.code == 0);
  CHECK(f.out.rfind("usage: bayesid fit --spec SPEC --data FILE", 0) == 0);
  for (const char* o : {"--spec", "--data", "--input", "--output", "--columns", "--truth", "--seed", "--out"})
    CHECK(contains(f.out, o));
  // `fit --help` is the same text.
  CHECK(run_cli({"fit", "--help"}).out == f.out);

  // No command at all: a usage error, one line on stderr pointing at help.
  const auto none = run_cli({});
  CHECK(contains(one_line_error(none, 2), "see 'bayesid help'"));
  CHECK(none.out.empty());
}

TEST_CASE("usage errors: exit 2 and one line on stderr") {
  CHECK(contains(one_line_error(run_cli({"frobnicate"}), 2), "unknown command 'frobnicate'"));
  CHECK(contains(one_line_error(run_cli({"help", "frobnicate"}), 2), "unknown command 'frobnicate'"));
  CHECK(contains(one_line_error(run_cli({"fit", "--bogus", "1"}), 2), "bogus"));
  CHECK(contains(one_line_error(run_cli({"plugins", "--nope"}), 2), "nope"));
  CHECK(contains(one_line_error(run_cli({"fit", "--data", "x.csv"}), 2), "spec"));
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir | ls"}), 2), "data"));
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir | ls", "--data", "x.csv", "--seed", "minus"}), 2),
                 "seed"));
  CHECK(contains(one_line_error(run_cli({"explain"}), 2), "spec"));
}

// ------------------------------------------------------------------ plugins

TEST_CASE("plugins lists tc, fir and ls with each parameter's type, default, range and doc") {
  const auto r = run_cli({"plugins"});
  REQUIRE(r.code == 0);
  CHECK(r.err.empty());
  CHECK(contains(r.out, "== kernels =="));
  CHECK(contains(r.out, "== models =="));
  CHECK(contains(r.out, "== stages =="));
  auto& registry = bayesid::Registry::instance();
  for (const auto& [kind, name] : {std::pair{bayesid::Kind::kernel, "tc"}, std::pair{bayesid::Kind::model, "fir"},
                                   std::pair{bayesid::Kind::stage, "ls"}}) {
    const auto* e = registry.find(kind, name);
    REQUIRE(e);
    const std::string header = fmt::format("\n{} — {}\n", name, e->schema.summary);
    const std::size_t at = r.out.find(header);
    REQUIRE_MESSAGE(at != std::string::npos, name);
    // This component's block runs to the next blank line.
    const std::string block = r.out.substr(at + 1, r.out.find("\n\n", at + 1) - at - 1);
    CHECK(contains(block, fmt::format("from bayesid_{}_{}.so", to_string(kind), name)));
    for (const auto& p : e->schema.params) {
      const auto l = lines(block);
      auto it = std::find_if(l.begin(), l.end(), [&](const std::string& s) { return s.rfind("  " + p.name + " ", 0) == 0; });
      REQUIRE_MESSAGE(it != l.end(), p.name);
      CHECK(contains(*it, p.type_name()));
      if (p.default_text) CHECK(contains(*it, "default " + *p.default_text));
      if (!p.range.unbounded()) CHECK(contains(*it, "range " + p.range.str()));
      REQUIRE(it + 1 != l.end());
      CHECK(contains(*(it + 1), p.doc));
    }
  }
  // Literally, for the FIR order: an int with default 50 in [1, 100000].
  CHECK(contains(r.out, "  n          int               default 50  range [1, 100000]\n"));
  CHECK(contains(r.out, "impulse-response length (number of lags)"));
  // tc has no parameters but two hyperparameters, shown with their boxes.
  CHECK(contains(r.out, "hyperparameter lambda   [0, inf)"));
  CHECK(contains(r.out, "hyperparameter beta     [0, 1]"));
}

TEST_CASE("plugins --kind kernel lists only kernels, and an unknown kind is a usage error") {
  const auto r = run_cli({"plugins", "--kind", "kernel"});
  REQUIRE(r.code == 0);
  CHECK(contains(r.out, "== kernels =="));
  CHECK(contains(r.out, "\ntc — "));
  CHECK(!contains(r.out, "== models =="));
  CHECK(!contains(r.out, "\nfir — "));
  CHECK(!contains(r.out, "\nls — "));
  CHECK(run_cli({"plugins", "-k", "kernel"}).out == r.out);

  const auto bad = run_cli({"plugins", "--kind", "nope"});
  CHECK(contains(one_line_error(bad, 2), "unknown kind 'nope'"));
  CHECK(bad.out.empty());
}

TEST_CASE("plugins --json is an array of {kind, name, summary, params: [{name, type, default, range, doc}]}") {
  const auto r = run_cli({"plugins", "--json"});
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);  // throws (fails the test) when it is not JSON
  REQUIRE(j.is_array());
  auto& registry = bayesid::Registry::instance();
  CHECK(j.size() == registry.entries().size());
  for (const auto& e : j) {
    REQUIRE(e.is_object());
    CHECK(e["kind"].is_string());
    CHECK(bayesid::kind_from_string(e["kind"].get<std::string>()).has_value());
    CHECK(e["name"].is_string());
    CHECK(e["summary"].is_string());
    CHECK(!e["summary"].get<std::string>().empty());
    REQUIRE(e["params"].is_array());
    for (const auto& p : e["params"]) {
      for (const char* key : {"name", "type", "default", "range", "doc"}) CHECK_MESSAGE(p.contains(key), key);
      CHECK(p["name"].is_string());
      CHECK(p["type"].is_string());
      CHECK((p["default"].is_string() || p["default"].is_null()));
      CHECK((p["range"].is_string() || p["range"].is_null()));
      CHECK(!p["doc"].get<std::string>().empty());
    }
  }
  auto find = [&](const std::string& kind, const std::string& name) {
    for (const auto& e : j)
      if (e["kind"] == kind && e["name"] == name) return e;
    FAIL("no " << kind << " " << name);
    return nlohmann::json();
  };
  CHECK(find("kernel", "tc")["params"].empty());
  CHECK(find("kernel", "tc")["hyperparameters"].size() == 2);
  const auto fir = find("model", "fir");
  REQUIRE(fir["params"].size() >= 1);
  CHECK(fir["params"][0]["name"] == "n");
  CHECK(fir["params"][0]["type"] == "int");
  CHECK(fir["params"][0]["default"] == "50");
  CHECK(fir["params"][0]["range"] == "[1, 100000]");
  const auto ls = find("stage", "ls");
  REQUIRE(ls["params"].size() == 1);
  CHECK(ls["params"][0]["name"] == "tol");
  CHECK(ls["params"][0]["type"] == "real");
  CHECK(ls["params"][0]["range"] == "[0, 1)");
}

TEST_CASE("plugins NAME shows one component with its long description") {
  const auto r = run_cli({"plugins", "fir"});
  REQUIRE(r.code == 0);
  const auto* fir = bayesid::Registry::instance().find(bayesid::Kind::model, "fir");
  REQUIRE(fir);
  CHECK(contains(r.out, "\nfir — " + fir->schema.summary));
  CHECK(contains(r.out, fir->schema.doc));
  CHECK(!contains(r.out, "\ntc — "));
  CHECK(!contains(r.out, "\nls — "));
  CHECK(contains(one_line_error(run_cli({"plugins", "fri"}), 2), "no component named 'fri' (did you mean 'fir'?)"));
  // NAME and --kind combine.
  CHECK(run_cli({"plugins", "fir", "--kind", "kernel"}).code == 2);
}

// ------------------------------------------------------------------ explain and spec errors

TEST_CASE("explain prints the canonical spec first, and the canonical spec explains to itself") {
  const auto r = run_cli({"explain", "fir( n = 10 )|ls"});
  REQUIRE(r.code == 0);
  const auto l = lines(r.out);
  REQUIRE(l.size() >= 3);
  CHECK(l[0] == "fir(n=10, kernel=tc, ic=zero) | ls(tol=0.0)");
  CHECK(contains(r.out, "1. model fir — "));
  CHECK(contains(r.out, "     n = 10\n"));
  CHECK(contains(r.out, "     kernel = tc  (default)\n"));
  CHECK(contains(r.out, "2. stage ls — "));

  const auto again = run_cli({"explain", l[0]});
  REQUIRE(again.code == 0);
  CHECK(lines(again.out)[0] == l[0]);
  // Explaining the canonical spec gives the same parameter values (only "(default)" marks differ).
  CHECK(lines(again.out).size() == l.size());
}

TEST_CASE("spec errors: exit 2, the message, the spec and a caret under the offending text") {
  {
    const std::string spec = "fir(n=10, kernel=tcc) | ls";
    check_spec_error(run_cli({"explain", spec}), spec, "tcc", "unknown kernel 'tcc' (did you mean 'tc'?)");
  }
  {
    const std::string spec = "fir(n=0) | ls";
    check_spec_error(run_cli({"explain", spec}), spec, "0", "must be in [1, 100000], got 0");
  }
  {
    const std::string spec = "fir(n=10) | lss";
    check_spec_error(run_cli({"explain", spec}), spec, "lss", "did you mean 'ls'?");
  }
  {
    const std::string spec = "fir(n=10, order=3) | ls";
    check_spec_error(run_cli({"explain", spec}), spec, "order", "'fir' has no parameter 'order'");
  }
  {
    const std::string spec = "ls | fir";
    check_spec_error(run_cli({"explain", spec}), spec, "ls", "'ls' needs a model before it");
  }
  {
    // fit checks the spec before it reads any data (the data file does not exist).
    const std::string spec = "fir(n=10, kernel=fir) | ls";
    check_spec_error(run_cli({"fit", "--spec", spec, "--data", "/no/such/file.csv"}), spec, "fir",
                     "'fir' is a model, but a kernel is expected here", 1);
  }
  {
    // A syntax error: the caret points into the spec, on the same line layout.
    const std::string spec = "fir(n=10 | ls";
    const auto r = run_cli({"explain", spec});
    CHECK(r.code == 2);
    const auto l = lines(r.err);
    REQUIRE(l.size() == 3);
    CHECK(l[1] == "  " + spec);
    const std::size_t caret = l[2].find('^');
    REQUIRE(caret != std::string::npos);
    CHECK(caret >= 2);
    CHECK(caret - 2 <= spec.size());
  }
}

// ------------------------------------------------------------------ fit

TEST_CASE("fit fir(n=10) | ls estimates a known FIR system") {
  const fs::path dir = temp_dir("cli-fit");
  const FirSystem sys = make_system(11);
  const fs::path data = write_csv(dir / "data.csv", sys);
  const auto r = run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", data.string(), "--seed", "42"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["spec"] == "fir(n=10, kernel=tc, ic=zero) | ls(tol=0.0)");
  CHECK(j["seed"] == 42);
  CHECK(j["bayesid"]["version"] == bayesid::version());
  CHECK(j["data"]["samples"] == samples);
  check_estimate(j["g"], sys.g, &j["theta_std"]);
  // σ̂² estimates the noise variance 0.01: with N − n = 590 degrees of freedom its
  // relative standard error is √(2/590) ≈ 0.06, so ±30 % is five of them.
  CHECK(j["sigma2"].get<double>() == doctest::Approx(noise_std * noise_std).epsilon(0.3));
}

TEST_CASE("fit --format summary reports the stabilize stage: an already stable forward model is unchanged") {
  const fs::path dir = temp_dir("cli-summary-stabilize");
  const FirSystem sys = make_system(12);
  const fs::path data = write_csv(dir / "data.csv", sys);
  const auto r = run_cli({"fit", "--spec", "arx(na=2, nb=10) | ml | eb | stabilize(method=lmi)", "--data", data.string(),
                          "--format", "summary"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto l = lines(r.out);
  const auto it = std::find_if(l.begin(), l.end(), [](const std::string& s) { return s.rfind("  stabilized ", 0) == 0; });
  REQUIRE(it != l.end());
  CHECK(contains(*it, "unchanged (already stable, largest pole modulus 0."));
  // The JSON says the same: the stage ran and changed nothing.
  const auto j = run_cli({"fit", "--spec", "arx(na=2, nb=10) | ml | eb | stabilize(method=lmi)", "--data", data.string()});
  REQUIRE(j.code == 0);
  const auto result = nlohmann::json::parse(j.out);
  CHECK(result["stabilize"]["changed"] == false);
  CHECK(result["stabilize"]["dominant_pole"].get<double>() < 1.0);
}

TEST_CASE("fit --out writes the result file whole, and a failed run leaves an old file untouched") {
  const fs::path dir = temp_dir("cli-out");
  const FirSystem sys = make_system(12);
  const fs::path data = write_csv(dir / "data.csv", sys);
  const fs::path out = dir / "result.json";

  const auto r = run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--out", out.string()});
  INFO(r.err);
  REQUIRE(r.code == 0);
  CHECK(r.out.empty());  // the result goes to the file, not to stdout
  const std::string text = read_file(out);
  const auto j = nlohmann::json::parse(text);  // whole: it parses
  CHECK(text.back() == '\n');
  CHECK(j["spec"] == "fir(n=10, kernel=tc, ic=zero) | ls(tol=0.0)");
  CHECK(j["seed"] == 0);
  CHECK(j["bayesid"]["version"] == bayesid::version());
  check_estimate(j["g"], sys.g, nullptr);
  // The recorded spec reproduces the run: explain gives it back unchanged.
  CHECK(lines(run_cli({"explain", j["spec"].get<std::string>()}).out).at(0) == j["spec"]);

  // A run that fails on its data must not touch (or half-overwrite) the existing file.
  const fs::path ragged = dir / "ragged.csv";
  write_file(ragged, ragged_csv());
  const auto bad = run_cli({"fit", "--spec", "fir(n=2)|ls", "--data", ragged.string(), "--out", out.string()});
  CHECK(bad.code == 3);
  CHECK(read_file(out) == text);
  // Nor does a spec error, nor a run that fails inside the pipeline (too few samples).
  CHECK(run_cli({"fit", "--spec", "fir(n=10)|lss", "--data", data.string(), "--out", out.string()}).code == 2);
  CHECK(read_file(out) == text);
  write_file(dir / "short.csv", "u,y\n1,2\n2,3\n3,4\n");
  const auto short_run =
      run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", (dir / "short.csv").string(), "--out", out.string()});
  CHECK(contains(one_line_error(short_run, 3), "needs at least 11 samples"));
  CHECK(read_file(out) == text);
  // No temporary file is left beside it.
  CHECK(files_in(dir) == std::vector<fs::path>{"data.csv", "ragged.csv", "result.json", "short.csv"});

  // --out naming an existing folder: an output error (exit 6) with the real reason.
  const fs::path folder = dir / "a-folder";
  fs::create_directories(folder);
  const std::string onto_folder = one_line_error(
      run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--out", folder.string()}), 6);
  CHECK(contains(onto_folder, folder.string()));
  CHECK(contains(onto_folder, "is a folder"));
  CHECK(fs::is_directory(folder));
  CHECK(files_in(dir) == std::vector<fs::path>{"a-folder", "data.csv", "ragged.csv", "result.json", "short.csv"});

  // A folder that does not exist: an output error naming the file, nothing written.
  const fs::path nowhere = dir / "missing-folder" / "r.json";
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--out",
                                         nowhere.string()}),
                                6),
                 nowhere.string()));
}

TEST_CASE("fit --truth adds the impulse-response fit of thesis eq. (3.27)") {
  const fs::path dir = temp_dir("cli-truth");
  const FirSystem sys = make_system(16);
  const fs::path data = write_csv(dir / "data.csv", sys);
  std::string truth = "g\n";
  for (Eigen::Index k = 0; k < sys.g.size(); ++k) truth += num(sys.g(k)) + "\n";
  write_file(dir / "truth.csv", truth);

  const auto r = run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--truth", (dir / "truth.csv").string()});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  // fit = 100 (1 − ‖g − ĝ‖ / ‖g‖), recomputed from the reported ĝ.
  const auto g = j["g"].get<std::vector<double>>();
  REQUIRE(g.size() == 10);
  double err2 = 0;
  for (std::size_t k = 0; k < g.size(); ++k) err2 += std::pow(g[k] - sys.g(static_cast<Eigen::Index>(k)), 2);
  CHECK(j["fit"].get<double>() == doctest::Approx(100.0 * (1.0 - std::sqrt(err2) / sys.g.norm())));
  // With standard errors σ/√N per coefficient, ‖g − ĝ‖ ≈ √10·0.004 ≈ 0.013 against ‖g‖ ≈ 0.9:
  // the fit is near 98 %; 90 % is a wide margin.
  CHECK(j["fit"].get<double>() > 90.0);

  // A truth with the wrong number of columns, or all zero: a data error naming the truth
  // file, before anything runs.
  write_file(dir / "two.csv", "a,b\n1,2\n3,4\n");
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--truth",
                                         (dir / "two.csv").string()}),
                                3),
                 (dir / "two.csv").string() + ": the true impulse response has 2 columns but the data have 1 input"));
  write_file(dir / "zero.csv", "g\n0\n0\n");
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--truth",
                                         (dir / "zero.csv").string()}),
                                3),
                 (dir / "zero.csv").string() + ": the true impulse response is identically zero"));
}

TEST_CASE("fit --columns reads a file without a header") {
  const fs::path dir = temp_dir("cli-columns");
  const FirSystem sys = make_system(13);
  std::string text = "# a comment line, then whitespace-separated t u y\n";
  for (Eigen::Index t = 0; t < samples; ++t) text += fmt::format("{}\t{}  {}\n", t, num(sys.u(t)), num(sys.y(t)));
  const fs::path data = dir / "plain.txt";
  write_file(data, text);

  const auto r = run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--columns", "t,u,y"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  check_estimate(nlohmann::json::parse(r.out)["g"], sys.g, nullptr);

  // Without --columns: a data error that says how to name them.
  const auto no_names = run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string()});
  const std::string e = one_line_error(no_names, 3);
  CHECK(contains(e, data.string() + ":2"));
  CHECK(contains(e, "--columns t,u,y"));
  // Naming two columns of three is a data error too.
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=10)|ls", "--data", data.string(), "--columns", "u,y"}), 3),
                 "the file has 3 columns but --columns names 2"));
}

TEST_CASE("fit --input/--output with several columns: one result per output") {
  const fs::path dir = temp_dir("cli-mimo");
  std::mt19937_64 rng(14);
  std::normal_distribution<double> normal;
  Eigen::VectorXd u1(samples), u2(samples);
  for (Eigen::Index t = 0; t < samples; ++t) {
    u1(t) = normal(rng);
    u2(t) = normal(rng);
  }
  const Eigen::Index n = 6;
  // g[i][j]: from input j to output i.
  const Eigen::VectorXd g[2][2] = {{true_g(n, 0.6, 1.0), true_g(n, 0.5, -0.5)}, {true_g(n, 0.4, 0.3), true_g(n, 0.7, 1.2)}};
  Eigen::VectorXd y1 = filter(g[0][0], u1) + filter(g[0][1], u2), y2 = filter(g[1][0], u1) + filter(g[1][1], u2);
  for (Eigen::Index t = 0; t < samples; ++t) {
    y1(t) += noise_std * normal(rng);
    y2(t) += noise_std * normal(rng);
  }
  std::string text = "y2,u1,junk,u2,y1\n";
  for (Eigen::Index t = 0; t < samples; ++t)
    text += fmt::format("{},{},{},{},{}\n", num(y2(t)), num(u1(t)), t % 7, num(u2(t)), num(y1(t)));
  const fs::path data = dir / "mimo.csv";
  write_file(data, text);

  const auto r = run_cli({"fit", "--spec", "fir(n=6)|ls", "--data", data.string(), "--input", "u1,u2", "--output",
                          "y1,y2"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["data"]["inputs"] == std::vector<std::string>{"u1", "u2"});
  CHECK(j["data"]["outputs"] == std::vector<std::string>{"y1", "y2"});
  REQUIRE(j.contains("outputs"));
  REQUIRE(j["outputs"].size() == 2);
  CHECK(!j.contains("g"));  // per-output fields live in "outputs"
  CHECK(j["spec"] == "fir(n=6, kernel=tc, ic=zero) | ls(tol=0.0)");
  // 2·6 = 12 parameters per output, same per-coefficient standard error σ/√N.
  const char* names[2] = {"y1", "y2"};
  for (int i = 0; i < 2; ++i) {
    const auto& o = j["outputs"][static_cast<std::size_t>(i)];
    CHECK(o["output"] == names[i]);
    REQUIRE(o["g"].is_object());
    check_estimate(o["g"]["u1"], g[i][0], nullptr);
    check_estimate(o["g"]["u2"], g[i][1], nullptr);
  }

  // An empty name in a column list is a usage error.
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=6)|ls", "--data", data.string(), "--input", "u1,,u2"}), 2),
                 "empty name"));
  // A column that does not exist: a data error listing the columns.
  const std::string e =
      one_line_error(run_cli({"fit", "--spec", "fir(n=6)|ls", "--data", data.string(), "--input", "u3"}), 3);
  CHECK(contains(e, "no column named 'u3'"));
  CHECK(contains(e, "did you mean"));
}

TEST_CASE("data errors: exit 3, one line, file:row:col") {
  const fs::path dir = temp_dir("cli-data");
  const fs::path ragged = dir / "ragged.csv";
  write_file(ragged, ragged_csv());
  // Line 4 ("2,0.1") has 2 cells where the header has 3: the third is missing.
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=2)|ls", "--data", ragged.string()}), 3),
                 ragged.string() + ":4:3: ragged row"));

  const fs::path text = dir / "text.csv";
  write_file(text, "u,y\n1,2\n3,abc\n");
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=1)|ls", "--data", text.string()}), 3),
                 text.string() + ":3:2: non-numeric cell 'abc'"));

  const fs::path nan = dir / "nan.csv";
  write_file(nan, "u,y\n1,2\nnan,3\n");
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=1)|ls", "--data", nan.string()}), 3),
                 nan.string() + ":3:1: non-finite value"));

  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=1)|ls", "--data", (dir / "absent.csv").string()}), 3),
                 "absent.csv"));
  const fs::path empty = dir / "empty.csv";
  write_file(empty, "");
  CHECK(contains(one_line_error(run_cli({"fit", "--spec", "fir(n=1)|ls", "--data", empty.string()}), 3), "empty"));
}

TEST_CASE("numerical failure: exit 5, one line") {
  // Finite data whose squares overflow double: the least-squares residual (and σ²)
  // cannot be represented. This is a genuine floating-point failure, not bad input.
  const fs::path dir = temp_dir("cli-numerical");
  std::mt19937_64 rng(15);
  std::normal_distribution<double> normal;
  std::string text = "u,y\n";
  for (int t = 0; t < 50; ++t) text += fmt::format("{},{}\n", num(1e300 * normal(rng)), num(1e300 * normal(rng)));
  const fs::path data = dir / "huge.csv";
  write_file(data, text);
  const fs::path out = dir / "result.json";
  const auto r = run_cli({"fit", "--spec", "fir(n=2)|ls", "--data", data.string(), "--out", out.string()});
  const std::string e = one_line_error(r, 5);
  CHECK(e.rfind("numerical error: ", 0) == 0);
  CHECK(!fs::exists(out));
}

// ------------------------------------------------------------------ plugins on BAYESID_PLUGIN_PATH

TEST_CASE("a bad plugin folder on BAYESID_PLUGIN_PATH: exit 4 naming the file") {
  const fs::path bad = fixture_dir() / "bad_api";
  const std::string file = (bad / "bayesid_fixture_bad_api.so").string();
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"plugins"}, {"explain", "fir|ls"}, {"fit", "--spec", "fir|ls", "--data", "x.csv"}}) {
    const auto r = run_cli(args, {{"BAYESID_PLUGIN_PATH", bad.string()}});
    const std::string e = one_line_error(r, 4);
    CHECK(e.rfind("plugin error: ", 0) == 0);
    CHECK(contains(e, file));
    CHECK(contains(e, fmt::format("was built for plugin API 999, this bayesid speaks {}", bayesid::plugin_api_version)));
  }
  // Other bad folders, each one line with its file.
  // (A library without the plugin symbol is skipped instead: see test_registry.)
  for (const char* folder : {"throws", "dup_builtin", "undefined", "bad_schema_doc"}) {
    const auto r = run_cli({"plugins"}, {{"BAYESID_PLUGIN_PATH", (fixture_dir() / folder).string()}});
    CAPTURE(folder);
    CHECK(contains(one_line_error(r, 4), (fixture_dir() / folder).string() + "/"));
  }
  // A folder that does not exist is a plugin error too, and --version never loads plugins.
  CHECK(contains(one_line_error(run_cli({"plugins"}, {{"BAYESID_PLUGIN_PATH", "/no/such/folder"}}), 4),
                 "BAYESID_PLUGIN_PATH entry '/no/such/folder' does not exist"));
  CHECK(run_cli({"--version"}, {{"BAYESID_PLUGIN_PATH", bad.string()}}).code == 0);
}

TEST_CASE("a plugin folder on BAYESID_PLUGIN_PATH: the spec fails before and runs after (the LLVM way)") {
  const std::string spec = "fir(n=4, kernel=fixture_white) | ls";
  const std::map<std::string, std::string> with = {{"BAYESID_PLUGIN_PATH", (fixture_dir() / "good").string()}};
  check_spec_error(run_cli({"explain", spec}), spec, "fixture_white", "unknown kernel 'fixture_white'");
  const auto r = run_cli({"explain", spec}, with);
  INFO(r.err);
  CHECK(r.code == 0);
  CHECK(lines(r.out).at(0) == "fir(n=4, kernel=fixture_white, ic=zero) | ls(tol=0.0)");

  const auto listed = run_cli({"plugins", "--kind", "kernel"}, with);
  CHECK(listed.code == 0);
  CHECK(contains(listed.out, "\nfixture_white — test fixture: white-noise kernel K = λI\n  from bayesid_fixture_good.so"));
  CHECK(contains(listed.out, "\ntc — "));
  CHECK(!contains(run_cli({"plugins", "--kind", "kernel"}).out, "fixture_white"));

  // Folders are searched in order; several folders separated by ':'.
  const auto two = run_cli({"plugins", "--kind", "stage"},
                           {{"BAYESID_PLUGIN_PATH", (fixture_dir() / "not_plugin").string() + ":" +
                                                        (fixture_dir() / "good").string()}});
  CHECK(two.code == 0);
  CHECK(contains(two.out, "\nfixture_trace — "));
}
