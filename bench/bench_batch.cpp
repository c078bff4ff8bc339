// Batch identification cost model (issue: batch Bayesian identification):
// statistics, one evidence+gradient evaluation, the whole ml tuning, against one
// Eigen LLT of an n×n matrix, for N ∈ {250, 2500, 100000} and n ∈ {50, 100, 200};
// and a whole fir(n=100, kernel=tc) | ml | eb fit at N = 1000. Prints JSON (medians).
#include <Eigen/Cholesky>
#include <algorithm>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <chrono>
#include <cstdio>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

using namespace bayesid;
using Clock = std::chrono::steady_clock;

namespace {

// Median seconds of `f` over repetitions filling about `budget` seconds (at least 5).
double median_seconds(const std::function<void()>& f, double budget = 0.3, int min_reps = 5, int max_reps = 2000) {
  std::vector<double> t;
  const auto begin = Clock::now();
  while (static_cast<int>(t.size()) < max_reps &&
         (static_cast<int>(t.size()) < min_reps || seconds_since(begin) < budget)) {
    const auto s = Clock::now();
    f();
    t.push_back(seconds_since(s));
  }
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  return t[t.size() / 2];
}

Dataset bank_record(Registry& registry, Eigen::Index N, std::uint64_t seed) {
  auto cfg = registry.bind_text("bank(systems=1, N=" + std::to_string(N) + ", seed=" + std::to_string(seed) + ")",
                                Kind::dataset);
  return registry.create<DatasetGenerator>(*cfg)->generate(0).data;
}

volatile double sink = 0;

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  Registry& registry = Registry::instance();
  nlohmann::json out;
  out["benchmark"] = "batch";
  out["machine_note"] = "medians of repeated runs, seconds";
  nlohmann::json rows = nlohmann::json::array();
  const std::vector<Eigen::Index> Ns = quick ? std::vector<Eigen::Index>{250, 2500} : std::vector<Eigen::Index>{250, 2500, 100000};
  const std::vector<Eigen::Index> ns = quick ? std::vector<Eigen::Index>{50, 100} : std::vector<Eigen::Index>{50, 100, 200};
  for (Eigen::Index N : Ns) {
    const Dataset data = bank_record(registry, N, 1);
    for (Eigen::Index n : ns) {
      auto model = registry.create<Model>(*registry.bind_text("fir(n=" + std::to_string(n) + ", kernel=tc)", Kind::model));
      nlohmann::json row = {{"N", N}, {"n", n}};
      row["statistics_s"] = median_seconds([&] { sink = model->statistics(data, 0).yy; });
      const Stats stats = model->statistics(data, 0);
      const Prior prior = model->prior(data);
      MarginalLikelihood ml(stats, prior);
      const Eigen::VectorXd eta = Eigen::Vector2d(1.0, 0.9);
      const double sigma2 = least_squares(stats).sigma2;
      row["evidence_value_s"] = median_seconds([&] { sink = ml.evaluate(eta, sigma2, false).value; });
      row["evidence_gradient_s"] = median_seconds([&] { sink = ml.evaluate(eta, sigma2, true).d_eta(0); });
      ml.force_generic(true);
      row["evidence_gradient_generic_s"] = median_seconds([&] { sink = ml.evaluate(eta, sigma2, true).d_eta(0); });
      Eigen::MatrixXd A = stats.R;
      A.diagonal().array() += 1.0;
      row["llt_s"] = median_seconds([&] {
        Eigen::LLT<Eigen::MatrixXd> llt(A);
        sink = llt.matrixLLT()(0, 0);
      });
      row["evidence_gradient_over_llt"] = row["evidence_gradient_s"].get<double>() / row["llt_s"].get<double>();
      // The whole ml stage through a pipeline (its statistics included).
      const auto pipeline = Pipeline::build("fir(n=" + std::to_string(n) + ", kernel=tc) | ml", registry);
      nlohmann::json last;
      row["ml_total_s"] = median_seconds([&] { last = pipeline.run(data); }, 1.0, 3, 50);
      row["ml_tuning_s"] = last["timing"]["tuning"];
      row["ml_evaluations"] = last["diagnostics"]["ml"]["evaluations"];
      row["ml_iterations"] = last["diagnostics"]["ml"]["iterations"];
      rows.push_back(row);
      std::fprintf(stderr, "N=%ld n=%ld done\n", static_cast<long>(N), static_cast<long>(n));
    }
  }
  out["grid"] = rows;
  // The whole-fit target: fir(n=100, kernel=tc) | ml | eb at N = 1000.
  const Dataset data = bank_record(registry, 1000, 2);
  for (const char* opt : {"ceres", "ipopt"}) {
    const auto pipeline = Pipeline::build(std::string("fir(n=100, kernel=tc) | ml(optimizer=") + opt + ") | eb", registry);
    nlohmann::json last;
    const double t = median_seconds([&] { last = pipeline.run(data); }, 1.0, 5, 100);
    out["fit_N1000_n100_tc"][opt] = {{"total_s", t},
                                     {"evaluations", last["diagnostics"]["ml"]["evaluations"]},
                                     {"timing", last["timing"]}};
  }
  std::cout << out.dump(2) << "\n";
  return 0;
}
