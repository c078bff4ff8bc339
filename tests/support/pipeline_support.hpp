// Test helpers around the registry and the pipeline (kept out of support.hpp so that tests
// which do not build pipelines do not compile nlohmann-json and the registry).
#pragma once

#include <Eigen/Core>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace bayesid::test {

/// A model built from a spec string through the process registry.
inline std::shared_ptr<Model> make_model(const std::string& spec) {
  auto& registry = Registry::instance();
  return registry.create<Model>(*registry.bind_text(spec, Kind::model));
}

/// Record `index` of a dataset generator built from a spec string (arm(…), bank(…), …).
inline Dataset generate(const std::string& spec, Eigen::Index index = 0) {
  auto& registry = Registry::instance();
  return registry.create<DatasetGenerator>(*registry.bind_text(spec, Kind::dataset))->generate(index).data;
}

/// A JSON array of numbers as a vector.
inline Eigen::VectorXd json_vector(const nlohmann::json& j) {
  const auto v = j.get<std::vector<double>>();
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

/// The SpecError message a pipeline spec gives at build time, or "no spec error".
inline std::string spec_error(const std::string& spec) {
  try {
    (void)Pipeline::build(spec, Registry::instance(), Pipeline::shape());
  } catch (const SpecError& e) {
    return e.what();
  }
  return "no spec error";
}

}  // namespace bayesid::test
