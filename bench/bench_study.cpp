// bench_study: the Table 3.1-size Empirical Bayes study through `bayesid study`.
//
//   200 systems × N ∈ {250, 500, 2500}, fir(n=100, kernel=dc) | ml | eb  (600 runs)
//
// 1. bare: the same 600 fits by Pipeline::run in this process, one after the other
//    (records generated outside the timed region) — the cost of the estimator alone;
// 2. the CLI with --jobs 1, --jobs 2 and (with MPI) mpirun -np 2 --jobs 1: wall time,
//    runs/s, speed-up over --jobs 1, and the harness overhead against the bare fits:
//    (wall·workers − Σ bare) / Σ bare, which includes process start-up, plugin loading,
//    generating the records, scoring, and one fdatasync'd line per run; and the same
//    without generating the records (which any study must do: the bare loop did it
//    outside its clock). harness_per_run_ms: a run's own seconds beyond its fit and
//    its share of the record's generation (scoring, the runs.jsonl line).
// Medians over --repeats (default 1: the study is long). Prints JSON.
//   bench_study [--systems S] [--repeats R] [--quick]   (--quick: 20 systems)
#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/study.hpp>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <string>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using clock_type = std::chrono::steady_clock;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int spawn_wait(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  std::vector<std::string> copy = args;
  for (auto& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  if (posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ) != 0) return -1;
  posix_spawn_file_actions_destroy(&actions);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

struct StudyTiming {
  double wall = 0, fit_sum = 0, load_sum = 0, overhead_run_median = 0, load_run_median = 0;
  std::size_t runs = 0, failed = 0;
};

