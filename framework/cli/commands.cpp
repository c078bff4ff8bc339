#include "commands.hpp"

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <boost/program_options.hpp>
#include <cmath>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>

namespace bayesid::cli {

namespace po = boost::program_options;
namespace fs = std::filesystem;

namespace {

struct Command {
  std::string name;
  std::string usage;
  std::string summary;
  std::function<po::options_description()> options;
  std::function<po::positional_options_description()> positional;
  std::function<int(const po::variables_map&)> action;
};

const std::vector<Command>& commands();

po::variables_map parse(const Command& cmd, const std::vector<std::string>& args) {
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(args).options(cmd.options()).positional(cmd.positional()).run(), vm);
    po::notify(vm);
  } catch (const po::error& e) {
    throw UsageError(fmt::format("{} (see 'bayesid help {}')", e.what(), cmd.name));
  }
  return vm;
}

// --- plugins ------------------------------------------------------------------

nlohmann::json param_json(const ParamSpec& p) {
  nlohmann::json j = {{"name", p.name}, {"type", p.type_name()}, {"doc", p.doc}};
  j["default"] = p.default_text ? nlohmann::json(*p.default_text) : nlohmann::json(nullptr);
  j["range"] = p.range.unbounded() ? nlohmann::json(nullptr) : nlohmann::json(p.range.str());
  j["required"] = p.required();
  if (p.type == Type::enumeration) j["choices"] = p.choices;
  return j;
}

// A kernel's hyperparameters, from an instance with the default configuration.
std::vector<Hyper> kernel_hypers(Registry& registry, const Registry::Entry& e) {
  try {
    auto config = registry.bind_text(e.schema.name, Kind::kernel);
    return registry.create<Kernel>(*config)->hyperparameters();
  } catch (const std::exception&) {
    return {};  // needs parameters to be built: nothing to show without them
  }
}

std::string range_text(double lo, double hi) {
  Range r;
  if (std::isfinite(lo)) r.lo = lo;
  if (std::isfinite(hi)) r.hi = hi;
  r.lo_open = !std::isfinite(lo);
  r.hi_open = !std::isfinite(hi);
  return r.unbounded() ? "(-inf, inf)" : r.str();
}

