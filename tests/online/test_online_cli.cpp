// `bayesid online` as a real process: a file and standard input (rows as they arrive),
// one JSON line per update then the result, a partial last chunk, a time-varying truth
// (g@K), and bad input (a NaN row: a data error naming it, the lines printed so far valid).
#include <doctest/doctest.h>

#include <fmt/format.h>
#include <bayesid/study.hpp>

#include <nlohmann/json.hpp>
#include <sstream>

#include "../stages/common.hpp"
#include "support.hpp"

using bayesid::test::run_cli;
using bayesid::test::run_program;
using namespace stages_test;

namespace {

std::vector<nlohmann::json> lines(const std::string& out) {
  std::vector<nlohmann::json> v;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) v.push_back(nlohmann::json::parse(line));
  return v;
}

std::string csv(const bayesid::Dataset& d) {
  std::string s = "u,y\n";
  for (Index t = 0; t < d.samples(); ++t) s += fmt::format("{:.17g},{:.17g}\n", d.u(t, 0), d.y(t, 0));
  return s;
}

const char* kSpec = "fir(n=20, kernel=tc) | online(every=10, init=200, forget=ff, gamma=0.99)";

}  // namespace

TEST_CASE("bayesid online: a file and the same rows on standard input give the same lines") {
  const auto dir = bayesid::test::temp_dir("online_cli");
  const VectorXd g1 = damped(20, 0.7), g2 = damped(20, 0.5, -1.0);
  bayesid::Dataset d = fir_record(g1, 505, 0.2, 3);
  const bayesid::Dataset d2 = fir_record(g2, 505, 0.2, 3);
  d.y.bottomRows(205) = d2.y.bottomRows(205);  // the system changes at sample 301
  bayesid::test::write_file(dir / "plant.csv", csv(d));
  std::string truth = "g@1,g@301\n";
  for (Index k = 0; k < 20; ++k) truth += fmt::format("{:.17g},{:.17g}\n", g1(k), g2(k));
  bayesid::test::write_file(dir / "truth.csv", truth);

  const auto r = run_cli({"online", "--spec", kSpec, "--data", (dir / "plant.csv").string(), "--truth",
                          (dir / "truth.csv").string()});
  REQUIRE_MESSAGE(r.code == 0, r.err);
  const auto v = lines(r.out);
  // init at 200, 30 chunks to 500, a partial chunk to 505, then the result.
  REQUIRE(v.size() == 33);
  CHECK(v[0]["k"] == 200);
  CHECK(v[31]["k"] == 505);
  CHECK(v[31]["partial"] == true);
  const auto& result = v.back();
  CHECK(result["online"]["partial_last_chunk"] == true);
  CHECK(result["updates"].size() == 32);
  CHECK(result["spec"].get<std::string>().find("online(") != std::string::npos);
  // The fit follows the truth in force: it drops at the switch and recovers.
  CHECK(v[10]["fit"].get<double>() > 80);   // k = 300, first system
  CHECK(v[11]["fit"].get<double>() < v[10]["fit"].get<double>() - 20);  // k = 310 against the second
  CHECK(v[30]["fit"].get<double>() > 50);   // k = 500: recovered from about −120 (γ = 0.99)
  CHECK(result["fit"].get<double>() == doctest::Approx(v[31]["fit"].get<double>()));

  // The same rows through a pipe: identical update lines (timings aside).
  const auto p = run_program("/bin/sh", {"-c", fmt::format("cat '{}' | '{}' online --spec '{}' --data - --truth '{}'",
                                                           (dir / "plant.csv").string(), BAYESID_CLI, kSpec,
                                                           (dir / "truth.csv").string())});
  REQUIRE_MESSAGE(p.code == 0, p.err);
  const auto w = lines(p.out);
  REQUIRE(w.size() == v.size());
  for (std::size_t i = 0; i + 1 < v.size(); ++i) {
    CHECK(w[i]["k"] == v[i]["k"]);
    CHECK(w[i]["eta"] == v[i]["eta"]);
    CHECK(w[i]["fit"] == v[i]["fit"]);
  }
}