StudyTiming run_cli_study(const std::vector<std::string>& prefix, const std::vector<std::string>& data,
                          const std::string& estimator, const std::string& jobs, const fs::path& out) {
  fs::remove_all(out);
  std::vector<std::string> args = prefix;
  args.insert(args.end(), {BAYESID_CLI, "study", "--estimator", estimator, "--jobs", jobs, "--out", out.string(),
                           "--plot", "none", "--quiet", "--seed", "1"});
  for (const auto& d : data) args.insert(args.end(), {"--data", d});
  const auto start = clock_type::now();
  const int code = spawn_wait(args);
  StudyTiming t;
  t.wall = std::chrono::duration<double>(clock_type::now() - start).count();
  if (code != 0 && code != bayesid::study_exit_failed_runs)
    throw std::runtime_error(fmt::format("the study exited with {}", code));
  std::ifstream in(out / "runs.jsonl");
  std::string line;
  std::vector<double> overhead, loads;
  while (std::getline(in, line)) {
    const json r = json::parse(line);
    ++t.runs;
    if (r["status"] != "ok") {
      ++t.failed;
      continue;
    }
    const double fit = r["timing"]["fit"].get<double>(), load = r["timing"]["load"].get<double>();
    t.fit_sum += fit;
    t.load_sum += load;
    overhead.push_back(r["timing"]["run"].get<double>() - fit - load);
    loads.push_back(load);
  }
  if (!overhead.empty()) t.overhead_run_median = median(overhead);
  if (!loads.empty()) t.load_run_median = median(loads);
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  int systems = 200, repeats = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") systems = 20;
    else if (a == "--systems" && i + 1 < argc) systems = std::atoi(argv[++i]);
    else if (a == "--repeats" && i + 1 < argc) repeats = std::max(1, std::atoi(argv[++i]));
    else {
      std::cerr << "usage: bench_study [--systems S] [--repeats R] [--quick]\n";
      return 2;
    }
  }
  setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
  const std::string estimator_spec = "fir(n=100, kernel=dc) | ml | eb";
  std::vector<std::string> data;
  for (int N : {250, 500, 2500}) data.push_back(fmt::format("bank(systems={}, N={}, seed=1)", systems, N));
  const std::size_t total = data.size() * static_cast<std::size_t>(systems);

  // 1. The bare fits, with the study's own seeds.
  bayesid::Registry& registry = bayesid::Registry::instance();
  bayesid::Study study;
  for (const auto& d : data) study.data.push_back({"", d, ""});
  study.estimators.push_back({"EB", estimator_spec});
  study.seed = 1;
  const bayesid::StudyPlan plan = bayesid::StudyPlan::prepare(study, registry);
  const bayesid::StudyKit kit(plan);
  const auto pipeline = bayesid::Pipeline::build(estimator_spec, registry);
  std::vector<double> bare;
  for (int rep = 0; rep < repeats; ++rep) {
    double sum = 0;
    for (std::size_t i = 0; i < plan.total_runs(); ++i) {
      const auto key = plan.key(i);
      const bayesid::StudyRecord record = kit.load(key.source, key.record);
      bayesid::RunOptions options;
      options.truth = record.truth;
      options.seed = bayesid::study_run_seed(1, plan.study().data[key.source].label, key.record, "EB");
      const auto start = clock_type::now();
      try {
        (void)pipeline.run(record.data, options);
      } catch (const bayesid::Error&) {
      }
      sum += std::chrono::duration<double>(clock_type::now() - start).count();
    }
    bare.push_back(sum);
  }
  const double bare_s = median(bare);

  // 2. The CLI.
  const fs::path work = fs::temp_directory_path() / fmt::format("bayesid-bench-study-{}", ::getpid());
  struct Config {
    std::string name;
    std::vector<std::string> prefix;
    std::string jobs;
    int workers;
  };
  std::vector<Config> configs = {{"jobs1", {}, "1", 1}, {"jobs2", {}, "2", 2}};
  if (bayesid::study_mpi_available() && std::string(BAYESID_MPIEXEC).size() > 0)
    configs.push_back({"mpi2", {BAYESID_MPIEXEC, "-np", "2", "--mca", "btl", "self,vader"}, "1", 2});
  json out;
  out["benchmark"] = "study";
  out["study"] = {{"data", data}, {"estimator", estimator_spec}, {"runs", total}};
  out["repeats"] = repeats;
  out["cores"] = std::thread::hardware_concurrency();
  out["bare_fit"] = {{"seconds", bare_s}, {"per_run_ms", 1e3 * bare_s / static_cast<double>(total)}};
  double jobs1_wall = 0;
  for (const auto& c : configs) {
    std::vector<double> wall, fit_sum, load_sum, over_run, load_run;
    std::size_t failed = 0;
    for (int rep = 0; rep < repeats; ++rep) {
      const StudyTiming t = run_cli_study(c.prefix, data, "EB=" + estimator_spec, c.jobs, work / c.name);
      if (t.runs != total) throw std::runtime_error(fmt::format("{}: {} of {} runs", c.name, t.runs, total));
      wall.push_back(t.wall);
      fit_sum.push_back(t.fit_sum);
      over_run.push_back(t.overhead_run_median);
      load_sum.push_back(t.load_sum);
      load_run.push_back(t.load_run_median);
      failed = t.failed;
    }
    const double w = median(wall);
    if (c.name == "jobs1") jobs1_wall = w;
    out["cli"][c.name] = {
        {"wall_s", w},
        {"runs_per_s", static_cast<double>(total) / w},
        {"speedup_vs_jobs1", jobs1_wall > 0 ? jobs1_wall / w : 1.0},
        {"fit_sum_s", median(fit_sum)},
        {"overhead_vs_bare_pct", 100.0 * (w * c.workers - bare_s) / bare_s},
        {"overhead_vs_own_fits_pct", 100.0 * (w * c.workers - median(fit_sum)) / median(fit_sum)},
        {"overhead_vs_bare_excl_generation_pct", 100.0 * (w * c.workers - bare_s - median(load_sum)) / bare_s},
        {"generation_per_run_ms_median", 1e3 * median(load_run)},
        {"harness_per_run_ms_median", 1e3 * median(over_run)},
        {"failed", failed}};
  }
  fs::remove_all(work);
  std::cout << out.dump(2) << "\n";
  return 0;
}