int plugins_command(const po::variables_map& vm) {
  Registry& registry = Registry::instance();
  std::optional<Kind> kind;
  if (vm.count("kind")) {
    const std::string k = vm["kind"].as<std::string>();
    kind = kind_from_string(k);
    if (!kind) throw UsageError(fmt::format("unknown kind '{}' (kinds: kernel, model, optimizer, sampler, stage, dataset)", k));
  }
  std::vector<const Registry::Entry*> entries = registry.entries(kind);
  if (vm.count("name")) {
    const std::string name = vm["name"].as<std::string>();
    std::vector<const Registry::Entry*> chosen;
    for (const auto* e : entries)
      if (e->schema.name == name) chosen.push_back(e);
    if (chosen.empty()) {
      std::vector<Kind> kinds(std::begin(all_kinds), std::end(all_kinds));
      auto s = registry.suggest(name, kinds);
      throw UsageError(fmt::format("no component named '{}'{}", name,
                                   s.empty() ? "" : fmt::format(" (did you mean '{}'?)", s.front())));
    }
    entries = chosen;
  }
  if (vm.count("json")) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto* e : entries) {
      nlohmann::json j = {{"kind", to_string(e->schema.kind)},
                          {"name", e->schema.name},
                          {"summary", e->schema.summary},
                          {"doc", e->schema.doc},
                          {"file", e->file}};
      j["params"] = nlohmann::json::array();
      for (const auto& p : e->schema.params) j["params"].push_back(param_json(p));
      if (e->schema.open_reals) j["open_reals"] = true;
      if (!e->schema.needs.empty()) j["needs"] = e->schema.needs;
      if (!e->schema.provides.empty()) j["provides"] = e->schema.provides;
      if (e->schema.kind == Kind::kernel) {
        j["hyperparameters"] = nlohmann::json::array();
        for (const auto& h : kernel_hypers(registry, *e))
          j["hyperparameters"].push_back({{"name", h.name},
                                          {"range", range_text(h.lower, h.upper)},
                                          {"initial", h.initial},
                                          {"scale", h.scale},
                                          {"doc", h.doc}});
      }
      out.push_back(std::move(j));
    }
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  std::optional<Kind> last;
  for (const auto* e : entries) {
    const Schema& s = e->schema;
    if (!last || *last != s.kind) {
      std::cout << (last ? "\n" : "") << fmt::format("== {}s ==\n", to_string(s.kind));
      last = s.kind;
    }
    std::cout << fmt::format("\n{} — {}\n", s.name, s.summary);
    std::cout << fmt::format("  from {}\n", fs::path(e->file).filename().string());
    if (vm.count("name") && !s.doc.empty()) std::cout << "  " << s.doc << "\n";
    if (s.params.empty()) std::cout << "  (no parameters)\n";
    for (const auto& p : s.params) {
      std::string extra;
      if (p.default_text) extra += fmt::format("  default {}", *p.default_text);
      else if (p.required()) extra += "  required";
      else extra += "  optional";
      if (!p.range.unbounded()) extra += fmt::format("  range {}", p.range.str());
      std::cout << fmt::format("  {:<10} {:<16}{}\n  {:<10} {}\n", p.name, p.type_name(), extra, "", p.doc);
    }
    if (s.open_reals) std::cout << "  (also takes named reals, e.g. hyperparameter values)\n";
    if (!s.needs.empty()) {
      std::string needs;
      for (const auto& n : s.needs) needs += (needs.empty() ? "" : ", ") + n;
      std::cout << "  needs before it: " << needs << "\n";
    }
    if (s.kind == Kind::kernel) {
      for (const auto& h : kernel_hypers(registry, *e))
        std::cout << fmt::format("  hyperparameter {:<8} {:<12} initial {}  {}\n", h.name, range_text(h.lower, h.upper),
                                 h.initial, h.doc);
    }
  }
  if (entries.empty()) std::cout << "no components registered\n";
  return 0;
}

// --- explain ------------------------------------------------------------------

int explain_command(const po::variables_map& vm) {
  const auto pipeline = Pipeline::build(vm["spec"].as<std::string>(), Registry::instance());
  std::cout << pipeline.explain();
  return 0;
}

// --- fit ----------------------------------------------------------------------

Eigen::MatrixXd read_truth(const std::string& file) {
  const Table t = read_table(file);
  if (!t.had_header) throw DataError("the truth file needs a header line (a column 'g')", file);
  // One column per input: 'g' for a single input, or every column in order.
  if (t.names.size() == 1 || std::find(t.names.begin(), t.names.end(), "g") == t.names.end()) return t.values;
  return t.values.col(t.column("g"));
}

std::string milliseconds(const nlohmann::json& timing, const char* key) {
  return timing.contains(key) ? fmt::format("{} {:.2f} ms", key, 1e3 * timing[key].get<double>()) : std::string();
}

