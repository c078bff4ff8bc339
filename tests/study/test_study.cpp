// bayesid study: resuming after SIGKILL, MPI ranks, --only, summaries, failures,
// plots, refusals, shards — through the real CLI and the library.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bayesid/metrics.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/study.hpp>
#include <algorithm>
#include <chrono>
#include <iterator>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <thread>

#include "support.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using bayesid::test::run_cli;
using nlohmann::json;

// A small study: 2 sources × 4 records × 2 estimators = 16 runs.
std::vector<std::string> small_study(const fs::path& out) {
  return {"study",
          "--data",      "bank(systems=4, N=120, seed=3)",
          "--data",      "bank(systems=4, N=240, seed=3)",
          "--estimator", "LS=fir(n=15) | ls",
          "--estimator", "EB=fir(n=15, kernel=dc) | ml | eb",
          "--seed",      "11",
          "--out",       out.string(),
          "--plot",      "none"};
}

std::vector<json> runs_of(const fs::path& dir) {
  std::vector<json> out;
  std::istringstream in(bayesid::test::read_file(dir / "runs.jsonl"));
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(json::parse(line));
  return out;
}

// id → the run without what depends on the clock (timing, the time metric).
std::map<std::string, std::string> content(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (json r : runs_of(dir)) {
    r.erase("timing");
    if (r.contains("metrics")) r["metrics"].erase("time");
    const std::string id = r["id"].get<std::string>();
    CHECK_MESSAGE(!out.count(id), "run " << id << " appears twice");
    out[id] = r.dump();
  }
  return out;
}

// Start the CLI without waiting for it.
pid_t spawn_cli(const std::vector<std::string>& args, const fs::path& log) {
  std::vector<std::string> argv_s{BAYESID_CLI};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, (log.string() + ".err").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<std::string> env_s;
  for (char** e = environ; *e; ++e)
    if (std::string(*e).rfind("BAYESID_PLUGIN_PATH=", 0) != 0) env_s.emplace_back(*e);
  std::vector<char*> envp;
  for (auto& s : env_s) envp.push_back(s.data());
  envp.push_back(nullptr);
  pid_t pid = 0;
  REQUIRE(posix_spawn(&pid, argv_s[0].c_str(), &actions, nullptr, argv.data(), envp.data()) == 0);
  posix_spawn_file_actions_destroy(&actions);
  return pid;
}

std::string fmt_name(int sig, const char* workers) {
  return std::string(sig == SIGTERM ? "term-" : "int-") + workers;
}

}  // namespace

TEST_CASE("study: a small study writes study.json, runs.jsonl and the summary, and rerunning it skips every run") {
  const fs::path out = bayesid::test::temp_dir("study-basic") / "s";
  auto r = run_cli(small_study(out));
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto runs = runs_of(out);
  CHECK(runs.size() == 16);
  std::set<std::string> ids;
  for (const auto& run : runs) {
    ids.insert(run["id"].get<std::string>());
    CHECK(run["status"] == "ok");
    CHECK(run["metrics"].contains("fit"));
    CHECK(run["metrics"].contains("time"));
    CHECK(run.contains("seed"));
    CHECK(run["timing"]["run"].get<double>() >= run["timing"]["fit"].get<double>());
  }
  CHECK(ids.size() == 16);
  // Default labels say what differs between the sources.
  CHECK(ids.count("N=120/0/LS"));
  CHECK(ids.count("N=240/3/EB"));
  // EB runs report their evaluations and hyperparameters; LS runs have no tuning.
  for (const auto& run : runs)
    if (run["estimator"] == "EB") {
      CHECK(run["metrics"].contains("evaluations"));
      CHECK(run["hyperparameters"].contains("lambda"));
    } else {
      CHECK_FALSE(run["metrics"].contains("evaluations"));
    }
  const json study = json::parse(bayesid::test::read_file(out / "study.json"));
  CHECK(study["estimators"][1]["spec"].get<std::string>().find("ml(optimizer=ceres") != std::string::npos);
  CHECK(study["data"][0]["label"] == "N=120");
  CHECK(fs::exists(out / "summary.txt"));
  const auto before = bayesid::test::read_file(out / "runs.jsonl");
  r = run_cli(small_study(out));
  CHECK(r.code == 0);
  CHECK(bayesid::test::read_file(out / "runs.jsonl") == before);
  CHECK(r.err.find("16 of 16 runs done (16 resumed)") != std::string::npos);
}

