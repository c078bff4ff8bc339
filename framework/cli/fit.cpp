// bayesid fit and bayesid explain: build a pipeline from a spec, run it over a data file.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/host.hpp>  // split_rows
#include <bayesid/io.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/study.hpp>  // read_truth: the truth-file format, one home
#include <cmath>
#include <filesystem>
#include <iostream>
#include <set>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;

namespace {

// --- explain ------------------------------------------------------------------

int explain_main(const po::variables_map& vm) {
  // The same build as fit's (the same checks, against the same input and output names).
  const auto pipeline = Pipeline::build(vm["spec"].as<std::string>(), Registry::instance(),
                                        Pipeline::shape(split_names(vm["input"].as<std::string>()),
                                                        split_names(vm["output"].as<std::string>())));
  std::cout << pipeline.explain();
  return 0;
}

// --- fit ----------------------------------------------------------------------

std::string milliseconds(const nlohmann::json& timing, const char* key) {
  return timing.contains(key) ? fmt::format("{} {:.2f} ms", key, 1e3 * timing[key].get<double>()) : std::string();
}

// A few human lines per output channel: what was fitted and how well.
std::string channel_summary(const nlohmann::json& r) {
  std::string out;
  if (r.contains("hyperparameters")) {
    std::string h;
    for (const auto& k : r.value("hyperparameter_order", nlohmann::json::array()))  // η order
      h += fmt::format("{}{} = {:.4g}", h.empty() ? "" : ", ", k.get<std::string>(), r["hyperparameters"][k.get<std::string>()].get<double>());
    out += fmt::format("  hyperparameters  {}\n", h);
  }
  if (r.contains("sigma2")) out += fmt::format("  noise variance   {:.4g}\n", r["sigma2"].get<double>());
  if (r.contains("evidence")) out += fmt::format("  -2 log p(Y)      {:.6g}\n", r["evidence"].get<double>());
  if (r.contains("fit")) {
    if (r["fit"].is_number()) out += fmt::format("  impulse fit      {:.1f} %  (eq. 3.27, against the true g)\n", r["fit"].get<double>());
    else out += fmt::format("  impulse fit      {}  (eq. 3.27, per input)\n", r["fit"].dump());
  }
  if (r.contains("validation")) {
    const auto& v = r["validation"];
    out += fmt::format("  validation       {} rows: simulation fit {:.1f} %, prediction fit {:.1f} %, COD {:.1f} %\n",
                       v["rows"].get<long>(), v["simulation_fit"].get<double>(), v["prediction_fit"].get<double>(),
                       v["cod"].get<double>());
  }
  if (r.contains("forward_stable"))
    out += fmt::format("  forward model    {} (largest pole modulus {:.4f})\n",
                       r["forward_stable"].get<bool>() ? "stable" : "UNSTABLE", r["forward_pole_radius"].get<double>());
  if (r.contains("stabilize")) {
    const auto& st = r["stabilize"];
    const std::string method = st.value("method", "");
    if (st.value("changed", false))
      out += fmt::format("  stabilized       {}largest pole modulus {:.6f}, {}\n", method.empty() ? "" : "by " + method + ": ",
                         st["dominant_pole"].get<double>(), st.value("stable", false) ? "stable" : "UNSTABLE");
    else
      out += fmt::format("  stabilized       unchanged (already stable, largest pole modulus {:.6f})\n",
                         st["dominant_pole"].get<double>());
  }
  if (r.contains("timing")) {
    std::string t;
    for (const char* k : {"statistics", "tuning", "posterior", "total"}) {
      const std::string part = milliseconds(r["timing"], k);
      if (!part.empty()) t += (t.empty() ? "" : ", ") + part;
    }
    out += fmt::format("  timing           {}\n", t);
  }
  if (r.contains("diagnostics") && r["diagnostics"].contains("evaluations"))
    out += fmt::format("  optimizer        {} evaluations, {} iterations, {}\n", r["diagnostics"]["evaluations"].get<long>(),
                       r["diagnostics"]["iterations"].get<long>(),
                       r["diagnostics"]["converged"].get<bool>() ? "converged" : "NOT converged");
  if (r.contains("diagnostics") && r["diagnostics"].contains("warnings"))
    for (const auto& w : r["diagnostics"]["warnings"]) out += fmt::format("  warning          {}\n", w.get<std::string>());
  return out;
}

std::string summary(const nlohmann::json& result) {
  const auto& data = result["data"];
  const std::string rows =
      data.contains("estimation_rows")
          ? fmt::format("{} samples, the first {} for estimation", data["samples"].get<long>(),
                        data["estimation_rows"].get<long>())
          : fmt::format("{} samples", data["samples"].get<long>());
  std::string out = fmt::format("{}\n  data             {} ({})\n", result["spec"].get<std::string>(),
                                escape_control(data["source"].get<std::string>()), rows);
  if (result.value("shared_outputs", false)) {
    // One workspace for every output (Model::shares_outputs): the joint figures first.
    out += fmt::format("  {}  {} outputs, {}{}\n", result.value("stacked_outputs", false) ? "stacked outputs" : "shared outputs ",
                       result["outputs"].size(),
                       result.value("stacked_outputs", false) ? "one θ and one σ² for all" : "one factorisation",
                       result.contains("evidence")
                           ? fmt::format("; joint -2 log p(Y) {:.6g}", result["evidence"].get<double>())
                           : std::string());
    nlohmann::json joint = {{"timing", result["timing"]}, {"diagnostics", result["diagnostics"]}};
    out += channel_summary(joint);
    for (const auto& channel : result["outputs"])
      out += fmt::format("  output {}:\n", channel["output"].get<std::string>()) + channel_summary(channel);
  } else if (result.contains("outputs"))
    for (const auto& channel : result["outputs"])
      out += fmt::format("  output {}:\n", channel["output"].get<std::string>()) + channel_summary(channel);
  else
    out += channel_summary(result);
  return out;
}

int fit_main(const po::variables_map& vm) {
  // Every check that needs no data comes first: options, the spec, the output file.
  const std::string format = vm["format"].as<std::string>();
  if (format != "json" && format != "summary")
    throw UsageError(fmt::format("--format must be json or summary, got '{}'", escape_control(format)));
  RunOptions options;
  options.seed = parse_seed(vm["seed"].as<std::string>());
  options.detrend = vm.count("detrend") > 0;
  if (vm.count("split") && vm.count("validate"))
    throw UsageError("--split and --validate both choose validation data; give one of them");
  if (vm.count("split")) {
    const double f = vm["split"].as<double>();
    if (!(f > 0 && f < 1)) throw UsageError(fmt::format("--split must be a fraction in (0, 1), got {}", f));
  }
  const auto inputs = split_names(vm["input"].as<std::string>());
  const auto outputs = split_names(vm["output"].as<std::string>());
  check_columns(inputs, outputs);
  ReadOptions read;
  if (vm.count("columns")) read.columns = split_names(vm["columns"].as<std::string>());
  Registry& registry = Registry::instance();
  const auto pipeline = Pipeline::build(vm["spec"].as<std::string>(), registry, Pipeline::shape(inputs, outputs));
  const bool to_file = vm.count("out") > 0;
  if (to_file) check_output_file(vm["out"].as<std::string>());

  const std::string file = vm["data"].as<std::string>();
  const Table table = read_table(file, read);
  const Dataset data = select(table, inputs, outputs);
  if (vm.count("split")) {
    options.validate_from = split_rows(vm["split"].as<double>(), data.samples(), data.source);
  }
  if (vm.count("validate")) options.validation = select(read_table(vm["validate"].as<std::string>(), read), inputs, outputs);
  if (vm.count("truth")) {
    // Check the truth against the data before the run, naming the truth file.
    const std::string truth_file = vm["truth"].as<std::string>();
    // An ordinary truth, or a time-varying one (columns g@K): a streaming stage's updates
    // are scored against the regime in force at each k, the final estimate against the
    // one in force at the last sample.
    RecordTruth truth = read_record_truth(truth_file, data.samples());
    const Eigen::Index nu = data.inputs(), ny = data.outputs();
    if (!truth.truths.empty()) {
      for (const TimedTruth& t : truth.truths) {
        if (t.g.cols() != nu)
          throw DataError(fmt::format("a time-varying truth is of one input, the data have {} inputs", nu), truth_file);
        if (!(t.g.norm() > 0))
          throw DataError(fmt::format("the true impulse response from sample {} is identically zero: its fit is "
                                      "undefined",
                                      t.from),
                          truth_file);
      }
      options.truths = std::move(truth.truths);
    }
    options.truth = std::move(truth.truth);
    // One column per input (the first output's truth), or one block of them per output.
    if (options.truth.size() > 0 && options.truth.cols() != nu && options.truth.cols() != nu * ny)
      throw DataError(fmt::format("the true impulse response has {} column{} but the data have {} input{}{}",
                                  options.truth.cols(), options.truth.cols() == 1 ? "" : "s", nu, nu == 1 ? "" : "s",
                                  ny > 1 ? fmt::format(" (or give {} columns: {} per output, output by output)",
                                                       nu * ny, nu)
                                         : ""),
                      truth_file);
    for (Eigen::Index i = 0; i < options.truth.cols(); ++i)
      if (!(options.truth.col(i).norm() > 0))
        throw DataError("the true impulse response is identically zero: its fit is undefined", truth_file);
  }
  // Now that the inputs are known: the result must not replace any of them.
  if (to_file) check_output_file(vm["out"].as<std::string>());
  const Result run = pipeline.run(data, options);
  const nlohmann::json& result = run.to_json();
  if (to_file) {
    write_json_atomically(vm["out"].as<std::string>(), result);
    std::cerr << fmt::format("wrote {}\n", escape_control(vm["out"].as<std::string>()));
  }
  if (format == "summary") std::cout << summary(result);
  else if (!to_file) std::cout << result.dump(2) << "\n";
  return 0;
}

}  // namespace