// A few human lines per output channel: what was fitted and how well.
std::string channel_summary(const nlohmann::json& r) {
  std::string out;
  if (r.contains("hyperparameters")) {
    std::string h;
    for (const auto& [k, v] : r["hyperparameters"].items()) h += fmt::format("{}{} = {:.4g}", h.empty() ? "" : ", ", k, v.get<double>());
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
  std::string out = fmt::format("{}\n  data             {} ({} samples)\n", result["spec"].get<std::string>(),
                                result["data"]["source"].get<std::string>(), result["data"]["samples"].get<long>());
  if (result.contains("outputs"))
    for (const auto& channel : result["outputs"])
      out += fmt::format("  output {}:\n", channel["output"].get<std::string>()) + channel_summary(channel);
  else
    out += channel_summary(result);
  return out;
}

int fit_command(const po::variables_map& vm) {
  const std::string format = vm["format"].as<std::string>();
  if (format != "json" && format != "summary")
    throw UsageError(fmt::format("--format must be json or summary, got '{}'", format));
  // Check the spec before reading any data: a bad spec is the cheaper error.
  Registry& registry = Registry::instance();
  const auto pipeline = Pipeline::build(vm["spec"].as<std::string>(), registry);
  ReadOptions read;
  if (vm.count("columns")) read.columns = split_names(vm["columns"].as<std::string>());
  const std::string file = vm["data"].as<std::string>();
  const Table table = read_table(file, read);
  const Dataset data = select(table, split_names(vm["input"].as<std::string>()),
                              split_names(vm["output"].as<std::string>()));
  RunOptions options;
  options.seed = vm["seed"].as<std::uint64_t>();
  options.detrend = vm.count("detrend") > 0;
  if (vm.count("split") && vm.count("validate"))
    throw UsageError("--split and --validate both choose validation data; give one of them");
  if (vm.count("split")) {
    const double f = vm["split"].as<double>();
    if (!(f > 0 && f < 1)) throw UsageError(fmt::format("--split must be a fraction in (0, 1), got {}", f));
    options.validate_from = static_cast<Eigen::Index>(std::floor(f * static_cast<double>(data.samples())));
    if (options.validate_from < 1 || options.validate_from >= data.samples())
      throw DataError(fmt::format("--split {} leaves no rows on one side of a {}-row record", f, data.samples()),
                      data.source);
  }
  if (vm.count("validate"))
    options.validation = select(read_table(vm["validate"].as<std::string>(), read),
                                split_names(vm["input"].as<std::string>()), split_names(vm["output"].as<std::string>()));
  if (vm.count("truth")) {
    // Check the truth against the data before the run, naming the truth file.
    const std::string truth_file = vm["truth"].as<std::string>();
    options.truth = read_truth(truth_file);
    if (options.truth.cols() != data.inputs())
      throw DataError(fmt::format("the true impulse response has {} column{} but the data have {} input{}",
                                  options.truth.cols(), options.truth.cols() == 1 ? "" : "s", data.inputs(),
                                  data.inputs() == 1 ? "" : "s"),
                      truth_file);
    for (Eigen::Index i = 0; i < options.truth.cols(); ++i)
      if (!(options.truth.col(i).norm() > 0))
        throw DataError("the true impulse response is identically zero: its fit is undefined", truth_file);
  }
  const nlohmann::json result = pipeline.run(data, options);
  if (vm.count("out")) {
    write_json_atomically(vm["out"].as<std::string>(), result);
    std::cerr << fmt::format("wrote {}\n", vm["out"].as<std::string>());
  }
  if (format == "summary") std::cout << summary(result);
  else if (!vm.count("out")) std::cout << result.dump(2) << "\n";
  return 0;
}

// --- simulate -----------------------------------------------------------------

int simulate_command(const po::variables_map& vm) {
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

// --- help ---------------------------------------------------------------------

void print_overview() {
  std::cout << fmt::format(
      "bayesid {} — Bayesian (kernel-based) system identification\n\n"
      "usage: bayesid COMMAND [OPTIONS]\n\ncommands:\n",
      version());
  for (const auto& c : commands()) std::cout << fmt::format("  {:<10} {}\n", c.name, c.summary);
  std::cout << "\n'bayesid help COMMAND' describes a command; 'bayesid plugins' lists the components a spec can use.\n"
               "exit codes: 0 ok, 2 usage or spec error, 3 data error, 4 plugin error, 5 numerical error.\n";
}

int help_command(const po::variables_map& vm) {
  if (!vm.count("command")) {
    print_overview();
    return 0;
  }
  const std::string name = vm["command"].as<std::string>();
  for (const auto& c : commands()) {
    if (c.name != name) continue;
    std::cout << fmt::format("usage: bayesid {}\n\n{}\n\n", c.usage, c.summary) << c.options();
    return 0;
  }
  throw UsageError(fmt::format("unknown command '{}' (see 'bayesid help')", name));
}

po::positional_options_description no_positional() { return {}; }

const std::vector<Command>& commands() {
  static const std::vector<Command> list = {
      {"fit",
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
             "seed", po::value<std::uint64_t>()->default_value(0), "seed of every random draw of the run")(
             "split", po::value<double>(),
             "estimate on the first fraction of the rows (0 < F < 1) and validate on the rest: adds 'validation'")(
             "validate", po::value<std::string>(), "score the estimate on this record (same columns): adds 'validation'")(
             "detrend", "subtract the means of the estimation rows from every input and output first")(
             "format", po::value<std::string>()->default_value("json"),
             "json (the result, on stdout unless --out) or summary (a few human lines)")(
             "out", po::value<std::string>(), "write the result JSON to this file (atomically) instead of stdout");
         return d;
       },
       no_positional, fit_command},
      {"explain", "explain SPEC", "print the canonical spec and each stage with its resolved parameters",
       [] {
         po::options_description d("explain options");
         d.add_options()("spec", po::value<std::string>()->required(), "pipeline spec");
         return d;
       },
       [] {
         po::positional_options_description p;
         p.add("spec", 1);
         return p;
       },
       explain_command},
      {"plugins", "plugins [NAME] [--kind K] [--json]", "list every registered component with its parameters",
       [] {
         po::options_description d("plugins options");
         d.add_options()("kind,k", po::value<std::string>(), "only this kind (kernel, model, optimizer, sampler, stage, dataset)")(
             "json", "print a JSON array of {kind, name, summary, params: [{name, type, default, range, doc}]}")(
             "name", po::value<std::string>(), "only this component (also shows its long description)");
         return d;
       },
       [] {
         po::positional_options_description p;
         p.add("name", 1);
         return p;
       },
       plugins_command},
      {"simulate", "simulate --spec GENERATOR --out DIR",
       "write generated records (DIR/NNN.csv with u,y and DIR/NNN.truth.csv with g)",
       [] {
         po::options_description d("simulate options");
         d.add_options()("spec,s", po::value<std::string>()->required(), "dataset generator, e.g. \"bank(systems=20)\"")(
             "out", po::value<std::string>()->required(), "output folder (created when missing)");
         return d;
       },
       no_positional, simulate_command},
      {"help", "help [COMMAND]", "describe the commands, or one of them",
       [] {
         po::options_description d("help options");
         d.add_options()("command", po::value<std::string>(), "a command");
         return d;
       },
       [] {
         po::positional_options_description p;
         p.add("command", 1);
         return p;
       },
       help_command},
  };
  return list;
}

