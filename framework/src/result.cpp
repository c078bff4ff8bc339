#include "bayesid/result.hpp"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "bayesid/error.hpp"

namespace bayesid {

namespace {

using nlohmann::json;

[[noreturn]] void malformed(const std::string& what) {
  throw DataError(fmt::format("not a bayesid result document: {}", what), "result");
}

const json& member(const json& object, const char* key, const char* where) {
  if (!object.is_object() || !object.contains(key)) malformed(fmt::format("{} has no '{}'", where, key));
  return object.at(key);
}

Eigen::VectorXd vector_of(const json& array, const char* what) {
  if (!array.is_array()) malformed(fmt::format("'{}' is not an array", what));
  Eigen::VectorXd v(static_cast<Eigen::Index>(array.size()));
  for (std::size_t i = 0; i < array.size(); ++i) {
    if (!array[i].is_number()) malformed(fmt::format("'{}' holds a non-number", what));
    v(static_cast<Eigen::Index>(i)) = array[i].get<double>();
  }
  return v;
}

std::optional<double> number_of(const json& object, const char* key) {
  if (!object.contains(key) || !object[key].is_number()) return std::nullopt;
  return object[key].get<double>();
}

std::vector<std::string> strings_of(const json& array) {
  std::vector<std::string> out;
  if (!array.is_array()) return out;
  for (const auto& s : array)
    if (s.is_string()) out.push_back(s.get<std::string>());
  return out;
}

// g: an array (one input) or an object keyed by input name (several), n × nu.
Eigen::MatrixXd impulse_of(const json& g, const std::vector<std::string>& inputs) {
  if (g.is_array()) {
    const Eigen::VectorXd col = vector_of(g, "g");
    return Eigen::MatrixXd(col);
  }
  if (!g.is_object()) malformed("'g' is neither an array nor an object");
  Eigen::MatrixXd out;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    const Eigen::VectorXd col = vector_of(member(g, inputs[i].c_str(), "g"), "g");
    if (i == 0) out.resize(col.size(), static_cast<Eigen::Index>(inputs.size()));
    if (col.size() != out.rows()) malformed("the impulse responses of 'g' differ in length");
    out.col(static_cast<Eigen::Index>(i)) = col;
  }
  return out;
}

OutputResult channel_of(const json& c, const json& diagnostics_owner, std::string name,
                        const std::vector<std::string>& inputs) {
  OutputResult out;
  out.name = std::move(name);
  out.inputs = inputs;
  if (c.contains("g")) out.g = impulse_of(c["g"], inputs);
  if (c.contains("theta")) out.theta = vector_of(c["theta"], "theta");
  if (c.contains("theta_std")) out.theta_std = vector_of(c["theta_std"], "theta_std");
  if (c.contains("hyperparameters")) {
    const json& h = c["hyperparameters"];
    // η order from hyperparameter_order (JSON objects are unordered); a document without
    // it lists them by name.
    std::vector<std::string> order = c.contains("hyperparameter_order") ? strings_of(c["hyperparameter_order"])
                                                                        : std::vector<std::string>{};
    if (order.empty())
      for (const auto& [key, value] : h.items()) order.push_back(key);
    for (const auto& key : order) {
      const json& v = member(h, key.c_str(), "hyperparameters");
      if (!v.is_number()) malformed(fmt::format("hyperparameter '{}' is not a number", key));
      out.hyperparameters.push_back({key, v.get<double>()});
    }
  }
  out.sigma2 = number_of(c, "sigma2");
  out.evidence = number_of(c, "evidence");
  if (c.contains("fit")) out.fit = c["fit"].is_number() ? Eigen::VectorXd::Constant(1, c["fit"].get<double>())
                                                        : vector_of(c["fit"], "fit");
  if (c.contains("validation") && c["validation"].is_object()) {
    const json& v = c["validation"];
    Validation val;
    if (v.contains("source") && v["source"].is_string()) val.source = v["source"].get<std::string>();
    val.rows = v.value("rows", std::int64_t{0});
    val.prediction_fit = number_of(v, "prediction_fit").value_or(0.0);
    val.simulation_fit = number_of(v, "simulation_fit").value_or(0.0);
    val.cod = number_of(v, "cod").value_or(0.0);
    out.validation = std::move(val);
  }
  const json& timing_owner = c.contains("timing") ? c : diagnostics_owner;
  if (timing_owner.contains("timing") && timing_owner["timing"].is_object())
    for (const auto& [key, value] : timing_owner["timing"].items())
      if (value.is_number()) out.timing.emplace_back(key, value.get<double>());
  const json& d = c.contains("diagnostics") ? c : diagnostics_owner;
  if (d.contains("diagnostics") && d["diagnostics"].contains("warnings"))
    out.warnings = strings_of(d["diagnostics"]["warnings"]);
  return out;
}

}  // namespace

