// One immutable Pipeline run from several threads at once (docs/embedding.md, "Threads"):
// every run equals the sequential run of the same spec and data, bit for bit on g, η and
// σ² — with Ceres (ml's default) and with Ipopt, and a stream per thread.
#include <doctest/doctest.h>

#include <thread>
#include <vector>

#include "common.hpp"

using namespace stages_test;

TEST_CASE("one pipeline on four threads gives the sequential results, bit for bit (ceres, ipopt, streams)") {
  std::vector<bayesid::Dataset> records;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) records.push_back(fir_record(damped(15, 0.7), 200, 0.3, 500 + seed));
  for (const std::string spec : {"fir(n=15, kernel=tc) | ml | eb", "fir(n=15, kernel=dc) | ml(optimizer=ipopt) | eb"}) {
    CAPTURE(spec);
    const bayesid::Pipeline pipeline = build(spec);
    std::vector<nlohmann::json> sequential, parallel(records.size());
    for (const auto& d : records) sequential.push_back(pipeline.run(d).to_json());
    std::vector<std::thread> threads;
    for (std::size_t i = 0; i < records.size(); ++i)
      threads.emplace_back([&, i] { parallel[i] = pipeline.run(records[i]).to_json(); });
    for (auto& t : threads) t.join();
    for (std::size_t i = 0; i < records.size(); ++i) {
      CHECK(parallel[i]["g"] == sequential[i]["g"]);
      CHECK(parallel[i]["hyperparameters"] == sequential[i]["hyperparameters"]);
      CHECK(parallel[i]["sigma2"] == sequential[i]["sigma2"]);
    }
  }
  // Streams: one PipelineStream per thread over one shared Pipeline.
  const bayesid::Pipeline online = build("fir(n=15, kernel=tc) | online(every=10, init=100)");
  const auto stream = [&](const bayesid::Dataset& d) {
    bayesid::PipelineStream s(online, d.slice(0, 0));
    (void)s.push(d);
    return s.finish().to_json();
  };
  std::vector<nlohmann::json> sequential, parallel(records.size());
  for (const auto& d : records) sequential.push_back(stream(d));
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < records.size(); ++i) threads.emplace_back([&, i] { parallel[i] = stream(records[i]); });
  for (auto& t : threads) t.join();
  for (std::size_t i = 0; i < records.size(); ++i) {
    CHECK(parallel[i]["g"] == sequential[i]["g"]);
    CHECK(parallel[i]["updates"].size() == sequential[i]["updates"].size());
  }
}