int dispatch(const std::vector<std::string>& args) {
  if (args.empty()) {
    print_overview();
    return static_cast<int>(ExitCode::usage);
  }
  const std::string& first = args.front();
  if (first == "--version" || first == "-V" || first == "version") {
    std::cout << fmt::format("bayesid {} (plugin API {})\n", version(), plugin_api_version);
    return 0;
  }
  if (first == "--help" || first == "-h") {
    print_overview();
    return 0;
  }
  for (const auto& c : commands()) {
    if (c.name != first) continue;
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    for (const auto& a : rest)
      if (a == "--help" || a == "-h") {
        std::cout << fmt::format("usage: bayesid {}\n\n{}\n\n", c.usage, c.summary) << c.options();
        return 0;
      }
    return c.action(parse(c, rest));
  }
  throw UsageError(fmt::format("unknown command '{}' (commands: fit, explain, plugins, simulate, help)", first));
}

}  // namespace

int run(const std::vector<std::string>& args) {
  try {
    return dispatch(args);
  } catch (const Error& e) {
    std::cout.flush();
    std::cerr << e.report() << "\n";
    return static_cast<int>(e.exit_code());
  } catch (const std::bad_alloc&) {
    std::cerr << "error: out of memory\n";
    return static_cast<int>(ExitCode::numerical);
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << " (please report it)\n";
    return static_cast<int>(ExitCode::internal);
  }
}

}  // namespace bayesid::cli
