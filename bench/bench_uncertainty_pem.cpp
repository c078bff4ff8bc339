// The PEM half of `./run bench uncertainty` (issue: chapter 3, "Speed"): PPEM+BIC over
// orders 2–30 (29 OE fits, `oe(orders=[2, 30]) | pem(select=bic)`) on records of
// N = 500 from the D4-like bank, through Pipeline::run; median seconds per record
// (target ≤ 0.5 s), and the same for one fixed order and for the two confidence sets.
#include <algorithm>
#include <fmt/format.h>

#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <chrono>
#include <ctime>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

namespace bench_uncertainty {

namespace {

// CPU seconds of this thread (the figures of a shared machine: wall time there waits
// for other processes).
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

nlohmann::json pem(bool quick) {
  using namespace bayesid;
  Registry& registry = Registry::instance();
  const int records = quick ? 3 : 11;
  const auto bank = registry.create<DatasetGenerator>(
      *registry.bind_text(fmt::format("bank(systems={}, N=500, seed=1)", records), Kind::dataset));
  nlohmann::json rows = nlohmann::json::array();
  for (const std::string spec : {"oe(orders=[2, 30]) | pem(select=bic)", "oe(nb=2, nf=2) | pem"}) {
    const Pipeline pipeline = Pipeline::build(spec, registry);
    std::vector<double> seconds, cpu, iterations;
    for (int i = 0; i < records; ++i) {
      const GeneratedData g = bank->generate(static_cast<std::size_t>(i));
      RunOptions options;
      options.seed = static_cast<std::uint64_t>(i + 1);
      const auto start = std::chrono::steady_clock::now();
      const double c0 = cpu_seconds();
      const nlohmann::json r = pipeline.run(g.data, options).to_json();
      cpu.push_back(cpu_seconds() - c0);
      seconds.push_back(seconds_since(start));
      double it = 0;
      for (const auto& c : r["diagnostics"]["pem"]["orders"]) it += c["iterations"].get<double>();
      iterations.push_back(it);
    }
    rows.push_back({{"spec", spec},
                    {"N", 500},
                    {"records", records},
                    {"median_seconds", median(seconds)},
                    {"median_cpu_seconds", median(cpu)},
                    {"max_seconds", *std::max_element(seconds.begin(), seconds.end())},
                    {"median_lm_iterations", median(iterations)}});
  }
  // The confidence sets of one PPEM+BIC estimate: 1000 particles, n = 100.
  {
    const GeneratedData g = bank->generate(0);
    Workspace ws(g.data, 0, 1);
    ws.set_model(registry.create<Model>(*registry.bind_text("oe(orders=[2, 30])", Kind::model)));
    registry.create<Stage>(*registry.bind_text("pem(select=bic)", Kind::stage))->run(ws);
    for (const std::string method : {"asymp", "lik"}) {
      std::vector<double> seconds, cpu;
      nlohmann::json diag;
      for (int rep = 0; rep < (quick ? 1 : 5); ++rep) {
        std::mt19937_64 rng(static_cast<std::uint64_t>(rep + 1));
        const auto start = std::chrono::steady_clock::now();
        const double c0 = cpu_seconds();
        if (!ws.uncertainty) break;
        (void)ws.uncertainty->particles(method, 0.95, 1000, 100, rng, diag);
        cpu.push_back(cpu_seconds() - c0);
        seconds.push_back(seconds_since(start));
      }
      if (!seconds.empty())
        rows.push_back({{"set", method},
                        {"order", ws.result["order"]},
                        {"particles", 1000},
                        {"n", 100},
                        {"median_seconds", median(seconds)},
                        {"median_cpu_seconds", median(cpu)},
                        {"acceptance", diag.contains("acceptance") ? diag["acceptance"]["mean"] : nlohmann::json()},
                        {"steps", diag.contains("steps") ? diag["steps"] : nlohmann::json()}});
    }
  }
  return {{"part", "pem"}, {"target", "PPEM+BIC orders 2-30 at N=500 <= 0.5 s"}, {"rows", rows}};
}

}  // namespace bench_uncertainty
