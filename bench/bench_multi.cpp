// Several outputs sharing Φ and the prior (plugin API 5, thesis eq. 6.25–6.29): one
// evidence+gradient evaluation of m outputs from ONE c×c factorisation, against m
// single-output evaluations (m factorisations, what one workspace per output costs), for
// c ∈ {100, 400} and m ∈ {1, 2, 6, 12}, on the fast path (tc) and the generic one (ss).
// Prints JSON (medians); the claim is shared(m) ≈ shared(1), not m × shared(1).
#include <bayesid/core.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <algorithm>
#include <chrono>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "bench_support.hpp"

using namespace bayesid;
using bench::median_seconds;
using bench::sink;
using Clock = std::chrono::steady_clock;
using Eigen::Index;
using Eigen::MatrixXd;

int main() {
  Registry& registry = Registry::instance();
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  const Index N = 2000;
  nlohmann::json rows = nlohmann::json::array();
  for (const char* kernel_name : {"tc", "ss"}) {
    const auto kernel = registry.create<Kernel>(*registry.bind_text(kernel_name, Kind::kernel));
    for (const Index c : {Index{100}, Index{400}}) {
      MatrixXd phi(N, c);
      for (Index j = 0; j < c; ++j)
        for (Index i = 0; i < N; ++i) phi(i, j) = normal(rng);
      Prior prior;
      prior.add_block(kernel, c);
      const Eigen::VectorXd eta = prior.initial();
      double shared_one = 0.0;
      for (const Index m : {Index{1}, Index{2}, Index{6}, Index{12}}) {
        MatrixXd Y(N, m);
        for (Index j = 0; j < m; ++j)
          for (Index i = 0; i < N; ++i) Y(i, j) = normal(rng);
        const Stats joint = Stats::shared(phi, Y);
        std::vector<Stats> single;
        for (Index k = 0; k < m; ++k) single.push_back(joint.output(k));
        MarginalLikelihood ml(joint, prior);
        std::vector<std::unique_ptr<MarginalLikelihood>> mls;
        for (const Stats& s : single) mls.push_back(std::make_unique<MarginalLikelihood>(s, prior));
        Evidence e;
        const double budget = c >= 400 ? 1.0 : 0.3;
        const double t_shared = median_seconds([&] { ml.evaluate(eta, 1.0, true, e); sink = sink + e.value; }, budget);
        const double t_separate = median_seconds(
            [&] {
              for (auto& one : mls) {
                one->evaluate(eta, 1.0, true, e);
                sink = sink + e.value;
              }
            },
            budget);
        if (m == 1) shared_one = t_shared;
        rows.push_back({{"kernel", kernel_name},
                        {"path", e.fast_path ? "fast" : "generic"},
                        {"c", c},
                        {"outputs", m},
                        {"shared_median_s", t_shared},
                        {"separate_median_s", t_separate},
                        {"shared_over_one_output", t_shared / shared_one},
                        {"separate_over_shared", t_separate / t_shared}});
        std::cerr << kernel_name << " c=" << c << " m=" << m << " shared " << t_shared * 1e3 << " ms, separate "
                  << t_separate * 1e3 << " ms\n";
      }
    }
  }
  std::cout << nlohmann::json({{"benchmark", "multi"},
                               {"what", "one evidence+gradient evaluation of m outputs sharing Φ and K: one "
                                        "factorisation (shared) vs m single-output evaluations (separate)"},
                               {"N", N},
                               {"rows", rows}})
                   .dump(2)
            << "\n";
}
