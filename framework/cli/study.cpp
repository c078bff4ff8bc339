// bayesid study: Monte Carlo studies (docs/studies.md). The work is library code
// (bayesid/study.hpp); this file turns options into a Study, shows progress and maps
// the outcome to an exit status.
#include <fmt/format.h>
#include <unistd.h>

#include <atomic>
#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/study.hpp>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;

namespace {

std::atomic<bool> stop_requested{false};

std::string read_file_text(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

extern "C" void on_stop_signal(int signal) {
  stop_requested = true;
  std::signal(signal, SIG_DFL);  // a second signal ends the process at once
}

std::vector<std::string> strings(const po::variables_map& vm, const char* name) {
  return vm.count(name) ? vm[name].as<std::vector<std::string>>() : std::vector<std::string>{};
}

Study study_from_options(const po::variables_map& vm) {
  const auto data = strings(vm, "data"), estimators = strings(vm, "estimator"), metrics = strings(vm, "metric");
  Study study;
  if (vm.count("study")) {
    for (const char* o : {"data", "estimator", "metric", "seed", "split", "detrend"})
      if (vm.count(o) && !vm[o].defaulted())
        throw UsageError(fmt::format("--study gives the whole study: --{} cannot be added to it", o));
    const std::string file = vm["study"].as<std::string>();
    std::ifstream in(file);
    if (!in) throw DataError("cannot read the study file", file);
    note_input(file);  // no result may replace it
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw DataError(fmt::format("not JSON: {}", e.what()), file);
    }
    study = study_from_json(j, file);
  } else if (data.empty() && estimators.empty() && vm.count("out") && fs::exists(fs::path(vm["out"].as<std::string>()) / "study.json")) {
    // `--resume --out DIR` (or `--only ID --out DIR`): the folder's own study.
    study = read_study_folder(vm["out"].as<std::string>());  // a shard folder keeps its shard
  } else {
    for (const auto& d : data) {
      StudySource s;
      std::tie(s.label, s.spec) = split_label(d);
      study.data.push_back(std::move(s));
    }
    for (const auto& e : estimators) {
      StudyEstimator est;
      std::tie(est.name, est.spec) = split_label(e);
      study.estimators.push_back(std::move(est));
    }
    study.metrics = metrics;
    study.seed = vm["seed"].as<std::uint64_t>();
    if (vm.count("split")) study.split = vm["split"].as<double>();
    study.detrend = vm.count("detrend") > 0;
  }
  if (vm.count("shard")) study.shard = vm["shard"].as<std::string>();
  return study;
}

// Progress on stderr: a live bar on a terminal, else a line every 10 %.
class Progress {
 public:
  explicit Progress(bool quiet) : quiet_(quiet), tty_(::isatty(2) != 0) {}
  void operator()(const StudyProgress& p) {
    if (quiet_ || p.total == 0) return;
    const std::size_t fresh = p.done - p.resumed;
    const double rate = p.seconds > 0 ? static_cast<double>(fresh) / p.seconds : 0.0;
    const double eta = rate > 0 ? static_cast<double>(p.total - p.done) / rate : 0.0;
    const std::string text = fmt::format("{}/{} runs, {} failed, {:.1f} runs/s, ETA {:.0f} s", p.done, p.total, p.failed,
                                         rate, eta);
    if (tty_) {
      constexpr int width = 30;
      const int filled = static_cast<int>(width * p.done / p.total);
      std::cerr << fmt::format("\r[{}{}] {}\x1b[K", std::string(static_cast<std::size_t>(filled), '#'),
                               std::string(static_cast<std::size_t>(width - filled), '.'), text)
                << std::flush;
      if (p.done == p.total) std::cerr << "\n";
    } else {
      const std::size_t decile = 10 * p.done / p.total;
      if (decile > last_decile_ || p.done == p.total) {
        last_decile_ = decile;
        std::cerr << fmt::format("study: {}% {}\n", 10 * decile, text);
      }
    }
  }
  void finish() {
    if (tty_ && !quiet_) std::cerr << "\n";
  }