TEST_CASE("study: SIGKILL at a random moment, then resuming, gives the runs of an uninterrupted study") {
  const fs::path base = bayesid::test::temp_dir("study-kill");
  // 2 sources × 12 records × 2 estimators = 48 runs.
  const auto study = [&](const fs::path& out) {
    auto args = small_study(out);
    for (auto& a : args)
      if (a.rfind("bank(systems=4", 0) == 0) a.replace(0, 14, "bank(systems=12");
    args.insert(args.end(), {"--jobs", "2"});
    return args;
  };
  REQUIRE(run_cli(study(base / "reference")).code == 0);
  const auto reference = content(base / "reference");
  REQUIRE(reference.size() == 48);

  std::random_device device;
  std::mt19937_64 rng(device());
  const auto lines = [](const fs::path& file) {
    std::ifstream in(file);
    return static_cast<std::size_t>(std::count(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>(), '\n'));
  };
  for (int attempt = 0; attempt < 3; ++attempt) {
    const fs::path out = base / ("killed" + std::to_string(attempt));
    // The moment: after a random number of finished runs (1..46), plus a random 0-2 ms.
    const std::size_t after = std::uniform_int_distribution<std::size_t>(1, 46)(rng);
    const int extra_us = std::uniform_int_distribution<int>(0, 2000)(rng);
    const pid_t pid = spawn_cli(study(out), base / ("log" + std::to_string(attempt)));
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (lines(out / "runs.jsonl") < after && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    std::this_thread::sleep_for(std::chrono::microseconds(extra_us));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    const std::size_t kept = lines(out / "runs.jsonl");
    MESSAGE("attempt " << attempt << ": SIGKILL after " << after << " runs + " << extra_us << " us; " << kept
                       << " lines survived");
    // On a loaded machine the study may finish before the signal lands; the comparison
    // below holds either way.
    if (!WIFSIGNALED(status) || kept == 48) MESSAGE("every run had finished before SIGKILL arrived");
    // A run torn by a kill (here made certain: half a line, no newline) is dropped on resume.
    std::ofstream(out / "runs.jsonl", std::ios::app) << R"({"id": "N=120/1/LS", "status": "o)";
    auto resumed = study(out);
    resumed.push_back("--resume");
    const auto r = run_cli(resumed);
    INFO(r.err);
    REQUIRE(r.code == 0);
    CHECK(content(out) == reference);
  }
}

TEST_CASE("study: SIGTERM or SIGINT finish the runs in flight, write the summary and exit 9") {
  const fs::path base = bayesid::test::temp_dir("study-term");
  for (int sig : {SIGTERM, SIGINT})
    for (const char* workers : {"processes", "threads"}) {
      const fs::path out = base / fmt_name(sig, workers);
      auto args = small_study(out);
      for (auto& a : args)
        if (a.rfind("bank(systems=4", 0) == 0) a.replace(0, 14, "bank(systems=30");
      args.insert(args.end(), {"--jobs", "2", "--workers", workers});
      const pid_t pid = spawn_cli(args, base / (fmt_name(sig, workers) + ".log"));
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (!fs::exists(out / "runs.jsonl") && std::chrono::steady_clock::now() < deadline)
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      ::kill(pid, sig);
      int status = 0;
      ::waitpid(pid, &status, 0);
      REQUIRE(WIFEXITED(status));
      const json summary = json::parse(bayesid::test::read_file(out / "summary.json"));
      if (summary["done"].get<std::size_t>() < 120) {
        CHECK(WEXITSTATUS(status) == bayesid::study_exit_incomplete);
      } else {
        MESSAGE("the study finished before the signal arrived");
        CHECK(WEXITSTATUS(status) == 0);
      }
      CHECK(summary["done"].get<std::size_t>() == runs_of(out).size());
      auto resumed = args;
      resumed.push_back("--resume");
      CHECK(run_cli(resumed).code == 0);
      CHECK(runs_of(out).size() == 120);
    }
}

