// Sampler throughput (issue 8): rwmh and am through mcmc::sample on a correlated 10-d
// Gaussian (σ_j = j, ρ^|i−j| with ρ = 0.7), one chain of 100 000 kept draws after 2 000
// burn-in; the target's log density costs one 10×10 symmetric product. Prints JSON:
// medians over 5 runs of seconds, draws/s and (minimum over coordinates) ESS/s.
#include <Eigen/Cholesky>
#include <algorithm>
#include <bayesid/mcmc.hpp>
#include <bayesid/registry.hpp>
#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

using namespace bayesid;

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  const Eigen::Index d = 10;
  Eigen::MatrixXd S(d, d);
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = 0; j < d; ++j)
      S(i, j) = static_cast<double>((i + 1) * (j + 1)) * std::pow(0.7, std::abs(static_cast<double>(i - j)));
  const Eigen::MatrixXd P = S.llt().solve(Eigen::MatrixXd::Identity(d, d));
  Target t;
  t.dim = d;
  t.lower = Eigen::VectorXd::Constant(d, -HUGE_VAL);
  t.upper = Eigen::VectorXd::Constant(d, HUGE_VAL);
  t.log_density = [P](const Eigen::VectorXd& x) { return -0.5 * x.dot(P * x); };
  t.mode = Eigen::VectorXd::Zero(d);
  mcmc::SampleOptions o;
  o.draws = quick ? 20000 : 100000;
  o.burn_in = 2000;
  Registry& registry = Registry::instance();
  nlohmann::json out = {{"benchmark", "samplers"}, {"target", "10-d correlated Gaussian"}, {"draws", o.draws}};
  nlohmann::json rows = nlohmann::json::array();
  for (const char* name : {"rwmh", "am"}) {
    auto sampler = registry.create<Sampler>(*registry.bind_text(name, Kind::sampler));
    std::vector<double> seconds, ess;
    double acceptance = 0;
    for (int rep = 0; rep < 5; ++rep) {
      o.seed = static_cast<std::uint64_t>(rep + 1);
      const auto start = std::chrono::steady_clock::now();
      const mcmc::ChainSet set = mcmc::sample(*sampler, t, Eigen::VectorXd::Zero(d), o);
      seconds.push_back(seconds_since(start));
      double e = HUGE_VAL;
      for (const auto& [k, v] : set.diagnostics["ess"].items()) e = std::min(e, v.get<double>());
      ess.push_back(e);
      acceptance = set.chains[0].acceptance;
    }
    const auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + 2, v.end());
      return v[2];
    };
    const double s = median(seconds);
    rows.push_back({{"sampler", name},
                    {"seconds", s},
                    {"draws_per_s", static_cast<double>(o.draws + o.burn_in) / s},
                    {"min_ess", median(ess)},
                    {"min_ess_per_s", median(ess) / s},
                    {"acceptance", acceptance}});
  }
  out["rows"] = rows;
  std::cout << out.dump(2) << "\n";
}
