// Helpers shared by the stage tests: records of known FIR systems and pipeline runs
// through the real registry.
#pragma once

#include <fmt/format.h>

#include <bayesid/dataset.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

namespace stages_test {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

/// g(k) = gain · decay^k · cos(0.7 k), k = 1..n: a damped oscillation.
inline VectorXd damped(Index n, double decay = 0.8, double gain = 1.0) {
  VectorXd g(n);
  for (Index k = 1; k <= n; ++k)
    g(k - 1) = gain * std::pow(decay, static_cast<double>(k)) * std::cos(0.7 * static_cast<double>(k));
  return g;
}

/// y(t) = Σ_k g(k) u(t−k) + noise·e(t) (zero before the record), u and e white N(0, 1),
/// plus optional constant offsets on u and y.
inline bayesid::Dataset fir_record(const VectorXd& g, Index N, double noise, std::uint64_t seed, double u_mean = 0.0,
                                   double y_mean = 0.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  bayesid::Dataset d;
  d.source = fmt::format("fir-record-{}", seed);
  d.input_names = {"u"};
  d.output_names = {"y"};
  d.u.resize(N, 1);
  d.y.resize(N, 1);
  for (Index t = 0; t < N; ++t) d.u(t, 0) = normal(rng);
  for (Index t = 0; t < N; ++t) {
    double y = noise * normal(rng);
    for (Index k = 1; k <= g.size() && k <= t; ++k) y += g(k - 1) * d.u(t - k, 0);
    d.y(t, 0) = y;
  }
  d.u.array() += u_mean;
  d.y.array() += y_mean;
  return d;
}

inline bayesid::Pipeline build(const std::string& spec) {
  return bayesid::Pipeline::build(spec, bayesid::Registry::instance());
}

inline nlohmann::json run(const std::string& spec, const bayesid::Dataset& data, const bayesid::RunOptions& options = {}) {
  return build(spec).run(data, options).to_json();
}

inline std::shared_ptr<bayesid::Model> model(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  return registry.create<bayesid::Model>(*registry.bind_text(spec, bayesid::Kind::model));
}

inline VectorXd vec(const nlohmann::json& j) {
  const auto v = j.get<std::vector<double>>();
  return Eigen::Map<const VectorXd>(v.data(), static_cast<Index>(v.size()));
}

/// η in the prior's order from a result's "hyperparameters" object.
inline VectorXd eta_of(const nlohmann::json& result, const bayesid::Prior& prior) {
  const auto hypers = prior.hyperparameters();
  VectorXd eta(static_cast<Index>(hypers.size()));
  for (std::size_t i = 0; i < hypers.size(); ++i)
    eta(static_cast<Index>(i)) = result.at("hyperparameters").at(hypers[i].name).get<double>();
  return eta;
}

/// A bank record (u, y and the true g).
inline bayesid::GeneratedData bank_record(const std::string& spec, std::size_t index) {
  auto& registry = bayesid::Registry::instance();
  const auto gen = registry.create<bayesid::DatasetGenerator>(*registry.bind_text(spec, bayesid::Kind::dataset));
  return gen->generate(index);
}

inline bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

inline std::string num(double x) { return fmt::format("{:.17g}", x); }

}  // namespace stages_test
