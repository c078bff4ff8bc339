// The Full Bayes part of `./run bench uncertainty` (issue 8; bench_uncertainty.cpp lists
// the parts): the fbs stage with 10 000 kept η draws (burn-in 1 000) after ml, n = 100,
// DC kernel, on D4-like bank records (N = 500), and the confidence(method=fbs) set of
// 2 000 particles after it. Target: fbs ≤ 2 s (median). Medians over 5 runs of the
// stage's own seconds (chain, θ draws), the set's seconds, the distinct-η factorisations
// and the acceptance.
#include <algorithm>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace bench_uncertainty {

nlohmann::json fbs(bool quick) {
  using namespace bayesid;
  const int reps = quick ? 1 : 5;
  Registry& registry = Registry::instance();
  const auto bank = registry.create<DatasetGenerator>(*registry.bind_text("bank(systems=5, N=500, seed=1)", Kind::dataset));
  const std::string spec = "fir(n=100, kernel=dc) | ml | fbs(draws=10000, burn_in=1000) | confidence(particles=2000)";
  const Pipeline pipeline = Pipeline::build(spec, registry);
  std::vector<double> fbs, chain, draws, set, total, acceptance, factorisations;
  for (int rep = 0; rep < reps; ++rep) {
    const GeneratedData rec = bank->generate(static_cast<std::size_t>(rep));
    RunOptions o;
    o.seed = static_cast<std::uint64_t>(rep + 1);
    o.truth = rec.truth;
    const nlohmann::json r = pipeline.run(rec.data, o).to_json();
    fbs.push_back(r["timing"]["stage.fbs"].get<double>());
    chain.push_back(r["diagnostics"]["fbs"]["seconds"]["chain"].get<double>());
    draws.push_back(r["diagnostics"]["fbs"]["seconds"]["draws"].get<double>());
    set.push_back(r["timing"]["stage.confidence"].get<double>());
    total.push_back(r["timing"]["total"].get<double>());
    acceptance.push_back(r["diagnostics"]["fbs"]["acceptance"]["mean"].get<double>());
    factorisations.push_back(r["diagnostics"]["fbs"]["factorisations"].get<double>());
  }
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  return {{"part", "fbs"},
                        {"spec", spec},
                        {"data", "bank(systems=5, N=500, seed=1), records 0..4"},
                        {"runs", reps},
                        {"target_fbs_seconds", 2.0},
                        {"median",
                         {{"fbs_seconds", median(fbs)},
                          {"chain_seconds", median(chain)},
                          {"theta_draws_seconds", median(draws)},
                          {"confidence_seconds", median(set)},
                          {"pipeline_seconds", median(total)},
                          {"acceptance", median(acceptance)},
                          {"factorisations", median(factorisations)}}},
                        {"fbs_seconds", fbs}};
}

}  // namespace bench_uncertainty
