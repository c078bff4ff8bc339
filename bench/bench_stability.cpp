// Stabilisation cost per unstable model (issue 9, thesis §5.6): the first `cases` armax
// records (seed 1) whose arx(na=30, nb=30, kernel=ss) | ml | eb forward model is unstable,
// then stabilize(method=…) on each, timed by the stage itself (result.stabilize.seconds:
// the stage alone, not the fit before it). Prints JSON with the median, min and max per
// method, the median fit of the stabilised g against the record's truth (next to the
// unstable EB model's), and the targets of the issue (LMI ≤ 50 ms, penalty ≤ 100 ms, MCMC ≤ 2 s).
//   bench_stability [--cases K] [--method STAGE]...
//   (default 5 cases; about 1 in 100 records is unstable: 455 scanned for 5. --method, repeatable,
//   replaces the four default stages, e.g. --method 'stabilize(method=penalty, optimizer=ceres)')
#include <algorithm>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

using namespace bayesid;

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n == 0 ? 0.0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
}  // namespace

int main(int argc, char** argv) {
  long cases = 5;
  std::vector<std::string> methods;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--cases") cases = std::stol(argv[i + 1]);
    else if (flag == "--method") methods.emplace_back(argv[i + 1]);
    else {
      std::cerr << "bench_stability: unknown option " << flag << "\n";
      return 2;
    }
  }
  Registry& registry = Registry::instance();
  auto gen = registry.create<DatasetGenerator>(*registry.bind_text("armax(systems=100000, seed=1)", Kind::dataset));
  const std::string model = "arx(na=30, nb=30, kernel=ss) | ml | eb";
  const Pipeline eb = Pipeline::build(model, registry);
  if (methods.empty())
    methods = {"stabilize(method=lmi)", "stabilize(method=penalty)", "stabilize(method=mcmc, estimate=mean)",
               "stabilize(method=mcmc, estimate=map)"};
  std::vector<Pipeline> pipelines;
  for (const auto& m : methods) pipelines.push_back(Pipeline::build(model + " | " + m, registry));
  std::map<std::string, std::vector<double>> seconds, fits;  // fits: the stabilised g against the truth
  std::vector<double> eb_fits;
  std::vector<double> fit_seconds;
  long scanned = 0, found = 0;
  for (std::size_t i = 0; found < cases && i < 100000; ++i) {
    const GeneratedData rec = gen->generate(i);
    const Dataset train = rec.data.slice(0, 400);
    ++scanned;
    RunOptions options;
    options.truth = rec.truth;
    const nlohmann::json r = eb.run(train, options).to_json();
    fit_seconds.push_back(r["timing"]["total"].get<double>());
    if (r["forward_stable"].get<bool>()) continue;
    ++found;
    eb_fits.push_back(r.value("fit", 0.0));
    for (std::size_t m = 0; m < methods.size(); ++m) {
      const nlohmann::json s = pipelines[m].run(train, options).to_json();
      seconds[methods[m]].push_back(s["stabilize"]["seconds"].get<double>());
      fits[methods[m]].push_back(s.value("fit", 0.0));
    }
  }
  nlohmann::json out = {{"benchmark", "stability"},
                        {"model", model},
                        {"records_scanned", scanned},
                        {"unstable", found},
                        {"fit_median_s", median(fit_seconds)},
                        {"unstable_eb_fit_median", median(eb_fits)}};
  // The targets by method: LMI 50 ms, penalty 100 ms, MCMC 2 s.
  const auto target_of = [](const std::string& m) {
    return m.find("penalty") != std::string::npos ? 0.1 : m.find("mcmc") != std::string::npos ? 2.0 : 0.05;
  };
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& m : methods) {
    const auto& v = seconds[m];
    rows.push_back({{"stage", m},
                    {"median_s", median(v)},
                    {"min_s", v.empty() ? 0.0 : *std::min_element(v.begin(), v.end())},
                    {"max_s", v.empty() ? 0.0 : *std::max_element(v.begin(), v.end())},
                    {"fit_median", median(fits[m])},
                    {"target_s", target_of(m)},
                    {"within_target", median(v) <= target_of(m)}});
  }
  out["methods"] = rows;
  std::cout << out.dump(2) << "\n";
  return 0;
}