 private:
  bool quiet_, tty_;
  std::size_t last_decile_ = 0;
};

int only_main(const StudyPlan& plan, const po::variables_map& vm) {
  const auto key = plan.parse_id(vm["only"].as<std::string>());
  if (vm.count("result")) {
    // A study folder's files (study.json, runs.jsonl, the summaries and plots) are the study's
    // record, read by --resume and --merge: the full result of one run goes elsewhere.
    const fs::path target = fs::absolute(fs::path(vm["result"].as<std::string>()));
    std::error_code ec;
    if (fs::exists(target.parent_path() / "study.json", ec))
      throw OutputError(fmt::format("is inside the study folder '{}', whose files --resume and --merge read: "
                                    "refusing to write a run's result there (choose a path outside it)",
                                    target.parent_path().string()),
                        vm["result"].as<std::string>());
  }
  const StudyKit kit(plan);
  nlohmann::json full;
  const nlohmann::json line = kit.run(key, &full);
  if (vm.count("result") && !full.is_null()) write_json_atomically(vm["result"].as<std::string>(), full);
  std::cout << line.dump() << "\n";
  return line["status"] == "ok" ? 0 : study_exit_failed_runs;
}

bool quiet_rank() {
  // MPI ranks other than 0 leave the talking to rank 0.
  const char* rank = std::getenv("OMPI_COMM_WORLD_RANK");
  if (!rank) rank = std::getenv("PMI_RANK");
  return rank && std::string(rank) != "0";
}

int study_run(const po::variables_map& vm);

// MPI ranks other than 0 find the same errors as rank 0 (the same preflight): only
// rank 0 reports them.
int study_main(const po::variables_map& vm) {
  if (!quiet_rank()) return study_run(vm);
  try {
    return study_run(vm);
  } catch (const Error& e) {
    return static_cast<int>(e.exit_code());
  }
}

int study_run(const po::variables_map& vm) {
  Registry& registry = Registry::instance();
  const std::string plot = vm["plot"].as<std::string>();
  if (plot != "png" && plot != "svg" && plot != "none")
    throw UsageError(fmt::format("--plot must be png, svg or none, got '{}'", plot));
  if (vm.count("merge")) {
    if (!vm.count("out")) throw UsageError("--merge needs --out, the folder of the merged study");
    std::vector<fs::path> dirs;
    for (const auto& d : strings(vm, "merge")) dirs.emplace_back(d);
    const StudyOutcome o = merge_studies(dirs, vm["out"].as<std::string>(), plot, registry);
    std::cout << read_file_text(fs::path(vm["out"].as<std::string>()) / "summary.txt");
    std::cerr << fmt::format("study: merged {} folder{}: {} of {} runs, {} failed\n", dirs.size(),
                             dirs.size() == 1 ? "" : "s", o.done, o.total, o.failed);
    return o.exit_code();
  }
  const StudyPlan plan = StudyPlan::prepare(study_from_options(vm), registry);
  if (vm.count("only")) return only_main(plan, vm);
  if (vm.count("result")) throw UsageError("--result goes with --only (the full result of one run)");
  if (!vm.count("out")) throw UsageError("--out DIR is required: the folder the study writes");
  StudyOptions options;
  options.out = vm["out"].as<std::string>();
  options.jobs = vm["jobs"].as<int>();
  options.workers = vm["workers"].as<std::string>();
  if (options.jobs < 0) throw UsageError("--jobs must be at least 1 (0: the number of cores)");
  options.plot = plot;
  options.resume = vm.count("resume") > 0;
  options.stop = &stop_requested;
  options.mpi = study_mpi_launched() && !vm.count("no-mpi");
  const bool quiet = vm.count("quiet") > 0 || quiet_rank();
  Progress progress(quiet);
  options.progress = [&progress](const StudyProgress& p) { progress(p); };
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  const StudyOutcome o = run_study(plan, options);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (!o.writer || quiet_rank()) return o.exit_code();
  if (o.error_code != 0) {
    std::cerr << o.error << "\n";
    return o.exit_code();
  }
  if (!quiet) std::cout << read_file_text(options.out / "summary.txt");
  std::cerr << fmt::format("study: {} of {} runs done ({} resumed), {} failed, {:.1f} s{} -> {}\n", o.done, o.total,
                           o.resumed, o.failed, o.seconds, o.interrupted ? ", INTERRUPTED (rerun with --resume)" : "",
                           options.out.string());
  return o.exit_code();
}

}  // namespace

Command study_command() {
  return {"study",
          "study --data SOURCE... --estimator NAME=SPEC... --out DIR [--metric NAME...] [--jobs K] [--seed S] "
          "[--split F] [--plot png|svg|none] [--resume] [--shard i/K] | --study FILE --out DIR | "
          "--only DATA/RECORD/ESTIMATOR [--result FILE] | --merge DIR... --out DIR",
          "a Monte Carlo study: every record of every source by every estimator, scored by metrics "
          "(exit 8: some runs failed, 9: interrupted or incomplete)",
          [] {
            po::options_description d("study options");
            d.add_options()("data,d", po::value<std::vector<std::string>>(),
                            "a data source, repeatable: [LABEL=]GENERATOR (e.g. \"N250=bank(N=250)\") or a folder of "
                            "NNN.csv records (+ NNN.truth.csv)")(
                "estimator,e", po::value<std::vector<std::string>>(), "NAME=PIPELINE, repeatable")(
                "metric,m", po::value<std::vector<std::string>>(),
                "a metric, repeatable (default: every metric a run supports; 'bayesid plugins --kind metric')")(
                "study", po::value<std::string>(), "the study as a JSON file (as OUT/study.json)")(
                "out,o", po::value<std::string>(), "the study folder (created; rerunning it resumes)")(
                "jobs,j", po::value<int>()->default_value(0), "workers (0: the cores; per MPI rank)")(
                "workers", po::value<std::string>()->default_value("processes"),
                "processes (each worker its own plugin state: safe for any plugin) or threads; MPI ranks use threads")(
                "seed", po::value<std::uint64_t>()->default_value(0), "study seed; each run's seed derives from it")(
                "split", po::value<double>(), "estimate on the first fraction F of each record, validate on the rest")(
                "detrend", "subtract the estimation rows' means first")(
                "plot", po::value<std::string>()->default_value("png"), "boxplots: png, svg or none")(
                "resume", "continue the study in --out (which must hold it)")(
                "shard", po::value<std::string>(), "run shard i of K (every K-th run), e.g. 2/4")(
                "merge", po::value<std::vector<std::string>>()->multitoken(), "join shard folders into --out")(
                "only", po::value<std::string>(), "run one run, DATA/RECORD/ESTIMATOR, and print its runs.jsonl line")(
                "result", po::value<std::string>(), "with --only: write the run's full result JSON here")(
                "no-mpi", "run in this process even when started by mpirun")(
                "quiet,q", "no progress and no summary on stdout");
            return d;
          },
          no_positional, study_main};
}

}  // namespace bayesid::cli
