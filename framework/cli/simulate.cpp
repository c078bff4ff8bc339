// bayesid simulate: write the records of a dataset generator to a folder.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;

namespace {

// --- simulate -----------------------------------------------------------------

int simulate_main(const po::variables_map& vm) {
  Registry& registry = Registry::instance();
  const auto config = registry.bind_text(vm["spec"].as<std::string>(), Kind::dataset);
  const auto generator = registry.create<DatasetGenerator>(*config);
  const fs::path dir = vm["out"].as<std::string>();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw DataError(fmt::format("cannot create the folder: {}", ec.message()), dir.string());
  const std::size_t count = generator->count();
  for (std::size_t i = 0; i < count; ++i) {
    const GeneratedData g = generator->generate(i);
    const std::string stem = fmt::format("{:03}", i + 1);
    Eigen::MatrixXd values(g.data.samples(), g.data.inputs() + g.data.outputs());
    values << g.data.u, g.data.y;
    std::vector<std::string> names = g.data.input_names;
    names.insert(names.end(), g.data.output_names.begin(), g.data.output_names.end());
    write_csv(dir / (stem + ".csv"), names, values);
    if (g.truth.size() > 0) {
      std::vector<std::string> truth_names;
      if (g.truth.cols() == 1) truth_names = {"g"};
      else
        for (const auto& in : g.data.input_names) truth_names.push_back("g_" + in);
      write_csv(dir / (stem + ".truth.csv"), truth_names, g.truth);
    }
  }
  write_file_atomically(dir / "spec.txt", config->canonical() + "\n");
  std::cerr << fmt::format("wrote {} record{} to {}\n", count, count == 1 ? "" : "s", dir.string());
  return 0;
}

}  // namespace

Command simulate_command() {
  return {"simulate", "simulate --spec GENERATOR --out DIR",
         "write generated records (DIR/NNN.csv with u,y and DIR/NNN.truth.csv with g)",
         [] {
           po::options_description d("simulate options");
           d.add_options()("spec,s", po::value<std::string>()->required(), "dataset generator, e.g. \"bank(systems=20)\"")(
               "out", po::value<std::string>()->required(), "output folder (created when missing)");
           return d;
         },
         no_positional, simulate_main};
}

}  // namespace bayesid::cli