TEST_CASE("study: 2 MPI ranks give the runs of one process") {
  if (!bayesid::study_mpi_available()) {
    MESSAGE("built without MPI: skipped");
    return;
  }
  const fs::path base = bayesid::test::temp_dir("study-mpi");
  auto one = small_study(base / "one");
  one.insert(one.end(), {"--jobs", "1"});
  REQUIRE(run_cli(one).code == 0);
  std::vector<std::string> args{"-np", "2", "--oversubscribe", "--mca", "btl", "self,vader", BAYESID_CLI};
  auto two = small_study(base / "two");
  two.insert(two.end(), {"--jobs", "1"});
  args.insert(args.end(), two.begin() + 0, two.end());
  const auto r = bayesid::test::run_program(BAYESID_MPIEXEC, args,
                                            {{"OMPI_ALLOW_RUN_AS_ROOT", "1"}, {"OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1"}});
  INFO(r.out);
  INFO(r.err);
  REQUIRE(r.code == 0);
  CHECK(content(base / "two") == content(base / "one"));
  CHECK(bayesid::test::read_file(base / "two" / "study.json") == bayesid::test::read_file(base / "one" / "study.json"));
}

TEST_CASE("study: --only reproduces one run bit for bit") {
  const fs::path out = bayesid::test::temp_dir("study-only") / "s";
  REQUIRE(run_cli(small_study(out)).code == 0);
  for (const char* id : {"N=240/2/EB", "N=120/0/LS"}) {
    std::string line;
    for (const auto& run : runs_of(out))
      if (run["id"] == id) line = run.dump();
    REQUIRE_FALSE(line.empty());
    // From the folder's own study, and from the same command line.
    for (int from_folder = 0; from_folder < 2; ++from_folder) {
      std::vector<std::string> args = from_folder ? std::vector<std::string>{"study", "--out", out.string()}
                                                  : small_study(out);
      args.insert(args.end(), {"--only", id, "--result", (out.parent_path() / "one.json").string()});
      const auto r = run_cli(args);
      INFO(r.err);
      REQUIRE(r.code == 0);
      json a = json::parse(line), b = json::parse(r.out);
      a.erase("timing");
      b.erase("timing");
      a["metrics"].erase("time");
      b["metrics"].erase("time");
      CHECK(a.dump() == b.dump());  // doubles print round-trip exact: equal text is equal bits
      const json full = json::parse(bayesid::test::read_file(out.parent_path() / "one.json"));
      CHECK(full["seed"] == a["seed"]);
      CHECK(full["fit"].get<double>() == a["metrics"]["fit"].get<double>());
    }
  }
  const auto bad = run_cli({"study", "--out", out.string(), "--only", "N=120/9/LS"});
  CHECK(bad.code == 2);
  CHECK(bad.err.find("records are 0 to 3") != std::string::npos);
}