double OutputResult::hyperparameter(std::string_view wanted) const {
  std::string names;
  for (const auto& h : hyperparameters) {
    if (h.name == wanted) return h.value;
    names += (names.empty() ? "" : ", ") + h.name;
  }
  throw UsageError(fmt::format("output '{}' has no hyperparameter '{}' (it has: {})", this->name, wanted,
                                      names.empty() ? "none" : names));
}

Result Result::from_json(json document) {
  Result r;
  const json& data = member(document, "data", "the document");
  r.spec = member(document, "spec", "the document").get<std::string>();
  r.seed = document.value("seed", std::uint64_t{0});
  if (document.contains("bayesid") && document["bayesid"].contains("version"))
    r.version = document["bayesid"]["version"].get<std::string>();
  if (data.contains("source") && data["source"].is_string()) r.source = data["source"].get<std::string>();
  r.samples = data.value("samples", std::int64_t{0});
  r.input_names = strings_of(member(data, "inputs", "data"));
  r.output_names = strings_of(member(data, "outputs", "data"));
  r.shared_outputs = document.value("shared_outputs", false);
  r.stacked_outputs = document.value("stacked_outputs", false);
  r.evidence = number_of(document, "evidence");
  if (document.contains("timing")) r.seconds = number_of(document["timing"], "total").value_or(0.0);
  if (document.contains("outputs")) {
    const json& outputs = document["outputs"];
    if (!outputs.is_array() || outputs.size() != r.output_names.size())
      malformed("'outputs' does not hold one object per output");
    for (std::size_t k = 0; k < outputs.size(); ++k)
      r.outputs.push_back(channel_of(outputs[k], document, r.output_names[k], r.input_names));
  } else {
    if (r.output_names.size() != 1) malformed("a result of several outputs has no 'outputs'");
    r.outputs.push_back(channel_of(document, document, r.output_names[0], r.input_names));
  }
  r.document_ = std::make_shared<const json>(std::move(document));
  return r;
}

Result Result::parse(std::string_view text, const std::string& source) {
  json document;
  try {
    document = json::parse(text);
  } catch (const json::exception& e) {
    throw DataError(fmt::format("not JSON: {}", e.what()), source);
  }
  try {
    return from_json(std::move(document));
  } catch (const DataError& e) {
    throw DataError(e.message(), source);
  } catch (const json::exception& e) {
    throw DataError(fmt::format("not a bayesid result document: {}", e.what()), source);
  }
}

const OutputResult& Result::output() const {
  if (outputs.size() != 1)
    throw UsageError(fmt::format("Result::output(): the result has {} outputs: name one",
                                       outputs.size()));
  return outputs.front();
}

const OutputResult& Result::output(std::string_view wanted) const {
  std::string names;
  for (const auto& o : outputs) {
    if (o.name == wanted) return o;
    names += (names.empty() ? "" : ", ") + o.name;
  }
  throw UsageError(fmt::format("the result has no output '{}' (it has: {})", wanted, names));
}

const json& Result::to_json() const {
  static const json empty = json::object();
  return document_ ? *document_ : empty;
}

std::string Result::dump(int indent) const { return to_json().dump(indent); }

std::string Result::diagnostics(std::size_t k) const {
  const json& d = to_json();
  if (k >= outputs.size())
    throw UsageError(fmt::format("the result has {} output(s), not {}", outputs.size(), k + 1));
  if (d.contains("outputs") && d["outputs"][k].contains("diagnostics")) return d["outputs"][k]["diagnostics"].dump();
  return d.contains("diagnostics") ? d["diagnostics"].dump() : "{}";
}

}  // namespace bayesid
