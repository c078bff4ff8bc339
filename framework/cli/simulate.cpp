// bayesid simulate: write the records of a dataset generator to a folder.
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;

namespace {

// --- simulate -----------------------------------------------------------------

// SIGINT or SIGTERM while records are written: stop after the record in hand, so that the
// hidden folder is removed (AtomicFolder's destructor) and one line says so. A second signal
// ends the process at once.
std::atomic<int> stop_signal{0};
extern "C" void on_simulate_signal(int signal) {
  stop_signal = signal;
  std::signal(signal, SIG_DFL);
}

int simulate_main(const po::variables_map& vm) {
  // The spec (and the generator's size bounds) and the target folder are checked before
  // anything is generated; the records are written into a hidden sibling folder that
  // replaces the target whole at the end (bayesid/io.hpp), so a failed or interrupted
  // run leaves the target as it was, and no stale records survive a --force.
  Registry& registry = Registry::instance();
  const auto config = registry.bind_text(vm["spec"].as<std::string>(), Kind::dataset);
  const auto generator = registry.create<DatasetGenerator>(*config);
  const std::string dir = vm["out"].as<std::string>();
  stop_signal = 0;
  std::signal(SIGINT, on_simulate_signal);
  std::signal(SIGTERM, on_simulate_signal);
  struct Restore {
    ~Restore() {
      std::signal(SIGINT, SIG_DFL);
      std::signal(SIGTERM, SIG_DFL);
    }
  } restore;
  AtomicFolder folder(dir, vm.count("force") > 0);
  const std::size_t count = generator->count();
  for (std::size_t i = 0; i < count; ++i) {
    if (const int sig = stop_signal.load(); sig != 0)
      throw OutputError(fmt::format("interrupted by {} after {} of {} records: nothing written (the folder is as it was)",
                                    sig == SIGINT ? "SIGINT" : "SIGTERM", i, count),
                        dir);
    const GeneratedData g = generator->generate(i);
    const std::string stem = fmt::format("{:03}", i + 1);
    Eigen::MatrixXd values(g.data.samples(), g.data.inputs() + g.data.outputs());
    values << g.data.u, g.data.y;
    std::vector<std::string> names = g.data.input_names;
    names.insert(names.end(), g.data.output_names.begin(), g.data.output_names.end());
    write_csv(folder.path() / (stem + ".csv"), names, values);
    if (!g.truths.empty()) {
      // A time-varying truth: one column g@K per regime (read_timed_truth's format), of one
      // input; regimes of unequal length are padded with zeros (g(k) = 0 past its length).
      if (g.data.inputs() != 1)
        throw DataError(fmt::format("record {}: a time-varying truth is written for one input, this record has {}",
                                    i + 1, g.data.inputs()),
                        config->canonical());
      Eigen::Index length = 0;
      for (const auto& t : g.truths) length = std::max(length, t.g.rows());
      Eigen::MatrixXd columns = Eigen::MatrixXd::Zero(length, static_cast<Eigen::Index>(g.truths.size()));
      std::vector<std::string> truth_names;
      for (std::size_t j = 0; j < g.truths.size(); ++j) {
        columns.col(static_cast<Eigen::Index>(j)).head(g.truths[j].g.rows()) = g.truths[j].g.col(0);
        truth_names.push_back(fmt::format("g@{}", g.truths[j].from));
      }
      write_csv(folder.path() / (stem + ".truth.csv"), truth_names, columns);
    } else if (g.truth.size() > 0) {
      std::vector<std::string> truth_names;
      if (g.truth.cols() == 1) truth_names = {"g"};
      else
        for (const auto& in : g.data.input_names) truth_names.push_back("g_" + in);
      write_csv(folder.path() / (stem + ".truth.csv"), truth_names, g.truth);
    }
  }
  write_file_atomically(folder.path() / "spec.txt", config->canonical() + "\n");
  folder.commit();
  std::cerr << fmt::format("wrote {} record{} to {}\n", count, count == 1 ? "" : "s", escape_control(dir));
  return 0;
}

}  // namespace

Command simulate_command() {
  return {"simulate", "simulate --spec GENERATOR --out DIR [--force]",
         "write generated records (DIR/NNN.csv with u,y and DIR/NNN.truth.csv with g, or g@K for a time-varying truth)",
         [] {
           po::options_description d("simulate options");
           d.add_options()("spec,s", po::value<std::string>()->required(), "dataset generator, e.g. \"bank(systems=20)\"")(
               "out", po::value<std::string>()->required(),
               "output folder: new or empty (created whole at the end, parents too)")(
               "force", "replace the content of a non-empty --out folder whole (no stale records survive)");
           return d;
         },
         no_positional, simulate_main};
}

}  // namespace bayesid::cli