TEST_CASE("study: summary statistics match a direct computation from runs.jsonl") {
  const fs::path out = bayesid::test::temp_dir("study-summary") / "s";
  REQUIRE(run_cli(small_study(out)).code == 0);
  const json summary = json::parse(bayesid::test::read_file(out / "summary.json"));
  REQUIRE(summary["groups"].size() == 4);
  const auto runs = runs_of(out);
  for (const auto& g : summary["groups"]) {
    std::vector<double> fit;
    for (const auto& r : runs)
      if (r["data"] == g["data"] && r["estimator"] == g["estimator"]) fit.push_back(r["metrics"]["fit"].get<double>());
    REQUIRE(fit.size() == 4);
    CHECK(g["runs"] == 4);
    CHECK(g["failed"] == 0);
    double mean = 0;
    for (double x : fit) mean += x / 4;
    double ss = 0;
    for (double x : fit) ss += (x - mean) * (x - mean);
    std::sort(fit.begin(), fit.end());
    const json& s = g["metrics"]["fit"];
    CHECK(s["mean"].get<double>() == doctest::Approx(mean).epsilon(1e-12));
    CHECK(s["std"].get<double>() == doctest::Approx(std::sqrt(ss / 3)).epsilon(1e-12));
    // Four values: median = (x2 + x3)/2; q1 at h = 0.75, q3 at h = 2.25 (type 7).
    CHECK(s["median"].get<double>() == doctest::Approx((fit[1] + fit[2]) / 2).epsilon(1e-12));
    CHECK(s["q1"].get<double>() == doctest::Approx(fit[0] + 0.75 * (fit[1] - fit[0])).epsilon(1e-12));
    CHECK(s["q3"].get<double>() == doctest::Approx(fit[2] + 0.25 * (fit[3] - fit[2])).epsilon(1e-12));
    CHECK(s["min"].get<double>() == fit[0]);
    CHECK(s["max"].get<double>() == fit[3]);
  }
  const std::string table = bayesid::test::read_file(out / "summary.txt");
  CHECK(table.find("fit — mean ± std (median)") != std::string::npos);
  CHECK(table.find("N=240") != std::string::npos);
}

TEST_CASE("study: sample_stats against hand-computed quartiles") {
  const auto s = bayesid::sample_stats({5, 1, 4, 2, 3});
  CHECK(s.mean == 3);
  CHECK(s.median == 3);
  CHECK(s.q1 == 2);
  CHECK(s.q3 == 4);
  CHECK(s.std == doctest::Approx(std::sqrt(2.5)));
  const auto one = bayesid::sample_stats({7});
  CHECK(one.std == 0);
  CHECK(one.q1 == 7);
}

TEST_CASE("study: the fit metric is eq. 3.27 of the estimate against the record's truth") {
  const fs::path out = bayesid::test::temp_dir("study-fitmetric") / "s";
  auto args = small_study(out);
  REQUIRE(run_cli(args).code == 0);
  // The same run through the library: its fit equals impulse_fit(truth, g) from the result.
  bayesid::Registry& registry = bayesid::Registry::instance();
  const bayesid::StudyPlan plan = bayesid::StudyPlan::prepare(bayesid::read_study_folder(out), registry);
  const bayesid::StudyKit kit(plan);
  const auto key = plan.parse_id("N=120/1/EB");
  const bayesid::StudyRecord record = kit.load(key.source, key.record);
  json full;
  const json line = kit.run(key, record, &full);
  REQUIRE(line["status"] == "ok");
  const auto& g = full["g"];
  Eigen::VectorXd ghat = Eigen::VectorXd::Zero(record.truth.rows());
  for (std::size_t k = 0; k < g.size() && static_cast<Eigen::Index>(k) < ghat.size(); ++k)
    ghat(static_cast<Eigen::Index>(k)) = g[k].get<double>();
  const Eigen::VectorXd truth = record.truth.col(0);
  const double direct = 100.0 * (1.0 - (truth - ghat).norm() / truth.norm());
  CHECK(line["metrics"]["fit"].get<double>() == doctest::Approx(direct).epsilon(1e-12));
  for (const auto& r : runs_of(out))
    if (r["id"] == "N=120/1/EB") CHECK(r["metrics"]["fit"].get<double>() == line["metrics"]["fit"].get<double>());
}