void check_columns(const std::vector<std::string>& inputs, const std::vector<std::string>& outputs) {
  std::set<std::string> used;
  for (const auto& n : inputs)
    if (!used.insert(n).second) throw UsageError(fmt::format("--input names column '{}' twice", escape_control(n)));
  for (const auto& n : outputs)
    if (!used.insert(n).second)
      throw UsageError(fmt::format("column '{}' is chosen twice (as input and output, or twice in --output)",
                                   escape_control(n)));
}

Command explain_command() {
  return {"explain", "explain SPEC [--input u] [--output y]", "print the canonical spec and each stage with its resolved parameters",
         [] {
           po::options_description d("explain options");
           d.add_options()("spec", po::value<std::string>()->required(), "pipeline spec")(
               "input,i", po::value<std::string>()->default_value("u"),
               "input column(s) the spec will see (hyperparameter names depend on their number)")(
               "output,o", po::value<std::string>()->default_value("y"), "output column(s)");
           return d;
         },
         [] { return one_positional("spec"); },
         explain_main};
}

Command fit_command() {
  return {"fit",
         "fit --spec SPEC --data FILE [--input u] [--output y] [--columns t,u,y] [--truth T] [--split F | --validate FILE] "
         "[--detrend] [--out RESULT.json]",
         "run a pipeline over a data file and print (or write) the result JSON",
         [] {
           po::options_description d("fit options");
           d.add_options()("spec,s", po::value<std::string>()->required(), "pipeline spec, e.g. \"fir(n=50) | ls\"")(
               "data,d", po::value<std::string>()->required(), "data file (CSV with a header, or columns without one)")(
               "input,i", po::value<std::string>()->default_value("u"), "input column(s), comma-separated")(
               "output,o", po::value<std::string>()->default_value("y"), "output column(s), comma-separated")(
               "columns,c", po::value<std::string>(), "names of the columns of a file without a header, e.g. t,u,y")(
               "truth,t", po::value<std::string>(), "CSV with the true impulse response (column g): adds 'fit'")(
               "seed", po::value<std::string>()->default_value("0"), "seed of every random draw of the run (0 to 2^64 - 1)")(
               "split", po::value<double>(),
               "estimate on the first fraction of the rows (0 < F < 1) and validate on the rest: adds 'validation'")(
               "validate", po::value<std::string>(), "score the estimate on this record (same columns): adds 'validation'")(
               "detrend", "subtract the means of the estimation rows from every input and output first")(
               "format", po::value<std::string>()->default_value("json"),
               "json (the result, on stdout unless --out) or summary (a few human lines)")(
               "out", po::value<std::string>(), "write the result JSON to this file (atomically) instead of stdout");
           return d;
         },
         no_positional, fit_main};
}

}  // namespace bayesid::cli
