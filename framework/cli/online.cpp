// bayesid online: a streaming pipeline (`MODEL | online(...)`, `MODEL | ml(samples=K) |
// rls`) over a file or standard input, one JSON line per update, flushed as it is made
// (docs/architecture.md, "Streaming"). `--data -` reads CSV rows from standard input as
// they arrive, so `tail -f plant.csv | bayesid online ...` estimates while the plant runs.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <sstream>
#include <iostream>
#include <string>

#include "cli.hpp"

namespace bayesid::cli {

namespace {

void print_line(const nlohmann::json& j) {
  std::cout << j.dump() << '\n';
  std::cout.flush();
  if (!std::cout) throw OutputError("standard output failed while streaming updates", "<stdout>");
}

int online_main(const po::variables_map& vm) {
  RunOptions options;
  options.seed = parse_seed(vm["seed"].as<std::string>());
  const auto inputs = split_names(vm["input"].as<std::string>());
  const auto outputs = split_names(vm["output"].as<std::string>());
  check_columns(inputs, outputs);
  ReadOptions read;
  if (vm.count("columns")) read.columns = split_names(vm["columns"].as<std::string>());
  Registry& registry = Registry::instance();
  const Dataset shape = Pipeline::shape(inputs, outputs);
  const auto pipeline = Pipeline::build(vm["spec"].as<std::string>(), registry, shape);
  if (vm.count("truth")) {
    const std::string truth_file = vm["truth"].as<std::string>();
    options.truths = read_timed_truth(truth_file);
    for (const auto& t : options.truths) {
      if (t.g.cols() != static_cast<Eigen::Index>(inputs.size()))
        throw DataError(fmt::format("the true impulse response has {} column(s) but the stream has {} input(s)",
                                    t.g.cols(), inputs.size()),
                        truth_file);
      if (!(t.g.norm() > 0)) throw DataError("a true impulse response is identically zero: its fit is undefined", truth_file);
    }
  }
  const std::string file = vm["data"].as<std::string>();
  const std::string source = file == "-" ? std::string("<stdin>") : file;
  std::istringstream in_file;
  std::istream* in = &std::cin;
  if (file != "-") {
    // The checks of every reader (a regular file, its size), and recorded as an input.
    in_file.str(read_input_file(file, read.max_bytes));
    in = &in_file;
  }
  Dataset named = shape;
  named.source = source;
  PipelineStream stream(pipeline, named, options);

  // The header (or --columns), then one row per line; each row is parsed by the library's
  // table parser (the same rules as every reader), with its line number in messages.
  std::string header;
  std::string line;
  std::size_t line_no = 0, header_no = 0;
  std::vector<std::string> names;
  std::vector<Eigen::Index> u_col, y_col;
  const auto resolve = [&](const Table& t) {
    for (const auto& n : inputs) u_col.push_back(t.column(n));
    for (const auto& n : outputs) y_col.push_back(t.column(n));
  };
  while (std::getline(*in, line)) {
    ++line_no;
    if (line.size() > read.max_line_bytes)
      throw DataError(fmt::format("line longer than {} bytes", read.max_line_bytes), source, line_no);
    std::string_view trimmed = line;
    while (!trimmed.empty() && (trimmed.back() == '\r' || trimmed.back() == ' ' || trimmed.back() == '\t'))
      trimmed.remove_suffix(1);
    std::size_t lead = 0;
    while (lead < trimmed.size() && (trimmed[lead] == ' ' || trimmed[lead] == '\t')) ++lead;
    if (lead == trimmed.size() || trimmed[lead] == '#') continue;
    if (header.empty() && read.columns.empty()) {
      header = std::string(trimmed);
      header_no = line_no;
      continue;
    }
    Table t;
    try {
      ReadOptions one = read;
      t = header.empty() ? parse_table(std::string(trimmed) + "\n", source, one)
                         : parse_table(header + "\n" + std::string(trimmed) + "\n", source, one);
    } catch (const DataError& e) {
      // Line 1 of the parsed text is the header's line when there is one (a duplicate name, a
      // header of numbers), else this row's.
      throw DataError(e.message(), source, !header.empty() && e.row() == 1 ? header_no : line_no, e.column());
    }
    if (u_col.empty()) resolve(t);
    Dataset rows;
    rows.source = source;
    rows.input_names = inputs;
    rows.output_names = outputs;
    rows.u.resize(1, static_cast<Eigen::Index>(inputs.size()));
    rows.y.resize(1, static_cast<Eigen::Index>(outputs.size()));
    for (std::size_t i = 0; i < u_col.size(); ++i) rows.u(0, static_cast<Eigen::Index>(i)) = t.values(0, u_col[i]);
    for (std::size_t k = 0; k < y_col.size(); ++k) rows.y(0, static_cast<Eigen::Index>(k)) = t.values(0, y_col[k]);
    try {
      for (const auto& u : stream.push(rows)) print_line(u);
    } catch (const DataError& e) {
      throw DataError(e.message(), source, line_no);
    }
  }
  if (in->bad()) throw DataError("reading the data failed", source);
  if (stream.samples() == 0) throw DataError("the stream ended before its first row", source);
  nlohmann::json result = stream.finish().to_json();
  if (result.contains("final_updates"))
    for (const auto& u : result["final_updates"]) print_line(u);
  result.erase("final_updates");
  print_line(result);
  return 0;
}

}  // namespace

Command online_command() {
  return {"online",
          "online --spec SPEC --data FILE|- [--truth T] [--input u] [--output y[,y2...]] [--columns t,u,y] [--seed N]",
          "estimate over a stream: one JSON line per update, then the whole result (tail -f plant.csv | bayesid online ...)",
          [] {
            po::options_description d("online options");
            d.add_options()("spec,s", po::value<std::string>()->required(),
                            "pipeline spec: a model, batch stages that run once on the first samples (ml(samples=K)), and a streaming "
                            "stage, e.g. \"fir(n=80) | online(every=10)\" or \"rff(d=200) | ml(samples=1000) | rls(horizon=25)\"")(
                "data,d", po::value<std::string>()->required(),
                "data file, or - for CSV rows from standard input as they arrive")(
                "input,i", po::value<std::string>()->default_value("u"), "input column(s), comma-separated")(
                "output,o", po::value<std::string>()->default_value("y"),
                "output column(s), comma-separated: several are one stream of a model that shares its regressors "
                "(rff: one factor for all), else one stream per output")(
                "columns,c", po::value<std::string>(), "names of the columns when the data have no header, e.g. t,u,y")(
                "truth,t", po::value<std::string>(),
                "true impulse response: column g, or columns g@K valid from sample K (time-varying): adds 'fit'")(
                "seed", po::value<std::string>()->default_value("0"), "random seed");
            return d;
          },
          no_positional, online_main};
}

}  // namespace bayesid::cli