TEST_CASE("study: an estimator failing on some records is recorded and the study completes (exit 8)") {
  const fs::path base = bayesid::test::temp_dir("study-fail");
  REQUIRE(run_cli({"simulate", "--spec", "bank(systems=3, N=150, seed=5)", "--out", (base / "records").string()}).code == 0);
  // Record 1 becomes too short for fir(n=40).
  std::string short_csv = "u,y\n";
  for (int i = 0; i < 30; ++i) short_csv += std::to_string(std::sin(i)) + "," + std::to_string(std::cos(i)) + "\n";
  bayesid::test::write_file(base / "records" / "002.csv", short_csv);
  const fs::path out = base / "s";
  const auto r = run_cli({"study", "--data", "recs=" + (base / "records").string(), "--estimator", "LS=fir(n=40) | ls",
                          "--estimator", "LS10=fir(n=10) | ls", "--out", out.string(), "--plot", "svg"});
  INFO(r.err);
  CHECK(r.code == bayesid::study_exit_failed_runs);
  const auto runs = runs_of(out);
  REQUIRE(runs.size() == 6);
  int failed = 0;
  for (const auto& run : runs) {
    if (run["status"] == "ok") continue;
    ++failed;
    CHECK(run["id"] == "recs/1/LS");
    CHECK(run["status"] == "data");
    CHECK_FALSE(run["error"].get<std::string>().empty());
  }
  CHECK(failed == 1);
  // A folder's run says the `bayesid fit` command that reproduces it, bit for bit.
  for (const auto& run : runs) {
    if (run["id"] != "recs/2/LS10") continue;
    REQUIRE(run.contains("command"));
    const auto fit = run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", (base / "records" / "003.csv").string(),
                              "--truth", (base / "records" / "003.truth.csv").string(), "--seed",
                              std::to_string(run["seed"].get<std::uint64_t>())});
    REQUIRE(fit.code == 0);
    const json result = json::parse(fit.out);
    CHECK(result["fit"].get<double>() == run["metrics"]["fit"].get<double>());
    CHECK(result["sigma2"].get<double>() == run["sigma2"].get<double>());
    CHECK(run["command"].get<std::string>().rfind("bayesid fit --spec 'fir(n=10, ", 0) == 0);
  }
  const json summary = json::parse(bayesid::test::read_file(out / "summary.json"));
  CHECK(summary["failed"] == 1);
  CHECK(summary["groups"][0]["failed"] == 1);
  CHECK(summary["groups"][0]["metrics"]["fit"]["n"] == 2);
  // The record's truth file no longer matches record 1's model? It still scores the others.
  CHECK(bayesid::test::read_file(out / "summary.txt").find("failed runs") != std::string::npos);
  const std::string svg = bayesid::test::read_file(out / "fit.svg");
  CHECK(svg.find("<svg") != std::string::npos);
  CHECK(svg.find("</svg>") != std::string::npos);
}

TEST_CASE("study: a metric the run lacks fails that run, naming the metric, the estimator and what it scores") {
  const fs::path out = bayesid::test::temp_dir("study-metric-lacks") / "s";
  const auto r = run_cli({"study", "--data", "bank(systems=1, N=320, seed=3)", "--estimator", "EB=fir(n=15) | ml | eb",
                          "--estimator", "SGP=fir(n=15) | online(every=10, init=300)", "--metric", "update_seconds",
                          "--seed", "1", "--out", out.string(), "--plot", "none"});
  CHECK(r.code == 8);  // completed, with failed runs
  for (const auto& run : runs_of(out)) {
    CAPTURE(run.dump());
    if (run["estimator"] == "EB") {
      CHECK(run["status"] == "data");
      const std::string error = run["error"].get<std::string>();
      CHECK(error.find("metric 'update_seconds' does not apply to this run of EB") != std::string::npos);
      CHECK(error.find("cumulative update seconds") != std::string::npos);
    } else {
      CHECK(run["status"] == "ok");
      CHECK(run["metrics"]["update_seconds"].get<double>() > 0);
    }
  }
}