TEST_CASE("bayesid online: a NaN row is a data error naming its line, the updates before it stay valid") {
  const auto dir = bayesid::test::temp_dir("online_cli_nan");
  const bayesid::Dataset d = fir_record(damped(20), 400, 0.2, 5);
  std::string text = csv(d);
  // line 1 is the header: sample 251 is on line 252
  std::istringstream in(text);
  std::string out, line;
  for (int no = 1; std::getline(in, line); ++no) out += (no == 252 ? std::string("0.5,nan") : line) + "\n";
  bayesid::test::write_file(dir / "bad.csv", out);
  const auto r = run_cli({"online", "--spec", kSpec, "--data", (dir / "bad.csv").string()});
  CHECK(r.code == 3);
  CHECK_MESSAGE(r.err.find("bad.csv:252") != std::string::npos, r.err);
  const auto v = lines(r.out);  // every printed line parses
  REQUIRE(v.size() == 6);       // k = 200, 210, ..., 250
  CHECK(v.back()["k"] == 250);

  // Bad specs are spec errors (exit 2) before anything is read.
  const auto s = run_cli({"online", "--spec", "fir(n=20) | online(every=0)", "--data", "-"});
  CHECK(s.code == 2);
  const auto m = run_cli({"online", "--spec", "fir(n=20) | ml | eb", "--data", (dir / "bad.csv").string()});
  CHECK(m.code == 2);
  CHECK_MESSAGE(m.err.find("stream") != std::string::npos, m.err);
  // Too few samples for the model at the end of the stream: a data error.
  bayesid::test::write_file(dir / "short.csv", "u,y\n1,2\n3,4\n");
  CHECK(run_cli({"online", "--spec", kSpec, "--data", (dir / "short.csv").string()}).code == 3);
  // A malformed time-varying truth header.
  bayesid::test::write_file(dir / "t.csv", "g@x\n1\n");
  CHECK(run_cli({"online", "--spec", kSpec, "--data", (dir / "short.csv").string(), "--truth", (dir / "t.csv").string()})
            .code == 3);
}

TEST_CASE("a time-varying bank: simulate writes g@K, and online, fit and study score each update against the regime in force") {
  const auto dir = bayesid::test::temp_dir("online_cli_tvbank");
  const std::string bank = "tvbank(systems=1, N=500, switch=250, order=8, truth_length=20, snr=5, seed=3)";
  const auto sim = run_cli({"simulate", "--spec", bank, "--out", (dir / "bank").string()});
  REQUIRE_MESSAGE(sim.code == 0, sim.err);
  const std::string truth = bayesid::test::read_file(dir / "bank" / "001.truth.csv");
  CHECK(truth.substr(0, truth.find('\n')) == "g@1,g@251");
  const std::string record = (dir / "bank" / "001.csv").string(), truth_file = (dir / "bank" / "001.truth.csv").string();
  // An ordinary truth reader refuses it (two regimes are not two inputs).
  CHECK_THROWS_AS((void)bayesid::read_truth(truth_file), bayesid::DataError);
  const bayesid::RecordTruth rt = bayesid::read_record_truth(truth_file, 500);
  REQUIRE(rt.truths.size() == 2);
  CHECK(rt.truths[1].from == 251);
  CHECK(rt.truth == rt.truths[1].g);  // in force at the end

  const char* spec = "fir(n=20, kernel=tc) | online(every=10, init=100, forget=ff, gamma=0.98)";
  const auto on = run_cli({"online", "--spec", spec, "--data", record, "--truth", truth_file});
  REQUIRE_MESSAGE(on.code == 0, on.err);
  const auto v = lines(on.out);
  REQUIRE(v.size() == 42);  // k = 100, 110, ..., 500 and the result
  // The regime in force: the fit falls at the switch (k = 260 against the second system).
  CHECK(v[16]["k"] == 260);
  CHECK(v[16]["fit"].get<double>() < v[15]["fit"].get<double>() - 10);

  // bayesid fit with the same truth file: the same updates, the final fit against the second.
  const auto fit = run_cli({"fit", "--spec", spec, "--data", record, "--truth", truth_file, "--out",
                            (dir / "fit.json").string()});
  REQUIRE_MESSAGE(fit.code == 0, fit.err);
  const nlohmann::json f = nlohmann::json::parse(bayesid::test::read_file(dir / "fit.json"));
  REQUIRE(f["updates"].size() == 41);
  for (std::size_t i = 0; i < 41; ++i) CHECK(f["updates"][i]["fit"] == v[i]["fit"]);
  CHECK(f["fit"] == v.back()["fit"]);

  // A study of the generator, and of the simulated folder: the run's updates are the same.
  for (const std::string& source : {"TV=" + bank, "TV=" + (dir / "bank").string()}) {
    CAPTURE(source);
    const auto st = run_cli({"study", "--data", source, "--estimator", std::string("TC=") + spec, "--out",
                             (dir / "study").string(), "--plot", "none", "--quiet", "--only", "TV/0/TC", "--result",
                             (dir / "one.json").string()});
    REQUIRE_MESSAGE(st.code == 0, st.err);
    const nlohmann::json full = nlohmann::json::parse(bayesid::test::read_file(dir / "one.json"));
    REQUIRE(full["updates"].size() == 41);
    for (std::size_t i = 0; i < 41; ++i) CHECK(full["updates"][i]["fit"] == v[i]["fit"]);
    CHECK(nlohmann::json::parse(st.out)["metrics"]["fit"] == v.back()["fit"]);
  }
}
