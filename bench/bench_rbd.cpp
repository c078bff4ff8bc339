// Rigid-body dynamics (issue 11, "Speed"): medians of the regressor Y(q, q̇, q̈) of the 7-DOF
// Franka Panda per sample (target ≤ 20 µs), the torques through it (Y π), the 6-axis sensor
// regressor of the iCub arm, the base parameters of the Panda, and the `arm` generator's
// 10000-sample record. Prints JSON.
#include <algorithm>
#include <bayesid/pipeline.hpp>
#include <bayesid/rbd/chain.hpp>
#include <bayesid/registry.hpp>
#include <chrono>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

using Clock = std::chrono::steady_clock;

namespace {

// Median seconds of one call of f over repetitions filling about `budget` seconds.
double median_seconds(const std::function<void()>& f, double budget = 0.5, int min_reps = 5, int max_reps = 200000) {
  std::vector<double> t;
  const auto begin = Clock::now();
  while (static_cast<int>(t.size()) < max_reps &&
         (static_cast<int>(t.size()) < min_reps || bayesid::seconds_since(begin) < budget)) {
    const auto s = Clock::now();
    f();
    t.push_back(bayesid::seconds_since(s));
  }
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  return t[t.size() / 2];
}

}  // namespace

int main() {
  namespace rbd = bayesid::rbd;
  const auto panda = rbd::Chain::from_file(rbd::robot_file("franka-panda"));
  const auto icub = rbd::Chain::from_file(rbd::robot_file("icub-right-arm"));
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  constexpr int kBatch = 1000;  // states per timed call: a median per sample without clock overhead
  const auto states = [&](Eigen::Index n) {
    Eigen::MatrixXd x(3 * n, kBatch);
    for (Eigen::Index i = 0; i < x.size(); ++i) x(i) = u(rng);
    return x;
  };
  const Eigen::MatrixXd xp = states(7), xi = states(4);
  Eigen::MatrixXd y(7, panda.parameters()), ys(6, icub.parameters());
  const Eigen::VectorXd pi = panda.standard(), pii = icub.standard();
  Eigen::VectorXd tau(7);
  double sink = 0.0;
  const double regressor = median_seconds([&] {
    for (int k = 0; k < kBatch; ++k) {
      panda.regressor(xp.col(k).head(7), xp.col(k).segment(7, 7), xp.col(k).tail(7), y);
      sink += y(6, 0);
    }
  }) / kBatch;
  const double torques = median_seconds([&] {
    for (int k = 0; k < kBatch; ++k) {
      panda.regressor(xp.col(k).head(7), xp.col(k).segment(7, 7), xp.col(k).tail(7), y);
      tau.noalias() = y * pi;
      sink += tau(0);
    }
  }) / kBatch;
  const double sensor = median_seconds([&] {
    for (int k = 0; k < kBatch; ++k) {
      icub.sensor_regressor(6, xi.col(k).head(4), xi.col(k).segment(4, 4), xi.col(k).tail(4), ys);
      sink += ys(0, 60);
    }
  }) / kBatch;
  const double base = median_seconds([&] { sink += static_cast<double>(rbd::base_parameters(panda).rank); }, 0.5, 3, 50);

  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text("arm(samples=10000)", bayesid::Kind::dataset);
  const auto generator = registry.create<bayesid::DatasetGenerator>(*config);
  const double arm = median_seconds([&] { sink += generator->generate(0).data.y(0, 0); }, 2.0, 5, 20);

  nlohmann::json out = {
      {"benchmark", "rbd"},
      {"regressor_panda_7dof_us", regressor * 1e6},
      {"regressor_target_us", 20.0},
      {"torques_panda_via_regressor_us", torques * 1e6},
      {"sensor_regressor_icub_us", sensor * 1e6},
      {"base_parameters_panda_ms", base * 1e3},
      {"arm_generator_10000_samples_s", arm},
      {"panda_parameters", panda.parameters()},
      {"sink", sink != 0.0}};
  std::cout << out.dump(2) << "\n";
  return 0;
}
