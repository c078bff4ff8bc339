// Threads (docs/embedding.md, "Threads"): one pipeline, 8 records of the bank (N = 1000),
// fitted on one thread and split over 2 and 4 threads — with Ceres and with Ipopt, whose
// plugin runs Ipopt's own work under a process-wide lock but evaluates the objective
// outside it. Prints JSON: the median wall time of the 8 fits per thread count, the speed-up.
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "bench_support.hpp"

int main() {
  bayesid::Registry& registry = bayesid::Registry::instance();
  const auto bank = registry.create<bayesid::DatasetGenerator>(*registry.bind_text("bank(systems=8, N=1000)", bayesid::Kind::dataset));
  std::vector<bayesid::Dataset> records;
  for (std::size_t i = 0; i < bank->count(); ++i) records.push_back(bank->generate(i).data);
  nlohmann::json out = {{"bench", "threads"},
                        {"records", records.size()},
                        {"cores", std::thread::hardware_concurrency()},
                        {"rows", nlohmann::json::array()}};
  for (const std::string optimizer : {"ceres", "ipopt"}) {
    const std::string spec = "fir(n=50, kernel=dc) | ml(optimizer=" + optimizer + ") | eb";
    const bayesid::Pipeline pipeline = bayesid::Pipeline::build(spec, registry);
    nlohmann::json row = {{"spec", spec}};
    double one = 0.0;
    for (const int threads : {1, 2, 4}) {
      const double t = bench::median_seconds(
          [&] {
            std::vector<std::thread> pool;
            for (int w = 0; w < threads; ++w)
              pool.emplace_back([&, w] {
                for (std::size_t i = static_cast<std::size_t>(w); i < records.size(); i += static_cast<std::size_t>(threads))
                  bench::sink = bench::sink + pipeline.run(records[i]).output().g(0, 0);
              });
            for (auto& p : pool) p.join();
          },
          2.0, 3, 20);
      if (threads == 1) one = t;
      row["seconds_" + std::to_string(threads)] = t;
      row["speedup_" + std::to_string(threads)] = one / t;
    }
    out["rows"].push_back(row);
  }
  std::cout << out.dump(2) << "\n";
}