TEST_CASE("study: boxplots are valid PNG files") {
  const fs::path out = bayesid::test::temp_dir("study-png") / "s";
  auto args = small_study(out);
  args.back() = "png";
  REQUIRE(run_cli(args).code == 0);
  for (const char* metric : {"fit", "time", "evaluations"}) {
    const std::string png = bayesid::test::read_file(out / (std::string(metric) + ".png"));
    REQUIRE(png.size() > 64);
    CHECK(png.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0);
    CHECK(png.compare(12, 4, "IHDR") == 0);
    // Width and height (big-endian) of the 960×540 terminal; the file ends with IEND.
    const auto be32 = [&](std::size_t at) {
      return (static_cast<unsigned>(static_cast<unsigned char>(png[at])) << 24) |
             (static_cast<unsigned>(static_cast<unsigned char>(png[at + 1])) << 16) |
             (static_cast<unsigned>(static_cast<unsigned char>(png[at + 2])) << 8) |
             static_cast<unsigned>(static_cast<unsigned char>(png[at + 3]));
    };
    CHECK(be32(16) == 960);
    CHECK(be32(20) == 540);
    CHECK(png.compare(png.size() - 8, 4, "IEND") == 0);
    CHECK(fs::exists(out / (std::string(metric) + ".gp")));
  }
}

TEST_CASE("study: a folder holding a different study, or no study, is refused") {
  const fs::path base = bayesid::test::temp_dir("study-refuse");
  REQUIRE(run_cli(small_study(base / "s")).code == 0);
  auto other = small_study(base / "s");
  other[std::find(other.begin(), other.end(), "11") - other.begin()] = "12";
  const auto r = run_cli(other);
  CHECK(r.code == 2);
  CHECK(r.err.find("holds a different study (seed: 11 in the folder, 12 now)") != std::string::npos);
  bayesid::test::write_file(base / "junk" / "notes.txt", "mine\n");
  const auto junk = run_cli(small_study(base / "junk"));
  CHECK(junk.code == 6);  // an output error, as simulate's: the folder's files would be mixed with the study's
  CHECK(junk.err.find("is not a study folder") != std::string::npos);
  const auto resume = run_cli({"study", "--resume", "--out", (base / "nothing").string()});
  CHECK(resume.code == 2);
}

TEST_CASE("study: spec, data and metric errors are found before the first run") {
  const fs::path base = bayesid::test::temp_dir("study-preflight");
  auto spec = small_study(base / "a");
  spec[8] = "EB=fir(n=15, kernel=dcc) | ml | eb";
  auto r = run_cli(spec);
  CHECK(r.code == 2);
  CHECK(r.err.find("did you mean 'dc'") != std::string::npos);
  CHECK_FALSE(fs::exists(base / "a"));
  auto metric = small_study(base / "b");
  metric.insert(metric.end(), {"--metric", "fitt"});
  r = run_cli(metric);
  CHECK(r.code == 2);
  CHECK(r.err.find("did you mean 'fit'") != std::string::npos);
  auto data = small_study(base / "c");
  data[2] = (base / "missing-folder").string();
  r = run_cli(data);
  CHECK(r.code == 3);  // a path (no spec has a '/'), and no folder there: a data error that says so
  CHECK(r.err.find("no such folder") != std::string::npos);
  auto dup = small_study(base / "d");
  dup[4] = "bank(systems=4, N=120, seed=3)";
  r = run_cli(dup);
  CHECK(r.code == 2);
  CHECK(r.err.find("two data sources are labelled") != std::string::npos);
}

