// bayesid plot: the impulse-response estimate of a result, its ±2σ band (when the
// result has θ's standard deviations and θ is the impulse response, as for FIR models
// with `eb`) and the truth, drawn with gnuplot (bayesid::run_gnuplot).
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/study.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<double> numbers(const json& j, const std::string& what, const std::string& file) {
  if (!j.is_array()) throw DataError(fmt::format("'{}' is not a list of numbers", what), file);
  std::vector<double> v;
  for (const auto& x : j) {
    if (!x.is_number()) throw DataError(fmt::format("'{}' holds a non-number", what), file);
    v.push_back(x.get<double>());
  }
  return v;
}

int plot_main(const po::variables_map& vm) {
  const std::string file = vm["result"].as<std::string>();
  const fs::path out = vm["out"].as<std::string>();
  const std::string ext = out.extension().string();
  if (ext != ".png" && ext != ".svg") throw UsageError(fmt::format("--out must end in .png or .svg, got '{}'", out.string()));
  std::ifstream in(file);
  if (!in) throw DataError("cannot read the result file", file);
  json result;
  try {
    result = json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(fmt::format("not JSON: {}", e.what()), file);
  }
  // The channel: the result itself, or one of its outputs.
  const json* channel = &result;
  if (result.contains("outputs")) {
    const std::string want = vm.count("output") ? vm["output"].as<std::string>() : std::string();
    channel = nullptr;
    for (const auto& c : result["outputs"])
      if (want.empty() || c.value("output", "") == want) {
        channel = &c;
        break;
      }
    if (!channel) throw UsageError(fmt::format("the result has no output '{}'", want));
  } else if (vm.count("output")) {
    // One channel: --output must name the record's output (data.outputs of the result).
    const std::string want = vm["output"].as<std::string>();
    std::string have;
    if (result.contains("data") && result["data"].is_object() && result["data"].contains("outputs") &&
        result["data"]["outputs"].is_array() && result["data"]["outputs"].size() == 1 &&
        result["data"]["outputs"][0].is_string())
      have = result["data"]["outputs"][0].get<std::string>();
    if (want != have)
      throw UsageError(have.empty() ? fmt::format("the result has one output channel and names none: leave out --output '{}'",
                                                  escape_control(want))
                                    : fmt::format("the result has one output, '{}', not '{}'", escape_control(have),
                                                  escape_control(want)));
  }
  if (!channel->contains("g")) throw DataError("the result has no impulse response 'g' (a pipeline without an estimate?)", file);
  const json& gj = (*channel)["g"];
  std::size_t input_index = 0, inputs = 1;
  std::string input_name;
  std::vector<double> g;
  if (gj.is_object()) {
    inputs = gj.size();
    input_name = vm.count("input") ? vm["input"].as<std::string>() : gj.begin().key();
    if (!gj.contains(input_name)) throw UsageError(fmt::format("the result has no input '{}'", input_name));
    // The position of the input in the data's input list (θ is stacked in that order).
    if (result.contains("data") && result["data"].contains("inputs"))
      for (std::size_t i = 0; i < result["data"]["inputs"].size(); ++i)
        if (result["data"]["inputs"][i] == input_name) input_index = i;
    g = numbers(gj[input_name], "g." + input_name, file);
  } else {
    g = numbers(gj, "g", file);
  }
  const std::size_t n = g.size();
  // ±2σ: θ's standard deviations, when θ is the stacked impulse response (FIR).
  std::vector<double> sd;
  std::string note;
  if (channel->contains("theta") && channel->contains("theta_std")) {
    const auto theta = numbers((*channel)["theta"], "theta", file);
    const auto theta_std = numbers((*channel)["theta_std"], "theta_std", file);
    bool is_g = theta.size() == n * inputs && theta_std.size() == theta.size();
    for (std::size_t k = 0; is_g && k < n; ++k)
      is_g = std::abs(theta[input_index * n + k] - g[k]) <= 1e-12 * (1.0 + std::abs(g[k]));
    if (is_g) sd.assign(theta_std.begin() + static_cast<std::ptrdiff_t>(input_index * n),
                        theta_std.begin() + static_cast<std::ptrdiff_t>((input_index + 1) * n));
    else note = "no ±2σ band: θ is not the impulse response for this model";
  } else {
    note = "no ±2σ band: the result has no covariance (end the pipeline with eb)";
  }
  std::vector<double> truth;
  if (vm.count("truth")) {
    const Eigen::MatrixXd t = read_truth(vm["truth"].as<std::string>());
    const auto col = static_cast<Eigen::Index>(std::min<std::size_t>(input_index, static_cast<std::size_t>(t.cols() - 1)));
    truth.assign(t.col(col).data(), t.col(col).data() + t.rows());
  }
  std::string s = ext == ".svg" ? "set terminal svg size 900,500 noenhanced font 'sans,11' background rgb 'white'\n"
                                : "set terminal pngcairo size 900,500 noenhanced font 'sans,10'\n";
  // Title: the pipeline's element names (the canonical spec is too long for a line),
  // and the impulse-response fit when the result has one.
  std::string title;
  int depth = 0;
  for (char ch : result.value("spec", std::string("estimate"))) {
    if (ch == '(') ++depth;
    else if (ch == ')') --depth;
    else if (depth == 0) title += ch;
  }
  if (channel->contains("fit") && (*channel)["fit"].is_number())
    title += fmt::format("  —  fit {:.1f} % (eq. 3.27)", (*channel)["fit"].get<double>());
  std::string quoted = "'";
  for (char c : title) quoted += c == '\'' ? std::string("''") : std::string(1, c);
  s += fmt::format("set title {}'\nset xlabel 'lag k'\nset ylabel 'g(k)'\nset grid\nset key top right\n", quoted);
  if (!note.empty()) s += fmt::format("set label 1 '{}' at graph 0.01, graph 0.03 left front\n", note);
  s += "$est << EOD\n";
  for (std::size_t k = 0; k < n; ++k)
    s += fmt::format("{} {:.17g} {:.17g} {:.17g}\n", k + 1, g[k], sd.empty() ? g[k] : g[k] - 2 * sd[k],
                     sd.empty() ? g[k] : g[k] + 2 * sd[k]);
  s += "EOD\n";
  std::vector<std::string> plots;
  if (!sd.empty()) plots.emplace_back("$est using 1:3:4 with filledcurves fc rgb '#9ecae1' fs transparent solid 0.5 noborder title '±2σ'");
  plots.emplace_back("$est using 1:2 with lines lw 2 lc rgb '#08519c' title 'estimate'");
  if (!truth.empty()) {
    s += "$truth << EOD\n";
    for (std::size_t k = 0; k < truth.size(); ++k) s += fmt::format("{} {:.17g}\n", k + 1, truth[k]);
    s += "EOD\n";
    plots.emplace_back("$truth using 1:2 with lines lw 1.5 dt 2 lc rgb '#cb181d' title 'truth'");
  }
  s += "plot ";
  for (std::size_t i = 0; i < plots.size(); ++i) s += (i ? ", " : "") + plots[i];
  s += "\n";
  write_file_atomically(out, run_gnuplot(s));
  std::cerr << fmt::format("wrote {}\n", out.string());
  return 0;
}

}  // namespace

Command plot_command() {
  return {"plot", "plot --result RESULT.json [--truth T.csv] [--input NAME] [--output NAME] --out FILE.png|svg",
          "draw a result's impulse-response estimate with its ±2σ band and the truth (gnuplot)",
          [] {
            po::options_description d("plot options");
            d.add_options()("result,r", po::value<std::string>()->required(), "a result of 'bayesid fit --out'")(
                "truth,t", po::value<std::string>(), "the true impulse response (CSV, column g)")(
                "input", po::value<std::string>(), "which input, for several")(
                "output", po::value<std::string>(), "which output, for several")(
                "out", po::value<std::string>()->required(), "the image: .png or .svg");
            return d;
          },
          no_positional, plot_main};
}

}  // namespace bayesid::cli