TEST_CASE("study: shards merged give the runs of the whole study") {
  const fs::path base = bayesid::test::temp_dir("study-shard");
  REQUIRE(run_cli(small_study(base / "all")).code == 0);
  for (const char* shard : {"1/3", "2/3", "3/3"}) {
    auto args = small_study(base / (std::string("shard") + shard[0]));
    args.insert(args.end(), {"--shard", shard});
    REQUIRE(run_cli(args).code == 0);
  }
  CHECK(runs_of(base / "shard1").size() == 6);
  CHECK(runs_of(base / "shard3").size() == 5);
  auto partial = run_cli({"study", "--merge", (base / "shard1").string(), (base / "shard2").string(), "--out",
                          (base / "partial").string(), "--plot", "none"});
  CHECK(partial.code == bayesid::study_exit_incomplete);
  const auto r = run_cli({"study", "--merge", (base / "shard1").string(), (base / "shard2").string(),
                          (base / "shard3").string(), "--out", (base / "merged").string(), "--plot", "none"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  CHECK(content(base / "merged") == content(base / "all"));
  CHECK(bayesid::test::read_file(base / "merged" / "study.json") == bayesid::test::read_file(base / "all" / "study.json"));
}

TEST_CASE("study: labels, run seeds and the study file") {
  CHECK(bayesid::split_label("N250=bank(N=250)") == std::pair<std::string, std::string>{"N250", "bank(N=250)"});
  CHECK(bayesid::split_label("bank(N=250)") == std::pair<std::string, std::string>{"", "bank(N=250)"});
  CHECK(bayesid::split_label("EB=fir(n=100, kernel=dc) | ml | eb").first == "EB");
  const auto s = bayesid::study_run_seed(1, "N=250", 17, "EB");
  CHECK(s == bayesid::study_run_seed(1, "N=250", 17, "EB"));
  CHECK(s != bayesid::study_run_seed(2, "N=250", 17, "EB"));
  CHECK(s != bayesid::study_run_seed(1, "N=250", 18, "EB"));
  CHECK(s != bayesid::study_run_seed(1, "N=250", 17, "LS"));
  const fs::path base = bayesid::test::temp_dir("study-file");
  bayesid::test::write_file(base / "study.json", R"J({"data": ["bank(systems=2, N=100)"],
    "estimators": [{"name": "LS", "spec": "fir(n=10) | ls"}], "metrics": ["fit"], "seed": 4})J");
  const auto r = run_cli({"study", "--study", (base / "study.json").string(), "--out", (base / "s").string(), "--plot",
                          "none", "--quiet"});
  INFO(r.err);
  REQUIRE(r.code == 0);
  // runs.jsonl is in completion order (two workers may finish record 1 first).
  auto runs = runs_of(base / "s");
  std::sort(runs.begin(), runs.end(), [](const json& a, const json& b) { return a["id"] < b["id"]; });
  REQUIRE(runs.size() == 2);
  CHECK(runs[0]["id"] == "bank/0/LS");
  CHECK(runs[0]["metrics"].size() == 1);
  bayesid::test::write_file(base / "bad.json", R"J({"data": [], "estimator": []})J");
  CHECK(run_cli({"study", "--study", (base / "bad.json").string(), "--out", (base / "t").string()}).code == 2);
}

TEST_CASE("plot: the impulse-response estimate with its band and the truth") {
  const fs::path base = bayesid::test::temp_dir("plot");
  REQUIRE(run_cli({"simulate", "--spec", "bank(systems=1, N=200, seed=2)", "--out", base.string()}).code == 0);
  const auto fit = run_cli({"fit", "--spec", "fir(n=30, kernel=dc) | ml | eb", "--data", (base / "001.csv").string(),
                            "--out", (base / "r.json").string()});
  REQUIRE(fit.code == 0);
  for (const char* ext : {"png", "svg"}) {
    const fs::path image = base / (std::string("g.") + ext);
    const auto r = run_cli({"plot", "--result", (base / "r.json").string(), "--truth", (base / "001.truth.csv").string(),
                            "--out", image.string()});
    INFO(r.err);
    REQUIRE(r.code == 0);
    const std::string bytes = bayesid::test::read_file(image);
    if (std::string(ext) == "png") CHECK(bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0);
    else {
      CHECK(bytes.find("<svg") != std::string::npos);
      CHECK(bytes.find("±2σ") != std::string::npos);  // the band's legend
      CHECK(bytes.find("truth") != std::string::npos);
    }
  }
  CHECK(run_cli({"plot", "--result", (base / "r.json").string(), "--out", (base / "g.jpg").string()}).code == 2);
  // A one-output result: --output names that output or is refused.
  CHECK(run_cli({"plot", "--result", (base / "r.json").string(), "--output", "y", "--out", (base / "y.svg").string()})
            .code == 0);
  const auto wrong =
      run_cli({"plot", "--result", (base / "r.json").string(), "--output", "zz", "--out", (base / "z.svg").string()});
  CHECK(wrong.code == 2);
  CHECK(wrong.err.find("the result has one output, 'y', not 'zz'") != std::string::npos);
  CHECK_FALSE(fs::exists(base / "z.svg"));
  CHECK(run_cli({"plot", "--result", (base / "001.csv").string(), "--out", (base / "x.png").string()}).code == 3);
}

TEST_CASE("study: two workers (processes or threads) tuning with ipopt give the runs of one worker") {
  // Ipopt evaluates the objective outside its process-wide lock (optimizers/ipopt):
  // concurrent solves must still give exactly the sequential results.
  const fs::path base = bayesid::test::temp_dir("study-ipopt");
  const auto args = [&](const std::string& out, const char* jobs) {
    return std::vector<std::string>{"study",  "--data", "bank(systems=8, N=200, seed=4)", "--estimator",
                                    "EB=fir(n=20, kernel=dc) | ml(optimizer=ipopt) | eb", "--out", (base / out).string(),
                                    "--plot", "none", "--jobs", jobs};
  };
  REQUIRE(run_cli(args("one", "1")).code == 0);
  REQUIRE(run_cli(args("two", "2")).code == 0);  // worker processes (the default)
  auto threads = args("threads", "2");
  threads.insert(threads.end(), {"--workers", "threads"});
  REQUIRE(run_cli(threads).code == 0);
  CHECK(content(base / "two") == content(base / "one"));
  CHECK(content(base / "threads") == content(base / "one"));
  CHECK(content(base / "one").size() == 8);
}

TEST_CASE("study: a worker process that crashes has its runs recorded as failed, and the study completes") {
  const fs::path out = bayesid::test::temp_dir("study-crash") / "s";
  const std::string source = "bank(systems=8, N=100, seed=9)";
  const auto r = run_cli({"study", "--data", source, "--estimator", "C=fir(n=10) | study_crash | ls", "--estimator",
                          "LS=fir(n=10) | ls", "--jobs", "2", "--out", out.string(), "--plot", "none"},
                         {{"BAYESID_PLUGIN_PATH", STUDY_CRASH_DIR}});
  INFO(r.err);
  // Which records crash: those whose first input sample is positive.
  bayesid::Registry& registry = bayesid::Registry::instance();
  const auto generator = registry.create<bayesid::DatasetGenerator>(*registry.bind_text(source, bayesid::Kind::dataset));
  std::set<std::string> crashing;
  for (std::size_t i = 0; i < 8; ++i)
    if (generator->generate(i).data.u(0, 0) > 0) crashing.insert("bank/" + std::to_string(i) + "/C");
  REQUIRE_FALSE(crashing.empty());
  REQUIRE(crashing.size() < 8);
  CHECK(r.code == bayesid::study_exit_failed_runs);
  const auto runs = runs_of(out);
  CHECK(runs.size() == 16);
  std::set<std::string> failed;
  for (const auto& run : runs)
    if (run["status"] != "ok") {
      failed.insert(run["id"].get<std::string>());
      CHECK(run["status"] == "internal");
      CHECK(run["error"].get<std::string>().find("worker process died (signal 6)") != std::string::npos);
    }
  CHECK(failed == crashing);
}
